"""Target-body ephemeris elements as uncertain parameters (STEAP PLND/MUND, (5.34), TARPRL) and the
actual world's element offsets. Truths: the offset ephemeris against r(elements + δ) evaluated
independently (mis.stdlib.conics) between the fit nodes; the TARPRL partials and the optical
measurement partials against central differences; the Θ column against a two-point difference of
full propagations with a 30x larger step; the actual trajectory of simulate mode against the linear
prediction Θ δ (and the generalized covariance's mean error against it); `mis check` diagnostics."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scenario_runs import checked_scenario, covariance_run

from mis.interpreter.run.execute import environment, make_propagator_for, run
from mis.interpreter.frontend.graph import build
from mis.interpreter.navigation.covariance import CovarianceLayer, difference_step, plan
from mis.interpreter.frontend.session import check_text
from mis.stdlib import ephemeris_elements as ee
from mis.stdlib.bodies import BODIES
from mis.stdlib.conics import (
    Elements,
    cartesian_to_keplerian,
    keplerian_to_cartesian,
    mean_to_true,
    true_to_mean,
)
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.frames import ARCSEC, ecliptic_j2000

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

MIS = Path(sys.executable).parent / "mis"
T_2026 = 8.25e8  # ET s, 2026-02-23
X0 = [6575.751741, 95.812467, -149.113609, -0.2579063372, 9.5985733866, -5.2058632211]

# A translunar coast (periapsis at the Moon 4000 km from its centre at T0 + 91.5 h), tracked from the
# ground for 20 h; BODY and EXTRA are filled per test.
TRANSLUNAR = '''mission "ephemeris" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
}}
{body}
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
  range goldstone {{ sigma 10 m }}
  range_rate madrid {{ sigma 1 mm/s }}
  range_rate canberra {{ sigma 1 mm/s }}
}}
{extra}
predict p at T0 + 21 h {{ to soi_entry(Moon) }}
terminate stop at T0 + 22 h
'''

OPTICAL = '''sensor cam { }
star sirius { ra 101.287 deg; dec -16.716 deg }
star vega { ra 279.235 deg; dec 38.784 deg }
measure optical from T0 + 10 h to T0 + 20 h every 20 min {
  star_planet_angle cam { star sirius; body Moon; sigma 1 arcsec }
  star_planet_angle cam { star vega; body Moon; sigma 1 arcsec }
  planet_diameter cam { body Moon; sigma 1 arcsec }
}'''


def covariance_text_run(text: str):
    return covariance_run(checked_scenario(text))


# The moved position straight from the elements: the finite differences of the TARPRL partials.
def displacement(eph: Ephemeris, body: str, ets: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """(n, 3) ICRF r(el(t) + δ) − r(el(t)) of `body` about its primary (exactly 0 for δ = 0)."""
    el = ee.elements(eph, body, ets)
    return (ee.positions(el + np.asarray(delta, dtype=float)) - ee.positions(el)) @ ecliptic_j2000()


def _independent_offset(eph: Ephemeris, body: str, et: float, delta: np.ndarray) -> np.ndarray:
    """r(el + δ) − r(el) of `body` about its primary through the scalar conics routines (ICRF)."""
    rot = ecliptic_j2000()
    x = eph.state(body, BODIES[body].parent, et)
    mu = BODIES[body].gm + BODIES[BODIES[body].parent].gm
    el = cartesian_to_keplerian(np.concatenate((rot @ x[:3], rot @ x[3:])), mu)
    m = true_to_mean(el.nu, el.e)
    a, e, i, raan, argp = np.array([el.a, el.e, el.i, el.raan, el.argp]) + delta[:5]
    moved = Elements(a, e, i, raan, argp, mean_to_true(m + delta[5], e))
    return rot.T @ (keplerian_to_cartesian(moved, mu)[:3] - keplerian_to_cartesian(el, mu)[:3])


@pytest.mark.parametrize(("body", "delta"), [
    ("Moon", np.array([1.0, 1e-7, 2 * ARCSEC, 1 * ARCSEC, 1 * ARCSEC, 1 * ARCSEC])),
    ("Mars", np.array([5.0, 1e-8, 0.01 * ARCSEC, 0.01 * ARCSEC, 0.01 * ARCSEC, 0.01 * ARCSEC])),
])
def test_offset_ephemeris_reproduces_the_moved_elements_between_the_fit_nodes(body, delta):
    env = Environment(Ephemeris())
    names = {f"ephem.{body}.{el}": d for el, d in zip(ee.ELEMENTS, delta, strict=True)}
    moved = env.shifted(names)
    center = BODIES[body].parent
    rng = np.random.default_rng(3)
    worst, size = 0.0, 0.0
    for et in T_2026 + rng.uniform(0.0, 60 * 86400.0, 40):  # arbitrary times, between the nodes
        want = _independent_offset(env.ephemeris, body, et, delta)
        got = moved.state(body, center, et)[:3] - env.state(body, center, et)[:3]
        worst, size = max(worst, float(np.linalg.norm(got - want))), max(size, float(np.linalg.norm(want)))
        for other in ("Sun", "Jupiter", "Venus"):  # the other bodies stay where they were
            before, after = env.ephemeris.barycentric(other, et), moved.ephemeris.barycentric(other, et)
            np.testing.assert_array_equal(after, before)
    assert size > 0.5
    assert worst < 1e-3 * size  # ≪ the offset (measured: ~3e-10 of it)
    if body == "Moon":  # the Earth–Moon barycentre stays; the Earth takes 1/82 of the offset
        me, mm = BODIES["Earth"].gm, BODIES["Moon"].gm

        def emb(eph: Ephemeris) -> np.ndarray:
            return (me * eph.barycentric("Earth", T_2026) + mm * eph.barycentric("Moon", T_2026)) / (me + mm)

        assert np.linalg.norm(emb(moved.ephemeris) - emb(env.ephemeris)) < 1e-7
    # no offset: the very ephemeris
    assert env.shifted({f"ephem.{body}.a": 0.0}).ephemeris is env.ephemeris


def test_an_environment_shifts_gm_and_ephemeris_together():
    env = Environment(Ephemeris(), gm_scales={"Moon": 1.01})
    moved = env.shifted({"gm.Moon": 1e-3, "ephem.Moon.mean_anomaly": 1e-6})
    assert moved.gm("Moon") == pytest.approx(env.gm("Moon") + 1e-3, rel=1e-15)
    d = moved.state("Moon", "Earth", T_2026) - env.state("Moon", "Earth", T_2026)
    assert 0.3 < np.linalg.norm(d[:3]) < 0.5  # ≈ a δM
    with pytest.raises(ValueError, match="ephem.Moon.inclination"):
        env.shifted({"ephem.Moon.inclination": 1e-6})
    with pytest.raises(ValueError, match="no primary"):
        env.shifted({"ephem.Sun.a": 1.0})


@pytest.mark.parametrize("body", ["Moon", "Mars"])
def test_tarprl_position_partials_match_central_differences_column_by_column(body):
    eph = Ephemeris()
    jac = ee.position_partials(eph, body, T_2026)
    steps = np.array([1e-7 * BODIES[body].a_parent, 1e-7, 1e-7, 1e-7, 1e-7, 1e-7])
    for j, h in enumerate(steps):
        d = np.zeros(6)
        d[j] = h
        plus = displacement(eph, body, np.array([T_2026]), d)[0]
        minus = displacement(eph, body, np.array([T_2026]), -d)[0]
        numeric = (plus - minus) / (2 * h)
        assert np.linalg.norm(jac[:, j] - numeric) < 1e-6 * np.linalg.norm(numeric), ee.ELEMENTS[j]


def test_optical_measurement_partials_match_central_differences_of_the_moved_moon():
    s = checked_scenario(TRANSLUNAR.format(body="", extra=OPTICAL))
    env = environment(s)
    graph = build(s, s.mission.epoch.et, {})
    items = [p for p in plan(s, graph, env) if p.schedule == "optical"][:3]
    et = items[0].et
    x = make_propagator_for(s)(env).propagate(s.mission.epoch.et, np.array(X0), et).x1
    for item in items:
        obs = item.plugin.observe(et, x)
        for element in ("a", "i", "mean_anomaly"):
            name = f"ephem.Moon.{element}"
            h = difference_step(env, name, "Moon") * 10
            values = [item.plugin.shifted({name: sign * h}).observe(et, x).value for sign in (1.0, -1.0)]
            numeric = (values[0] - values[1]) / (2 * h)
            assert obs.partials[name] == pytest.approx(numeric, rel=1e-5), (obs.kind, name)
        assert "ephem.Earth.a" not in obs.partials  # the Earth moving about the Sun carries the Moon along


def test_theta_column_matches_a_two_point_difference_with_a_larger_step():
    s = checked_scenario(TRANSLUNAR.format(body="body Moon { ephemeris_sigma consider { a 1 km; i 1 arcsec; "
                                        "mean_anomaly 1 arcsec } }", extra=""))
    env, make = environment(s), make_propagator_for(s)
    t0 = s.mission.epoch.et
    nav = CovarianceLayer(s, build(s, t0, {}), env, make)
    assert set(nav.layout.dynamic_consider) == {"ephem.Moon.a", "ephem.Moon.i", "ephem.Moon.mean_anomaly"}
    t1 = t0 + 90 * 3600.0  # 1.5 h before periapsis, 11000 km from the Moon
    thetas = nav.thetas(t0, np.array(X0), t1)
    for name, theta in thetas.items():
        h = 30 * difference_step(env, name, "Moon")
        ends = [make(env.shifted({name: sign * h})).propagate(t0, np.array(X0), t1).x1 for sign in (1, -1)]
        numeric = (ends[0] - ends[1]) / (2 * h)
        assert np.linalg.norm(theta - numeric) < 1e-4 * np.linalg.norm(numeric), name
    assert np.linalg.norm(thetas["ephem.Moon.i"][:3]) > 1e3  # km/rad: the approach feels the Moon's place


@pytest.fixture(scope="module")
def covariance_runs():
    consider = "body Moon { ephemeris_sigma consider { a 1 km; i 1 arcsec; mean_anomaly 1 arcsec } }"
    solve = "body Moon { ephemeris_sigma solve_for { a 10 km; i 10 arcsec; mean_anomaly 10 arcsec } }"
    return {
        "none": covariance_text_run(TRANSLUNAR.format(body="", extra="")),
        "consider": covariance_text_run(TRANSLUNAR.format(body=consider, extra="")),
        "ground": covariance_text_run(TRANSLUNAR.format(body=solve, extra="")),
        "optical": covariance_text_run(TRANSLUNAR.format(body=solve, extra=OPTICAL)),
    }


def _bplane(result) -> dict:
    return next(e for e in result.events if e["name"] == "p")["bplane"]


def test_a_considered_moon_ephemeris_inflates_the_bplane_at_arrival(covariance_runs):
    none, consider = _bplane(covariance_runs["none"][0]), _bplane(covariance_runs["consider"][0])
    # measured: B·T 1.28 -> 1.75 km, B·R 1.41 -> 1.57 km (the Moon's own 1 km, 1.9 km in i and M)
    assert consider["sigma_bdt_km"] > 1.2 * none["sigma_bdt_km"]
    assert consider["sigma_bdr_km"] > 1.05 * none["sigma_bdr_km"]
    assert consider["control"]["sigma_bdt_km"] > none["control"]["sigma_bdt_km"]
    last = covariance_runs["consider"][1][-1]["parameters"]
    assert last["ephem.Moon.a"] == pytest.approx(1.0, rel=1e-9)  # consider: never estimated
    assert last["ephem.Moon.i"] == pytest.approx(ARCSEC, rel=1e-9)


def test_optical_measurements_of_the_moon_estimate_its_elements(covariance_runs):
    ground = covariance_runs["ground"][1][-1]["parameters"]
    optical = covariance_runs["optical"][1][-1]["parameters"]
    # measured: i 10 -> 10.0 arcsec from the ground alone, -> 1.35 arcsec with the star-Moon angles
    assert ground["ephem.Moon.i"] > 0.95 * 10 * ARCSEC
    assert optical["ephem.Moon.i"] < 0.2 * 10 * ARCSEC
    assert optical["ephem.Moon.mean_anomaly"] < 0.3 * 10 * ARCSEC
    with_optics, ground_only = (_bplane(covariance_runs[k][0]) for k in ("optical", "ground"))
    assert with_optics["sigma_bdr_km"] < 0.5 * ground_only["sigma_bdr_km"]


SIMULATED = '''mission "offset" {
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody { bodies [Earth, Moon, Sun] }
}
world actual {
  ephemeris_offset Moon { a 0.5 km; i 2 arcsec }
  initial_covariance diag(1e-9 km, 1e-9 km, 1e-9 km, 1e-12 km/s, 1e-12 km/s, 1e-12 km/s)
}
initial injection at T0 {
  state cartesian ICRF Earth {
    r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s
  }
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}
terminate stop at T0 + 90 h
'''


def test_the_actual_world_offset_moves_the_trajectory_by_theta_delta():
    s = checked_scenario(SIMULATED)
    sim = run(s, "simulate", None, [], seed=1)
    assert sim.status == "ok", sim.failure
    d = sim.simulation["final"]["actual_deviation"]
    actual = np.array(d["r_km"] + d["v_km_s"])
    env, make = environment(s), make_propagator_for(s)
    t0 = s.mission.epoch.et
    t1 = t0 + 90 * 3600.0
    linear = np.zeros(6)
    for name, delta in (("ephem.Moon.a", 0.5), ("ephem.Moon.i", 2 * ARCSEC)):
        h = difference_step(env, name, "Moon")
        ends = [make(env.shifted({name: sign * h})).propagate(t0, np.array(X0), t1).x1 for sign in (1, -1)]
        linear += (ends[0] - ends[1]) / (2 * h) * delta
    assert np.linalg.norm(actual[:3]) > 0.1  # km
    assert np.linalg.norm(actual[:3] - linear[:3]) < 0.03 * np.linalg.norm(linear[:3])
    assert np.linalg.norm(actual[3:] - linear[3:]) < 0.03 * np.linalg.norm(linear[3:])
    # the generalized covariance (no data: x̂ = 0) has the mean error −(actual deviation), (8.23)
    cov = run(s, "covariance", None, [])
    assert cov.status == "ok", cov.failure
    mean = np.array(cov.navigation["actual"]["actual"]["mean_r_km"])
    assert np.linalg.norm(mean + actual[:3]) < 0.03 * np.linalg.norm(actual[:3])


BAD = '''mission "bad" {
  epoch 2026-02-28T16:27:47.799 UTC
}
body Moon { ephemeris_sigma consider { a 1 km; inclination 1 arcsec } }
body Sun { ephemeris_sigma { a 1 km } }
body Earth { ephemeris_sigma solve_for { a 0 km; e -1e-7 } }
world actual { ephemeris_offset Sun { a 1 km } }
initial injection at T0 {
  state cartesian ICRF Earth { r [6575.75, 95.81, -149.11] km; v [-0.2579, 9.5986, -5.2059] km/s }
}
terminate at T0 + 1 h
'''


def test_bad_ephemeris_parameters_are_positioned_diagnostics(tmp_path):
    path = tmp_path / "bad.mis"
    path.write_text(BAD)
    out = subprocess.run([str(MIS), "check", str(path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 1
    text = out.stdout + out.stderr
    assert "bad.mis:4:48: error: unknown key 'inclination'" in text
    assert "hint: known: a, argp, e, i, mean_anomaly, raan" in text
    assert "bad.mis:5:12: error: Sun orbits no primary: it has no ephemeris elements" in text
    assert "bad.mis:6:42: error: 'a' must be > 0" in text
    assert "bad.mis:6:50: error: 'e' must be > 0" in text
    assert "bad.mis:7:33: error: Sun orbits no primary" in text


def test_a_block_whose_fields_were_refused_gets_no_second_error_for_being_empty():
    """Wrong units drop the fields; the block's own check ("give at least one element") would only
    repeat that, so it is said only of a block written empty."""
    def errors(body: str) -> list[str]:
        source = BAD.split("body Moon")[0] + body + "\ninitial injection at T0 {" + BAD.split("initial injection at T0 {")[1]
        return [d.message for d in check_text(source).diagnostics if d.severity == "error"]

    wrong_units = errors("body Moon { ephemeris_sigma consider { a 1 deg; i 2 km } }")
    assert wrong_units == ["expected a length (e.g. km), but 'deg' is an angle",
                           "expected an angle (e.g. deg), but 'km' is a length"]
    assert errors("body Moon { ephemeris_sigma consider { } }") == [
        "give at least one element: a, e, i, raan, argp, mean_anomaly"]
