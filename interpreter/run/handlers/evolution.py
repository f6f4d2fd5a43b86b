"""The `evolution` event (MAESTRO mode 6): the mean and osculating element histories of the
vehicle's orbit over months, from the mission's `averaged` propagator and its full integration
of the same forces (mis.stdlib.propagators.averaged). The vehicle does not move."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from mis.interpreter.frontend.graph import Node
from mis.interpreter.frontend.model.scenario import EvolutionEvent
from mis.interpreter.run.context import Failure, RunContext, Vehicle, vehicle_elements
from mis.stdlib.propagators.averaged import AveragedPropagator
from mis.stdlib.timescales import et_to_iso

ELEMENTS = ("a_km", "e", "i_deg", "raan_deg", "argp_deg")


def _history(ctx: RunContext, name: str, body: str, ts: np.ndarray, states: list[np.ndarray]) -> dict[str, Any]:
    """Elements about `body` of the states at epochs ts: days from the first, and each element."""
    rows = [vehicle_elements(ctx, Vehicle(name, float(t), x, 0.0), body) for t, x in zip(ts, states, strict=True)]
    out: dict[str, Any] = {"t_days": [float((t - ts[0]) / 86400.0) for t in ts]}
    for key in ELEMENTS:
        out[key] = [r.get(key) for r in rows]
    return out


def _epochs(t0: float, span: float, step: float) -> np.ndarray:
    n = max(1, int(math.ceil(span / step - 1e-9)))
    ts = t0 + step * np.arange(n + 1)
    ts[-1] = t0 + span
    return ts


def handle_evolution(ctx: RunContext, node: Node) -> dict[str, Any]:
    e: EvolutionEvent = node.event  # type: ignore[assignment]
    prop = ctx.propagator
    v = ctx.vehicle
    if not isinstance(prop, AveragedPropagator):
        raise Failure(f"evolution '{e.name}' needs the mission's propagator to be `averaged` (it is "
                      f"`{ctx.scenario.mission.propagator.plugin}`)", v.et, e.name)
    t0, t1 = v.et, v.et + e.span
    mean_state = prop.is_mean(t0, v.x)
    clock = time.process_time()
    arc = prop.propagate(t0, v.x, t1)
    ts = _epochs(t0, e.span, e.step)
    mean = _history(ctx, v.name, e.body, ts, [arc.state(t) for t in ts])
    seconds = {"mean": time.process_time() - clock}
    out: dict[str, Any] = {"span_days": e.span / 86400.0, "body": e.body, "mean": mean}
    params = ctx.scenario.mission.propagator
    out["averaging"] = {"intervals": params.intervals, "points": params.points, "time_window": params.time_window}
    if arc.startup is not None:
        out["averaging"]["startup"] = {"utc": et_to_iso(arc.startup["et"]), "window_s": arc.startup["window_s"]}
    if e.osculating and mean_state:
        out["osculating_note"] = ("the vehicle's state here is a mean state of the averaged propagator (the "
                                  "end of its previous arc): no osculating state to integrate from")
    elif e.osculating:
        clock = time.process_time()
        full = prop.full.propagate(t0, v.x, t1)
        if full.stopped_by is not None:
            raise Failure(f"evolution '{e.name}': the osculating orbit {full.stopped_by.spec.kind}s "
                          f"{full.stopped_by.spec.body}", full.stopped_by.et, e.name)
        fine = _epochs(t0, e.span, e.osculating_step)
        out["osculating"] = _history(ctx, v.name, e.body, fine, [full.state(t) for t in fine])
        seconds["osculating"] = time.process_time() - clock
    out["cpu_s"] = seconds
    ecc = [x for x in mean["e"] if x is not None]
    out["mean_e_max"] = max(ecc) if ecc else None
    out["mean_e_final"] = ecc[-1] if ecc else None
    return out
