"""Augmented-state covariance machinery (mis.stdlib.estimation) against independent truths: STEAP's
partitioned equations written out block by block, the information-form update, brute-force Monte Carlo
filters, the batch weighted-least-squares consider covariance, the sample covariance of perturbed Kepler
coasts, exact rational arithmetic, and an extended Kalman filter fed perfect tracking data."""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction

import numpy as np
import pytest
from scipy.stats import chi2

from mis.stdlib.bodies import BODIES
from mis.stdlib.estimation import (
    CovarianceError,
    Layout,
    SingularInnovationError,
    SqrtCovariance,
    check_covariance,
    dynamic_noise,
    joseph_update,
    kalman_gain,
    predict,
    predict_mean,
    second_moment,
    symmetrize,
    update_mean,
    wls_consider_gain,
)
from mis.stdlib.kepler import kepler_step, kepler_stm
from mis.stdlib.measurements import GeodeticStation, station_range, station_range_rate, visibility

MU = BODIES["Earth"].gm
LAYOUT = Layout(solve_for=("gm", "bias"), dynamic_consider=("u1", "u2"), measurement_consider=("v1",))
GEN_LAYOUT = Layout(solve_for=("gm",), dynamic_consider=("u1",), measurement_consider=("v1",), ignore=("w1",))


# The means and covariances of the generalized covariance analysis (ch. 8) from its moments, as the
# tests build them.
def initial_error_mean(layout: Layout, x: Sequence[float] | None = None, s: Sequence[float] | None = None,
                       u: Sequence[float] | None = None, v: Sequence[float] | None = None,
                       w: Sequence[float] | None = None) -> np.ndarray:
    """E[e_0] = -[x'_0, x'_s0, u'_0, v'_0, w'_0] means (8.22), (8.27)-(8.28): the estimates start at zero."""
    out = np.zeros(layout.n)
    for block, mean in ((layout.x, x), (layout.s, s), (layout.u, u), (layout.v, v), (layout.w, w)):
        if mean is not None:
            out[block] = -np.asarray(mean, dtype=float)
    return out


def covariance_from_moment(moment: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """cov(e) = E[e e^T] - E[e] E[e]^T (8.32)."""
    mean = np.asarray(mean, dtype=float)
    return symmetrize(np.asarray(moment, dtype=float) - np.outer(mean, mean))


def spd(rng: np.random.Generator, n: int, scale: np.ndarray | None = None) -> np.ndarray:
    a = rng.normal(size=(n, n))
    p = a @ a.T / n + 0.2 * np.eye(n)
    if scale is not None:
        p = p * np.outer(scale, scale)
    return p


def random_parts(rng, layout: Layout) -> tuple[np.ndarray, ...]:
    """Phi (near the identity, as a short coast), Theta_s, Theta_u, Theta_w (None if no w)."""
    n_s, n_u, n_w = (b.stop - b.start for b in (layout.s, layout.u, layout.w))
    return (np.eye(6) + 0.1 * rng.normal(size=(6, 6)), rng.normal(size=(6, n_s)), rng.normal(size=(6, n_u)),
            rng.normal(size=(6, n_w)) if n_w else None)


def random_system(rng, layout: Layout, m: int = 2):
    """A random (Phi_A, Q_A, H_A, R) on `layout`."""
    phi_a = layout.transition(*random_parts(rng, layout))
    q_a = layout.noise(0.01 * spd(rng, 6))
    h_a = rng.normal(size=(m, layout.n))
    return phi_a, q_a, h_a, 0.1 * spd(rng, m)


def blocks(p: np.ndarray, layout: Layout) -> dict[str, np.ndarray]:
    lx, ls, lu, lv, lw = layout.x, layout.s, layout.u, layout.v, layout.w
    return {"P": p[lx, lx], "Cxs": p[lx, ls], "Cxu": p[lx, lu], "Cxv": p[lx, lv], "Cxw": p[lx, lw],
            "Ps": p[ls, ls], "Csu": p[ls, lu], "Csv": p[ls, lv], "Csw": p[ls, lw],
            "U": p[lu, lu], "V": p[lv, lv], "W": p[lw, lw],
            "Cuv": p[lu, lv], "Cuw": p[lu, lw], "Cvw": p[lv, lw]}


# ---- STEAP's partitioned equations, written out -----------------------------------------------------


def test_time_update_reproduces_the_partitioned_equations_5_6_to_5_12_and_8_35_to_8_43():
    rng = np.random.default_rng(1)
    for layout in (LAYOUT, GEN_LAYOUT):
        p = spd(rng, layout.n)
        phi, ts, tu, tw = random_parts(rng, layout)
        tw = np.zeros((6, 0)) if tw is None else tw
        q = 0.01 * spd(rng, 6)
        phi_a, q_a = layout.transition(phi, ts, tu, tw), layout.noise(q)
        b = blocks(p, layout)
        # (5.7)/(8.36), (5.9)/(8.37), (5.11)/(8.38), (8.39); then (5.6)/(8.35)
        cxs = phi @ b["Cxs"] + ts @ b["Ps"] + tu @ b["Csu"].T + tw @ b["Csw"].T
        cxu = phi @ b["Cxu"] + ts @ b["Csu"] + tu @ b["U"] + tw @ b["Cuw"].T
        cxv = phi @ b["Cxv"] + ts @ b["Csv"] + tu @ b["Cuv"] + tw @ b["Cvw"].T
        cxw = phi @ b["Cxw"] + ts @ b["Csw"] + tu @ b["Cuw"] + tw @ b["W"]
        pxx = ((phi @ b["P"] + ts @ b["Cxs"].T + tu @ b["Cxu"].T + tw @ b["Cxw"].T) @ phi.T
               + cxs @ ts.T + cxu @ tu.T + cxw @ tw.T + q)
        out = blocks(predict(p, phi_a, q_a), layout)
        for name, expected in {"P": pxx, "Cxs": cxs, "Cxu": cxu, "Cxv": cxv, "Cxw": cxw}.items():
            np.testing.assert_allclose(out[name], expected, rtol=1e-12, atol=1e-12, err_msg=name)
        for name in ("Ps", "Csu", "Csv", "Csw", "U", "V", "W"):  # (5.8), (5.10), (5.12), (8.40)-(8.43)
            np.testing.assert_allclose(out[name], b[name], rtol=1e-12, atol=1e-14, err_msg=name)


def test_update_with_an_arbitrary_gain_reproduces_8_45_to_8_61():
    rng = np.random.default_rng(2)
    layout = GEN_LAYOUT
    p = spd(rng, layout.n)
    _, _, h_a, r = random_system(rng, layout)
    k_a = np.zeros((layout.n, 2))
    k_a[layout.estimated] = rng.normal(size=(layout.estimated.stop, 2))  # any gain, e.g. the assumed filter's
    b = blocks(p, layout)
    hh, mm, gg, ll, nn = (h_a[:, sl] for sl in (layout.x, layout.s, layout.u, layout.v, layout.w))
    k, s = k_a[layout.x], k_a[layout.s]
    a = b["P"] @ hh.T + b["Cxs"] @ mm.T + b["Cxu"] @ gg.T + b["Cxv"] @ ll.T + b["Cxw"] @ nn.T  # (8.46)
    bb = b["Ps"] @ mm.T + b["Cxs"].T @ hh.T + b["Csu"] @ gg.T + b["Csv"] @ ll.T + b["Csw"] @ nn.T  # (8.47)
    d = b["Cxu"].T @ hh.T + b["Csu"].T @ mm.T + b["U"] @ gg.T + b["Cuw"] @ nn.T + b["Cuv"] @ ll.T  # (8.48)
    e = b["Cxv"].T @ hh.T + b["Csv"].T @ mm.T + b["Cvw"] @ nn.T + b["V"] @ ll.T + b["Cuv"].T @ gg.T  # (8.49)
    f = (b["W"] @ nn.T + b["Cxw"].T @ hh.T + b["Csw"].T @ mm.T + b["Cvw"].T @ ll.T
         + b["Cuw"].T @ gg.T)  # (8.50)
    j = hh @ a + mm @ bb + gg @ d + ll @ e + nn @ f + r  # (8.45)
    expected = {
        "P": b["P"] - k @ a.T - a @ k.T + k @ j @ k.T,  # (8.53)
        "Cxs": b["Cxs"] - k @ bb.T - a @ s.T + k @ j @ s.T,  # (8.54)
        "Cxu": b["Cxu"] - k @ d.T, "Cxv": b["Cxv"] - k @ e.T, "Cxw": b["Cxw"] - k @ f.T,  # (8.55)-(8.57)
        "Ps": b["Ps"] - s @ bb.T - bb @ s.T + s @ j @ s.T,  # (8.58)
        "Csu": b["Csu"] - s @ d.T, "Csv": b["Csv"] - s @ e.T, "Csw": b["Csw"] - s @ f.T,  # (8.59)-(8.61)
    }
    for rep in (p, SqrtCovariance.from_matrix(p)):
        out = joseph_update(rep, h_a, r, k_a)
        out = blocks(out.matrix if isinstance(out, SqrtCovariance) else out, layout)
        for name, value in expected.items():
            np.testing.assert_allclose(out[name], value, rtol=1e-10, atol=1e-11, err_msg=name)


def steap_schmidt_step(b: dict, phi_a, q_a, h_a, r, layout: Layout) -> dict:
    """ERRAN by the book: prediction (5.6)-(5.12), then filtering (5.13)-(5.22) (no ignore parameters)."""
    phi, ts, tu = (phi_a[:6, sl] for sl in (layout.x, layout.s, layout.u))
    cxs = phi @ b["Cxs"] + ts @ b["Ps"] + tu @ b["Csu"].T
    cxu = phi @ b["Cxu"] + ts @ b["Csu"] + tu @ b["U"]
    cxv = phi @ b["Cxv"] + ts @ b["Csv"]
    pxx = (phi @ b["P"] + ts @ b["Cxs"].T + tu @ b["Cxu"].T) @ phi.T + cxs @ ts.T + cxu @ tu.T + q_a[:6, :6]
    b = {**b, "P": pxx, "Cxs": cxs, "Cxu": cxu, "Cxv": cxv}
    hh, mm, gg, ll = (h_a[:, sl] for sl in (layout.x, layout.s, layout.u, layout.v))
    a = b["P"] @ hh.T + b["Cxs"] @ mm.T + b["Cxu"] @ gg.T + b["Cxv"] @ ll.T
    bb = b["Ps"] @ mm.T + b["Cxs"].T @ hh.T + b["Csu"] @ gg.T + b["Csv"] @ ll.T
    d = b["Cxu"].T @ hh.T + b["Csu"].T @ mm.T + b["U"] @ gg.T
    e = b["Cxv"].T @ hh.T + b["Csv"].T @ mm.T + b["V"] @ ll.T
    j = hh @ a + mm @ bb + gg @ d + ll @ e + r
    k, s = a @ np.linalg.inv(j), bb @ np.linalg.inv(j)  # (5.14), (5.15)
    return {**b, "P": b["P"] - k @ a.T, "Cxs": b["Cxs"] - k @ bb.T, "Ps": b["Ps"] - s @ bb.T,
            "Cxu": b["Cxu"] - k @ d.T, "Csu": b["Csu"] - s @ d.T,
            "Cxv": b["Cxv"] - k @ e.T, "Csv": b["Csv"] - s @ e.T}


def schmidt_sequence(rng, steps: int = 6):
    p0 = spd(rng, LAYOUT.n)
    p0[LAYOUT.u, LAYOUT.v] = p0[LAYOUT.v, LAYOUT.u] = 0.0  # C_uv = 0 (5.5)
    return p0, [random_system(rng, LAYOUT) for _ in range(steps)]


def test_schmidt_covariance_is_the_joseph_form_with_the_schmidt_gain_on_the_full_augmented_covariance():
    p0, systems = schmidt_sequence(np.random.default_rng(3))
    b = blocks(p0, LAYOUT)
    p, sq = p0, SqrtCovariance.from_matrix(p0)
    for phi_a, q_a, h_a, r in systems:
        b = steap_schmidt_step(b, phi_a, q_a, h_a, r, LAYOUT)
        p = predict(p, phi_a, q_a)
        p = joseph_update(p, h_a, r, kalman_gain(p, h_a, r, LAYOUT))
        sq = predict(sq, phi_a, q_a)
        sq = joseph_update(sq, h_a, r, kalman_gain(sq, h_a, r, LAYOUT))
    for rep in (p, sq.matrix):
        out = blocks(rep, LAYOUT)
        for name in ("P", "Cxs", "Ps", "Cxu", "Csu", "Cxv", "Csv", "U", "V"):
            np.testing.assert_allclose(out[name], b[name], rtol=1e-9, atol=1e-10, err_msg=name)


def test_schmidt_covariance_matches_a_monte_carlo_of_the_schmidt_filter():
    """Brute force: sample truth states and parameters, run the filter's own recursion on simulated data
    (estimates of u, v stay 0), and take the sample covariance of [x_hat - x, s_hat - s, -u, -v]."""
    rng = np.random.default_rng(4)
    p0, systems = schmidt_sequence(rng, steps=4)
    n_samples = 20000
    truth = np.linalg.cholesky(p0) @ rng.normal(size=(LAYOUT.n, n_samples))  # x_A - x_hat_A at t0
    est = np.zeros((LAYOUT.estimated.stop, n_samples))  # x_hat, s_hat (deviations from the nominal)
    truth = -truth  # truth = -error, since the estimates start at 0
    p = p0
    ne = LAYOUT.estimated.stop
    for phi_a, q_a, h_a, r in systems:
        truth = phi_a @ truth
        truth[:6] += np.linalg.cholesky(q_a[:6, :6]) @ rng.normal(size=(6, n_samples))
        est = phi_a[:ne, :ne] @ est  # the filter propagates x_hat, s_hat only (8.12)-(8.13)
        y = h_a @ truth + np.linalg.cholesky(r) @ rng.normal(size=(2, n_samples))
        p = predict(p, phi_a, q_a)
        k_a = kalman_gain(p, h_a, r, LAYOUT)
        est = est + k_a[:ne] @ (y - h_a[:, :ne] @ est)
        p = joseph_update(p, h_a, r, k_a)
    err = np.vstack((est - truth[:ne], -truth[ne:]))
    sample = err @ err.T / n_samples
    bound = 5.0 * np.sqrt((p**2 + np.outer(np.diag(p), np.diag(p))) / n_samples)  # Wishart element sd
    assert np.all(np.abs(sample - p) <= bound), np.max(np.abs(sample - p) / bound)


def test_optimal_full_filter_marginal_is_a_lower_bound_of_the_schmidt_covariance():
    p0, systems = schmidt_sequence(np.random.default_rng(5))
    full = Layout(solve_for=LAYOUT.solve_for + LAYOUT.dynamic_consider + LAYOUT.measurement_consider)
    p_s, p_o, est = p0, p0, LAYOUT.estimated
    for step, (phi_a, q_a, h_a, r) in enumerate(systems):
        p_s = predict(p_s, phi_a, q_a)
        p_s = joseph_update(p_s, h_a, r, kalman_gain(p_s, h_a, r, LAYOUT))
        p_o = predict(p_o, phi_a, q_a)
        p_o = joseph_update(p_o, h_a, r, kalman_gain(p_o, h_a, r, full))
        gap = np.linalg.eigvalsh(p_s[est, est] - p_o[est, est])
        scale = np.max(np.diag(p_s))
        assert gap[0] >= -1e-12 * scale  # Schmidt >= optimal marginal (Loewner order) at every step
        if step == 0:  # one update from the same prior: the Schmidt gain is the optimal gain's [x, s] rows
            assert np.max(np.abs(gap)) <= 1e-12 * scale
    assert gap[-1] > 1e-2 * scale  # later, not estimating u and v costs accuracy


# ---- Kalman vs the information form; GAIN2 vs batch WLS ---------------------------------------------


@pytest.mark.parametrize("factored", [False, True], ids=["matrix", "sqrt"])
def test_kalman_update_equals_the_information_form(factored):
    rng = np.random.default_rng(6)
    layout = Layout(solve_for=("a", "b"))
    p = spd(rng, layout.n, scale=np.array([100.0] * 3 + [0.1] * 3 + [1.0, 5.0]))
    h_a, r = rng.normal(size=(3, layout.n)), spd(rng, 3)
    rep = SqrtCovariance.from_matrix(p) if factored else p
    out = joseph_update(rep, h_a, r, kalman_gain(rep, h_a, r, layout))
    out = out.matrix if factored else out
    info = np.linalg.inv(np.linalg.inv(p) + h_a.T @ np.linalg.solve(r, h_a))
    np.testing.assert_allclose(out, info, rtol=1e-9, atol=1e-9 * np.max(np.abs(info)))


def test_gain2_consider_covariance_equals_the_batch_wls_consider_covariance():
    """GAIN2 gains + Joseph consider covariance over a coast with a solve-for parameter s (Theta_s, M) and
    a dynamic-consider parameter u (Theta_u, G), against batch WLS of z = [x0, s] that ignores u:
    cov = T P_wls T^T + T_u U T_u^T (Bierman's consider covariance), T mapping z to [x_N, s]."""
    rng = np.random.default_rng(7)
    layout = Layout(solve_for=("s",), dynamic_consider=("u",))
    step = np.eye(6) + 0.05 * rng.normal(size=(6, 6))
    theta_s, theta_u = rng.normal(size=(6, 1)), rng.normal(size=(6, 1))
    p0, u0 = spd(rng, 7), np.array([[2.0]])
    p = np.zeros((8, 8))
    p[:7, :7], p[7:, 7:] = p0, u0
    p_gain = p0.copy()
    tz, psi_u = np.eye(7), np.zeros((6, 1))  # T = d[x_k, s]/d[x0, s];  d x_k / d u
    info, cross = np.linalg.inv(p0), np.zeros((7, 1))
    for _ in range(8):
        phi_a = layout.transition(step, theta_s, theta_u)
        est = layout.estimated
        p, p_gain = predict(p, phi_a), predict(p_gain, phi_a[est, est])  # GAIN2 (1)-(3)
        tz, psi_u = phi_a[est, est] @ tz, step @ psi_u + theta_u
        h_a, r = rng.normal(size=(1, 8)), np.array([[0.3]])
        k_a, p_gain = wls_consider_gain(p_gain, h_a, r, layout)
        p = joseph_update(p, h_a, r, k_a)
        a_row = h_a[:, est] @ tz  # y_k = a_row z + c_row u + noise
        c_row = h_a[:, :6] @ psi_u + h_a[:, 7:]
        info += a_row.T @ a_row / r[0, 0]
        cross += a_row.T @ c_row / r[0, 0]
    p_wls = np.linalg.inv(info)
    t_u = tz @ p_wls @ cross - np.vstack((psi_u, [[0.0]]))  # d ([x_N, s]_hat - [x_N, s]) / d u
    np.testing.assert_allclose(p_gain, tz @ p_wls @ tz.T, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(p[:7, :7], tz @ p_wls @ tz.T + t_u @ u0 @ t_u.T, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(p[:7, 7:], -t_u @ u0, rtol=1e-8, atol=1e-10)  # the error of u is -u (8.9)
    assert np.max(np.diag(t_u @ u0 @ t_u.T) / np.diag(p[:7, :7])) > 0.1  # the consider term matters here


# ---- generalized covariance (ch. 8) ------------------------------------------------------------------


def generalized_run(assumed, actual, mean0, systems, actual_r_scale=1.0, actual_q_scale=1.0):
    layout = GEN_LAYOUT
    p, m2, mean = assumed, second_moment(actual, mean0), mean0
    for phi_a, q_a, h_a, r in systems:
        p = predict(p, phi_a, q_a)
        m2, mean = predict(m2, phi_a, actual_q_scale * q_a), predict_mean(mean, phi_a)
        k_a = kalman_gain(p, h_a, r, layout)
        p = joseph_update(p, h_a, r, k_a)
        m2, mean = joseph_update(m2, h_a, actual_r_scale * r, k_a), update_mean(mean, h_a, k_a)
    return p, m2, mean


def test_generalized_covariance_with_actual_equal_to_assumed_reduces_to_the_ordinary_one():
    rng = np.random.default_rng(8)
    p0 = spd(rng, GEN_LAYOUT.n)
    systems = [random_system(rng, GEN_LAYOUT) for _ in range(5)]
    p, m2, mean = generalized_run(p0, p0, np.zeros(GEN_LAYOUT.n), systems)
    np.testing.assert_allclose(m2, p, rtol=1e-12, atol=1e-12)
    assert np.all(mean == 0.0)
    # with non-zero means, second moment - mean mean^T is still the ordinary covariance (8.32)
    mean0 = initial_error_mean(GEN_LAYOUT, x=rng.normal(size=6), s=[0.3], u=[-0.2], v=[0.1], w=[0.5])
    p, m2, mean = generalized_run(p0, p0, mean0, systems)
    np.testing.assert_allclose(covariance_from_moment(m2, mean), p, rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(mean)) > 1e-3


def test_generalized_moments_and_means_match_a_monte_carlo_of_the_actual_world():
    """Actual world != assumed: other priors, means, 4x the noise variance, and an ignore parameter w (in
    Theta_w and N) that the filter does not know. Brute force: simulate truth and the filter's estimates."""
    rng = np.random.default_rng(9)
    layout = GEN_LAYOUT
    ne = layout.estimated.stop
    systems = [random_system(rng, layout) for _ in range(4)]
    assumed = spd(rng, layout.n)
    assumed[layout.w] = assumed[:, layout.w] = 0.0  # the filter knows nothing of w
    actual = spd(rng, layout.n)
    actual_mean = np.concatenate((rng.normal(size=6), [0.5, -0.4, 0.3, 1.0]))  # means of x', s', u', v', w'
    mean0 = initial_error_mean(layout, x=actual_mean[:6], s=actual_mean[6:7], u=actual_mean[7:8],
                               v=actual_mean[8:9], w=actual_mean[9:])
    _, m2, mean = generalized_run(assumed, actual, mean0, systems, actual_r_scale=4.0, actual_q_scale=2.0)
    n_samples = 40000
    truth = actual_mean[:, None] + np.linalg.cholesky(actual) @ rng.normal(size=(layout.n, n_samples))
    est = np.zeros((ne, n_samples))
    p = assumed
    for phi_a, q_a, h_a, r in systems:
        truth = phi_a @ truth
        truth[:6] += np.linalg.cholesky(2.0 * q_a[:6, :6]) @ rng.normal(size=(6, n_samples))
        est = phi_a[:ne, :ne] @ est
        y = h_a @ truth + np.linalg.cholesky(4.0 * r) @ rng.normal(size=(2, n_samples))
        p = predict(p, phi_a, q_a)
        k_a = kalman_gain(p, h_a, r, layout)
        est = est + k_a[:ne] @ (y - h_a[:, :ne] @ est)
        p = joseph_update(p, h_a, r, k_a)
    err = np.vstack((est - truth[:ne], -truth[ne:]))
    sample_mean = err.mean(axis=1)
    cov = covariance_from_moment(m2, mean)
    assert np.all(np.abs(sample_mean - mean) <= 5.0 * np.sqrt(np.diag(cov) / n_samples))
    products = err[:, None, :] * err[None, :, :]
    sd = products.std(axis=2) / math.sqrt(n_samples)
    gap = np.abs(products.mean(axis=2) - m2)
    assert np.all(gap <= 5.0 * sd), np.max(gap / sd)
    # and the filter's own (assumed) covariance is wrong here: the test can tell the worlds apart
    scale = np.sqrt(np.outer(np.diag(cov), np.diag(cov)))[:ne, :ne]
    assert np.max(np.abs(p[:ne, :ne] - cov[:ne, :ne]) / scale) > 0.5


# ---- linear covariance of a coast vs Monte Carlo ----------------------------------------------------


def test_linear_covariance_of_a_coast_matches_the_sample_covariance_of_perturbed_kepler_states():
    rng = np.random.default_rng(10)
    r0, v0, dt = np.array([7000.0, -1200.0, 300.0]), np.array([1.0, 10.4, 1.5]), 6.0 * 3600.0
    p0 = spd(rng, 6, scale=np.array([1.0] * 3 + [1e-3] * 3))  # ~1 km, ~1 m/s, correlated
    _, _, phi = kepler_stm(MU, r0, v0, dt)
    p_lin = predict(p0, phi)
    r1, v1 = kepler_step(MU, r0, v0, dt)
    nominal = np.concatenate((r1, v1))
    n_samples = 4000
    dx0 = np.linalg.cholesky(p0) @ rng.normal(size=(6, n_samples))
    dx1 = np.empty_like(dx0)
    for k in range(n_samples):
        r, v = kepler_step(MU, r0 + dx0[:3, k], v0 + dx0[3:, k], dt)
        dx1[:, k] = np.concatenate((r, v)) - nominal
    sample = dx1 @ dx1.T / n_samples  # about the nominal: the linear theory's mean is zero
    # per element: the sample second moment of a Gaussian has sd sqrt((P_ij^2 + P_ii P_jj) / N) (Wishart)
    sd = np.sqrt((p_lin**2 + np.outer(np.diag(p_lin), np.diag(p_lin))) / n_samples)
    assert np.all(np.abs(sample - p_lin) <= 4.5 * sd), np.max(np.abs(sample - p_lin) / sd)
    # jointly: N (tr W - ln det W - 6) ~ chi2(21) for the whitened W = L^-1 S L^-T (likelihood ratio)

    def statistic(p):
        ell = np.linalg.cholesky(p)
        w = np.linalg.solve(ell, np.linalg.solve(ell, sample).T)
        return n_samples * (np.trace(w) - np.linalg.slogdet(w)[1] - 6.0)

    assert statistic(p_lin) < chi2.ppf(0.999, 21)
    _, _, phi_wrong = kepler_stm(MU, r0, v0, 0.99 * dt)  # the same test rejects a 1% error in the coast time
    assert statistic(predict(p0, phi_wrong)) > 10.0 * chi2.ppf(0.999, 21)


# ---- a filter on perfect tracking data; ill-conditioning; bad input ------------------------------


STATIONS = (
    GeodeticStation(math.radians(35.4267), math.radians(-116.8900), 1.00),  # Goldstone
    GeodeticStation(math.radians(40.4314), math.radians(-4.2481), 0.83),  # Madrid
    GeodeticStation(math.radians(-35.4014), math.radians(148.9817), 0.69),  # Canberra
)
X0 = np.array([7000.0, -1200.0, 300.0, 1.0, 10.4, 1.5])  # a highly eccentric Earth orbit, apogee ~130,000 km
ET0 = 8.0e8


def track(p0, dx0, sigma_range, sigma_rate, steps=288, dt=600.0):
    """EKF on two-body truth: every 10 min, range and range-rate from each station above 10 deg."""
    truth, est, p, errors, factors = X0.copy(), X0 + dx0, p0, [], []
    layout, t = Layout(), ET0
    r = np.diag([sigma_range**2, sigma_rate**2])
    for _ in range(steps):
        rr, vv, phi = kepler_stm(MU, est[:3], est[3:], dt)
        est, p, t = np.concatenate((rr, vv)), predict(p, phi), t + dt
        truth = np.concatenate(kepler_step(MU, truth[:3], truth[3:], dt))
        for station in STATIONS:
            if not visibility(truth, station, t, math.radians(10.0)).visible:
                continue
            model = [station_range(est, station, t), station_range_rate(est, station, t)]
            data = np.array([m.value for m in (station_range(truth, station, t),
                                               station_range_rate(truth, station, t))])
            h = np.vstack([m.h for m in model])
            k = kalman_gain(p, h, r, layout)
            est = est + k @ (data - np.array([m.value for m in model]))
            p = joseph_update(p, h, r, k)
            factors.append(p)
        errors.append(est - truth)
    return np.array(errors), p, factors


def test_filter_fed_perfect_range_and_range_rate_converges_to_the_truth():
    dx0 = np.array([1.0, -0.5, 0.3, 1e-3, -5e-4, 3e-4])  # km, km/s
    p0 = SqrtCovariance.from_matrix(np.diag([10.0**2] * 3 + [0.01**2] * 3))
    errors, p, factors = track(p0, dx0, 1e-3, 1e-6)  # 1 m, 1 mm/s
    assert len(factors) > 100
    final = errors[-1]
    assert np.linalg.norm(final[:3]) < 1e-3 * np.linalg.norm(dx0[:3])  # from 1.2 km to < 1.2 m
    assert np.linalg.norm(final[3:]) < 1e-4 * np.linalg.norm(dx0[3:])
    assert np.all(np.abs(final) < 3.0 * np.sqrt(p.variances))  # and consistent with the filter's covariance


def test_covariance_stays_positive_definite_with_1e6_m_range_noise_and_a_1000_km_prior():
    p0 = np.diag([1000.0**2] * 3 + [1.0**2] * 3)
    _, _, factors = track(SqrtCovariance.from_matrix(p0), np.zeros(6), 1e-9, 1e-12)  # 1e-6 m, 1e-9 m/s
    for p in factors:
        assert np.all(np.isfinite(p.s)) and np.all(np.diag(p.s) > 0.0)  # P = S S^T positive definite
        assert np.array_equal(p.matrix, p.matrix.T)
    # the plain matrix form cannot hold a 1e24 spread of variances: whatever its roundoff does on a
    # given CPU (a negative variance, a lost definiteness), it is reported, never turned into NaN
    try:
        _, _, plain = track(p0, np.zeros(6), 1e-9, 1e-12)
    except CovarianceError as e:
        assert "variance" in str(e) or "positive semi-definite" in str(e)
    else:
        assert all(np.all(np.isfinite(np.asarray(getattr(p, "matrix", p)))) for p in plain)


def _exact(a) -> list[list[Fraction]]:
    return [[Fraction(float(x)) for x in row] for row in np.atleast_2d(a)]


def _mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))] for i in range(len(a))]


def _inverse(a):
    n = len(a)
    m = [list(row) + [Fraction(int(i == j)) for j in range(n)] for i, row in enumerate(a)]
    for c in range(n):
        pivot = next(i for i in range(c, n) if m[i][c] != 0)
        m[c], m[pivot] = m[pivot], m[c]
        m[c] = [x / m[c][c] for x in m[c]]
        for i in range(n):
            if i != c and m[i][c] != 0:
                m[i] = [x - m[i][c] * y for x, y in zip(m[i], m[c], strict=True)]
    return [row[n:] for row in m]


def test_factored_update_matches_exact_rational_arithmetic_where_variances_span_1e24():
    rng = np.random.default_rng(11)
    p0 = np.diag([1e6] * 3 + [1e-2] * 3)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    h = np.zeros((2, 6))
    h[0, :3], h[1, 3:], h[1, :3] = u, u, 1e-5 * rng.normal(size=3)  # a range and a range-rate row
    r = np.diag([1e-18, 1e-24])
    pe, he = _exact(p0), _exact(h)
    pht = _mul(pe, [list(c) for c in zip(*he, strict=True)])
    j = [[x + y for x, y in zip(a, b, strict=True)] for a, b in zip(_mul(he, pht), _exact(r), strict=True)]
    hph_exact = _mul(he, pht)
    correction = _mul(_mul(hph_exact, _inverse(j)), hph_exact)
    exact = [float(hph_exact[i][i] - correction[i][i]) for i in range(2)]  # H P+ H^T, diagonal
    # Forward-error bounds from the conditioning, true on any IEEE-754 machine (no CPU's rounding):
    # the factored form works on S (cond S = sqrt(cond P) = 1e4), so the variance h S S^T h^T of a row
    # is off by at most ~2 n eps | |h| |S| | / sqrt(h P+ h^T) relative; the matrix form works on P
    # itself, whose rounding is n eps |h|^2 |P| absolute, 1e9 times the range variance of 1e-18.
    n, eps = 6, np.finfo(float).eps
    sq = SqrtCovariance.from_matrix(p0)
    rtol = [2 * n * eps * np.linalg.norm(np.abs(h[i]) @ np.abs(sq.s)) / np.sqrt(exact[i]) for i in range(2)]
    plain_bound = n * eps * np.linalg.norm(h[0]) ** 2 * np.linalg.norm(p0, 2)
    assert max(rtol) < 3e-3 and plain_bound > 1e8 * exact[0]
    assert exact[0] == pytest.approx(1e-18, rel=1e-3)  # the range direction is known to ~ the 1e-6 m noise
    plain = []
    for k in range(8):  # the same measurement rows, each entry moved by at most 4 ulp (k = 0: as given)
        hk = h if k == 0 else h * (1.0 + eps * rng.integers(-4, 5, size=h.shape))
        out = joseph_update(sq, hk, r, kalman_gain(sq, hk, r, Layout()))
        for i, variance in enumerate(np.sum((h @ out.s) ** 2, axis=1)):
            assert variance == pytest.approx(exact[i], rel=rtol[i])
        m = joseph_update(p0, hk, r, kalman_gain(p0, hk, r, Layout()))
        plain.append(h[0] @ m @ h[0])
        assert abs(plain[-1] - exact[0]) <= plain_bound
    # the matrix form's range variance is set by rounding, not by the data: 4-ulp changes of H scatter it
    # over more than 1000 times the variance itself, while the factored form holds it to rtol
    assert max(plain) - min(plain) > 1e3 * exact[0]


@pytest.mark.parametrize("factored", [False, True], ids=["matrix", "sqrt"])
def test_singular_innovation_is_reported_not_nan(factored):
    p = np.diag([0.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    rep = SqrtCovariance.from_matrix(p) if factored else p
    layout = Layout()
    exact_x = np.array([[1.0, 0, 0, 0, 0, 0]])
    with pytest.raises(SingularInnovationError, match="singular"):
        kalman_gain(rep, exact_x, np.zeros((1, 1)), layout)  # noise-free look at a perfectly known direction
    twice = np.array([[0.0, 1.0, 0, 0, 0, 0], [0.0, 1.0, 0, 0, 0, 0]])
    with pytest.raises(SingularInnovationError):
        kalman_gain(rep, twice, np.zeros((2, 2)), layout)  # the same noise-free measurement twice
    assert np.all(np.isfinite(kalman_gain(rep, twice, 1e-6 * np.eye(2), layout)))


def test_covariance_guard_names_what_is_wrong():
    names = ("x", "y")
    with pytest.raises(CovarianceError, match="not finite at"):
        check_covariance(np.array([[1.0, np.nan], [np.nan, 1.0]]), names)
    with pytest.raises(CovarianceError, match="variance of y is negative"):
        check_covariance(np.diag([1.0, -1e-3]), names)
    with pytest.raises(CovarianceError, match="not positive semi-definite"):
        check_covariance(np.array([[1.0, 2.0], [2.0, 1.0]]), names)
    with pytest.raises(CovarianceError, match="x has zero variance"):
        check_covariance(np.array([[0.0, 0.1], [0.1, 1.0]]), names)
    with pytest.raises(CovarianceError, match="not symmetric"):
        check_covariance(np.array([[1.0, 0.5], [0.1, 1.0]]), names)
    np.testing.assert_array_equal(check_covariance(np.diag([0.0, 2.0])), np.diag([0.0, 2.0]))
    with pytest.raises(CovarianceError, match="x has no prior variance"):
        check_covariance(np.diag([0.0, 2.0]), names, positive=[0, 1])  # e.g. a consider parameter
    with pytest.raises(CovarianceError, match="measurement noise R"):
        kalman_gain(np.eye(6), np.ones((1, 6)), np.array([[-1e-6]]), Layout())  # sigma^2 < 0


# ---- dynamic noise, layout --------------------------------------------------------------------------


def test_dynamic_noise_is_the_variance_of_a_random_constant_acceleration_without_cross_terms():
    k, dt = np.array([1e-12, 4e-12, 9e-12]), 600.0
    q = dynamic_noise(k, dt)
    # a ~ N(0, K) held over dt: position a dt^2 / 2 has variance K dt^4 / 4, velocity a dt has K dt^2 (5.23)
    np.testing.assert_allclose(np.diag(q), np.concatenate((k * dt**4 / 4.0, k * dt**2)), rtol=1e-15)
    assert np.count_nonzero(q - np.diag(np.diag(q))) == 0  # STEAP drops the K dt^3 / 2 terms
    with pytest.raises(ValueError, match=">= 0"):
        dynamic_noise([-1.0, 0.0, 0.0], dt)


def test_layout_places_partitions_and_names():
    assert LAYOUT.names[6:] == ("gm", "bias", "u1", "u2", "v1")
    spans = (LAYOUT.s, LAYOUT.u, LAYOUT.v, LAYOUT.w)
    assert spans == (slice(6, 8), slice(8, 10), slice(10, 11), slice(11, 11))
    row = LAYOUT.observation(np.arange(6.0), {"bias": 1.0, "v1": -2.0})
    np.testing.assert_array_equal(row, [[0, 1, 2, 3, 4, 5, 0, 1, 0, 0, -2]])
    with pytest.raises(KeyError, match="not in the augmented state"):
        LAYOUT.observation(np.zeros(6), {"station.lat": 1.0})
    with pytest.raises(ValueError, match="twice"):
        Layout(solve_for=("a",), ignore=("a",))
    phi_a = LAYOUT.transition(2.0 * np.eye(6), theta_u=np.ones((6, 2)))
    assert np.all(phi_a[:6, LAYOUT.u] == 1.0) and np.all(phi_a[6:, 6:] == np.eye(5))
