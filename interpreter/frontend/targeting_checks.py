"""Check-time checks of general targeting blocks (`targeting NAME { vary ...; achieve ... }`):
each control's path names a value the event it names has (a maneuver's `dv` component in its
frame, a finite maneuver's `duration`, a timed event's `at`, an element of an initial state's
representation), no value is varied twice, and no goal reads the block itself. The names
themselves (events, bodies) are resolved by the name checks (interpreter/frontend/load.py), the
units by the lowering. Front end: pure Python; runs in `session.finish` beside physical.check.
"""

from __future__ import annotations

from mis.grammar.diagnostics import Diagnostic, did_you_mean
from mis.interpreter.frontend.model.scenario import Scenario, TargetingEvent
from mis.interpreter.frontend.model.targeting import DV_COMPONENTS, FRAME_COMPONENTS, STATE_ELEMENTS, Control


def _a(kind: str) -> str:
    return ("an " if kind[0] in "aeiou" else "a ") + kind


def _problem(s: Scenario, c: Control) -> tuple[str, tuple[str, ...]] | None:
    """Why the control's path names nothing (a message and the names it could be), or None."""
    e = s.event(c.event)
    if e is None:
        return None  # the name checks report it, with "did you mean"
    head = c.path[0]
    if head in ("dv", "duration") and e.kind != "maneuver":
        return f"'{c.event}' is {_a(e.kind)} event: only a maneuver has a {head} to vary", ()
    if head == "dv":
        own = FRAME_COMPONENTS[e.frame]
        if c.path[1] not in own and c.path[1] not in DV_COMPONENTS:
            return f"'{c.path[1]}' is not an axis of {c.event}'s dv in its frame {e.frame} ({', '.join(own)}, " \
                   "or x, y, z)", own
    if head == "duration" and e.model != "finite":
        return f"'{c.event}' is an {e.model} maneuver: a duration is varied on a `model finite` burn", ()
    if head == "at" and e.time is None:
        return f"'{c.event}' has no time to vary", ()
    if head == "at" and e.time.base == "geometric":
        return f"the time of '{c.event}' is a geometric event: vary the offset of a time written from T0, an " \
               "epoch or another event", ()
    if head == "state":
        if e.kind != "initial":
            return f"'{c.event}' is {_a(e.kind)} event: only an initial state has a state to vary", ()
        rep = e.state.representation
        elements = STATE_ELEMENTS.get(rep, {})
        element = ".".join(c.path[1:])
        if element not in elements:
            return f"'{element}' is not an element of a {rep} state", tuple(elements)
    return None


def check(s: Scenario) -> list[Diagnostic]:
    out: list[Diagnostic] = []
    for e in s.events:
        if not isinstance(e, TargetingEvent) or not e.general:
            continue
        seen: dict[tuple, int] = {}
        for i, c in enumerate(e.vary):
            span = c.span_of("path") or c.span_of() or e.span_of()
            found = _problem(s, c)
            if found is not None:
                message, choices = found
                hint = did_you_mean(c.path[-1], choices) if choices else None
                out.append(Diagnostic(message, span, code="targeting",
                                      hints=(f"did you mean '{hint}'?",) if hint else ()))
            key = (c.event, *c.path)
            if key in seen:
                out.append(Diagnostic(f"'{c.label}' is varied twice", span, code="targeting"))
            seen[key] = i
        for g in [*e.achieve, *e.constraint]:
            if g.event == e.name or g.since == e.name:
                out.append(Diagnostic(f"a goal is read at an event of the mission, not at the block '{e.name}'",
                                      g.span_of("event") or e.span_of(), code="targeting"))
    return out
