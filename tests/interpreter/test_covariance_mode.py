"""Covariance mode (ERRAN) from .mis text: linear covariance against Monte Carlo of the same
dynamics, the effect of tracking, consider and solve-for parameters, and the records written."""

from __future__ import annotations

import numpy as np
import pytest
from scenario_runs import Capture

from mis.interpreter.run.execute import run
from mis.interpreter.frontend.session import check_text

HEADER = '''mission "cov" {{
  epoch 2026-03-01T00:00:00 UTC
  propagator {propagator}
  mode covariance
}}
spacecraft probe {{ mass 500 kg }}
station goldstone {{ lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }}
station madrid {{ lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 10 deg }}
station canberra {{ lat -35.4014 deg; lon 148.9817 deg; alt 0.7 km; min_elevation 10 deg }}
initial injection at T0 {{
  state cartesian ICRF Earth {{ r [6182.037261, -2068.183615, -880.406631] km; v [1.889645198, 9.446122846, 5.170167732] km/s }}
  covariance diag(1 km, 2 km, 0.5 km, 1 m/s, 0.5 m/s, 2 m/s)
}}
'''


def run_text(text: str) -> Capture:
    checked = check_text(text)
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    cap = Capture()
    result = run(checked.loaded.scenario, "covariance", None, [cap])
    assert result.status == "ok", result.failure
    return cap


@pytest.mark.slow
def test_linear_covariance_of_a_coast_matches_monte_carlo():
    """P(t) = Φ P0 Φᵀ against the sample covariance of 4000 propagated perturbed initial states."""
    text = HEADER.format(propagator="conic { center Earth }") + "terminate at T0 + 6 h\n"
    cap = run_text(text)
    p = np.array(cap.records[-1]["P"])
    from mis.stdlib.kepler import kepler_step

    s = check_text(text).loaded.scenario
    x0 = np.array([*s.events[0].state.r, *s.events[0].state.v])
    p0 = np.array(s.events[0].covariance.matrix())
    rng = np.random.default_rng(7)
    samples = rng.multivariate_normal(x0, p0, size=4000)
    mu = 398600.436233
    ends = np.array([np.concatenate(kepler_step(mu, x[:3], x[3:], 6 * 3600.0)) for x in samples])
    sample = np.cov(ends.T)
    # per-element sampling standard error of a covariance: sqrt((P_ii P_jj + P_ij^2) / N)
    se = np.sqrt((np.outer(np.diag(p), np.diag(p)) + p**2) / len(samples))
    assert np.max(np.abs(sample - p) / se) < 4.5
    # and the propagation did something: P(6 h) is far from P0
    assert np.max(np.abs(p - p0) / np.sqrt(np.outer(np.diag(p), np.diag(p)))) > 0.1


TRACKING = '''measure dsn from T0 + 30 min to T0 + 20 h every 10 min {
  range goldstone { sigma 10 m BIAS }
  range_rate goldstone { sigma 1 mm/s }
  range_rate madrid { sigma 1 mm/s }
  range_rate canberra { sigma 1 mm/s }
}
terminate at T0 + 20 h
'''


@pytest.fixture(scope="module")
def tracked():
    head = HEADER.format(propagator="nbody { bodies [Earth, Moon, Sun] }")
    none = run_text(head + "terminate at T0 + 20 h\n")
    plain = run_text(head + TRACKING.replace("BIAS", ""))
    consider = run_text(head + TRACKING.replace("BIAS", "; bias 50 m consider"))
    solve = run_text(head + TRACKING.replace("BIAS", "; bias 50 m solve_for"))
    return none, plain, consider, solve


def test_tracking_shrinks_knowledge_but_not_control(tracked):
    none, plain, _, _ = tracked
    k0, k1 = none.records[-1], plain.records[-1]
    assert k1["sigma_rss_r_km"] < 0.05 * k0["sigma_rss_r_km"]
    # the control covariance is never measurement-updated (STEAP 7.3)
    assert np.allclose(np.array(k1["P_control"]), np.array(k0["P_control"]), rtol=1e-9)
    assert np.allclose(np.array(k0["P"]), np.array(k0["P_control"]), rtol=1e-9)
    assert len(plain.measurements) > 100
    for m in plain.measurements:  # the innovation is at least as uncertain as the noise
        assert m["sigma_predicted"] >= m["sigma"] * (1 - 1e-12)


def test_a_considered_bias_inflates_knowledge_and_keeps_its_prior(tracked):
    _, plain, consider, solve = tracked
    assert consider.records[-1]["sigma_rss_r_km"] > plain.records[-1]["sigma_rss_r_km"]
    name = "bias.dsn.range.goldstone.0"
    assert consider.records[-1]["parameters"][name] == pytest.approx(0.05, rel=1e-9)  # consider: unchanged
    assert solve.records[-1]["parameters"][name] < 0.5 * 0.05  # solve-for: estimated


def test_covariances_stay_symmetric_positive_definite(tracked):
    for cap in tracked:
        for rec in cap.records[:: max(1, len(cap.records) // 50)]:
            p = np.array(rec["P"])
            assert np.allclose(p, p.T, atol=1e-12 * np.max(np.abs(p)))
            assert np.min(np.linalg.eigvalsh(p)) > 0


def test_a_station_below_the_horizon_for_the_whole_schedule_is_reported_not_failed():
    text = HEADER.format(propagator="nbody { bodies [Earth, Moon, Sun] }") + '''
station deep { lat 0 deg; lon 0 deg; min_elevation 89.99 deg }
measure never from T0 + 1 h to T0 + 2 h every 10 min { range deep { sigma 10 m } }
terminate at T0 + 3 h
'''
    checked = check_text(text)
    cap = Capture()
    result = run(checked.loaded.scenario, "covariance", None, [cap])
    assert result.status == "ok"
    assert result.navigation["measurements_processed"] == 0 and result.navigation["measurements_skipped"] == 7
    assert cap.measurements == []


def test_eigen_event_gives_principal_axes_of_the_knowledge():
    text = HEADER.format(propagator="nbody { bodies [Earth, Moon, Sun] }") + (
        "eigen e1 at T0 + 6 h { sigma 3 }\nterminate at T0 + 7 h\n")
    checked = check_text(text)
    cap = Capture()
    result = run(checked.loaded.scenario, "covariance", None, [cap])
    e1 = next(e for e in result.events if e["name"] == "e1")
    pos = e1["knowledge"]["position_km"]
    p = np.array(next(c for c in cap.records if abs(c["et"] - e1["et"]) < 1e-6)["P"])[:3, :3]
    lam = np.linalg.eigvalsh(p)[::-1]
    assert pos["sigma"] == pytest.approx(np.sqrt(lam).tolist(), rel=1e-9)
    assert pos["semi_axes"] == pytest.approx((3 * np.sqrt(lam)).tolist(), rel=1e-9)
    axes = np.array(pos["axes_icrf"])  # rows: unit axes, major first
    for k in range(3):
        assert axes[k] @ p @ axes[k] == pytest.approx(lam[k], rel=1e-9)


def test_a_consider_parameter_needs_a_prior():
    text = HEADER.format(propagator="conic { center Earth }") + (
        "measure m from T0 to T0 + 1 h every 10 min {\n  range goldstone { sigma 10 m; bias 0 m consider }\n}\n"
        "terminate at T0 + 2 h\n")
    found = [d.message for d in check_text(text).diagnostics]
    assert "'sigma' must be > 0" in found


def test_measurements_before_an_event_found_by_looking_ahead_are_processed_in_order():
    """`apoapsis(Earth) - 1 d` is found by propagating ahead in chunks past the tracking window; the
    vehicle must still stop at each planned measurement on its way, and never step back in time."""
    text = HEADER.format(propagator="conic { center Earth }") + '''measure late from T0 + 5 d + 1 h to T0 + 6 d every 3 h {
  range goldstone { sigma 10 m }
  range_rate madrid { sigma 1 mm/s }
}
predict p at apoapsis(Earth) - 1 d
terminate after p + 1 h
'''
    cap = run_text(text)
    ets = [c["et"] for c in cap.records]
    assert all(b >= a for a, b in zip(ets, ets[1:], strict=False))
    p = next(e for e in cap.result.events if e["name"] == "p")
    before = [m for m in cap.measurements if m["et"] < p["et"]]
    assert before, "the tracking window lies before the predict"
    # the tracking before the predict shrinks the knowledge, not the control
    assert p["covariance"]["sigma_rss_r_km"] < 0.05 * p["covariance"]["control"]["sigma_rss_r_km"]
