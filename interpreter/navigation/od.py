"""Orbit determination mode (`mis run FILE --mode od`): the state at the initial event estimated
from the observations of the scenario's `file` schedules (CCSDS TDM, interpreter/frontend/
tdm_data.py), by the batch weighted least squares, the sequential filter and the RTS smoother of
stdlib/orbit_determination.py (the filter: the mission's `estimator` plugin), about the initial
event's state and covariance as the a priori.

The data arc is ballistic from the initial event in the mission's propagator: observations after
the first maneuver are refused (a maneuver's execution is no parameter of the batch). Solve-for
and consider parameters are the uncertain parameters the scenario declares, by their partition:
measurement ones (a measurement's `bias`, a station's `location_sigma`) and dynamic ones (a body's
`gm_sigma` and `ephemeris_sigma`, whose Θ columns are central differences of flights in worlds
moved by ±δ, `difference_step`). The run then flies on from the
estimate, so its trajectory is the reconstructed one and the events after the arc (a midcourse)
act on what OD delivered.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mis.grammar.diagnostics import Diagnostic
from mis.interpreter.frontend.model.scenario import Scenario
from mis.interpreter.navigation.covariance import difference_step, instrument, main_schedules, parameters
from mis.stdlib import catalog
from mis.stdlib import orbit_determination as od
from mis.stdlib.frames import earth_fixed_and_rate
from mis.stdlib.timescales import et_to_iso

BALLISTIC_BREAKS = ("maneuver", "midcourse", "trim", "insertion", "probe_release")
DEFAULT_EDIT_SIGMA = None


def refusals(s: Scenario, mode: str) -> list[Diagnostic]:
    """What od mode needs: a `file` schedule of the main vehicle and the initial covariance."""
    if mode != "od":
        return []
    out = []
    if not any(sched.file is not None for sched in main_schedules(s)):
        out.append(Diagnostic("od mode needs tracking data: a schedule `measure NAME { file \"x.tdm\"; ... }`",
                              s.mission.span_of("mode"), code="unsupported"))
    for e in s.events:
        if e.kind == "initial" and e.covariance is None:
            out.append(Diagnostic(f"od mode needs the a-priori covariance of '{e.name}' (covariance diag(...))",
                                  e.span_of(), code="unsupported"))
    return out


class OdLayer:
    """The estimation problem of a run: its observations, measurement models and trajectory."""

    def __init__(self, ctx: Any):
        self.ctx = ctx
        s = ctx.scenario
        self.schedules = [sched for sched in main_schedules(s) if sched.file is not None]
        self.instruments: list[Any] = []
        self.observations: list[od.Observed] = []
        for sched in self.schedules:
            index = {}
            for i, m in enumerate(sched.measurements):
                index[(m.plugin, getattr(m, "station", None))] = len(self.instruments)
                self.instruments.append(instrument(s, sched, i, ctx.env))
            for t in sched.tracking:
                k = index[(t.kind, t.station)]
                self.observations.append(od.Observed(t.et, t.kind, t.station, t.value,
                                                     self.instruments[k].sigma, k))
        self.observations.sort(key=lambda o: o.et)
        params = [p for p in parameters(s, self.schedules) if p.partition != "ignore"]
        self.dynamic = tuple((p.name, difference_step(ctx.env, p.name, p.body)) for p in params if p.dynamic)
        self.solve_for = tuple((p.name, p.sigma) for p in params if p.partition == "solve_for")
        self.consider = tuple((p.name, p.sigma) for p in params if p.partition == "consider")
        edits = [sched.edit_sigma for sched in self.schedules if sched.edit_sigma is not None]
        self.edit_sigma = min(edits) if edits else DEFAULT_EDIT_SIGMA
        self.earth: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    # -- the models the numerics see
    def model(self, k: int, et: float, x: np.ndarray) -> od.Modelled | str:
        x_earth = self.ctx.shift(x, et, self.ctx.propagator.center, "Earth")
        if et not in self.earth:  # the Earth's orientation, shared by the stations and iterations
            self.earth[et] = earth_fixed_and_rate(et, model=self.ctx.env.earth_orientation)
        got = self.instruments[k].observe(et, x_earth, self.earth[et])
        if isinstance(got, str):
            return got
        return od.Modelled(got.value, got.h, got.partials)

    def problem(self, t0: float, x0: np.ndarray, p0: np.ndarray) -> od.Problem:
        ctx = self.ctx
        trajectory = od.chained_trajectory(ctx.propagator, t0, lambda dev: ctx.make_propagator(ctx.env.shifted(dev)),
                                           self.dynamic)
        return od.Problem(t0, np.asarray(x0, dtype=float), np.asarray(p0, dtype=float)[:6, :6], self.observations,
                          self.model, trajectory, self.solve_for, self.consider, self.edit_sigma,
                          dynamic=tuple(name for name, _ in self.dynamic))

    def check_arc(self, t0: float) -> str | None:
        """Why the data cannot be used from t0 (an observation before it, or after a maneuver)."""
        if self.observations[0].et < t0 - 1e-6:
            return (f"the tracking data start at {et_to_iso(self.observations[0].et)}, before the initial state "
                    f"({et_to_iso(t0)})")
        breaks = [n.et for n in self.ctx.graph.nodes.values()
                  if n.kind in BALLISTIC_BREAKS and n.et is not None and n.et < self.observations[-1].et]
        if breaks:
            return (f"the tracking data run past a maneuver at {et_to_iso(min(breaks))}: od mode estimates a "
                    "ballistic arc from the initial state (end the data before the first maneuver)")
        return None


def estimate(layer: OdLayer, t0: float, x0: np.ndarray, p0: np.ndarray) -> tuple[od.BatchResult, dict[str, Any]]:
    """The batch estimate at t0, and the `od` block of summary.json (docs/output.md)."""
    problem = layer.problem(t0, x0, p0)
    result = od.batch(problem)
    s = layer.ctx.scenario
    estimator = catalog.load(catalog.spec("estimator", s.mission.estimator.plugin))(s.mission.estimator, layer.ctx.env)
    smooth = od.filter_and_smooth(problem, result.z, result.postfit.used, estimator)
    return result, block(layer, problem, result, smooth)


def _sigmas(p: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
    return {n: float(np.sqrt(max(p[i, i], 0.0))) for i, n in enumerate(names)}


def block(layer: OdLayer, problem: od.Problem, result: od.BatchResult, smooth: od.SmootherResult) -> dict[str, Any]:
    names = result.names
    p = result.covariance
    total = result.total_covariance
    diff = smooth.z0 - result.z
    ratio = np.abs(diff) / np.sqrt(np.maximum(np.diag(p), 1e-300))
    edited = [(o, result.postfit.y[i]) for i, o in enumerate(problem.observations) if not result.postfit.used[i]]
    return {
        "epoch_et": problem.t0, "epoch_utc": et_to_iso(problem.t0), "center": layer.ctx.propagator.center,
        "files": [sched.file for sched in layer.schedules],
        "observations": len(problem.observations), "edit_sigma": problem.edit_sigma,
        "converged": result.converged, "iterations": len(result.history), "message": result.message,
        "history": result.history,
        "estimate": {"names": list(names), "values": [float(v) for v in result.z],
                     "r_km": [float(v) for v in result.z[:3]], "v_km_s": [float(v) for v in result.z[3:6]],
                     "correction_from_apriori": [float(v) for v in result.z - np.concatenate(
                         [problem.x0, np.zeros(len(names) - 6)])]},
        "covariance": {"names": list(names), "noise": p.tolist(), "consider_share": result.consider_share.tolist(),
                       "total": total.tolist(), "sigma_noise": _sigmas(p, names), "sigma_total": _sigmas(total, names),
                       "consider": [n for n, _ in problem.consider]},
        "residuals": {"prefit": od.station_statistics(problem, result.prefit),
                      "postfit": od.station_statistics(problem, result.postfit)},
        "edited": [{"et": o.et, "utc": et_to_iso(o.et), "station": o.station, "kind": o.kind,
                    "residual": None if not np.isfinite(y) else float(y)} for o, y in edited[:200]],
        "edited_count": len(edited),
        "smoother": {"values": [float(v) for v in smooth.z0], "sigma": _sigmas(smooth.p0, names),
                     "difference_over_batch_sigma": [float(v) for v in ratio],
                     "agrees_within_sigma": bool(np.all(ratio < 1.0))},
        "filter_final": {"et": smooth.t_final, "utc": et_to_iso(smooth.t_final),
                         "values": [float(v) for v in smooth.z_final], "sigma": _sigmas(smooth.p_final, names)},
        "dynamic": [name for name, _ in layer.dynamic],
    }


def residual_records(problem: od.Problem, result: od.BatchResult) -> list[dict[str, Any]]:
    """One /residual/<station> record per observation: pre- and post-fit residuals, sigma, edited."""
    out = []
    for i, o in enumerate(problem.observations):
        pre, post = result.prefit.y[i], result.postfit.y[i]
        out.append({"et": o.et, "utc": et_to_iso(o.et), "kind": o.kind, "site": o.station, "observed": o.value,
                    "residual": float(post) if np.isfinite(post) else None,
                    "prefit": float(pre) if np.isfinite(pre) else None,
                    "sigma": o.sigma, "ratio": float(post / o.sigma) if np.isfinite(post) else None,
                    "edited": not bool(result.postfit.used[i])})
    return out
