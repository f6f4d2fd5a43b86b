"""The `midcourse` event: a guidance law toward targets, with execution errors and a policy, in
every mode (steap-overview §6; raeb-maestro §2).

- The law acts on the targeted nominal (nominal and covariance modes) or on the estimate
  X̃ + δX̂ (simulate mode). Linear laws (`fta`, `b_plane_2`, `b_plane_3`) command ΔV̂ = Γ δX̂
  (7.24) — zero on the nominal; nonlinear laws (MAESTRO's, stdlib/laws.py; the convex
  multi-impulse correction) target from that state.
- Covariance mode: S = Γ(P_C − P_K)Γᵀ (7.46), the statistical ΔV by Hoffman–Young (7.49)-(7.50),
  W before and after (7.55)-(7.56), Q̃ from the execution errors (QCOMP) and the update
  P_K⁺ = P_K + diag(0, Q̃), P_C⁺ = P_K⁺ (7.13)-(7.16). Nonlinear laws use the linear policy they
  reduce to for these statistics (minimum_fuel → 2VBP, fixed_time_of_arrival → FTA, others → 3VBP).
- Simulate mode: the actual impulse is the commanded one plus execution errors; the nominal is
  re-targeted to the estimate (7.6)-(7.7); perfect ΔV, navigation error and the target errors
  ε_nav, ε_ex, ε_tot (7.51)-(7.61) are reported.
- Policies: skip_if (ΔV or predicted miss), cap, compute_only, execute (later, or at a geometric event).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.frontend.graph import Node, root_of
from mis.interpreter.frontend.model.scenario import MidcourseEvent, Target
from mis.interpreter.navigation.simulation import execution_model
from mis.interpreter.run.context import Failure, RunContext, crossing_projection, vehicle_elements
from mis.interpreter.run.handlers.basic import initial_state
from mis.interpreter.run.handlers.burns import apply_impulse, engine_isp, engine_model, schedule_burn
from mis.interpreter.run.handlers.targeting import static_time
from mis.stdlib import aimpoint, bplane, catalog, estimation, frames, guidance, guidance_laws, laws, reports
from mis.stdlib.execution import qcomp
from mis.stdlib.guidance_laws import LawFailure
from mis.stdlib.insertion import SolidRetro
from mis.stdlib.measurements import star_direction
from mis.stdlib.propagators.base import EventSpec, PropagationError

# kinds whose events change the velocity (a law that back-propagates across one would be wrong)
IMPULSIVE = ("maneuver", "midcourse", "burn", "targeting", "trim")


def _pole(ctx: RunContext, t: Target, et: float, which: str) -> np.ndarray:
    return bplane.ecliptic_pole_icrf() if which == "ecliptic" else frames.pole(t.body, et)


def _aim(ctx: RunContext, t: Target) -> dict[str, float]:
    if t.r_ca is not None and t.inclination is not None:
        return {"r_ca": t.r_ca, "inclination": t.inclination}
    if t.b_dot_t is not None and t.b_dot_r is not None:
        return {"b_dot_t": t.b_dot_t, "b_dot_r": t.b_dot_r}
    raise Failure(f"the target at {t.body} needs r_ca and inclination, or b_dot_t and b_dot_r", ctx.vehicle.et)


def flyby_context(ctx: RunContext, e: MidcourseEvent) -> laws.FlybyContext:
    t = e.target
    sc = ctx.scenario.vehicle(e.vehicle)
    return laws.FlybyContext(
        t.body, ctx.scenario.mission.max_duration, mu=ctx.env.gm(t.body), soi=ctx.env.soi(t.body),
        pole=_pole(ctx, t, ctx.vehicle.et, e.pole), equator_pole=frames.pole(t.body, ctx.vehicle.et),
        body_state=ctx.body_state,
        mass=ctx.vehicle.mass, isp=engine_isp(sc, e.engine),
        stop_at="ca" if t.evaluate_at == "closest_approach" else None)


def _retro(ctx: RunContext, e: MidcourseEvent) -> SolidRetro:
    p = e.law
    sc = ctx.scenario.vehicle(e.vehicle)
    m = next((mo for mo in (sc.motors if sc else []) if mo.name == p.motor), None)
    if m is None or m.isp is None or m.propellant is None:
        raise Failure(f"law {p.plugin} needs the solid motor '{p.motor}' with isp and propellant (a fixed total "
                      "impulse)", ctx.vehicle.et, e.name)
    return SolidRetro(m.isp * 9.80665e-3 * m.propellant, m.propellant, m.jettison or 0.0)


class LawRequest:
    """What the run offers a guidance law at its midcourse (stdlib/guidance_laws: `Request`)."""

    def __init__(self, ctx: RunContext, e: MidcourseEvent, x: np.ndarray, policy: guidance.LinearPolicy | None):
        v, mode = ctx.vehicle, ctx.strategy
        self.ctx, self.e, self._policy = ctx, e, policy
        self.params, self.target, self.event, self.vehicle = e.law, e.target, e.name, v.name
        self.et, self.x, self.compute_only = v.et, x, e.compute_only
        self.x_actual = mode.actual_state(v.x)
        self.rng = mode.rng
        self.propagator = ctx.propagator
        self.actual_propagator = mode.actual_propagator(ctx.propagator)
        self.memory = ctx.law_state
        self.max_duration = ctx.scenario.mission.max_duration

    def gm(self, body: str) -> float:
        return self.ctx.env.gm(body)

    def shift(self, x: np.ndarray, et: float, src: str, dst: str) -> np.ndarray:
        return self.ctx.shift(x, et, src, dst)

    def flyby(self) -> laws.FlybyContext:
        return flyby_context(self.ctx, self.e)

    def aim(self) -> dict[str, float]:
        return _aim(self.ctx, self.target)

    def time(self, spec: Any) -> float:
        return static_time(self.ctx, spec)

    def retro(self) -> SolidRetro:
        return _retro(self.ctx, self.e)

    def policy(self) -> guidance.LinearPolicy:
        if self._policy is None:  # a law that needs its equivalent policy where statistics did not
            self._policy = equivalent_policy(self.ctx, self.e, self.ctx.vehicle.x)
        return self._policy

    def estimated_deviation(self) -> np.ndarray | None:
        return self.ctx.strategy.estimated_deviation(self.ctx.vehicle.x)

    def completed(self) -> tuple[np.ndarray, dict[str, Any] | None]:
        """The linear correction Γ δX̂ of the equivalent policy, completed by Newton steps until the
        estimate's trajectory meets the reference's targets nonlinearly (`_completed`); zero, and no
        report, on the nominal."""
        dx_hat = self.estimated_deviation()
        if dx_hat is None:
            return np.zeros(3), None
        x_ref = self.ctx.strategy.reference(self.ctx.vehicle.x)
        kind = catalog.spec("law", self.params.plugin).equivalent
        return _completed(self.ctx, self.e, kind, self.policy(), x_ref, x_ref + dx_hat)

    def initial(self) -> tuple[str, float, np.ndarray, np.ndarray | None]:
        """The latest initial state of the vehicle before the midcourse (its injection)."""
        ctx = self.ctx
        found = [(n.et, n.event) for n in ctx.graph.nodes.values()
                 if n.kind == "initial" and n.et is not None and n.et <= self.et
                 and (n.event.vehicle or self.vehicle) == (self.e.vehicle or self.vehicle)]
        if not found:
            raise LawFailure(f"law {self.params.plugin} needs the vehicle's initial state (its injection)")
        t, initial = max(found, key=lambda f: f[0])
        cov = None if initial.covariance is None else np.array(initial.covariance.matrix())
        return initial.name, t, initial_state(ctx, initial, t), cov

    def changed_velocity_between(self, t0: float, t1: float) -> list[str]:
        ctx = self.ctx
        return [n.name for n in ctx.graph.nodes.values() if n.name in ctx.done and n.kind in IMPULSIVE
                and n.et is not None and t0 < n.et < t1]

    def star(self, name: str) -> np.ndarray:
        st = next((s for s in self.ctx.scenario.stars if s.name == name), None)
        if st is None:
            raise LawFailure(f"law {self.params.plugin}: no star '{name}' is declared")
        return star_direction(st.ra, st.dec)


def solve_law(ctx: RunContext, e: MidcourseEvent, x: np.ndarray, policy: guidance.LinearPolicy | None,
              ) -> guidance_laws.Solution:
    """The event's law, found in the catalogue by name, solved from the state x."""
    spec = catalog.spec("law", e.law.plugin)
    try:
        return catalog.load(spec)(LawRequest(ctx, e, x, policy))
    except LawFailure as exc:
        raise Failure(str(exc), ctx.vehicle.et, e.name) from None


def linear_policy(ctx: RunContext, e: MidcourseEvent, kind: str, x: np.ndarray) -> guidance.LinearPolicy:
    """Γ and η of FTA, 2VBP or 3VBP about the state x at the event (STMs of the mission's propagator)."""
    v, prop, t = ctx.vehicle, ctx.propagator, e.target
    if kind == "3vbp":
        targets = guidance.soi_targets(prop, v.et, t.body, max_duration=ctx.scenario.mission.max_duration,
                                       mu=ctx.env.gm(t.body), soi=ctx.env.soi(t.body),
                                       pole=_pole(ctx, t, v.et, e.pole), body_state=ctx.body_state)
        return guidance.three_vbp_policy(targets, x)
    arc, rel = _arrival(ctx, e, kind, x, stm=True)
    if kind == "fta":
        return guidance.fta_policy(arc.stm)
    m = guidance.bplane_partials(rel, ctx.env.gm(t.body), _pole(ctx, t, arc.t1, e.pole), "exact")
    # the B-plane where the deviated trajectory enters the sphere, not at the nominal's entry epoch:
    # 2VBP leaves the arrival time free, and the osculating B-plane drifts along the approach
    m = m @ crossing_projection(ctx, t.body, arc.t1, arc.x1)
    return guidance.two_vbp_policy(m, arc.stm)


def equivalent_policy(ctx: RunContext, e: MidcourseEvent, x: np.ndarray) -> guidance.LinearPolicy:
    """The linear policy of the event's law (its `equivalent`) about the state x."""
    return linear_policy(ctx, e, catalog.spec("law", e.law.plugin).equivalent, x)


COMPLETION_TOL = {"fta": 1e-3, "2vbp": 1e-3, "3vbp": 1e-3}  # km (and s for t_SI): the nonlinear miss left
COMPLETION_STEPS = 6


def _targets(ctx: RunContext, e: MidcourseEvent, kind: str, x_ref: np.ndarray) -> Any:
    """τ(x) of the policy from the event's epoch, nonlinearly: FTA the position relative to the body at
    the reference's closest-approach epoch; 2VBP (B·T, B·R) where the trajectory enters the SOI (its own
    entry epoch, the pole fixed at the reference's); 3VBP (B·T, B·R, t_SI) as VARADA differences it."""
    v, prop, t = ctx.vehicle, ctx.propagator, e.target
    if kind == "3vbp":
        return guidance.soi_targets(prop, v.et, t.body, max_duration=ctx.scenario.mission.max_duration,
                                    mu=ctx.env.gm(t.body), soi=ctx.env.soi(t.body),
                                    pole=_pole(ctx, t, v.et, e.pole), body_state=ctx.body_state)
    arc, _ = _arrival(ctx, e, kind, x_ref)
    t_ref = arc.t1
    if kind == "fta":
        def at_ca(x: np.ndarray) -> np.ndarray:
            end = prop.propagate(v.et, x, t_ref)
            if end.stopped_by is not None and end.t1 != t_ref:
                raise PropagationError(f"impact on {end.stopped_by.spec.body}", end.t1)
            return ctx.shift(end.x1, t_ref, prop.center, t.body)[:3]
        return at_ca
    k = _pole(ctx, t, t_ref, e.pole)

    def at_entry(x: np.ndarray) -> np.ndarray:
        a, rel = _arrival(ctx, e, kind, x)
        b = bplane.bplane(rel, ctx.env.gm(t.body), k)
        return np.array([b.b_dot_t, b.b_dot_r])
    return at_entry


def _completed(ctx: RunContext, e: MidcourseEvent, kind: str, policy: guidance.LinearPolicy,
               x_ref: np.ndarray, x_hat: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
    """SIMUL's commanded correction: ΔV̂ = Γ δX̂ (7.24), completed by Newton steps
    u ← u − η₂⁺ (τ(X̂ + u) − τ(X_ref)) until the estimate's trajectory meets the reference's target
    values nonlinearly. To first order it is Γ δX̂, which covariance mode's statistics assume; the
    completion removes the second-order miss a large correction leaves (RAE-B's 5-11 m/s mc1:
    B·T ≈ −2.5e-5 km/s² δt², δt the free arrival-time shift, 26 km mean), which no later linear
    correction would see, since each re-targets to the trajectory before it (7.6). A completion that
    does not converge keeps the linear ΔV̂ and says so."""
    dv = policy.dv(x_hat - x_ref)
    linear = float(np.linalg.norm(dv) * 1e3)  # m/s: Γ δX̂ alone, reported in every outcome
    if not np.any(dv):
        return dv, {"iterations": 0, "miss": 0.0, "converged": True, "linear_dv_m_s": linear}
    tau = _targets(ctx, e, kind, x_ref)
    eta2 = policy.eta[:, 3:6]
    pinv = np.linalg.inv(eta2) if eta2.shape[0] == 3 else eta2.T @ np.linalg.inv(eta2 @ eta2.T)
    try:
        goal = tau(x_ref)
        u, miss = dv.copy(), math.inf
        for k in range(COMPLETION_STEPS + 1):
            kick = np.concatenate([np.zeros(3), u])
            r = tau(x_hat + kick) - goal
            miss = float(np.max(np.abs(r)))
            if miss <= COMPLETION_TOL[kind]:
                return u, {"iterations": k, "miss": miss, "converged": True, "linear_dv_m_s": linear}
            u = u - pinv @ r
    except (PropagationError, ValueError, Failure, np.linalg.LinAlgError) as exc:
        return dv, {"iterations": 0, "converged": False, "reason": f"{exc}", "linear_dv_m_s": linear}
    return dv, {"iterations": COMPLETION_STEPS, "miss": miss, "converged": False, "linear_dv_m_s": linear,
                "reason": "the Newton completion did not meet the tolerance; the linear correction is flown"}


def _arrival(ctx: RunContext, e: MidcourseEvent, kind: str, x: np.ndarray, stm: bool = False) -> tuple[Any, np.ndarray]:
    """The arc from the event to the policy's target point (closest approach for FTA, else SOI
    entry) and the state there relative to the target body."""
    v, prop, t = ctx.vehicle, ctx.propagator, e.target
    stop = "closest_approach" if kind == "fta" else "soi_entry"
    arc = prop.propagate(v.et, x, v.et + ctx.scenario.mission.max_duration, stm=stm,
                         events=[EventSpec(stop, t.body, terminal=True)])
    if arc.stopped_by is None or arc.stopped_by.spec.kind != stop:
        raise Failure(f"{kind.upper()} guidance: the nominal does not reach {stop}({t.body})", v.et, e.name)
    center = np.zeros(6) if t.body == prop.center else ctx.env.state(t.body, prop.center, arc.t1)
    return arc, arc.x1 - center


def handle_midcourse(ctx: RunContext, node: Node) -> dict[str, Any]:
    e: MidcourseEvent = node.event  # type: ignore[assignment]
    v, mode = ctx.vehicle, ctx.strategy
    name = e.law.plugin
    spec = catalog.spec("law", name)
    x_law = mode.estimate(v.x)  # the filter's estimate in SIMUL, else the nominal
    kind = spec.equivalent
    policy = linear_policy(ctx, e, kind, v.x) if (spec.linear or mode.linearized) else None
    sol = solve_law(ctx, e, x_law, policy)
    out: dict[str, Any] = {"law": name}
    if sol.converged is not None:
        out["converged"] = sol.converged
    out.update(sol.report)
    if sol.converged is False:
        out["reason"] = sol.reason
        if e.compute_only:
            return out
        raise Failure(f"midcourse '{e.name}' ({name}) did not converge: {sol.reason}", v.et, e.name)
    dv = np.asarray(sol.dv, dtype=float)
    sc = ctx.scenario.vehicle(e.vehicle)
    if not e.compute_only:  # further impulses of a multi-impulse law: burns the midcourse schedules
        for label, t_k, dv_k in sol.later:
            schedule_burn(ctx, node, label, t_k, dv_k, isp=engine_isp(sc, e.engine), attitude=name)
    if sol.t is not None:  # the law chose a later ignition (fixed attitude): execute then
        schedule_burn(ctx, node, "execute", sol.t, dv, isp=engine_isp(sc, e.engine), attitude=name)
        return {**out, "dv_km_s": [float(c) for c in dv], "dv_m_s": float(np.linalg.norm(dv) * 1e3),
                "executed": False, "ignition_delay_s": sol.t - v.et}
    dv_bias = np.zeros(3)
    if e.aimpoint is not None:
        bias, out["aimpoint"] = _aimpoint(ctx, e, policy, kind)
        dv_bias = bias
        dv = dv + bias
    out["dv_computed_m_s"] = float(np.linalg.norm(dv) * 1e3)
    dv, policy_note = _policies(ctx, e, dv, x_law)
    if policy_note:
        out["policy"] = policy_note
    if mode.covariance() is not None and policy is not None:
        out.update(_covariance(ctx, e, policy, dv if not spec.linear else dv_bias))
    if e.compute_only or (policy_note and policy_note.startswith("skipped")):
        out.update(dv_km_s=[float(c) for c in dv], dv_m_s=float(np.linalg.norm(dv) * 1e3), executed=False)
        return out
    if e.execute is not None:
        return {**out, **_later(ctx, node, e, dv)}
    out.update(mode.midcourse(policy, v.x, dv, execution_model(e.execution)))
    out.update(apply_impulse(ctx, dv, isp=engine_isp(sc, e.engine), engine=engine_model(sc, e.engine)))
    v.x = mode.retarget(v.x)  # (7.6)-(7.7): in SIMUL the nominal re-targeted to the estimate, δX̂ = 0
    out["elements"] = vehicle_elements(ctx, v)
    return out


def _aimpoint(ctx: RunContext, e: MidcourseEvent, policy: guidance.LinearPolicy, kind: str,
              ) -> tuple[np.ndarray, dict[str, Any]]:
    """BIAIM (STEAP (7.62)-(7.78)): the bias ΔV Ψ dμ that moves the aimpoint μ* (the nominal's) to
    the nearest point (A~ = I) whose probability of impact is P_I, or, for `unbiased`, the ΔV that
    removes the bias imparted before. The nominal takes the bias (ΔV_UP, (7.17))."""
    nav, v, t = ctx.strategy.covariance(), ctx.vehicle, e.target
    if not ctx.strategy.linearized:  # like a measurement schedule, a statistical feature nominal mode leaves out
        return np.zeros(3), {"kind": e.aimpoint.kind, "computed": False,
                             "reason": "nominal mode: the aimpoint needs the covariance"}
    if nav is None:
        raise Failure(f"midcourse '{e.name}': a biased aimpoint needs the knowledge covariance (an initial "
                      "covariance)", v.et, e.name)
    _, rel = _arrival(ctx, e, kind, v.x)
    mu_p = ctx.env.gm(t.body)
    a = aimpoint.impact_plane_matrix(rel[:3], rel[3:]) if kind == "fta" else None
    if kind == "fta":
        tau = rel[:3]
    else:
        b = bplane.bplane(rel, mu_p, _pole(ctx, t, v.et, e.pole))
        tau = np.array([b.b_dot_t, b.b_dot_r])
    psi = aimpoint.psi_matrix(kind, policy.eta, a)
    previous = ctx.aim_bias.get((v.name, t.body), np.zeros(2))
    if e.aimpoint.kind == "unbiased":
        ctx.aim_bias.pop((v.name, t.body), None)
        dv = -psi @ previous
        return dv, {"kind": "unbiased", "computed": True, "removed_km": [float(c) for c in previous],
                    "dv_bias_m_s": float(np.linalg.norm(dv) * 1e3)}
    if e.aimpoint.impact_probability is None:
        raise Failure(f"midcourse '{e.name}': `aimpoint biased` needs impact_probability", v.et, e.name)
    mu_star = aimpoint.aimpoint(kind, tau, a) - previous  # the unbiased aim point
    v_inf = math.sqrt(max(float(rel[3:] @ rel[3:]) - 2.0 * mu_p / float(np.linalg.norm(rel[:3])), 1e-12))
    r_c = aimpoint.capture_radius(kind, ctx.env.radius(t.body), mu_p, v_inf)
    model = execution_model(e.execution)
    q_of_dv = (lambda dv: qcomp(dv, model)) if model is not None else None  # noqa: E731
    p_k = nav.knowledge()
    base = guidance.erran_guidance(policy, p_k[:6, :6], np.asarray(nav.p_control)[:6, :6]).statistical.vector
    sol = aimpoint.biased_aimpoint(kind, mu_star, policy.eta, psi, p_k[:6, :6], e.aimpoint.impact_probability, r_c,
                                   q_of_dv=q_of_dv, dv_base=base, a=a, previous_bias=previous)
    ctx.aim_bias[(v.name, t.body)] = np.asarray(sol.delta_mu, dtype=float)
    return np.asarray(sol.dv_bias, dtype=float), {
        "kind": "biased", "computed": True, "impact_probability_limit": e.aimpoint.impact_probability,
        "impact_probability": float(sol.p_oi), "capture_radius_km": r_c,
        "mu_star_km": [float(c) for c in mu_star], "mu_km": [float(c) for c in sol.mu],
        "bias_km": [float(c) for c in sol.delta_mu], "biased": bool(sol.biased), "converged": bool(sol.converged),
        "dv_bias_m_s": float(np.linalg.norm(sol.dv_bias) * 1e3)}


def _policies(ctx: RunContext, e: MidcourseEvent, dv: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, str]:
    size = float(np.linalg.norm(dv))
    if e.skip_if is not None:
        c = e.skip_if
        value = size if c.quantity == "dv" else _predicted_miss(ctx, e, x)
        holds = {"<": value < c.value, "<=": value <= c.value, ">": value > c.value, ">=": value >= c.value}[c.op]
        if holds:
            unit = "m/s" if c.quantity == "dv" else "km"
            shown = value * 1e3 if c.quantity == "dv" else value
            return np.zeros(3), f"skipped: {c.quantity} {shown:.6g} {unit} {c.op} the threshold"
    if e.cap is not None and size > e.cap:
        return dv * (e.cap / size), f"capped at {e.cap * 1e3:g} m/s from {size * 1e3:.6g} m/s"
    return dv, ""


def _predicted_miss(ctx: RunContext, e: MidcourseEvent, x: np.ndarray) -> float:
    """The B-plane miss (km) of the uncorrected trajectory from the aim point."""
    c = flyby_context(ctx, e)
    aim = _aim(ctx, e.target)
    problem = c.problem(ctx.propagator, ctx.vehicle.et, x, aim)
    return float(np.linalg.norm(problem.residual(np.zeros(3))[:2]))


def _covariance(ctx: RunContext, e: MidcourseEvent, policy: guidance.LinearPolicy, dv_update: np.ndarray) -> dict:
    """ERRAN's guidance statistics and the P_K/P_C update (GUIDM)."""
    nav = ctx.strategy.covariance()
    p_k, p_c = nav.knowledge(), np.asarray(nav.p_control)
    g = guidance.erran_guidance(policy, p_k[:6, :6], p_c[:6, :6], execution_model(e.execution), dv_update)
    q_a = np.zeros_like(p_k)
    q_a[3:6, 3:6] = g.q_tilde
    nav.filter.add(q_a)  # (7.13): P_K+ = P_K + diag(0, Q~)
    nav.p_control = estimation.symmetrize(nav.knowledge()).copy()  # (7.16): P_C+ = P_K+
    quantities = guidance.QUANTITIES[policy.name]
    return {"dv_stat_m_s": g.statistical.rho * 1e3, "sigma_dv_m_s": g.statistical.sigma * 1e3,
            "policy_linear": policy.name,
            "target_covariance": {"quantities": list(quantities), "before": _spread(g.w_minus, quantities),
                                  "after": _spread(g.w_plus, quantities)}}


def _spread(w: np.ndarray, names: tuple[str, ...]) -> dict[str, Any]:
    sig = np.sqrt(np.clip(np.diag(w), 0.0, None))
    out: dict[str, Any] = {"sigma": {n: float(s) for n, s in zip(names, sig, strict=True)}}
    if w.shape[0] >= 2:
        ell = reports.ellipse(w[:2, :2])
        out["ellipse"] = {"smaa": float(ell.smaa), "smia": float(ell.smia), "theta_deg": float(ell.theta_deg)}
    return out


def _later(ctx: RunContext, node: Node, e: MidcourseEvent, dv: np.ndarray) -> dict[str, Any]:
    """Compute now, execute later (STEAP KMXQ 4): a burn scheduled at `execute`."""
    sc = ctx.scenario.vehicle(e.vehicle)
    t = e.execute
    if t.base in ("geometric", "condition"):
        burn = schedule_burn(ctx, node, "execute", math.nan, dv, isp=engine_isp(sc, e.engine), attitude="planned")
        burn.et = None
        root = root_of(t)  # its n-th occurrence counted from now: those passed are added
        burn.root = (*root[:4], root[4] + len(ctx.occurrences.get(root[1:4], [])))
        burn.offset = t.offset
        when = t.describe()
    else:
        et = static_time(ctx, t)
        if et < ctx.vehicle.et:
            raise Failure(f"midcourse '{e.name}' would execute before it is computed", ctx.vehicle.et, e.name)
        schedule_burn(ctx, node, "execute", et, dv, isp=engine_isp(sc, e.engine), attitude="planned")
        when = t.describe()
    return {"dv_km_s": [float(c) for c in dv], "dv_m_s": float(np.linalg.norm(dv) * 1e3), "executed": False,
            "execute": when}

