"""The `montecarlo` block (interpreter/montecarlo/statistics.py) against numpy on known data, the Wilson interval
against a hand computation, the χ² and normal quantiles against scipy, and the comparison with covariance
mode against its χ² definition."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from mis.interpreter.montecarlo import statistics as st
from mis.stdlib.reports import ellipse as reports_ellipse


def known_results(n: int = 400, seed: int = 7) -> tuple[list[dict], dict[str, np.ndarray]]:
    """n samples with a midcourse (ΔV, fuel, B-plane, target errors) and a final orbit; every 10th fails."""
    rng = np.random.default_rng(seed)
    dv = np.abs(rng.normal(3.0, 1.0, n))
    b = rng.multivariate_normal([4000.0, -1500.0], [[400.0, -90.0], [-90.0, 100.0]], n)
    te = rng.multivariate_normal([0.0, 0.0, 0.0], np.diag([4.0, 1.0, 0.25]), n)
    r = rng.normal(2838.0, 30.0, n)
    results = []
    for i in range(n):
        if i % 10 == 9:
            results.append({"index": i, "status": "failed", "reason": "impact before loi" if i % 20 == 9
                            else "targeting did not converge at mc1"})
            continue
        results.append({"index": i, "status": "ok", "reason": None, "events": [
            {"name": "mc1", "kind": "midcourse", "dv_m_s": dv[i], "fuel_kg": 0.2 * dv[i],
             "bplane": {"bdt_km": b[i, 0], "bdr_km": b[i, 1], "ltof_s": 1000.0 + i},
             "target_errors": {"tot": {"bdt_km": te[i, 0], "bdr_km": te[i, 1], "ltof_s": te[i, 2]}}},
            {"name": "loi", "kind": "insertion", "elements": {"r_km": r[i]}}]})
    ok = np.array([i % 10 != 9 for i in range(n)])
    return results, {"dv": dv[ok], "b": b[ok], "te": te[ok], "r": r[ok], "ltof": 1000.0 + np.arange(n)[ok]}


def test_dv_and_fuel_statistics_match_numpy():
    results, x = known_results()
    mc1 = st.montecarlo_summary(results, seed=7)["events"]["mc1"]
    dv = mc1["dv_m_s"]
    assert dv["n"] == len(x["dv"])
    assert dv["mean"] == pytest.approx(np.mean(x["dv"]), rel=1e-14)
    assert dv["sigma"] == pytest.approx(np.std(x["dv"], ddof=1), rel=1e-14)
    for key, q in (("p50", 50), ("p90", 90), ("p99", 99)):
        assert dv[key] == pytest.approx(np.percentile(x["dv"], q), rel=1e-14)
    assert mc1["fuel_kg"]["p90"] == pytest.approx(np.percentile(0.2 * x["dv"], 90), rel=1e-14)


def test_bplane_covariance_and_ellipse_match_numpy_and_stdlib_reports():
    results, x = known_results()
    bp = st.montecarlo_summary(results, seed=7)["events"]["mc1"]["bplane"]
    cov = np.cov(x["b"].T)
    assert bp["mean_bdt_km"] == pytest.approx(x["b"][:, 0].mean(), rel=1e-14)
    assert bp["mean_bdr_km"] == pytest.approx(x["b"][:, 1].mean(), rel=1e-14)
    assert np.allclose(bp["covariance_km2"], cov, rtol=1e-12)
    assert bp["sigma_bdt_km"] == pytest.approx(math.sqrt(cov[0, 0]), rel=1e-13)
    assert bp["rho"] == pytest.approx(np.corrcoef(x["b"].T)[0, 1], rel=1e-12)
    lam, vec = np.linalg.eigh(cov)
    assert (bp["smaa_km"], bp["smia_km"]) == pytest.approx((math.sqrt(lam[1]), math.sqrt(lam[0])), rel=1e-12)
    ref = reports_ellipse(cov)
    assert (bp["smaa_km"], bp["smia_km"], bp["theta_deg"]) == pytest.approx((ref.smaa, ref.smia,
                                                                           ref.theta_deg))
    major = np.array([math.cos(math.radians(bp["theta_deg"])), math.sin(math.radians(bp["theta_deg"]))])
    assert abs(major @ vec[:, 1]) == pytest.approx(1.0, abs=1e-12)
    assert bp["mean_ltof_s"] == pytest.approx(x["ltof"].mean())


def test_target_error_covariance_matches_numpy():
    results, x = known_results()
    tot = st.montecarlo_summary(results, seed=7)["events"]["mc1"]["target_errors"]["tot"]
    assert tot["quantities"] == ["bdt_km", "bdr_km", "ltof_s"] and tot["n"] == len(x["te"])
    assert np.allclose(tot["covariance"], np.cov(x["te"].T), rtol=1e-12)
    assert np.allclose(tot["correlation"], np.corrcoef(x["te"].T), rtol=1e-10, atol=1e-14)
    assert tot["mean"]["ltof_s"] == pytest.approx(x["te"][:, 2].mean(), rel=1e-12)
    assert tot["ellipse"]["axes"] == ["bdt_km", "bdr_km"]
    assert tot["ellipse"]["smaa"] == pytest.approx(reports_ellipse(np.cov(x["te"][:, :2].T)).smaa)


def test_wilson_interval_matches_hand_computation():
    # 45 successes in 50 trials, z = 1.959963984540054 (95 %): p = 0.9, z² = 3.841458820694124
    # centre = (0.9 + 3.841458820694124/100) / (1 + 3.841458820694124/50)
    #        = 0.93841458820694124 / 1.07682917641388248
    # half = 1.959963984540054/1.07682917641388 · √(0.09/50 + 3.841458820694124/10000)
    centre = 0.93841458820694124 / 1.07682917641388248
    half = 1.959963984540054 / 1.07682917641388248 * math.sqrt(0.0018 + 0.0003841458820694124)
    lo, hi = st.wilson_interval(45, 50)
    assert (lo, hi) == pytest.approx((centre - half, centre + half), rel=1e-12)
    assert (lo, hi) == pytest.approx((0.7864, 0.9565), abs=1e-4)
    assert st.wilson_interval(0, 20)[0] == 0.0 and st.wilson_interval(20, 20)[1] == pytest.approx(1.0)


def test_success_probability_counts_failed_and_missing_samples_as_unsuccessful():
    results, x = known_results()
    radius = st.Criterion.within("events.loi.elements.r_km", 2838.0, 50.0, name="lunar orbit radius")
    small_dv = st.Criterion("events.mc1.dv_m_s", upper=4.0)
    block = st.montecarlo_summary(results, seed=7, criteria=[radius, small_dv])["success"]
    hits_r = int(np.sum(np.abs(x["r"] - 2838.0) <= 50.0))
    c_r, c_dv = block["criteria"]
    assert (c_r["name"], c_r["lower"], c_r["upper"]) == ("lunar orbit radius", 2788.0, 2888.0)
    assert (c_r["successes"], c_r["trials"]) == (hits_r, len(results))
    assert c_r["probability"] == hits_r / len(results)
    assert (c_r["ci_low"], c_r["ci_high"]) == pytest.approx(st.wilson_interval(hits_r, len(results)))
    assert c_dv["successes"] == int(np.sum(x["dv"] <= 4.0))
    both = int(np.sum((np.abs(x["r"] - 2838.0) <= 50.0) & (x["dv"] <= 4.0)))
    assert block["all"]["successes"] == both
    missing = st.Criterion("events.loi.elements.nonexistent_km", lower=0.0)
    assert st.success(results, [missing])["all"]["successes"] == 0
    assert st.success(results)["all"]["successes"] == len(x["r"])  # no criteria: ran to the end


def test_failures_are_counted_with_their_reasons():
    results, _ = known_results()
    block = st.montecarlo_summary(results, seed=7)
    assert block["samples"] == 400 and block["seed"] == 7 and block["failures"] == 40
    assert block["failure_reasons"] == [{"reason": "impact before loi", "count": 20, "first_index": 9},
                                        {"reason": "targeting did not converge at mc1", "count": 20,
                                         "first_index": 19}]


def test_summary_is_strict_json_and_undefined_values_are_null():
    one = [{"index": 0, "status": "ok", "reason": None,
            "events": {"mc1": {"dv_m_s": 2.0, "bplane": {"bdt_km": 1.0, "bdr_km": 2.0}}}}]
    block = st.montecarlo_summary(one, seed=1)
    json.dumps(block, allow_nan=False)
    assert block["events"]["mc1"]["dv_m_s"]["sigma"] is None
    assert block["events"]["mc1"]["bplane"]["sigma_bdt_km"] is None
    json.dumps(st.montecarlo_summary(known_results()[0], seed=1), allow_nan=False)
    assert st.montecarlo_summary([], seed=1)["success"]["all"]["probability"] is None


def test_chi2_and_normal_quantiles_match_scipy():
    for dof in (1, 2, 3, 6, 10, 99, 1000, 20000):
        for p in (1e-4, 0.025, 0.5, 0.975, 0.9999):
            assert st.chi2_ppf(p, dof) == pytest.approx(stats.chi2.ppf(p, dof), rel=1e-10)
    for p in (1e-7, 0.025, 0.3, 0.5, 0.975):
        assert st.normal_ppf(p) == pytest.approx(stats.norm.ppf(p), rel=1e-11)
    # published tables (Abramowitz & Stegun 26.8 and 26.2) to their printed digits, and the closed
    # form of 2 degrees of freedom (an exponential: -2 ln(1 - p))
    assert st.chi2_ppf(0.95, 1) == pytest.approx(3.84146, abs=5e-6)
    assert st.chi2_ppf(0.95, 10) == pytest.approx(18.3070, abs=5e-5)
    assert st.normal_ppf(0.975) == pytest.approx(1.959964, abs=5e-7)
    for p in (0.01, 0.5, 0.99):
        assert st.chi2_ppf(p, 2) == pytest.approx(-2.0 * math.log1p(-p), rel=1e-13)


def test_sigma_ratio_bounds_are_the_chi2_interval_of_the_sample_variance():
    n = 200
    lo, hi = st.sigma_ratio_bounds(n)
    assert lo == pytest.approx(math.sqrt(stats.chi2.ppf(0.025, n - 1) / (n - 1)), rel=1e-12)
    assert hi == pytest.approx(math.sqrt(stats.chi2.ppf(0.975, n - 1) / (n - 1)), rel=1e-12)
    # the interval's coverage: s/σ of Gaussian samples falls inside 95 % of the time
    s = np.random.default_rng(3).normal(size=(4000, n)).std(axis=1, ddof=1)
    assert np.mean((s >= lo) & (s <= hi)) == pytest.approx(0.95, abs=0.012)


def test_comparison_with_covariance_mode_flags_a_wrong_prediction():
    results, x = known_results()
    block = st.montecarlo_summary(results, seed=7)
    sigma_t = 1.03 * np.std(x["b"][:, 0], ddof=1)  # within the 95 % bounds of 360 samples (about ±7 %)
    sigma_r = 1.5 * np.std(x["b"][:, 1], ddof=1)  # far outside them
    covariance = {"events": [
        {"name": "mc1", "kind": "midcourse", "dv_stat_m_s": float(np.mean(x["dv"])), "sigma_dv_m_s": 5.0,
         "bplane": {"control": {"sigma_bdt_km": sigma_t, "sigma_bdr_km": sigma_r}},
         "target_errors": {"tot": {"sigma": {"bdt_km": 2.0, "bdr_km": 1.0}}}},
        {"name": "other", "kind": "predict"}]}
    cmp = st.compare_with_covariance(block, covariance)["events"]
    assert set(cmp) == {"mc1"}
    bdt = cmp["mc1"]["bplane.sigma_bdt_km"]
    n = block["events"]["mc1"]["bplane"]["n"]
    assert bdt["ratio"] == pytest.approx(block["events"]["mc1"]["bplane"]["sigma_bdt_km"] / sigma_t)
    assert bdt["bounds"] == pytest.approx(list(st.sigma_ratio_bounds(n)))
    assert bdt["consistent"] and not cmp["mc1"]["bplane.sigma_bdr_km"]["consistent"]
    assert not cmp["mc1"]["sigma_dv_m_s"]["consistent"]
    hoffman_young = cmp["mc1"]["dv_stat_m_s"]
    assert hoffman_young["ratio"] == pytest.approx(1.0) and hoffman_young["consistent"]
    assert cmp["mc1"]["target_errors.tot.bdt_km"]["consistent"]
    assert "covariance_comparison" in st.montecarlo_summary(results, seed=7, covariance_summary=covariance)
