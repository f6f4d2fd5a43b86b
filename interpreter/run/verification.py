"""Burn verification, MAESTRO's mode 5 (raeb-maestro §1.5, §3.5 "Verification"): a burn flown as a
finite burn (MAESTRO IBURN = 1: the ideal ΔV's propellant from the rocket equation, its burn time
t_b = f(δw) from the engine's flow, thrust along the fixed inertial attitude, mass depletion
integrated; raeb-maestro §2.1) from ignition at the event's epoch, beside the run, to

* the doppler analysis of the burn: thrust, mass and each station's range rate (the velocity away
  from it) and doppler shift against time since ignition, with the station's visibility;
* the station coverage at ignition: local mean time, elevation, azimuth;
* the target summary: burn time, attitude (RA, Dec), spin-axis/Sun angle at ignition, and at the
  stop the closest approach's time, radius and inclination to the target's equator (`stop
  closest_approach`) or the elements at burnout (`stop burnout`), each beside the same of the
  impulse the run assumed, and their differences (the check MAESTRO makes: "differences show up
  if an impulsive burn was assumed in one run and a finite burn in the other").

For a `maneuver` with `model finite` the verification's burn is the burn flown. Otherwise the run
goes on with the event's own model (an impulse for a midcourse or a trim's burn)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.frontend.graph import Node
from mis.interpreter.frontend.model.scenario import Verification
from mis.interpreter.run.constraints import source_event, station_geometry, sun_angle_at, thrust_axis
from mis.interpreter.run.context import Failure, RunContext, Vehicle, vehicle_elements
from mis.interpreter.run.handlers.basic import coast_to_event
from mis.interpreter.run.handlers.burns import engine_model
from mis.stdlib.burns import Engine, finite_burn
from mis.stdlib.maneuver_geometry import doppler_shift, local_mean_time
from mis.stdlib.propagators.base import EventSpec
from mis.stdlib.timescales import et_to_iso, et_to_utc


def _spec(ctx: RunContext, node: Node) -> tuple[Verification | None, Any]:
    event = source_event(ctx.scenario, node)
    return getattr(event, "verify", None), event


def _engine(ctx: RunContext, event: Any, name: str) -> Engine:
    engine = engine_model(ctx.scenario.vehicle(getattr(event, "vehicle", None)), getattr(event, "engine", None))
    if engine is None:
        raise Failure(f"the verification of '{name}' needs the event's `engine` with a flow or thrust profile",
                      ctx.vehicle.et, name)
    return engine


def _target_body(ctx: RunContext, spec: Verification, event: Any, et: float, x: np.ndarray) -> str:
    """`body`, else the event's target body or orbit centre, else the central body at ignition for a
    stop at burnout and the Moon for a closest approach."""
    if spec.body is not None:
        return spec.body
    target = getattr(event, "target", None) or getattr(event, "orbit", None)
    found = getattr(target, "body", None) or getattr(target, "center", None)
    if found is not None:
        return found
    return ctx.central_body(x, et) if _stop(spec, event) == "burnout" else "Moon"


def _stop(spec: Verification, event: Any) -> str:
    return spec.stop or ("burnout" if event.kind == "trim" else "closest_approach")


def verify(ctx: RunContext, node: Node, data: dict[str, Any], et0: float, x0: np.ndarray | None,
           m0: float | None) -> tuple[dict[str, Any] | None, list[dict[str, Any]]]:
    """The `verification` record of an executed burn that asks for one, and its history as messages
    (one per sample: the /verification/<event> channel); (None, []) otherwise."""
    spec, event = _spec(ctx, node)
    axis = thrust_axis(data) if spec is not None and x0 is not None else None
    if axis is None:
        return None, []
    if m0 is None:
        raise Failure(f"the verification of '{node.name}' needs the vehicle's mass", et0, node.name)
    accel = getattr(ctx.propagator, "acceleration", None)
    if accel is None:
        raise Failure(f"the verification of '{node.name}' needs a numerical propagator (nbody)", et0, node.name)
    engine = _engine(ctx, event, node.name)
    dv = float(np.linalg.norm(data["dv_km_s"]))
    t_b = engine.burn_time(m0, dv)
    taus = np.unique(np.append(np.arange(0.0, t_b, spec.step), t_b))
    try:
        burn = finite_burn(accel, et0, x0, m0, engine, axis, t_b, samples=taus)
    except ValueError as err:
        raise Failure(f"the verification of '{node.name}': {err}", et0, node.name) from None
    stations = [st for st in ctx.scenario.stations if spec.stations is None or st.name in spec.stations]
    history, messages = _history(ctx, node.name, engine, taus, burn.history, stations)
    body = _target_body(ctx, spec, event, et0, x0)
    ra, dec = math.atan2(axis[1], axis[0]) % (2 * math.pi), math.asin(float(np.clip(axis[2], -1, 1)))
    summary = {"ignition_et": et0, "ignition_utc": et_to_iso(et0), "burnout_utc": et_to_iso(burn.t1),
               "burn_s": t_b, "dv_m_s": dv * 1e3, "fuel_kg": burn.fuel, "mass_kg": burn.m1,
               "attitude": {"frame": "ICRF", "ra_deg": math.degrees(ra), "dec_deg": math.degrees(dec)},
               "sun_angle_deg": math.degrees(sun_angle_at(ctx, et0, x0, axis)), "body": body,
               "stop": _stop(spec, event)}
    impulsive = x0 + np.concatenate([np.zeros(3), dv * axis])
    try:
        summary.update(_at_stop(ctx, node.name, summary["stop"], body, (burn.t1, burn.x1, burn.m1),
                                (et0, impulsive)))
    except Failure as err:  # the stop not reached (an impact first, max_duration): a result, the run goes on
        summary["stop_failure"] = str(err)
    coverage = {st.name: _coverage(ctx, st, et0, x0) for st in stations}
    return {**summary, "coverage": coverage, "history": history}, messages


def _coverage(ctx: RunContext, st: Any, et: float, x: np.ndarray) -> dict[str, Any]:
    """A station's view of the vehicle at ignition, with its local mean time."""
    cal = et_to_utc(et)
    lmt = local_mean_time(cal.hour * 3600.0 + cal.minute * 60.0 + cal.second, st.lon)
    h, rest = divmod(lmt, 3600.0)
    return {**station_geometry(ctx, st, et, x), "local_time": f"{int(h):02d}:{int(rest // 60):02d}",
            "local_time_h": lmt / 3600.0}


def _history(ctx: RunContext, name: str, engine: Engine, taus: np.ndarray, samples: Any,
             stations: list[Any]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The burn's histories against time since ignition, and one message per sample."""
    times, states, masses = samples
    out: dict[str, Any] = {"t_s": taus.tolist(), "thrust_n": [engine.thrust(t) * 1e3 for t in taus],
                           "mass_kg": masses.tolist(), "stations": {}}
    per_sample: list[dict[str, Any]] = [{} for _ in taus]
    for st in stations:
        rows = [station_geometry(ctx, st, float(t), states[:, k]) for k, t in enumerate(times)]
        series: dict[str, Any] = {key: [r[key] for r in rows]
                                  for key in ("range_km", "range_rate_km_s", "elevation_deg", "visible")}
        if st.frequency is not None:
            series["frequency_hz"] = st.frequency
            series["doppler_hz"] = [doppler_shift(st.frequency, r["range_rate_km_s"], st.doppler == "two_way")
                                    for r in rows]
        out["stations"][st.name] = series
        for k, r in enumerate(rows):
            per_sample[k][st.name] = {key: series[key][k] if isinstance(series[key], list) else series[key]
                                      for key in series}
    messages = []
    for k, t in enumerate(times):
        x = ctx.to_output(states[:, k], float(t))
        messages.append({"et": float(t), "utc": et_to_iso(float(t)), "event": name, "t_s": float(taus[k]),
                         "thrust_n": out["thrust_n"][k], "mass_kg": float(masses[k]),
                         "center": ctx.output_center, "r_km": x[:3].tolist(), "v_km_s": x[3:].tolist(),
                         "stations": per_sample[k]})
    return out, messages


def _closest(ctx: RunContext, name: str, body: str, t: float, x: np.ndarray) -> dict[str, Any]:
    t_ca, x_ca, _ = coast_to_event(ctx, t, x, EventSpec("periapsis", body, terminal=True),
                                   f"the closest approach to {body} after '{name}'")
    el = vehicle_elements(ctx, Vehicle(ctx.vehicle.name, t_ca, x_ca, None), body)
    return {"et": t_ca, "utc": et_to_iso(t_ca), "r_km": el["r_km"], "inclination_deg": el.get("i_deg")}


def _at_stop(ctx: RunContext, name: str, stop: str, body: str, finite: tuple, impulsive: tuple) -> dict[str, Any]:
    """At the stop, the finite burn's result beside the impulse's, and finite minus impulsive."""
    (t1, x1, m1), (t0, xi) = finite, impulsive
    if stop == "closest_approach":
        fin, imp = _closest(ctx, name, body, t1, x1), _closest(ctx, name, body, t0, xi)
        diff = {"dt_s": fin["et"] - imp["et"], "dr_km": fin["r_km"] - imp["r_km"],
                "di_deg": (fin["inclination_deg"] or 0.0) - (imp["inclination_deg"] or 0.0)}
        return {"closest_approach": fin, "impulsive_closest_approach": imp, "finite_minus_impulsive": diff}
    arc = ctx.propagator.propagate(t0, xi, t1)  # the impulse coasted to burnout, for the same epoch
    fin = vehicle_elements(ctx, Vehicle(ctx.vehicle.name, t1, x1, m1), body)
    imp = vehicle_elements(ctx, Vehicle(ctx.vehicle.name, t1, arc.x1, None), body)
    diff = {k: fin[k] - imp[k] for k in ("a_km", "e", "i_deg", "rp_km") if k in fin and k in imp}
    return {"elements": fin, "impulsive_elements": imp, "finite_minus_impulsive": diff}
