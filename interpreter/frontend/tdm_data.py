"""`measure NAME { file "pass1.tdm"; range goldstone {..} ... }`: a schedule's observations read
from a CCSDS Tracking Data Message (503.0-B-2, KVN, by stdlib/tdm.py) when the scenario is checked,
so that the schedule the runner gets holds them (`Schedule.tracking`).

What is read, per segment: the participants (PARTICIPANT_1.., one of them a station the
schedule's measurements name; the others are the vehicle), TIME_SYSTEM (UTC, TAI, TT or TDB),
RANGE_UNITS (km: the only unit mis reads; RU and s need the transponder's and the ranging
code's constants, which a TDM does not carry), and the data lines `RANGE = epoch km` (range) and
`DOPPLER_INSTANTANEOUS = epoch km/s` (range rate, positive receding), as mis writes them
(interpreter/output/tdm.py). Light time is modelled as each measurement declares it
(`light_time`), the TDM's epochs being the reception times. Each observation must lie inside the
scenario: not before its initial state, not after its terminate event (or T0 + max_duration).
A problem is a diagnostic at the file name with `FILE:LINE:COLUMN: ...` hints, never the file's
content; the file is read under the scenario's file policy (interpreter/frontend/files.py).
"""

from __future__ import annotations

from typing import NamedTuple

from mis.grammar.diagnostics import Diagnostic
from mis.interpreter.frontend.files import FilePolicy, read_named
from mis.interpreter.frontend.graph import build
from mis.interpreter.frontend.model.scenario import Scenario, Schedule
from mis.stdlib.tdm import Segment, TdmError, read_tdm
from mis.stdlib.timescales import SCALES, EpochError, et_to_iso, to_et

KINDS = {"RANGE": "range", "DOPPLER_INSTANTANEOUS": "range_rate"}  # TDM keyword -> measurement type
RANGE_UNITS = ("km",)
IGNORED = ("RECEIVE_FREQ", "TRANSMIT_FREQ")  # data lines carried beside range and Doppler, not read


class Tracked(NamedTuple):
    et: float
    kind: str
    station: str
    value: float
    line: int


def resolve(s: Scenario, policy: FilePolicy) -> tuple[Scenario, list[Diagnostic]]:
    """The scenario with each `file` schedule holding its observations, and the diagnostics of the
    files that cannot be used (such a scenario is never run)."""
    if not any(sched.file is not None for sched in s.schedules):
        return s, []
    graph = build(s, s.mission.epoch.et)
    starts = [n.et for n in graph.nodes.values() if n.kind == "initial" and n.et is not None]
    stops = [n.et for n in graph.nodes.values() if n.kind == "terminate" and n.et is not None]
    t0 = s.mission.epoch.et
    span = (min(starts, default=t0), min(stops, default=t0 + s.mission.max_duration))
    diags: list[Diagnostic] = []
    schedules = []
    for sched in s.schedules:
        if sched.file is not None:
            tracked = _observations(sched, policy, span, diags)
            if tracked:
                copy = sched.model_copy()
                copy._tracking = tuple(sorted(tracked))
                sched = copy
        schedules.append(sched)
    return s.model_copy(update={"schedules": schedules}), diags


def _observations(sched: Schedule, policy: FilePolicy, span: tuple[float, float],
                  diags: list[Diagnostic]) -> list[Tracked]:
    where = sched.span_of("file")
    file = sched.file or ""
    got = read_named(policy, file, "TDM", where, "tdm", read_tdm, TdmError, diags)
    if got is None:
        return []
    message = got[0]
    declared = {(m.plugin, getattr(m, "station", None)) for m in sched.measurements}
    problems: list[str] = []
    out: list[Tracked] = []
    for seg in message.segments:
        out.extend(_segment(seg, file, declared, problems))
    outside = [t for t in out if not span[0] - 1e-6 <= t.et <= span[1] + 1e-6]
    if outside:
        problems.append(f"{file}:{outside[0].line}:1: {len(outside)} observation(s) outside the scenario: the "
                        f"first at {et_to_iso(outside[0].et)}, but the scenario runs from {et_to_iso(span[0])} "
                        f"to {et_to_iso(span[1])} (its initial state to its terminate event)")
    if problems:
        n = len(problems)
        first = problems[0].split(": ", 1)[1]
        message_text = f"{file}: {first}" if n == 1 else f"{file}: mis cannot use this TDM ({n} problems)"
        diags.append(Diagnostic(message_text, where, code="tdm", hints=tuple(problems[:20])))
        return []
    if not out:
        diags.append(Diagnostic(f"{file}: no RANGE or DOPPLER_INSTANTANEOUS observations", where, code="tdm"))
    return out


def _segment(seg: Segment, file: str, declared: set[tuple[str, str | None]], problems: list[str]) -> list[Tracked]:
    """The observations of one segment, or [] with its problems noted."""
    def at(key: str) -> str:
        return f"{file}:{seg.where.get(key, seg.line)}:1"

    stations = {st for _, st in declared if st is not None}
    participants = [v for k, v in sorted(seg.meta.items()) if k.startswith("PARTICIPANT_")]
    found = [p for p in participants if p in stations]
    before = len(problems)
    if not found:
        problems.append(f"{at('PARTICIPANT_1')}: no participant of this segment ({', '.join(participants) or 'none'}) "
                        f"is a station the schedule measures with ({', '.join(sorted(stations)) or 'none'})")
    scale = seg.meta.get("TIME_SYSTEM", "")
    if scale not in SCALES:
        problems.append(f"{at('TIME_SYSTEM')}: TIME_SYSTEM {scale[:20] or '(missing)'} is not supported: mis reads "
                        f"{', '.join(SCALES)}")
    units = seg.meta.get("RANGE_UNITS", "km")
    if units not in RANGE_UNITS and any(d.keyword == "RANGE" for d in seg.data):
        problems.append(f"{at('RANGE_UNITS')}: RANGE_UNITS {units[:20]} is not supported: mis reads ranges in km "
                        "(RU and s need the transponder's and the ranging code's constants)")
    if len(problems) > before:
        return []
    station = found[0]
    out = []
    for d in seg.data:
        if d.keyword in IGNORED:
            continue
        kind = KINDS.get(d.keyword)
        if kind is None:
            problems.append(f"{file}:{d.line}:1: {d.keyword} is not read by mis (it reads {', '.join(KINDS)})")
        elif (kind, station) not in declared:
            problems.append(f"{file}:{d.line}:1: {d.keyword} from {station}, but the schedule declares no "
                            f"`{kind} {station}`")
        else:
            try:
                out.append(Tracked(to_et(d.epoch, scale), kind, station, d.value, d.line))
            except EpochError as ex:
                problems.append(f"{file}:{d.line}:1: {ex}")
        if len(problems) > before + 5:
            break
    return out if len(problems) == before else []

