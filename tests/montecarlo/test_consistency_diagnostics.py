"""Consistency diagnostics of one simulated run (interpreter/montecarlo/statistics.py): NIS and NEES bounds against
scipy.stats.chi2, their behaviour on consistent and optimistic filters, STEAP §6.4's residual-ratio
histogram against the normal CDF and STEAP's own table, and the divergence flag on STEAP's (6.16)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from mis.interpreter.montecarlo import statistics as st

# STEAP §6.4: the first 200 residual ratios of the example run, by interval (K < -5/2 first)
STEAP_COUNTS = (4, 9, 55, 79, 38, 13, 2)
STEAP_PERCENT = (2.0, 4.5, 27.5, 39.5, 19.0, 6.5, 1.0)
STEAP_THEORETICAL = (0.62, 6.06, 24.17, 38.3, 24.17, 6.06, 0.62)
STEAP_DIVERGING = (-2.4, -3.7, -4.4, -4.7, -5.1, -5.5, -6.2, -7.1, -7.8)  # K_201 … K_209, (6.16)


def steap_first_200() -> np.ndarray:
    """200 residual ratios with STEAP's histogram counts, all within |K| < 3, in a shuffled order."""
    inside = (-2.8, -2.0, -1.0, 0.0, 1.0, 2.0, 2.7)
    k = np.repeat(inside, STEAP_COUNTS)
    return np.random.default_rng(6).permutation(k)


def test_residual_histogram_theoretical_percentages_are_the_normal_cdf_and_steaps():
    rows = st.residual_ratio_histogram([0.0])["rows"]
    edges = [-np.inf, -2.5, -1.5, -0.5, 0.5, 1.5, 2.5, np.inf]
    for row, lo, hi, printed in zip(rows, edges[:-1], edges[1:], STEAP_THEORETICAL, strict=True):
        assert row["theoretical_percent"] == pytest.approx(100 * (stats.norm.cdf(hi) - stats.norm.cdf(lo)),
                                                           rel=1e-12)
        assert round(row["theoretical_percent"], 2 if printed != 38.3 else 1) == printed
    assert sum(r["theoretical_percent"] for r in rows) == pytest.approx(100.0, rel=1e-14)


def test_residual_histogram_reproduces_steaps_table():
    h = st.residual_ratio_histogram(steap_first_200())
    assert h["n"] == 200
    assert tuple(r["count"] for r in h["rows"]) == STEAP_COUNTS
    assert tuple(r["percent"] for r in h["rows"]) == pytest.approx(STEAP_PERCENT)
    assert [r["interval"] for r in h["rows"]][3] == "-1/2 <= K < 1/2"
    # intervals are [lower, upper): a ratio on an edge belongs to the interval above it
    on_edges = st.residual_ratio_histogram([-0.5, 0.5, 2.5])["rows"]
    assert [r["count"] for r in on_edges] == [0, 0, 0, 1, 1, 0, 1]


def test_divergence_flag_starts_at_k202_in_steaps_diverging_example():
    k = np.concatenate([steap_first_200(), STEAP_DIVERGING])
    et = 1000.0 + 60.0 * np.arange(len(k))
    d = st.divergence(k, et)
    assert d["diverged"] and d["start_index"] == 201  # K_202 = -3.7, the first of a run of |K| > 3
    assert d["start_et"] == et[201] and d["max_abs_ratio"] == 7.8


def test_no_divergence_for_in_bounds_ratios_or_isolated_outliers():
    assert not st.divergence(steap_first_200())["diverged"]
    gaussian = np.random.default_rng(1).normal(size=5000)
    assert not st.divergence(gaussian)["diverged"]
    assert not st.divergence([0.1, 3.5, -3.2, 0.0, 4.0, 5.0, 0.3])["diverged"]
    assert st.divergence([0.1, 3.5, -3.2, 4.0])["start_index"] == 1


def test_nis_bounds_match_scipy_chi2():
    rng = np.random.default_rng(11)
    s = rng.uniform(0.5, 2.0, 300) ** 2  # scalar residual variances
    nu = rng.normal(size=300) * np.sqrt(s)
    out = st.nis_statistics(nu, s)
    assert out["dof"] == 1 and out["steps"] == 300
    assert out["step_bounds"] == pytest.approx([stats.chi2.ppf(0.025, 1), stats.chi2.ppf(0.975, 1)],
                                               rel=1e-10)
    assert out["mean_bounds"] == pytest.approx([stats.chi2.ppf(0.025, 300) / 300,
                                                stats.chi2.ppf(0.975, 300) / 300], rel=1e-10)
    assert out["mean"] == pytest.approx(np.mean(nu**2 / s))


def test_nees_of_a_consistent_filter_is_within_its_bounds_and_an_optimistic_one_is_not():
    rng = np.random.default_rng(12)
    a = rng.normal(size=(6, 6))
    p = a @ a.T + 6 * np.eye(6)
    errors = rng.multivariate_normal(np.zeros(6), p, 2000)
    good = st.nees_statistics(errors, p)
    assert good["dof"] == 6 and good["mean_consistent"]
    assert good["step_bounds"] == pytest.approx([stats.chi2.ppf(0.025, 6), stats.chi2.ppf(0.975, 6)],
                                                rel=1e-10)
    assert good["fraction_inside"] == pytest.approx(0.95, abs=0.015)
    optimistic = st.nees_statistics(errors, p / 4)  # a filter that believes it knows twice as well
    assert not optimistic["mean_consistent"] and optimistic["fraction_inside"] < 0.6


def test_nis_of_vector_residuals_is_the_quadratic_form():
    rng = np.random.default_rng(13)
    s = np.stack([np.diag(rng.uniform(1, 4, 2)) + 0.3 for _ in range(5)])
    nu = rng.normal(size=(5, 2))
    expected = [v @ np.linalg.inv(c) @ v for v, c in zip(nu, s, strict=True)]
    assert st.nis(nu, s) == pytest.approx(expected, rel=1e-12)
    out = st.chi2_consistency([0.5, 2.0, 1.0, 9.0], [1, 2, 1, 2])
    assert out["dof"] is None and out["dof_total"] == 6
    assert out["mean_bounds"] == pytest.approx([stats.chi2.ppf(0.025, 6) / 4, stats.chi2.ppf(0.975, 6) / 4])
    assert out["outside"] == 1  # 9.0 > χ²_0.975(2) = 7.38; the others are inside their own dof's bounds
    assert not st.chi2_consistency([1.0, np.nan], 1)["mean_consistent"]


def test_ensemble_nees_bounds_are_chi2_of_runs_times_dof():
    rng = np.random.default_rng(14)
    m, n, d = 50, 40, 3
    nees = (rng.normal(size=(m, n, d)) ** 2).sum(axis=2)
    out = st.ensemble_consistency(nees, d)
    assert out["bounds"] == pytest.approx([stats.chi2.ppf(0.025, m * d) / m,
                                           stats.chi2.ppf(0.975, m * d) / m])
    assert out["step_average"] == pytest.approx(nees.mean(axis=0).tolist())
    assert out["fraction_inside"] >= 0.85
