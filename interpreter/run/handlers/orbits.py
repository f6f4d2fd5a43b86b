"""Orbit insertion and trims about a body (STEAP INSERS/COPINS/NONINS, MAESTRO's solid retro and
trims, raeb-maestro §1.2, §1.4, §1.7 and appendices B, D, E).

Both are decisions: they compute, on the osculating conic about the body, what to fire and
when, and schedule the firings as burn nodes of the event graph (an insertion decision
schedules its execution). Trims are closed loop: each scheduled burn computes its impulse from
the state it meets (an apsis change, a plane change, a circularisation), so that perturbations
between the decision and the firing do not go uncorrected. States handed to the stdlib here
are relative to the body, in its IAU equatorial frame (the frame of a lunar orbit's
inclination).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.run.context import Failure, RunContext, body_frame_state
from mis.interpreter.frontend.graph import Node
from mis.interpreter.run.handlers.burns import engine_isp, schedule_burn, solid_dv
from mis.interpreter.frontend.model.scenario import InsertionEvent, OrbitTarget, TrimEvent
from mis.stdlib import conics, frames, insertion, trims
from mis.stdlib.kepler import kepler_step
from mis.stdlib.timescales import et_to_iso


def desired_orbit(o: OrbitTarget) -> tuple[float, float]:
    """(a, e) of the target orbit: a circle of `radius`, or the given a and e."""
    if o.shape == "circular":
        if o.radius is None and o.a is None:
            raise Failure("a circular target orbit needs its radius", None)
        return float(o.radius if o.radius is not None else o.a), 0.0
    if o.a is None or o.e is None:
        raise Failure("an elliptic target orbit needs a and e", None)
    return float(o.a), float(o.e)


def _elements_record(el: conics.Elements, body: str) -> dict[str, Any]:
    return {"center": body, "a_km": float(el.a), "e": float(el.e), "i_deg": math.degrees(el.i),
            "rp_km": float(el.rp), "ra_km": float(el.ra) if math.isfinite(el.ra) else None}


# ---- insertion -----------------------------------------------------------------------------------


def handle_insertion(ctx: RunContext, node: Node) -> dict[str, Any]:
    """The decision: the firing time and ΔV, and the execution scheduled at that time."""
    e: InsertionEvent = node.event  # type: ignore[assignment]
    v = ctx.vehicle
    body = e.orbit.center if e.orbit is not None else ctx.central_body(v.x, v.et)
    mu = ctx.env.gm(body)
    x, rot = body_frame_state(ctx, body, v.et, v.x)
    if conics.cartesian_to_keplerian(x, mu).e <= 1.0:
        raise Failure(f"insertion '{e.name}': the approach to {body} is not hyperbolic", v.et, e.name)
    sc = ctx.scenario.vehicle(e.vehicle)
    r_d, i_d = _orbit_radius_inclination(e.orbit)
    burn: dict[str, Any]
    if e.motor is not None:
        dv, burn = solid_dv(sc, e.motor, v.mass)
        firing = _retro(e, mu, x, v.et, dv, r_d, i_d)
        t_fire, dv_body, after = firing.t, firing.dv, firing.elements
        strategy = firing.strategy
    else:
        if e.orbit is None:
            raise Failure(f"insertion '{e.name}' with an engine needs the target `orbit`", v.et, e.name)
        ins = _impulsive(e, mu, x, v.et)
        if not ins.feasible:
            raise Failure(f"insertion '{e.name}': {ins.reason}", v.et, e.name)
        t_fire, dv_body, after, strategy = ins.t, ins.dv, ins.elements, e.strategy
        burn = {"isp": engine_isp(sc, e.engine)}
    dv_icrf = rot.T @ dv_body
    # the conic's firing time can fall just before the decision (the osculating periapsis of an
    # n-body approach is not the integrated one): the burn cannot fire in the past, so it fires now
    late = max(0.0, v.et - t_fire)
    t_fire = max(t_fire, v.et)
    schedule_burn(ctx, node, "execute", t_fire, dv_icrf, attitude=strategy, **burn)
    ra, dec = insertion.ra_dec(dv_body)
    out: dict[str, Any] = {
        "strategy": strategy, "execute_et": t_fire, "execute_utc": et_to_iso(t_fire),
        "delay_s": t_fire - v.et, "dv_planned_m_s": float(np.linalg.norm(dv_body) * 1e3),
        "attitude": {"frame": f"{body.upper()}_EQUATORIAL", "ra_deg": math.degrees(ra), "dec_deg": math.degrees(dec)},
        "predicted_orbit": _elements_record(after, body) if after is not None else None,
    }
    if late > 0.0:
        out["fired_late_s"] = late
    if r_d is not None and i_d is not None and after is not None and after.e < 1.0:
        x_after = conics.keplerian_to_cartesian(after, mu)
        cost = trims.trim_cost(mu, x_after, r_d, i_d)
        out["predicted_trim_m_s"] = cost.total * 1e3
    return out


def _orbit_radius_inclination(o: OrbitTarget | None) -> tuple[float | None, float | None]:
    if o is None:
        return None, None
    r = o.radius if o.radius is not None else o.a
    return (float(r) if r is not None else None), (float(o.inclination) if o.inclination is not None else None)


def _retro(e: InsertionEvent, mu: float, x: np.ndarray, t: float, dv: float, r_d: float | None,
           i_d: float | None) -> insertion.RetroFiring:
    """MAESTRO's solid-retro strategies on the approach hyperbola, by name (`RETRO_STRATEGIES`)."""
    solve = RETRO_STRATEGIES.get(e.strategy)
    if solve is None:
        raise Failure(f"strategy '{e.strategy}' is for an engine, not a solid motor", t, e.name)
    try:
        return solve(e, mu, x, t, dv, r_d, i_d)
    except ValueError as exc:
        raise Failure(f"insertion '{e.name}': {exc}", t, e.name) from None


def _targeted(solve):
    """A strategy that needs the target orbit's radius and inclination."""
    def run(e: InsertionEvent, mu: float, x: np.ndarray, t: float, dv: float, r_d, i_d) -> insertion.RetroFiring:
        if r_d is None or i_d is None:
            raise Failure(f"strategy '{e.strategy}' needs the target orbit's radius and inclination", t, e.name)
        return solve(e, mu, x, t, dv, r_d, i_d)
    return run


RETRO_STRATEGIES = {
    "anti_velocity": lambda e, mu, x, t, dv, r_d, i_d: insertion.retro_at_periapsis(mu, x, t, dv),
    "out_of_plane": lambda e, mu, x, t, dv, r_d, i_d: insertion.retro_out_of_plane(mu, x, t, dv, i_d),
    "in_plane": _targeted(lambda e, mu, x, t, dv, r_d, i_d: insertion.retro_in_plane_at_radius(
        mu, x, t, dv, r_d, i_d=i_d)),
    "optimized": _targeted(lambda e, mu, x, t, dv, r_d, i_d: insertion.optimise_retro(mu, x, t, dv, r_d, i_d)),
    "fixed_attitude": _targeted(lambda e, mu, x, t, dv, r_d, i_d: insertion.retro_fixed_attitude(
        mu, x, t, dv, e.attitude[0], e.attitude[1], r_d, i_d)),
}


def _impulsive(e: InsertionEvent, mu: float, x: np.ndarray, t: float) -> insertion.Insertion:
    """COPINS (coplanar: a, e, periapsis shift) or NONINS (nonplanar: a, e, i, Ω, ω)."""
    a, ecc = desired_orbit(e.orbit)
    o = e.orbit
    if e.strategy == "nonplanar":
        if o.inclination is None:
            raise Failure("a nonplanar insertion needs the target inclination", t, e.name)
        return insertion.nonplanar_insertion(x, mu, a, ecc, o.inclination, o.raan or 0.0, o.argp or 0.0, t)
    if e.strategy != "coplanar":
        raise Failure(f"strategy '{e.strategy}' is for a solid motor; an engine uses coplanar or nonplanar",
                      t, e.name)
    return insertion.coplanar_insertion(x, mu, a, ecc, o.argp or 0.0, t)


# ---- trims ---------------------------------------------------------------------------------------


def handle_trim(ctx: RunContext, node: Node) -> dict[str, Any]:
    e: TrimEvent = node.event  # type: ignore[assignment]
    v, body = ctx.vehicle, e.orbit.center
    mu = ctx.env.gm(body)
    r_d, i_d = _orbit_radius_inclination(e.orbit)
    if r_d is None or i_d is None or e.orbit.shape != "circular":
        raise Failure(f"trim '{e.name}' targets a circular orbit: give its radius and inclination", v.et, e.name)
    x, rot = body_frame_state(ctx, body, v.et, v.x)
    el = conics.cartesian_to_keplerian(x, mu)
    if el.e >= 1.0:
        raise Failure(f"trim '{e.name}': the orbit about {body} is not closed (e = {el.e:.3f})", v.et, e.name)
    isp = engine_isp(ctx.scenario.vehicle(e.vehicle), e.engine)
    cost = trims.trim_cost(mu, x, r_d, i_d, m0=v.mass, isp=isp)
    out: dict[str, Any] = {"method": e.method, "predicted_dv_m_s": cost.total * 1e3,
                           "maestro_trim": {"dv1_m_s": cost.dv1 * 1e3, "dv2_m_s": cost.dv2 * 1e3,
                                            "dv3_m_s": cost.dv3 * 1e3, "case": cost.case}}
    common = {"isp": isp, "body": body, "radius": r_d, "inclination": i_d}
    if e.method == "hohmann_plane_change":
        plan = _hohmann_plan(mu, x, v.et, r_d, i_d)
        for label, t, recipe in plan:
            schedule_burn(ctx, node, label, t, np.zeros(3), recipe=recipe, attitude=recipe, **common)
        out["burns"] = [{"name": f"{node.name}_{label}", "utc": et_to_iso(t), "recipe": r} for label, t, r in plan]
    elif e.method == "sun":  # §1.7 step 11: the departure point searched over the whole orbit
        try:
            sun = trims.sun_transfer_best(mu, x, r_d, i_d)
        except ValueError as err:
            raise Failure(f"trim '{e.name}': {err}", v.et, e.name) from None
        t1 = v.et + sun.dt_depart
        schedule_burn(ctx, node, "depart", t1, rot.T @ sun.dv1_vec, recipe="sun", attitude="sun", **common)
        schedule_burn(ctx, node, "arrive", t1 + sun.tof, np.zeros(3), recipe="circular_in_plane", **common)
        out["sun"] = {"dv1_m_s": sun.dv1 * 1e3, "dv2_m_s": sun.dv2 * 1e3, "tof_s": sun.tof,
                      "depart_utc": et_to_iso(t1), "depart_after_s": sun.dt_depart}
    else:  # targeted in the propagator's force model, about the body, from Sun's best departure point
        prop = ctx.propagator_about(body)
        rel = ctx.shift(v.x, v.et, ctx.propagator.center, body)
        try:
            res = trims.targeted_circular_trim(prop, v.et, rel, r_d, i_d, mu=mu, pole=frames.pole(body, v.et),
                                               depart="best")
        except ValueError as err:
            raise Failure(f"trim '{e.name}': {err}", v.et, e.name) from None
        if not res.result.converged:
            raise Failure(f"trim '{e.name}' targeting did not converge: {res.result.reason}", v.et, e.name)
        schedule_burn(ctx, node, "depart", res.t1, res.dv1, attitude="targeted", isp=isp)
        schedule_burn(ctx, node, "arrive", res.t2, res.dv2, attitude="targeted", isp=isp)
        out["targeted"] = {"dv_m_s": res.total * 1e3, "depart_utc": et_to_iso(res.t1), "arrive_utc": et_to_iso(res.t2)}
    return out


def _time_to(mu: float, x: np.ndarray, t: float, nu: float) -> tuple[float, np.ndarray]:
    """The next epoch (now or later) at true anomaly nu on the ellipse through (t, x), and the state."""
    el = conics.cartesian_to_keplerian(x, mu)
    dt = conics.time_since_periapsis(conics.Elements(el.a, el.e, el.i, el.raan, el.argp, nu), mu) \
        - conics.time_since_periapsis(el, mu)
    dt %= el.period(mu)
    r, v = kepler_step(mu, x[:3], x[3:], dt)
    return t + dt, np.concatenate([r, v])


def _hohmann_plan(mu: float, x: np.ndarray, t: float, r_d: float, i_d: float) -> list[tuple[str, float, str]]:
    """MAESTRO's trim as three firings (§1.4, §2.7): an apsis change at the first apsis to reach,
    the plane change at the larger-radius node of the intermediate orbit, the circularisation at
    the apsis of radius r_d. Epochs on the osculating conics."""
    el = conics.cartesian_to_keplerian(x, mu)
    case1 = el.ra > r_d  # MAESTRO case 1: the first impulse at the apoapsis
    t1, x1 = _time_to(mu, x, t, math.pi if case1 else 0.0)
    r1 = float(np.linalg.norm(x1[:3]))
    v_new = math.sqrt(2.0 * mu * (1.0 / r1 - 1.0 / (r1 + r_d)))
    x1b = x1.copy()
    x1b[3:] *= v_new / float(np.linalg.norm(x1[3:]))
    inter = conics.cartesian_to_keplerian(x1b, mu)
    nodes = [(-inter.argp) % (2 * math.pi), (math.pi - inter.argp) % (2 * math.pi)]
    radius = [inter.p / (1.0 + inter.e * math.cos(nu)) for nu in nodes]
    nu_node = nodes[int(np.argmax(radius))]
    t2, x2 = _time_to(mu, x1b, t1, nu_node)
    nu_target = 0.0 if case1 else math.pi  # the apsis at r_d
    t3, _ = _time_to(mu, x2, t2, nu_target)
    return [("apsis", t1, "apsis"), ("plane", t2, "plane"), ("circularize", t3, "circularize")]
