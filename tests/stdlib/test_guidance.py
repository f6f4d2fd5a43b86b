"""Linear midcourse guidance (mis.stdlib.guidance) against the linear algebra it rests on (FTA nulls the
STM-propagated arrival position, 2VBP is the pseudo-inverse), the analytic B-plane Jacobian (VARADA),
Monte Carlo samples of the same covariances (S, Hoffman-Young, W+, the SIMUL errors) and the digest's
Hoffman-Young test vectors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mis.stdlib.bplane import bplane, bplane_jacobian
from mis.stdlib.conics import Elements, keplerian_to_cartesian
from mis.stdlib.execution import (
    ExecutionErrorModel,
    expected_qcomp,
    qcomp,
    sample_execution_errors,
    sample_sources,
    sensitivity,
)
from mis.stdlib.guidance import (
    LinearPolicy,
    bplane_partials,
    dv_covariance,
    erran_guidance,
    fta_policy,
    gamma_from_eta,
    generalized_knowledge_update,
    guidance_update,
    hoffman_young,
    simul_guidance,
    soi_targets,
    statistical_dv,
    target_covariance,
    three_vbp_policy,
    two_vbp_policy,
)
from mis.stdlib.kepler import kepler_step, kepler_stm
from mis.stdlib.propagators.conic import ConicPropagator

MU = 4902.800076  # the Moon
Z = np.array([0.0, 0.0, 1.0])
DAY = 86400.0


def approach(r0: float, rp: float = 2838.0, c3: float = 0.6, i: float = math.radians(121.0)) -> np.ndarray:
    a = -MU / c3
    e = 1.0 - rp / a
    nu = -math.acos((a * (1.0 - e * e) / r0 - 1.0) / e)
    return keplerian_to_cartesian(Elements(a, e, i, 0.4, 0.7, nu), MU)


X0 = approach(200_000.0)
T_CA = bplane(X0, MU, Z).t_periapsis


def random_spd(rng: np.random.Generator, scales) -> np.ndarray:
    a = rng.normal(size=(len(scales), len(scales))) * np.asarray(scales)[:, None]
    return a @ a.T


# ---- guidance matrices -------------------------------------------------------------------------


def test_fta_gamma_nulls_the_stm_propagated_arrival_position_exactly():
    phi = kepler_stm(MU, X0[:3], X0[3:], T_CA)[2]
    policy = fta_policy(phi)
    dx = np.random.default_rng(1).normal(size=(6, 20)) * np.array([50.0] * 3 + [2e-3] * 3)[:, None]
    corrected = dx + np.vstack([np.zeros((3, 20)), policy.gamma @ dx])
    before, after = (phi @ dx)[:3], (phi @ corrected)[:3]
    assert np.abs(after).max() < 1e-12 * np.abs(before).max()
    assert np.array_equal(policy.gamma[:, 3:], -np.eye(3))  # (7.29): the velocity block is -I
    assert np.allclose(policy.eta, phi[:3])


def test_fta_gamma_corrects_the_nonlinear_arrival_to_second_order():
    phi = kepler_stm(MU, X0[:3], X0[3:], T_CA)[2]
    gamma = fta_policy(phi).gamma
    r_ca_nominal = kepler_step(MU, X0[:3], X0[3:], T_CA)[0]
    misses = []
    for scale in (1.0, 0.1):
        dx = scale * np.array([30.0, -20.0, 10.0, 1e-3, -2e-3, 1.5e-3])
        x = X0 + dx
        x[3:] += gamma @ dx
        misses.append(np.linalg.norm(kepler_step(MU, x[:3], x[3:], T_CA)[0] - r_ca_nominal))
    assert misses[1] < 0.02 * misses[0]  # quadratic: 10x smaller deviation, ~100x smaller miss


def test_two_vbp_dv_is_the_minimum_norm_null_target_solution():
    t_si = 0.8 * T_CA
    r, v, phi = kepler_stm(MU, X0[:3], X0[3:], t_si)
    policy = two_vbp_policy(bplane_partials(np.concatenate([r, v]), MU, Z, "exact"), phi)
    a, b = policy.eta[:, :3], policy.eta[:, 3:]
    rng = np.random.default_rng(2)
    dx = np.concatenate([rng.normal(size=3) * 40.0, rng.normal(size=3) * 2e-3])
    dv = policy.dv(dx)
    assert np.allclose(dv, -np.linalg.pinv(b) @ (a @ dx[:3] + b @ dx[3:]), rtol=1e-10, atol=0.0)
    after = policy.eta @ (dx + np.concatenate([np.zeros(3), dv]))
    assert np.abs(after).max() < 1e-9 * np.abs(policy.eta @ dx).max()
    null = np.cross(b[0], b[1])  # the direction that leaves the targets unchanged
    for c in (-1e-3, 1e-4, 5e-3):
        other = dv + c * null / np.linalg.norm(null)
        assert np.abs(b @ (other - dv)).max() < 1e-9 and np.linalg.norm(other) > np.linalg.norm(dv)
    assert abs(dv @ null) < 1e-12 * np.linalg.norm(dv) * np.linalg.norm(null)  # dv in the critical plane


def test_partl_and_exact_bplane_partials_agree_at_the_soi():
    x_si = approach(66_000.0)
    partl, exact = (bplane_partials(x_si, MU, Z, m) for m in ("partl", "exact"))
    # PARTL's straight-line asymptote differs from the conic's by ~ mu/(r v^2) = 12 % here (10 % found)
    assert np.abs(partl - exact).max() < 0.15 * np.abs(exact).max()
    far = approach(2_000_000.0)  # far out the asymptote is the velocity direction: PARTL becomes exact
    partl_far, exact_far = (bplane_partials(far, MU, Z, m) for m in ("partl", "exact"))
    assert np.abs(partl_far - exact_far).max() < 0.015 * np.abs(exact_far).max()


@pytest.fixture(scope="module")
def three_vbp():
    prop = ConicPropagator("Moon", MU)
    targets = soi_targets(prop, 0.0, "Moon", max_duration=10 * DAY, mu=MU, pole=Z)
    return targets, three_vbp_policy(targets, X0)


def test_varada_differencing_matches_the_analytic_bplane_jacobian(three_vbp):
    _, policy = three_vbp
    # on a conic B.T and B.R are invariants, so their partials at t_j are those of the conic B-plane
    exact = bplane_jacobian(X0, MU, Z)[1][:2]
    assert np.abs(policy.eta[:2] - exact).max() < 1e-6 * np.abs(exact).max()
    assert policy.eta[2, 3:] @ X0[3:] < 0.0  # faster along the velocity: earlier SOI entry


def test_three_vbp_gamma_nulls_bplane_and_soi_time_to_second_order(three_vbp):
    targets, policy = three_vbp
    nominal = targets(X0)
    errors = []
    for scale in (1.0, 0.1):
        dx = scale * np.array([200.0, -100.0, 150.0, 2e-3, 1e-3, -3e-3])
        x = X0 + dx
        x[3:] += policy.dv(dx)
        miss = (targets(x) - nominal) / np.array([1.0, 1.0, 1e-3])  # km, km, ms
        errors.append(np.abs(miss).max())
    uncorrected = np.abs(policy.eta @ (0.1 * np.array([200.0, -100.0, 150.0, 2e-3, 1e-3, -3e-3]))).max()
    assert errors[1] < 0.02 * errors[0] and errors[1] < 0.005 * uncorrected


def test_gamma_from_eta_rejects_a_bad_shape():
    with pytest.raises(ValueError, match="rows"):
        gamma_from_eta(np.ones((4, 6)))


# ---- statistics --------------------------------------------------------------------------------

DIGEST_HY = [  # steap-overview §13: eigenvalues, rho by (7.49), sigma^2 = tr S - rho^2
    ((1.0, 0.0, 0.0), 0.79788, 0.36338),
    ((1.0, 1.0, 0.0), 1.26696, 0.39481),
    ((1.0, 1.0, 1.0), 1.60828, 0.41343),
    ((4.0, 1.0, 0.25), 1.99925, 1.25299),
]


@pytest.mark.parametrize(("eig", "rho", "var"), DIGEST_HY)
def test_hoffman_young_reproduces_the_digest_test_vectors(eig, rho, var):
    r, s = hoffman_young(eig)
    assert r == pytest.approx(rho, abs=6e-6) and s * s == pytest.approx(var, abs=6e-6)


@pytest.mark.parametrize("eig", [(1.0, 1.0, 0.0), (1.0, 1.0, 1.0), (4.0, 1.0, 0.25), (9.0, 1.0, 1e-6),
                                 (2.0, 0.3, 0.1)])
def test_hoffman_young_matches_the_mean_norm_of_samples_of_the_same_s(eig):
    rng = np.random.default_rng(7)
    q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    s = q @ np.diag(eig) @ q.T * 1e-6  # a (km/s)^2 covariance of a few m/s
    stat = statistical_dv(s)
    samples = rng.multivariate_normal(np.zeros(3), s, size=200_000)
    mean_norm = np.linalg.norm(samples, axis=1).mean()
    assert stat.rho == pytest.approx(mean_norm, rel=0.015)  # (7.49) is good to ~1 % (§14 item 13)
    assert stat.rho**2 + stat.sigma**2 == pytest.approx(np.trace(s), rel=1e-12)  # (7.50)
    if sorted(eig)[-1] > sorted(eig)[-2]:  # (7.47): the unique largest eigenvalue's vector
        major = q[:, int(np.argmax(eig))]
        assert abs(abs(stat.direction @ major) - 1.0) < 1e-9
    assert np.allclose(stat.vector, stat.rho * stat.direction)


def test_dv_covariance_matches_the_sample_covariance_of_commanded_corrections():
    """S = Gamma (P_C - P_K) Gamma^T (7.46) for an optimal filter: dX^ and de independent, dX = dX^ - de."""
    rng = np.random.default_rng(4)
    p_k = random_spd(rng, [5.0] * 3 + [2e-4] * 3)
    p_est = random_spd(rng, [40.0] * 3 + [2e-3] * 3)  # cov of the estimate, P_C - P_K
    gamma = fta_policy(kepler_stm(MU, X0[:3], X0[3:], T_CA)[2]).gamma
    s = dv_covariance(gamma, p_est + p_k, p_k)
    dx_hat = rng.multivariate_normal(np.zeros(6), p_est, size=100_000)
    sample = np.cov((dx_hat @ gamma.T).T)
    assert np.abs(sample - s).max() < 0.02 * np.abs(s).max()


def test_simul_errors_match_the_linear_covariances():
    """eps_tot = eps_nav + eps_ex has covariance W+ = eta P_C+ eta^T with P_C+ = P_K + diag(0, Q~) (7.16),
    and the navigation-induced dV error has covariance Gamma P_K Gamma^T (7.52)-(7.53)."""
    rng = np.random.default_rng(9)
    phi = kepler_stm(MU, X0[:3], X0[3:], T_CA)[2]
    policy = fta_policy(phi)
    p_k = random_spd(rng, [5.0] * 3 + [2e-4] * 3)
    p_est = random_spd(rng, [40.0] * 3 + [2e-3] * 3)
    model = ExecutionErrorModel(0.02, 1e-4, math.radians(1.0), math.radians(1.0))
    dv_nominal = np.array([0.004, 0.002, -0.003])
    q = qcomp(dv_nominal, model)
    n = 40_000
    dx_hat = rng.multivariate_normal(np.zeros(6), p_est, size=n)
    de = rng.multivariate_normal(np.zeros(6), p_k, size=n)
    ddv = sample_execution_errors(dv_nominal, model, rng, n=n)
    out = [simul_guidance(policy, xh - e, xh, d) for xh, e, d in zip(dx_hat, de, ddv, strict=True)]
    eps = np.array([o.eps_tot for o in out])
    assert np.allclose(eps, [o.eps_nav + o.eps_ex for o in out], rtol=0.0, atol=1e-9)
    _, p_c_plus = guidance_update(p_k, q)
    w_plus = target_covariance(policy.eta, p_c_plus)
    assert np.abs(np.cov(eps.T) - w_plus).max() < 0.03 * np.abs(w_plus).max()
    nav = np.array([o.dv_nav_error for o in out])
    expected = policy.gamma @ p_k @ policy.gamma.T
    assert np.abs(np.cov(nav.T) - expected).max() < 0.03 * np.abs(expected).max()
    first = out[0]
    assert np.allclose(first.dv_actual, first.dv_commanded + first.ddv)


def test_guidance_update_adds_q_to_the_velocity_block_and_sets_pc_to_pk():
    rng = np.random.default_rng(3)
    p_k = random_spd(rng, [1.0] * 8)  # augmented with two consider parameters
    q = random_spd(rng, [1e-3] * 3)
    p_k_plus, p_c_plus = guidance_update(p_k, q)
    diff = p_k_plus - p_k
    assert np.allclose(diff[3:6, 3:6], q) and np.count_nonzero(np.abs(diff) > 0.0) == 9
    assert np.array_equal(p_c_plus, p_k_plus)


def test_erran_event_sizes_q_from_the_statistical_plus_the_update_dv():
    rng = np.random.default_rng(6)
    policy = fta_policy(kepler_stm(MU, X0[:3], X0[3:], T_CA)[2])
    p_k = random_spd(rng, [5.0] * 3 + [2e-4] * 3)
    p_c = p_k + random_spd(rng, [40.0] * 3 + [2e-3] * 3)
    model = ExecutionErrorModel(0.01, 1e-4, 0.01, 0.01)
    dv_up = np.array([0.003, 0.0, 0.001])
    ev = erran_guidance(policy, p_k, p_c, model, dv_up)
    assert np.allclose(ev.q_tilde, expected_qcomp(dv_up, ev.s, model))
    assert np.allclose(ev.w_minus, policy.eta @ p_c @ policy.eta.T)
    assert np.allclose(ev.w_plus, policy.eta @ ev.p_c @ policy.eta.T)
    assert np.trace(ev.w_plus) < np.trace(ev.w_minus)  # the correction shrinks the target dispersion
    at_injection = erran_guidance(policy, p_k, p_c, None)
    assert not np.any(at_injection.q_tilde) and np.array_equal(at_injection.p_c, p_k)


def test_erran_q_tilde_is_the_second_moment_of_the_sampled_corrections_execution_errors():
    """Q~ against simulated samples: commanded corrections Gamma dX^ with dX^ ~ N(0, P_C - P_K) (7.44)-(7.46),
    each executed with errors drawn from the model (7.21); the sample second moment of the errors is Q~.
    QCOMP at STEAP's single vector E[dV] (rho alpha) sizes the proportional and pointing errors by
    (E|dV|)^2 and understates them (here by about 24 % in trace)."""
    rng = np.random.default_rng(8)
    policy = fta_policy(kepler_stm(MU, X0[:3], X0[3:], T_CA)[2])
    p_k = random_spd(rng, [5.0] * 3 + [2e-4] * 3)
    p_c = p_k + random_spd(rng, [40.0] * 3 + [2e-3] * 3)
    model = ExecutionErrorModel(0.01, 3e-5, math.radians(0.5), math.radians(0.5),
                                ("normal", "uniform", "normal", "normal"))
    ev = erran_guidance(policy, p_k, p_c, model)
    n = 20_000
    dx_hat = rng.multivariate_normal(np.zeros(6), p_c - p_k, n)
    g = np.array([sensitivity(d, model.pole) for d in dx_hat @ policy.gamma.T])
    err = np.einsum("nij,nj->ni", g, sample_sources(model, rng, n))
    sampled = err.T @ err / n
    assert abs(np.trace(sampled) / np.trace(ev.q_tilde) - 1.0) < 0.03
    assert np.max(np.abs(sampled - ev.q_tilde)) < 0.05 * np.max(np.diag(ev.q_tilde))
    steap = qcomp(ev.statistical.vector, model)
    assert np.trace(sampled) / np.trace(steap) > 1.15


def test_generalized_update_reduces_to_7_13_for_unbiased_errors_and_shifts_the_mean():
    rng = np.random.default_rng(12)
    p_k = random_spd(rng, [1.0] * 6)
    q = random_spd(rng, [1e-3] * 3)
    p, m = generalized_knowledge_update(p_k, np.zeros(6), np.zeros(3), q)
    assert np.allclose(p, guidance_update(p_k, q)[0]) and not np.any(m)
    mean_err, mean_ddv = rng.normal(size=6), rng.normal(size=3) * 1e-3
    p, m = generalized_knowledge_update(p_k, mean_err, mean_ddv, q + np.outer(mean_ddv, mean_ddv))
    # E[(x~ - A d)(x~ - A d)^T] with independent d: P' + A E[dd^T] A^T - A E[d] m^T - m E[d]^T A^T
    a_d = np.concatenate([np.zeros(3), mean_ddv])
    assert np.allclose(m, mean_err - a_d)
    expected = p_k.copy()
    expected[3:, 3:] += q + np.outer(mean_ddv, mean_ddv)
    expected -= np.outer(a_d, mean_err) + np.outer(mean_err, a_d)
    assert np.allclose(p, expected)


def test_linear_policy_dv_uses_the_state_block_of_an_augmented_estimate():
    policy = LinearPolicy("fta", np.eye(3, 6), gamma_from_eta(np.hstack([np.eye(3), 2.0 * np.eye(3)])))
    dx = np.arange(8.0)
    assert np.allclose(policy.dv(dx), policy.gamma @ dx[:6])
