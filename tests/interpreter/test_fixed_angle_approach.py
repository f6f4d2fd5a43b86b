"""`law fixed_angle_approach` (NASA TN D-6461's approach guidance, fixed-angle-guidance.md §4) from .mis
text. Truth: on a two-body hyperbola about the Moon (the digest's test case, `propagator conic`), the
closed-form approach ΔV [A3]-[A4] of the vehicle's own conic, computed here by Kepler's equation outside
the runner, and D = -s . (r_a - r_n) [A1]; the flown perilune; to first order the perilune error the
calibration leaves (r_p - r_p(D)) and its scatter; on the n-body translunar case, the flown perilune
after the fixed-angle midcourse, after the approach maneuver and after the K-ratio second correction
[A6]; [M9] for the fold."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scenario_runs import run_text

from mis.interpreter.run.execute import environment, run_montecarlo
from mis.interpreter.montecarlo.executor import read_store
from mis.interpreter.frontend.session import check_text
from mis.stdlib import fixed_angle
from mis.stdlib.conics import Elements, keplerian_to_cartesian
from mis.stdlib.kepler import kepler_step

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

H = 3600.0
R_PN = 1900.0  # the digest's test hyperbola (§4.4): r_p 1900 km, V_inf 0.85 km/s
T_MANEUVER = 35.4 * H  # from the initial state 50 h before perilune: T_p = 14.6 h

TWO_BODY = '''mission "two-body approach" {{
  epoch 2026-03-01T00:00:00 UTC
  propagator conic {{ center Moon }}
}}
spacecraft probe {{ mass 500 kg }}
star s1 {{ ra {ra!r} deg; dec {dec!r} deg }}
initial arrival at T0 {{
  state cartesian ICRF Moon {{ r {r}; v {v} }}
  {covariance}
}}
maneuver kick at T0 {{ dv {kick} }}
midcourse ap1 at T0 + 35.4 h {{
  law fixed_angle_approach {{ star s1; {law} }}
  target Moon{target}
}}
terminate at closest_approach(Moon)
'''

TRANSLUNAR = '''mission "approach guidance" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun]; rtol 1e-11; atol 1e-11 }}
}}
spacecraft probe {{ mass 500 kg }}
star arcturus {{ ra 213.915 deg; dec 19.1825 deg }}
initial injection at T0 {{
  state injection ICRF Earth {{
    r 6578.14 km; ra 0.834773234 deg; dec -1.298894871 deg
    v 10.9224602821 km/s; fpa 0 deg; azimuth 118.472866023 deg
  }}
  covariance diag(3 km, 3 km, 3 km, 3 m/s, 3 m/s, 3 m/s)
}}
maneuver injection_error at T0 + 1 s {{ dv [{}, {}, {}] m/s }}
midcourse mc1 at T0 + 10 h {{
  law fixed_angle {{ fix_time 9.5 h; samples 100 }}
  target Moon
}}
{events}
terminate arrival at {end}
'''
AP1 = '''midcourse ap1 at closest_approach(Moon) - 14.6 h {{
  law fixed_angle_approach {{ star arcturus; dispersion midcourse; {extra} }}
  target Moon
}}
'''
AP2 = '''midcourse ap2 at closest_approach(Moon) - 4.6 h {
  law fixed_angle_approach { star arcturus; correction second; measure_range true }
  target Moon
}
'''
DISPERSIONS = [(2.0, -1.0, 1.5), (-3.0, 2.0, 0.5), (-1.0, -2.0, -2.0)]  # m/s at injection (TN: ~3 m/s)
KICKS = [(-0.89, -0.45, -0.99), (-0.62, 0.49, 0.36), (0.7, -1.34, -0.46)]  # m/s, 50 h before perilune


def rms(v) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def vec(x, unit: str) -> str:
    return "[" + ", ".join(repr(float(c)) for c in x) + f"] {unit}"


def event(result, name: str = "ap1") -> dict:
    return next(e for e in result.events if e["name"] == name)


@pytest.fixture(scope="module")
def mu() -> float:
    return environment(check_text(translunar("")).loaded.scenario).gm("Moon")


@pytest.fixture(scope="module")
def hyperbola(mu):
    """The digest's hyperbola 50 h before perilune, turned so that its velocity normal at T0 (in the plane)
    is the x axis: an initial covariance in vx alone then disperses the members along one line."""
    a = -mu / 0.85**2
    x_p = keplerian_to_cartesian(Elements(a, 1.0 - R_PN / a, 0.3, 0.2, 0.5, 0.0), mu)
    x0 = np.concatenate(kepler_step(mu, x_p[:3], x_p[3:], -50.0 * H))
    u = fixed_angle.approach_direction(x0, math.pi / 2)
    w = np.cross(x0[:3], x0[3:])
    w /= np.linalg.norm(w)
    rot = np.array([u, np.cross(w, u), w])
    x0 = np.concatenate([rot @ x0[:3], rot @ x0[3:]])
    x1 = np.concatenate(kepler_step(mu, x0[:3], x0[3:], T_MANEUVER))
    star = np.cross(np.cross(x1[:3], x1[3:]), x1[:3])  # in the plane, 90 deg from the range vector (§4.1)
    return x0, x1, star / np.linalg.norm(star)


def two_body(hyperbola, kick, law: str = "sigma_position 10 km; sigma_velocity 1 m/s; samples 100",
             covariance: str = "", target: str = "") -> str:
    x0, _, s = hyperbola
    return TWO_BODY.format(ra=math.degrees(math.atan2(s[1], s[0])), dec=math.degrees(math.asin(s[2])),
                           r=vec(x0[:3], "km"), v=vec(x0[3:], "km/s"), covariance=covariance,
                           kick=vec(kick, "m/s"), law=law, target=target)


def translunar(events: str, dv=DISPERSIONS[0], end: str = "closest_approach(Moon)") -> str:
    return TRANSLUNAR.format(*dv, events=events, end=end)


# ---- two-body: the closed form ---------------------------------------------------------------------


@pytest.mark.parametrize(("kick", "r_ca"), [(0.8, None), (-0.6, None), (0.5, 2000.0)])
def test_on_a_one_parameter_family_the_law_gives_the_closed_form_dv_of_the_vehicles_conic(hyperbola, mu,
                                                                                          kick, r_ca):
    """Members and vehicle differ from the nominal by a velocity along x at T0 alone: the faired r_p(D),
    V_p(D) are their perilune exactly (to the fit), so with the measured range the onboard ΔV is [A3] with
    [A4] on the vehicle's own conic, and its perilune is put at r_p,n (the nominal's, or the target's
    r_ca)."""
    x0, x1_nominal, star = hyperbola
    target = "" if r_ca is None else f" {{ r_ca {r_ca} km }}"
    source = two_body(hyperbola, (kick, 0.0, 0.0), "dispersion covariance; measure_range true; degree 4",
                      "covariance diag(0 km, 0 km, 0 km, 1 m/s, 0 m/s, 0 m/s)", target)
    result = run_text(source)
    ap1 = event(result)
    y0 = x0 + np.array([0, 0, 0, kick * 1e-3, 0, 0])
    x1 = np.concatenate(kepler_step(mu, y0[:3], y0[3:], T_MANEUVER))  # the vehicle at the maneuver
    assert ap1["d_km"] == pytest.approx(-star @ (x1[:3] - x1_nominal[:3]), abs=1e-6)  # [A1]
    r_pn = R_PN if r_ca is None else r_ca
    r_l, v_l = np.linalg.norm(x1[:3]), np.linalg.norm(x1[3:])
    lam = fixed_angle.in_plane_lambda(x1, np.array(ap1["direction_icrf"]))
    closed = fixed_angle.approach_dv(r_l, v_l, fixed_angle.flight_path_angle(x1), lam, r_pn, mu)[0]
    assert ap1["perilune"]["target_km"] == pytest.approx(r_pn, abs=1e-6)
    assert ap1["magnitude_m_s"] == pytest.approx(closed * 1e3, rel=1e-3)  # measured: 1e-4
    assert ap1["dv_exact_m_s"] == pytest.approx(abs(closed) * 1e3, rel=1e-7)  # the same [A3], found by secant
    assert ap1["perilune"]["predicted_km"] == pytest.approx(ap1["perilune"]["uncorrected_km"], abs=0.01)
    assert result.final["elements"]["rp_km"] == pytest.approx(r_pn, abs=0.05)
    assert ap1["calibration"]["sensitivity_km_per_m_s"]["eq3"] == pytest.approx(41.557, abs=0.01)  # §4.4


@pytest.mark.parametrize("kick", KICKS)
def test_on_a_dispersed_trajectory_the_maneuver_leaves_the_error_the_calibration_predicts(hyperbola, kick):
    """Members dispersed 50 h before perilune (10 km, 1 m/s; the midcourse leftovers): the vehicle's
    perilune error after the maneuver is, to first order, its r_p minus the faired r_p(D), and the
    members flown with their own maneuvers scatter as the fit does."""
    result = run_text(two_body(hyperbola, kick))
    ap1 = event(result)
    p, cal, ens = ap1["perilune"], ap1["calibration"], ap1["ensemble"]["perilune_error_rms_km"]
    assert abs(p["error_uncorrected_km"]) > 60.0  # measured: -110, -76, 85 km
    assert p["error_after_km"] == pytest.approx(p["error_expected_km"], abs=1.0)  # measured: within 0.5 km
    assert abs(p["error_after_km"]) < 0.15 * abs(p["error_uncorrected_km"])  # measured: 2.5, -7.0, 10.6 km
    assert abs(p["error_after_km"]) < 2.0 * cal["rms_scatter_km"]  # the fit's scatter: 10 km
    assert result.final["elements"]["rp_km"] - R_PN == pytest.approx(p["error_after_km"], abs=1e-6)
    assert ens["approach"] < 0.15 * ens["uncorrected"]  # measured: 105 -> 10 km rms
    assert ens["approach"] == pytest.approx(cal["rms_scatter_km"], rel=0.1)
    assert cal["correlation"] < -0.99 and abs(cal["star_out_of_plane_deg"]) < 1e-9


# ---- n-body translunar: after the fixed-angle midcourse ------------------------------------------------


@pytest.fixture(scope="module")
def flown():
    """Per injection dispersion: the runs with the approach maneuver, and with the second correction."""
    return {dv: (run_text(translunar(AP1.format(extra=""), dv)),
                 run_text(translunar(AP1.format(extra="") + AP2, dv))) for dv in DISPERSIONS}


@pytest.mark.parametrize("dv", DISPERSIONS)
def test_the_approach_maneuver_reduces_the_perilune_error_the_fixed_angle_midcourse_leaves(flown, dv):
    one, _ = flown[dv]
    mc1, ap1 = event(one, "mc1"), event(one)
    p = ap1["perilune"]
    # the vehicle's own perilune after the midcourse: the midcourse's first-order prediction
    predicted = mc1["predicted"]["perilune_error_km"]
    assert p["error_uncorrected_km"] == pytest.approx(predicted, rel=0.05, abs=2.0)
    # measured: -64, 117, 48 -> -20, 14, -9 km
    assert abs(p["error_after_km"]) < 0.4 * abs(p["error_uncorrected_km"])
    assert p["error_after_km"] == pytest.approx(p["error_expected_km"], abs=1.5)
    assert one.final["elements"]["rp_km"] - p["target_km"] == pytest.approx(p["error_after_km"], abs=1e-3)
    assert ap1["dv_m_s"] < 3.0 and ap1["approximation_error_m_s"] < 1.0  # measured: 0.87-2.0 m/s
    # the midcourse's calibration members, flown with their own approach ΔV (TN fig. 11(a): σ_r,p 56 km)
    ens = ap1["ensemble"]["perilune_error_rms_km"]
    fixed = mc1["ensemble"]["perilune_error_rms_km"]["fixed_angle"]
    assert ens["uncorrected"] == pytest.approx(fixed, rel=1e-3)
    assert ens["approach"] < 0.3 * ens["uncorrected"]  # measured: 162 -> 43 km
    assert ens["approach"] == pytest.approx(ap1["calibration"]["rms_scatter_km"], rel=0.05)


@pytest.mark.parametrize("dv", DISPERSIONS)
def test_the_k_ratio_second_correction_reduces_it_further(flown, dv):
    one, two = flown[dv]
    ap1, ap2 = event(two), event(two, "ap2")
    assert ap1["dv_km_s"] == event(one)["dv_km_s"]  # the first maneuver does not see the second
    after_first, after_second = ap2["perilune"]["error_uncorrected_km"], ap2["perilune"]["error_after_km"]
    assert after_first == pytest.approx(ap1["perilune"]["error_after_km"], abs=1e-3)
    assert abs(after_second) < abs(after_first)  # measured: -20/14/-9 -> -8.5/9.4/1.4 km
    assert ap2["delta_d_km"] == pytest.approx(ap2["k"] * ap2["d1_km"] - ap2["d_km"], abs=1e-9)  # [A6]
    assert ap2["d1_km"] == ap1["d_km"] and 0.2 < ap2["k"] < 0.7  # the report's K: 0.29 and 0.4
    ens = ap2["ensemble"]["perilune_error_rms_km"]
    assert ens["first"] == pytest.approx(ap1["ensemble"]["perilune_error_rms_km"]["approach"], rel=1e-6)
    assert ens["second"] < 0.6 * ens["first"]  # "can be halved": measured 43 -> 21 km


def test_the_maneuver_is_timed_from_the_flown_closest_approach(flown):
    one, _ = flown[DISPERSIONS[0]]
    ap1 = event(one)
    assert (one.final["et"] - ap1["et"]) / H == pytest.approx(14.6, abs=0.01)
    assert ap1["t_to_perilune_h"] == pytest.approx(14.6, abs=0.1)  # of the nominal


def test_the_fold_adds_m9s_dv_add_to_the_magnitude(flown):
    base = event(flown[DISPERSIONS[0]][0])
    folded = run_text(translunar(AP1.format(extra="fold true")))
    ap1, mc1 = event(folded), event(folded, "mc1")
    f = ap1["fold"]
    assert f["dr_fix_km"] == mc1["dr_km"] and f["fold_ratio"] == -0.065
    # ∂ΔV/∂r_p: the inverse of the perilune sensitivity along the fixed direction (eq. (3) approximates it)
    eq3 = base["calibration"]["sensitivity_km_per_m_s"]["eq3"]
    assert abs(f["ddv_drp_m_s_per_km"]) == pytest.approx(1.0 / eq3, rel=0.01)
    dv_add = -0.065 * f["ddv_drp_m_s_per_km"] * mc1["dr_km"]  # [M9]
    assert f["dv_add_m_s"] == pytest.approx(dv_add, rel=1e-12)
    assert ap1["magnitude_m_s"] == pytest.approx(base["magnitude_m_s"] + f["dv_add_m_s"], abs=1e-6)


def test_simulate_mode_measures_the_actual_star_angle_with_noise():
    # at a fixed epoch (14.6 h before the nominal perilune): a geometric time follows each sample's reference
    source = translunar(AP1.format(extra="angle_sigma 10 arcsec")).replace("closest_approach(Moon) - 14.6 h",
                                                                            "T0 + 76.9 h")
    first, again, other = (event(run_text(source, "simulate", seed)) for seed in (3, 3, 4))
    assert first["angle_noise_arcsec"] != other["angle_noise_arcsec"]
    assert abs(first["angle_noise_arcsec"]) < 60.0  # 10 arcsec 1-sigma
    assert first["dv_km_s"] == again["dv_km_s"]
    assert first["calibration"] == other["calibration"]  # the preflight tables do not depend on the sample
    # [A2]: D from the measured angle alone, r_l the nominal's
    d = first["r_l_nominal_km"] * (math.cos(math.radians(first["theta_deg"]))
                                   - math.cos(math.radians(first["theta_nominal_deg"])))
    assert first["d_km"] == pytest.approx(d, abs=1e-6) and not first["range_measured"]
    p = first["perilune"]
    assert abs(p["error_after_km"]) < abs(p["error_uncorrected_km"])


def test_montecarlo_samples_keep_the_perilune_errors_and_dv(tmp_path):
    source = translunar(AP1.format(extra="angle_sigma 10 arcsec"))
    scenario = check_text(source).loaded.scenario
    result = run_montecarlo(scenario, tmp_path, samples=3, seed=1, workers=1)
    block = result.montecarlo
    assert block["failures"] == 0 and block["events"]["ap1"]["dv_m_s"]["n"] == 3
    _, samples = read_store(tmp_path / "samples.duckdb")
    errors = [next(e for e in s["events"] if e["name"] == "ap1")["perilune"] for s in samples]
    assert all(abs(p["error_after_km"]) < abs(p["error_uncorrected_km"]) for p in errors)


def test_covariance_mode_reports_the_fta_statistics():
    ap1 = event(run_text(translunar(AP1.format(extra="")), "covariance"))
    assert ap1["policy_linear"] == "fta" and ap1["dv_m_s"] > 0.0


# ---- bad input -------------------------------------------------------------------------------------


@pytest.mark.parametrize(("events", "end", "message"), [
    ("midcourse ap1 at closest_approach(Moon) + 1 h {\n  law fixed_angle_approach { star arcturus }\n"
     "  target Moon\n}\n", "T0 + 95 h", "not before the nominal perilune"),
    (AP2.replace("ap2", "ap1"), "closest_approach(Moon)", "needs a first approach correction"),
    ("midcourse ap1 at T0 + 80 h {\n  law fixed_angle_approach { star arcturus; disperse_at 85 h }\n"
     "  target Moon\n}\n", "closest_approach(Moon)", "after the maneuver"),
])
def test_an_impossible_timing_or_order_is_a_reported_failure(events, end, message):
    result = run_text(translunar(events, end=end), ok=False)
    assert result.status == "failed" and result.failure["event"] == "ap1"
    assert message in result.failure["message"]


@pytest.mark.parametrize(("law", "message"), [
    ("dispersion midcourse", "needs a `law fixed_angle` midcourse"),
    ("fold true", "needs a `law fixed_angle` midcourse"),
])
def test_a_missing_midcourse_is_a_reported_failure(hyperbola, law, message):
    result = run_text(two_body(hyperbola, (0.0, 0.0, 0.0), law), ok=False)
    assert result.status == "failed" and message in result.failure["message"]


@pytest.mark.parametrize(("law", "said"), [
    ("dispersion midcourse", "star"),  # no star
    ("star vega", "vega"),  # not declared
    ("star arcturus; lamda 80 deg", "lamda"),
])
def test_a_missing_or_unknown_star_is_a_positioned_diagnostic(law, said):
    source = translunar(f"midcourse ap1 at closest_approach(Moon) - 14.6 h {{\n  law fixed_angle_approach "
                        f"{{ {law} }}\n  target Moon\n}}\n")
    errors = [d for d in check_text(source).diagnostics if d.severity == "error"]
    assert errors and all(d.span is not None for d in errors)
    assert said in " ".join(d.message + " ".join(d.hints) for d in errors)


def test_with_midcourse_range_noise_the_approach_calibration_predicts_the_flown_dispersion(tmp_path):
    """TN D-6461 §6.2: the perturbations after the midcourse are its onboard range error (σ_r,mc), so the
    approach calibration is built on members that carry it. Truth: a Monte Carlo of the shipped scenario
    with σ_r,mc = 44 km (16 samples, each with its own injection error, range and star-angle noise,
    flown in n-body): the rms perilune error after ap1 and after ap2 within the χ²(16) 99 % bounds of
    the calibration ensemble's rms (the dispersion the calibration claims). Built from noise-free
    members the ensemble claimed 43 and 21 km where the samples flew 207 and 218 km."""
    from pathlib import Path

    from scipy.stats import chi2

    text = (Path(__file__).resolve().parents[2] / "scenarios" / "fixed_angle" / "translunar.mis").read_text()
    text = text.replace("    degree 1\n    seed 0\n", "    degree 1\n    seed 0\n    range_sigma 44 km\n")
    assert "range_sigma 44 km" in text
    scenario = check_text(text).loaded.scenario
    nominal = run_text(text)
    ensembles = {e["name"]: e["ensemble"]["perilune_error_rms_km"] for e in nominal.events if "ensemble" in e}
    claimed = {"ap1": ensembles["ap1"]["approach"], "ap2": ensembles["ap2"]["second"]}
    n = 16
    result = run_montecarlo(scenario, tmp_path, samples=n, seed=1, workers=1)
    assert result.montecarlo["failures"] == 0
    _, samples = read_store(tmp_path / "samples.duckdb")
    lo, hi = (math.sqrt(chi2.ppf(q, n) / n) for q in (0.005, 0.995))
    for name, rms_claimed in claimed.items():
        errors = np.array([next(e for e in s["events"] if e["name"] == name)["perilune"]["error_after_km"]
                           for s in samples])
        ratio = float(np.sqrt(np.mean(errors**2))) / rms_claimed
        print(f"{name}: samples' rms {ratio * rms_claimed:.1f} km, ensemble's {rms_claimed:.1f} km, "
              f"ratio {ratio:.2f} in [{lo:.2f}, {hi:.2f}]")
        assert lo <= ratio <= hi
