"""`law fixed_angle` (NASA TN D-6461's fixed-angle onboard midcourse) from .mis text. Truth: the
flown n-body perilune radius of a dispersed coast, uncorrected, with the fixed-angle ΔV and with
the exact fixed-time-of-arrival correction (stdlib.guidance.fta_policy, computed here from the
propagator's STM: the law's upper bound of accuracy); the first-order perilune error the
calibration predicts; the range at the fix flown forward; SIMUL's perfect-knowledge FTA ΔV."""

from __future__ import annotations

import numpy as np
import pytest
from scenario_runs import run_text

from mis.interpreter.run.execute import environment, make_propagator_for
from mis.interpreter.frontend.session import check_text
from mis.stdlib import injection
from mis.stdlib.guidance import fta_policy
from mis.stdlib.propagators.base import EventSpec

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

H = 3600.0
HEADER = '''mission "fixed angle" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun]; rtol 1e-11; atol 1e-11 }}
}}
spacecraft probe {{ mass 500 kg }}
initial injection at T0 {{
  state injection ICRF Earth {{
    r 6578.14 km; ra 0.834773234 deg; dec -1.298894871 deg
    v 10.9224602821 km/s; fpa 0 deg; azimuth 118.472866023 deg
  }}
  {covariance}
}}
{events}
terminate arrival at closest_approach(Moon)
'''
MC = '''midcourse mc1 at T0 + 10 h {{
  law fixed_angle {{ fix_time {fix}; {extra} }}
  target Moon
}}'''
DISPERSIONS = [(2.0, -1.0, 1.5), (-3.0, 2.0, 0.5), (-1.0, -2.0, -2.0)]  # m/s at injection (TN: ~3 m/s)


def text(events: str, covariance: str = "") -> str:
    return HEADER.format(events=events, covariance=covariance)


def fixed_angle(fix: str = "9.5 h", extra: str = "samples 100") -> str:
    return MC.format(fix=fix, extra=extra)


def disperse(dv) -> str:
    return "maneuver injection_error at T0 + 1 s {{ dv [{}, {}, {}] m/s }}\n".format(*dv)


def event(result, name: str = "mc1") -> dict:
    return next(e for e in result.events if e["name"] == name)


def rp(result) -> float:
    el = result.final["elements"]
    assert el["center"] == "Moon"
    return el["rp_km"]


@pytest.fixture(scope="module")
def world():
    """The propagator, the injection state and the nominal's epochs, outside the runner."""
    s = check_text(text("")).loaded.scenario
    env = environment(s)
    prop = make_propagator_for(s)(env)
    st = s.events[0].state
    x0 = injection.injection_to_cartesian(injection.Injection(st.r, st.dec, st.ra, st.v, st.fpa, st.azimuth))
    t0 = s.mission.epoch.et
    ca = prop.propagate(t0, x0, t0 + 10 * 86400.0,
                        events=[EventSpec("closest_approach", "Moon", terminal=True)])
    return prop, x0, t0, ca.t1


@pytest.fixture(scope="module")
def nominal_rp() -> float:
    return rp(run_text(text("")))


def flown_to(world, dv, t: float) -> np.ndarray:
    """The dispersed coast's state at t (the dispersion one second after injection)."""
    prop, x0, t0, _ = world
    x1 = prop.propagate(t0, x0, t0 + 1.0).x1.copy()
    x1[3:] += np.asarray(dv) * 1e-3
    return prop.propagate(t0 + 1.0, x1, t).x1


def test_on_the_nominal_the_range_deviation_is_zero_and_the_law_fires_its_intercept(nominal_rp):
    result = run_text(text(fixed_angle()))
    mc1 = event(result)
    assert abs(mc1["dr_km"]) < 1e-5 and mc1["dv_exact_m_s"] < 1e-6
    # on the nominal g(0) u: the faired line's intercept, a few cm/s
    assert mc1["dv_m_s"] == pytest.approx(abs(mc1["calibration"]["gain_at_zero_m_s"]), abs=1e-6)
    assert mc1["dv_m_s"] < 0.2
    assert rp(result) - nominal_rp == pytest.approx(mc1["predicted"]["perilune_error_km"], abs=0.5)


@pytest.mark.parametrize("dv", DISPERSIONS)
def test_fixed_angle_correction_leaves_the_perilune_error_the_calibration_predicts(dv, world, nominal_rp):
    uncorrected = rp(run_text(text(disperse(dv)))) - nominal_rp
    result = run_text(text(disperse(dv) + fixed_angle()))
    mc1 = event(result)
    corrected = rp(result) - nominal_rp
    # the range deviation at the fix is the dispersed coast's, flown forward outside the runner
    prop, x0, t0, _ = world
    r_fix_nominal = np.linalg.norm(prop.propagate(t0, x0, t0 + 9.5 * H).x1[:3])
    r_fix = np.linalg.norm(flown_to(world, dv, t0 + 9.5 * H)[:3])
    assert mc1["dr_km"] == pytest.approx(r_fix - r_fix_nominal, abs=1e-5)
    assert mc1["dv_m_s"] == pytest.approx(abs(mc1["gain_m_s"]), rel=1e-12) and not mc1["extrapolated"]
    assert abs(uncorrected) > 500.0  # measured: 823-2732 km
    assert abs(corrected) < abs(uncorrected) / 10.0  # measured: 22-29 x smaller
    assert corrected == pytest.approx(mc1["predicted"]["perilune_error_km"], rel=0.03, abs=1.0)


@pytest.mark.parametrize("dv", DISPERSIONS[:2])
def test_the_exact_fta_correction_bounds_the_fixed_angle_accuracy(dv, world, nominal_rp):
    prop, x0, t0, t_ca = world
    t_f = t0 + 10 * H
    x_n = prop.propagate(t0 + 9.5 * H, prop.propagate(t0, x0, t0 + 9.5 * H).x1, t_f).x1
    gamma = fta_policy(prop.propagate(t_f, x_n, t_ca, stm=True).stm).gamma  # STEAP (7.28), TN eq. (2)
    exact = gamma @ (flown_to(world, dv, t_f) - x_n)
    result = run_text(text(disperse(dv) + fixed_angle()))
    mc1 = event(result)
    assert np.array(mc1["dv_exact_km_s"]) == pytest.approx(exact, abs=1e-9)
    fired = "maneuver exact at T0 + 10 h {{ dv [{!r}, {!r}, {!r}] km/s }}".format(*map(float, exact))
    exact_error = rp(run_text(text(disperse(dv) + fired))) - nominal_rp
    fixed_error = rp(result) - nominal_rp
    # measured: 0.70 and 0.66 km against 64 and 117 km
    assert abs(exact_error) < 2.0 and abs(exact_error) < abs(fixed_error) / 10.0


def test_the_ensemble_flown_shows_the_reduction_and_the_strong_range_correlation():
    mc1 = event(run_text(text(disperse(DISPERSIONS[0]) + fixed_angle())))
    cal, rms = mc1["calibration"], mc1["ensemble"]["perilune_error_rms_km"]
    assert cal["correlation"] > 0.99  # TN fig. 1: "strong correlation between first midcourse ΔV and Δr"
    assert rms["fixed_angle"] < 0.1 * rms["uncorrected"]  # measured: 162 km vs 4835 km
    assert rms["exact_fta"] < 0.1 * rms["fixed_angle"]  # measured: 3.6 km
    miss = mc1["predicted"]["aim_miss_km"]
    assert miss["fixed_angle"] < 0.2 * miss["uncorrected"]


def test_the_calibration_is_fixed_by_the_law_seed():
    a = event(run_text(text(fixed_angle(extra="samples 30; seed 4"))))["calibration"]
    b = event(run_text(text(fixed_angle(extra="samples 30; seed 4"))))["calibration"]
    c = event(run_text(text(fixed_angle(extra="samples 30; seed 5"))))["calibration"]
    assert a == b and a["coefficients_m_s"] != c["coefficients_m_s"]


COVARIANCE = "covariance diag(3 km, 3 km, 3 km, 3 m/s, 3 m/s, 3 m/s)"


def test_simulate_mode_measures_the_actual_range_with_noise():
    source = text(fixed_angle(extra="samples 50; range_sigma 22 km; dispersion covariance"), COVARIANCE)
    first, again, other = (event(run_text(source, "simulate", seed)) for seed in (3, 3, 4))
    assert first["range_noise_km"] != 0.0 and first["range_noise_km"] != other["range_noise_km"]
    assert first["dv_km_s"] == again["dv_km_s"] and first["range_noise_km"] == again["range_noise_km"]
    assert first["dr_km"] == pytest.approx(first["range_measured_km"] - first["range_nominal_km"], abs=1e-9)
    # the exact FTA of the actual deviation is SIMUL's perfect-knowledge ΔV (FTA policy, guidance.py)
    assert first["dv_exact_m_s"] == pytest.approx(first["dv_perfect_m_s"], rel=1e-6)
    assert first["calibration"] == other["calibration"]  # the preflight tables do not depend on the sample


def test_covariance_mode_reports_the_fta_statistics():
    mc1 = event(run_text(text(fixed_angle(extra="samples 30"), COVARIANCE), "covariance"))
    assert mc1["policy_linear"] == "fta" and abs(mc1["dr_km"]) < 1e-5


@pytest.mark.parametrize(("events", "message"), [
    (fixed_angle(fix="11 h"), "position fix"),
    ("maneuver trim at T0 + 9.75 h { dv [0, 0, 1] m/s }\n" + fixed_angle(), "changed the velocity"),
    (fixed_angle(extra="dispersion covariance"), "needs the covariance"),
    (fixed_angle(extra="aim time"), "aim_time"),
    (fixed_angle(extra="aim time; aim_time 5 h"), "aim point"),
])
def test_an_impossible_fix_or_aim_is_a_reported_failure(events, message):
    result = run_text(text(events), ok=False)
    assert result.status == "failed" and result.failure["event"] == "mc1"
    assert message in result.failure["message"]


def test_a_missing_or_misspelt_parameter_is_a_positioned_diagnostic():
    source = text(MC.format(fix="9.5 h", extra="sample 10").replace("fix_time 9.5 h; ", ""))
    errors = [d for d in check_text(source).diagnostics if d.severity == "error"]
    assert errors and all(d.span is not None for d in errors)
    said = " ".join(d.message + " ".join(d.hints) for d in errors)
    assert "fix_time" in said and "sample" in said
