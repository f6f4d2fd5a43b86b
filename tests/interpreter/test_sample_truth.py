"""Every number of a simulated sample says what it is (issue 14, finding 4): `elements`, `bplane`
and the final state are of the actual (flown) trajectory, `estimated_*` of the filter's
estimate, `*_error` their difference; the Monte Carlo statistics cover the actual orbit.
Truths: the sample layer's own estimation error (a separate computation, SampleLayer.deviations),
the filter's knowledge covariance for the B-plane estimation error and the control covariance
for the actual B-plane dispersion (χ² bounds), numpy for the statistics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mis.interpreter.montecarlo import statistics as st
from mis.interpreter.run.execute import run
from mis.interpreter.montecarlo.statistics import chi2_ppf, sigma_ratio_bounds
from tests.interpreter.scenario_runs import TRACKED_COAST, checked_scenario, run_text
from tests.interpreter.test_cli import mis

COAST = TRACKED_COAST.format(world="", bias="")
TO_SOI = COAST.replace("terminate at T0 + 8 h", "predict soi at soi_entry(Moon)\nterminate at soi_entry(Moon)")


def test_final_state_is_the_actual_one_and_the_estimate_is_labelled():
    r = run_text(COAST, "simulate", seed=3)
    f = r.final
    error = np.array(f["estimated_r_km"]) - np.array(f["r_km"])
    assert error == pytest.approx(r.simulation["final"]["estimation_error"]["r_km"], abs=1e-7)
    v_error = np.array(f["estimated_v_km_s"]) - np.array(f["v_km_s"])
    assert v_error == pytest.approx(r.simulation["final"]["estimation_error"]["v_km_s"], abs=1e-10)
    assert f["elements"]["r_km"] == pytest.approx(np.linalg.norm(f["r_km"]), rel=1e-12)  # Earth-centred
    assert f["estimated_elements"]["r_km"] == pytest.approx(np.linalg.norm(f["estimated_r_km"]), rel=1e-12)
    for k, d in f["elements_error"].items():
        assert d == pytest.approx(f["estimated_elements"][k] - f["elements"][k], abs=1e-9)
    injection, terminate = r.events
    # at injection the estimate is the nominal (δX̂ = 0): the error is minus the drawn injection error
    drawn = np.array(injection["actual"]["injection_error_km"])
    assert injection["elements_error"]["r_km"] == pytest.approx(
        injection["estimated_elements"]["r_km"] - injection["elements"]["r_km"])
    assert abs(injection["elements_error"]["r_km"]) <= np.linalg.norm(drawn) + 1e-9
    assert terminate["elements"] == f["elements"]


def test_bplane_error_and_dispersion_match_the_filters_knowledge_and_control():
    """40 samples at soi_entry(Moon): the 2-D B-plane estimation error against the filter's
    knowledge ellipse (mean d² within the χ²(80)/40 interval), and the actual B-plane's sample σ
    against the control σ (the χ² interval of s/σ)."""
    s = checked_scenario(TO_SOI)
    d2, actual = [], []
    for i in range(40):
        r = run(s, "simulate", None, [], seed=7, index=i)
        assert r.status == "ok", r.failure
        soi = next(e for e in r.events if e["name"] == "soi")
        est, act, err = soi["estimated_bplane"], soi["bplane"], soi["bplane_error"]
        assert err["bdt_km"] == pytest.approx(est["bdt_km"] - act["bdt_km"], abs=1e-9)
        e = np.array([err["bdt_km"], err["bdr_km"]])
        st_, sr, rho = est["sigma_bdt_km"], est["sigma_bdr_km"], est["rho"]
        c = np.array([[st_ * st_, rho * st_ * sr], [rho * st_ * sr, sr * sr]])
        d2.append(float(e @ np.linalg.solve(c, e)))
        actual.append([act["bdt_km"], act["bdr_km"]])
        control = est["control"]
    assert chi2_ppf(0.005, 80) / 40 < np.mean(d2) < chi2_ppf(0.995, 80) / 40, np.mean(d2)
    lo, hi = sigma_ratio_bounds(40, 0.99)
    ratios = np.std(actual, axis=0, ddof=1) / [control["sigma_bdt_km"], control["sigma_bdr_km"]]
    assert np.all((lo < ratios) & (ratios < hi)), ratios


def test_statistics_cover_the_actual_orbit_of_each_event_and_the_final_state():
    """Truth: numpy's mean and σ (ddof 1) of the samples' numbers."""
    rng = np.random.default_rng(4)
    rp = 2838.0 + rng.normal(0.0, 3.0, 30)
    err = rng.normal(0.0, 0.5, 30)
    results = [{"index": i, "status": "ok", "events": [
        {"name": "loi", "kind": "insertion", "elements": {"center": "Moon", "rp_km": rp[i], "e": 0.01},
         "estimated_elements": {"rp_km": rp[i] + err[i]}, "elements_error": {"rp_km": err[i]}}],
        "final": {"elements": {"rp_km": rp[i] - 1.0}, "elements_error": {"rp_km": err[i]}}} for i in range(30)]
    results.append({"index": 30, "status": "failed", "reason": "x", "events": []})
    block = st.montecarlo_summary(results, seed=1)
    loi = block["events"]["loi"]
    assert loi["elements"]["rp_km"]["mean"] == pytest.approx(rp.mean(), rel=1e-12)
    assert loi["elements"]["rp_km"]["sigma"] == pytest.approx(rp.std(ddof=1), rel=1e-12)
    assert loi["elements_error"]["rp_km"]["sigma"] == pytest.approx(err.std(ddof=1), rel=1e-12)
    assert "center" not in loi["elements"]
    assert block["final"]["n"] == 30
    assert block["final"]["elements"]["rp_km"]["mean"] == pytest.approx(rp.mean() - 1.0, rel=1e-12)


def test_montecarlo_summary_has_the_actual_and_error_statistics(tmp_path):
    path = tmp_path / "mc.mis"
    path.write_text(COAST.replace('mission "tracked coast" {', 'mission "tracked coast" {\n  mode montecarlo'))
    r = mis("run", str(path), "--out", str(tmp_path / "o"), "--samples", "4", "--workers", "1")
    assert r.returncode == 0, r.stderr
    block = json.loads((tmp_path / "o" / "summary.json").read_text())["montecarlo"]
    term = block["events"]["terminate"]
    assert term["elements"]["rp_km"]["n"] == 4 and term["elements_error"]["r_km"]["n"] == 4
    assert block["final"]["elements"]["r_km"]["mean"] == pytest.approx(term["elements"]["r_km"]["mean"])


def test_covariance_records_carry_the_simulated_estimation_error_which_their_sigma_bounds():
    """Simulate mode's `/covariance` records carry x̂ − x (estimation_error_*): the last one equals
    the final state's estimated − actual (the labelled final state, a separate path), and over
    the tracked arc the error stays inside the record's own 3σ on at least 95 % of the
    component-records (the filter's claimed σ against the simulated truth)."""
    from tests.interpreter.scenario_runs import Capture

    rec = Capture()
    r = run(checked_scenario(COAST), "simulate", None, [rec], seed=11)
    assert r.status == "ok", r.failure
    records = rec.covariances["sc"] if "sc" in rec.covariances else next(iter(rec.covariances.values()))
    assert all("estimation_error_r_km" in x for x in records)
    f = r.final
    assert records[-1]["estimation_error_r_km"] == pytest.approx(
        list(np.array(f["estimated_r_km"]) - np.array(f["r_km"])), abs=1e-7)
    ratios = np.array([np.array(x["estimation_error_r_km"] + x["estimation_error_v_km_s"])
                       / np.array(x["sigma_r_km"] + x["sigma_v_km_s"]) for x in records])
    assert len(records) > 40
    assert np.mean(np.abs(ratios) < 3.0) >= 0.95
    # covariance mode has no truth, so no error
    cov = Capture()
    run(checked_scenario(COAST), "covariance", None, [cov])
    assert not any("estimation_error_r_km" in x for x in cov.records)
