"""Resource guards: what a run would cost, predicted at check time from the scenario's own
numbers, against stated limits (docs/language.md, "Limits"). A scenario over a limit is an
error at the number that makes it so (a run that would exhaust the memory or never end is
refused before it starts); a costly but feasible one is a warning.

- measurements: per schedule, the window's count (`from A to B every DT`: floor((B - A)/DT) + 1,
  the epochs navigation.epochs makes; `at [...]`: the times) times its measurement types;
  at most MAX_MEASUREMENTS over the scenario;
- Monte Carlo samples: at most MAX_SAMPLES;
- state records: `output { state_step }` at least MIN_STATE_STEP, and the run's known span
  (its earliest to its latest epoch known before the run) over state_step at most
  MAX_STATE_RECORDS;
- finite burns (`model finite` and `finite_equivalent`): the burn time of the ideal |dv| is at
  least the rocket-equation propellant over the engine's largest flow (MAESTRO 3.1.1:
  dm = m0 (1 - exp(-dv/c)), c = g0 Isp; flow = thrust / c), and must end within the mission's
  `max_duration`; a burn of more than a day is a warning;
- pulse trains: STEAP (4.60)-(4.61) N_p = floor(|dv| / (T dt / m)) + 1 pulses, at most MAX_PULSES.

Pure Python (no numpy): it runs in `mis check` and the language server.
"""

from __future__ import annotations

import math

from mis.grammar.diagnostics import Diagnostic
from mis.interpreter.frontend.graph import EventGraph
from mis.interpreter.frontend.model.scenario import Engine, ManeuverEvent, Scenario, Schedule
from mis.interpreter.frontend.model.types import TimeSpec

MAX_MEASUREMENTS = 1_000_000
MAX_SAMPLES = 1_000_000
MAX_STATE_RECORDS = 1_000_000
MIN_STATE_STEP = 1e-3  # s
MAX_PULSES = 100_000
LONG_BURN = 86400.0  # s: a warning above
G0 = 9.80665e-3  # km/s^2 (stdlib/burns.py)


def check(s: Scenario, graph: EventGraph) -> list[Diagnostic]:
    """The diagnostics of the scenario's predicted costs."""
    return [*_measurements(s, graph), *_samples(s), *_state_records(s, graph), *_burns(s)]


def _measurements(s: Scenario, graph: EventGraph) -> list[Diagnostic]:
    counts = [(sched, n) for sched in s.schedules if (n := _window_count(sched, graph)) is not None]
    total = sum(n * len(sched.measurements) for sched, n in counts)
    if not total > MAX_MEASUREMENTS:  # (NaN from non-finite times: the number checks say so)
        return []
    sched, n = max(counts, key=lambda c: c[1] * len(c[0].measurements))
    w = sched.window
    return [Diagnostic(
        f"schedule '{sched.name}' predicts {n * len(sched.measurements):.4g} measurements ({n:.4g} epochs x "
        f"{len(sched.measurements)} types; {total:.4g} in all schedules): at most {MAX_MEASUREMENTS:,} "
        "are allowed", w.span_of("step" if w.step is not None else "times") or sched.span_of(),
        code="limit", hints=("measure less often (a larger `every`) or over a shorter window",))]


def _window_count(sched: Schedule, graph: EventGraph) -> float | None:
    w = sched.window
    if w is None:  # a `file` schedule: its observations are counted by the file's size limit
        return None
    if w.times is not None:
        return len(w.times)
    start, stop = _static_time(w.start, graph), _static_time(w.stop, graph)
    if start is None or stop is None or w.step is None or stop < start:
        return None  # the graph and navigation report a window they cannot use
    return _floor((stop - start) / w.step + 1e-9) + 1


def _floor(x: float) -> float:
    """floor(x), and x itself when it is not finite (math.floor raises on inf and NaN)."""
    return math.floor(x) if math.isfinite(x) else x


def _static_time(t: TimeSpec | None, graph: EventGraph) -> float | None:
    """The epoch of a time known before the run (navigation._static_time's rule)."""
    if t is None:
        return None
    if t.base == "T0":
        return graph.t0 + t.offset
    if t.base == "epoch" and t.epoch is not None:
        return t.epoch.et + t.offset
    if t.base == "event" and t.event in graph.nodes and graph.nodes[t.event].et is not None:
        return graph.nodes[t.event].et + t.offset  # type: ignore[operator]
    return None


def _samples(s: Scenario) -> list[Diagnostic]:
    mc = s.montecarlo
    if mc is None or mc.samples <= MAX_SAMPLES:
        return []
    return [Diagnostic(f"{mc.samples:,} Monte Carlo samples: at most {MAX_SAMPLES:,} are allowed",
                       mc.span_of("samples"), code="limit")]


def _state_records(s: Scenario, graph: EventGraph) -> list[Diagnostic]:
    step = s.output.state_step
    span = s.output.span_of("state_step")
    if step < MIN_STATE_STEP:
        return [Diagnostic(f"state_step {step:g} s is below the smallest allowed, "
                           f"{MIN_STATE_STEP * 1e3:g} ms", span, code="limit")]
    known = [n.et for n in graph.nodes.values() if n.et is not None]
    if len(known) < 2:
        return []
    records = (max(known) - min(known)) / step
    if not records > MAX_STATE_RECORDS:
        return []
    return [Diagnostic(f"state_step {step:g} s over the run's {max(known) - min(known):.6g} s predicts "
                       f"{records:.4g} state records: at most {MAX_STATE_RECORDS:,} are allowed", span,
                       code="limit", hints=("a larger state_step; events are recorded whatever it is",))]


def _burns(s: Scenario) -> list[Diagnostic]:
    out = []
    for e in s.events:
        if not isinstance(e, ManeuverEvent) or e.model == "impulsive":
            continue
        sc = s.vehicle(e.vehicle)
        if sc is None:
            continue
        m0 = next((i.mass for i in s.events if getattr(i, "kind", "") == "initial" and i.mass is not None
                   and i.vehicle in (None, sc.name)), None) or sc.mass
        dv = math.sqrt(sum(x * x for x in e.dv))
        if e.model == "pulse_train" and e.pulse is not None:
            dv_i = e.pulse.thrust * e.pulse.duration / m0  # STEAP (4.60)
            n = _floor(dv / dv_i) + 1 if dv_i > 0 else math.inf  # (4.61)
            if n > MAX_PULSES:  # NaN compares false
                out.append(Diagnostic(f"the pulse train of '{e.name}' needs {n:.4g} pulses for |dv| "
                                      f"{dv * 1e3:g} m/s ({dv_i * 1e6:.3g} mm/s each): at most "
                                      f"{MAX_PULSES:,} are allowed",
                                      e.pulse.span_of("thrust"), code="limit"))
            continue
        engine = next((g for g in sc.engines if g.name == e.engine), None)
        found = _burn_time(engine, m0, dv) if engine is not None else None
        if found is None:
            continue
        burn, flow, c = found
        where = e.span_of("engine") or e.span_of()
        if burn > s.mission.max_duration:
            out.append(Diagnostic(
                f"the finite burn of '{e.name}' lasts at least {burn:.4g} s ({burn / 86400:.4g} d) with "
                f"engine '{engine.name}': longer than the mission's max_duration "
                f"({s.mission.max_duration / 86400:g} d)",
                where, code="limit", hints=(f"at most {flow:.4g} kg/s of propellant flow for the "
                                            f"{m0 * -math.expm1(-dv / c):.4g} kg that |dv| {dv * 1e3:g} "
                                            "m/s needs",)))
        elif burn > LONG_BURN:
            out.append(Diagnostic(
                f"the finite burn of '{e.name}' lasts at least {burn:.4g} s ({burn / 86400:.3g} d) with "
                f"engine '{engine.name}'", where, severity="warning", code="limit"))
    return out


def _burn_time(engine: Engine, m0: float, dv: float) -> tuple[float, float, float] | None:
    """A lower bound of the burn time of an ideal dv from m0 (s): the propellant of the rocket
    equation over the engine's largest flow (its profiles' largest values); that flow (kg/s)
    and the exhaust velocity c (km/s)."""
    thrust = max(engine.thrust.values) if engine.thrust is not None else None
    flow = max(engine.flow.values) if engine.flow is not None else None
    c = G0 * engine.isp if engine.isp else (thrust / flow if thrust and flow else None)
    if c is None or c <= 0:
        return None
    if flow is None and thrust is not None:
        flow = thrust / c
    if not flow or flow <= 0:
        return None  # no flow at all: the lowering or the run says so
    return m0 * -math.expm1(-dv / c) / flow, flow, c
