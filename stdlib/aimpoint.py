"""Biased-aimpoint guidance with a probability-of-impact limit (planetary quarantine).

References: steap-overview.md §6 ("Biased aimpoint guidance", (7.62)-(7.78)), §13 (BIAIM's 1e-3 P_I
outer tolerance); steap-subroutines.md §13.4 (BIAIM (1)-(29), after Mitchell & Wong 1968),
§13.5 (POICOM).

The policy dV = Gamma dX^ + Psi d_mu (7.62) moves the aimpoint mu in the impact plane (2 DOF):
* mu: 2VBP (B.T, B.R); 3VBP the first two of (B.T, B.R, t_SI); FTA mu = A r_CA with
  A = [r_hat^T; (r x v)^T/(r v)] at closest approach (BIAIM (1)-(4));
* Psi: 2VBP eta2^T (eta2 eta2^T)^-1 (7.65; (16)), 3VBP eta2^-1 [I_2; 0] (17), FTA eta2^-1 A^T (18);
* the projected covariance Lambda: 2VBP W+, 3VBP its top-left 2x2, FTA A W+ A^T ((7)-(9)), with
  W+ = eta P_C+ eta^T and P_C+ = P_K- + diag(0, Q~) (BIAIM (5)-(6), POICOM);
* P_OI = pi R_c^2 p (7.66), p = exp(-mu^T Lambda^-1 mu/2)/(2 pi |Lambda|^1/2) at the planet centre
  (7.67) (the OCR's script L / N symbols read as Lambda); R_c = R_p (FTA) or
  R_p sqrt(1 + 2 mu_p/(v_inf^2 R_p)) (B-plane policies, BIAIM (12)).
The aimpoint minimises J = (mu - mu*)^T A~ (mu - mu*) (7.69) subject to P_OI <= P_I (7.68), i.e.
mu^T Lambda^-1 mu >= c^2 with c^2 = 2 ln[R_c^2/(2 |Lambda|^1/2 P_I)] (7.70)-(7.71); the optimum lies on
the ellipse, where the necessary condition (7.75) ([verified] in the digest: the 2-D cross product
[A~ (mu - mu*)] x [Lambda^-1 mu] = 0, written out as BIAIM (28)) holds. It is solved by Newton on
(ellipse, (7.75)) from BIAIM's start (29): the intersection of the extended mu* ray with the ellipse,
and (our addition) from a few more starts around the ellipse, since (7.75) also holds at the maxima
and BIAIM's start can fall in their basin; the least J wins.
A~ = I at the last midcourse (least miss), else Psi_{j+1}^T Psi_{j+1} (7.76)-(7.77) with
eta_{j+1} = eta_j Phi_{j+1,j}^-1, which minimises the next event's bias-removal dV.
The outer loop (BIAIM) re-sizes Q~ from the total dV (which depends on the bias) until
|P_OI - P_I| <= 1e-3 P_I; it is skipped when Q~ = 0 (injection). Bias dV_B = Psi d_mu (7.78),
removal dV_RB = -Psi d_mu, a change of bias Psi (d_mu2 - d_mu1) (BIAIM (19)-(21)).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

POLICIES = ("2vbp", "3vbp", "fta")
OUTER_TOLERANCE = 1e-3  # BIAIM: |P_OI - P_I| <= 1e-3 P_I


def impact_plane_matrix(r_ca, v_ca) -> np.ndarray:
    """A (2 x 3) of BIAIM (4): rows r_hat and (r x v)/(r v) at closest approach (FTA impact plane)."""
    r, v = np.asarray(r_ca, float), np.asarray(v_ca, float)
    rn, vn = float(np.linalg.norm(r)), float(np.linalg.norm(v))
    return np.vstack([r / rn, np.cross(r, v) / (rn * vn)])


def psi_matrix(policy: str, eta, a=None) -> np.ndarray:
    """Psi (3 x 2): the velocity change that moves the aimpoint by d_mu (BIAIM (16)-(18))."""
    eta2 = np.asarray(eta, float)[:, 3:6]
    if policy == "2vbp":
        return eta2.T @ np.linalg.inv(eta2 @ eta2.T)
    if policy == "3vbp":
        return np.linalg.solve(eta2, np.vstack([np.eye(2), np.zeros((1, 2))]))
    if policy == "fta":
        return np.linalg.solve(eta2, np.asarray(a, float).T)
    raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")


def aimpoint(policy: str, tau, a=None) -> np.ndarray:
    """mu from the target vector tau: (B.T, B.R), (B.T, B.R, t_SI)[:2] or A r_CA (BIAIM (1)-(3))."""
    tau = np.asarray(tau, float)
    return np.asarray(a, float) @ tau[:3] if policy == "fta" else tau[:2].copy()


def projected_covariance(policy: str, w_plus, a=None) -> np.ndarray:
    """Lambda: W+ (2VBP), its top-left 2x2 (3VBP), A W+ A^T (FTA) (BIAIM (7)-(9))."""
    w = np.asarray(w_plus, float)
    if policy == "fta":
        return np.asarray(a, float) @ w[:3, :3] @ np.asarray(a, float).T
    return w[:2, :2].copy()


def capture_radius(policy: str, r_p: float, mu_p: float | None = None, v_inf: float | None = None) -> float:
    """R_c: R_p for FTA, R_p sqrt(1 + 2 mu_p/(v_inf^2 R_p)) for the B-plane policies (BIAIM (12))."""
    if policy == "fta":
        return float(r_p)
    return float(r_p) * math.sqrt(1.0 + 2.0 * mu_p / (v_inf * v_inf * r_p))


def probability_of_impact(mu, lam, r_c: float) -> float:
    """P_OI = pi R_c^2 p, p the impact-plane normal density at the planet centre (7.66)-(7.67)."""
    mu, lam = np.asarray(mu, float), np.asarray(lam, float)
    density = math.exp(-0.5 * float(mu @ np.linalg.solve(lam, mu)))
    p = density / (2.0 * math.pi * math.sqrt(np.linalg.det(lam)))
    return math.pi * r_c * r_c * p


def ellipse_constant(lam, r_c: float, p_i: float) -> float:
    """c^2 = 2 ln[R_c^2/(2 |Lambda|^1/2 P_I)] (7.71): P_OI = P_I on mu^T Lambda^-1 mu = c^2."""
    return 2.0 * math.log(r_c * r_c / (2.0 * math.sqrt(np.linalg.det(np.asarray(lam, float))) * p_i))


def biaim_start(mu_star, lam_inv, c2: float) -> np.ndarray:
    """BIAIM (29): the extended mu* ray on the ellipse lambda1 mu1^2 + 2 lambda3 mu1 mu2 + lambda2 mu2^2 = c^2
    (written for either axis, so that mu2* = 0 is allowed)."""
    s = np.asarray(mu_star, float)
    lam_inv = np.asarray(lam_inv, float)
    if not np.any(s):
        s = np.linalg.eigh(lam_inv)[1][:, 0]  # no preferred side: the ellipse's major axis
    return s * math.sqrt(c2 / float(s @ lam_inv @ s))


@dataclass(frozen=True)
class AimpointSolution:
    """The constrained aimpoint: mu on the ellipse, J, the Newton iterations and whether they converged."""

    mu: np.ndarray
    cost: float
    iterations: int
    converged: bool


def _newton_on_ellipse(mu, mu_star, a_t, lam_inv, c2: float, scale: float, tol: float, max_iterations: int):
    """Newton on F = (mu^T Lambda^-1 mu - c^2, (7.75)) from mu; (mu, iterations, converged)."""
    for it in range(1, max_iterations + 1):
        g, d = lam_inv @ mu, a_t @ (mu - mu_star)
        f = np.array([float(mu @ g) - c2, d[0] * g[1] - d[1] * g[0]])  # (7.75) as the cross product
        jac = np.array([2.0 * g, a_t[0] * g[1] + d[0] * lam_inv[1] - a_t[1] * g[0] - d[1] * lam_inv[0]])
        try:
            step = np.linalg.solve(jac, -f)
        except np.linalg.LinAlgError:
            return mu, it, False
        mu = mu + step
        if float(np.linalg.norm(step)) <= tol * scale:
            return mu, it, True
    return mu, max_iterations, False


def constrained_aimpoint(mu_star, lam, c2: float, a_tilde=None, *, tol: float = 1e-11,
                         max_iterations: int = 50, extra_starts: int = 8) -> AimpointSolution:
    """The least J on the ellipse (7.68)-(7.75): Newton on (ellipse, (7.75)) from BIAIM's start (29).

    (7.75) holds at every stationary point of J on the ellipse (up to four: minima, maxima), and
    BIAIM's ray start can lie in the basin of a non-minimal one when mu* is deep inside the ellipse.
    So Newton is also started from `extra_starts` points evenly around the ellipse (our addition to
    BIAIM) and the converged point of least J is returned; `iterations` counts BIAIM's start's."""
    s = np.asarray(mu_star, float)
    a_t = np.eye(2) if a_tilde is None else np.asarray(a_tilde, float)
    lam = np.asarray(lam, float)
    lam_inv = np.linalg.inv(lam)
    scale = math.sqrt(c2 / float(np.min(np.linalg.eigvalsh(lam_inv))))  # the ellipse's semi-major axis
    chol = np.linalg.cholesky(lam)
    starts = [biaim_start(s, lam_inv, c2)] + [
        math.sqrt(c2) * chol @ np.array([math.cos(th), math.sin(th)])
        for th in np.linspace(0.0, 2.0 * math.pi, extra_starts, endpoint=False)]
    best, first_its = None, 0
    for k, mu0 in enumerate(starts):
        mu, its, ok = _newton_on_ellipse(mu0, s, a_t, lam_inv, c2, scale, tol, max_iterations)
        first_its = its if k == 0 else first_its
        cost = float((mu - s) @ a_t @ (mu - s))
        if ok and (best is None or cost < best[1]):
            best = (mu, cost)
    if best is None:
        return AimpointSolution(starts[0], math.inf, first_its, False)
    return AimpointSolution(best[0], best[1], first_its, True)


@dataclass(frozen=True)
class BiasedAimpoint:
    """BIAIM's output: the aimpoint mu, the shift d_mu = mu - mu*, the bias dV_B = Psi d_mu (7.78) and,
    if a previous bias is replaced, the change Psi (d_mu - d_mu_prev) (BIAIM (21)); P_OI at mu with the
    final Lambda, c^2, Lambda, Q~ and the outer iterations; `biased` False when mu* already meets P_I
    (then dv_bias removes any previous bias, -Psi d_mu_prev (19))."""

    mu: np.ndarray
    delta_mu: np.ndarray
    dv_bias: np.ndarray
    p_oi: float
    c2: float
    lam: np.ndarray
    q_tilde: np.ndarray
    outer_iterations: int
    converged: bool
    biased: bool


def biased_aimpoint(policy: str, mu_star, eta, psi, p_k, p_i: float, r_c: float, *,
                    q_of_dv: Callable[[np.ndarray], np.ndarray] | None = None, dv_base=None,
                    a=None, a_tilde=None, previous_bias=None, max_outer: int = 20) -> BiasedAimpoint:
    """BIAIM: the aimpoint with P_OI <= P_I nearest mu* in the A~ norm (module docstring).

    eta: the policy's variation matrix; psi: its Psi; p_k: P_K^- (6x6 or augmented); q_of_dv: dV ->
    Q~ (e.g. functools.partial(execution.qcomp, model=...)), None at injection (Q~ = 0, no outer
    loop); dv_base: the dV before the bias (statistical plus non-statistical) to which the bias adds;
    a: the FTA impact-plane matrix; previous_bias: d_mu of a bias imparted earlier.
    """
    s = np.asarray(mu_star, float)
    base = np.zeros(3) if dv_base is None else np.asarray(dv_base, float)
    prev = np.zeros(2) if previous_bias is None else np.asarray(previous_bias, float)
    q = np.zeros((3, 3)) if q_of_dv is None or not np.any(base) else q_of_dv(base)

    def lam_of(q_tilde: np.ndarray) -> np.ndarray:
        p_c = np.array(p_k, float)
        p_c[3:6, 3:6] += q_tilde
        e = np.asarray(eta, float)
        return projected_covariance(policy, e @ p_c[:6, :6] @ e.T, a)

    lam = lam_of(q)
    if probability_of_impact(s, lam, r_c) <= p_i:
        d_mu = np.zeros(2)
        return BiasedAimpoint(s.copy(), d_mu, -np.asarray(psi) @ prev, probability_of_impact(s, lam, r_c),
                              ellipse_constant(lam, r_c, p_i), lam, q, 0, True, False)
    for outer in range(1, max_outer + 1):
        c2 = ellipse_constant(lam, r_c, p_i)
        sol = constrained_aimpoint(s, lam, c2, a_tilde)
        d_mu = sol.mu - s
        dv_bias = np.asarray(psi) @ (d_mu - prev)
        if q_of_dv is None:
            return BiasedAimpoint(sol.mu, d_mu, dv_bias, probability_of_impact(sol.mu, lam, r_c), c2, lam, q,
                                  outer, sol.converged, True)
        q = q_of_dv(base + dv_bias)
        lam = lam_of(q)
        p_oi = probability_of_impact(sol.mu, lam, r_c)
        if abs(p_oi - p_i) <= OUTER_TOLERANCE * p_i:
            return BiasedAimpoint(sol.mu, d_mu, dv_bias, p_oi, c2, lam, q, outer, sol.converged, True)
    return BiasedAimpoint(sol.mu, d_mu, dv_bias, p_oi, c2, lam, q, max_outer, False, True)
