"""The `midcourse` event from .mis text, in every mode. Truth: the n-body arrival for the
nonlinear laws; ERRAN's linear statistics (S by Hoffman–Young, W⁺ = η P_C⁺ ηᵀ) against the sample
statistics of simulated samples; W before and after against the predict events' own mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_flight import closest_approach, state_after

from mis.interpreter.run.execute import run
from mis.interpreter.frontend.session import check_text
from mis.interpreter.montecarlo.statistics import chi2_ppf

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

HEADER = '''mission "midcourse" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
  estimator kalman {{ extended true }}
}}
spacecraft probe {{ mass 500 kg; engine main {{ isp 300 s; thrust 400 N }} }}
station goldstone {{ lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }}
station madrid {{ lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 10 deg }}
station canberra {{ lat -35.4014 deg; lon 148.9817 deg; alt 0.7 km; min_elevation 10 deg }}
initial injection at T0 {{
  state cartesian ICRF Earth {{ r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s }}
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}}
measure dsn from T0 + 30 min to T0 + 10 h every 20 min {{
  range goldstone {{ sigma 10 m }}
  range_rate madrid {{ sigma 10 mm/s }}
  range_rate canberra {{ sigma 10 mm/s }}
}}
{events}
'''

LINEAR = '''midcourse mc1 at T0 + 12 h {{
  law b_plane_2
  target Moon
  {extra}
}}'''

NONLINEAR = '''midcourse mc1 at T0 + 12 h {{
  law minimum_fuel
  target Moon {{ r_ca 3000 km; inclination 150 deg }}
  pole equator
  engine main
  {extra}
}}'''


def run_text(events: str, mode: str = "nominal", seed: int = 0, recorders=()):
    checked = check_text(HEADER.format(events=events))
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    result = run(checked.loaded.scenario, mode, None, list(recorders), seed=seed)
    assert result.status == "ok", result.failure
    return result


def event(result, name: str) -> dict:
    return next(e for e in result.events if e["name"] == name)


ARRIVAL = "terminate arrival at closest_approach(Moon)"


# -- nonlinear laws, nominal mode


class States:
    def __init__(self):
        self.states: list[tuple[float, np.ndarray]] = []

    def state(self, vehicle, et, x):
        self.states.append((et, np.array(x)))

    def event(self, *a): pass
    def covariance(self, *a): pass
    def measurement(self, *a): pass
    def residual(self, *a): pass
    def finish(self, r): pass


def test_minimum_fuel_law_hits_the_arrival_it_targets_in_nbody():
    """The run's own arrival, and the state after mc1 re-flown by the independent integrator
    (reference_flight: scipy DOP853 on jplephem positions, not the propagator that targeted)."""
    rec = States()
    result = run_text(NONLINEAR.format(extra="") + "\n" + ARRIVAL, recorders=[rec])
    mc1 = event(result, "mc1")
    assert mc1["converged"] and 1.0 < mc1["dv_m_s"] < 20.0
    el = result.final["elements"]
    assert el["center"] == "Moon" and el["rp_km"] == pytest.approx(3000.0, abs=0.1)
    assert el["i_deg"] == pytest.approx(150.0, abs=0.05)
    ref = closest_approach(mc1["et"], state_after(rec.states, mc1["et"]))
    inclination = math.degrees(ref.inclination(mc1["et"]))  # `pole equator`: the equator of the midcourse
    print(f"re-flown: r_ca {ref.r_ca:.4f} km, i {inclination:.5f} deg, "
          f"t_ca - run {ref.t_ca - result.final['et']:.3f} s")
    assert ref.r_ca == pytest.approx(3000.0, abs=0.1) and inclination == pytest.approx(150.0, abs=1e-3)
    assert abs(ref.t_ca - result.final["et"]) < 1.0
    # fuel by the rocket equation at Isp 300 s
    assert mc1["fuel_kg"] == pytest.approx(500 * (1 - np.exp(-mc1["dv_m_s"] / 1e3 / (300 * 9.80665e-3))), rel=1e-9)


@pytest.fixture(scope="module")
def uncorrected():
    return run_text(ARRIVAL)


def test_skip_if_below_a_threshold_leaves_the_trajectory_alone(uncorrected):
    result = run_text(NONLINEAR.format(extra="skip_if dv < 50 m/s") + "\n" + ARRIVAL)
    mc1 = event(result, "mc1")
    assert mc1["policy"].startswith("skipped: dv") and mc1["executed"] is False and mc1["dv_m_s"] == 0.0
    assert mc1["dv_computed_m_s"] > 1.0
    assert result.final["elements"]["rp_km"] == pytest.approx(uncorrected.final["elements"]["rp_km"], abs=1e-6)


def test_skip_if_on_the_predicted_miss():
    result = run_text(NONLINEAR.format(extra="skip_if miss < 10000 km") + "\n" + ARRIVAL)
    assert event(result, "mc1")["policy"].startswith("skipped: miss")
    kept = run_text(NONLINEAR.format(extra="skip_if miss < 1 km") + "\n" + ARRIVAL)
    assert "policy" not in event(kept, "mc1") and kept.final["elements"]["rp_km"] == pytest.approx(3000.0, abs=0.1)


def test_cap_limits_the_executed_correction():
    result = run_text(NONLINEAR.format(extra="cap 0.5 m/s") + "\n" + ARRIVAL)
    mc1 = event(result, "mc1")
    assert mc1["dv_m_s"] == pytest.approx(0.5, rel=1e-12) and mc1["dv_computed_m_s"] > 1.0
    assert mc1["policy"].startswith("capped at 0.5 m/s")
    assert abs(result.final["elements"]["rp_km"] - 3000.0) > 10.0  # a capped correction misses


def test_compute_only_reports_without_executing(uncorrected):
    result = run_text(NONLINEAR.format(extra="compute_only") + "\n" + ARRIVAL)
    mc1 = event(result, "mc1")
    assert mc1["executed"] is False and mc1["dv_m_s"] > 1.0
    assert result.final["elements"]["rp_km"] == pytest.approx(uncorrected.final["elements"]["rp_km"], abs=1e-6)


def test_execute_later_fires_the_computed_correction_then():
    result = run_text(NONLINEAR.format(extra="execute T0 + 12 h + 30 min") + "\n" + ARRIVAL)
    mc1 = event(result, "mc1")
    burn = next(e for e in result.events if e.get("parent") == "mc1")
    assert mc1["executed"] is False and burn["dv_m_s"] == pytest.approx(mc1["dv_m_s"], rel=1e-12)
    assert burn["et"] - mc1["et"] == pytest.approx(1800.0)
    # computed for 12 h and fired 30 min late: close to, but not on, the target
    assert 0.1 < abs(result.final["elements"]["rp_km"] - 3000.0) < 500.0


def test_execute_at_a_geometric_event_resolves_it_on_the_way():
    result = run_text(NONLINEAR.format(extra="execute soi_entry(Moon) - 1 h") + "\npredict soi at soi_entry(Moon)\n"
                      + ARRIVAL)
    mc1, soi = event(result, "mc1"), event(result, "soi")
    burn = next(e for e in result.events if e.get("parent") == "mc1")
    assert mc1["execute"] == "soi_entry(Moon) - 1 h" and burn["dv_m_s"] == pytest.approx(mc1["dv_m_s"], rel=1e-12)
    # an hour before the entry predicted before the burn; the burn itself moves the entry (26 ms)
    assert soi["et"] - burn["et"] == pytest.approx(3600.0, abs=1.0)


def test_a_law_missing_its_target_is_a_reported_failure():
    checked = check_text(HEADER.format(events='''midcourse mc1 at T0 + 12 h {
  law fixed_time_of_arrival
  target Moon { r_ca 3000 km; inclination 150 deg }
}
''' + ARRIVAL))
    result = run(checked.loaded.scenario, "nominal", None, [])
    assert result.status == "failed" and "t_ca" in result.failure["message"]


# -- linear laws: ERRAN against SIMUL


def test_a_linear_law_commands_nothing_on_the_nominal():
    mc1 = event(run_text(LINEAR.format(extra="") + "\nterminate at T0 + 13 h"), "mc1")
    assert mc1["dv_m_s"] == 0.0 and "dv_stat_m_s" not in mc1


def test_target_covariance_before_and_after_equal_the_predicts():
    """W⁻ = η P_C⁻ ηᵀ and W⁺ = η P_C⁺ ηᵀ (7.55)-(7.56) from the 2VBP η, against the B-plane sigmas the
    predict events map to SOI entry on their own (before: control; after: control = knowledge)."""
    result = run_text("predict before at T0 + 12 h { to soi_entry(Moon) }\n" + LINEAR.format(extra="")
                      + "\npredict post after mc1 { to soi_entry(Moon) }\nterminate at T0 + 13 h", "covariance")
    mc1, before, post = event(result, "mc1"), event(result, "before")["bplane"], event(result, "post")["bplane"]
    w = mc1["target_covariance"]
    assert w["before"]["sigma"]["bdt_km"] == pytest.approx(before["control"]["sigma_bdt_km"], rel=1e-6)
    assert w["before"]["sigma"]["bdr_km"] == pytest.approx(before["control"]["sigma_bdr_km"], rel=1e-6)
    assert w["after"]["sigma"]["bdt_km"] == pytest.approx(post["sigma_bdt_km"], rel=1e-6)
    assert w["after"]["sigma"]["bdr_km"] == pytest.approx(post["control"]["sigma_bdr_km"], rel=1e-6)
    # the correction removes the dispersion down to the knowledge: W⁺ is the knowledge's W
    assert w["after"]["sigma"]["bdt_km"] == pytest.approx(before["sigma_bdt_km"], rel=1e-6)
    assert w["before"]["sigma"]["bdt_km"] > 50 * w["after"]["sigma"]["bdt_km"]


SAMPLES = 300


@pytest.fixture(scope="module")
def linear_samples():
    events = LINEAR.format(extra="") + "\nterminate at T0 + 12 h + 1 min"
    linear = run_text(events, "covariance")
    samples = [event(run_text(events, "simulate", seed=k), "mc1") for k in range(SAMPLES)]
    return event(linear, "mc1"), samples


@pytest.mark.slow
def test_statistical_dv_is_the_mean_of_the_sampled_corrections(linear_samples):
    """E|ΔV̂| by Hoffman–Young (7.49) and σ|ΔV̂| (7.50) from S = Γ(P_C − P_K)Γᵀ (7.46) against the
    sample mean and spread of the 2VBP corrections Γ δX̂ of the simulated samples."""
    mc1, samples = linear_samples
    size = np.array([s["dv_m_s"] for s in samples])
    assert np.all(size > 0)
    rho, sigma = mc1["dv_stat_m_s"], mc1["sigma_dv_m_s"]
    assert abs(size.mean() - rho) < 4 * sigma / np.sqrt(SAMPLES), (size.mean(), rho)
    ratio = size.var(ddof=1) / sigma**2
    assert chi2_ppf(0.0005, SAMPLES - 1) / (SAMPLES - 1) < ratio < chi2_ppf(0.9995, SAMPLES - 1) / (SAMPLES - 1)


def test_target_errors_after_the_correction_match_w_plus(linear_samples):
    """ε_tot = η δX⁺ (7.57) of each sample (no execution errors: ε_tot = ε_nav) has the variance
    W⁺ = η P_K⁺ ηᵀ predicts, component by component (chi-square bounds for the sample variance)."""
    mc1, samples = linear_samples
    lo = chi2_ppf(0.0005, SAMPLES - 1) / (SAMPLES - 1)
    hi = chi2_ppf(0.9995, SAMPLES - 1) / (SAMPLES - 1)
    for q in ("bdt_km", "bdr_km"):
        eps = np.array([s["target_errors"]["tot"][q] for s in samples])
        assert np.array_equal(eps, [s["target_errors"]["nav"][q] for s in samples])
        ratio = eps.var(ddof=1) / mc1["target_covariance"]["after"]["sigma"][q] ** 2
        assert lo < ratio < hi, (q, ratio)


EXECUTION = "execution { proportional 1 %; pointing 0.5 deg }"


def test_simulated_2vbp_puts_the_estimate_on_the_aim_where_it_enters_the_soi():
    """Truth: the targeted nominal's own B-plane at its SOI entry (covariance mode's `arrival`). After
    a simulated 2VBP correction the sample's nominal (the estimate plus the commanded ΔV, (7.6)) meets
    it where that trajectory itself enters the SOI, to the completion's 1 m; Γ δX̂ alone, with η at
    the nominal's entry epoch, missed it by kilometres (the free arrival time moves the entry, the
    osculating B-plane drifts, and a 2-3 m/s correction has a second-order miss). The sample's actual
    trajectory is reported beside it (`bplane_actual`, `bplane_delivery_error` = actual − nominal)."""
    events = LINEAR.format(extra="") + "\npredict arrival at soi_entry(Moon)\nterminate at T0 + 80 h"
    aim = event(run_text(events, "covariance"), "arrival")["bplane"]
    for seed in range(3):
        ev = event(run_text(events, "simulate", seed=seed), "arrival")
        b, actual, error = ev["nominal_bplane"], ev["bplane_actual"], ev["bplane_delivery_error"]
        assert abs(b["bdt_km"] - aim["bdt_km"]) < 0.01, (seed, b, aim)
        assert abs(b["bdr_km"] - aim["bdr_km"]) < 0.01, (seed, b, aim)
        assert error["bdt_km"] == pytest.approx(actual["bdt_km"] - b["bdt_km"], abs=1e-9)
        assert 0.0 < abs(error["bdt_km"]) < 5 * aim["sigma_bdt_km"]


def test_execution_share_of_w_plus_matches_the_sampled_execution_target_errors():
    """Q̃ against simulated samples, end to end: ε_ex = η [0; δΔV] (7.61) of each sample, δΔV drawn for
    its own commanded correction, has the variance of W⁺'s execution share η diag(0, Q̃) ηᵀ (W⁺ with
    the execution errors minus W⁺ without), B·T and B·R, within 3.5 standard errors of the sampled mean
    of ε_ex² (heavy-tailed: |ΔV|² times the sources², about 15 % at 300 samples). Q̃ from QCOMP at
    STEAP's statistical ΔV put the sampled second moment at 1.63x that share (docs/language.md)."""
    events = LINEAR.format(extra=EXECUTION) + "\nterminate at T0 + 12 h + 1 min"
    with_ex = event(run_text(events, "covariance"), "mc1")["target_covariance"]["after"]["sigma"]
    without = event(run_text(LINEAR.format(extra="") + "\nterminate at T0 + 12 h + 1 min", "covariance"),
                    "mc1")["target_covariance"]["after"]["sigma"]
    samples = [event(run_text(events, "simulate", seed=k), "mc1") for k in range(SAMPLES)]
    for q in ("bdt_km", "bdr_km"):
        share = with_ex[q] ** 2 - without[q] ** 2
        squares = np.array([s["target_errors"]["ex"][q] for s in samples]) ** 2  # ε_ex has zero mean
        se = float(squares.std(ddof=1)) / np.sqrt(SAMPLES)
        assert abs(float(squares.mean()) - share) < 3.5 * se, (q, float(squares.mean()) / share, se / share)


def test_execution_errors_are_drawn_for_the_commanded_correction():
    events = LINEAR.format(extra=EXECUTION) + "\nterminate at T0 + 12 h + 1 min"
    mc1 = event(run_text(events, "simulate", seed=4), "mc1")
    ddv = np.array(mc1["execution_error_m_s"])
    assert 0 < np.linalg.norm(ddv) < 0.05 * mc1["dv_m_s"]  # 1 % and 0.5 deg of a few m/s: a few cm/s
    ex = np.array(list(mc1["target_errors"]["ex"].values()))
    tot, nav = (np.array(list(mc1["target_errors"][k].values())) for k in ("tot", "nav"))
    assert np.allclose(tot, nav + ex, rtol=0, atol=1e-9) and np.linalg.norm(ex) > 0


# -- biased aimpoint (BIAIM)

QUARANTINE = '''mission "quarantine" {{
  epoch 2026-11-07T00:00:00 UTC
  propagator nbody {{ center Sun; bodies [Sun, Venus, Earth, Mars, Jupiter] }}
  center Sun
  max_duration 400 d
}}
spacecraft bus {{ mass 1500 kg; engine main {{ isp 310 s }} }}
initial cruise at T0 {{
  state cartesian ICRF Sun {{
    r [105505117.342, 95709982.1356, 41784305.3477] km
    v [-23.0324187732, 21.4227722899, 9.9716937919] km/s
  }}
  covariance diag(10 km, 10 km, 10 km, 0.1 m/s, 0.1 m/s, 0.1 m/s)
}}
targeting tcm1 at T0 + 30 d {{
  target Mars {{ b_dot_t 3000 km; b_dot_r 1000 km; evaluate_at soi }}
  engine main
}}
midcourse bias at T0 + 31 d {{
  law {law}
  target Mars
  aimpoint biased {{ impact_probability 1e-3 }}
  engine main
}}
predict biased after bias {{ to soi_entry(Mars) }}
midcourse unbias at T0 + 100 d {{
  law b_plane_2
  target Mars
  aimpoint unbiased
  engine main
}}
predict unbiased after unbias {{ to soi_entry(Mars) }}
terminate at T0 + 101 d
'''


def run_quarantine(mode: str, law: str = "b_plane_2"):
    checked = check_text(QUARANTINE.format(law=law))
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    return run(checked.loaded.scenario, mode, None, [])


@pytest.fixture(scope="module")
def quarantine():
    result = run_quarantine("covariance")
    assert result.status == "ok", result.failure
    return result


def test_biased_aimpoint_meets_the_impact_probability(quarantine):
    """The aimpoint moves from μ* until P_OI = π R_c² p(0) (7.66)-(7.67) is P_I; checked with the
    predict's own B-plane mean and covariance after the bias (the n-body arrival, mapped apart)."""
    aim = event(quarantine, "bias")["aimpoint"]
    assert aim["biased"] and aim["converged"]
    assert aim["impact_probability"] == pytest.approx(1e-3, rel=1e-3)
    b = event(quarantine, "biased")["bplane"]
    mu = np.array([b["bdt_km"], b["bdr_km"]])
    assert mu == pytest.approx(aim["mu_km"], abs=5.0)  # the bias ΔV Ψ dμ moves the n-body arrival there
    s_t, s_r, rho = b["sigma_bdt_km"], b["sigma_bdr_km"], b["rho"]
    lam = np.array([[s_t**2, rho * s_t * s_r], [rho * s_t * s_r, s_r**2]])
    density = np.exp(-0.5 * mu @ np.linalg.solve(lam, mu)) / (2 * np.pi * np.sqrt(np.linalg.det(lam)))
    assert np.pi * aim["capture_radius_km"] ** 2 * density == pytest.approx(1e-3, rel=0.05)
    # the nearest such point to μ* (A~ = I): μ - μ* is normal to the ellipse μᵀΛ⁻¹μ = c², ∥ Λ⁻¹μ
    d, n = mu - np.array(aim["mu_star_km"]), np.linalg.solve(lam, mu)
    assert abs(d[0] * n[1] - d[1] * n[0]) < 0.02 * np.linalg.norm(d) * np.linalg.norm(n)


def test_unbiased_removes_the_bias(quarantine):
    aim = event(quarantine, "bias")["aimpoint"]
    back = event(quarantine, "unbias")["aimpoint"]
    assert back["removed_km"] == pytest.approx(aim["bias_km"], rel=1e-12)
    b = event(quarantine, "unbiased")["bplane"]
    assert [b["bdt_km"], b["bdr_km"]] == pytest.approx(aim["mu_star_km"], abs=5.0)
    assert event(quarantine, "unbias")["dv_m_s"] > 0


def test_the_aimpoint_needs_the_covariance_and_a_linear_law():
    nominal = run_quarantine("nominal")
    assert nominal.status == "ok"
    bias = event(nominal, "bias")
    assert bias["aimpoint"]["computed"] is False and bias["dv_m_s"] == 0.0
    checked = check_text(QUARANTINE.format(law="minimum_fuel"))
    (d,) = [d for d in checked.diagnostics if d.severity == "error"]
    assert "an aimpoint needs a linear law" in d.message and d.span.line == 19  # the midcourse `bias`


def test_convex_multi_impulse_is_no_worse_than_one_impulse_at_any_of_its_epochs():
    """The single impulse at any candidate epoch is feasible for the SOCP: the convex total is at
    most the minimum-fuel law's ΔV at each epoch (run separately), and it meets the targets."""
    law = "convex_multi_impulse { impulses 3; spacing 12 h }"
    result = run_text(NONLINEAR.format(extra="").replace("minimum_fuel", law) + "\n" + ARRIVAL)
    mc1 = event(result, "mc1")
    assert mc1["converged"] and len(mc1["impulses"]) == 3
    el = result.final["elements"]
    assert el["rp_km"] == pytest.approx(3000.0, abs=0.1) and el["i_deg"] == pytest.approx(150.0, abs=0.05)
    burns = [e for e in result.events if e.get("parent") == "mc1"]
    executed = mc1["dv_m_s"] + sum(b["dv_m_s"] for b in burns)
    assert executed == pytest.approx(mc1["total_dv_m_s"], abs=1e-6)
    for hours in (12, 24, 36):
        single = run_text(NONLINEAR.format(extra="").replace("at T0 + 12 h", f"at T0 + {hours} h") + "\n" + ARRIVAL)
        assert mc1["total_dv_m_s"] <= event(single, "mc1")["dv_m_s"] + 1e-6, hours
