"""Generalized covariance (STEAP ch. 8) of covariance mode with a `world actual`, from .mis text.
Truth: with the actual world equal to the assumed one it is the ordinary covariance; otherwise the
actual mean and second moment of the final estimation error are those of a Monte Carlo of simulate
mode (the same actual world flown against the same filter), within sampling bounds; and what it
cannot take is refused with a message."""

from __future__ import annotations

import numpy as np
import pytest
from scenario_runs import TRACKED_COAST as COAST
from scenario_runs import checked_scenario, covariance_run

from mis.interpreter.run.execute import run
from mis.interpreter.run.runner import unsupported
from mis.interpreter.frontend.session import check_text
from mis.interpreter.montecarlo.statistics import chi2_ppf

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

# A translunar coast tracked for 8 h. Injection errors of 0.1 km and 0.1 m/s keep the linearised
# filter of simulate mode (its default, not extended) in the linear regime the theory describes
# (with 1 km, 1 m/s the thin directions of P see second-order terms: NEES 10 over 200 samples).

# Tutorial 6 with every partition, assumed dynamic noise, a midcourse with execution errors, a
# prediction and an eigen event: each step of the generalized covariance is exercised.
RICH = '''mission "rich" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
  estimator {estimator}
}}
spacecraft probe {{ mass 500 kg; engine main {{ isp 300 s; thrust 400 N }} }}
{world}
world assumed {{ dynamic_noise [1e-20, 1e-20, 1e-20] km^2/s^4 }}
body Moon {{ gm_sigma 1e-3 km^3/s^2 consider }}
body Earth {{ gm_sigma 1e-3 km^3/s^2 solve_for }}
station goldstone {{ lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }}
station madrid {{ lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 10 deg }}
station canberra {{ lat -35.4014 deg; lon 148.9817 deg; alt 0.7 km; min_elevation 10 deg }}
initial injection at T0 {{
  state cartesian ICRF Earth {{
    r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s
  }}
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}}
measure dsn from T0 + 30 min to T0 + 20 h every 20 min {{
  range goldstone {{ sigma 10 m; bias 5 m solve_for }}
  range_rate madrid {{ sigma 1 mm/s; bias 1 mm/s consider }}
  range_rate canberra {{ sigma 1 mm/s }}
}}
midcourse mc1 at T0 + 20 h {{
  law minimum_fuel
  target Moon {{ r_ca 3000 km; inclination 150 deg }}
  pole equator
  engine main
  execution {{ proportional 1 %; pointing 0.5 deg; resolution 0.05 m/s uniform }}
}}
predict p at T0 + 25 h {{ to soi_entry(Moon) }}
eigen e1 at T0 + 26 h
terminate stop at T0 + 30 h
'''


@pytest.mark.parametrize("estimator", ["kalman", "kalman { square_root false }", "wls_consider"])
@pytest.mark.parametrize("world", [
    "world actual { }",
    "world actual { gm_scale Moon 1; initial_covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s) }"])
def test_actual_equal_to_assumed_gives_the_ordinary_covariance_and_zero_mean(estimator, world):
    result, records = covariance_run(checked_scenario(RICH.format(estimator=estimator, world=world)))
    assert len(records) > 50
    for r in records:
        p, p_actual = np.array(r["P"]), np.array(r["P_actual"])
        assert np.max(np.abs(p_actual - p)) <= 1e-12 * np.max(np.abs(p))
        assert np.max(np.abs(r["mean_actual"])) < 1e-15
        assert r["sigma_actual_r_km"] == pytest.approx(r["sigma_r_km"], rel=1e-12)
    events = {e["name"]: e for e in result.events}
    assert events["mc1"]["actual"]["dv_stat_m_s"] == pytest.approx(events["mc1"]["dv_stat_m_s"], rel=1e-12)
    for name in ("p", "stop"):
        c = events[name]["covariance"]
        assert c["actual"]["sigma_r_km"] == pytest.approx(c["sigma_r_km"], rel=1e-10)
        assert c["actual"]["mean_r_km"] == pytest.approx([0, 0, 0], abs=1e-15)
    bp = events["p"]["bplane"]
    assert bp["actual"]["sigma_bdt_km"] == pytest.approx(bp["sigma_bdt_km"])
    assert bp["actual"]["mean_bdt_km"] == 0.0
    assert events["e1"]["actual"]["position_km"]["sigma"] == pytest.approx(
        events["e1"]["knowledge"]["position_km"]["sigma"], rel=1e-10)
    assert result.navigation["actual"]["actual"]["sigma_v_km_s"] == pytest.approx(
        result.navigation["actual"]["assumed"]["sigma_v_km_s"], rel=1e-12)


def final_errors(s, n: int) -> np.ndarray:
    out = []
    for seed in range(n):
        result = run(s, "simulate", None, [], seed=seed)
        # a filter whose assumed noise is half the actual is flagged diverged (its residual ratios leave
        # their bounds): a result of the run, whose estimation errors this test still compares
        assert result.status in ("ok", "diverged"), result.failure
        e = result.simulation["final"]["estimation_error"]
        out.append(e["r_km"] + e["v_km_s"])
    return np.array(out)


SAMPLES = 200


@pytest.mark.parametrize("case, world, bias", [
    ("actual noise 2x the assumed", "world actual { noise_scale 2 }", ""),
    ("unmodeled acceleration", "world actual { unmodeled_accel [2e-9, -1e-9, 1e-9] km/s^2 from T0 + 1 h "
     "until T0 + 6 h }", ""),
    ("Earth GM scale", "world actual { gm_scale Earth 1.00002 }", ""),
    ("a bias the filter ignores", "world actual { }", "; bias 10 mm/s ignore"),
])
def test_actual_mean_and_second_moment_match_a_monte_carlo_of_simulate_mode(case, world, bias):
    """Over SAMPLES seeds: the sample mean against mean_actual (n d^T C^-1 d ~ chi2(6)); the mean NEES
    about mean_actual with C = P_actual - mean mean^T against chi2(6n)/n; each variance against
    chi2(n-1)/(n-1) (0.999 two-sided bounds). The same samples reject the ordinary P_K (zero mean)."""
    s = checked_scenario(COAST.format(world=world, bias=bias))
    _, records = covariance_run(s)
    last = records[-1]
    p_actual, mean, p_k = np.array(last["P_actual"]), np.array(last["mean_actual"]), np.array(last["P"])
    c = p_actual - np.outer(mean, mean)
    x = final_errors(s, SAMPLES)
    n = len(x)
    d = x.mean(axis=0) - mean
    assert n * d @ np.linalg.solve(c, d) < chi2_ppf(0.999, 6), (case, x.mean(axis=0), mean)
    nees = float(np.mean(np.einsum("ij,ij->i", x - mean, np.linalg.solve(c, (x - mean).T).T)))
    lo, hi = chi2_ppf(0.0005, 6 * n) / n, chi2_ppf(0.9995, 6 * n) / n
    assert lo < nees < hi, (case, nees, lo, hi)
    ratio = np.var(x, axis=0, ddof=1) / np.diag(c)
    assert np.all(chi2_ppf(0.0005, n - 1) / (n - 1) < ratio), (case, ratio)
    assert np.all(ratio < chi2_ppf(0.9995, n - 1) / (n - 1)), (case, ratio)
    nees_assumed = float(np.mean(np.einsum("ij,ij->i", x, np.linalg.solve(p_k, x.T).T)))
    assert nees_assumed > 1.3 * hi, (case, nees_assumed)  # the filter's own covariance does not hold


def test_a_world_actual_generalized_covariance_cannot_use_is_refused_with_a_message():
    late = "world actual { unmodeled_accel [1e-9, 0, 0] km/s^2 until closest_approach(Moon) }"
    s = checked_scenario(COAST.format(world=late, bias=""))
    found = unsupported(s, "covariance")
    assert len(found) == 1 and "`until closest_approach(Moon)`" in found[0].message
    assert found[0].span.line == 8  # the world's statement
    result = run(s, "covariance", None, [])  # run without the check: a failed result, not a traceback
    assert result.status == "failed" and "unmodeled_accel" in result.failure["message"]
    assert unsupported(s, "simulate") == []

    singular = ("world actual { initial_covariance { sigma_r 1 km; sigma_v 1 m/s; correlation "
                "[[1, 0.9, -0.9, 0, 0, 0], [0.9, 1, 0.9, 0, 0, 0], [-0.9, 0.9, 1, 0, 0, 0], "
                "[0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0], [0, 0, 0, 0, 0, 1]] } }")
    # refused at check time now, where it is written (issue 20), not by the run
    errors = [d for d in check_text(COAST.format(world=singular, bias="")).diagnostics if d.severity == "error"]
    assert [(e.message.split(":")[0], e.span.line) for e in errors] == [
        ("the correlation matrix is not positive semi-definite", 8)]

    text = RICH.format(estimator="kalman", world="world actual { }").replace(
        "  law minimum_fuel\n", "  law b_plane_2\n  aimpoint biased { impact_probability 1e-3 }\n", 1)
    found = unsupported(checked_scenario(text), "covariance")
    assert [d.message for d in found] == [
        "covariance mode with `world actual`: midcourse 'mc1' has an aimpoint, which the generalized "
        "covariance does not cover (STEAP GENGID: every GUIDM option but the biased aimpoint)"]


def test_noise_scale_outside_the_actual_world_is_a_positioned_error():
    """The assumed noise is each measurement's own sigma: a noise_scale there would do nothing."""
    source = COAST.format(world="world assumed { noise_scale 2 }", bias="")
    errors = [d for d in check_text(source).diagnostics if d.severity == "error"]
    assert [(e.message, e.span.line) for e in errors] == [
        ("noise_scale belongs to `world actual` (the assumed noise is each measurement's sigma)", 8)]
    assert [d.severity for d in check_text(COAST.format(world="world actual { noise_scale 2 }", bias="")).diagnostics
            if d.severity == "error"] == []
