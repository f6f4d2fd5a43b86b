"""Navigation of released probes (STEAP PROBE): the probe's covariance from the bus's at release,
propagated with the probe's STM and updated by the probe's own schedules; checked against an
independent finite-difference STM of the probe's conic, an information-form batch solution of the
same measurements, the bus's numbers without the probe schedule, `mis check` and `mis run`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from scenario_runs import Capture
from scenario_runs import run_text as run_text_in

from mis.interpreter.frontend.session import check_text
from mis.stdlib.kepler import kepler_step

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

MU_EARTH = 398600.436233
MIS = Path(sys.executable).parent / "mis"
SEPARATION = 1e-4  # km/s: separation_sigma 0.1 m/s
RANGE_SIGMA = 1.0  # km

HEADER = '''mission "probe nav" {
  epoch 2026-03-01T00:00:00 UTC
  propagator conic { center Earth }
  mode covariance
}
spacecraft bus {
  mass 500 kg
  probe lander { mass 50 kg; kind main }
  probe spare { mass 10 kg; kind main }
}
station center { geocentric }
initial injection at T0 {
  state cartesian ICRF Earth {
    r [6182.037261, -2068.183615, -880.406631] km
    v [1.889645198, 9.446122846, 5.170167732] km/s
  }
  covariance diag(1 km, 2 km, 0.5 km, 1 m/s, 0.5 m/s, 2 m/s)
}
measure bus_track from T0 + 10 min to T0 + 20 h every 1 h { range center { sigma 10 m } }
probe_release drop at T0 + 1 h {
  probe lander; dv [0.001, 0, 0] km/s; stop T0 + 10 h; separation_sigma 0.1 m/s
}
terminate at T0 + 12 h
'''
PROBE_TRACK = '''measure lander_track from T0 to T0 + 20 h every 30 min {
  vehicle lander
  range center { sigma 1 km }
}
'''
BIASED = PROBE_TRACK.replace("sigma 1 km", "sigma 1 km; bias 5 m consider")


def run_text(text: str) -> Capture:
    cap = Capture()
    run_text_in(text, "covariance", recorders=[cap])
    return cap


def conic(x0: np.ndarray, dt: float) -> np.ndarray:
    r, v = kepler_step(MU_EARTH, x0[:3], x0[3:], dt)
    return np.concatenate([r, v])


def fd_stm(x0: np.ndarray, dt: float) -> np.ndarray:
    """Central differences of the probe's two-body propagation (independent of the propagator's STM)."""
    steps = [1e-3] * 3 + [1e-6] * 3
    cols = []
    for i, h in enumerate(steps):
        e = np.zeros(6)
        e[i] = h
        cols.append((conic(x0 + e, dt) - conic(x0 - e, dt)) / (2 * h))
    return np.column_stack(cols)


def release(cap: Capture) -> tuple[float, np.ndarray, np.ndarray]:
    """The probe's release epoch, its state there and its covariance at release."""
    first = cap.covariances["lander"][0]
    t0, x0 = cap.states["lander"][0]
    assert abs(first["et"] - t0) < 1e-6
    return t0, x0, np.array(first["P"])


def scaled_error(p: np.ndarray, q: np.ndarray) -> float:
    d = np.sqrt(np.diag(q))
    return float(np.max(np.abs(p - q) / np.outer(d, d)))


@pytest.fixture(scope="module")
def coast() -> Capture:
    return run_text(HEADER)


@pytest.fixture(scope="module")
def tracked() -> Capture:
    return run_text(HEADER + PROBE_TRACK)


def test_release_covariance_is_the_bus_knowledge_plus_the_separation_error(coast):
    t0, _, p_rel = release(coast)
    bus = [c for c in coast.covariances["bus"] if abs(c["et"] - t0) < 1e-6][-1]
    expected = np.array(bus["P"]) + np.diag([0, 0, 0, *[SEPARATION**2] * 3])
    assert np.allclose(p_rel, expected, rtol=1e-12, atol=0)


def test_probe_covariance_without_measurements_is_phi_p_phi_t(coast):
    t0, x0, p_rel = release(coast)
    last = coast.covariances["lander"][-1]
    phi = fd_stm(x0, last["et"] - t0)
    expected = phi @ p_rel @ phi.T
    err = scaled_error(np.array(last["P"]), expected)
    print(f"no data: scaled |P - Φ P0 Φᵀ| max {err:.2e}; σ_r rss {last['sigma_rss_r_km']:.3f} km")
    assert err < 1e-6
    assert last["sigma_rss_r_km"] > 10 * np.sqrt(np.trace(p_rel[:3, :3]))  # the propagation did something


def test_probe_measurements_match_an_information_form_batch(coast, tracked):
    t0, x0, p_rel = release(tracked)
    last = tracked.covariances["lander"][-1]
    epochs = sorted({m["et"] for m in tracked.measurements if m.get("vehicle") == "lander"})
    assert len(epochs) == 19 and abs(epochs[0] - t0) < 1e-6 and abs(epochs[-1] - last["et"]) < 1e-6
    lam = np.linalg.inv(p_rel)  # information form: Λ = P0⁻¹ + Σ (H Φ)ᵀ R⁻¹ (H Φ), at the release
    for t in epochs:
        r = conic(x0, t - t0)[:3]
        h = np.concatenate([r / np.linalg.norm(r), np.zeros(3)]) @ fd_stm(x0, t - t0)
        lam += np.outer(h, h) / RANGE_SIGMA**2
    p_x = np.linalg.inv(lam)
    phi = fd_stm(x0, last["et"] - t0)
    expected = phi @ p_x @ phi.T
    err = scaled_error(np.array(last["P"]), expected)
    free = coast.covariances["lander"][-1]
    print(f"19 ranges: scaled |P - batch| max {err:.2e}; σ_r rss {last['sigma_rss_r_km']:.4f} km "
          f"(without data {free['sigma_rss_r_km']:.3f} km)")
    assert err < 1e-5
    assert last["sigma_rss_r_km"] < 0.2 * free["sigma_rss_r_km"]


def test_the_bus_is_unaffected_by_a_probe_schedule(coast):
    """The bus's plan ignores the probe's schedule, and its layout the probe schedule's bias."""
    tracked = run_text(HEADER + BIASED)

    def numbers(cap):
        return [(c["et"], c["P"], c.get("P_control")) for c in cap.covariances["bus"]]

    assert numbers(tracked) == numbers(coast)
    nav = tracked.result.navigation
    assert nav["parameters"] == []
    assert nav["measurements_processed"] == coast.result.navigation["measurements_processed"] == 12
    assert [m for m in tracked.measurements if m.get("vehicle") is None] == coast.measurements


def test_probe_report_counts_measurements_outside_its_flight(tracked):
    probes = tracked.result.navigation["probes"]
    # 41 epochs T0 .. T0 + 20 h: two before the release at T0 + 1 h, 20 after the stop at T0 + 10 h
    assert probes["lander"] == {"schedules": ["lander_track"], "measurements_processed": 19,
                                "measurements_skipped": 0, "measurements_before_release": 2,
                                "measurements_after_stop": 20}
    report = _stop(tracked)["covariance"]
    assert probes["lander"] == {k: v for k, v in report.items() if k in probes["lander"]}


def _stop(cap: Capture) -> dict:
    return next(e for e in cap.result.events if e["kind"] == "probe_release")["probe_stop"]


def mis(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, cwd=cwd, timeout=600)


@pytest.mark.parametrize(("vehicle", "message"), [
    ("landr", "unknown vehicle 'landr'"),
    ("spare", "schedule 'lander_track' measures probe 'spare', which no probe_release releases"),
])
def test_check_refuses_a_schedule_of_an_unknown_or_unreleased_vehicle(tmp_path, vehicle, message):
    f = tmp_path / "bad.mis"
    f.write_text(HEADER + PROBE_TRACK.replace("vehicle lander", f"vehicle {vehicle}"))
    line = (HEADER + PROBE_TRACK).splitlines().index("  vehicle lander") + 1
    done = mis("check", str(f), cwd=tmp_path)
    assert done.returncode == 1, done.stdout
    assert f"bad.mis:{line}:3: error: {message}" in done.stdout
    if vehicle == "landr":
        assert "lander" in done.stdout.split(message, 1)[1]  # did you mean


def test_run_writes_the_probe_covariance_to_summary_and_mcap(tmp_path):
    f = tmp_path / "probe.mis"
    f.write_text(HEADER + PROBE_TRACK)
    done = mis("run", str(f), "--mode", "covariance", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    stop = next(e for e in summary["events"] if e["kind"] == "probe_release")["probe_stop"]
    cov = stop["covariance"]
    assert cov["measurements_processed"] == 19 and len(cov["sigma_r_km"]) == 3 and "control" in cov
    assert summary["navigation"]["probes"]["lander"]["measurements_after_stop"] == 20
    topics: dict[str, list[dict]] = {}
    with open(tmp_path / "out" / "run.mcap", "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            topics.setdefault(channel.topic, []).append(json.loads(message.data))
    records = sorted(topics["/covariance/lander"], key=lambda r: r["et"])
    released = next(e for e in summary["events"] if e["kind"] == "probe_release")
    assert records[0]["et"] == pytest.approx(released["et"])
    assert records[-1]["et"] == pytest.approx(stop["et"])
    assert records[-1]["sigma_r_km"] == pytest.approx(cov["sigma_r_km"], rel=1e-12)
    assert len(records) == 1 + 19 + 0  # at release (and its measurement), then after each later one
    assert sum(1 for m in topics["/measurement/center"] if m.get("vehicle") == "lander") == 19


def test_a_mini_declaration_names_its_three_miniprobes():
    text = HEADER.replace("probe spare { mass 10 kg; kind main }", "probe minis { mass 10 kg; kind mini }") + \
        PROBE_TRACK + """measure all_minis at [T0 + 2 h] { vehicle minis; range center { sigma 1 km } }
measure second at [T0 + 3 h] { vehicle minis_2; range center { sigma 1 km } }
probe_release spin at T0 + 1 h { probe minis; spin_rate 60 deg/s; boom 2 m }
"""
    from mis.interpreter.navigation.covariance import main_schedules, probe_schedules

    s = check_text(text).loaded.scenario
    assert [x.name for x in main_schedules(s)] == ["bus_track"]
    assert [x.name for x in probe_schedules(s, "lander")] == ["lander_track"]
    assert [x.name for x in probe_schedules(s, "minis_1")] == ["all_minis"]
    assert [x.name for x in probe_schedules(s, "minis_2")] == ["all_minis", "second"]
