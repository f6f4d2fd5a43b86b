"""Targeting and maneuvers from .mis files through the runner (NOMNAL): the shipped RAE-B and
Earth-Mars scenarios, finite burns against MAESTRO's numbers, failures reported as results."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from reference_flight import closest_approach, state_after
from scenario_runs import Capture

from mis.interpreter.run.execute import run
from mis.interpreter.frontend.session import check_file, check_text
from mis.stdlib.timescales import to_et

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

ROOT = Path(__file__).resolve().parents[2]


def run_file(path: Path):
    checked = check_file(path)
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    rec = Capture()
    result = run(checked.loaded.scenario, "nominal", None, [rec])
    return result, rec


def run_text(text: str):
    checked = check_text(text)
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    rec = Capture()
    return run(checked.loaded.scenario, "nominal", None, [rec]), rec


@pytest.fixture(scope="module")
def raeb():
    return run_file(ROOT / "scenarios" / "raeb" / "raeb.mis")


def test_raeb_ends_in_the_circular_lunar_orbit_it_targets(raeb):
    result, _ = raeb
    assert result.status == "ok", result.failure
    el = result.final["elements"]
    assert el["center"] == "Moon" and el["frame"] == "MOON_EQUATORIAL"
    # a week of lunar-field perturbations after the last trim: within a few km and a fraction of a degree
    assert el["rp_km"] > 2828 and el["ra_km"] < 2848 and el["e"] < 2e-3
    assert el["i_deg"] == pytest.approx(116.5, abs=0.5)


def test_raeb_zero_iterate_meets_its_arrival_targets(raeb):
    """The targeter's own last evaluation, and the injection state it returns re-flown by the
    independent integrator (reference_flight: scipy DOP853 on jplephem positions) to the Moon."""
    result, rec = raeb
    z = result.events[0]["zero_iterate"]
    assert z["refined"] and z["arrival"]["r_ca_km"] == pytest.approx(2838, abs=0.5)
    assert z["arrival"]["inclination_deg"] == pytest.approx(116.5, abs=1e-3)
    assert z["arrival"]["c3_km2_s2"] == pytest.approx(0.62, abs=1e-3)
    assert z["arrival"]["utc"].startswith("1973-06-15T05:1")
    t0, x0 = rec.states["rae_b"][0]  # the injection, before the 1-min dispersion
    assert t0 == result.events[0]["et"]
    ref = closest_approach(t0, x0)
    inclination = math.degrees(ref.inclination(ref.t_soi))  # the zero iterate's equator: of t_SI
    print(f"re-flown: r_ca {ref.r_ca:.4f} km, i {inclination:.5f} deg, C3 {ref.c3:.6f}")
    assert ref.r_ca == pytest.approx(2838.0, abs=0.5)
    assert inclination == pytest.approx(116.5, abs=1e-3)
    assert ref.c3 == pytest.approx(0.62, abs=1e-3)
    assert abs(ref.t_ca - to_et("1973-06-15T05:15:00")) < 600.0  # MAESTRO's 05:15 UTC


def test_raeb_midcourse_retargets_the_perturbed_arrival(raeb):
    result, _ = raeb
    mc1 = next(e for e in result.events if e["name"] == "mc1")
    assert mc1["law"] == "minimum_fuel" and mc1["converged"] and 1.0 < mc1["dv_m_s"] < 50.0
    assert mc1["dv_computed_m_s"] == pytest.approx(mc1["dv_m_s"]) and "policy" not in mc1  # above skip_if
    # fuel by the rocket equation with Isp 226 s, and the burn time of MAESTRO's flow table
    m0 = 333.39
    assert mc1["fuel_kg"] == pytest.approx(m0 * (1 - math.exp(-mc1["dv_m_s"] / 1e3 / (226 * 9.80665e-3))), rel=1e-9)
    assert mc1["burn_s"] > 0
    loi = next(e for e in result.events if e["name"] == "loi_execute")
    assert loi["dv_m_s"] == pytest.approx(700.0) and loi["parent"] == "loi"
    # the retro fires at the n-body perilune: radius 2838 km, the arrival the midcourse targeted
    assert loi["elements"]["rp_km"] == pytest.approx(2838.0, abs=0.1)
    # and the state after mc1 re-flown by the independent integrator arrives there too
    _, rec = raeb
    ref = closest_approach(mc1["et"], state_after(rec.states["rae_b"], mc1["et"]))
    inclination = math.degrees(ref.inclination(mc1["et"]))  # the law's equator: of the midcourse epoch
    print(f"re-flown from mc1: r_ca {ref.r_ca:.4f} km, i {inclination:.5f} deg, "
          f"t_ca - loi {ref.t_ca - loi['et']:.3f} s")
    assert ref.r_ca == pytest.approx(2838.0, abs=0.1)
    assert inclination == pytest.approx(116.5, abs=1e-3)
    assert abs(ref.t_ca - loi["et"]) < 1.0  # s: the retro fired at the reference's perilune


def test_raeb_trims_are_closed_loop_burns_scheduled_by_the_trim(raeb):
    result, _ = raeb
    trim = next(e for e in result.events if e["name"] == "circularize")
    burns = [e for e in result.events if e.get("parent") == "circularize"]
    assert [b["attitude"] for b in burns] == ["apsis", "plane", "circularize"]
    assert sum(b["dv_m_s"] for b in burns) == pytest.approx(trim["predicted_dv_m_s"], rel=0.05)
    assert all(b["et"] > trim["et"] for b in burns)


def test_finite_burn_matches_maestros_quoted_numbers():
    """MAESTRO: "a 100 m/s correction ... about 14.7 kg of fuel and ... about 13 minutes"."""
    result, _ = run_text('''mission "m" { epoch 2026-03-01T00:00:00 UTC }
spacecraft sc { mass 333.39 kg; engine main { isp 226 s; flow 0.02404 kg/s -> 0.01202 kg/s over 900 s } }
initial i at T0 { state cartesian ICRF Earth { r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s } }
maneuver m1 at T0 + 10 h { dv [60, 80, 0] m/s; model finite; engine main }
maneuver m2 at T0 + 20 h { dv [60, 80, 0] m/s; engine main }
terminate at T0 + 21 h
''')
    assert result.status == "ok", result.failure
    m1, m2 = result.events[1], result.events[2]
    assert m1["fuel_kg"] == pytest.approx(14.7, abs=0.05) and m1["burn_s"] / 60 == pytest.approx(13.0, abs=0.1)
    assert m1["attitude"]["ra_deg"] == pytest.approx(math.degrees(math.atan2(80, 60)))
    assert m1["burnout_utc"] > m1["ignition_utc"]
    # the impulsive burn of the same dv from the lower mass costs less fuel by the rocket equation
    assert m2["fuel_kg"] == pytest.approx((333.39 - m1["fuel_kg"]) * (1 - math.exp(-0.1 / (226 * 9.80665e-3))))


def test_an_unreachable_target_is_a_reported_failure():
    result, _ = run_text('''mission "m" { epoch 2026-02-28T16:27:47.799 UTC }
initial i at T0 { state cartesian ICRF Earth { r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s } }
targeting aim at T0 + 10 h { target Moon { r_ca 2000 km; inclination 2 deg }; pole equator; max_iterations 8 }
terminate at T0 + 3 d
''')
    assert result.status == "failed"
    assert result.failure["event"] == "aim" and "did not converge" in result.failure["message"]


def test_miniprobes_released_on_an_ellipse_about_their_body_are_a_reported_failure():
    """Miniprobe targeting works in the B-plane of the approach hyperbola: none on a bound orbit."""
    result, _ = run_text('''mission "m" { epoch 2026-01-01T00:00:00 UTC; propagator conic { center Earth } }
spacecraft bus { mass 500 kg; probe minis { mass 20 kg; kind mini } }
initial i at T0 { state keplerian ICRF Earth { a 20000 km; e 0.5; i 30 deg; nu 120 deg } }
probe_release drop at T0 + 1 h {
  probe minis; body Earth; entry_radius 6500 km; spin_rate 60 deg/s; boom 2 m
  sites [[3, -20] deg, [12, -18] deg, [8, -10] deg]
}
terminate at T0 + 5 h
''')
    assert result.status == "failed"
    assert result.failure["event"] == "drop" and "not a hyperbola" in result.failure["message"]


@pytest.fixture(scope="module")
def mars():
    return run_file(ROOT / "scenarios" / "mars" / "probes.mis")


def test_mars_main_probe_reaches_its_entry_sphere_on_its_own_stream(mars):
    result, rec = mars
    assert result.status == "ok", result.failure
    lander = next(e for e in result.events if e["name"] == "lander_release")["probe_stop"]
    assert lander["stop"] == "impact" and lander["entry"]["r_km"] == pytest.approx(3522.0, abs=1e-3)
    assert lander["entry"]["flight_path_deg"] < 0  # entering
    track = rec.states["lander"]
    assert track[0][0] == pytest.approx(next(e for e in result.events if e["name"] == "lander_release")["et"])
    assert track[-1][0] == pytest.approx(lander["et"])


def test_mars_miniprobes_reach_their_sites_and_the_bus_flies_by(mars):
    result, rec = mars
    minis = next(e for e in result.events if e["name"] == "minis_release")
    for probe in minis["miniprobes"]:
        site, entry = probe["site_deg"], probe["stop"]["entry"]
        assert entry["r_km"] == pytest.approx(3522.0, abs=1e-3)
        assert abs(entry["dec_deg"] - site[0]) < 2.0 and abs(entry["ra_deg"] - site[1]) < 2.0
        assert probe["probe"] in rec.states
    assert minis["mass_kg"] == pytest.approx(1500 - 300 - 60 - next(
        e for e in result.events if e["name"] == "tcm1")["fuel_kg"])
    end = result.events[-1]
    assert end["kind"] == "terminate" and end["elements"]["rp_km"] == pytest.approx(8000.0, abs=1.0)


def test_an_insertion_decided_after_periapsis_fires_at_once_and_says_how_late():
    """The anti-velocity retro fires at the conic's periapsis; decided 2 min past it, the burn
    cannot go back in time: it fires at the decision and reports the lateness."""
    result, _ = run_text('''mission "m" { epoch 2026-02-28T16:27:47.799 UTC }
spacecraft sc { mass 333.39 kg; motor retro { solid; delta_v 0.7 km/s } }
initial i at T0 { state cartesian ICRF Earth { r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s } }
insertion loi at periapsis(Moon) + 2 min { motor retro; strategy anti_velocity }
terminate after loi + 1 h
''')
    assert result.status == "ok", result.failure
    loi = next(e for e in result.events if e["name"] == "loi")
    fire = next(e for e in result.events if e["name"] == "loi_execute")
    assert loi["fired_late_s"] == pytest.approx(120.0, abs=5.0) and loi["delay_s"] == 0.0
    assert fire["et"] == loi["et"] and fire["dv_m_s"] == pytest.approx(700.0)


def _tilted_circle_text(method: str) -> str:
    """A circular lunar orbit at the trim's radius, 3 deg above the trim's inclination, with the
    vehicle 50 deg past the node when the trim is decided (the state given in ICRF)."""
    from mis.stdlib.conics import Elements, keplerian_to_cartesian
    from mis.stdlib.frames import body_equatorial

    rot = body_equatorial("Moon", to_et("2026-03-01T00:00:00"))
    el = Elements(2838.0, 0.0, math.radians(119.5), math.radians(30.0), 0.0, math.radians(50.0))
    x = keplerian_to_cartesian(el, 4902.800076)
    r, v = (", ".join(repr(float(c)) for c in rot.T @ part) for part in (x[:3], x[3:]))
    return f'''mission "plane change" {{
  epoch 2026-03-01T00:00:00 UTC
  propagator conic {{ center Moon }}
  center Moon
}}
spacecraft sc {{ mass 300 kg; engine main {{ isp 300 s }} }}
initial orbit at T0 {{ state cartesian ICRF Moon {{ r [{r}] km; v [{v}] km/s }} }}
trim tilt at T0 + 1 min {{
  orbit circular {{ center Moon; radius 2838 km; inclination 116.5 deg }}
  method {method}
  engine main
}}
terminate at T0 + 12 h
'''


@pytest.mark.parametrize("method", ["sun", "targeted"])
def test_a_plane_change_of_a_circle_costs_2_v_sin_half_angle_at_the_node(method):
    """MAESTRO §1.7 step 11: Sun's transfer departs from the best point of the orbit. From a circle
    of the desired radius that is a node, and the cost the closed form of a plane change there,
    2 v sin(theta/2) with v = sqrt(mu/r_d) and theta the angle between the initial and final orbit
    normals (22.94 m/s per degree, raeb-maestro §2.7), measured from the recorded states. Fired at
    the trim's own epoch (50 deg from the node) it cost 108.4 m/s (36 m/s per degree)."""
    result, rec = run_text(_tilted_circle_text(method))
    assert result.status == "ok", result.failure
    burns = [e for e in result.events if e.get("parent") == "tilt"]
    assert [b["name"] for b in burns] == ["tilt_depart", "tilt_arrive"]
    trim = next(e for e in result.events if e["name"] == "tilt")
    assert burns[0]["et"] > trim["et"] + 600.0  # it waited for the node
    (_, x0), (_, x1) = rec.states["sc"][0], rec.states["sc"][-1]
    h0, h1 = np.cross(x0[:3], x0[3:]), np.cross(x1[:3], x1[3:])
    theta = math.acos(float(h0 @ h1) / float(np.linalg.norm(h0) * np.linalg.norm(h1)))
    assert math.degrees(theta) == pytest.approx(3.0, abs=2e-3)  # less the lunar pole's motion over hours
    closed_form = 2.0 * math.sqrt(4902.800076 / 2838.0) * math.sin(theta / 2.0) * 1e3  # m/s
    total = sum(b["dv_m_s"] for b in burns)
    print(f"{method}: {total:.4f} m/s for {math.degrees(theta):.5f} deg, closed form {closed_form:.4f} m/s")
    assert total == pytest.approx(closed_form, rel=1e-4)
    assert result.final["elements"]["a_km"] == pytest.approx(2838.0, rel=1e-9)
    assert result.final["elements"]["e"] < 1e-9
