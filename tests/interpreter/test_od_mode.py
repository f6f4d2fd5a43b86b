"""`mis run FILE --mode od` end to end: a TDM of a known truth (a two-body arc, the conic
propagator; observations made here by the measurement plugins with seeded noise and written by
interpreter/output/tdm.py) read by `measure NAME { file "x.tdm" }`, estimated from an a priori 10
km and 10 m/s off; summary.json's `od` block, the /residual channels of run.mcap, OUT/estimate.opm
(read back by stdlib/opm.py) and OUT/estimate.oem; the loop closed by a scenario that starts from
`state opm "out/estimate.opm"` with its covariance; and the bad inputs (an unknown participant,
wrong units, a time outside the scenario, a missing, refused or malformed file, a schedule with
both a window and a file, od mode without data), each a positioned diagnostic and exit 1."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mis.interpreter.frontend.session import check_file
from mis.interpreter.output.tdm import tdm_message
from mis.stdlib import measurements as mm
from mis.stdlib.observations import GroundSite, RangePlugin, RangeRatePlugin
from mis.stdlib.opm import read_opm
from mis.stdlib.propagators.conic import ConicPropagator
from mis.stdlib.timescales import to_et

MIS = Path(sys.executable).parent / "mis"
EPOCH = "2026-02-28T16:27:47.799"
T0 = to_et(EPOCH)
X_TRUE = np.array([6575.751741, 95.812467, -149.113609, -0.2579063372, 9.5985733866, -5.2058632211])
STATIONS = {"goldstone": (35.4267, -116.89, 1.0), "madrid": (40.4314, -4.2481, 0.8),
            "canberra": (-35.4014, 148.9817, 0.7)}
OFFSET = np.array([6.0, -8.0, 0.0, 0.0, 0.006, -0.008])  # the a priori's error: 10 km, 10 m/s


def records(seed: int = 4, hours: float = 16.0, outliers: int = 0) -> list[dict]:
    """Range (10 m) and range rate (1 mm/s) of the truth from each station every 15 min."""
    rng = np.random.default_rng(seed)
    arc = ConicPropagator("Earth").propagate(T0, X_TRUE, T0 + hours * 3600.0)
    out = []
    for t in T0 + 1800.0 + 900.0 * np.arange(int(hours * 4) - 2):
        for name, (lat, lon, alt) in STATIONS.items():
            site = GroundSite(name, mm.GeodeticStation(np.radians(lat), np.radians(lon), alt), np.radians(10.0))
            for cls, kind, sigma in ((RangePlugin, "range", 0.010), (RangeRatePlugin, "range_rate", 1e-6)):
                got = cls(SimpleNamespace(sigma=sigma, bias=None, light_time=False), None, {"station": site},
                          kind).observe(float(t), arc.state(float(t)))
                if not isinstance(got, str):
                    out.append({"et": float(t), "kind": kind, "site": name,
                                "observed": got.value + rng.normal(0.0, sigma)})
    ranges = [r for r in out if r["kind"] == "range" and r["site"] == "madrid"]
    for r in ranges[3:3 + outliers]:  # a bad pass: 1 km off
        r["observed"] += 1.0
    return out


def scenario(tdm: str = "pass1.tdm", extra: str = "", mode: str = "od", window: str = "",
             stop: str = "T0 + 20 h") -> str:
    x = [float(v) for v in X_TRUE + OFFSET]
    stations = "\n".join(f"station {n} {{ lat {a} deg; lon {b} deg; alt {c} km; min_elevation 10 deg }}"
                         for n, (a, b, c) in STATIONS.items())
    return f"""mission "OD check" {{
  epoch {EPOCH} UTC
  propagator conic
  mode {mode}
}}
spacecraft probe {{ mass 500 kg }}
{stations}
initial injection at T0 {{
  state cartesian ICRF Earth {{ r [{x[0]!r}, {x[1]!r}, {x[2]!r}] km; v [{x[3]!r}, {x[4]!r}, {x[5]!r}] km/s }}
  covariance diag(10 km, 10 km, 10 km, 10 m/s, 10 m/s, 10 m/s)
}}
measure dsn {window}{{
  file "{tdm}"
  edit_sigma 3
  range goldstone {{ sigma 10 m }}
  range madrid {{ sigma 10 m }}
  range canberra {{ sigma 10 m }}
  range_rate goldstone {{ sigma 1 mm/s }}
  range_rate madrid {{ sigma 1 mm/s }}
  range_rate canberra {{ sigma 1 mm/s }}
}}
{extra}
terminate stop at {stop}
"""


def mis(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def write_tdm(folder: Path, recs: list[dict], name: str = "pass1.tdm") -> Path:
    path = folder / name
    path.write_text(tdm_message(recs, "probe").to_str("kvn"), encoding="ascii")
    return path


@pytest.fixture(scope="module")
def od_run(tmp_path_factory) -> tuple[Path, Path, list[dict]]:
    folder = tmp_path_factory.mktemp("od")
    recs = records(outliers=4)
    write_tdm(folder, recs)
    (folder / "od.mis").write_text(scenario(), encoding="utf-8")
    r = mis("run", str(folder / "od.mis"), "--out", str(folder / "out"))
    assert r.returncode == 0, r.stderr
    return folder, folder / "out", recs


def test_od_mode_recovers_the_truth_and_reports_the_fit(od_run):
    _, out, recs = od_run
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "od" and summary["status"] == "ok"
    block = summary["od"]
    assert block["converged"] and block["observations"] == len(recs)
    z = np.array(block["estimate"]["values"])
    sigma = np.array([block["covariance"]["sigma_total"][n] for n in ("x", "y", "z", "vx", "vy", "vz")])
    assert np.all(np.abs(z - X_TRUE) < 3.0 * sigma)
    assert np.linalg.norm((z - (X_TRUE + OFFSET))[:3]) > 10.0 * np.linalg.norm(sigma[:3])  # off the a priori
    post = block["residuals"]["postfit"]
    for station in post.values():
        for stats in station.values():
            assert 0.6 < stats["rms_sigma"] < 1.4
    assert block["residuals"]["prefit"]["madrid"]["range"]["rms_sigma"] > 100.0
    assert block["history"][0]["weighted_rms"] > 100.0 > block["history"][-1]["weighted_rms"]
    assert block["smoother"]["agrees_within_sigma"]
    # the bad pass: edited and reported
    assert block["edited_count"] >= 4 and post["madrid"]["range"]["edited"] >= 4
    assert sum(e["station"] == "madrid" and e["kind"] == "range" for e in block["edited"]) >= 4
    assert summary["events"][0]["od"]["edited"] == block["edited_count"]


def test_od_mode_writes_the_residuals_the_opm_and_the_oem(od_run):
    from mis.interpreter.output.run_data import load

    _, out, recs = od_run
    block = json.loads((out / "summary.json").read_text())["od"]
    run = load(out)
    residuals = [rec for site in run.residuals.values() for rec in site]
    assert len(residuals) == len(recs) and {"prefit", "edited", "residual", "sigma"} <= set(residuals[0])
    opm = read_opm((out / "estimate.opm").read_text(encoding="ascii"))
    assert to_et(opm.epoch, opm.time_system) == pytest.approx(T0, abs=1e-3)
    assert np.array([*opm.r_km, *opm.v_km_s]) == pytest.approx(np.array(block["estimate"]["values"]), rel=1e-13)
    assert np.array(opm.covariance) == pytest.approx(np.array(block["covariance"]["total"]), rel=1e-12, abs=1e-20)
    oem = (out / "estimate.oem").read_text(encoding="ascii")
    first = next(ln for ln in oem.splitlines() if ln.startswith("2026-02-28T16:27:47"))
    assert [float(v) for v in first.split()[1:]] == pytest.approx(block["estimate"]["values"], rel=1e-12)


def test_the_loop_a_scenario_starts_from_the_estimate_and_its_covariance(od_run):
    folder, out, _ = od_run
    block = json.loads((out / "summary.json").read_text())["od"]
    text = f"""mission "From OD" {{
  epoch {EPOCH} UTC
  propagator conic
}}
spacecraft probe {{ mass 500 kg }}
initial injection {{
  state opm "out/estimate.opm"
}}
terminate stop at T0 + 20 h
"""
    path = folder / "next.mis"
    path.write_text(text, encoding="utf-8")
    checked = check_file(path)
    assert not [d for d in checked.diagnostics if d.severity == "error"], checked.diagnostics
    e = checked.loaded.scenario.events[0]
    assert np.array([*e.state.r, *e.state.v]) == pytest.approx(np.array(block["estimate"]["values"]), rel=1e-13)
    assert np.array(e.covariance.matrix()) == pytest.approx(np.array(block["covariance"]["total"]), rel=1e-9)
    assert mis("run", str(path), "--mode", "covariance", "--out", str(folder / "next")).returncode == 0


def _errors(folder: Path, text: str) -> list:
    path = folder / "bad.mis"
    path.write_text(text, encoding="utf-8")
    return [d for d in check_file(path).diagnostics if d.severity == "error"]


def _tdm_text(recs: list[dict]) -> str:
    return tdm_message(recs, "probe").to_str("kvn")


@pytest.mark.parametrize("case, expected", [
    ("participant", "no participant of this segment (usuda, probe) is a station"),
    ("units", "RANGE_UNITS RU is not supported"),
    ("outside", "observation(s) outside the scenario"),
    ("keyword", "ANGLE_1 is not read by mis"),
    ("malformed", "is not a usable TDM"),
    ("missing", "no such TDM file: pass1.tdm"),
])
def test_a_bad_tdm_is_a_positioned_diagnostic(tmp_path, case, expected):
    recs = records(hours=4.0)
    text, stop = _tdm_text(recs), "T0 + 20 h"
    if case == "participant":
        text = re.sub(r"PARTICIPANT_1( *)= \w+", r"PARTICIPANT_1\1= usuda", text, count=1)
    elif case == "units":
        text = text.replace("RANGE_UNITS          = km", "RANGE_UNITS          = RU")
    elif case == "outside":
        stop = "T0 + 2 h"
    elif case == "keyword":
        text = text.replace("DOPPLER_INSTANTANEOUS =", "ANGLE_1 =", 1)
    elif case == "malformed":
        text = text.replace("DATA_STOP", "", 1)
    if case != "missing":
        (tmp_path / "pass1.tdm").write_text(text, encoding="ascii")
    errors = _errors(tmp_path, scenario(stop=stop))
    assert errors and expected in (errors[0].message + " ".join(errors[0].hints)), errors
    assert errors[0].span is not None and errors[0].span.line == 15  # at the `file "pass1.tdm"`
    if case in ("units", "malformed", "participant"):
        assert any(h.startswith("pass1.tdm:") for h in errors[0].hints)  # FILE:LINE:COL of the problem


def test_a_tdm_outside_the_scenario_folder_is_refused_and_run_exits_1(tmp_path):
    (tmp_path / "inner").mkdir()
    write_tdm(tmp_path, records(hours=4.0))
    path = tmp_path / "inner" / "od.mis"
    path.write_text(scenario(tdm="../pass1.tdm"), encoding="utf-8")
    r = mis("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "outside the scenario's folder" in r.stderr and "od.mis:15:" in r.stderr


def test_a_schedule_with_a_window_and_a_file_and_od_without_data_are_errors(tmp_path):
    write_tdm(tmp_path, records(hours=4.0))
    errors = _errors(tmp_path, scenario(window="from T0 to T0 + 1 h every 10 min "))
    assert any("either a window" in d.message for d in errors)
    path = tmp_path / "nodata.mis"
    text = scenario().replace('  file "pass1.tdm"\n', "").replace("measure dsn {", "measure dsn at [T0 + 1 h] {")
    path.write_text(text, encoding="utf-8")
    r = mis("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 1 and "od mode needs tracking data" in r.stderr and "Traceback" not in r.stderr


def test_od_plots_show_the_convergence_and_each_stations_residuals(od_run):
    pytest.importorskip("matplotlib")
    from mis.interpreter.output import plots
    from mis.interpreter.output.run_data import load

    _, out, recs = od_run
    run = load(out)
    made = {p.name: p for p in plots.figures(run)}
    stations = {r["site"] for r in recs}
    assert {"od_convergence", *(f"od_residuals_{s}" for s in stations)} <= set(made)
    assert "residuals" not in made  # post-fit residuals are plotted with their fit
    madrid = made["od_residuals_madrid"].figure.axes[0]
    lines = {ln.get_label(): ln for ln in madrid.get_lines()}
    assert any(label.startswith("edited (4") for label in lines)  # the bad pass, marked
    iterations = made["od_convergence"].figure.axes[0].get_lines()[0].get_xdata()
    assert len(iterations) == len(json.loads((out / "summary.json").read_text())["od"]["history"])


def test_the_report_has_an_orbit_determination_section(od_run):
    from mis.interpreter.output import report
    from mis.interpreter.output.run_data import load

    _, out, _ = od_run
    html = report.render(load(out))
    block = json.loads((out / "summary.json").read_text())["od"]
    assert "<h2>Orbit determination</h2>" in html
    rms = block["residuals"]["postfit"]["madrid"]["range"]["rms_sigma"]
    assert f'data-field="residuals.postfit.madrid.range.rms_sigma">{rms:.3f}<' in html


def test_data_past_a_maneuver_is_a_reported_failure(tmp_path):
    write_tdm(tmp_path, records(hours=4.0))
    path = tmp_path / "burn.mis"
    path.write_text(scenario(extra="maneuver burn at T0 + 2 h { dv [1, 0, 0] m/s }"), encoding="utf-8")
    r = mis("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 3 and "Traceback" not in r.stderr
    failure = json.loads((tmp_path / "out" / "summary.json").read_text())["failure"]
    assert "past a maneuver" in failure["message"]


def test_a_gm_is_a_solve_for_parameter_of_od_mode(tmp_path):
    write_tdm(tmp_path, records(hours=12.0))
    path = tmp_path / "gm.mis"
    path.write_text(scenario(extra="body Earth { gm_sigma 5 km^3/s^2 solve_for }"), encoding="utf-8")
    r = mis("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    block = json.loads((tmp_path / "out" / "summary.json").read_text())["od"]
    assert block["estimate"]["names"][6] == "gm.Earth" and block["dynamic"] == ["gm.Earth"]
    sigma = block["covariance"]["sigma_noise"]["gm.Earth"]
    assert sigma < 5.0 and abs(block["estimate"]["values"][6]) < 3.0 * sigma  # the truth flew GM as assumed
    assert block["smoother"]["agrees_within_sigma"]
