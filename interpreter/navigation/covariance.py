"""The covariance layer of a run (covariance mode, STEAP ERRAN): the augmented state's layout,
the knowledge covariance P_K (the filter's) and the control covariance P_C, the measurement
plan, and what happens to them between and at measurements.

- Between stops: P_K and P_C are predicted with the augmented STM (5.6)-(5.12), whose Θ
  columns for dynamic parameters (body GMs, target-body ephemeris elements: Environment.shifted)
  are found by central differences of the propagation, as STEAP does (5.34); plus the dynamic
  noise Q of (5.23).
- A prediction's B-plane is that of the state relative to the target body, x − X_body(elements)
  (relative_map), so an uncertain ephemeris of the body counts in it.
- At a measurement: P_K is updated by the scenario's estimator; P_C never is (7.3).
- Guidance events change P_K and P_C (steap-overview §6; interpreter/run/handlers/guidance.py).
- With a `world actual`, `actual` (interpreter/navigation/generalized.py) carries the actual statistics of the
  same filter's estimation error alongside (STEAP ch. 8), through the same Φ_A, H_A and gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mis.interpreter.frontend.graph import EventGraph
from mis.interpreter.frontend.model.scenario import Scenario, Schedule
from mis.interpreter.frontend.model.types import TimeSpec
from mis.stdlib import catalog, ephemeris_elements, estimation
from mis.stdlib.bodies import BODIES
from mis.stdlib.environment import Environment
from mis.stdlib.frames import earth_fixed_and_rate
from mis.stdlib.measurements import GeocentricStation, GeodeticStation, star_direction
from mis.stdlib.observations import GroundSite, Observation
from mis.stdlib.timescales import et_to_iso

R_EARTH = 6378.137  # km, for station-location sigmas in angle


class NavigationError(RuntimeError):
    """A covariance that cannot be carried on (singular innovation, not positive definite)."""

    def __init__(self, message: str, et: float, event: str):
        super().__init__(message)
        self.et, self.event = et, event


@dataclass(frozen=True)
class Parameter:
    name: str
    sigma: float
    partition: str  # solve_for | consider | ignore
    dynamic: bool  # enters the dynamics (Θ) rather than the measurements
    body: str | None = None


def parameters(s: Scenario, schedules: list[Schedule] | None = None) -> list[Parameter]:
    """Every uncertain parameter the scenario declares, with its prior and partition; measurement
    biases of `schedules` only (default: the main vehicle's)."""
    out: list[Parameter] = []
    if s.mission.srp_cr_sigma is not None:
        out.append(Parameter("srp.cr", s.mission.srp_cr_sigma.sigma, s.mission.srp_cr_sigma.partition, True))
    for b in s.bodies:
        if b.gm_sigma is not None:
            out.append(Parameter(f"gm.{b.name}", b.gm_sigma.sigma, b.gm_sigma.partition, True, b.name))
        if b.ephemeris_sigma is not None:  # STEAP PLND/MUND: the target-body ephemeris elements
            part = b.ephemeris_sigma.partition
            for element, sigma in b.ephemeris_sigma.values().items():
                out.append(Parameter(f"ephem.{b.name}.{element}", sigma, part, True, b.name))
    for st in s.stations:
        if st.location_sigma is not None and not st.geocentric:
            sig, part = st.location_sigma.sigma, st.location_sigma.partition
            for comp, value in (("lat", sig / R_EARTH), ("lon", sig / (R_EARTH * max(math.cos(st.lat), 1e-6))),
                                ("alt", sig)):
                out.append(Parameter(f"station.{st.name}.{comp}", value, part, False))
    for sched in main_schedules(s) if schedules is None else schedules:
        for i, m in enumerate(sched.measurements):
            if getattr(m, "bias", None) is not None:
                out.append(Parameter(f"bias.{measurement_id(sched, i)}", m.bias.sigma, m.bias.partition, False))
    return out


def difference_step(env: Environment, name: str, body: str) -> float:
    """The step δ of the central differences for a dynamic parameter: 1e-7 of the GM, an
    element offset that moves the body by about 1e-7 of its distance (1e-7 of a, 1e-7 in e,
    1e-7 rad in the angles), or 0.05 in the radiation-pressure coefficient."""
    if name.startswith("ephem."):
        return 1e-7 * BODIES[body].a_parent if name.endswith(".a") else 1e-7
    if name == "srp.cr":
        return 0.05  # the acceleration is linear in Cr: a large step loses nothing and beats the integrator's noise
    return max(env.gm(body) * 1e-7, 1e-9)


def main_schedules(s: Scenario) -> list[Schedule]:
    """The schedules of the main vehicle: those that name no released probe."""
    probes = s.probe_vehicles()
    return [sched for sched in s.schedules if sched.vehicle not in probes]


def probe_schedules(s: Scenario, vehicle: str) -> list[Schedule]:
    """The schedules of a released vehicle (a main probe, or a miniprobe NAME_k, which a schedule
    names by itself or by its `mini` declaration)."""
    probes = s.probe_vehicles()
    return [sched for sched in s.schedules if sched.vehicle in probes and vehicle in probes[sched.vehicle][1]]


def measurement_id(sched: Schedule, index: int) -> str:
    m = sched.measurements[index]
    site = getattr(m, "station", None) or getattr(m, "sensor", "")
    return f"{sched.name}.{m.plugin}.{site}.{index}"


def layout_of(params: list[Parameter]) -> estimation.Layout:
    """STEAP (5.1)/(8.4): [x, solve-for, dynamic consider, measurement consider, ignore]."""
    pick = [p for p in params if p.partition != "ignore"]
    return estimation.Layout(
        solve_for=tuple(p.name for p in pick if p.partition == "solve_for"),
        dynamic_consider=tuple(p.name for p in pick if p.partition == "consider" and p.dynamic),
        measurement_consider=tuple(p.name for p in pick if p.partition == "consider" and not p.dynamic),
    )


# ---- the measurement plan ------------------------------------------------------------------------


@dataclass(order=True)
class Planned:
    et: float
    order: int
    schedule: str = field(compare=False)
    ident: str = field(compare=False)
    plugin: Any = field(compare=False)


def epochs(sched: Schedule, graph: EventGraph, index: int = 0) -> list[float]:
    """The epochs of a schedule's window (its times must be known before the run); of a `file`
    schedule, the epochs at which the file has its measurement number `index`."""
    w = sched.window
    if w is None:
        m = sched.measurements[index]
        return [t.et for t in sched.tracking if t.kind == m.plugin and t.station == getattr(m, "station", None)]
    if w.times is not None:
        found = [graph.static_time(t) for t in w.times]
    else:
        start, stop = graph.static_time(w.start), graph.static_time(w.stop)
        if start is None or stop is None:
            found = [None]
        else:
            n = int(math.floor((stop - start) / w.step + 1e-9))
            found = [start + k * w.step for k in range(n + 1)]
    if any(t is None for t in found):
        raise ValueError(f"schedule '{sched.name}': its window must be at known times (T0, epochs or "
                         "events with known times), not geometric events")
    return sorted(t for t in found if t is not None)


def plan(s: Scenario, graph: EventGraph, env: Environment,
         schedules: list[Schedule] | None = None) -> list[Planned]:
    """The measurements of `schedules` (default: the main vehicle's) in time order."""
    out: list[Planned] = []
    for sched in main_schedules(s) if schedules is None else schedules:
        for i in range(len(sched.measurements)):
            plugin = instrument(s, sched, i, env)
            out.extend(Planned(t, i, sched.name, plugin.ident, plugin) for t in epochs(sched, graph, i))
    return sorted(out)


def instrument(s: Scenario, sched: Schedule, i: int, env: Environment) -> Any:
    """The measurement-type plugin (stdlib/observations.py) of a schedule's measurement number i,
    with its station or star."""
    m = sched.measurements[i]
    refs: dict[str, Any] = {}
    if hasattr(m, "station"):
        st = next(st for st in s.stations if st.name == m.station)
        model = GeocentricStation() if st.geocentric else GeodeticStation(st.lat, st.lon, st.alt)
        refs["station"] = GroundSite(st.name, model, st.min_elevation)
    if getattr(m, "star", None) is not None:
        star = next(st for st in s.stars if st.name == m.star)
        refs["star"] = star_direction(star.ra, star.dec)
    return catalog.load(catalog.spec("measurement", m.plugin))(m, env, refs, measurement_id(sched, i))


# ---- the layer -----------------------------------------------------------------------------------


class CovarianceLayer:
    """P_K and P_C of one vehicle along the nominal, and the measurement plan: of the main vehicle,
    or with `schedules` those of a released probe (interpreter/navigation/probes.py)."""

    def __init__(self, s: Scenario, graph: EventGraph, env: Environment, make_propagator,
                 schedules: list[Schedule] | None = None):
        self.scenario = s
        self.graph = graph
        self.params = parameters(s, schedules)
        self.layout = layout_of(self.params)
        self.filter = catalog.load(catalog.spec("estimator", s.mission.estimator.plugin))(s.mission.estimator, env)
        self.plan = plan(s, graph, env, schedules)
        self.next = 0  # index of the next planned measurement
        self.noise = next((w.dynamic_noise for w in s.worlds if w.name == "assumed" and w.dynamic_noise), None)
        self.env, self.make_propagator = env, make_propagator
        self.perturbed: dict[str, tuple[Any, Any, float]] = {}
        for p in self.params:
            if p.dynamic and p.name in self.layout.names:
                self.perturb(p.name, p.body)
        self.p_control: Any = None
        self.counts = {"processed": 0, "skipped": 0}
        self.actual: Any = None  # generalized.ActualLayer, with a `world actual` in covariance mode

    def perturb(self, name: str, body: str) -> None:
        """Propagators with the dynamic parameter `name` (the GM or an ephemeris element of `body`)
        moved by ±δ, for its Θ column (central differences of the propagation, STEAP (5.34))."""
        delta = difference_step(self.env, name, body)
        plus, minus = (self.make_propagator(self.env.shifted({name: sign * delta})) for sign in (1.0, -1.0))
        self.perturbed[name] = (plus, minus, delta)

    # -- state of the layer
    def start(self, p_state: np.ndarray) -> None:
        n = self.layout.n
        p0 = np.zeros((n, n))
        p0[:6, :6] = p_state
        sig = {p.name: p.sigma for p in self.params}
        for i, name in enumerate(self.layout.names[6:], start=6):
            p0[i, i] = sig[name] ** 2
        self.filter.start(p0, self.layout)
        self.p_control = p0.copy()
        if self.actual is not None:
            self.actual.start(p_state)

    @property
    def started(self) -> bool:
        return self.p_control is not None

    def knowledge(self) -> np.ndarray:
        return self.filter.matrix

    def due(self, until: float) -> float | None:
        """The epoch of the next planned measurement, if it is not after `until`."""
        if not self.started:
            return None
        if self.next < len(self.plan) and self.plan[self.next].et <= until:
            return self.plan[self.next].et
        return None

    def skip_before(self, et: float) -> None:
        while self.next < len(self.plan) and self.plan[self.next].et < et - 1e-6:
            self.next += 1

    # -- between stops
    def thetas(self, t0: float, x0: np.ndarray, t1: float) -> dict[str, np.ndarray]:
        """Θ = d x(t1)/d GM over [t0, t1] of every perturbed parameter (central differences)."""
        out: dict[str, np.ndarray] = {}
        for name, (plus, minus, delta) in self.perturbed.items():
            xp = plus.propagate(t0, x0, t1).x1
            xm = minus.propagate(t0, x0, t1).x1
            out[name] = (xp - xm) / (2 * delta)
        return out

    @staticmethod
    def augmented(lay: estimation.Layout, phi: np.ndarray, thetas: dict[str, np.ndarray]) -> np.ndarray:
        """Φ_A of a layout from Φ and the Θ columns by name (measurement parameters have none)."""

        def block(names: tuple[str, ...]) -> np.ndarray | None:
            cols = [thetas.get(n, np.zeros(6)) for n in names]
            return np.column_stack(cols) if cols else None

        return lay.transition(phi, block(lay.solve_for), block(lay.dynamic_consider), block(lay.ignore))

    def transition(self, t0: float, x0: np.ndarray, t1: float, phi: np.ndarray) -> np.ndarray:
        """Φ_A over [t0, t1]: Φ and the Θ columns of the dynamic parameters (central differences)."""
        return self.augmented(self.layout, phi, self.thetas(t0, x0, t1))

    def static_time(self, t: TimeSpec) -> float | None:
        return self.graph.static_time(t)

    def advance(self, t0: float, x0: np.ndarray, t1: float, phi: np.ndarray) -> np.ndarray | None:
        """Predict P_K and P_C over [t0, t1]; returns the augmented STM used."""
        if not self.started or t1 == t0:
            return None
        thetas = self.thetas(t0, x0, t1)
        phi_a = self.augmented(self.layout, phi, thetas)
        q_a = None
        if self.noise is not None:
            q_a = self.layout.noise(estimation.dynamic_noise(self.noise, abs(t1 - t0)))
        self.filter.predict(phi_a, q_a)
        self.p_control = np.asarray(estimation.predict(self.p_control, phi_a, q_a))
        if self.actual is not None:
            self.actual.advance(t0, x0, t1, self.augmented(self.actual.layout, phi, thetas))
        return phi_a

    # -- at a measurement epoch
    def measure(self, et: float, x_earth: np.ndarray, sample: Any = None,
                x_actual_earth: np.ndarray | None = None) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """Process every measurement planned at `et` (with a sample: the actual measurement and the
        estimate's update); returns the measurement records and the residual records."""
        records, residuals = [], []
        earth = earth_fixed_and_rate(et)  # once per epoch, for every station
        while self.next < len(self.plan) and abs(self.plan[self.next].et - et) <= 1e-6:
            item = self.plan[self.next]
            self.next += 1
            obs = item.plugin.observe(et, x_earth, earth)
            y = None
            if not isinstance(obs, str) and sample is not None:
                y = sample.observe(item, obs, et, x_actual_earth)
                if y is None:
                    obs = "not visible in the actual world"
            if isinstance(obs, str):
                self.counts["skipped"] += 1
                continue
            record, h_a, j, gain = self._process(item, obs, et)
            records.append(record)
            if sample is not None:
                residuals.append(sample.update(et, item, obs, y, h_a, j, gain))
        return records, residuals

    def _process(self, item: Planned, obs: Observation, et: float):
        partials = {k: v for k, v in obs.partials.items() if k in self.layout.names}
        h_a = self.layout.observation(obs.h, partials)
        r = np.array([[obs.sigma**2]])
        try:
            j = float(self.filter.innovation_covariance(h_a, r)[0, 0])
            gain = self.filter.update(h_a, r)
        except (estimation.SingularInnovationError, estimation.CovarianceError) as e:
            raise NavigationError(f"{obs.kind} from {obs.site} at {et_to_iso(et)}: {e}", et, item.schedule) from None
        self.counts["processed"] += 1
        if self.actual is not None:
            self.actual.update(item, obs, gain)
        record = {"et": et, "utc": et_to_iso(et), "schedule": item.schedule, "kind": obs.kind, "site": obs.site,
                  "value": obs.value, "sigma": obs.sigma, "sigma_predicted": math.sqrt(max(j, 0.0))}
        return record, h_a, j, gain

    # -- reports
    def state_sigmas(self, p: np.ndarray | None = None) -> dict[str, Any]:
        p = self.knowledge() if p is None else p
        d = np.sqrt(np.clip(np.diag(p)[:6], 0.0, None))
        return {"sigma_r_km": [float(c) for c in d[:3]], "sigma_v_km_s": [float(c) for c in d[3:]],
                "sigma_rss_r_km": float(np.linalg.norm(d[:3])), "sigma_rss_v_km_s": float(np.linalg.norm(d[3:]))}

    def record(self, et: float) -> dict[str, Any]:
        p = self.knowledge()
        out = {"et": et, "utc": et_to_iso(et), "P": p[:6, :6].tolist(), **self.state_sigmas(p),
               "P_control": np.asarray(self.p_control)[:6, :6].tolist()}
        if self.layout.n > 6:
            out["parameters"] = {name: float(math.sqrt(max(p[i, i], 0.0)))
                                 for i, name in enumerate(self.layout.names) if i >= 6}
        if self.actual is not None and self.actual.started:
            out.update(self.actual.record())
        return out

    def predicted(self, phi: np.ndarray, t0: float, x0: np.ndarray, t1: float) -> tuple[np.ndarray, np.ndarray]:
        """P_K and P_C propagated to t1 without data (STEAP PRED): the 6x6 state blocks."""
        pk, pc, _ = self.predicted_full(phi, t0, x0, t1)
        return pk[:6, :6], pc[:6, :6]

    def predicted_full(self, phi: np.ndarray, t0: float, x0: np.ndarray,
                       t1: float) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """P_K and P_C over the augmented layout propagated to t1 without data, and the Θ columns used."""
        thetas = self.thetas(t0, x0, t1)
        phi_a = self.augmented(self.layout, phi, thetas)
        q_a = None
        if self.noise is not None:
            q_a = self.layout.noise(estimation.dynamic_noise(self.noise, abs(t1 - t0)))
        pk = phi_a @ self.knowledge() @ phi_a.T + (0 if q_a is None else q_a)
        pc = phi_a @ np.asarray(self.p_control) @ phi_a.T + (0 if q_a is None else q_a)
        return pk, pc, thetas

    def predicted_actual(self, phi: np.ndarray, t0: float, x0: np.ndarray, t1: float,
                         thetas: dict[str, np.ndarray] | None = None,
                         relative: tuple[str, str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The actual second moment E[x̃ x̃ᵀ] (6x6) and mean E[x̃] (6) propagated to t1 without data;
        with `relative` (body, centre), of the state relative to the body (see `relative`)."""
        thetas = self.thetas(t0, x0, t1) if thetas is None else thetas
        phi_a = self.augmented(self.actual.layout, phi, thetas)
        transform = None if relative is None else self.relative_map(self.actual.layout, *relative, t1)
        return self.actual.predicted(t0, x0, t1, phi_a, transform)

    def relative_map(self, layout: estimation.Layout, body: str, center: str, et: float) -> np.ndarray:
        """T (6 x n) with x − x_body = T [x, parameters]: the state relative to `body` (as the B-plane
        of a prediction event takes it) when the ephemeris elements in the layout move the body
        relative to `center`, the state's origin (ephemeris_elements.state_partials; TARPRL)."""
        t = np.zeros((6, layout.n))
        t[:, :6] = np.eye(6)
        eph, cache = self.env.ephemeris, {}
        for i, name in enumerate(layout.names):
            if name.startswith("ephem."):
                _, moved, element = name.split(".")
                if moved not in cache:
                    cache[moved] = ephemeris_elements.state_partials(eph, moved, body, center, et)
                t[:, i] = -cache[moved][:, ephemeris_elements.element_index(element)]
        return t

    def relative(self, p: np.ndarray, body: str, center: str, et: float) -> np.ndarray:
        """The 6x6 covariance of the state relative to `body` from the augmented `p` (relative_map)."""
        t = self.relative_map(self.layout, body, center, et)
        return t @ p @ t.T
