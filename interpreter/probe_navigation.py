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
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mis.interpreter.context import Failure, RunContext, bplane_record, bplane_sigmas
from mis.interpreter.navigation import CovarianceLayer, NavigationError, probe_schedules
from mis.stdlib.propagators.base import Arc


def navigates(ctx: RunContext) -> bool:
    """Released probes are navigated in covariance mode, once the bus's covariance exists."""
    return ctx.nav is not None and ctx.nav.started and ctx.sample is None


def release_covariance(ctx: RunContext, separation_sigma: float | None,
                       retargeted: bool) -> tuple[np.ndarray, np.ndarray]:
    """The probe's 6×6 knowledge and control covariance at release ([S PROBE], module docstring)."""
    q = np.zeros((6, 6))
    if separation_sigma:
        q[3:, 3:] = np.eye(3) * separation_sigma**2
    p_k = np.asarray(ctx.nav.knowledge())[:6, :6] + q
    p_c = p_k.copy() if retargeted else np.asarray(ctx.nav.p_control)[:6, :6] + q
    return p_k, p_c


def navigate(ctx: RunContext, vehicle: str, arc: Arc, body: str, p_k: np.ndarray,
             p_c: np.ndarray) -> dict[str, Any]:
    """Carry the probe's covariance along `arc` (release to stop) through its scheduled measurements,
    writing /covariance/<vehicle> and /measurement/<site>; the report at the stop."""
    try:
        layer = CovarianceLayer(ctx.scenario, ctx.graph, ctx.env, ctx.make_propagator,
                                probe_schedules(ctx.scenario, vehicle))
    except ValueError as e:  # a window at a time still unknown at the release
        raise Failure(f"probe '{vehicle}': {e}", arc.t0, vehicle) from None
    layer.start(p_k)
    layer.p_control[:6, :6] = p_c
    first = layer.next
    layer.skip_before(arc.t0)
    before = layer.next - first
    ctx.emit_covariance(vehicle, layer.record(arc.t0))
    t, x = arc.t0, arc.state(arc.t0)
    try:
        while (t_m := layer.due(arc.t1)) is not None:
            x = _advance(ctx, layer, t, x, t_m, arc)
            t = t_m
            records, _ = layer.measure(t, ctx.shift(x, t, ctx.propagator.center, "Earth"))
            for rec in records:
                ctx.emit_measurement(rec["site"], {**rec, "vehicle": vehicle})
            if records:
                ctx.emit_covariance(vehicle, layer.record(t))
        if arc.t1 != t:
            _advance(ctx, layer, t, x, arc.t1, arc)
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
    return out


def _advance(ctx: RunContext, layer: CovarianceLayer, t0: float, x0: np.ndarray, t1: float,
             arc: Arc) -> np.ndarray:
    """Predict the probe's covariance from t0 to t1 with the STM of its propagation from x0; the
    state at t1 is the probe arc's (one trajectory for the states and the covariance)."""
    if t1 == t0:
        return x0
    phi = ctx.propagator.propagate(t0, x0, t1, stm=True).stm
    layer.advance(t0, x0, t1, phi)
    return arc.state(t1)
