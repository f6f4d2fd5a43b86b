"""Probe release (STEAP PROBE and MPPROP, TPRTRG/GAUSLS, MINIQ; steap-overview §8).

A main probe leaves the bus with a separation ΔV and is propagated to its stop (impact or the
entry sphere, or a time) with its own `/state/<probe>` stream, as MPPROP does: the bus's state
is untouched. Three miniprobes are released by the spinning bus (ΔV = ω × ℓ, MINIQ) with the
release controls (roll angle, tangential speed, spin axis) found by minimum-miss targeting of
their entry sites (GAUSLS), each then propagated to entry with its own stream. In covariance
and simulate modes each probe's covariance (and in simulate mode its actual state and estimate)
is carried along its flight with its own schedules (interpreter/navigation/probes.py). In a sample
the miniprobes are targeted from the bus's estimate X̃ + δX̂ (STEAP PROBS), which is what
covariance mode's P_C = P_K of a miniprobe assumes; each probe's nominal is that estimate plus
its release ΔV.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.navigation import probes as probe_navigation
from mis.interpreter.run.context import Failure, RunContext, Vehicle, vehicle_elements
from mis.interpreter.frontend.graph import Node
from mis.interpreter.frontend.model.scenario import ProbeReleaseEvent
from mis.stdlib import bplane, frames
from mis.stdlib.probes import MiniprobeProblem, target_miniprobes
from mis.stdlib.propagators.base import EventSpec
from mis.stdlib.timescales import et_to_iso


def handle_probe_release(ctx: RunContext, node: Node) -> dict[str, Any]:
    e: ProbeReleaseEvent = node.event  # type: ignore[assignment]
    v = ctx.vehicle
    sc = ctx.scenario.vehicle(e.vehicle)
    probe = next((p for p in (sc.probes if sc else []) if p.name == e.probe), None)
    if probe is None:
        raise Failure(f"the vehicle carries no probe '{e.probe}'", v.et, e.name)
    body = e.body or ctx.central_body(v.x, v.et)
    if probe.kind == "main":
        return _main(ctx, e, probe.name, probe.mass, body)
    return _minis(ctx, e, probe.name, probe.mass, body)


def _stop_spec(ctx: RunContext, e: ProbeReleaseEvent, body: str) -> tuple[EventSpec | None, float]:
    """The probe's stop: a geometric event (default the entry sphere, else impact) or a time."""
    limit = ctx.vehicle.et + ctx.scenario.mission.max_duration
    if e.stop is None:
        return EventSpec("impact", body, terminal=True, value=e.entry_radius), limit
    if e.stop.base == "geometric":
        value = None
        if e.stop.geometric == "impact":
            value = ctx.env.radius(e.stop.body) + e.stop.altitude if e.stop.altitude is not None else e.entry_radius
        return EventSpec(e.stop.geometric, e.stop.body, terminal=True, value=value), limit
    from mis.interpreter.run.handlers.targeting import static_time

    return None, static_time(ctx, e.stop)


def _fly(ctx: RunContext, name: str, mass: float, x0: np.ndarray, spec: EventSpec | None, t_stop: float,
         body: str, covariance: tuple[np.ndarray, np.ndarray] | None = None,
         separation_sigma: float | None = None, reference: np.ndarray | None = None) -> dict[str, Any]:
    """Propagate a released probe to its stop, emitting its states; its stop record. With the
    probe's (P_K, P_C) at release (covariance and simulate modes), its navigation to the stop
    (interpreter/navigation/probes.py) is in the record's `covariance` (and `simulation`);
    `reference` is the bus state the release was computed from (default the bus's nominal)."""
    v = ctx.vehicle
    arc = ctx.propagator.propagate(v.et, x0, t_stop, events=[spec] if spec is not None else [])
    step = ctx.scenario.output.state_step
    n = max(1, int(math.ceil(abs(arc.t1 - arc.t0) / step)))
    for k in range(n + 1):
        t = arc.t0 + (arc.t1 - arc.t0) * k / n
        ctx.emit_state(name, t, arc.state(t))
    hit = arc.stopped_by
    if spec is not None and (hit is None or hit.spec.kind != spec.kind or hit.spec.body != spec.body):
        what = f"{hit.spec.kind}({hit.spec.body})" if hit is not None else "the propagation limit"
        raise Failure(f"probe '{name}' reached {what} before {spec.kind}({spec.body})", arc.t1, name)
    shadow = Vehicle(name, arc.t1, arc.x1, mass)
    out: dict[str, Any] = {"utc": et_to_iso(arc.t1), "et": arc.t1, "stop": spec.kind if spec else "time",
                           "elements": vehicle_elements(ctx, shadow, body)}
    rel = ctx.shift(arc.x1, arc.t1, ctx.propagator.center, body)
    r, speed = float(np.linalg.norm(rel[:3])), float(np.linalg.norm(rel[3:]))
    site = frames.body_equatorial(body, arc.t1) @ rel[:3] if body in frames.IAU_ROTATION else rel[:3]
    out["entry"] = {"r_km": r, "v_km_s": speed,
                    "flight_path_deg": math.degrees(math.asin(float(rel[:3] @ rel[3:]) / (r * speed))),
                    "dec_deg": math.degrees(math.asin(site[2] / r)),
                    "ra_deg": math.degrees(math.atan2(site[1], site[0]))}
    if covariance is not None:
        out.update(probe_navigation.navigate(ctx, name, arc, body, *covariance, separation_sigma,
                                             reference=reference))
    return out


def _main(ctx: RunContext, e: ProbeReleaseEvent, name: str, mass: float, body: str) -> dict[str, Any]:
    v = ctx.vehicle
    dv = np.array(e.dv if e.dv is not None else (0.0, 0.0, 0.0))
    spec, t_stop = _stop_spec(ctx, e, body)
    cov = probe_navigation.release_covariance(ctx, e.separation_sigma, False) \
        if probe_navigation.navigates(ctx) else None
    stop = _fly(ctx, name, mass, v.x + np.concatenate([np.zeros(3), dv]), spec, t_stop, body, cov,
                e.separation_sigma)
    if v.mass is not None:
        v.mass -= mass
    return {"probe": name, "probe_kind": "main", "dv_m_s": float(np.linalg.norm(dv) * 1e3), "mass_kg": v.mass,
            "probe_stop": stop}


def _minis(ctx: RunContext, e: ProbeReleaseEvent, name: str, mass: float, body: str) -> dict[str, Any]:
    v = ctx.vehicle
    if e.sites is None or len(e.sites) != 3:
        raise Failure("a miniprobe release needs three entry `sites`", v.et, e.name)
    prop = ctx.propagator
    r_entry = e.entry_radius or ctx.env.radius(body)
    navigated = probe_navigation.navigates(ctx)
    # STEAP PROBS: a sample re-targets the release from its estimate (P_C = P_K in covariance mode)
    x_from = ctx.strategy.estimate(v.x) if navigated else v.x
    problem = MiniprobeProblem(
        prop, v.et, x_from, body, [tuple(s) for s in e.sites], r_entry,
        site_frame=frames.body_equatorial(body, v.et) if body in frames.IAU_ROTATION else np.eye(3),
        mu=ctx.env.gm(body), pole=bplane.ecliptic_pole_icrf(),
        body_state=ctx.body_state)
    try:
        found = target_miniprobes(problem)
    except ValueError as err:  # e.g. an approach that is not a hyperbola about the body (no B-plane)
        raise Failure(f"miniprobe release toward {body}: {err}", v.et, e.name) from None
    if not found.result.converged:
        raise Failure(f"miniprobe targeting did not converge: {found.result.reason}", v.et, e.name)
    phi, v_t, ra, dec = found.controls
    spec = EventSpec("impact", body, terminal=True, value=r_entry)
    probes = []
    cov = probe_navigation.release_covariance(ctx, e.separation_sigma, True) if navigated else None
    for k, dv in enumerate(found.dv):
        label = f"{name}_{k + 1}"
        x0 = x_from + np.concatenate([np.zeros(3), dv])
        stop = _fly(ctx, label, mass, x0, spec, problem.t_max, body, cov, e.separation_sigma,
                    reference=x_from)
        want = e.sites[found.pairing[k]]
        probes.append({"probe": label, "dv_m_s": float(np.linalg.norm(dv) * 1e3), "b_miss_km": float(found.b_miss[k]),
                       "site_deg": [math.degrees(want[0]), math.degrees(want[1])], "stop": stop})
    if v.mass is not None:
        v.mass -= 3 * mass
    omega = e.spin_rate
    return {"probe": name, "probe_kind": "mini", "mass_kg": v.mass, "miss_index_km2": float(found.miss_index),
            "iterations": int(found.result.iterations),
            "release": {"roll_deg": math.degrees(phi), "v_t_m_s": v_t * 1e3, "spin_ra_deg": math.degrees(ra),
                        "spin_dec_deg": math.degrees(dec),
                        "boom_km_needed": (v_t / omega) if omega else None},
            "miniprobes": probes, "sites_reached": [None if s is None else [math.degrees(c) for c in s]
                                                   for s in found.sites]}

