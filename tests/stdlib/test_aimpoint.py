"""Biased aimpoint (mis.stdlib.aimpoint): Psi moves the aimpoint by d_mu for every policy; P_OI (7.66)-(7.67)
against a Monte Carlo count of impacts; the constrained aimpoint lies on the P_OI = P_I ellipse, meets the
necessary condition (7.75) and is the global minimum of J over the ellipse; BIAIM's outer loop on Q~
converges to |P_OI - P_I| <= 1e-3 P_I."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from mis.stdlib.aimpoint import (
    aimpoint,
    biased_aimpoint,
    capture_radius,
    constrained_aimpoint,
    ellipse_constant,
    impact_plane_matrix,
    probability_of_impact,
    projected_covariance,
    psi_matrix,
)
from mis.stdlib.bplane import bplane
from mis.stdlib.conics import Elements, keplerian_to_cartesian
from mis.stdlib.execution import ExecutionErrorModel, qcomp
from mis.stdlib.guidance import bplane_partials, fta_policy, target_covariance, two_vbp_policy
from mis.stdlib.kepler import kepler_step, kepler_stm

MU = 42828.375214  # Mars
R_MARS = 3396.19
Z = np.array([0.0, 0.0, 1.0])
LAM = np.array([[900.0**2, 0.4 * 900.0 * 500.0], [0.4 * 900.0 * 500.0, 500.0**2]])  # km^2


# The truths of the constrained aimpoint: (7.75) as printed, against which the cross-product form
# that stdlib/aimpoint.py solves is checked, and the weight A~ of (7.77) for a weighted aimpoint.
def necessary_condition(mu, mu_star, a_tilde, lam_inv) -> float:
    """(7.75) / BIAIM (28) as printed, with A~ = [[a1, a3], [a3, a2]], Lambda^-1 = [[l1, l3], [l3, l2]]."""
    (a1, a3), (_, a2) = np.asarray(a_tilde, float)
    (l1, l3), (_, l2) = np.asarray(lam_inv, float)
    m1, m2 = mu
    s1, s2 = mu_star
    return ((a1 * l3 - a3 * l1) * m1 * m1 + (a3 * l2 - a2 * l3) * m2 * m2 + (a1 * l2 - a2 * l1) * m1 * m2
            + (-a1 * l3 * s1 - a3 * l3 * s2 + a3 * l1 * s1 + a2 * l1 * s2) * m1
            + (-a1 * l2 * s1 - a3 * l2 * s2 + a3 * l3 * s1 + a2 * l3 * s2) * m2)


def next_event_weight(policy: str, eta_j, phi_next_j, a_next=None) -> np.ndarray:
    """A~ = Psi_{j+1}^T Psi_{j+1} (7.77), Psi_{j+1} from eta_{j+1} = eta_j Phi_{j+1,j}^-1 (BIAIM (27))."""
    eta_next = np.asarray(eta_j, float) @ np.linalg.inv(np.asarray(phi_next_j, float)[:6, :6])
    psi = psi_matrix(policy, eta_next, a_next)
    return psi.T @ psi


def mars_approach() -> np.ndarray:
    a = -MU / 9.0
    e = 1.0 - 4000.0 / a
    nu = -math.acos((a * (1.0 - e * e) / 3.0e6 - 1.0) / e)
    return keplerian_to_cartesian(Elements(a, e, math.radians(40.0), 0.3, 0.5, nu), MU)


X0 = mars_approach()


def ellipse_points(lam, c2: float, n: int = 7200) -> np.ndarray:
    """mu with mu^T Lambda^-1 mu = c^2, evenly in angle."""
    l_chol = np.linalg.cholesky(lam)
    th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return (math.sqrt(c2) * l_chol @ np.vstack([np.cos(th), np.sin(th)])).T


def test_psi_moves_the_aimpoint_by_delta_mu_for_every_policy():
    t_ca = bplane(X0, MU, Z).t_periapsis
    r, v, phi = kepler_stm(MU, X0[:3], X0[3:], 0.7 * t_ca)
    eta_2 = two_vbp_policy(bplane_partials(np.concatenate([r, v]), MU, Z, "exact"), phi).eta
    assert np.allclose(eta_2[:, 3:] @ psi_matrix("2vbp", eta_2), np.eye(2), atol=1e-10)
    eta_3 = np.vstack([eta_2, np.random.default_rng(0).normal(size=(1, 6)) * 1e4])  # a (B.T, B.R, t_SI) eta
    assert np.allclose(eta_3[:, 3:] @ psi_matrix("3vbp", eta_3), np.vstack([np.eye(2), np.zeros((1, 2))]),
                       atol=1e-9)
    r_ca, v_ca, phi_ca = kepler_stm(MU, X0[:3], X0[3:], t_ca)
    a = impact_plane_matrix(r_ca, v_ca)
    assert np.allclose(a @ a.T, np.eye(2))  # BIAIM (4) at closest approach: orthonormal rows normal to v_CA
    assert np.allclose(a @ v_ca, 0.0, atol=1e-7 * np.linalg.norm(v_ca))
    eta_f = fta_policy(phi_ca).eta
    assert np.allclose(a @ eta_f[:, 3:] @ psi_matrix("fta", eta_f, a), np.eye(2), atol=1e-10)
    # and nonlinearly: the FTA bias moves r_CA by A^T d_mu to first order
    d_mu = np.array([5.0, -3.0])
    x = X0.copy()
    x[3:] += psi_matrix("fta", eta_f, a) @ d_mu
    moved = kepler_step(MU, x[:3], x[3:], t_ca)[0] - r_ca
    assert np.allclose(aimpoint("fta", moved, a), d_mu, rtol=1e-3)


def test_probability_of_impact_matches_a_monte_carlo_count_of_impacts():
    mu, r_c = np.array([600.0, -300.0]), 60.0
    p_oi = probability_of_impact(mu, LAM, r_c)
    rng = np.random.default_rng(3)
    hits = 0
    for _ in range(4):
        b = rng.multivariate_normal(mu, LAM, size=1_000_000)
        hits += int(np.count_nonzero(np.hypot(b[:, 0], b[:, 1]) < r_c))
    # ~ 3e-3 x 4e6 = 12,000 hits: 1 % sampling error; the flat-density approximation adds ~ R_c^2/sigma^2
    assert hits / 4e6 == pytest.approx(p_oi, rel=0.04)


def test_capture_radius_is_the_periapsis_radius_of_grazing_b_plane_trajectories():
    v_inf = 3.0
    r_c = capture_radius("2vbp", R_MARS, MU, v_inf)
    a = -MU / v_inf**2
    e = math.sqrt(1.0 + (r_c / a) ** 2)  # the hyperbola with |B| = R_c
    assert -a * (e - 1.0) == pytest.approx(R_MARS, rel=1e-12)
    assert capture_radius("fta", R_MARS) == R_MARS


@pytest.mark.parametrize("mu_star", [np.array([300.0, 200.0]), np.array([-150.0, 400.0]),
                                     np.array([250.0, 0.0])])
def test_constrained_aimpoint_is_on_the_ellipse_meets_7_75_and_is_the_global_minimum(mu_star):
    r_c, p_i = 60.0, 1e-3
    assert probability_of_impact(mu_star, LAM, r_c) > p_i  # mu* itself violates the limit
    c2 = ellipse_constant(LAM, r_c, p_i)
    sol = constrained_aimpoint(mu_star, LAM, c2)
    assert sol.converged and sol.iterations < 20
    # P_OI <= P_I, with equality: on the ellipse
    assert probability_of_impact(sol.mu, LAM, r_c) == pytest.approx(p_i, rel=1e-9)
    lam_inv = np.linalg.inv(LAM)
    size = np.linalg.norm(sol.mu)
    scale = np.linalg.norm(lam_inv) * size * (size + np.linalg.norm(mu_star))
    assert abs(necessary_condition(sol.mu, mu_star, np.eye(2), lam_inv)) < 1e-10 * scale  # (7.75)
    costs = np.sum((ellipse_points(LAM, c2) - mu_star) ** 2, axis=1)
    assert sol.cost <= costs.min() * (1.0 + 1e-9)


def test_weighted_aimpoint_minimises_the_next_bias_removal_dv():
    r, v, phi = kepler_stm(MU, X0[:3], X0[3:], 2.0e5)
    eta_j = two_vbp_policy(bplane_partials(np.concatenate([r, v]), MU, Z, "exact"), phi).eta
    phi_next = kepler_stm(MU, X0[:3], X0[3:], 5.0e4)[2]  # the next midcourse 5e4 s later
    a_tilde = next_event_weight("2vbp", eta_j, phi_next)
    mu_star, r_c, p_i = np.array([300.0, 200.0]), 60.0, 1e-3
    c2 = ellipse_constant(LAM, r_c, p_i)
    sol = constrained_aimpoint(mu_star, LAM, c2, a_tilde)
    assert sol.converged
    lam_inv = np.linalg.inv(LAM)
    scale = np.linalg.norm(a_tilde) * np.linalg.norm(lam_inv) * np.linalg.norm(sol.mu) * 2e3
    assert abs(necessary_condition(sol.mu, mu_star, a_tilde, lam_inv)) < 1e-10 * scale
    eta_next = eta_j @ np.linalg.inv(phi_next)
    psi_next = psi_matrix("2vbp", eta_next)
    removal = np.linalg.norm((ellipse_points(LAM, c2) - mu_star) @ psi_next.T, axis=1)  # |Psi_{j+1} d_mu|
    assert np.linalg.norm(psi_next @ (sol.mu - mu_star)) <= removal.min() * (1.0 + 1e-9)


def test_cross_product_form_equals_the_printed_7_75():
    rng = np.random.default_rng(5)
    for _ in range(20):
        a_t, lam_inv = (m @ m.T for m in rng.normal(size=(2, 2, 2)))
        mu, mu_star = rng.normal(size=2), rng.normal(size=2)
        d, g = a_t @ (mu - mu_star), lam_inv @ mu
        cross = d[0] * g[1] - d[1] * g[0]
        assert necessary_condition(mu, mu_star, a_t, lam_inv) == pytest.approx(cross, abs=1e-12)


def _two_vbp_case():
    t_si = 2.0e5
    r, v, phi = kepler_stm(MU, X0[:3], X0[3:], t_si)
    policy = two_vbp_policy(bplane_partials(np.concatenate([r, v]), MU, Z, "exact"), phi)
    rng = np.random.default_rng(8)
    g = np.array([30.0] * 3 + [1e-2] * 3)[:, None] * rng.normal(size=(6, 6))  # an early midcourse
    return policy, g @ g.T


def test_biaim_outer_loop_converges_on_the_execution_error_covariance():
    policy, p_k = _two_vbp_case()
    psi = psi_matrix("2vbp", policy.eta)
    model = ExecutionErrorModel(0.05, 5e-4, math.radians(2.0), math.radians(2.0))
    r_c = capture_radius("2vbp", R_MARS, MU, 3.0)
    lam0 = projected_covariance("2vbp", target_covariance(policy.eta, p_k))
    mu_star = np.array([0.5, 0.3]) * math.sqrt(lam0[0, 0])
    p_i = 1e-3
    res = biased_aimpoint("2vbp", mu_star, policy.eta, psi, p_k, p_i, r_c,
                          q_of_dv=functools.partial(qcomp, model=model),
                          dv_base=np.array([0.002, -0.001, 0.0015]))
    assert res.biased and res.converged and res.outer_iterations >= 2
    assert abs(res.p_oi - p_i) <= 1e-3 * p_i
    # counted: B-plane points about the biased aim with the final Lambda hit the capture disk ~ P_I
    b = np.random.default_rng(21).multivariate_normal(res.mu, res.lam, size=1_000_000)
    assert np.count_nonzero(np.hypot(b[:, 0], b[:, 1]) < r_c) / 1e6 == pytest.approx(p_i, rel=0.15)
    assert np.allclose(res.dv_bias, psi @ res.delta_mu)  # (7.78)
    # the returned Lambda is the one Q~ of the total dV gives
    p_c = p_k.copy()
    p_c[3:, 3:] += qcomp(np.array([0.002, -0.001, 0.0015]) + res.dv_bias, model)
    assert np.allclose(res.lam, target_covariance(policy.eta, p_c))


def test_at_injection_the_aimpoint_meets_the_limit_exactly_and_a_safe_aim_only_removes_the_old_bias():
    policy, p_k = _two_vbp_case()
    psi = psi_matrix("2vbp", policy.eta)
    r_c = capture_radius("2vbp", R_MARS, MU, 3.0)
    lam = projected_covariance("2vbp", target_covariance(policy.eta, p_k))
    mu_star = np.array([0.3, -0.2]) * math.sqrt(lam[0, 0])
    res = biased_aimpoint("2vbp", mu_star, policy.eta, psi, p_k, 1e-4, r_c)
    assert res.biased and res.outer_iterations == 1 and res.p_oi == pytest.approx(1e-4, rel=1e-9)
    far = 20.0 * mu_star / np.linalg.norm(mu_star) * math.sqrt(lam[0, 0])
    previous = np.array([40.0, -25.0])
    safe = biased_aimpoint("2vbp", far, policy.eta, psi, p_k, 1e-4, r_c, previous_bias=previous)
    assert not safe.biased and safe.p_oi < 1e-4
    assert np.allclose(safe.dv_bias, -psi @ previous)  # BIAIM (19): remove the earlier bias
