"""Monte Carlo mode through `mis run`: statistics in summary.json, identical results whatever the
worker count (and on a Dask cluster), a resumed run equal to an uninterrupted one, and the
sample statistics of the estimation error against the filter's covariance."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mis.interpreter.montecarlo.executor import read_store
from mis.interpreter.montecarlo.statistics import chi2_ppf

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

MIS = Path(sys.executable).parent / "mis"

SCENARIO = '''mission "mc" {
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody { bodies [Earth, Moon, Sun] }
  estimator kalman { extended true }
  mode montecarlo
}
station goldstone { lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }
station madrid { lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 10 deg }
initial injection at T0 {
  state cartesian ICRF Earth { r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s }
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}
measure dsn from T0 + 30 min to T0 + 8 h every 20 min {
  range goldstone { sigma 10 m }
  range_rate madrid { sigma 1 mm/s }
}
maneuver tcm at T0 + 8 h { dv [2, 0, 0] m/s }
terminate at T0 + 9 h
montecarlo {
  samples 16
  seed 11
  criterion bounded { path "final.elements.r_km"; min 1000; max 1000000 }
}
'''


def mis(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("mc") / "mc.mis"
    path.write_text(SCENARIO)
    return path


def _samples(out: Path) -> list[dict]:
    return [r for r in read_store(out)[1]]


def test_statistics_and_success_land_in_the_summary(scenario, tmp_path):
    r = mis("run", str(scenario), "--out", str(tmp_path), "--workers", "2")
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["mode"] == "montecarlo" and summary["status"] == "ok"
    m = summary["montecarlo"]
    assert m["samples"] == 16 and m["seed"] == 11 and m["failures"] == 0
    assert m["success"]["all"]["probability"] == 1.0
    tcm = m["events"]["tcm"]["dv_m_s"]
    assert tcm["mean"] == pytest.approx(2.0) and tcm["sigma"] == pytest.approx(0.0, abs=1e-9)
    # the nominal run's events are there too
    assert [e["name"] for e in summary["events"]] == ["injection", "tcm", "terminate"]


def test_results_are_identical_for_one_and_two_workers_and_a_dask_cluster(scenario, tmp_path):
    from distributed import LocalCluster

    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert mis("run", str(scenario), "--out", str(a), "--workers", "1", "--samples", "6").returncode == 0
    assert mis("run", str(scenario), "--out", str(b), "--workers", "2", "--samples", "6").returncode == 0
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        r = mis("run", str(scenario), "--out", str(c), "--scheduler", cluster.scheduler_address, "--samples", "6")
        assert r.returncode == 0, r.stderr
    sa, sb, sc = _samples(a), _samples(b), _samples(c)
    assert sa == sb == sc and len(sa) == 6


def test_a_resumed_run_equals_an_uninterrupted_one(scenario, tmp_path):
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert mis("run", str(scenario), "--out", str(whole), "--samples", "8", "--workers", "1").returncode == 0
    assert mis("run", str(scenario), "--out", str(part), "--samples", "3", "--workers", "1").returncode == 0
    r = mis("run", str(scenario), "--out", str(part), "--samples", "8", "--workers", "1", "--resume")
    assert r.returncode == 0, r.stderr
    assert _samples(part) == _samples(whole)
    assert json.loads((part / "summary.json").read_text())["montecarlo"]["reused"] == 3


def test_the_sample_estimation_error_agrees_with_the_filter_covariance(scenario, tmp_path):
    """With actual = assumed, NEES of the final estimation error over the samples is chi2(6 N)/N."""
    assert mis("run", str(scenario), "--out", str(tmp_path), "--samples", "16", "--workers", "2").returncode == 0
    nees = [s["simulation"]["nees_final"] for s in _samples(tmp_path)]
    n = len(nees)
    assert chi2_ppf(0.001, 6 * n) / n < np.mean(nees) < chi2_ppf(0.999, 6 * n) / n


def test_bad_monte_carlo_input_is_a_clear_error(scenario, tmp_path):
    r = mis("run", str(scenario), "--out", str(tmp_path / "z"), "--samples", "0")
    assert r.returncode == 2 and "--samples must be a positive number" in r.stderr
    r = mis("run", str(scenario), "--out", str(tmp_path / "y"), "--scheduler", "tcp://127.0.0.1:9", "--samples", "2")
    assert r.returncode == 1 and "cannot reach the Dask scheduler" in r.stderr
    assert not (tmp_path / "y" / "samples.duckdb").exists()


def test_an_eigen_event_is_skipped_up_front_and_reported_skipped(tmp_path):
    """Issue 14, finding 7: a Monte Carlo of a scenario with an `eigen` event used to fail after all
    its samples ("eigen 'e' needs covariance mode", exit 3). The run says before it starts that
    the event is skipped (a positioned warning), finishes ok, and reports the event as skipped.
    Truth: the samples are all ok (0 failures) and the event is in the summary with the reason."""
    path = tmp_path / "eig.mis"
    path.write_text(SCENARIO.replace("maneuver tcm at T0 + 8 h", "eigen ell at T0 + 3 h\nmaneuver tcm at T0 + 8 h"))
    r = mis("run", str(path), "--out", str(tmp_path / "o"), "--samples", "4", "--workers", "1")
    assert r.returncode == 0, r.stderr
    assert f"{path}:17:1: warning: skipped in montecarlo mode: eigen 'ell'" in r.stderr
    assert r.stderr.index("warning: skipped") < r.stderr.index("montecarlo run ok")
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["montecarlo"]["failures"] == 0
    (ell,) = [e for e in summary["events"] if e["name"] == "ell"]
    assert "covariance or simulate mode" in ell["skipped"]
    assert [w["code"] for w in summary["warnings"]] == ["skipped"]
