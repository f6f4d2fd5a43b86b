"""General targeting blocks (`targeting NAME { vary ...; achieve ...; minimize ... }`): solved
before the run, on the whole mission, by stdlib/correction.py.

One evaluation flies the scenario with the controls set (a nominal run without recorders, up
to the last event the block names) and reads each goal's quantity (stdlib/quantities.py) from
the state just after its event, about its body with the constants in force. The blocks are
solved in file order, each on the scenario the ones before it left, so a later block's goals
may need an earlier one's (the TLI, then the insertion). A converged block leaves the scenario
with its controls' values (and its controls' guesses) set to the solution; the record of each
block (controls, goals, iteration history) is the report of its event in the run.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from mis.interpreter.frontend.model.scenario import Scenario, TargetingEvent
from mis.interpreter.frontend.model.targeting import (
    COSTS,
    DV_COMPONENTS,
    FRAME_COMPONENTS,
    TIME_QUANTITIES,
    Control,
    Cost,
    Goal,
)
from mis.interpreter.run.context import Failure
from mis.interpreter.run.runner import Runner
from mis.stdlib import correction, quantities
from mis.stdlib.bodies import BODIES
from mis.stdlib.ephemeris import EphemerisRangeError
from mis.stdlib.propagators.base import PropagationError

DV_KINDS = ("maneuver", "burn", "midcourse", "targeting")  # records whose dv_m_s is a ΔV flown


# ---- controls: read and write a value of the scenario ------------------------------------------


def _component(e: Any, name: str) -> int:
    frame = getattr(e, "frame", "ICRF")
    return FRAME_COMPONENTS.get(frame, ()).index(name) if name in FRAME_COMPONENTS.get(frame, ()) else DV_COMPONENTS[name]


def get_value(s: Scenario, c: Control) -> float:
    """The value the file gives a control (the default guess)."""
    e = s.event(c.event)
    head = c.path[0]
    if head == "dv":
        return float(e.dv[_component(e, c.path[1])])
    if head == "at":
        return float(e.time.offset)
    if head == "duration":
        if e.duration is None:
            raise Failure(f"vary {c.label}: the maneuver has no `duration` to start from; give a guess",
                          None, c.event)
        return float(e.duration)
    value = getattr(e.state, c.path[1])
    return float(value[DV_COMPONENTS[c.path[2]]]) if len(c.path) == 3 else float(value)


def _with(model: Any, name: str, value: Any) -> Any:
    return model.model_copy(update={name: value})


def set_value(s: Scenario, c: Control, value: float) -> Scenario:
    """The scenario with one control set (the models are copied, the spans kept)."""
    events = list(s.events)
    i = next(k for k, e in enumerate(events) if e.name == c.event)
    e, head = events[i], c.path[0]
    if head == "dv":
        dv = list(e.dv)
        dv[_component(e, c.path[1])] = value
        events[i] = _with(e, "dv", tuple(dv))
    elif head == "at":
        events[i] = _with(e, "time", _with(e.time, "offset", value))
    elif head == "duration":
        events[i] = _with(e, "duration", value)
    elif len(c.path) == 3:
        vec = list(getattr(e.state, c.path[1]))
        vec[DV_COMPONENTS[c.path[2]]] = value
        events[i] = _with(e, "state", _with(e.state, c.path[1], tuple(vec)))
    else:
        events[i] = _with(e, "state", _with(e.state, c.path[1], value))
    return s.model_copy(update={"events": events})


# ---- one flight ---------------------------------------------------------------------------------


class _Enough(Exception):
    """Every event a block needs has been flown."""


class _Probe(Runner):
    """A runner that keeps the state just after the events it is asked about and stops after the last."""

    def __init__(self, ctx: Any, graph: Any, wanted: set[str]):
        super().__init__(ctx, graph, [])
        self.wanted, self.after, self.flown = wanted, {}, []

    def _execute(self, nodes: list) -> None:
        for node in nodes:
            if self._terminated():
                return
            super()._execute([node])
            v = self.ctx.vehicle
            self.flown.append(self.result.events[-1])
            if node.name in self.wanted:
                self.after[node.name] = (v.et, v.x.copy(), v.mass)
            if self.wanted <= set(self.after):
                raise _Enough


@dataclasses.dataclass
class Flight:
    after: dict[str, tuple[float, np.ndarray, float | None]]  # event -> (et, x about the centre, mass)
    events: list[dict[str, Any]]
    center: str
    start_mass: float | None
    ctx: Any

    def quantity(self, quantity: str, body: str | None, since: str | None, event: str) -> float:
        et, x, _ = self.after[event]
        if quantity in TIME_QUANTITIES:
            return et - self.after[since][0]
        env = self.ctx.env
        b = dataclasses.replace(BODIES[body], gm=env.gm(body), radius=env.radius(body))
        try:
            return quantities.value(quantity, self.ctx.shift(x, et, self.center, body), b, et)
        except (ValueError, ArithmeticError) as e:  # a B-plane of an ellipse, say
            raise correction.EvaluationError(f"{quantity}({body}) at {event}: {e}") from None

    def cost(self, c: Cost) -> float:
        if c.quantity == "total_dv":
            return sum(r["dv_m_s"] for r in self.events
                       if r.get("kind") in DV_KINDS and "dv_m_s" in r and r.get("executed", True)) * 1e-3
        if c.quantity == "fuel":
            masses = [m for (_, _, m) in self.after.values() if m is not None]
            if self.start_mass is None or not masses:
                raise correction.EvaluationError("the fuel cost needs a spacecraft with a mass")
            return self.start_mass - min(masses)
        return self.quantity(c.quantity, c.body, c.since, c.event)


def fly(s: Scenario, wanted: set[str]) -> Flight:
    """The scenario flown in nominal mode up to the last of `wanted`; a failed flight is an
    EvaluationError with the run's reason."""
    from mis.interpreter.run import execute

    ctx, graph = execute.context(s, "nominal")
    ctx.targeted = {e.name: {"converged": True, "flown": "with this block's trial controls"}
                    for e in s.events if isinstance(e, TargetingEvent) and e.general}
    probe = _Probe(ctx, graph, wanted)
    try:
        probe._walk()
    except _Enough:
        pass
    except (PropagationError, EphemerisRangeError, Failure) as e:
        raise correction.EvaluationError(str(e)) from None
    missing = wanted - set(probe.after)
    if missing:
        raise correction.EvaluationError(f"the run ended before {', '.join(sorted(missing))}")
    sc = s.vehicle()
    return Flight(probe.after, probe.flown, ctx.propagator.center, sc.mass if sc else None, ctx)


# ---- a block --------------------------------------------------------------------------------------


def _needed(e: TargetingEvent) -> set[str]:
    goals = [*e.achieve, *e.constraint]
    out = {g.event for g in goals} | {g.since for g in goals if g.since}
    if e.minimize is not None:
        if e.minimize.quantity in COSTS:
            out |= {c.event for c in e.vary}
        else:
            out |= {e.minimize.event} | ({e.minimize.since} if e.minimize.since else set())
    return out


def _scales(e: TargetingEvent, u0: np.ndarray) -> np.ndarray:
    """Each control's perturbation: as written, else 1e-6 of its guess (at least 1e-6 mis units)."""
    return np.array([c.perturb if c.perturb is not None else max(1e-6 * abs(u), 1e-6) for c, u in zip(e.vary, u0)])


def _values(flight: Flight, goals: list[Goal]) -> np.ndarray:
    return np.array([flight.quantity(g.quantity, g.body, g.since, g.event) for g in goals])


def solve(s: Scenario, e: TargetingEvent) -> tuple[Scenario, dict[str, Any]]:
    """One block solved on `s`: the scenario with its solution (or `s` when it did not converge)
    and the block's record."""
    u0 = np.array([c.guess if c.guess is not None else get_value(s, c) for c in e.vary])
    h = _scales(e, u0)
    lower, upper = [c.lower for c in e.vary], [c.upper for c in e.vary]
    wanted = _needed(e)

    def flown(u: np.ndarray) -> Flight:
        t = s
        for c, value in zip(e.vary, u):
            t = set_value(t, c, float(value))
        return fly(t, wanted)

    if e.minimize is None:
        goals = list(e.achieve)
        res = correction.differential_correction(
            lambda u: _values(flown(u), goals), u0, [g.value for g in goals], [g.tol for g in goals], h, lower, upper,
            central=e.jacobian == "central", max_iterations=e.max_iterations, max_step=[c.max_step for c in e.vary])
    else:
        goals = list(e.constraint)
        problem = correction.Problem(
            lambda u: (lambda f: (f.cost(e.minimize), _values(f, goals)))(flown(u)),
            np.array([g.value for g in goals]), tuple(g.op for g in goals),
            np.array([g.tol if g.tol is not None else 1.0 for g in goals]))
        res = correction.optimize(problem, u0, h, lower, upper, method=e.method, central=e.jacobian == "central",
                                  max_iterations=e.max_iterations)
    record = _record(e, goals, res)
    if not res.converged:
        return s, record
    out = s
    for c, value in zip(e.vary, res.u):
        out = set_value(out, c, float(value))
    events = [ev.model_copy(update={"vary": [c.model_copy(update={"guess": float(v)}) for c, v in zip(ev.vary, res.u)]})
              if ev.name == e.name else ev for ev in out.events]
    return out.model_copy(update={"events": events}), record


def _record(e: TargetingEvent, goals: list[Goal], res: correction.CorrectionResult) -> dict[str, Any]:
    """The block's report (docs/output.md, "general targeting"): in mis units (km, s, kg, rad)."""
    values = res.values if res.values is not None else [None] * len(goals)
    out: dict[str, Any] = {
        "converged": bool(res.converged), "method": e.method, "iterations": res.iterations,
        "evaluations": res.evaluations,
        "controls": [{"name": c.label, "value": float(u)} for c, u in zip(e.vary, res.u)],
        "goals": [{"name": g.label, "op": g.op, "desired": g.value, "achieved": None if v is None else float(v),
                   "residual": None if v is None else float(v - g.value), "tol": g.tol}
                  for g, v in zip(goals, values)],
        "history": [it.record() for it in res.history],
    }
    if e.minimize is not None:
        out["cost"] = {"name": e.minimize.label, "value": res.cost}
    if not res.converged:
        out["reason"] = res.reason
    return out


def solve_all(s: Scenario) -> tuple[Scenario, dict[str, dict[str, Any]]]:
    """Every general targeting block, in file order; the scenario with their solutions."""
    records: dict[str, dict[str, Any]] = {}
    for e in [e for e in s.events if isinstance(e, TargetingEvent) and e.general]:
        block = s.event(e.name)
        try:
            s, records[e.name] = solve(s, block)
        except Failure as f:  # a control that has no value to start from
            records[e.name] = {"converged": False, "reason": str(f), "history": []}
    return s, records
