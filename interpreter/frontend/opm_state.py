"""`state opm "FILE"`: an initial state read from a CCSDS OPM (502.0-B-3, KVN), resolved when a
scenario is checked, so that the scenario the runner gets holds a `cartesian` state.

What is taken from the message: the state vector (REF_FRAME ICRF, or EME2000, which mis treats
as ICRF: the frame bias between them is about 20 mas), its centre (a body mis knows), its epoch
(TIME_SYSTEM UTC, TAI, TT or TDB) and its covariance. The epoch becomes the event's time when
the event has none, and must equal it (to 1 ms) when it has one; the covariance becomes the
event's when the event declares none. A file that cannot be used is a diagnostic at the file
name, with the message's own problems as hints `FILE:LINE:COLUMN: ...` (never the file's
content). The file is read under the scenario's file policy (interpreter/frontend/files.py): inside
the scenario's folder tree or a granted folder, a regular file of at most 16 MiB.
"""

from __future__ import annotations

import math

from mis.grammar.diagnostics import Diagnostic, Span
from mis.interpreter.frontend.files import FilePolicy, read_named
from mis.interpreter.frontend.graph import build
from mis.interpreter.frontend.model.scenario import CartesianState, InitialEvent, OpmState, Scenario
from mis.interpreter.frontend.model.types import Covariance, Epoch, TimeSpec
from mis.stdlib.bodies import BODY_NAMES
from mis.stdlib.opm import Opm, OpmError, locate, read_opm
from mis.stdlib.timescales import SCALES, EpochError, et_to_iso, to_et

FRAMES = ("ICRF", "EME2000")  # EME2000 = ICRF to ~20 mas (the frame bias)
EPOCH_TOLERANCE = 1e-3  # s


def resolve(s: Scenario, policy: FilePolicy) -> tuple[Scenario, list[Diagnostic]]:
    """The scenario with each `state opm` replaced by the message's Cartesian state (and its
    epoch and covariance where the event has none), and the diagnostics of the files that
    cannot be used (their events keep the `opm` state; such a scenario is never run). Files
    are read under `policy`."""
    if not any(isinstance(e, InitialEvent) and isinstance(e.state, OpmState) for e in s.events):
        return s, []
    graph = build(s, s.mission.epoch.et)  # the epochs of the events that have a time
    diags: list[Diagnostic] = []
    events = []
    for e in s.events:
        if isinstance(e, InitialEvent) and isinstance(e.state, OpmState):
            node = graph.nodes.get(e.name)
            e = _resolved(e, policy, node.et if node is not None and e.time is not None else None, diags)
        events.append(e)
    return s.model_copy(update={"events": events}), diags


def _resolved(e: InitialEvent, policy: FilePolicy, event_et: float | None,
              diags: list[Diagnostic]) -> InitialEvent:
    state: OpmState = e.state  # type: ignore[assignment]
    span = state.span_of("file")
    found = _read(state.file, policy, span, diags)
    if found is None:
        return e
    opm, text = found
    et = _usable(opm, text, state.file, span, diags)
    if et is None:
        return e
    update: dict = {"state": _cartesian(opm, state)}
    if event_et is None:
        update["time"] = TimeSpec(base="epoch", epoch=Epoch(iso=opm.epoch, scale=opm.time_system))
    elif abs(event_et - et) > EPOCH_TOLERANCE:
        diags.append(Diagnostic(
            f"the OPM's epoch ({opm.epoch} {opm.time_system}) is {abs(et - event_et):.3f} s "
            f"{'before' if et < event_et else 'after'} the time of initial '{e.name}' ({et_to_iso(event_et)})",
            e.span_of("time"), code="opm-epoch",
            hints=(_at(state.file, text, "EPOCH", f"EPOCH = {opm.epoch}"),
                   "leave out the event's `at ...` to start at the OPM's epoch")))
        return e
    if e.covariance is None and opm.covariance is not None:
        update["covariance"] = _covariance(opm.covariance)
    return e.model_copy(update=update)


def _read(file: str, policy: FilePolicy, span: Span | None,
          diags: list[Diagnostic]) -> tuple[Opm, str] | None:
    """The message a scenario names, read under its file policy (files.read_named)."""
    return read_named(policy, file, "OPM", span, "opm", lambda text: read_opm(text, file), OpmError, diags)


def _usable(opm: Opm, text: str, file: str, span: Span | None, diags: list[Diagnostic]) -> float | None:
    """The ET of the message's epoch, if mis can use its frame, centre and time system."""
    problems: list[tuple[str, str]] = []  # (keyword, message)
    if opm.frame not in FRAMES:
        problems.append(("REF_FRAME", f"REF_FRAME {opm.frame} is not supported: mis reads OPM states in "
                         f"{' or '.join(FRAMES)}"))
    if opm.center not in BODY_NAMES:
        problems.append(("CENTER_NAME", f"CENTER_NAME {opm.center} is not a body mis knows "
                         f"({', '.join(b.upper() for b in BODY_NAMES)})"))
    et = None
    if opm.time_system not in SCALES:
        problems.append(("TIME_SYSTEM", f"TIME_SYSTEM {opm.time_system} is not supported: mis reads OPM "
                         f"epochs in {', '.join(SCALES)}"))
    else:
        try:
            et = to_et(opm.epoch, opm.time_system)
        except EpochError as ex:
            problems.append(("EPOCH", str(ex)))
    if problems:
        n = len(problems)
        message = problems[0][1] if n == 1 else f"mis cannot use this OPM ({n} problems)"
        diags.append(Diagnostic(f"{file}: {message}", span, code="opm",
                                hints=tuple(_at(file, text, key, m) for key, m in problems)))
        return None
    return et


def _at(file: str, text: str, keyword: str, message: str) -> str:
    where = locate(text, keyword)
    return f"{file}:{where[0]}:{where[1]}: {message}" if where else f"{file}: {message}"


def _cartesian(opm: Opm, state: OpmState) -> CartesianState:
    out = CartesianState(representation="cartesian", frame=opm.frame, center=opm.center,  # type: ignore[arg-type]
                         r=opm.r_km, v=opm.v_km_s)
    span = state.span_of("file")  # where a run's message about this state points
    out._span = state.span_of()
    out._spans = {name: span for name in ("frame", "center", "r", "v") if span is not None}
    return out


def _covariance(p: tuple[tuple[float, ...], ...]) -> Covariance:
    """P (km², km²/s, km²/s²) as 1-sigma values and a correlation matrix: P = diag(σ) C diag(σ)."""
    sigma = [math.sqrt(max(p[i][i], 0.0)) for i in range(6)]
    corr = [[1.0 if i == j else 0.0 if sigma[i] == 0.0 or sigma[j] == 0.0
             else max(-1.0, min(1.0, p[i][j] / (sigma[i] * sigma[j]))) for j in range(6)] for i in range(6)]
    diagonal = all(corr[i][j] == 0.0 for i in range(6) for j in range(6) if i != j)
    return Covariance(sigma=tuple(sigma), correlation=None if diagonal else tuple(map(tuple, corr)))
