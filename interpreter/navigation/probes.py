"""Navigation of a released probe (STEAP PROBE; steap-overview §8): the probe's knowledge and
control covariance along its flight from release to its stop, with its own measurement schedules.

[S PROBE] At release from the bus at t_j:
- main probe: P_K⁰ = P_K, P_C⁰ = P_C of the bus;
- miniprobe i: P_K⁽ⁱ⁾ = P_K + diag(0, Q̃⁽ⁱ⁾), P_C⁽ⁱ⁾ = P_K⁽ⁱ⁾ (its release is targeted from the
  estimate, so its dispersion is the knowledge error).
Q̃ here is the release event's `separation_sigma`² on each velocity axis (for a main probe too);
the 6×6 state block of the bus's covariance is taken, and the probe's own parameters (biases of
its schedules, station locations, GMs) start from their priors. The probe is then tracked with a
second navigation.CovarianceLayer: the same estimator and measurement plugins, its plan made of
the schedules that name it, P predicted with the probe's STM between measurements. Measurements
planned before the release or after the probe's stop are not processed and are counted.

In simulate mode ([S PROBS]) the probe also carries a simulation.SampleLayer of its own over its
filter: its nominal X̃ is the released one (the bus state X_ref the release was computed from plus
the release ΔV: the bus's nominal for a main probe, the bus's estimate X̃_bus + δX̂_bus for
miniprobes, whose release is targeted from it), its estimate δX̂ = δX̂_bus − (X_ref − X̃_bus) (the
state part, so 0 for miniprobes; its own parameters' estimates start at 0) and its actual state the
bus's plus the release ΔV and a separation error δΔV ~ N(0, separation_sigma² I), so that
δe = δX̂ − δX = δe_bus − [0; δΔV] at the release, of covariance P_K⁰ above, and a miniprobe's
actual deviation from its nominal is that same −δe (P_C = P_K). The probe flies in the
bus's actual world (the actual propagator with the drawn GMs and ephemeris, the displaced stations,
the unmodeled accelerations and dynamic noise); the biases of its own schedules are drawn from their
priors. Its draws come from a generator of its own, numpy.random.default_rng(SeedSequence([seed,
index], spawn_key=the name's bytes)), so the bus's stream is that of a run without the probe.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.run.context import Failure, RunContext, bplane_record, bplane_sigmas
from mis.interpreter.navigation.covariance import CovarianceLayer, NavigationError, probe_schedules
from mis.interpreter.navigation.simulation import SampleLayer
from mis.stdlib import entry, frames
from mis.stdlib.propagators.base import Arc


def navigates(ctx: RunContext) -> bool:
    """Released probes are navigated in covariance and simulate modes, once the bus's covariance
    exists (and in simulate mode its actual state)."""
    return ctx.nav is not None and ctx.nav.started and (ctx.sample is None or ctx.sample.x_actual is not None)


def release_covariance(ctx: RunContext, separation_sigma: float | None,
                       retargeted: bool) -> tuple[np.ndarray, np.ndarray]:
    """The probe's 6×6 knowledge and control covariance at release ([S PROBE], module docstring)."""
    q = np.zeros((6, 6))
    if separation_sigma:
        q[3:, 3:] = np.eye(3) * separation_sigma**2
    p_k = np.asarray(ctx.nav.knowledge())[:6, :6] + q
    p_c = p_k.copy() if retargeted else np.asarray(ctx.nav.p_control)[:6, :6] + q
    return p_k, p_c


def navigate(ctx: RunContext, vehicle: str, arc: Arc, body: str, p_k: np.ndarray, p_c: np.ndarray,
             separation_sigma: float | None = None, *, reference: np.ndarray | None = None) -> dict[str, Any]:
    """Carry the probe's covariance along `arc` (release to stop) through its scheduled measurements,
    writing /covariance/<vehicle> and /measurement/<site> (in simulate mode also the probe's sample
    and /residual/<site>); the stop record's `covariance` (and `simulation`). `reference`: the bus
    state the release was computed from (module docstring; default the bus's nominal)."""
    try:
        layer = CovarianceLayer(ctx.scenario, ctx.graph, ctx.env, ctx.make_propagator,
                                probe_schedules(ctx.scenario, vehicle))
    except ValueError as e:  # a window at a time still unknown at the release
        raise Failure(f"probe '{vehicle}': {e}", arc.t0, vehicle) from None
    layer.start(p_k)
    layer.p_control[:6, :6] = p_c
    sample, ddv = (None, None) if ctx.sample is None else release_sample(ctx, vehicle, layer, arc,
                                                                         separation_sigma, reference)
    first = layer.next
    layer.skip_before(arc.t0)
    before = layer.next - first
    ctx.emit_covariance(vehicle, layer.record(arc.t0))
    t, x = arc.t0, arc.state(arc.t0)
    moved = False  # an extended filter has moved the probe's nominal off its arc
    try:
        while (t_m := layer.due(arc.t1)) is not None:
            x = _advance(ctx, layer, sample, t, x, t_m, arc, moved)
            t = t_m
            x_actual = ctx.shift(sample.x_actual, t, ctx.propagator.center, "Earth") if sample else None
            x_earth = ctx.shift(x, t, ctx.propagator.center, "Earth")
            records, residuals = layer.measure(t, x_earth, sample, x_actual)
            for rec in records:
                ctx.emit_measurement(rec["site"], {**rec, "vehicle": vehicle})
            for rec in residuals:
                ctx.emit_residual(rec["site"], {**rec, "vehicle": vehicle})
            if residuals and ctx.scenario.mission.estimator.extended:  # the nominal follows the estimate
                shift = sample.recenter()
                x, moved = x + np.array(shift["shift_km"] + shift["shift_km_s"]), True
            if records:
                ctx.emit_covariance(vehicle, layer.record(t))
        if arc.t1 != t:
            x = _advance(ctx, layer, sample, t, x, arc.t1, arc, moved)
            ctx.emit_covariance(vehicle, layer.record(arc.t1))
    except NavigationError as e:
        raise Failure(f"probe '{vehicle}': {e}", e.et, e.event) from None
    counts = {"schedules": [s.name for s in probe_schedules(ctx.scenario, vehicle)],
              "measurements_processed": layer.counts["processed"],
              "measurements_skipped": layer.counts["skipped"],
              "measurements_before_release": before, "measurements_after_stop": len(layer.plan) - layer.next}
    ctx.probe_nav[vehicle] = counts
    pk = layer.knowledge()[:6, :6]
    out: dict[str, Any] = {**layer.state_sigmas(pk), "control": layer.state_sigmas(layer.p_control), **counts}
    if bplane_record(ctx, body, arc.t1, arc.x1, "ecliptic") is not None:  # hyperbolic about the body
        out["bplane"] = {**bplane_sigmas(ctx, body, arc.t1, arc.x1, "ecliptic", pk),
                         "control": bplane_sigmas(ctx, body, arc.t1, arc.x1, "ecliptic",
                                                  np.asarray(layer.p_control)[:6, :6])}
    entry = entry_record(ctx, arc, pk, np.asarray(layer.p_control)[:6, :6])
    if entry is not None:
        out["entry"] = entry
    if sample is None:
        return {"covariance": out}
    return {"covariance": out, "simulation": simulation_report(sample, x, ddv, ctx.sample.parameters)}


def entry_record(ctx: RunContext, arc: Arc, p_k: np.ndarray, p_c: np.ndarray) -> dict[str, Any] | None:
    """The 1-sigma entry conditions of the knowledge and control at a stop on an entry sphere (or
    impact) about a body (stdlib/entry.py), the site in the body's equatorial frame of date as the
    stop's `entry` (dec, ra) and the miniprobe sites; None for any other stop."""
    hit = arc.stopped_by
    if hit is None or hit.spec.kind != "impact":
        return None
    body = hit.spec.body
    rel = ctx.shift(arc.x1, arc.t1, ctx.propagator.center, body)
    m, mdot = frames.body_equatorial_and_rate(body, arc.t1) if body in frames.IAU_ROTATION \
        else (np.eye(3), np.zeros((3, 3)))
    mu = ctx.env.gm(body)
    try:
        return {"knowledge": _entry_sigmas(entry.entry_sigmas(rel, p_k, mu, m, mdot)),
                "control": _entry_sigmas(entry.entry_sigmas(rel, p_c, mu, m, mdot))}
    except ValueError:  # grazing, vertical or at the pole: the linear mapping is singular
        return None


def _entry_sigmas(s: entry.EntrySigmas) -> dict[str, float]:
    return {"sigma_flight_path_deg": math.degrees(s.sigma_gamma), "sigma_v_m_s": s.sigma_speed * 1e3,
            "sigma_t_s": s.sigma_time, "sigma_dec_deg": math.degrees(s.sigma_lat),
            "sigma_ra_deg": math.degrees(s.sigma_lon), "rho_dec_ra": s.rho_lat_lon,
            "smaa_km": s.smaa_km, "smia_km": s.smia_km, "azimuth_deg": s.azimuth_deg}


def probe_generator(seed: int, index: int, vehicle: str) -> np.random.Generator:
    """The probe's own random numbers: a child stream of the sample's default_rng([seed, index])
    (numpy's SeedSequence spawn keys), keyed by the probe's name, so the bus's are untouched."""
    return np.random.default_rng(np.random.SeedSequence([seed, index], spawn_key=tuple(vehicle.encode())))


def release_sample(ctx: RunContext, vehicle: str, layer: CovarianceLayer, arc: Arc,
                   separation_sigma: float | None, reference: np.ndarray | None = None,
                   ) -> tuple[SampleLayer, np.ndarray]:
    """[S PROBS] The probe's sample at release (module docstring): X = X_bus + (X̃ − X_ref) + [0; δΔV],
    δX̂ = δX̂_bus − (X_ref − X̃_bus) (state part), X_ref the bus state the release was computed from
    (default the nominal X̃_bus); the separation error δΔV is drawn first, then the probe's own
    parameters. Returns the sample and δΔV."""
    bus, v = ctx.sample, ctx.vehicle
    ref = v.x if reference is None else np.asarray(reference, dtype=float)
    rng = probe_generator(ctx.seed, ctx.sample_index, vehicle)
    sample = SampleLayer(layer, rng, bus.actual_propagator, bus.world, actual_env=bus.actual_env,
                         world_env=bus.world_env)
    ddv = rng.normal(0.0, separation_sigma, 3) if separation_sigma else np.zeros(3)
    sample.x_actual = bus.x_actual + (arc.state(arc.t0) - ref) + np.concatenate([np.zeros(3), ddv])
    sample.dx_hat = np.zeros(layer.layout.estimated.stop)
    sample.dx_hat[:6] = bus.dx_hat[:6] - (ref - v.x)
    sample.draw_parameters(shared=bus.parameters)  # no propagator is rebuilt: the GMs are the bus's
    return sample, ddv


def simulation_report(sample: SampleLayer, x_nominal: np.ndarray, ddv: np.ndarray,
                      shared: dict[str, float]) -> dict[str, Any]:
    """The probe's sample at its stop: δX, δX̂, δe = δX̂ − δX (6.13), NEES against the probe's P_K with
    its χ²(6) bounds, the NIS of its residuals, the separation error and its own drawn parameters."""
    from mis.interpreter.montecarlo import statistics

    out: dict[str, Any] = sample.deviations(x_nominal)
    check = statistics.chi2_consistency([out["nees"]], 6)
    lo, hi = check["step_bounds"]
    out.update(nees_bounds=[lo, hi], nees_consistent=bool(lo <= out["nees"] <= hi),
               confidence=check["confidence"])
    ratios = np.array([r["ratio"] for r in sample.residuals])
    out["residuals"] = int(ratios.size)
    if ratios.size:
        out["nis"] = statistics.chi2_consistency(ratios * ratios, 1)
    out["separation_error_m_s"] = [float(c) * 1e3 for c in ddv]
    out["parameters"] = {k: v for k, v in sample.parameters.items() if k not in shared}
    return out


def _advance(ctx: RunContext, layer: CovarianceLayer, sample: SampleLayer | None, t0: float, x0: np.ndarray,
             t1: float, arc: Arc, moved: bool) -> np.ndarray:
    """Predict the probe's covariance (and its sample) from t0 to t1 with the STM of its propagation
    from x0; the state at t1 is the probe arc's (one trajectory for the states and the covariance),
    unless an extended filter has moved the nominal off it."""
    if t1 == t0:
        return x0
    step = ctx.propagator.propagate(t0, x0, t1, stm=True)
    phi_a = layer.advance(t0, x0, t1, step.stm)
    if sample is not None and phi_a is not None:
        sample.advance(t0, t1, phi_a)
    return step.x1 if moved else arc.state(t1)
