"""The `targeting` event (STEAP NOMNAL, KTYP 1): the impulsive ΔV at the vehicle's current
point that meets target conditions at a body, by the targeter of stdlib/targeting.py on the
target functions of stdlib/targets.py (TAROPT stop rules, outer targeting when the SOI is
missed). Non-convergence is a reported result: the run fails there, unless the event is
compute-only (STEAP KWIT).

A general targeting block (`vary`/`achieve`/`minimize`) is solved before the run
(interpreter/run/general_targeting.py); its handler reports the record, and fails the run with the
last residuals when it did not converge."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.run.context import Failure, RunContext, vehicle_elements
from mis.interpreter.frontend.graph import Node
from mis.interpreter.run.handlers.burns import apply_impulse, engine_isp, engine_model
from mis.interpreter.frontend.model.scenario import Target, TargetingEvent
from mis.interpreter.frontend.model.types import TimeSpec
from mis.stdlib import bplane, frames
from mis.stdlib.targeting import TargetResult
from mis.stdlib.targets import FlybyProblem, target_flyby

CONTROLS = {"cartesian": "cartesian", "spherical": "spherical", "injection_time": "cartesian_time"}
# tolerances by the kind of target (km, rad, s, km^2/s^2)
TOLERANCE = {"b_dot_t": 0.1, "b_dot_r": 0.1, "r_ca": 0.1, "inclination": 1e-5, "t_ca": 1.0, "t_si": 1.0,
             "c3": 1e-5, "v_inf": 1e-6}


def static_time(ctx: RunContext, t: TimeSpec) -> float:
    """The epoch of a time known before the run (EventGraph.static_time), else a reported failure."""
    et = ctx.graph.static_time(t)
    if et is not None:
        return et
    raise Failure(f"a target time must be known before the run ({t.describe()})", ctx.vehicle.et)


def desired(ctx: RunContext, target: Target) -> dict[str, float]:
    """STEAP's target codes from the scenario's target block (mis units)."""
    out: dict[str, float] = {}
    for code in ("b_dot_t", "b_dot_r", "r_ca", "inclination", "c3"):
        value = getattr(target, code)
        if value is not None:
            out[code] = float(value)
    if target.t_ca is not None:
        out["t_ca"] = static_time(ctx, target.t_ca)
    if not out:
        raise Failure(f"the target at {target.body} sets no condition (r_ca, inclination, b_dot_t, b_dot_r, "
                      "t_ca or c3)", ctx.vehicle.et)
    return out


def flyby_problem(ctx: RunContext, target: Target, control: str, pole: str = "ecliptic") -> FlybyProblem:
    v, prop, body = ctx.vehicle, ctx.propagator, target.body
    want = desired(ctx, target)
    k = bplane.ecliptic_pole_icrf() if pole == "ecliptic" else frames.pole(body, v.et)
    return FlybyProblem(
        prop, v.et, v.x, body, want, control=CONTROLS[control],
        max_duration=None if {"t_ca", "t_si"} & set(want) else ctx.scenario.mission.max_duration,
        mu=ctx.env.gm(body), soi=ctx.env.soi(body), pole=k, equator_pole=frames.pole(body, v.et),
        body_state=ctx.body_state,
        stop_at="ca" if target.evaluate_at == "closest_approach" else "soi",
    )


def targeting_record(problem: FlybyProblem, res: TargetResult) -> dict[str, Any]:
    """Iterations, the achieved targets in the contract's units, and the reason if it failed."""
    achieved = {}
    if res.achieved is not None and np.all(np.isfinite(res.residual)):
        for name, value in zip(problem.residual_names, np.asarray(res.achieved).ravel(), strict=False):
            achieved[name] = _unit_value(name, float(value))
    out: dict[str, Any] = {"converged": bool(res.converged), "iterations": int(res.iterations),
                           "evaluations": int(res.evaluations), "method": res.method, "achieved": achieved}
    if not res.converged:
        out["reason"] = res.reason
    return out


def _unit_value(name: str, value: float) -> float:
    return math.degrees(value) if name == "inclination" else value


def handle_targeting(ctx: RunContext, node: Node) -> dict[str, Any]:
    e: TargetingEvent = node.event  # type: ignore[assignment]
    if e.general:  # solved before the run (interpreter/run/general_targeting.py): its report
        record = ctx.targeted.get(e.name, {"converged": False, "reason": "not solved before the run"})
        out = {"targeting": record}
        if not record["converged"]:
            last = "; ".join(f"{g['name']} {g['residual']:+.6g}" for g in record.get("goals", [])
                             if g.get("residual") is not None)
            raise Failure(f"targeting '{e.name}' did not converge: {record['reason']}"
                          + (f" (last residuals, km s kg rad: {last})" if last else ""), ctx.vehicle.et, e.name, out)
        return out
    problem = flyby_problem(ctx, e.target, e.controls, e.pole)
    tol = [TOLERANCE.get(name, 1e-3) for name in problem.residual_names]
    res = target_flyby(problem, tol=tol, method=e.method, max_iterations=e.max_iterations, dv_max=e.dv_max)
    out = {"targeting": targeting_record(problem, res)}
    if not res.converged:
        if e.compute_only:
            return out
        raise Failure(f"targeting '{e.name}' did not converge: {res.reason}", ctx.vehicle.et, e.name)
    t, x = problem.initial_state(res.u)
    dv = x[3:] - ctx.vehicle.x[3:]
    if e.compute_only:
        out.update(dv_km_s=[float(c) for c in dv], dv_m_s=float(np.linalg.norm(dv) * 1e3), executed=False)
        return out
    if t != ctx.vehicle.et:  # the injection-time control moved the departure
        if any(ctx.graph.nodes[n].kind != "initial" for n in ctx.done):
            raise Failure("the injection-time control moves the initial state: use it only in a targeting "
                          "event at the initial state's epoch", ctx.vehicle.et, e.name)
        ctx.vehicle.et, ctx.vehicle.x = t, x - np.concatenate([np.zeros(3), dv])
    sc = ctx.scenario.vehicle(e.vehicle)
    out.update(apply_impulse(ctx, dv, isp=engine_isp(sc, e.engine), engine=engine_model(sc, e.engine)))
    out["elements"] = vehicle_elements(ctx, ctx.vehicle)
    return out
