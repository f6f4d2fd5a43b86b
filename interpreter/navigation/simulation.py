"""The sample layer of a run (simulate mode, STEAP SIMUL): one actual world flown against the
assumed filter.

Carried, after steap-overview §5:
- the most recent nominal X̃: the runner's vehicle state (assumed dynamics);
- the estimated deviation δX̂ (and of the solve-for parameters), propagated with the nominal's
  augmented STM (6.9)-(6.10) and updated by the filter's gain (6.11)-(6.12);
- the actual state X: the actual world's dynamics Z plus the integrated unmodeled accelerations ω
  (6.1), (DYNOS), with the actual initial error drawn from the actual initial covariance. ω is
  DYNOS's free-space integral over one piece of at most FREE_SPACE_STEP of the time the
  acceleration acts; at the end of each piece it is folded into X, so the deviation it has made
  is carried on by the actual dynamics (STEAP's ω, carried on as free drift, puts the truth off
  any trajectory: after a lunar flyby its drift is far outside the filter's covariance);
- the dynamic noise: over each interval the filter predicts across, a state kick w ~ N(0, Q'(Δt))
  added to X at its end, Q' of STEAP (5.23)/(8.44) with the actual world's `dynamic_noise`, else
  the assumed world's (as the generalized covariance takes it), Δt the filter's; nothing is drawn
  without dynamic noise (nor with K = 0), so such a sample's random numbers are as before;
- the actual parameters: every declared uncertain parameter (solve_for, consider and ignore alike;
  ignore parameters exist only in the actual world) drawn once from its prior N(0, σ²): the
  actual dynamics fly with GM + δ (a GM the actual world gives is that value, not drawn, as in the
  generalized covariance), the actual measurements are made at the displaced stations (6.3);
- actual measurements Y = F(X) + b + ν (6.3)-(6.4) with the actual biases and noise; residuals
  ε = Y − Ŷ, Ŷ = F(X̃) + H δX̂ (6.5)-(6.8); estimation error δe = δX̂ − (X − X̃) (6.13).
Every random number comes from the sample's generator, numpy.random.default_rng([seed, index]).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mis.interpreter.frontend.model.scenario import ExecutionErrors, Scenario, World
from mis.interpreter.navigation.covariance import CovarianceLayer, NavigationError
from mis.stdlib import bplane, estimation
from mis.stdlib.environment import Environment
from mis.stdlib.execution import ExecutionErrorModel, sample_execution_errors
from mis.stdlib.propagators.base import PropagationError
from mis.stdlib.timescales import et_to_iso

FREE_SPACE_STEP = 3600.0  # s: the longest piece an unmodeled acceleration is integrated over in free space


def actual_world(s: Scenario) -> World | None:
    return next((w for w in s.worlds if w.name == "actual"), None)


def actual_environment(s: Scenario, env: Environment) -> Environment:
    """The actual world's constants: its GM values and scale factors over the assumed ones, and its
    ephemeris with the world's element offsets (STEAP §6.2 "different ephemerides")."""
    w = actual_world(s)
    if w is None:
        return env
    out = Environment(env.ephemeris, {**env.gm_values, **{g.body: g.value for g in w.gm}},
                      {g.body: g.factor for g in w.gm_scale}, env.radii, env.soi_radii, env.window,
                      env.j2_values, gravity_fields=env.gravity_fields)
    offsets = ephemeris_offsets(w)
    return out.shifted(offsets) if offsets else out


def ephemeris_offsets(w: World | None) -> dict[str, float]:
    """The actual world's ephemeris element offsets by parameter name, `ephem.<Body>.<element>`."""
    out: dict[str, float] = {}
    for o in w.ephemeris_offset if w is not None else ():
        for element, value in o.values().items():
            name = f"ephem.{o.body}.{element}"
            out[name] = out.get(name, 0.0) + value
    return out


def execution_model(e: ExecutionErrors | None) -> ExecutionErrorModel | None:
    """The language's execution errors as STEAP's four sources (a uniform source is given by its
    half-width, as MAESTRO's resolution step: sigma = half-width / sqrt 3)."""
    if e is None:
        return None

    def sigma(src) -> tuple[float, str]:
        if src is None:
            return 0.0, "normal"
        return (src.sigma / math.sqrt(3.0) if src.distribution == "uniform" else src.sigma), src.distribution

    k, s = sigma(e.proportional), sigma(e.resolution)
    a = sigma(e.pointing_alpha or e.pointing)
    b = sigma(e.pointing_beta or e.pointing)
    return ExecutionErrorModel(k[0], s[0], a[0], b[0], (k[1], s[1], a[1], b[1]),
                               tuple(float(c) for c in bplane.ecliptic_pole_icrf()))


def actual_noise_sigma(world: World | None, ident: str, sigma: float) -> float:
    """The actual world's 1-sigma noise of measurement `ident`, whose assumed 1-sigma is `sigma`:
    times the world's `noise_scale` (simulate mode and the generalized covariance both ask here)."""
    return sigma * (world.noise_scale if world is not None else 1.0)


def unmodeled_intervals(world: World | None, static_time: Any) -> list[tuple[float, float, np.ndarray]]:
    """The unmodeled accelerations of the actual world: (from, until, a); a time that is not known
    before the run (`static_time` gives None) leaves that end open."""
    if world is None:
        return []
    out = []
    for u in world.unmodeled_accel:
        lo = static_time(u.from_) if u.from_ is not None else None
        hi = static_time(u.until) if u.until is not None else None
        out.append((-math.inf if lo is None else lo, math.inf if hi is None else hi, np.array(u.accel)))
    return out


def free_space_pieces(t0: float, t1: float,
                      active: list[tuple[float, float, np.ndarray]]) -> list[tuple[float, float]]:
    """[t0, t1] cut where an unmodeled acceleration starts or stops, and where one acts into pieces
    of at most FREE_SPACE_STEP (DYNOS's free-space integral holds over a short piece)."""
    if t1 <= t0:
        return [(t0, t1)]
    cuts = sorted({t0, t1, *(c for lo, hi, _ in active for c in (lo, hi) if t0 < c < t1)})
    out = []
    for a, b in itertools.pairwise(cuts):
        n = 1
        if any(lo < b and a < hi for lo, hi, _ in active):
            n = max(1, math.ceil((b - a) / FREE_SPACE_STEP - 1e-9))
        ends = [a + (b - a) * k / n for k in range(n)] + [b]  # the last piece ends at b exactly
        out.extend(itertools.pairwise(ends))
    return out


def dynos(t0: float, t1: float, active: list[tuple[float, float, np.ndarray]]) -> np.ndarray:
    """DYNOS over [t0, t1] from ω = 0: ω_r = a Δt²/2 (+ the velocity gained carried on to t1),
    ω_v = a Δt, for each constant a acting in the piece."""
    out = np.zeros(6)
    for lo, hi, acc in active:
        a, b = max(t0, lo), min(t1, hi)
        if b <= a:
            continue
        dt, rest = b - a, t1 - b
        out[:3] += 0.5 * acc * dt * dt + acc * dt * rest
        out[3:] += acc * dt
    return out


@dataclass
class SampleLayer:
    """The actual state, the estimate and the records of one simulated sample."""

    nav: CovarianceLayer
    rng: np.random.Generator
    actual_propagator: Any
    world: World | None
    x_actual: np.ndarray | None = None
    dx_hat: np.ndarray | None = None  # estimated deviation of the augmented state's [x, x_s]
    make_propagator: Any = None  # environment -> propagator, for the actual dynamics with drawn GMs
    actual_env: Environment | None = None  # the actual world's constants before the draws
    world_env: Environment | None = None  # the actual world after the draws of dynamic parameters
    parameters: dict[str, float] = field(default_factory=dict)  # drawn deviations of the parameters
    plugins: dict[int, Any] = field(default_factory=dict)  # the measurements in the actual world
    residuals: list[dict[str, Any]] = field(default_factory=list)
    pending_ddv: np.ndarray | None = None  # an execution error drawn by a guidance event for its impulse
    # X̃ − X_ref: how far re-centring (an extended filter, quasi_linear) has moved the nominal from the
    # targeted reference a linear guidance law corrects to; mapped like δX̂, zeroed by a guidance event
    offset: np.ndarray = field(default_factory=lambda: np.zeros(6))
    nis: list[tuple[float, float, int]] = field(default_factory=list)  # (et, NIS, dof)
    nees: list[tuple[float, float, int]] = field(default_factory=list)

    # -- start
    def start(self, t: float, x_nominal: np.ndarray, p_state: np.ndarray) -> dict[str, Any]:
        """The actual initial state: the nominal plus an error drawn from the actual initial
        covariance (the world's, else the assumed one)."""
        p_actual = p_state
        if self.world is not None and self.world.initial_covariance is not None:
            p_actual = np.array(self.world.initial_covariance.matrix())
        error = self.rng.multivariate_normal(np.zeros(6), p_actual)
        self.x_actual = x_nominal + error
        self.dx_hat = np.zeros(self.nav.layout.estimated.stop)
        self.draw_parameters()
        return {"injection_error_km": [float(c) for c in error[:3]],
                "injection_error_km_s": [float(c) for c in error[3:]]}

    def draw_parameters(self, shared: dict[str, float] | None = None) -> None:
        """The actual parameters, δ ~ N(0, σ²) each, in the order of their declaration; the actual
        propagator then flies with the drawn GMs. `shared`: deviations the actual world already has
        (a released probe flies in its bus's world: interpreter/navigation/probes.py), kept as they are."""
        env = self.actual_env
        for p in self.nav.params:
            if shared is not None and p.name in shared:
                self.parameters[p.name] = shared[p.name]
                continue
            if p.name.startswith("gm.") and env is not None and env.gm(p.body) != self.nav.env.gm(p.body):
                continue  # the actual world gives this GM: known, not drawn (generalized.ActualLayer)
            if p.name in ephemeris_offsets(self.world):
                continue  # and these elements (actual_environment has them)
            self.parameters[p.name] = float(self.rng.normal(0.0, p.sigma))
        dynamic = {p.name: self.parameters[p.name] for p in self.nav.params
                   if p.dynamic and p.name in self.parameters}
        if dynamic and env is not None and self.make_propagator is not None:
            self.world_env = env.shifted(dynamic)
            self.actual_propagator = self.make_propagator(self.world_env)

    # -- between stops
    def advance(self, t0: float, t1: float, phi_a: np.ndarray) -> None:
        """δX̂⁻ = Φ_A δX̂⁺ (6.9)-(6.10); the actual state through the actual dynamics and the
        unmodeled accelerations (6.1), DYNOS, and the dynamic noise's kick at t1 (dynamic_kick)."""
        e = self.nav.layout.estimated
        self.dx_hat = phi_a[e, e] @ self.dx_hat
        if np.any(self.offset):
            self.offset = phi_a[:6, :6] @ self.offset
        x = self.x_actual
        for a, b in self._pieces(t0, t1):
            arc = self.actual_propagator.propagate(a, x, b)
            if arc.stopped_by is not None and arc.t1 != b:
                raise NavigationError(f"the actual trajectory hits {arc.stopped_by.spec.body} at "
                                      f"{et_to_iso(arc.t1)}", arc.t1, "actual")
            x = arc.x1 + self._unmodeled(a, b)  # X = Z + ω (6.1), ω folded into X at once
        kick = self.dynamic_kick(t0, t1)
        self.x_actual = x if kick is None else x + kick

    def dynamic_noise(self) -> Any:
        """K1..K3 of the actual world's dynamic noise: its own, else the assumed world's (the
        generalized covariance's Q', generalized.ActualLayer); None without any."""
        if self.world is not None and self.world.dynamic_noise is not None:
            return self.world.dynamic_noise
        return self.nav.noise

    def dynamic_kick(self, t0: float, t1: float) -> np.ndarray | None:
        """w ~ N(0, Q'(Δt)) over the filter's interval [t0, t1], Q' = diag(K Δt⁴/4, K Δt²) of
        STEAP (5.23) (the filter's model x_k+1 = Φ x_k + q_k, (5.2), made true); None, drawing
        nothing, without dynamic noise."""
        k = self.dynamic_noise()
        if k is None or not np.any(np.asarray(k, dtype=float)):
            return None
        q = np.diag(estimation.dynamic_noise(k, abs(t1 - t0)))
        return np.sqrt(q) * self.rng.standard_normal(6)

    def _intervals(self) -> list[tuple[float, float, np.ndarray]]:
        return unmodeled_intervals(self.world, self.nav.static_time)

    def _pieces(self, t0: float, t1: float) -> list[tuple[float, float]]:
        return free_space_pieces(t0, t1, self._intervals())

    def _unmodeled(self, t0: float, t1: float) -> np.ndarray:
        return dynos(t0, t1, self._intervals())

    # -- measurements
    def observe(self, item: Any, obs: Any, et: float, x_actual_earth: np.ndarray) -> float | None:
        """The actual measurement Y = F(X) + b + ν (6.3)-(6.4); None if the actual geometry hides it."""
        plugin = self.plugins.get(id(item.plugin))
        if plugin is None:  # at the actual station locations
            world = self.world_env or self.actual_env  # an optical measurement sees the actual ephemeris
            plugin = self.plugins[id(item.plugin)] = item.plugin.shifted(self.parameters, world)
        actual = plugin.observe(et, x_actual_earth)
        if isinstance(actual, str):
            return None
        bias = self.parameters.get(item.plugin.bias_parameter, 0.0) if item.plugin.bias_parameter else 0.0
        sigma = actual_noise_sigma(self.world, item.ident, actual.sigma)
        return actual.value + bias + float(self.rng.normal(0.0, sigma))

    def update(self, et: float, item: Any, obs: Any, y: float, h_a: np.ndarray, j: float,
               gain: np.ndarray) -> dict[str, Any]:
        """ε = Y − (F(X̃) + H δX̂) (6.5)-(6.8); δX̂⁺ = δX̂⁻ + K ε (6.11)-(6.12)."""
        e = self.nav.layout.estimated
        predicted = obs.value + float(h_a[0, e] @ self.dx_hat)
        eps = y - predicted
        self.dx_hat = self.dx_hat + gain[e, 0] * eps
        ratio = eps / math.sqrt(j)
        self.nis.append((et, ratio * ratio, 1))
        record = {"et": et, "utc": et_to_iso(et), "kind": obs.kind, "site": obs.site, "observed": y,
                  "residual": eps, "sigma": math.sqrt(j), "ratio": ratio}
        self.residuals.append(record)
        return record

    # -- events
    def impulse(self, dv_commanded: np.ndarray, errors: ExecutionErrorModel | None) -> dict[str, Any]:
        """The actual impulse: the commanded ΔV plus execution errors drawn from the actual world's
        model (7.4), (7.21); the nominal takes the commanded one."""
        ddv = np.zeros(3)
        model = self.actual_execution() or errors
        if self.pending_ddv is not None:
            ddv, self.pending_ddv = self.pending_ddv, None
        elif model is not None and np.linalg.norm(dv_commanded) > 0:
            ddv = sample_execution_errors(dv_commanded, model, self.rng)
        self.x_actual = self.x_actual.copy()
        self.x_actual[3:] += dv_commanded + ddv
        return {"execution_error_m_s": [float(c) * 1e3 for c in ddv]}

    def reference_deviations(self, x_nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The actual deviation and its estimate from the targeted reference (X − X_ref, X̂ − X_ref):
        what a linear guidance law (7.24) acts on, whatever re-centring has done to the nominal."""
        return self.x_actual - x_nominal + self.offset, self.dx_hat[:6] + self.offset

    def retargeted(self) -> np.ndarray:
        """(7.6)-(7.7) after a guidance event: the nominal moves to the estimate, which becomes the
        reference (δX̂ = 0, no offset); returns the shift of the nominal."""
        shift = self.dx_hat[:6].copy()
        self.dx_hat = np.zeros_like(self.dx_hat)
        self.offset = np.zeros(6)
        return shift

    def actual_execution(self) -> ExecutionErrorModel | None:
        return execution_model(self.world.execution) if self.world is not None else None

    def recenter(self) -> dict[str, Any]:
        """Quasi-linear event (6.14): X̃⁺ = X̃⁻ + δX̂⁻, δX̂⁺ = 0; returns the shift of the nominal."""
        shift = np.zeros(6)
        shift[:] = self.dx_hat[:6]
        self.dx_hat = np.zeros_like(self.dx_hat)
        self.offset = self.offset + shift
        return {"shift_km": [float(c) for c in shift[:3]], "shift_km_s": [float(c) for c in shift[3:]]}

    # -- reports
    def deviations(self, x_nominal: np.ndarray) -> dict[str, Any]:
        """Actual deviation δX = X − X̃, estimate δX̂ and estimation error δe = δX̂ − δX (6.13)."""
        dx = self.x_actual - x_nominal
        err = self.dx_hat[:6] - dx
        p = self.nav.knowledge()[:6, :6]
        try:
            nees = float(err @ np.linalg.solve(p, err))
        except np.linalg.LinAlgError:
            nees = math.nan
        return {"actual_deviation": _vec(dx), "estimate": _vec(self.dx_hat[:6]), "estimation_error": _vec(err),
                "nees": nees}


def _vec(x: np.ndarray) -> dict[str, list[float]]:
    return {"r_km": [float(c) for c in x[:3]], "v_km_s": [float(c) for c in x[3:6]]}


def simulation_summary(ctx: Any, v: Any) -> dict[str, Any]:
    """The sample's consistency and errors for summary.json: NIS against its χ² bounds, the
    residual-ratio histogram of STEAP §6.4, the divergence flag, the final deviations and the drawn
    actual parameters."""
    from mis.interpreter.montecarlo import statistics

    sample: SampleLayer = ctx.sample
    ratios = np.array([r["ratio"] for r in sample.residuals])
    ets = np.array([r["et"] for r in sample.residuals])
    out: dict[str, Any] = {"seed": ctx.seed, "index": ctx.sample_index, "residuals": int(ratios.size),
                           "final": sample.deviations(v.x), "parameters": dict(sample.parameters)}
    if ratios.size:
        out["nis"] = statistics.chi2_consistency(ratios * ratios, 1)
        out["residual_ratio_histogram"] = statistics.residual_ratio_histogram(ratios)
        out["divergence"] = statistics.divergence(ratios, ets)
        if out["divergence"]["start_et"] is not None:
            out["divergence"]["start_utc"] = et_to_iso(out["divergence"]["start_et"])
    return out


# -- what every number of a sample is: actual, estimated or error (issue 14, finding 4) -----------

ELEMENT_ERRORS = ("a_km", "e", "i_deg", "raan_deg", "argp_deg", "rp_km", "ra_km", "r_km")
BPLANE_ERRORS = ("bdt_km", "bdr_km", "b_km", "ltof_s", "c3_km2_s2", "v_inf_km_s", "rp_km")
ANGLES = ("raan_deg", "argp_deg", "i_deg")


def differences(estimated: dict[str, Any], actual: dict[str, Any], keys: tuple[str, ...]) -> dict[str, float]:
    """estimated − actual for each number both have (angles wrapped to (−180, 180])."""
    out: dict[str, float] = {}
    for k in keys:
        a, b = estimated.get(k), actual.get(k)
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and math.isfinite(a) and math.isfinite(b):
            d = float(a) - float(b)
            out[k] = -((-d + 180.0) % 360.0 - 180.0) if k in ANGLES else d
    return out


def flown(sample: SampleLayer, t0: float, x: np.ndarray, t1: float) -> np.ndarray:
    """The actual state carried from t0 to t1 by the actual dynamics and the unmodeled accelerations
    (as SampleLayer.advance, without the dynamic noise's kicks, so no random number is drawn)."""
    for a, b in sample._pieces(t0, t1) if t1 != t0 else ():
        arc = sample.actual_propagator.propagate(a, x, b)
        if arc.stopped_by is not None and arc.t1 != b:
            raise NavigationError(f"the actual trajectory hits {arc.stopped_by.spec.body} at {et_to_iso(arc.t1)}",
                                  arc.t1, "actual")
        x = arc.x1 + sample._unmodeled(a, b)
    return x


def label_record(ctx: Any, record: dict[str, Any]) -> dict[str, Any]:
    """A simulated sample's event record with every orbit number labelled: `elements` and `bplane`
    of the actual (flown) trajectory, `estimated_elements` and `estimated_bplane` of the filter's
    estimate X̂ = X̃ + δX̂ (the B-plane with the filter's σ), and `elements_error`, `bplane_error`
    = estimated − actual; `nominal_bplane` keeps the sample's nominal X̃'s own. At the event's epoch, or at a prediction's `to_et` (the actual carried
    there without noise, the estimate by the assumed propagator). Elements use the assumed GM for
    both, so their difference is the state's error alone. Records without elements are unchanged."""
    from mis.interpreter.run.context import Vehicle, bplane_record, vehicle_elements

    sample, v = ctx.sample, ctx.vehicle
    if sample is None or sample.x_actual is None or v.x is None or not isinstance(record.get("elements"), dict):
        return record
    center = record["elements"].get("center")
    t = record.get("to_et", v.et)
    x_hat = v.x + sample.dx_hat[:6]
    try:
        x_act = flown(sample, v.et, sample.x_actual.copy(), t)
        if t != v.et:
            x_hat = ctx.propagator.propagate(v.et, x_hat, t).x1
    except (PropagationError, NavigationError, ValueError) as e:  # a prediction one of them cannot reach
        record["elements_error"] = None
        record["labelling"] = f"no actual/estimated states at {et_to_iso(t)}: {e}"
        return record
    actual = vehicle_elements(ctx, Vehicle(v.name, t, x_act, v.mass), center)
    estimated = vehicle_elements(ctx, Vehicle(v.name, t, x_hat, v.mass), center)
    record = {**record, "elements": actual, "estimated_elements": estimated,
              "elements_error": differences(estimated, actual, ELEMENT_ERRORS)}
    b = record.get("bplane")
    if isinstance(b, dict) and b.get("center"):
        pole = b.get("pole", "ecliptic")
        b_act = bplane_record(ctx, b["center"], t, x_act, pole)
        b_est = bplane_record(ctx, b["center"], t, x_hat, pole)
        sigmas = {k: val for k, val in b.items() if k.startswith(("sigma_", "rho", "smaa", "smia", "theta"))
                  or k == "control"}
        record["nominal_bplane"] = b  # the sample's nominal (the trajectory the filter is linearised about)
        record["bplane"] = b_act
        record["estimated_bplane"] = {**b_est, **sigmas} if b_est is not None else None
        record["bplane_error"] = differences(b_est, b_act, BPLANE_ERRORS) if b_est and b_act else None
    return record


def label_final(ctx: Any, final: dict[str, Any]) -> dict[str, Any]:
    """The final state of a simulated sample: r_km, v_km_s and elements of the actual trajectory,
    estimated_* of the filter's estimate, elements_error = estimated − actual."""
    sample, v = ctx.sample, ctx.vehicle
    if sample is None or sample.x_actual is None or v.x is None:
        return final
    from mis.interpreter.run.context import Vehicle, vehicle_elements

    x_hat = v.x + sample.dx_hat[:6]
    center = (final.get("elements") or {}).get("center")
    actual = vehicle_elements(ctx, Vehicle(v.name, v.et, sample.x_actual, v.mass), center)
    estimated = vehicle_elements(ctx, Vehicle(v.name, v.et, x_hat, v.mass), center)
    out_act, out_est = ctx.to_output(sample.x_actual, v.et), ctx.to_output(x_hat, v.et)
    return {**final, "r_km": [float(c) for c in out_act[:3]], "v_km_s": [float(c) for c in out_act[3:]],
            "elements": actual, "estimated_r_km": [float(c) for c in out_est[:3]],
            "estimated_v_km_s": [float(c) for c in out_est[3:]], "estimated_elements": estimated,
            "elements_error": differences(estimated, actual, ELEMENT_ERRORS)}
