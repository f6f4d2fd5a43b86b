"""Nonlinear midcourse guidance laws (MAESTRO §3.1.3; STEAP §7.4.3 nonlinear midcourse).

References: raeb-maestro.md §2.1-§2.6 (constraints psi1..psi8, the laws, precise targeting, MFG's
critical-plane projection, MTF's flight-time search, the retro models, VTI (Appendix D) and VAD
(Appendix E)), Appendix C (B from r_p and i), Appendix F (critical plane); steap-overview.md §6
(nonlinear midcourse: NOMNAL targeting from the estimate).

Interface: every law is a small object with a `name` and

    law.correct(propagator, t, x, context) -> Correction

where (t, x) is the state at the midcourse (the estimate in SIMUL, the targeted nominal in ERRAN)
relative to the propagator's centre, and `context` (a `FlybyContext`) names the target body and
its geometry, the spacecraft mass and engine, and the tolerances. The correction is an impulse
`dv` at epoch `t` (the ignition epoch; later than the given t only for the fixed-attitude scan).
Non-convergence is a returned result (`converged` False with the reason), never an exception.

Aim points (`aim`): either {'b_dot_t', 'b_dot_r'} (km, B-plane of `context.pole`) or
{'r_ca', 'inclination'} (km, rad to `context.equator_pole`), which FlybyProblem converts to B.T, B.R
from the achieved asymptote after every trajectory (TAROPT; MAESTRO converts (r_pd, i_d) the same
way by Appendix C, raeb-maestro §2.2).

Laws and what each meets of MAESTRO's constraints (§2.2: psi1 = B.T, psi2 = B.R, psi3 = flight
time, psi4 = v_inf, psi5 = post-retro speed, psi6 = total fuel, psi7 = r_p, psi8 = inclination):
* `MinimumMidcourseFuel` (MFG, KGLAW 1): psi1, psi2, |dv| minimised. Targeted, then iterated with
  MAESTRO's projection onto the critical plane (§2.5): u <- G^+ (G u - psi), the minimum-norm u of
  the linearised constraints, so that at convergence dv lies in the span of dpsi1/du, dpsi2/du.
* `FixedTimeOfArrival` (FTA, KGLAW 2): psi1, psi2, psi3 (t_CA); `FixedArrivalPosition` is STEAP's
  nonlinear FTA: the target-relative position at a fixed epoch.
* `FixedTargetEnergy` (FTE): psi1, psi2, psi4 (as C3).
* `VariableTargetEnergy` (VTE, KGLAW 4): psi1, psi2, psi5 with v_pr = sqrt(C3 + 2 mu/r_pd) - dV_r
  and v_prd = sqrt(mu/r_pd): the fixed-impulse retro (insertion.SolidRetro) whose dV_r depends on
  the mass left after the midcourse (so psi5 depends on u explicitly) circularises at r_pd.
* `MinimumTotalFuel` (MTF): psi1, psi2, psi6 minimised: MAESTRO's scalar search in the arrival
  time, FTA solved at each, psi6 = midcourse fuel + trim fuel after the retro at periapsis
  (anti-velocity, the "normal retro strategy") with MAESTRO's trim (trims.trim_cost); the minimum
  is bracketed stepping away from the MFG arrival time and refined by one parabola (as MAESTRO;
  T* is as good as that fit: a smaller step gives a finer T*), then FTA is targeted there.
* `FixedAttitude`: none of psi is imposed; dv lies along a fixed inertial direction and the
  ignition delay and magnitude are scanned (MAESTRO's KTF/JRA/JDEC scans) and the best grid point
  (least B-plane miss) is then refined by Newton on (delay, magnitude): psi1, psi2 when that
  two-parameter family reaches them (`converged`), else the least miss is reported.
* `VariableTargetInclination` (VTI, Appendix D; overburn): psi1, psi2 toward the aim that makes an
  out-of-plane retro at periapsis (insertion.retro_out_of_plane) give the circle (r_pd, i_d), i.e.
  psi5, psi7, psi8 after the retro; the aim moves with the achieved asymptote, C3 and retro dV.
* `VariableApproachDistance` (VAD, Appendix E; overburn): psi1, psi2 toward the aim whose periapsis
  r_p < r_d lets an in-plane retro at r_d before periapsis (insertion.retro_in_plane_at_radius)
  circularise at r_d with inclination i_d. Appendix E eq. (10)'s factor is the digest's corrected
  r_d/(2 v_c) and eq. (11)'s root r_p = (sqrt(mu^2 + C3 h^2) - mu)/C3 (the §3.1.6 OCR form is wrong).
  For an underburn (no such aim), VTI and VAD aim at (r_pd, i_d) itself, as MAESTRO does.
VTI and VAD solve with free arrival time like MFG (critical-plane projection), or with t_CA fixed.

Readings of the digest relied on: MFG's adjoined third row is dpsi1/du x dpsi2/du (the OCR's
"dpsi4/du" is an error, §2.5); MTF's bracket is psi6(T_{n-1}) >= psi6(T_n) <= psi6(T_{n+1}) (the OCR
prints "<= ... <=", §2.5); VTI uses the vector form of Appendix D (1)-(11), which agrees with the
digest's corrected (12) (the OCR's "- S sin(alpha)" is wrong); VAD's corrected (10) and (11) above.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from mis.stdlib.bplane import desired_b
from mis.stdlib.burns import fuel_for_dv
from mis.stdlib.insertion import SolidRetro, retro_at_periapsis
from mis.stdlib.targeting import EVALUATION_ERRORS, TargetResult, finite_difference_jacobian, solve
from mis.stdlib.targets import FlybyEvaluation, FlybyProblem, target_flyby
from mis.stdlib.trims import trim_cost

AIM_FORMS = (frozenset({"b_dot_t", "b_dot_r"}), frozenset({"r_ca", "inclination"}))


@dataclass(frozen=True)
class Correction:
    """The result of a guidance law: the impulse dv (km/s, propagator axes) at epoch t, whether the
    targets were met, the achieved target values, why not (when not), and law-specific extras."""

    dv: np.ndarray
    converged: bool
    achieved: dict[str, float]
    t: float
    reason: str = ""
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FlybyContext:
    """What a law needs of the mission: the target body and its B-plane geometry (as FlybyProblem:
    mu, soi, pole, equator_pole, body_state default from the body and the ephemeris), the longest
    propagation (s), the mass before the midcourse (kg) and the midcourse engine's Isp (s), the
    tolerances (km, s, km^2/s^2, km/s), the differencing step (km/s) and a step bound (km/s)."""

    body: str
    max_duration: float
    mu: float | None = None
    soi: float | None = None
    pole: np.ndarray | None = None
    equator_pole: np.ndarray | None = None
    body_state: Callable[[str, float], np.ndarray] | None = None
    mass: float | None = None
    isp: float | None = None  # no default: the midcourse engine's, when a law needs its fuel
    tol_length: float = 1e-3
    tol_time: float = 1e-2
    tol_c3: float = 1e-8
    tol_speed: float = 1e-7
    perturbation: float = 1e-6
    dv_max: float | None = None
    max_iterations: int = 20
    stop_at: str | None = None  # FlybyProblem's stop: None for TAROPT's rule, 'ca' to evaluate at closest approach

    def problem(self, propagator, t: float, x, desired: Mapping[str, float], **kw) -> FlybyProblem:
        opts = {"mu": self.mu, "soi": self.soi, "pole": self.pole, "equator_pole": self.equator_pole,
                "body_state": self.body_state, "max_duration": self.max_duration}
        if self.stop_at is not None and not {"t_si", "t_cs", "a_si"} & set(desired):
            opts["stop_at"] = self.stop_at
        return FlybyProblem(propagator, t, np.asarray(x, float), self.body, dict(desired), **{**opts, **kw})

    def tolerance(self, names: Sequence[str]) -> np.ndarray:
        by_kind = {"t_si": self.tol_time, "t_ca": self.tol_time, "t_cs": self.tol_time, "c3": self.tol_c3,
                   "v_inf": self.tol_speed, "v_pr": self.tol_speed, "inclination": 1e-7}
        return np.array([by_kind.get(n, self.tol_length) for n in names])

    @property
    def solve_options(self) -> dict[str, Any]:
        """The targeter's options every law passes (targeting.solve, target_flyby)."""
        return {"perturbation": self.perturbation, "dv_max": self.dv_max, "max_iterations": self.max_iterations}

    def target(self, problem: FlybyProblem) -> TargetResult:
        """target_flyby of `problem` to this context's tolerances and options."""
        return target_flyby(problem, tol=self.tolerance(problem.residual_names), **self.solve_options)

    def midcourse_fuel(self, dv: float) -> float:
        if self.mass is None:
            raise ValueError("this law needs the spacecraft mass in the context")
        if self.isp is None:
            raise ValueError("this law needs the midcourse engine's isp in the context")
        return fuel_for_dv(self.mass, dv, self.isp)


class GuidanceLaw(Protocol):
    """The law interface (module docstring)."""

    name: str

    def correct(self, propagator, t: float, x, context: FlybyContext) -> Correction: ...


def _check_aim(aim: Mapping[str, float]) -> dict[str, float]:
    if frozenset(aim) not in AIM_FORMS:
        raise ValueError(f"an aim is {{b_dot_t, b_dot_r}} or {{r_ca, inclination}}, got {sorted(aim)}")
    return {k: float(v) for k, v in aim.items()}


def _achieved(ev: FlybyEvaluation) -> dict[str, float]:
    keys = ("b_dot_t", "b_dot_r", "t_si", "t_ca", "c3", "v_inf", "r_ca", "inclination")
    return {k: float(ev.values[k]) for k in keys if k in ev.values and math.isfinite(ev.values[k])}


def _aim_miss(problem: FlybyProblem, ev: FlybyEvaluation, aim_b: tuple[float, float] | None = None):
    """(B.T - B.T*, B.R - B.R*) for the problem's aim (auxiliary B recomputed from the asymptote)
    or for an explicit (B.T*, B.R*)."""
    if aim_b is None:
        aim_b = problem.desired_b_plane(ev) if problem.auxiliary else (
            float(problem.desired["b_dot_t"]), float(problem.desired["b_dot_r"]))
    return np.array([ev.values["b_dot_t"] - aim_b[0], ev.values["b_dot_r"] - aim_b[1]])


def _correction(problem: FlybyProblem, res: TargetResult, extra: dict | None = None) -> Correction:
    achieved: dict[str, float] = {}
    try:
        achieved = _achieved(problem.evaluate(res.u))
    except EVALUATION_ERRORS:
        pass
    return Correction(np.array(res.u, float), res.converged, achieved, problem.t0, res.reason,
                      {"iterations": res.iterations, "evaluations": res.evaluations, **(extra or {})})


def project_to_critical_plane(residual: Callable, u0, tol, *, perturbation: float = 1e-6,
                              max_iterations: int = 20, step_tol: float = 1e-9,
                              step_rtol: float = 1e-6) -> TargetResult:
    """MAESTRO MFG (§2.5): from a solution u0 of psi(u) = 0 (fewer targets than controls), iterate
    u <- G^+ (G u - psi(u)) with G = dpsi/du by forward differences: the Newton step followed by the
    projection onto the critical plane (the row space of G; G^+ G = I - C C^T/C^T C for the adjoined
    normal C of MAESTRO's two-target case). Converged when psi is within tol and the step below
    step_tol + step_rtol |u| (km/s; the differenced G limits how well u can lie in its row space)."""
    u = np.array(u0, dtype=float)
    evals, history = 0, []
    for it in range(max_iterations):
        r = np.asarray(residual(u), dtype=float)
        evals += 1
        jac = finite_difference_jacobian(lambda v: np.asarray(residual(v), float), u, r, perturbation)
        evals += u.size
        u_new = np.linalg.pinv(jac) @ (jac @ u - r)
        history.append(r)
        small = float(np.linalg.norm(u_new - u)) <= step_tol + step_rtol * float(np.linalg.norm(u))
        if small and np.all(np.abs(r) <= tol):
            return TargetResult(True, u, r, r, tuple(history), it, evals, "", "projection", jac)
        u = u_new
    r = np.asarray(residual(u), dtype=float)
    ok = bool(np.all(np.abs(r) <= tol))
    return TargetResult(ok, u, r, r, tuple(history), max_iterations, evals + 1,
                        "" if ok else "the critical-plane projection did not converge", "projection")


def _project(residual: Callable, first: TargetResult, tol, context: FlybyContext) -> TargetResult:
    """The critical-plane projection from a converged targeting result; a failed evaluation during the
    projection is a returned non-convergence (at the targeted u)."""
    if not first.converged:
        return first
    try:
        return project_to_critical_plane(residual, first.u, tol, perturbation=context.perturbation,
                                         max_iterations=context.max_iterations)
    except EVALUATION_ERRORS as exc:
        return TargetResult(False, first.u, first.achieved, first.residual, first.history, first.iterations,
                            first.evaluations, f"projection failed: {exc}", "projection")


def _minimum_norm(residual: Callable, u0, tol, context: FlybyContext) -> TargetResult:
    """Target psi(u) = 0 (targeting.solve's minimum-norm Newton steps), then project (MFG)."""
    first = solve(residual, u0, np.zeros(len(tol)), tol=tol, **context.solve_options)
    return _project(residual, first, tol, context)


# ---- MFG, FTA, FTE ----------------------------------------------------------------------------


@dataclass(frozen=True)
class MinimumMidcourseFuel:
    """MFG: B.T, B.R with free arrival time and the least |dv| (module docstring)."""

    aim: Mapping[str, float]
    name: str = "minimum_midcourse_fuel"

    def correct(self, propagator, t: float, x, context: FlybyContext) -> Correction:
        problem = context.problem(propagator, t, x, _check_aim(self.aim))
        tol = context.tolerance(problem.residual_names)
        first = context.target(problem)
        if not first.converged:
            return _correction(problem, first)
        res = _project(problem.residual, first, tol, context)
        normal = np.cross(*res.jacobian) if res.jacobian is not None and res.jacobian.shape[0] == 2 else None
        return _correction(problem, res, {"critical_plane_normal": normal, "targeted_dv": first.u})


@dataclass(frozen=True)
class FixedTimeOfArrival:
    """FTA (MAESTRO): B.T, B.R and the closest-approach epoch t_ca (s, ET)."""

    aim: Mapping[str, float]
    t_ca: float
    name: str = "fixed_time_of_arrival"

    def correct(self, propagator, t: float, x, context: FlybyContext) -> Correction:
        problem = context.problem(propagator, t, x, {**_check_aim(self.aim), "t_ca": float(self.t_ca)})
        res = context.target(problem)
        return _correction(problem, res)


@dataclass(frozen=True)
class FixedArrivalPosition:
    """STEAP's nonlinear FTA: the body-relative position r_target (km) at the fixed epoch t_arrival."""

    r_target: Sequence[float]
    t_arrival: float
    name: str = "fixed_arrival_position"

    def correct(self, propagator, t: float, x, context: FlybyContext) -> Correction:
        problem = context.problem(propagator, t, x, {"x_f": 0.0, "y_f": 0.0, "z_f": 0.0},
                                  t_final=float(self.t_arrival))
        target = np.asarray(self.r_target, dtype=float)
        res = solve(lambda u: problem.evaluate(u).x_rel[:3], np.zeros(3), target, tol=context.tol_length,
                    **context.solve_options)
        return Correction(res.u, res.converged, {"x": res.achieved[0], "y": res.achieved[1],
                                                 "z": res.achieved[2]}, t, res.reason,
                          {"iterations": res.iterations})


@dataclass(frozen=True)
class FixedTargetEnergy:
    """FTE: B.T, B.R and the arrival energy C3 (km^2/s^2; MAESTRO's psi4 as v_he = sqrt C3)."""

    aim: Mapping[str, float]
    c3: float
    name: str = "fixed_target_energy"

    def correct(self, propagator, t: float, x, context: FlybyContext) -> Correction:
        problem = context.problem(propagator, t, x, {**_check_aim(self.aim), "c3": float(self.c3)})
        res = context.target(problem)
        return _correction(problem, res)


# ---- the retro-dependent laws: VTE, MTF, VTI, VAD ---------------------------------------------


def _need_mass(context: FlybyContext) -> None:
    if context.mass is None:
        raise ValueError("the retro laws need the spacecraft mass before the midcourse (FlybyContext.mass)")


def retro_dv_after(context: FlybyContext, retro: SolidRetro, dv_midcourse: float) -> float:
    """The solid retro's dV at the mass left after a midcourse of |dv| (MAESTRO §3.1.6)."""
    return retro.dv(context.mass - context.midcourse_fuel(dv_midcourse))


@dataclass(frozen=True)
class VariableTargetEnergy:
    """VTE: B.T, B.R and psi5 = v_pr - sqrt(mu/r_pd) = 0, v_pr = sqrt(C3 + 2 mu/r_pd) - dV_r(u)."""

    aim: Mapping[str, float]
    r_pd: float
    retro: SolidRetro
    name: str = "variable_target_energy"

    def correct(self, propagator, t: float, x, context: FlybyContext) -> Correction:
        _need_mass(context)
        problem = context.problem(propagator, t, x, _check_aim(self.aim))
        mu = problem.mu

        def residual(u: np.ndarray) -> np.ndarray:
            ev = problem.evaluate(u)
            dv_r = retro_dv_after(context, self.retro, float(np.linalg.norm(u)))
            v_pr = math.sqrt(ev.values["c3"] + 2.0 * mu / self.r_pd) - dv_r
            return np.append(_aim_miss(problem, ev), v_pr - math.sqrt(mu / self.r_pd))

        tol = context.tolerance(["b_dot_t", "b_dot_r", "v_pr"])
        res = solve(residual, np.zeros(3), np.zeros(3), tol=tol, **context.solve_options)
        dv_r = retro_dv_after(context, self.retro, float(np.linalg.norm(res.u)))
        return _correction(problem, res, {"retro_dv": dv_r, "psi5": float(res.residual[-1])})


def total_fuel(problem: FlybyProblem, context: FlybyContext, retro: SolidRetro, r_d: float, i_d: float,
               ev: FlybyEvaluation, dv_midcourse: float) -> dict[str, float]:
    """MAESTRO psi6 (§2.2) for a trajectory evaluated at closest approach: midcourse fuel + trim fuel
    after the anti-velocity retro at periapsis (insertion.retro_at_periapsis), MAESTRO's trim to the
    circle (r_d, i_d) about the problem's equator pole (trims.trim_cost), both by the rocket equation."""
    m1 = context.mass - context.midcourse_fuel(dv_midcourse)
    firing = retro_at_periapsis(problem.mu, ev.x_rel, ev.t, retro.dv(m1))
    trim = trim_cost(problem.mu, firing.x_after, r_d, i_d, pole=problem.equator_pole, m0=retro.mass_after(m1),
                     isp=context.isp)
    mc = context.mass - m1
    return {"midcourse_fuel": mc, "trim_fuel": trim.fuel, "total_fuel": mc + trim.fuel, "trim_dv": trim.total}


@dataclass(frozen=True)
class MinimumTotalFuel:
    """MTF: B.T, B.R and the least midcourse + trim fuel over the arrival time (module docstring).
    `step` is the arrival-time step (s) of the bracketing search, `max_steps` its limit."""

    aim: Mapping[str, float]
    r_d: float
    i_d: float
    retro: SolidRetro
    step: float = 1800.0
    max_steps: int = 12
    name: str = "minimum_total_fuel"

    def cost(self, propagator, t: float, x, context: FlybyContext, t_ca: float):
        """(psi6 breakdown, FTA correction) at arrival epoch t_ca; psi6 = inf if FTA fails."""
        fix = FixedTimeOfArrival(self.aim, t_ca).correct(propagator, t, x, context)
        if not fix.converged:
            return {"total_fuel": math.inf}, fix
        problem = context.problem(propagator, t, x, {**_check_aim(self.aim), "t_ca": t_ca})
        try:
            ev = problem.evaluate(fix.dv)
            dv = float(np.linalg.norm(fix.dv))
            return total_fuel(problem, context, self.retro, self.r_d, self.i_d, ev, dv), fix
        except EVALUATION_ERRORS:
            return {"total_fuel": math.inf}, fix

    def correct(self, propagator, t: float, x, context: FlybyContext) -> Correction:
        _need_mass(context)
        mfg = MinimumMidcourseFuel(self.aim).correct(propagator, t, x, context)
        if not mfg.converged or "t_ca" not in mfg.achieved:
            return Correction(mfg.dv, False, mfg.achieved, t, f"MFG start failed: {mfg.reason}")
        samples = {}

        def psi6(t_ca: float) -> float:
            if t_ca not in samples:
                samples[t_ca] = self.cost(propagator, t, x, context, t_ca)
            return samples[t_ca][0]["total_fuel"]

        bracket = _bracket_minimum(psi6, mfg.achieved["t_ca"], self.step, self.max_steps)
        if bracket is None:
            return Correction(mfg.dv, False, mfg.achieved, t, "psi6 has no bracketed minimum in the search")
        t_star = _parabola_vertex(bracket, [psi6(s) for s in bracket])
        if not psi6(t_star) <= min(psi6(s) for s in bracket):
            t_star = min(bracket, key=psi6)
        fuel, fix = samples[t_star]
        return Correction(fix.dv, fix.converged, fix.achieved, t, fix.reason,
                          {**fuel, "t_ca": t_star, "mfg_t_ca": mfg.achieved["t_ca"], "samples": len(samples)})


def _bracket_minimum(f: Callable[[float], float], t0: float, step: float, max_steps: int):
    """Step from t0 in the downhill direction until f(t_{n-1}) >= f(t_n) <= f(t_{n+1}) (MAESTRO MTF)."""
    if f(t0 + step) > f(t0 - step):
        step = -step
    a, b = t0, t0 + step
    if not f(b) <= f(a):  # both neighbours are higher: t0 is the middle of the bracket
        return (t0 - abs(step), t0, t0 + abs(step)) if math.isfinite(f(t0)) else None
    for _ in range(max_steps):
        c = b + step
        if f(c) >= f(b):
            return tuple(sorted((a, b, c)))
        a, b = b, c
    return None


def _parabola_vertex(ts: Sequence[float], fs: Sequence[float]) -> float:
    """The vertex of the parabola through three points (MAESTRO's fit to T*)."""
    (a, b, c), (fa, fb, fc) = ts, fs
    if not all(math.isfinite(v) for v in fs):
        return b
    num = (b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)
    den = (b - a) * (fb - fc) - (b - c) * (fb - fa)
    return b if den == 0.0 else b - 0.5 * num / den


# ---- VTI and VAD: aims that move with the achieved burn ---------------------------------------


def vti_aims(s_hat, c3: float, mu: float, r_d: float, i_d: float, dv_retro: float, equator_pole) -> list:
    """Appendix D: the miss vectors B (km, 3-vectors) of the hyperbolas with asymptote S, energy C3
    and periapsis r_d for which a retro of dv_retro at periapsis along V_p cos A + H sin A leaves a
    circle of radius r_d (5) and inclination i_d (11). Up to four (two signs of sin A (6), two
    orientations (ORIENT)); none if |cos A| > 1 (no out-of-plane circularisation: an underburn).

    Vector form of (1)-(11) (it agrees with the digest's corrected (12)): H the unit normal of the
    approach plane (H . S = 0), B_hat = S x H,
    V_p = S sin(alpha) - B_hat cos(alpha) with cos alpha = 1/e, H_c = cos(beta) H - sin(beta) V_p
    with (7)-(8); H_c . K = cos i_d is linear in (cos th, sin th) of H about S."""
    s = np.asarray(s_hat, float) / np.linalg.norm(s_hat)
    k = np.asarray(equator_pole, float) / np.linalg.norm(equator_pole)
    v_p, v_c = math.sqrt(c3 + 2.0 * mu / r_d), math.sqrt(mu / r_d)
    cos_a = (v_c * v_c - dv_retro**2 - v_p * v_p) / (2.0 * v_p * dv_retro)  # (5)
    if abs(cos_a) > 1.0:
        return []
    e = 1.0 + r_d * c3 / mu
    cos_al, sin_al = 1.0 / e, math.sqrt(e * e - 1.0) / e
    b_mag = r_d * v_p / math.sqrt(c3)  # Appendix C (11): b = h / v_inf
    e1 = np.cross(s, k)
    if float(np.linalg.norm(e1)) < 1e-12:
        return []
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(s, e1)
    aims = []
    for sin_a in {math.sqrt(1.0 - cos_a * cos_a), -math.sqrt(1.0 - cos_a * cos_a)}:
        cos_b, sin_b = (v_p + dv_retro * cos_a) / v_c, dv_retro * sin_a / v_c  # (7), (8)
        w = cos_b * k + sin_b * cos_al * np.cross(k, s)  # H_c . K = H . w - sin_b sin_al (S . K)
        w1, w2 = float(w @ e1), float(w @ e2)
        amp, rhs = math.hypot(w1, w2), math.cos(i_d) + sin_b * sin_al * float(s @ k)
        if amp == 0.0 or abs(rhs) > amp:
            continue
        for th in {math.atan2(w2, w1) + math.acos(rhs / amp), math.atan2(w2, w1) - math.acos(rhs / amp)}:
            h = math.cos(th) * e1 + math.sin(th) * e2
            aims.append(b_mag * np.cross(s, h))
    return aims


def vad_periapsis(c3: float, mu: float, r_d: float, dv_retro: float) -> float:
    """Appendix E: the periapsis r_p for which an in-plane retro of dv_retro at radius r_d leaves a
    circle there: h = (C3 + 3 mu/r_d - dv^2) r_d/(2 v_c) ((10), corrected), r_p = (sqrt(mu^2 + C3 h^2)
    - mu)/C3 ((11)). nan unless 0 < r_p < r_d (an overburn)."""
    v_c = math.sqrt(mu / r_d)
    h = (c3 + 3.0 * mu / r_d - dv_retro**2) * r_d / (2.0 * v_c)
    r_p = (math.sqrt(mu * mu + c3 * h * h) - mu) / c3
    return r_p if 0.0 < r_p < r_d and h > 0.0 else math.nan


@dataclass(frozen=True)
class _MovingAim:
    """A law whose B-plane aim is recomputed from each trajectory and the retro dV of its burn."""

    r_d: float
    i_d: float
    retro: SolidRetro
    t_ca: float | None = None

    def aims(self, ev: FlybyEvaluation, problem: FlybyProblem, dv_retro: float) -> list:
        raise NotImplementedError

    def correct(self, propagator, t: float, x, context: FlybyContext) -> Correction:
        _need_mass(context)
        nominal = {"r_ca": self.r_d, "inclination": self.i_d}
        extra = {} if self.t_ca is None else {"t_ca": float(self.t_ca)}
        problem = context.problem(propagator, t, x, {**nominal, **extra})
        chosen: list = []

        def residual(u: np.ndarray) -> np.ndarray:
            ev = problem.evaluate(u)
            dv_r = retro_dv_after(context, self.retro, float(np.linalg.norm(u)))
            aim = self._pick(self.aims(ev, problem, dv_r), ev, chosen)
            miss = _aim_miss(problem, ev, aim)
            return miss if self.t_ca is None else np.append(miss, ev.values["t_ca"] - self.t_ca)

        names = ["b_dot_t", "b_dot_r"] + ([] if self.t_ca is None else ["t_ca"])
        tol = context.tolerance(names)
        if self.t_ca is None:
            res = _minimum_norm(residual, np.zeros(3), tol, context)
        else:
            res = solve(residual, np.zeros(3), np.zeros(3), tol=tol, **context.solve_options)
        dv_r = retro_dv_after(context, self.retro, float(np.linalg.norm(res.u)))
        return _correction(problem, res, {"retro_dv": dv_r, "overburn": bool(chosen and chosen[-1][1])})

    @staticmethod
    def _pick(candidates: list, ev: FlybyEvaluation, chosen: list):
        """The (B.T*, B.R*) of the candidate B nearest the previous choice (the first time: nearest the
        achieved B), so the targeter follows one branch; None (the nominal aim) if there is none."""
        if not candidates:
            chosen.append((None, False))
            return None
        bp = ev.b_plane
        ref = chosen[-1][0] if chosen and chosen[-1][0] is not None else bp.b_vec
        best = min(candidates, key=lambda b: float(np.linalg.norm(b - ref)))
        chosen.append((best, True))
        return float(best @ bp.t_hat), float(best @ bp.r_hat)


@dataclass(frozen=True)
class VariableTargetInclination(_MovingAim):
    """VTI (Appendix D): aim so the out-of-plane periapsis retro leaves the circle (r_d, i_d)."""

    name: str = "variable_target_inclination"

    def aims(self, ev: FlybyEvaluation, problem: FlybyProblem, dv_retro: float) -> list:
        bp = ev.b_plane
        return vti_aims(bp.s_hat, bp.c3, problem.mu, self.r_d, self.i_d, dv_retro, problem.equator_pole)


@dataclass(frozen=True)
class VariableApproachDistance(_MovingAim):
    """VAD (Appendix E): aim at the periapsis from which the in-plane retro at r_d (before periapsis,
    IVTI > 0) circularises there, in the plane of inclination i_d."""

    name: str = "variable_approach_distance"

    def aims(self, ev: FlybyEvaluation, problem: FlybyProblem, dv_retro: float) -> list:
        bp = ev.b_plane
        r_p = vad_periapsis(bp.c3, problem.mu, self.r_d, dv_retro)
        if not math.isfinite(r_p):
            return []
        bt, br = desired_b(bp.s_hat, bp.v_inf, problem.mu, r_p, self.i_d, problem.pole, problem.equator_pole)
        return [bt * bp.t_hat + br * bp.r_hat]  # desired_b's T, R are bp's: the same S and pole


# ---- fixed attitude ---------------------------------------------------------------------------


@dataclass(frozen=True)
class FixedAttitude:
    """Fixed-attitude "guidance": dv = m u along the fixed inertial unit vector u, ignited `delay` s
    after t. Scans delays x magnitudes (km/s) for the least B-plane miss, then (refine) Newton on
    (delay, magnitude) to null the miss (module docstring)."""

    aim: Mapping[str, float]
    direction: Sequence[float]
    delays: Sequence[float]
    magnitudes: Sequence[float]
    refine: bool = True
    name: str = "fixed_attitude"

    def _miss(self, propagator, t: float, x, context: FlybyContext, delay: float, mag: float) -> np.ndarray:
        t_ig = t + delay
        x_ig = np.asarray(x, float)
        if delay != 0.0:
            x_ig = propagator.propagate(t, x_ig, t_ig).x1
        problem = context.problem(propagator, t_ig, x_ig, _check_aim(self.aim))
        ev = problem.evaluate(mag * self._unit())
        return _aim_miss(problem, ev)

    def _unit(self) -> np.ndarray:
        d = np.asarray(self.direction, float)
        return d / np.linalg.norm(d)

    def scan(self, propagator, t: float, x, context: FlybyContext) -> np.ndarray:
        """|miss| (km) on the grid delays x magnitudes (inf where the evaluation fails)."""
        grid = np.full((len(self.delays), len(self.magnitudes)), math.inf)
        for i, delay in enumerate(self.delays):
            for j, mag in enumerate(self.magnitudes):
                try:
                    grid[i, j] = float(np.linalg.norm(self._miss(propagator, t, x, context, delay, mag)))
                except EVALUATION_ERRORS:
                    pass
        return grid

    def correct(self, propagator, t: float, x, context: FlybyContext) -> Correction:
        grid = self.scan(propagator, t, x, context)
        if not np.isfinite(grid).any():
            return Correction(np.zeros(3), False, {}, t, "no grid point reaches the target body")
        i, j = np.unravel_index(int(np.argmin(grid)), grid.shape)
        u = np.array([float(self.delays[i]), float(self.magnitudes[j])])
        res = None
        if self.refine:
            res = solve(lambda c: self._miss(propagator, t, x, context, c[0], c[1]), u, np.zeros(2),
                        tol=context.tol_length, perturbation=[1.0, context.perturbation],
                        max_iterations=context.max_iterations, fallback=False)
            u = res.u if res.converged else u
        miss = self._miss(propagator, t, x, context, u[0], u[1])
        ok = bool(np.all(np.abs(miss) <= context.tol_length))
        why = res.reason if res is not None and res.reason else "the best grid point misses"
        reason = "" if ok else why
        achieved = {"miss_b_dot_t": float(miss[0]), "miss_b_dot_r": float(miss[1])}
        return Correction(u[1] * self._unit(), ok, achieved,
                          t + u[0], reason, {"delay": u[0], "magnitude": u[1], "grid_miss": grid})


def solution(law: GuidanceLaw, request: Any) -> Any:
    """The law's correction from the request's state and flyby context, as a law plugin's Solution
    (stdlib/guidance_laws): a later ignition epoch only when the law chose one (fixed attitude)."""
    from mis.stdlib.guidance_laws import Solution

    corr = law.correct(request.propagator, request.et, request.x, request.flyby())
    later = corr.t if corr.t > request.et + 1e-6 else None
    return Solution(np.asarray(corr.dv, dtype=float), converged=bool(corr.converged),
                    reason=corr.reason or None, t=later)
