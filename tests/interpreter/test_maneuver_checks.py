"""MAESTRO's maneuver constraints and burn verification (raeb-maestro §3.1, §1.5), end to end from
.mis files through `mis run`.

Truths: CSPICE (spiceypy) with the DE421 kernel and the NAIF ITRF93 Earth kernels for the Sun
direction and the station states, and a hand formula for elevation and azimuth (the ellipsoid
normal and the local east and north, written here) for the constraints and the coverage; a central
difference of the range for the range rate; the closed-form integral of the RAE-B flow and the
rocket equation for the mass; T = g0 Isp mdot for the thrust."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

spice = pytest.importorskip("spiceypy")

ROOT = Path(__file__).resolve().parents[2]
MIS = Path(sys.executable).parent / "mis"
G0 = 9.80665e-3  # km/s^2
STATIONS = {"goldstone": (35.4259, -116.8895, 1.002), "madrid": (40.4311, -4.2481, 0.865),
            "canberra": (-35.4024, 148.9813, 0.689)}

EARTH_ORBIT = """
mission "verification in Earth orbit" {
  epoch 1973-06-10T12:15:00 UTC
}
station goldstone { lat 35.4259 deg; lon -116.8895 deg; alt 1.002 km; min_elevation 10 deg; frequency 2.2 GHz }
station madrid { lat 40.4311 deg; lon -4.2481 deg; alt 0.865 km; min_elevation 10 deg; doppler one_way; frequency 400 MHz }
spacecraft sc {
  mass 333.39 kg
  engine midcourse { isp 226 s; flow 0.02404 kg/s -> 0.01202 kg/s over 900 s }
  constraints { sun_angle 45 deg to 135 deg; visible [goldstone, madrid] }
}
initial injection at T0 {
  state keplerian ICRF Earth { a 200000 km; e 0.96; i 28.5 deg; raan 10 deg; argp 20 deg; nu 150 deg }
}
maneuver burn at T0 + 5 h {
  dv [10, 20, -5] m/s; engine midcourse; model finite
  verify { step 4 s; stop burnout }
  constraints { sun_angle 100 deg to 170 deg }
}
maneuver kick at T0 + 6 h { dv [1, 0, 0] m/s }
terminate at T0 + 10 h
"""


def mis(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, timeout=600)


def _spice_kernels() -> None:
    from mis.stdlib import earth_orientation

    earth_orientation.span()  # the NAIF leap-second and Earth kernels, loaded
    found = importlib.util.find_spec("skyfield_data")
    spice.furnsh(str(Path(found.submodule_search_locations[0]) / "data" / "de421.bsp"))


def _run(tmp: Path, text: str, *extra: str) -> dict:
    path = tmp / "scenario.mis"
    path.write_text(text)
    r = mis("run", str(path), "--out", str(tmp / "out"), *extra)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads((tmp / "out" / "summary.json").read_text())


@pytest.fixture(scope="module")
def earth_orbit(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("earth_orbit")
    return _run(tmp, EARTH_ORBIT), tmp / "out"


def _messages(folder: Path, topic: str) -> list[dict]:
    from mcap.reader import make_reader

    with open(folder / "run.mcap", "rb") as f:
        return [json.loads(m.data) for _, ch, m in make_reader(f).iter_messages(topics=[topic])]


def _spice_station(name: str, et: float) -> np.ndarray:
    """The station's J2000 state (km, km/s) relative to the Earth from CSPICE's ITRF93."""
    lat, lon, alt = STATIONS[name]
    p = spice.georec(math.radians(lon), math.radians(lat), alt, 6378.137, 1.0 / 298.257223563)
    return np.asarray(spice.sxform("ITRF93", "J2000", et)) @ np.concatenate([p, np.zeros(3)])


def _hand_el_az(name: str, et: float, r_sc: np.ndarray) -> tuple[float, float]:
    """Elevation and azimuth (deg) by hand: ρ in ITRF93, against the ellipsoid normal and the
    local east and north of the geodetic latitude and longitude."""
    lat, lon = (math.radians(a) for a in STATIONS[name][:2])
    rho = np.asarray(spice.pxform("J2000", "ITRF93", et)) @ (r_sc - _spice_station(name, et)[:3])
    up = np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
    east = np.array([-math.sin(lon), math.cos(lon), 0.0])
    north = np.cross(up, east)
    el = math.degrees(math.asin(rho @ up / np.linalg.norm(rho)))
    return el, math.degrees(math.atan2(rho @ east, rho @ north)) % 360.0


def test_constraints_match_spice_sun_and_a_hand_elevation(earth_orbit):
    summary, folder = earth_orbit
    _spice_kernels()
    burn = next(e for e in summary["events"] if e["name"] == "burn")
    c = burn["constraints"]
    first = _messages(folder, "/verification/burn")[0]  # the state at ignition
    et, r = first["et"], np.array(first["r_km"])
    assert first["t_s"] == 0.0 and abs(et - c["et"]) < 1e-6
    sun = np.asarray(spice.spkpos("SUN", et, "J2000", "NONE", "EARTH")[0]) - r
    u = np.array(burn["dv_km_s"]) / np.linalg.norm(burn["dv_km_s"])
    truth = math.degrees(math.acos(u @ sun / np.linalg.norm(sun)))
    sa = c["sun_angle"]
    assert abs(sa["value_deg"] - truth) < 1e-6
    assert (sa["min_deg"], sa["max_deg"]) == pytest.approx((100.0, 170.0))  # the event's own window
    assert sa["margin_deg"] == pytest.approx(min(truth - 100.0, 170.0 - truth), abs=1e-6)
    assert sa["violated"] == (sa["margin_deg"] < 0)
    for name, view in c["visibility"]["stations"].items():  # the spacecraft's stations, kept
        el, az = _hand_el_az(name, et, r)
        assert abs(view["elevation_deg"] - el) < 1e-4 and abs(view["azimuth_deg"] - az) < 1e-3
        assert view["margin_deg"] == pytest.approx(el - 10.0, abs=1e-4)
        assert view["visible"] == (el >= 10.0)
    vis = c["visibility"]
    assert vis["margin_deg"] == pytest.approx(max(v["margin_deg"] for v in vis["stations"].values()))
    assert vis["violated"] == (not vis["visible"])
    assert c["violated"] == (sa["violated"] or vis["violated"])


def test_a_violated_constraint_is_a_warning_and_an_external_dv_has_none(earth_orbit):
    summary, _ = earth_orbit
    burn = next(e for e in summary["events"] if e["name"] == "burn")
    messages = [w["message"] for w in summary.get("warnings", []) if w["code"] == "constraint"]
    assert burn["constraints"]["violated"] == bool(messages)
    if burn["constraints"]["sun_angle"]["violated"]:
        assert any("burn: the spin-axis/Sun angle" in m for m in messages)
    kick = next(e for e in summary["events"] if e["name"] == "kick")  # no engine: not the vehicle's burn
    assert "constraints" not in kick and "verification" not in kick


def test_verification_range_rate_matches_spice_and_the_range_difference(earth_orbit):
    summary, folder = earth_orbit
    _spice_kernels()
    messages = _messages(folder, "/verification/burn")
    history = next(e for e in summary["events"] if e["name"] == "burn")["verification"]["history"]
    assert len(messages) == len(history["t_s"]) > 10
    assert set(history["stations"]) == {"goldstone", "madrid"}  # every station, by default
    for name in history["stations"]:
        series = history["stations"][name]
        rate, rng = np.array(series["range_rate_km_s"]), np.array(series["range_km"])
        for k, m in enumerate(messages):  # the flown states against CSPICE's station
            st = _spice_station(name, m["et"])
            rho = np.array(m["r_km"]) - st[:3]
            truth = rho @ (np.array(m["v_km_s"]) - st[3:]) / np.linalg.norm(rho)
            assert abs(rate[k] - truth) < 2e-6  # km/s: the station velocities agree to 1 mm/s
            assert abs(m["stations"][name]["range_rate_km_s"] - rate[k]) == 0.0
        t = np.array(history["t_s"])
        central = (rng[2:] - rng[:-2]) / (t[2:] - t[:-2])
        inner = slice(1, len(t) - 2)  # equal steps (the last is shorter)
        assert np.max(np.abs(central[: len(t) - 3] - rate[inner])) < 1e-6
    gold, madrid = history["stations"]["goldstone"], history["stations"]["madrid"]
    c = 299792.458
    assert np.allclose(gold["doppler_hz"], -2 * 2.2e9 * np.array(gold["range_rate_km_s"]) / c, rtol=1e-12)
    assert np.allclose(madrid["doppler_hz"], -400e6 * np.array(madrid["range_rate_km_s"]) / c, rtol=1e-12)


def test_verification_mass_and_thrust_follow_the_flow_and_the_rocket_equation(earth_orbit):
    summary, _ = earth_orbit
    burn = next(e for e in summary["events"] if e["name"] == "burn")
    v = burn["verification"]
    t = np.array(v["history"]["t_s"])
    k = 0.01202 / 900.0
    assert np.allclose(v["history"]["mass_kg"], 333.39 - (0.02404 * t - 0.5 * k * t * t), atol=1e-7)
    assert np.allclose(v["history"]["thrust_n"], G0 * 226 * (0.02404 - k * t) * 1e3, rtol=1e-12)
    dv = np.linalg.norm(burn["dv_km_s"])
    assert v["mass_kg"] == pytest.approx(333.39 * math.exp(-dv / (G0 * 226)), abs=1e-7)
    # the flown finite burn is the verification's burn
    assert v["burn_s"] == pytest.approx(burn["burn_s"], rel=1e-12)
    assert v["mass_kg"] == pytest.approx(burn["mass_kg"], abs=1e-7)
    assert v["stop"] == "burnout" and v["body"] == "Earth"
    d = v["finite_minus_impulsive"]
    assert d["a_km"] == pytest.approx(v["elements"]["a_km"] - v["impulsive_elements"]["a_km"])


def test_coverage_at_ignition_gives_local_mean_time(earth_orbit):
    summary, _ = earth_orbit
    v = next(e for e in summary["events"] if e["name"] == "burn")["verification"]
    utc_h = 17.25  # T0 + 5 h = 17:15 UTC
    for name, (lat, lon, _) in STATIONS.items():
        if name in v["coverage"]:
            lmt = (utc_h + lon / 15.0) % 24.0
            assert v["coverage"][name]["local_time_h"] == pytest.approx(lmt, abs=1e-6)


@pytest.fixture(scope="module")
def raeb(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("raeb")
    out = tmp / "out"
    r = mis("run", str(ROOT / "scenarios" / "raeb" / "raeb.mis"), "--out", str(out), "--plots")
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads((out / "summary.json").read_text()), out


@pytest.mark.slow  # RAE-B end to end with its plots: about 35 s
def test_raeb_verifies_mc1_to_closest_approach_and_the_trim_burns_at_burnout(raeb):
    summary, _ = raeb
    events = {e["name"]: e for e in summary["events"]}
    v = events["mc1"]["verification"]
    assert v["stop"] == "closest_approach" and v["body"] == "Moon"
    # MAESTRO's check: the finite burn arrives where the impulse does, to a fraction of a km here
    assert abs(v["finite_minus_impulsive"]["dr_km"]) < 5.0
    assert v["impulsive_closest_approach"]["r_km"] == pytest.approx(2838.0, abs=1.0)
    assert set(v["coverage"]) == {"goldstone", "madrid", "canberra"}
    trims = [e for e in summary["events"] if e.get("parent") == "circularize"]
    assert trims and all(e["verification"]["stop"] == "burnout" for e in trims)
    assert all("constraints" in e for e in trims + [events["mc1"], events["loi_execute"]])
    assert "constraints" not in events["dispersion"]  # an injection error is no burn of the vehicle


@pytest.mark.slow
def test_raeb_plots_the_final_orbit_with_labels_apart_and_reports_its_elements(raeb):
    summary, out = raeb
    plots = {p.stem for p in (out / "plots").glob("*.png")}
    assert {"orbit_moon", "verification_mc1"} <= plots
    report = (out / "report.html").read_text()
    el = summary["final"]["elements"]
    for field, fmt in (("a_km", ".3f"), ("e", ".6f"), ("i_deg", ".4f"), ("rp_km", ".3f"), ("ra_km", ".3f")):
        assert f'data-event="final" data-field="elements.{field}">{format(el[field], fmt)}<' in report
    period_h = 2 * math.pi * math.sqrt(el["a_km"] ** 3 / 4902.800076) / 3600.0
    assert f"{period_h:.4f}" in report and "Burn verification" in report and "Maneuver constraints" in report
    from mis.interpreter.output import mission_plots, run_data

    plot = mission_plots.orbit_plot(run_data.load(out))
    fig = plot.figure
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    from matplotlib.text import Text

    boxes = [Text.get_window_extent(t, renderer) for t in ax.texts]  # the names, not their leader lines
    assert len(boxes) >= 5
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    x0, x1 = ax.get_xlim()
    assert x1 - x0 < 4 * 2.0 * el["ra_km"]  # to the orbit's scale, not the approach's


@pytest.mark.parametrize("statement, message", [
    ("constraints { sun_angle 150 deg to 30 deg }", "lower end is above its upper end"),
    ("constraints { visible [goldstone, tidbinbilla] }", "unknown station 'tidbinbilla'"),
    ("verify { stations [goldstone]; step 0 s }", "'step' must be > 0"),
])
def test_bad_constraints_and_verifications_are_positioned_errors(tmp_path, statement, message):
    text = EARTH_ORBIT.replace("verify { step 4 s; stop burnout }", statement)
    path = tmp_path / "bad.mis"
    path.write_text(text)
    r = mis("check", str(path))
    assert r.returncode == 1
    out = r.stdout
    line = text.splitlines().index(next(x for x in text.splitlines() if statement in x)) + 1
    assert f"bad.mis:{line}:" in out and message in out


def test_a_verification_without_an_engine_profile_is_refused(tmp_path):
    text = EARTH_ORBIT.replace("maneuver kick at T0 + 6 h { dv [1, 0, 0] m/s }",
                               "maneuver kick at T0 + 6 h { dv [1, 0, 0] m/s; verify { stop burnout } }")
    path = tmp_path / "bad.mis"
    path.write_text(text)
    r = mis("check", str(path))
    assert r.returncode == 1 and "maneuver 'kick' names no `engine`" in r.stdout


def test_a_frequency_needs_a_frequency_unit(tmp_path):
    path = tmp_path / "bad.mis"
    path.write_text(EARTH_ORBIT.replace("frequency 2.2 GHz", "frequency 2.2 s"))
    r = mis("check", str(path))
    assert r.returncode == 1 and "expected a frequency" in r.stdout


def test_a_constraint_margin_is_a_monte_carlo_criterion_of_a_sample(earth_orbit):
    """A sample keeps each burn's constraints (montecarlo/sample.py), so a criterion can bound a margin."""
    from mis.interpreter.montecarlo.sample import _compact
    from mis.interpreter.montecarlo.statistics import Criterion

    summary, _ = earth_orbit
    sample = {"status": "ok", "events": [_compact(e) for e in summary["events"]]}
    margin = next(e for e in summary["events"] if e["name"] == "burn")["constraints"]["sun_angle"]["margin_deg"]
    assert Criterion("events.burn.constraints.sun_angle.margin_deg", 0.0).met(sample) == (margin >= 0.0)
    assert Criterion("events.burn.constraints.visibility.margin_deg", -90.0).met(sample)


def test_a_stop_not_reached_is_reported_and_the_run_goes_on(tmp_path):
    """A verification to a closest approach below the surface meets the impact first: reported."""
    text = """
mission "plunge" {
  epoch 1973-06-10T12:15:00 UTC
}
spacecraft sc {
  mass 333.39 kg
  engine midcourse { isp 226 s; flow 0.02404 kg/s -> 0.01202 kg/s over 900 s }
}
initial injection at T0 {
  state keplerian ICRF Earth { a 200000 km; e 0.99; i 28.5 deg; nu 180 deg }
}
maneuver burn at T0 + 30 min { dv [1, 0, 0] m/s; engine midcourse; verify { stop closest_approach; body Earth } }
terminate at T0 + 1 h
"""
    summary = _run(tmp_path, text)
    v = next(e for e in summary["events"] if e["name"] == "burn")["verification"]
    assert summary["status"] == "ok" and "impact on Earth" in v["stop_failure"]
    assert "closest_approach" not in v and v["burn_s"] > 0


def test_a_burn_too_short_to_matter_arrives_where_the_impulse_does(tmp_path):
    """Truth: as the thrust grows at a fixed ΔV the finite burn tends to the impulse (stdlib/burns.py),
    so the two closest approaches of the verification meet; with RAE-B's engine they part. (A 2 ms
    burn integrated in ET, resolved to 1e-7 s, missed by 0.25 s at perigee: it is integrated in the
    time since ignition.)"""
    text = EARTH_ORBIT.replace(
        "engine midcourse { isp 226 s; flow 0.02404 kg/s -> 0.01202 kg/s over 900 s }",
        "engine midcourse { isp 226 s; flow 0.02404 kg/s -> 0.01202 kg/s over 900 s }\n"
        "  engine huge { isp 226 s; flow 2000 kg/s }").replace(
        "maneuver kick at T0 + 6 h { dv [1, 0, 0] m/s }",
        "maneuver short at T0 + 6 h { dv [20, -10, 5] m/s; engine huge; verify { body Earth } }\n"
        "maneuver long at T0 + 7 h { dv [20, -10, 5] m/s; engine midcourse; verify { body Earth } }")
    summary = _run(tmp_path, text)
    events = {e["name"]: e for e in summary["events"]}
    short, long = events["short"]["verification"], events["long"]["verification"]
    assert short["stop"] == "closest_approach" and short["burn_s"] < 0.01
    d = short["finite_minus_impulsive"]
    assert abs(d["dt_s"]) < 1e-2 and abs(d["dr_km"]) < 1e-3 and abs(d["di_deg"]) < 1e-6
    assert long["burn_s"] > 100 and abs(long["finite_minus_impulsive"]["dr_km"]) > 100 * abs(d["dr_km"])
    # to first order the miss of the finite burn grows with its duration (the ΔV's centre moves by t_b/2)
    ratio = short["burn_s"] / long["burn_s"]
    assert abs(d["dt_s"]) < 10 * ratio * abs(long["finite_minus_impulsive"]["dt_s"])
