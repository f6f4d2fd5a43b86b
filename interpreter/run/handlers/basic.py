"""Handlers of the basic event kinds: initial state, impulsive maneuver, prediction, termination."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.run.context import (
    Failure,
    RunContext,
    Vehicle,
    bplane_record,
    bplane_sigmas,
    crossing_projection,
    vehicle_elements,
)
from mis.interpreter.frontend.graph import Node
from mis.interpreter.run.handlers.burns import apply_impulse, engine_isp, engine_model
from mis.interpreter.frontend.model.scenario import (
    CartesianState,
    EigenEvent,
    InitialEvent,
    InjectionState,
    KeplerianState,
    ManeuverEvent,
    PredictEvent,
)
from mis.interpreter.frontend.model.types import TimeSpec
from mis.stdlib import bplane, conics, frames, injection, reports
from mis.stdlib.burns import (
    G0,
    Engine,
    coast,
    equivalent_finite_burn,
    execute_pulse_train,
    finite_burn,
    pulse_train,
)
from mis.stdlib.propagators.base import EventSpec
from mis.stdlib.timescales import et_to_iso


def initial_state(ctx: RunContext, e: InitialEvent, et: float) -> np.ndarray:
    """The state of an initial event at `et`, relative to the propagator's centre: solved before
    the run (a zero iterate), else as written."""
    solved = ctx.solved.get(e.name)
    if solved is not None:
        return ctx.shift(solved.x, et, "Earth", ctx.propagator.center)
    return _written_state(ctx, e, et)


def _written_state(ctx: RunContext, e: InitialEvent, et: float) -> np.ndarray:
    s = e.state
    mu = ctx.env.gm(s.center)
    if isinstance(s, CartesianState):
        x = np.array([*s.r, *s.v], dtype=float)
    elif isinstance(s, KeplerianState):
        x = conics.keplerian_to_cartesian(conics.Elements(s.a, s.e, s.i, s.raan, s.argp, s.nu), mu)
    elif isinstance(s, InjectionState):
        x = injection.injection_to_cartesian(injection.Injection(s.r, s.dec, s.ra, s.v, s.fpa, s.azimuth))
    else:  # pragma: no cover - the model admits no other representation
        raise TypeError(type(s))
    if s.frame == "ECLIPJ2000":
        rot = frames.ecliptic_j2000().T  # ecliptic -> ICRF
        x = np.concatenate([rot @ x[:3], rot @ x[3:]])
    radius = ctx.env.radius(s.center)
    if np.linalg.norm(x[:3]) <= radius:
        raise Failure(f"the initial state is inside {s.center}: r = {np.linalg.norm(x[:3]):.1f} km "
                      f"<= radius {radius:.1f} km", et, e.name)
    return ctx.shift(x, et, s.center, ctx.propagator.center)


def handle_initial(ctx: RunContext, node: Node) -> dict[str, Any]:
    e: InitialEvent = node.event  # type: ignore[assignment]
    v = ctx.vehicle
    v.et = node.et if node.et is not None else ctx.t_start
    solved = ctx.solved.get(e.name)
    v.x = initial_state(ctx, e, v.et)
    if e.mass is not None:
        v.mass = e.mass
    p0 = np.array(e.covariance.matrix()) if e.covariance is not None else None
    v.x, layers = ctx.strategy.initial(v.et, v.x, p0)  # od mode: the estimate from the tracking data
    out: dict[str, Any] = {"mass_kg": v.mass, "elements": vehicle_elements(ctx, v)}
    if solved is not None:
        out.update(solved.record)
    out.update(layers)
    return out


def _maneuver_axes(ctx: RunContext, v: Vehicle, frame: str) -> np.ndarray:
    """Columns: the maneuver frame's unit vectors in ICRF."""
    if frame == "ICRF":
        return np.eye(3)
    body = ctx.central_body(v.x, v.et)
    rel = ctx.shift(v.x, v.et, ctx.propagator.center, body)
    r, vel = rel[:3], rel[3:]
    h = np.cross(r, vel)
    if frame == "VNC":
        vh = vel / np.linalg.norm(vel)
        n = h / np.linalg.norm(h)
        return np.column_stack([vh, n, np.cross(vh, n)])
    rh = r / np.linalg.norm(r)
    n = h / np.linalg.norm(h)
    return np.column_stack([rh, np.cross(n, rh), n])  # RTN


def handle_maneuver(ctx: RunContext, node: Node) -> dict[str, Any]:
    """A given ΔV: impulsive (STEAP (4.59)), finite, impulse-equivalent finite, or a pulse train."""
    e: ManeuverEvent = node.event  # type: ignore[assignment]
    v = ctx.vehicle
    dv = _maneuver_axes(ctx, v, e.frame) @ np.array(e.dv, dtype=float)
    sc = ctx.scenario.vehicle(e.vehicle)
    isp, engine = engine_isp(sc, e.engine), engine_model(sc, e.engine)
    if e.model == "impulsive":
        out = apply_impulse(ctx, dv, isp=isp, engine=engine)
    elif e.model == "pulse_train":
        out = _pulse_train(ctx, e, dv)
    else:
        out = _finite(ctx, e, dv, engine)
    out["elements"] = vehicle_elements(ctx, v)
    return out


def _finite(ctx: RunContext, e: ManeuverEvent, dv: np.ndarray, engine: Engine | None) -> dict[str, Any]:
    """A finite burn along the fixed inertial direction of dv (MAESTRO IBURN = 1), with mass depletion."""
    v = ctx.vehicle
    if engine is None or v.mass is None:
        raise Failure(f"a {e.model} burn needs an engine with a thrust or flow profile and a vehicle mass",
                      v.et, e.name)
    accel = getattr(ctx.propagator, "acceleration", None)
    if accel is None:
        raise Failure(f"a {e.model} burn needs a numerical propagator (nbody)", v.et, e.name)
    m0, size = v.mass, float(np.linalg.norm(dv))
    if e.model == "finite":
        t_b = e.duration if e.duration is not None else engine.burn_time(m0, size)
        burn = finite_burn(accel, v.et, v.x, m0, engine, dv, t_b)
        t1, x1, fuel, direction, t_ign = burn.t1, burn.x1, burn.fuel, burn.direction, v.et
    else:
        eq = equivalent_finite_burn(accel, v.et, v.x, m0, engine, dv)
        if not eq.result.converged:
            raise Failure(f"no finite burn equivalent to the impulse of '{e.name}': {eq.result.reason}", v.et, e.name)
        t_ign = eq.t_ignition
        x_ign = coast(accel, v.et, v.x, t_ign)
        burn = finite_burn(accel, t_ign, x_ign, m0, engine, eq.direction, eq.duration)
        t1, x1, fuel, direction, t_b = burn.t1, burn.x1, burn.fuel, burn.direction, eq.duration
    v.et, v.x, v.mass = t1, x1, m0 - fuel
    if e.duration is not None:  # the ideal ΔV of the burn flown, by the rocket equation
        size = engine.isp * G0 * math.log(m0 / (m0 - fuel))
    ra, dec = math.atan2(direction[1], direction[0]), math.asin(float(np.clip(direction[2], -1, 1)))
    return {"dv_km_s": [float(c) for c in dv], "dv_m_s": size * 1e3, "fuel_kg": float(fuel), "burn_s": float(t_b),
            "ignition_utc": et_to_iso(t_ign), "burnout_utc": et_to_iso(t1), "mass_kg": v.mass,
            "attitude": {"frame": "ICRF", "ra_deg": math.degrees(ra), "dec_deg": math.degrees(dec)}}


def _pulse_train(ctx: RunContext, e: ManeuverEvent, dv: np.ndarray) -> dict[str, Any]:
    """STEAP's pulse train centred on the event's epoch (4.60)-(4.70); the vehicle ends at the last pulse."""
    v = ctx.vehicle
    if e.pulse is None or v.mass is None:
        raise Failure("a pulse_train maneuver needs `pulse { thrust; duration; spacing }` and a vehicle mass",
                      v.et, e.name)
    train = pulse_train(e.pulse.thrust, v.mass, e.pulse.duration, e.pulse.spacing, dv, v.et)
    if train.duration > 0 and any(ctx.graph.nodes[n].kind != "initial" and ctx.graph.nodes[n].et is not None
                                  and ctx.graph.nodes[n].et > v.et - train.duration / 2 for n in ctx.done
                                  if n != e.name):
        raise Failure("the pulse train would start before an event already executed", v.et, e.name)
    t1, x1 = execute_pulse_train(ctx.propagator, v.x, train)
    v.et, v.x = t1, x1
    return {"dv_km_s": [float(c) for c in dv], "dv_m_s": float(np.linalg.norm(dv) * 1e3),
            "pulses": int(train.n_pulses), "burn_s": float(train.duration),
            "first_pulse_utc": et_to_iso(float(train.times()[0])), "last_pulse_utc": et_to_iso(t1)}


def _predicted(ctx: RunContext, when: TimeSpec | None) -> tuple[float, np.ndarray, np.ndarray]:
    """Epoch, state and STM Φ(t, now) of the vehicle at `when` (default now), propagating
    without changing it."""
    v = ctx.vehicle
    if when is None:
        return v.et, v.x, np.eye(6)
    if when.base == "geometric":
        value = ctx.env.radius(when.body) + when.altitude if when.altitude is not None else None
        spec = EventSpec(when.geometric, when.body, terminal=True, value=value)
        t, x, phi = coast_to_event(ctx, v.et, v.x, spec, when.describe(), stm=True)
        t_hit = t + when.offset
        x_hit, phi_hit = _coast(ctx, t, x, t_hit)
        return t_hit, x_hit, phi_hit @ phi
    if when.base == "T0":
        t = ctx.scenario.mission.epoch.et + when.offset
    elif when.base == "epoch":
        t = when.epoch.et + when.offset
    else:
        raise Failure(f"predicting to another event's time ({when.describe()}) is not supported; "
                      "give a time or a geometric event", v.et)
    x1, phi = _coast(ctx, v.et, v.x, t)
    return t, x1, phi


def coast_to_event(ctx: RunContext, t: float, x: np.ndarray, spec: EventSpec, what: str, *,
                   stm: bool = False) -> tuple[float, np.ndarray, np.ndarray]:
    """The first occurrence of the geometric event `spec` (what: its name in messages) from (t, x),
    in the mission's propagator, without changing the vehicle: its epoch, state and (with `stm`) the
    STM to it. An impact first, or no occurrence within the mission's max_duration, is a Failure."""
    phi, limit = np.eye(6), ctx.t_start + ctx.scenario.mission.max_duration
    while t < limit:
        arc = ctx.propagator.propagate(t, x, min(t + 5 * 86400.0, limit), stm=stm, events=[spec])
        if stm:
            phi = arc.stm @ phi
        if arc.stopped_by is not None and arc.stopped_by.spec.kind == spec.kind:
            return arc.t1, arc.x1, phi
        if arc.stopped_by is not None:  # an impact first
            raise Failure(f"impact on {arc.stopped_by.spec.body} before {what}", arc.t1)
        t, x = arc.t1, arc.x1
    raise Failure(f"{what} not reached within the mission's max_duration", t)


def _coast(ctx: RunContext, t0: float, x0: np.ndarray, t1: float) -> tuple[np.ndarray, np.ndarray]:
    if t1 == t0:
        return x0, np.eye(6)
    arc = ctx.propagator.propagate(t0, x0, t1, stm=True)
    if arc.stopped_by is not None and arc.t1 != t1:
        raise Failure(f"impact on {arc.stopped_by.spec.body} before the predicted epoch", arc.t1)
    return arc.x1, arc.stm


def handle_predict(ctx: RunContext, node: Node) -> dict[str, Any]:
    """Where the vehicle will be at `to` (default: now), without changing it: its elements and,
    for a hyperbolic approach, the B-plane (STEAP prediction event, IMPACT)."""
    e: PredictEvent = node.event  # type: ignore[assignment]
    et, x, phi = _predicted(ctx, e.to)
    geometric = next((t.body for t in (e.to, e.time) if t is not None and t.base == "geometric"), None)
    body = e.body or geometric or ctx.central_body(x, et)
    shadow = Vehicle(ctx.vehicle.name, et, x, ctx.vehicle.mass)
    out: dict[str, Any] = {"to_et": et, "to_utc": et_to_iso(et), "elements": vehicle_elements(ctx, shadow, body)}
    record = bplane_record(ctx, body, et, x, e.pole)
    out["bplane"] = record
    if record is None:
        out["note"] = f"the motion relative to {body} is not hyperbolic: no B-plane"
    crossing = _sphere_crossing(e)
    if record is not None:  # in a sample, the actual trajectory there too
        flown = _actual_record(ctx, e, body, et, crossing)
        if flown is not None:
            out["bplane_actual"] = flown
            out["bplane_delivery_error"] = {q: flown[q] - record[q] for q in BPLANE_ERRORS}
    nav = ctx.strategy.covariance()
    if nav is not None:
        v = ctx.vehicle
        pk_a, pc_a, thetas = nav.predicted_full(phi, v.et, v.x, et)
        pk, pc = pk_a[:6, :6], pc_a[:6, :6]
        out["covariance"] = {**nav.state_sigmas(pk), "control": nav.state_sigmas(pc)}
        actual = nav.actual if nav.actual is not None and nav.actual.started else None
        if actual is not None:  # STEAP §8.2.2: a prediction propagates the actual moments too
            p_actual, mean = nav.predicted_actual(phi, v.et, v.x, et, thetas)
            out["covariance"]["actual"] = actual.sigmas(p_actual, mean)
        if record is not None:  # the B-plane of the state relative to the body (its ephemeris may be uncertain)
            center = ctx.propagator.center
            pk_rel, pc_rel = (nav.relative(p, body, center, et) for p in (pk_a, pc_a))
            pi = crossing_projection(ctx, body, et, x) if crossing else np.eye(6)  # at the deviated crossing
            pk_rel, pc_rel = pi @ pk_rel @ pi.T, pi @ pc_rel @ pi.T
            record.update(bplane_sigmas(ctx, body, et, x, e.pole, pk_rel))
            record["control"] = bplane_sigmas(ctx, body, et, x, e.pole, pc_rel)
            if actual is not None:
                p_rel, mean_rel = nav.predicted_actual(phi, v.et, v.x, et, thetas, (body, center))
                record["actual"] = actual_bplane(ctx, body, et, x, e.pole, pi @ p_rel @ pi.T, pi @ mean_rel)
    return out


BPLANE_ERRORS = ("bdt_km", "bdr_km", "ltof_s", "c3_km2_s2", "v_inf_km_s")


def _sphere_crossing(e: PredictEvent) -> bool:
    """Whether the prediction is taken where the trajectory crosses a sphere (SOI entry or exit, no
    offset): then a deviated trajectory is compared where it crosses, not at the nominal's epoch."""
    when = e.to if e.to is not None else e.time
    return (when is not None and when.base == "geometric" and when.geometric in ("soi_entry", "soi_exit")
            and when.altitude is None and when.offset == 0.0)


def _actual_record(ctx: RunContext, e: PredictEvent, body: str, et: float,
                   crossing: bool) -> dict[str, Any] | None:
    """The B-plane of the sample's actual state (the actual world's dynamics from now), at the epoch of
    the prediction, or, for a sphere crossing, where the actual trajectory itself crosses the sphere
    (Newton on |r| − R along the actual propagator)."""
    now = ctx.strategy.actual_now()
    if now is None:  # no actual world outside a sample
        return None
    xa, prop = now
    t = ctx.vehicle.et
    if et != t:
        arc = prop.propagate(t, xa, et)
        if arc.t1 != et:
            return None
        t, xa = et, arc.x1
    if crossing:
        radius = ctx.env.soi(body)
        for _ in range(4):
            rel = ctx.shift(xa, t, prop.center, body)
            rn = float(np.linalg.norm(rel[:3]))
            dt = -(rn - radius) / float(rel[:3] @ rel[3:] / rn)
            if abs(dt) < 1e-4:
                break
            xa = prop.propagate(t, xa, t + dt).x1
            t += dt
    return bplane_record(ctx, body, t, xa, e.pole)


def actual_bplane(ctx: RunContext, body: str, et: float, x: np.ndarray, pole: str, p_actual: np.ndarray,
                  mean: np.ndarray) -> dict[str, Any]:
    """The B-plane of the actual second moment (its root-mean-square sigmas and ellipse) and the mean
    error of B·T, B·R, LTOF and C3 (J E[x̃] with the analytic Jacobian)."""
    rel = ctx.shift(x, et, ctx.propagator.center, body)
    k = bplane.ecliptic_pole_icrf() if pole == "ecliptic" else frames.pole(body, et)
    _, jac = bplane.bplane_jacobian(rel, ctx.env.gm(body), k)
    m = jac @ mean
    return {**bplane_sigmas(ctx, body, et, x, pole, p_actual), "mean_bdt_km": float(m[0]),
            "mean_bdr_km": float(m[1]), "mean_ltof_s": float(m[2]), "mean_c3_km2_s2": float(m[3])}


def handle_eigen(ctx: RunContext, node: Node) -> dict[str, Any]:
    """Eigenvector event (STEAP §5.6, JACOBI/HYELS): principal axes and the k-sigma ellipsoids of the
    position and velocity knowledge (and, under `control`, of the control covariance)."""
    e: EigenEvent = node.event  # type: ignore[assignment]
    nav = ctx.strategy.covariance()
    if nav is None:
        raise Failure(f"eigen '{e.name}' needs covariance mode and an initial covariance", ctx.vehicle.et, e.name)

    def ellipsoids(p: np.ndarray) -> dict[str, Any]:
        pos, vel = reports.eigen_report(p)
        return {f"{name}": {"sigma": [float(c) for c in ell.sigma], "semi_axes": [float(c) for c in ell.semi_axes(e.sigma)],
                            "axes_icrf": np.asarray(ell.axes).T.tolist()}
                for name, ell in (("position_km", pos), ("velocity_km_s", vel))}

    out = {"sigma_level": e.sigma, "knowledge": ellipsoids(nav.knowledge()[:6, :6]),
           "control": ellipsoids(np.asarray(nav.p_control)[:6, :6])}
    if nav.actual is not None and nav.actual.started:  # STEAP §8.2.2: of the actual moments too
        out["actual"] = {**ellipsoids(nav.actual.moment()[:6, :6]), **nav.actual.sigmas()}
    return out


def handle_quasi_linear(ctx: RunContext, node: Node) -> dict[str, Any]:
    """SIMUL's quasi-linear event (6.14): the most recent nominal re-centred on the estimate."""
    v = ctx.vehicle
    out = ctx.strategy.recenter()
    if out:
        v.x = v.x + np.array(out["shift_km"] + out["shift_km_s"])
    return out


def handle_terminate(ctx: RunContext, node: Node) -> dict[str, Any]:
    out: dict[str, Any] = {"elements": vehicle_elements(ctx, ctx.vehicle)}
    out.update(ctx.strategy.report(ctx.vehicle.x))
    return out
