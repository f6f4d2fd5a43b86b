"""Simulate mode (SIMUL) from .mis text: one actual world flown against the assumed filter.
Truth: the filter's statistics (NIS, NEES) against their chi-square bounds when the filter's
model is right; divergence when it is not; reproducibility from the seed."""

from __future__ import annotations

import numpy as np
import pytest
from scenario_runs import Capture

from mis.interpreter.run.execute import run
from mis.interpreter.frontend.session import check_text
from mis.interpreter.montecarlo.statistics import chi2_ppf

SCENARIO = '''mission "sim" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
  estimator kalman {{ extended {extended} }}
}}
station goldstone {{ lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }}
station madrid {{ lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 10 deg }}
station canberra {{ lat -35.4014 deg; lon 148.9817 deg; alt 0.7 km; min_elevation 10 deg }}
{world}
initial injection at T0 {{
  state cartesian ICRF Earth {{ r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s }}
  covariance diag({r0} km, {r0} km, {r0} km, {v0} m/s, {v0} m/s, {v0} m/s)
}}
measure dsn from T0 + 30 min to T0 + {hours} h every 10 min {{
  range goldstone {{ sigma {sr} m }}
  range_rate madrid {{ sigma {srr} mm/s }}
  range_rate canberra {{ sigma {srr} mm/s }}
}}
{events}
terminate at {stop}
'''


def simulate(seed: int, *, extended="true", world="", events="", hours=30, stop=None, scale=1.0, status="ok"):
    """One sample; `scale` multiplies the initial covariance's and the measurements' sigmas; the
    run must end with `status`."""
    text = SCENARIO.format(extended=extended, world=world, events=events, hours=hours,
                           stop=stop or f"T0 + {hours} h", r0=f"{scale:g}", v0=f"{scale:g}",
                           sr=f"{10 * scale:g}", srr=f"{scale:g}")
    checked = check_text(text)
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    rec = Capture()
    result = run(checked.loaded.scenario, "simulate", None, [rec], seed=seed)
    assert result.status == status, (result.status, result.failure, result.warnings)
    return result, rec


def test_a_right_filter_is_consistent_with_its_covariance():
    """NEES of the final estimation error over 8 samples against chi2(48)/8, and NIS per sample."""
    nees, nis = [], []
    for seed in range(8):
        result, _ = simulate(seed)
        nees.append(result.simulation["final"]["nees"])
        nis.append(result.simulation["nis"])
    mean_nees = float(np.mean(nees))
    lo, hi = chi2_ppf(0.005, 48) / 8, chi2_ppf(0.995, 48) / 8
    assert lo < mean_nees < hi, (mean_nees, lo, hi)
    for stats in nis:
        assert not stats["mean"] > 1.6, stats  # time-averaged NIS near 1 (each sample alone, loosely)
    assert np.mean([s["mean"] for s in nis]) == pytest.approx(1.0, abs=0.15)


def test_an_unmodelled_acceleration_makes_the_filter_diverge_and_says_when():
    result, rec = simulate(1, world="world actual { unmodeled_accel [5e-10, 0, 0] km/s^2 until T0 + 30 h }",
                           status="diverged")
    div = result.simulation["divergence"]
    assert div["diverged"] and div["start_utc"] > "2026-02-28T17" and div["max_abs_ratio"] > 3
    (warning,) = result.warnings  # a diverged filter is a result, with the epoch it began
    assert warning["utc"] == div["start_utc"] and div["start_utc"] in warning["message"]
    assert result.simulation["nis"]["mean_consistent"] is False
    hist = result.simulation["residual_ratio_histogram"]
    assert sum(row["count"] for row in hist["rows"]) == len(rec.residuals)


def test_the_same_seed_gives_the_same_sample_and_another_seed_another():
    a, ra = simulate(5, hours=6)
    b, rb = simulate(5, hours=6)
    c, _ = simulate(6, hours=6)
    assert [r["residual"] for r in ra.residuals] == [r["residual"] for r in rb.residuals]
    assert a.events[0]["actual"] == b.events[0]["actual"] != c.events[0]["actual"]


def test_quasi_linear_recentres_the_nominal_on_the_estimate_and_helps_the_linearised_filter():
    result, _ = simulate(2, extended="false", events="quasi_linear ql at T0 + 10 h", hours=24)
    plain, _ = simulate(2, extended="false", hours=24)
    ql = next(e for e in result.events if e["name"] == "ql")
    assert np.linalg.norm(ql["shift_km"]) > 1.0  # the estimate had moved away from the nominal
    # re-linearised about a better nominal, the filter's error is smaller than without (STEAP (6.14))
    assert result.simulation["final"]["nees"] < plain.simulation["final"]["nees"]


def test_linearised_filter_without_recentring_degrades_with_precise_data():
    """STEAP §6.4: with very precise data the linearised filter diverges (nonlinearity); the
    remedies are quasi-linear events or an extended filter."""
    result, _ = simulate(2, extended="false", hours=60, status="diverged")
    ext, _ = simulate(2, extended="true", hours=60)
    assert result.simulation["nis"]["mean"] > 3 * ext.simulation["nis"]["mean"]


# An unmodelled acceleration before tracking starts: its deviation is an injection error the
# filter's prior covers, carried on by the actual dynamics like any other state error.
KICK = "world actual { unmodeled_accel [1e-9, 0, 0] km/s^2 until T0 + 10 min }"


def test_nees_is_carried_unchanged_along_a_coast_without_data():
    """Truth: Φ maps the error and P alike, so NEES after the last measurement (T0 + 30 h) is the
    same at the Moon's SOI entry and 4 h before closest approach, for an actual trajectory
    that is a trajectory of the actual dynamics (the acceleration's ω is not left to drift)."""
    for seed in (0, 3):
        at = [simulate(seed, world=KICK, stop=stop)[0].simulation["final"]["nees"]
              for stop in ("T0 + 30 h", "soi_entry(Moon)", "closest_approach(Moon) - 4 h")]
        assert at == pytest.approx([at[0]] * 3, rel=0.02), (seed, at)


def test_nees_at_closest_approach_is_chi_square_where_the_errors_are_linear():
    """NEES at closest approach over 8 samples against chi2(48)/8, with sigmas 10x smaller than
    the other tests' (1 km, 1 m/s; 10 m, 1 mm/s): at those, the second-order terms of the
    ~3300 km flyby leave the linear covariance (NEES 1 to 490 at closest approach, where 4 h
    before it the same samples give 1.6 to 8.7; docs/language.md, `world`)."""
    runs = [simulate(seed, world=KICK, stop="closest_approach(Moon)", scale=0.1)[0] for seed in range(8)]
    nees = [r.simulation["final"]["nees"] for r in runs]
    lo, hi = chi2_ppf(0.005, 48) / 8, chi2_ppf(0.995, 48) / 8
    assert lo < float(np.mean(nees)) < hi, (nees, lo, hi)


def test_mis_run_of_a_diverging_filter_warns_with_the_epoch_and_exits_4(tmp_path):
    """A diverged filter is not a success (issue 14, finding 6): status "diverged" in summary.json,
    a warning naming the epoch where the residual ratios left their bounds, exit status 4
    (README, docs/output.md). Truth: the divergence flag (STEAP §6.4), whose first epoch is in the
    summary; an unmodelled 1e-7 km/s^2 the filter does not know drives it within hours."""
    import json

    from tests.interpreter.test_cli import mis

    text = SCENARIO.format(extended="true", world="world actual { unmodeled_accel [1e-7, 0, 0] km/s^2 "
                           "until T0 + 12 h }", events="", hours=12, stop="T0 + 12 h", r0="1", v0="1",
                           sr="10", srr="1")
    path = tmp_path / "div.mis"
    path.write_text(text.replace('mission "sim" {', 'mission "sim" {\n  mode simulate'))
    done = mis("run", str(path), "--out", str(tmp_path / "out"), "--seed", "1")
    assert done.returncode == 4, done.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    start = summary["simulation"]["divergence"]["start_utc"]
    assert summary["status"] == "diverged" and start is not None
    assert summary["warnings"][0]["utc"] == start
    assert f"warning: the filter diverged at {start}" in done.stderr
    assert "run ok" not in done.stderr


def test_a_monte_carlo_counts_and_warns_of_its_diverged_samples(tmp_path):
    """The diverged samples of a Monte Carlo are finished samples (status ok in samples.duckdb, with
    simulation.diverged) that the summary counts and warns of (docs/output.md)."""
    import json

    from tests.interpreter.test_cli import mis

    text = SCENARIO.format(extended="true", world="world actual { unmodeled_accel [1e-7, 0, 0] km/s^2 "
                           "until T0 + 12 h }", events="", hours=12, stop="T0 + 12 h", r0="1", v0="1",
                           sr="10", srr="1")
    path = tmp_path / "div.mis"
    path.write_text(text)
    done = mis("run", str(path), "--mode", "montecarlo", "--samples", "2", "--workers", "1",
               "--out", str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["montecarlo"]["diverged"] == 2 and summary["montecarlo"]["failures"] == 0
    assert [w["code"] for w in summary["warnings"]] == ["diverged"]
    assert "warning: the filter diverged in 2 of 2 samples" in done.stderr
