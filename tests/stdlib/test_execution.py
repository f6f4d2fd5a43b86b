"""Execution errors (mis.stdlib.execution): STEAP QCOMP's closed form against (7.21) and against the
sample covariance of sampled errors, GQCOMP's moments against sampled means and second moments, and
MAESTRO's programmed pointing form against QCOMP to first order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mis.stdlib.execution import (
    ExecutionErrorModel,
    execution_error,
    execution_moments,
    maestro_actual_dv,
    qcomp,
    sample_execution_errors,
    sample_sources,
    sensitivity,
    source_moments,
)

DV = np.array([0.0031, -0.0047, 0.0022])  # a 6 m/s midcourse, km/s
MODEL = ExecutionErrorModel(sigma_k=0.01, sigma_s=2e-4, sigma_alpha=math.radians(0.8),
                            sigma_beta=math.radians(0.5))
TILTED_POLE = np.array([0.0, -math.sin(0.409), math.cos(0.409)])  # an ecliptic pole in equatorial axes


def test_execution_error_is_steap_7_21_written_out():
    k, s, a, b = 0.013, 1.5e-4, 0.004, -0.007
    x, y, z = DV
    rho, u = float(np.linalg.norm(DV)), math.hypot(x, y)
    expected = np.array([
        (k + s / rho) * x + (rho * y * a + x * z * b) / u,
        (k + s / rho) * y + (y * z * b - rho * x * a) / u,
        (k + s / rho) * z - u * b,
    ])
    assert np.allclose(execution_error(DV, k, s, a, b), expected, rtol=1e-14, atol=0.0)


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


def test_generalized_moments_match_sampled_means_and_second_moments():
    mean = np.array([0.004, 5e-5, 0.002, -0.003])  # biased sources (generalized mode)
    m, second = source_moments(MODEL, mean)
    e_mean, e_second = execution_moments(DV, m, second)
    rng = np.random.default_rng(5)
    p = mean + sample_sources(MODEL, rng, n=200_000)
    errors = p @ sensitivity(DV).T
    assert np.allclose(errors.mean(axis=0), e_mean, rtol=0.0, atol=0.01 * np.abs(e_mean).max())
    sample_second = errors.T @ errors / len(errors)
    assert np.abs(sample_second - e_second).max() < 0.01 * np.abs(e_second).max()
    zero_mean = execution_moments(DV, *source_moments(MODEL))
    assert np.allclose(zero_mean[1], qcomp(DV, MODEL), rtol=1e-12) and not np.any(zero_mean[0])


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
