"""Generalized covariance of covariance mode (STEAP ch. 8, GNAVM, GENGID): with a `world actual`,
the actual statistics of the estimation error x̃ = x̂ − x' of the filter as built (its gains from the
assumed model, navigation.CovarianceLayer) when the data come from the actual world, linearised
about the nominal.

Carried on the augmented layout of the filter plus an `ignore` tail (8.4): the parameters declared
`ignore`, and `gm.<body>` for a body whose GM the actual world changes, or `ephem.<body>.<element>`
for an element its `ephemeris_offset` moves, which the filter does not carry. For the error vector
e = [x̃, x̃_s, −u', −v', −w'] its covariance and mean (the second moment is cov + mean meanᵀ,
(8.32)), and for the actual deviation d = [x', x'_s, u', v', w'] from the nominal the control
covariance and mean (8.63)-(8.64):

- start: P'_0 the actual world's initial covariance (else the assumed one); parameter priors as
  assumed, except a GM the actual world gives, which is known: mean δμ = GM' − GM, variance 0 (and
  so an ephemeris element offset: mean δ, variance 0); E[e_0] = −E[d_0] (8.27)-(8.28);
- between stops: e⁻ = Φ_A e⁺ − ω, d⁻ = Φ_A d⁺ + ω (8.14), (8.23), (8.35)-(8.43), with Θ of the
  GMs and ephemeris elements (navigation.py) and the actual dynamic noise Q' (8.44); ω is DYNOS's
  free-space integral of the unmodeled accelerations over the pieces simulate mode folds them in
  over, mapped by Φ;
- at a measurement: e⁺ = (I − K H_A) e⁻ + K ν' with the filter's gain K and the actual noise R'
  (Joseph form, (8.53)-(8.61); means (8.29)-(8.31));
- at a midcourse: GENGID (STEAP steap-subroutines §13.8): S' = Γ(P'_C − P'_K)Γᵀ (second moments,
  C'_E neglected as the program does), Q̃' of the actual execution errors at E[ΔV̂'] + ΔV_UP
  (GQCOMP with zero-mean sources), P'_K⁺ = P'_K⁻ + A Q̃' Aᵀ (guidance.generalized_knowledge_update),
  then the control statistics := the knowledge ones (8.76)-(8.77);
- at any other impulse: the actual execution errors of the commanded ΔV (simulate mode's).

With the actual world equal to the assumed one every step is the filter's own, so P'_K = P_K.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mis.interpreter.navigation import simulation
from mis.interpreter.run.context import Failure
from mis.grammar.diagnostics import Diagnostic
from mis.interpreter.frontend.model.scenario import Scenario, World
from mis.interpreter.navigation.covariance import CovarianceLayer
from mis.interpreter.navigation.simulation import (
    actual_environment,
    actual_world,
    dynos,
    ephemeris_offsets,
    execution_model,
    free_space_pieces,
)
from mis.stdlib import estimation as es
from mis.stdlib import guidance
from mis.stdlib.environment import Environment
from mis.stdlib.execution import qcomp


def refusals(s: Scenario, mode: str) -> list[Diagnostic]:
    """What the generalized covariance of a covariance-mode run cannot take, as diagnostics."""
    w = actual_world(s)
    if mode != "covariance" or w is None:
        return []
    out = []
    for u in w.unmodeled_accel:
        for which, t in (("from", u.from_), ("until", u.until)):
            if t is not None and t.base == "geometric":
                out.append(Diagnostic(
                    f"covariance mode with `world actual`: the generalized covariance needs the times of "
                    f"`unmodeled_accel` before the run, not `{which} {t.describe()}`", u.span_of(),
                    code="unsupported", hints=("give a time from T0, an epoch or an event at a known time",)))
    for e in s.events:
        if e.kind == "midcourse" and getattr(e, "aimpoint", None) is not None:
            out.append(Diagnostic(
                f"covariance mode with `world actual`: midcourse '{e.name}' has an aimpoint, which the "
                "generalized covariance does not cover (STEAP GENGID: every GUIDM option but the biased "
                "aimpoint)", e.span_of("aimpoint"), code="unsupported"))
    return out


class ActualLayer:
    """The actual statistics of the filter's estimation error (and of the actual deviation)."""

    def __init__(self, nav: CovarianceLayer, s: Scenario, env: Environment):
        w: World = actual_world(s)
        self.nav, self.world = nav, w
        actual_env = actual_environment(s, env)
        named = [g.body for g in w.gm] + [g.body for g in w.gm_scale]
        offsets = {b: actual_env.gm(b) - env.gm(b) for b in dict.fromkeys(named)}
        self.gm_offset = {b: d for b, d in offsets.items() if d != 0.0}  # δμ = GM' − GM
        # the actual parameter values the world gives, as deviations: GMs and ephemeris elements
        self.known = {**{f"gm.{b}": d for b, d in self.gm_offset.items()},
                      **{n: d for n, d in ephemeris_offsets(w).items() if d != 0.0}}
        ignored = [p for p in nav.params if p.partition == "ignore"]
        names = {*nav.layout.names, *(p.name for p in ignored)}
        extra = [n for n in self.known if n not in names]
        lay = nav.layout
        self.layout = es.Layout(lay.solve_for, lay.dynamic_consider, lay.measurement_consider,
                                tuple(p.name for p in ignored) + tuple(extra))
        self.priors = {p.name: p.sigma**2 for p in nav.params}
        for n in self.known:  # the actual world gives this value: known, not drawn from a prior
            self.priors[n] = 0.0
        for p in ignored:
            if p.dynamic:
                nav.perturb(p.name, p.body)
        for name in extra:
            nav.perturb(name, name.split(".")[1])
        self.noise = w.dynamic_noise if w.dynamic_noise is not None else nav.noise
        self.execution = execution_model(w.execution)
        self.intervals = self._intervals()
        self.propagator = nav.make_propagator(env)
        self.cov: Any = None  # covariance of e (a factor when the filter carries one)
        self.mean = np.zeros(self.layout.n)
        self.control_cov = np.zeros((self.layout.n, self.layout.n))
        self.control_mean = np.zeros(self.layout.n)
        self.event: Any = None  # the node being executed (set by the runner)
        self.guided: set[str] = set()  # midcourses whose execution errors GENGID has counted

    def _intervals(self) -> list[tuple[float, float, np.ndarray]]:
        out = []
        for u in self.world.unmodeled_accel:
            ends = []
            for which, t, default in (("from", u.from_, -np.inf), ("until", u.until, np.inf)):
                et = default if t is None else self.nav.static_time(t)
                if et is None:
                    raise Failure(f"the generalized covariance needs the times of `unmodeled_accel` before "
                                  f"the run, not `{which} {t.describe()}`", None, "world actual")
                ends.append(et)
            out.append((ends[0], ends[1], np.array(u.accel)))
        return out

    @property
    def started(self) -> bool:
        return self.cov is not None

    # -- statistics
    def _matrix(self) -> np.ndarray:
        return self.cov.matrix if isinstance(self.cov, es.SqrtCovariance) else self.cov

    def _set(self, c: np.ndarray) -> None:
        sqrt = isinstance(self.cov, es.SqrtCovariance) if self.cov is not None else bool(
            getattr(self.nav.filter, "square_root", False))  # the filter's form: the same round-off
        self.cov = es.SqrtCovariance.from_matrix(c, self.layout.names) if sqrt else es.symmetrize(c)

    def moment(self) -> np.ndarray:
        """P'_K = E[e eᵀ] over the augmented layout (8.32)."""
        return es.second_moment(self._matrix(), self.mean)

    def control_moment(self) -> np.ndarray:
        """P'_C = E[d dᵀ] (8.64)."""
        return es.second_moment(self.control_cov, self.control_mean)

    # -- start
    def start(self, p_state: np.ndarray) -> None:
        n = self.layout.n
        c = np.zeros((n, n))
        w = self.world.initial_covariance
        c[:6, :6] = p_state if w is None else np.array(w.matrix())
        for i, name in enumerate(self.layout.names[6:], start=6):
            c[i, i] = self.priors[name]
        try:
            c = es.check_covariance(c, self.layout.names, "the actual initial covariance")
        except es.CovarianceError as e:
            raise Failure(str(e), None, "world actual") from None
        d = np.zeros(n)
        for name, delta in self.known.items():
            d[self.layout.index(name)] = delta
        self._set(c)
        self.mean = 0.0 - d  # the estimates start at zero (8.27)-(8.28)
        self.control_cov, self.control_mean = c.copy(), d

    # -- between stops
    def advance(self, t0: float, x0: np.ndarray, t1: float, phi_a: np.ndarray) -> None:
        """(8.14), (8.23), (8.35)-(8.43) over [t0, t1], with the unmodeled accelerations' ω."""
        if not self.started:
            return
        q_a = self._noise(t0, t1)
        self.cov = es.predict(self.cov, phi_a, q_a)
        self.mean = es.predict_mean(self.mean, phi_a)
        self.control_cov = np.asarray(es.predict(self.control_cov, phi_a, q_a))
        self.control_mean = es.predict_mean(self.control_mean, phi_a)
        omega = self.forcing(t0, x0, t1)
        if np.any(omega):
            self.mean[:6] -= omega
            self.control_mean[:6] += omega

    def _noise(self, t0: float, t1: float) -> np.ndarray | None:
        if self.noise is None:
            return None
        return self.layout.noise(es.dynamic_noise(self.noise, abs(t1 - t0)))

    def forcing(self, t0: float, x0: np.ndarray, t1: float) -> np.ndarray:
        """The actual deviation the unmodeled accelerations make over [t0, t1], at t1: each piece's
        DYNOS ω (as simulate mode folds it into the actual state) mapped on by the nominal's Φ."""
        if not any(lo < t1 and t0 < hi for lo, hi, _ in self.intervals):
            return np.zeros(6)
        pieces = free_space_pieces(t0, t1, self.intervals)
        if len(pieces) == 1:
            return dynos(t0, t1, self.intervals)
        m, x = np.zeros(6), x0
        for a, b in pieces:
            arc = self.propagator.propagate(a, x, b, stm=True)
            m = arc.stm @ m + dynos(a, b, self.intervals)
            x = arc.x1
        return m

    def predicted(self, t0: float, x0: np.ndarray, t1: float, phi_a: np.ndarray,
                  transform: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """E[x̃ x̃ᵀ] (6x6) and E[x̃] at t1 without data (PRED on the actual moments); with `transform`
        (6 x n), of transform @ e (the target-relative state error, CovarianceLayer.relative_map)."""
        q_a = self._noise(t0, t1)
        c = phi_a @ self._matrix() @ phi_a.T + (0 if q_a is None else q_a)
        m = phi_a @ self.mean
        m[:6] -= self.forcing(t0, x0, t1)
        if transform is not None:
            c, m = transform @ c @ transform.T, transform @ m
        return es.second_moment(c, m)[:6, :6], m[:6]

    # -- at a measurement
    def update(self, item: Any, obs: Any, gain: np.ndarray) -> None:
        """e⁺ = (I − K H_A) e⁻ + K ν' with the filter's gain and the actual noise (8.53)-(8.61), (8.30)."""
        partials = {k: v for k, v in obs.partials.items() if k in self.layout.names}
        h_a = self.layout.observation(obs.h, partials)
        k_a = np.zeros((self.layout.n, 1))
        k_a[:gain.shape[0]] = gain
        sigma = simulation.actual_noise_sigma(self.world, item.ident, obs.sigma)  # as simulate mode asks
        self.cov = es.joseph_update(self.cov, h_a, np.array([[sigma**2]]), k_a)
        self.mean = es.update_mean(self.mean, h_a, k_a)

    # -- events
    def after_event(self, ctx: Any, node: Any, data: dict[str, Any], x_before: np.ndarray | None) -> None:
        """After an event's handler: GENGID where the assumed covariance had its guidance update."""
        self.event = None
        if node.kind == "midcourse" and "dv_stat_m_s" in data and self.started:
            dv_update = np.array(data.get("dv_km_s", np.zeros(3)), dtype=float)
            data["actual"] = self._guidance(ctx, node.event, x_before, dv_update)
            self.guided.add(node.name)

    def _guidance(self, ctx: Any, e: Any, x_before: np.ndarray, dv_update: np.ndarray) -> dict[str, Any]:
        """GENGID (8), (9), (13), (14), (16), (18): the handler's policy about the nominal before the
        event (interpreter/run/handlers/guidance.py), on the actual moments; returns the actual statistical
        ΔV and the root-mean-square target errors of W' = η P'_C ηᵀ before and after (5), (6)."""
        from mis.interpreter.run.handlers import guidance as gh

        policy = gh.equivalent_policy(ctx, e, x_before)
        p_k, p_c = self.moment(), self.control_moment()
        mean_before = policy.eta @ self.control_mean[:6]  # E[δτ'] = η E[x'] (4)
        model = self.execution or execution_model(e.execution)
        try:
            g = guidance.erran_guidance(policy, p_k[:6, :6], p_c[:6, :6], model, dv_update)
        except ValueError as err:
            raise Failure(f"midcourse '{e.name}', actual execution errors: {err}", ctx.vehicle.et,
                          e.name) from None
        self._execution_errors(g.q_tilde)
        self.control_cov = es.symmetrize(self._matrix()).copy()  # (8.76): P'_C+ = P'_K+
        self.control_mean = 0.0 - self.mean  # (8.77): E[x'+] = −E[x̃+]
        names, mean_after = guidance.QUANTITIES[policy.name], policy.eta @ self.control_mean[:6]

        def rms(w: np.ndarray) -> dict[str, float]:
            return {n: float(v) for n, v in zip(names, np.sqrt(np.clip(np.diag(w), 0.0, None)), strict=True)}

        return {"dv_stat_m_s": g.statistical.rho * 1e3, "sigma_dv_m_s": g.statistical.sigma * 1e3,
                "target_rms": {"before": rms(g.w_minus), "after": rms(g.w_plus)},
                "target_mean": {"before": dict(zip(names, map(float, mean_before), strict=True)),
                                "after": dict(zip(names, map(float, mean_after), strict=True))}}

    def _execution_errors(self, q: np.ndarray) -> None:
        """GENGID (14), (16) for zero-mean execution errors of second moment Q̃': the mean stays and
        A Q̃' Aᵀ adds to the second moment, so to the covariance (applied to it, not to cov + mean meanᵀ,
        so that a large mean costs no precision)."""
        c, self.mean = guidance.generalized_knowledge_update(self._matrix(), self.mean, np.zeros(3), q)
        self._set(c)

    def impulse(self, dv: np.ndarray) -> None:
        """An impulse other than a midcourse's (whose execution errors GENGID counts): the actual
        world's execution errors of the commanded ΔV, as simulate mode draws them."""
        if self.execution is None or not self.started or not np.any(dv):
            return
        node = self.event
        parent = getattr(node.event, "parent", None) if node is not None else None
        if node is not None and (node.kind == "midcourse" or parent in self.guided):
            return  # counted by GENGID at the midcourse, as the assumed covariance counts it there
        try:
            q = qcomp(dv, self.execution)
        except ValueError as err:
            name = node.name if node is not None else None
            raise Failure(f"actual execution errors: {err}", None, name) from None
        self._execution_errors(q)
        self.control_cov = self.control_cov.copy()
        self.control_cov[3:6, 3:6] += q

    # -- reports
    def sigmas(self, p: np.ndarray | None = None, mean: np.ndarray | None = None) -> dict[str, Any]:
        """The root-mean-square errors sqrt(diag E[x̃ x̃ᵀ]) and the mean error E[x̃]."""
        p = self.moment()[:6, :6] if p is None else p
        m = self.mean[:6] if mean is None else mean
        d = np.sqrt(np.clip(np.diag(p)[:6], 0.0, None))
        return {"sigma_r_km": [float(c) for c in d[:3]], "sigma_v_km_s": [float(c) for c in d[3:]],
                "sigma_rss_r_km": float(np.linalg.norm(d[:3])),
                "sigma_rss_v_km_s": float(np.linalg.norm(d[3:])),
                "mean_r_km": [float(c) for c in m[:3]], "mean_v_km_s": [float(c) for c in m[3:6]]}

    def record(self) -> dict[str, Any]:
        """The /covariance/<vehicle> fields of the actual statistics."""
        p = self.moment()[:6, :6]
        s = self.sigmas(p)
        return {"P_actual": p.tolist(), "mean_actual": [float(c) for c in self.mean[:6]],
                "sigma_actual_r_km": s["sigma_r_km"], "sigma_actual_v_km_s": s["sigma_v_km_s"],
                "sigma_rss_actual_r_km": s["sigma_rss_r_km"],
                "sigma_rss_actual_v_km_s": s["sigma_rss_v_km_s"]}
