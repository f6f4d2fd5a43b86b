"""Covariance reports (mis.stdlib.reports) against numpy.linalg.eigh, constructed ellipses, and a Monte Carlo
of the exact B-plane (bplane.bplane) over samples of the state covariance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mis.stdlib.bodies import BODIES
from mis.stdlib.bplane import bplane, bplane_jacobian, ecliptic_pole_icrf
from mis.stdlib.conics import Elements, keplerian_to_cartesian
from mis.stdlib.estimation import CovarianceError
from mis.stdlib.reports import (
    bplane_covariance,
    eigen_report,
    ellipse,
    principal_axes,
)

MU_MOON = BODIES["Moon"].gm
POLE = ecliptic_pole_icrf()


def rotation(theta_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(theta_deg)), math.sin(math.radians(theta_deg))
    return np.array([[c, -s], [s, c]])


def approach_state() -> np.ndarray:
    """Lunar approach hyperbola (v_inf 1 km/s, r_p 2000 km), ~20,000 km out."""
    a = -MU_MOON / 1.0
    e = 1.0 - 2000.0 / a
    nu = -0.9 * math.acos(-1.0 / e)
    return keplerian_to_cartesian(Elements(a, e, math.radians(30.0), 0.7, 1.1, nu), MU_MOON)


def test_principal_axes_diagonalise_the_block_over_twelve_decades():
    rng = np.random.default_rng(20)
    for _ in range(20):
        a = rng.normal(size=(3, 3))
        p = a @ a.T * 10.0 ** rng.uniform(-6, 6)
        ell = principal_axes(p)
        ref_lam = np.linalg.eigvalsh(p)
        np.testing.assert_allclose(ell.eigenvalues, ref_lam[::-1], rtol=1e-12, atol=1e-14 * ref_lam[-1])
        vec = ell.axes
        np.testing.assert_allclose(vec.T @ vec, np.eye(3), atol=1e-12)
        assert np.linalg.det(vec) == pytest.approx(1.0, abs=1e-12)  # a right-handed frame
        np.testing.assert_allclose(vec @ np.diag(ell.eigenvalues) @ vec.T, p, rtol=0, atol=1e-12 * ref_lam[-1])


def test_principal_axes_of_a_repeated_eigenvalue_still_diagonalise():
    q = np.linalg.qr(np.random.default_rng(21).normal(size=(3, 3)))[0]
    p = q @ np.diag([4.0, 4.0, 1.0]) @ q.T
    ell = principal_axes(p)
    np.testing.assert_allclose(ell.eigenvalues, [4.0, 4.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(ell.axes.T @ p @ ell.axes, np.diag(ell.eigenvalues), atol=1e-12)
    assert np.linalg.det(ell.axes) == pytest.approx(1.0, abs=1e-12)  # a right-handed frame


def test_eigen_report_sigmas_semi_axes_and_projections():
    rng = np.random.default_rng(22)
    a = rng.normal(size=(6, 6))
    p = a @ a.T
    pos, vel = eigen_report(p)
    for ell, block in ((pos, p[:3, :3]), (vel, p[3:, 3:])):
        ref = np.linalg.eigh(block)[0][::-1]
        np.testing.assert_allclose(ell.sigma, np.sqrt(ref), rtol=1e-12)
        np.testing.assert_allclose(ell.semi_axes(3.0), 3.0 * np.sqrt(ref), rtol=1e-12)
        # the shadow of x^T P^-1 x = 1 on the xy plane: the extent along x is sqrt(P_xx)
        xy = ell.projections["xy"]
        assert xy.smaa >= math.sqrt(block[0, 0]) * (1 - 1e-12) >= xy.smia * (1 - 1e-12)
        assert xy.smaa**2 + xy.smia**2 == pytest.approx(block[0, 0] + block[1, 1], rel=1e-12)


@pytest.mark.parametrize("theta0", [30.0, -60.0, 0.0, 90.0, 135.0])
def test_ellipse_orientation_on_a_constructed_case(theta0):
    rot = rotation(theta0)
    cov = rot @ np.diag([100.0**2, 20.0**2]) @ rot.T
    ell = ellipse(cov)
    assert ell.smaa == pytest.approx(100.0, rel=1e-12)
    assert ell.smia == pytest.approx(20.0, rel=1e-10)
    expected = (theta0 + 90.0) % 180.0 - 90.0  # the axis is undirected: (-90, 90]
    expected = 90.0 if expected == -90.0 else expected
    assert ell.theta_deg == pytest.approx(expected, abs=1e-9)


def test_bplane_covariance_on_a_constructed_case():
    """A state covariance built so that J P J^T is a chosen (B.T, B.R) ellipse at 30 deg from T toward R."""
    x = approach_state()
    _, jac = bplane_jacobian(x, MU_MOON, POLE)
    c2 = rotation(30.0) @ np.diag([50.0**2, 10.0**2]) @ rotation(30.0).T
    c4 = np.zeros((4, 4))
    c4[:2, :2], c4[2, 2], c4[3, 3] = c2, 60.0**2, 1e-4
    pinv = jac.T @ np.linalg.inv(jac @ jac.T)
    out = bplane_covariance(x, MU_MOON, POLE, pinv @ c4 @ pinv.T)
    assert (out.smaa, out.smia, out.theta_deg) == pytest.approx((50.0, 10.0, 30.0), rel=1e-6)
    assert out.sigma_ltof == pytest.approx(60.0, rel=1e-6) and out.sigma_c3 == pytest.approx(1e-2, rel=1e-6)
    assert out.rho_bt_br == pytest.approx(c2[0, 1] / math.sqrt(c2[0, 0] * c2[1, 1]), rel=1e-6)


def test_bplane_sigmas_match_a_monte_carlo_of_the_exact_bplane():
    rng = np.random.default_rng(23)
    x = approach_state()
    a = rng.normal(size=(6, 6))
    scale = np.array([1.0] * 3 + [1e-3] * 3)  # ~1 km, ~1 m/s, correlated
    p = (a @ a.T / 6.0 + 0.2 * np.eye(6)) * np.outer(scale, scale)
    lin = bplane_covariance(x, MU_MOON, POLE, p)
    n_samples = 4000
    samples = x[:, None] + np.linalg.cholesky(p) @ rng.normal(size=(6, n_samples))
    values = np.array([[b.b_dot_t, b.b_dot_r, b.ltof, b.c3]
                       for b in (bplane(samples[:, k], MU_MOON, POLE) for k in range(n_samples))])
    sample = np.cov(values.T)
    # per element: sd of a sample covariance element, sqrt((C_ij^2 + C_ii C_jj) / N)
    sd = np.sqrt((lin.covariance**2 + np.outer(np.diag(lin.covariance), np.diag(lin.covariance))) / n_samples)
    assert np.all(np.abs(sample - lin.covariance) <= 4.5 * sd), np.max(np.abs(sample - lin.covariance) / sd)
    sigmas = np.sqrt(np.diag(sample))
    expected = [lin.sigma_b_dot_t, lin.sigma_b_dot_r, lin.sigma_ltof, lin.sigma_c3]
    np.testing.assert_allclose(sigmas, expected, rtol=5.0 / math.sqrt(2.0 * n_samples))  # sd(sigma_hat)/sigma
    rho = sample[0, 1] / (sigmas[0] * sigmas[1])
    assert abs(rho - lin.rho_bt_br) <= 5.0 * (1.0 - lin.rho_bt_br**2) / math.sqrt(n_samples)
    smaa_mc = math.sqrt(np.linalg.eigvalsh(sample[:2, :2])[-1])
    assert smaa_mc == pytest.approx(lin.smaa, rel=5.0 / math.sqrt(2.0 * n_samples))


def test_principal_axes_refuse_a_matrix_that_is_no_covariance():
    with pytest.raises(CovarianceError):
        principal_axes(np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
