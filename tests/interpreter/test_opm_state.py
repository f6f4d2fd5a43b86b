"""`state opm "FILE"` (CCSDS 502.0-B-3 OPM as an initial state): an OPM written here from a known
Cartesian state runs exactly as `state cartesian` with that state; its covariance and epoch are
taken over; a missing, bad or unusable file, or an epoch that is not the event's, is a
positioned diagnostic of `mis check` and `mis run` (exit 1), never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from mis.interpreter.frontend.session import check_file, check_text

ROOT = Path(__file__).resolve().parents[2]
MIS = Path(sys.executable).parent / "mis"

R = (6575.751741, 95.812467, -149.113609)  # the translunar coast's injection, km
V = (-0.2579063372, 9.5985733866, -5.2058632211)  # km/s
EPOCH = "2026-02-28T16:27:47.799"
P = np.array([  # km², km²/s, km²/s²: positive definite, correlated
    [1.0, 0.1, 0.2, 1e-4, 4e-5, 7e-5],
    [0.1, 4.0, 0.3, 2e-4, 5e-5, 8e-5],
    [0.2, 0.3, 0.25, 3e-5, 6e-5, 9e-5],
    [1e-4, 2e-4, 3e-5, 1e-6, 1e-8, 2e-8],
    [4e-5, 5e-5, 6e-5, 1e-8, 2.5e-7, 3e-8],
    [7e-5, 8e-5, 9e-5, 2e-8, 3e-8, 4e-6],
])
AXES = ("X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT")


def opm_text(epoch: str = EPOCH, time_system: str = "UTC", frame: str = "ICRF", center: str = "EARTH",
             covariance: bool = True) -> str:
    lines = ["CCSDS_OPM_VERS = 3.0", "CREATION_DATE = 2026-059T00:00:00", "ORIGINATOR = MIS-TEST",
             "OBJECT_NAME = PROBE", "OBJECT_ID = 2026-999A", f"CENTER_NAME = {center}",
             f"REF_FRAME = {frame}", f"TIME_SYSTEM = {time_system}", f"EPOCH = {epoch}"]
    lines += [f"{k} = {x!r} [km]" for k, x in zip(AXES[:3], R, strict=True)]
    lines += [f"{k} = {x!r} [km/s]" for k, x in zip(AXES[3:], V, strict=True)]
    if covariance:
        lines += [f"C{AXES[i]}_{AXES[j]} = {float(P[i, j])!r}" for i in range(6) for j in range(i + 1)]
    return "\n".join(lines) + "\n"


def scenario(state: str, timing: str = f"at {EPOCH} UTC", extra: str = "") -> str:
    return f"""mission "OPM import" {{
  epoch {EPOCH} UTC
  propagator nbody {{ bodies [Earth, Moon, Sun]; rtol 1e-11; atol 1e-11 }}
}}
spacecraft probe {{ mass 500 kg }}
initial injection {timing} {{
  {state}
  {extra}
}}
terminate at T0 + 6 h
"""


CARTESIAN = (f"state cartesian ICRF Earth {{ r [{', '.join(map(repr, R))}] km; "
             f"v [{', '.join(map(repr, V))}] km/s }}")


def mis(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def run_final(path: Path, out: Path) -> dict:
    r = mis("run", str(path), "--out", str(out))
    assert r.returncode == 0, r.stderr
    return json.loads((out / "summary.json").read_text())["final"]


def checked_errors(path: Path) -> list[dict]:
    """`mis check --format json` of a file that must fail (exit 1): its diagnostics."""
    r = mis("check", str(path), "--format", "json")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    return json.loads(r.stdout)["files"][0]["diagnostics"]


@pytest.mark.slow
def test_an_opm_runs_as_the_cartesian_state_it_was_written_from(tmp_path):
    write(tmp_path, "data/injection.opm", opm_text())
    cartesian = run_final(write(tmp_path, "cartesian.mis", scenario(CARTESIAN)), tmp_path / "out_c")
    for name, timing in (("at.mis", f"at {EPOCH} UTC"), ("untimed.mis", "")):  # the OPM's epoch if none
        final = run_final(write(tmp_path, name, scenario('state opm "data/injection.opm"', timing)),
                          tmp_path / f"out_{name}")
        assert final["et"] == cartesian["et"]
        assert np.abs(np.subtract(final["r_km"], cartesian["r_km"])).max() < 1e-9
        assert np.abs(np.subtract(final["v_km_s"], cartesian["v_km_s"])).max() < 1e-12


def test_the_model_holds_the_cartesian_state_the_epoch_and_the_covariance(tmp_path):
    write(tmp_path, "injection.opm", opm_text(epoch="2026-059T16:28:56.983", time_system="TDB"))
    checked = check_file(write(tmp_path, "s.mis", scenario('state opm "injection.opm"', "")))
    assert checked.ok, checked.diagnostics
    e = checked.loaded.scenario.events[0]
    assert e.state.representation == "cartesian" and e.state.center == "Earth" and e.state.frame == "ICRF"
    assert e.state.r == R and e.state.v == V
    assert e.time.base == "epoch"
    assert (e.time.epoch.iso, e.time.epoch.scale) == ("2026-02-28T16:28:56.983", "TDB")
    assert np.array(e.covariance.matrix()) == pytest.approx(P, rel=1e-12, abs=1e-20)
    assert checked.graph.nodes["injection"].et == pytest.approx(e.time.epoch.et, abs=0)


def test_an_event_covariance_overrides_the_opms(tmp_path):
    write(tmp_path, "injection.opm", opm_text())
    given = "covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)"
    text = scenario('state opm "injection.opm"', extra=given)
    e = check_file(write(tmp_path, "s.mis", text)).loaded.scenario.events[0]
    assert e.covariance.sigma == (1.0, 1.0, 1.0, 1e-3, 1e-3, 1e-3) and e.covariance.correlation is None


def test_the_opm_covariance_starts_a_covariance_run(tmp_path):
    write(tmp_path, "injection.opm", opm_text())
    path = write(tmp_path, "s.mis", scenario('state opm "injection.opm"'))
    r = mis("run", str(path), "--mode", "covariance", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    first = json.loads((tmp_path / "out" / "summary.json").read_text())["events"][0]["covariance"]
    assert first["sigma_r_km"] == pytest.approx(np.sqrt(np.diag(P)[:3]), rel=1e-12)
    assert first["sigma_v_km_s"] == pytest.approx(np.sqrt(np.diag(P)[3:]), rel=1e-12)


def test_an_epoch_in_tt_or_tai_that_is_the_events_utc_epoch_matches(tmp_path):
    # TAI = UTC + 37 s, TT = TAI + 32.184 s
    for ts, iso in (("TAI", "2026-02-28T16:28:24.799"), ("TT", "2026-02-28T16:28:56.983")):
        write(tmp_path, "injection.opm", opm_text(epoch=iso, time_system=ts))
        checked = check_file(write(tmp_path, "s.mis", scenario('state opm "injection.opm"')))
        assert checked.ok, (ts, checked.diagnostics)


def test_an_epoch_that_is_not_the_events_is_reported_at_the_events_time(tmp_path):
    write(tmp_path, "injection.opm", opm_text())
    path = write(tmp_path, "s.mis", scenario('state opm "injection.opm"', "at T0 + 2 s"))
    (d,) = checked_errors(path)
    assert (d["line"], d["column"]) == (6, 22) and d["code"] == "opm-epoch"
    assert "is 2.000 s before the time of initial 'injection'" in d["message"]
    assert d["hints"][0] == f"injection.opm:9:9: EPOCH = {EPOCH}"
    write(tmp_path, "near.opm", opm_text(epoch="2026-02-28T16:27:47.7995"))  # within 1 ms
    assert check_file(write(tmp_path, "near.mis", scenario('state opm "near.opm"'))).ok


def test_a_missing_opm_is_reported_at_its_name_by_check_and_run(tmp_path):
    path = write(tmp_path, "s.mis", scenario('state opm "nowhere.opm"'))
    (d,) = checked_errors(path)
    assert (d["line"], d["column"], d["end_column"]) == (7, 13, 26)
    assert d["message"] == "no such OPM file: nowhere.opm" and str(tmp_path / "nowhere.opm") in d["hints"][0]
    r = mis("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 1 and "s.mis:7:13: error: no such OPM file: nowhere.opm" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "out").exists()


def test_every_problem_of_a_bad_opm_is_a_hint_with_its_line_and_column(tmp_path):
    text = opm_text().replace(f"X = {R[0]!r} [km]", "X = 65x [km]").replace("ORIGINATOR", "ORIGINATER")
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("Z_DOT")) + "\n"
    write(tmp_path, "bad.opm", text)
    (d,) = checked_errors(write(tmp_path, "s.mis", scenario('state opm "bad.opm"')))
    assert (d["line"], d["column"]) == (7, 13) and d["message"] == "bad.opm is not a usable OPM: 4 problems"
    assert d["hints"] == ["bad.opm:3:1: not a keyword of an OPM",  # the file's text is never echoed
                          "bad.opm:10:5: X is not a number",
                          "bad.opm:36:1: missing ORIGINATOR (required in an OPM)",
                          "bad.opm:36:1: missing Z_DOT (required in an OPM)"]


@pytest.mark.parametrize("edit, message, hint", [
    ({"frame": "TEME"},
     "injection.opm: REF_FRAME TEME is not supported: mis reads OPM states in ICRF or EME2000",
     "injection.opm:7:13: REF_FRAME TEME"),
    ({"time_system": "GPS"},
     "injection.opm: TIME_SYSTEM GPS is not supported: mis reads OPM epochs in UTC, TAI, TT, TDB",
     "injection.opm:8:15: TIME_SYSTEM GPS"),
    ({"center": "EARTH BARYCENTER"}, "injection.opm: CENTER_NAME EARTH BARYCENTER is not a body mis knows",
     "injection.opm:6:15: CENTER_NAME"),
    ({"frame": "ITRF2000", "time_system": "UT1"}, "injection.opm: mis cannot use this OPM (2 problems)",
     "injection.opm:7:13: REF_FRAME ITRF2000"),
])
def test_an_unsupported_frame_centre_or_time_system_is_refused(tmp_path, edit, message, hint):
    write(tmp_path, "injection.opm", opm_text(**edit))
    (d,) = checked_errors(write(tmp_path, "s.mis", scenario('state opm "injection.opm"')))
    assert (d["line"], d["column"]) == (7, 13) and d["message"].startswith(message)
    assert d["hints"][0].startswith(hint)


def test_eme2000_is_read_as_icrf(tmp_path):
    write(tmp_path, "injection.opm", opm_text(frame="EME2000"))
    checked = check_file(write(tmp_path, "s.mis", scenario('state opm "injection.opm"')))
    assert checked.ok and checked.loaded.scenario.events[0].state.frame == "EME2000"


def test_a_directory_or_a_binary_file_is_a_diagnostic(tmp_path):
    (tmp_path / "dir.opm").mkdir()
    (tmp_path / "bin.opm").write_bytes(b"\xff\xfe\x00")
    for name, words in (("dir.opm", "is a directory"), ("bin.opm", "not UTF-8")):
        (d,) = check_file(write(tmp_path, "s.mis", scenario(f'state opm "{name}"'))).diagnostics
        assert words in d.message and d.span is not None and (d.span.line, d.span.column) == (7, 13)


def test_without_a_file_the_path_is_relative_to_the_current_directory(tmp_path, monkeypatch):
    write(tmp_path, "injection.opm", opm_text())
    monkeypatch.chdir(tmp_path)
    assert check_text(scenario('state opm "injection.opm"')).ok


def test_the_json_form_holds_the_resolved_state_and_also_accepts_an_opm(tmp_path):
    write(tmp_path, "injection.opm", opm_text())
    path = write(tmp_path, "s.mis", scenario('state opm "injection.opm"', ""))
    r = mis("export", str(path), "--format", "json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    schema = json.loads((ROOT / "schema" / "mis.schema.json").read_text())
    jsonschema.validate(data, schema)
    event = data["events"][0]
    assert event["state"]["representation"] == "cartesian" and event["state"]["r"] == list(R)
    assert event["time"]["epoch"] == {"iso": EPOCH, "scale": "UTC"} and event["covariance"] is not None
    event.update(state={"representation": "opm", "file": "../injection.opm"}, time=None, covariance=None)
    jsonschema.validate(data, schema)
    json_path = write(tmp_path, "json/s.json", json.dumps(data))  # relative to the JSON file
    refused = check_file(json_path).diagnostics[0].message
    assert "outside the scenario's folder" in refused  # `..` needs a grant
    again = check_file(json_path, allow=[tmp_path])
    assert again.ok, again.diagnostics
    assert again.loaded.scenario.events[0].state.r == R
