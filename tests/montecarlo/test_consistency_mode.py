"""Consistency mode through `mis run --mode consistency`: covariance mode against a Monte Carlo of the
same file, per event and quantity, with the sampling interval of each ratio and a verdict. Truth: the
samples in OUT/samples.duckdb (their σ and means recomputed here, the intervals from scipy.stats), and
for the shipped RAE-B pair the agreement issue 14 asks for (B-plane σ within 15 %, statistical ΔV
within 10 % at 400 samples)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from mis.interpreter.montecarlo.executor import read_store

MIS = Path(sys.executable).parent / "mis"
ROOT = Path(__file__).resolve().parents[2]

SCENARIO = '''mission "consistency" {
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody { bodies [Earth, Moon, Sun] }
  estimator kalman { extended true }
}
station goldstone { lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }
station madrid { lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 10 deg }
initial injection at T0 {
  state cartesian ICRF Earth { r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s }
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}
measure dsn from T0 + 30 min to T0 + 10 h every 20 min {
  range goldstone { sigma 10 m }
  range_rate madrid { sigma 10 mm/s }
}
midcourse mc1 at T0 + 12 h {
  law b_plane_2
  target Moon
  execution { proportional 1 %; pointing 0.5 deg }
}
predict arrival at soi_entry(Moon)
terminate at T0 + 80 h
'''


def mis(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, timeout=900)


def _sample_events(out: Path, name: str) -> list[dict]:
    rows = [r for r in read_store(out)[1] if r["status"] == "ok"]
    return [next(e for e in r["events"] if e["name"] == name) for r in rows]


def test_consistency_mode_compares_covariance_with_its_samples(tmp_path):
    path = tmp_path / "c.mis"
    path.write_text(SCENARIO)
    out = tmp_path / "out"
    r = mis("run", str(path), "--mode", "consistency", "--samples", "12", "--workers", "2", "--seed", "3",
            "--out", str(out))
    summary = json.loads((out / "summary.json").read_text())
    block = summary["consistency"]
    assert r.returncode == (5 if block["verdict"] == "disagree" else 0), r.stderr
    assert summary["mode"] == "consistency" and summary["montecarlo"]["samples"] == 12
    assert "verdict:" in r.stdout and "bplane_delivery_error.sigma_bdt_km" in r.stdout
    # covariance mode's numbers are the run's own events
    arrival = next(e for e in summary["events"] if e["name"] == "arrival")["bplane"]
    mc1 = next(e for e in summary["events"] if e["name"] == "mc1")
    rows = block["events"]
    # a σ row: the samples' σ of actual − nominal over covariance's, with the χ²(n−1) interval
    row = rows["arrival"]["bplane_delivery_error.sigma_bdt_km"]
    err = np.array([e["bplane_delivery_error"]["bdt_km"] for e in _sample_events(out, "arrival")])
    n = err.size
    assert row["n"] == n == 12 and row["covariance"] == arrival["sigma_bdt_km"]
    assert row["montecarlo"] == pytest.approx(err.std(ddof=1), rel=1e-12)
    ratio = err.std(ddof=1) / arrival["sigma_bdt_km"]
    lo = ratio * math.sqrt((n - 1) / chi2.ppf(0.975, n - 1))
    hi = ratio * math.sqrt((n - 1) / chi2.ppf(0.025, n - 1))
    assert row["ratio"] == pytest.approx(ratio, rel=1e-12) and row["ci"] == pytest.approx([lo, hi], rel=1e-12)
    # a mean row: the sample mean |ΔV| over Hoffman–Young's statistical ΔV
    dv = np.array([e["dv_m_s"] for e in _sample_events(out, "mc1")])
    mean = rows["mc1"]["dv_m_s.mean"]
    assert mean["covariance"] == mc1["dv_stat_m_s"]
    assert mean["montecarlo"] == pytest.approx(dv.mean(), rel=1e-12)
    assert mean["ci"][0] < mean["ratio"] < mean["ci"][1]
    checked = [x for rs in rows.values() for x in rs.values() if x["checked"]]
    assert {x["verdict"] for x in checked} <= {"agree", "close", "inconclusive", "disagree"}
    assert rows["arrival"]["bplane_actual.sigma_ltof_s"]["verdict"] == "shown"


def test_consistency_mode_needs_the_initial_covariance(tmp_path):
    path = tmp_path / "c.mis"
    path.write_text(SCENARIO.replace("  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)\n", ""))
    r = mis("run", str(path), "--mode", "consistency", "--out", str(tmp_path / "out"))
    assert r.returncode == 1 and "consistency mode needs the initial covariance of 'injection'" in r.stderr
    assert r.stderr.count("needs the initial covariance") == 1 and "Traceback" not in r.stderr
    assert "c.mis:8:1: error:" in r.stderr


def _flown(path: Path) -> str:
    """A scenario's text from its first declaration after `mission`, without comments and without
    its `montecarlo` block."""
    lines = [ln.split("#")[0].rstrip() for ln in path.read_text().splitlines()]
    text = "\n".join(ln for ln in lines if ln)
    text = text[text.index("spacecraft"):]
    if "montecarlo {" in text:
        start = text.index("montecarlo {")
        depth, i = 0, start
        while True:
            depth += {"{": 1, "}": -1}.get(text[i], 0)
            if text[i] == "}" and depth == 0:
                break
            i += 1
        text = text[:start] + text[i + 1:]
    return "\n".join(ln for ln in text.splitlines() if ln.strip())


@pytest.mark.slow
def test_shipped_raeb_covariance_and_montecarlo_agree(tmp_path):
    """The shipped RAE-B pair (raeb_montecarlo.mis: raeb_covariance.mis with its montecarlo block) at
    400 samples: at `arrival` the B-plane σ of the actual trajectories and of their errors from the
    nominal within 15 % of covariance mode's, and at mc1 and mc2 the mean |ΔV| within 10 % of the
    statistical ΔV. Before issue 14's fixes: σ B·T 58 km against 5.7 km, σ LTOF 161 s against 3.2 s,
    mc2's mean |ΔV| 1.10x."""
    scenario = ROOT / "scenarios" / "raeb" / "raeb_montecarlo.mis"
    covariance = ROOT / "scenarios" / "raeb" / "raeb_covariance.mis"
    assert _flown(scenario) == _flown(covariance)  # the pair flies one scenario
    out = tmp_path / "out"
    r = mis("run", str(scenario), "--mode", "consistency", "--samples", "400", "--workers", "2",
            "--out", str(out))
    block = json.loads((out / "summary.json").read_text())["consistency"]
    assert r.returncode in (0, 5), r.stderr
    assert block["ok"] == block["samples"] == 400
    arrival = block["events"]["arrival"]
    for key in ("bplane_actual.sigma_bdt_km", "bplane_actual.sigma_bdr_km", "bplane_delivery_error.sigma_bdt_km",
                "bplane_delivery_error.sigma_bdr_km", "bplane_delivery_error.sigma_ltof_s"):
        assert abs(arrival[key]["ratio"] - 1.0) <= 0.15, (key, arrival[key])
    for name in ("mc1", "mc2"):
        row = block["events"][name]["dv_m_s.mean"]
        assert abs(row["ratio"] - 1.0) <= 0.10, (name, row)
