"""Execution errors (mis.stdlib.execution): STEAP QCOMP's closed form against (7.21) and against the
sample covariance of sampled errors, and MAESTRO's programmed pointing form against QCOMP to first
order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mis.stdlib.execution import (
    MAESTRO_RESOLUTION,
    ExecutionErrorModel,
    expected_qcomp,
    qcomp,
    sample_execution_errors,
    sample_sources,
    sensitivity,
)

DV = np.array([0.0031, -0.0047, 0.0022])  # a 6 m/s midcourse, km/s
MODEL = ExecutionErrorModel(sigma_k=0.01, sigma_s=2e-4, sigma_alpha=math.radians(0.8),
                            sigma_beta=math.radians(0.5))
TILTED_POLE = np.array([0.0, -math.sin(0.409), math.cos(0.409)])  # an ecliptic pole in equatorial axes


# MAESTRO's program for the actual impulse: the truth that ExecutionErrorModel.maestro is checked against.
def maestro_actual_dv(dv, sigma_v: float, sigma_a: float, rng: np.random.Generator,
                      resolution: float = MAESTRO_RESOLUTION, pole=(0.0, 0.0, 1.0)) -> np.ndarray:
    """MAESTRO's actual impulse (raeb-maestro §1.4): magnitude v + eps_v with eps_v = v sigma_v n +
    resolution u (u ~ U[-1/2, 1/2]; the retro has resolution 0), direction
    (v V + eps_e E + eps_n N)/sqrt(v^2 + eps_e^2 + eps_n^2) with eps_e, eps_n = v sigma_a n1, n2,
    E = K x V/|K x V| and N = V x E. The same as the programmed form (which the digest checked)."""
    dv = np.asarray(dv, dtype=float).reshape(3)
    v = float(np.linalg.norm(dv))
    v_hat = dv / v
    east = np.cross(np.asarray(pole, dtype=float) / np.linalg.norm(pole), v_hat)
    east /= np.linalg.norm(east)
    north = np.cross(v_hat, east)
    n0, n1, n2 = rng.standard_normal(3)
    eps_v = v * sigma_v * n0 + resolution * rng.uniform(-0.5, 0.5)
    eps_e, eps_n = v * sigma_a * n1, v * sigma_a * n2
    direction = (v * v_hat + eps_e * east + eps_n * north) / math.sqrt(v * v + eps_e**2 + eps_n**2)
    return (v + eps_v) * direction


def test_execution_error_is_steap_7_21_written_out():
    k, s, a, b = 0.013, 1.5e-4, 0.004, -0.007
    x, y, z = DV
    rho, u = float(np.linalg.norm(DV)), math.hypot(x, y)
    expected = np.array([
        (k + s / rho) * x + (rho * y * a + x * z * b) / u,
        (k + s / rho) * y + (y * z * b - rho * x * a) / u,
        (k + s / rho) * z - u * b,
    ])
    assert np.allclose(sensitivity(DV) @ np.array([k, s, a, b]), expected, rtol=1e-14, atol=0.0)


def test_pointing_directions_are_normal_to_dv_and_to_each_other_with_length_rho():
    g = sensitivity(DV, TILTED_POLE)
    rho = np.linalg.norm(DV)
    for col in (2, 3):
        assert abs(g[:, col] @ DV) < 1e-15 and np.linalg.norm(g[:, col]) == pytest.approx(rho, rel=1e-13)
    assert abs(g[:, 2] @ g[:, 3]) < 1e-15
    assert abs(g[:, 2] @ TILTED_POLE) < 1e-15  # d_alpha is measured in the plane normal to the pole


@pytest.mark.parametrize("pole", [np.array([0.0, 0.0, 1.0]), TILTED_POLE])
def test_qcomp_closed_form_equals_the_sum_of_independent_source_outer_products(pole):
    model = ExecutionErrorModel(0.01, 2e-4, math.radians(0.8), math.radians(0.5), pole=tuple(pole))
    g = sensitivity(DV, pole)
    assert np.allclose(qcomp(DV, model), g @ np.diag(model.sigmas**2) @ g.T, rtol=1e-12, atol=1e-24)


@pytest.mark.parametrize("distributions", [("normal",) * 4, ("normal", "uniform", "uniform", "normal")])
def test_qcomp_matches_the_sample_covariance_of_sampled_execution_errors(distributions):
    model = ExecutionErrorModel(0.01, 2e-4, math.radians(0.8), math.radians(0.5), distributions,
                                tuple(TILTED_POLE))
    errors = sample_execution_errors(DV, model, np.random.default_rng(11), n=200_000)
    q = qcomp(DV, model)
    sample = np.cov(errors.T)
    # 200,000 samples: the sample covariance is within ~0.3 % of the truth (relative to its scale)
    assert np.abs(sample - q).max() < 0.01 * np.abs(q).max()
    assert np.abs(errors.mean(axis=0)).max() < 4.0 * math.sqrt(np.diag(q).max() / 200_000)


def test_uniform_sources_have_the_requested_sigma_and_bounds():
    model = ExecutionErrorModel.maestro(0.01, math.radians(0.5))
    p = sample_sources(model, np.random.default_rng(3), n=100_000)
    assert model.sigma_s == pytest.approx(1e-4 / math.sqrt(12.0))
    assert np.abs(p[:, 1]).max() <= 0.5e-4 + 1e-18  # MAESTRO: 0.0001 km/s x U[-1/2, 1/2]
    assert p[:, 1].std() == pytest.approx(model.sigma_s, rel=0.01)


def test_sampling_is_reproducible_from_the_generator_seed():
    a = sample_execution_errors(DV, MODEL, np.random.default_rng(42), n=5)
    b = sample_execution_errors(DV, MODEL, np.random.default_rng(42), n=5)
    c = sample_execution_errors(DV, MODEL, np.random.default_rng(43), n=5)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.slow
def test_maestro_programmed_form_matches_qcomp_to_first_order():
    sigma_v, sigma_a = 0.01, math.radians(0.5)
    rng = np.random.default_rng(8)
    actual = np.array([maestro_actual_dv(DV, sigma_v, sigma_a, rng) for _ in range(40_000)])
    errors = actual - DV
    q = qcomp(DV, ExecutionErrorModel.maestro(sigma_v, sigma_a))
    # second-order terms are ~ sigma_a^2 = 8e-5 of the first; the sampling error ~ 0.7 %
    assert np.abs(np.cov(errors.T) - q).max() < 0.03 * np.abs(q).max()
    first = maestro_actual_dv(DV, 0.0, 0.0, rng, resolution=0.0)
    assert np.allclose(first, DV, rtol=1e-15)


def test_a_dv_along_the_pole_or_zero_has_no_pointing_model():
    with pytest.raises(ValueError, match="pole"):
        qcomp(np.array([0.0, 0.0, 0.003]), MODEL)
    with pytest.raises(ValueError, match="zero dv"):
        sensitivity(np.zeros(3))
    with pytest.raises(ValueError, match="distributions"):
        ExecutionErrorModel(distributions=("normal", "cauchy", "normal", "normal"))


def _sampled_errors_of_random_corrections(mean, cov, model, n, seed):
    """Execution errors of n corrections dv ~ N(mean, cov), each with its own sampled sources (7.21)."""
    rng = np.random.default_rng(seed)
    dv = mean + rng.multivariate_normal(np.zeros(3), cov, n)
    g = np.array([sensitivity(d, model.pole) for d in dv])
    return np.einsum("nij,nj->ni", g, sample_sources(model, rng, n))


@pytest.mark.parametrize("mean", [np.zeros(3), DV])
def test_expected_qcomp_matches_sampled_errors_of_a_random_correction(mean):
    """Q~ of a correction that is itself random, dv ~ N(mean, S), against the second moment of sampled
    errors (each sample: a dv, then its sources): uniform resolution, unequal pointing sigmas, a tilted
    pole. STEAP's QCOMP at the one vector E[dv] (rho alpha, rho = E|dv|) is far off when S dominates."""
    model = ExecutionErrorModel(0.01, 3e-5, math.radians(0.5), math.radians(0.3),
                                ("normal", "uniform", "normal", "normal"), tuple(TILTED_POLE))
    a = np.random.default_rng(3).standard_normal((3, 3))
    cov = a @ a.T * 4e-6  # about 3 m/s per axis
    n = 20_000
    err = _sampled_errors_of_random_corrections(mean, cov, model, n, seed=11)
    sampled = err.T @ err / n
    q = expected_qcomp(mean, cov, model)
    scale = np.sqrt(np.outer(np.diag(q), np.diag(q)))
    assert np.max(np.abs(sampled - q) / scale) < 0.04  # 20000 samples: ~1 % standard error
    # E|dv|^2 = tr S + |mean|^2, not (E|dv|)^2: the proportional part alone shows it exactly
    k_only = ExecutionErrorModel(sigma_k=0.01)
    exact = 1e-4 * (cov + np.outer(mean, mean))
    assert np.allclose(expected_qcomp(mean, cov, k_only), exact, rtol=1e-10, atol=0)


def test_expected_qcomp_of_a_certain_correction_is_qcomp():
    assert np.allclose(expected_qcomp(DV, np.zeros((3, 3)), MODEL), qcomp(DV, MODEL), rtol=1e-12, atol=0)
