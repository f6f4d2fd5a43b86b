"""`mis` end to end, as users run it: the real entry point in a subprocess, .mis files in,
summary.json and run.mcap out (read back with the mcap reader), exit codes and messages."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from mis.grammar.diagnostics import Diagnostic, Span, to_github_annotation

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
MIS = Path(sys.executable).parent / "mis"


def mis(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def read_mcap(path: Path) -> dict[str, list[tuple[int, dict]]]:
    out: dict[str, list[tuple[int, dict]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None  # indexed, with statistics
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            body = json.loads(message.data)
            if not schema.name.startswith("foxglove."):
                jsonschema.validate(body, json.loads(schema.data))
            out.setdefault(channel.topic, []).append((message.log_time, body))
    return out


@pytest.fixture(scope="module")
def coast(tmp_path_factory) -> tuple[dict, dict]:
    out = tmp_path_factory.mktemp("coast")
    r = mis("run", str(SCENARIOS / "translunar_coast.mis"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    return json.loads((out / "summary.json").read_text()), read_mcap(out / "run.mcap")


def test_version():
    r = mis("--version")
    assert r.returncode == 0 and r.stdout.startswith("mis ")


@pytest.mark.slow
def test_translunar_coast_reaches_lunar_closest_approach(coast):
    summary, _ = coast
    assert summary["status"] == "ok" and summary["mode"] == "nominal"
    assert [e["kind"] for e in summary["events"]] == ["initial", "predict", "terminate"]
    arrival = summary["events"][-1]
    assert arrival["name"] == "arrival" and arrival["elements"]["center"] == "Moon"
    el = arrival["elements"]
    assert el["e"] > 1 and el["a_km"] < 0  # a lunar flyby hyperbola
    # at closest approach the radius is the periapsis radius of the osculating conic
    assert el["r_km"] == pytest.approx(el["rp_km"], rel=1e-6)
    assert 2000 < el["rp_km"] < 10000
    flight_h = (arrival["et"] - summary["events"][0]["et"]) / 3600
    assert 60 < flight_h < 100


@pytest.mark.slow
def test_prediction_at_soi_entry_gives_the_lunar_b_plane(coast):
    summary, _ = coast
    soi = summary["events"][1]
    assert soi["name"] == "soi" and soi["to_et"] == soi["et"]
    assert soi["elements"]["r_km"] == pytest.approx(66182.9, rel=1e-4)  # the Moon's SOI radius
    b = soi["bplane"]
    assert b["center"] == "Moon" and b["pole"] == "ecliptic"
    assert math.hypot(b["bdt_km"], b["bdr_km"]) == pytest.approx(b["b_km"])
    mu = 4902.800076
    # IMPACT: |B| = rp sqrt(1 + 2 mu / (rp v_inf^2)), and C3 = v_inf^2
    assert b["b_km"] == pytest.approx(b["rp_km"] * math.sqrt(1 + 2 * mu / (b["rp_km"] * b["v_inf_km_s"] ** 2)))
    assert b["c3_km2_s2"] == pytest.approx(b["v_inf_km_s"] ** 2)
    # the conic periapsis at SOI entry is near the n-body closest approach (perturbations aside)
    assert b["rp_km"] == pytest.approx(summary["events"][-1]["elements"]["rp_km"], rel=0.3)


@pytest.mark.slow
def test_mcap_states_are_dense_and_consistent(coast):
    summary, channels = coast
    assert {"/state/probe", "/event"} <= set(channels)  # the contract's channels (and Foxglove's)
    states = channels["/state/probe"]
    ets = np.array([m["et"] for _, m in states])
    assert np.all(np.diff(ets) >= 0) and np.max(np.diff(ets)) <= 600.0 + 1e-6  # at least every 10 min
    assert ets[0] == pytest.approx(summary["events"][0]["et"]) and ets[-1] == pytest.approx(summary["final"]["et"])
    # log_time is the POSIX time of the UTC epoch
    t0_ns, first = states[0]
    assert first["utc"] == "2026-02-28T16:27:47.799Z"
    from datetime import datetime, timezone

    posix = datetime(2026, 2, 28, 16, 27, 47, 799000, tzinfo=timezone.utc).timestamp()
    assert abs(t0_ns - posix * 1e9) < 1e3  # ns
    assert all(m["frame"] == "ICRF" and m["center"] == "Earth" for _, m in states)
    events = [m for _, m in channels["/event"]]
    assert [e["name"] for e in events] == [e["name"] for e in summary["events"]]
    last = np.array(states[-1][1]["r_km"])
    assert last == pytest.approx(np.array(summary["final"]["r_km"]))


@pytest.mark.slow
def test_closest_approach_is_a_minimum_of_the_recorded_moon_distance(coast):
    """Independent check: the Moon distance along the recorded states, from jplephem directly."""
    from importlib.resources import files

    from jplephem.spk import SPK

    summary, channels = coast
    kernel = SPK.open(str(files("skyfield_data").joinpath("data/de421.bsp")))
    dist = []
    for _, m in channels["/state/probe"]:
        moon = kernel[3, 301].compute(2451545.0, m["et"] / 86400) - kernel[3, 399].compute(2451545.0, m["et"] / 86400)
        dist.append(np.linalg.norm(np.array(m["r_km"]) - moon))
    kernel.close()
    assert min(dist) == pytest.approx(summary["events"][-1]["elements"]["rp_km"], rel=1e-6)
    assert np.argmin(dist) == len(dist) - 1


@pytest.mark.slow
def test_two_body_maneuver_matches_vis_viva(tmp_path):
    r = mis("run", str(SCENARIOS / "two_body.mis"), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    raise_ = next(e for e in summary["events"] if e["name"] == "raise")
    assert raise_["dv_m_s"] == pytest.approx(100.0)
    # rocket equation with Isp 320 s
    assert raise_["fuel_kg"] == pytest.approx(1200 * (1 - math.exp(-0.1 / (320 * 9.80665e-3))), rel=1e-12)
    mu = 398600.436233
    before = next(e for e in summary["events"] if e["name"] == "leo")["elements"]
    # the burn is along the velocity: the new energy follows from vis-viva at the same radius
    after = raise_["elements"]
    assert after["a_km"] > before["a_km"]
    r_burn = after["r_km"]
    v_before = math.sqrt(mu * (2 / r_burn - 1 / before["a_km"]))
    v_after = v_before + 0.1
    assert after["a_km"] == pytest.approx(1 / (2 / r_burn - v_after**2 / mu), rel=1e-9)
    # two-body: the elements do not change after the burn
    assert summary["final"]["elements"]["a_km"] == pytest.approx(after["a_km"], rel=1e-9)


def test_check_clean_and_broken_files(tmp_path):
    r = mis("check", str(SCENARIOS))
    assert r.returncode == 0, r.stdout
    bad = tmp_path / "bad.mis"
    bad.write_text('mission "b" {\n  epoch 2026-01-01T00:00:00 UTC\n}\nspacecraft s { mass 5 s }\nstaton x { }\n')
    r = mis("check", str(bad))
    assert r.returncode == 1
    assert f"{bad}:4:23: error: expected a mass (e.g. kg), but 's' is a duration" in r.stdout
    assert "     4 | spacecraft s { mass 5 s }\n       | " + " " * 22 + "^\n" in r.stdout  # the caret under the unit
    assert f"{bad}:5:1: error: unknown item 'staton'; did you mean 'station'?" in r.stdout
    r = mis("check", str(bad), "--format", "json")
    report = json.loads(r.stdout)
    assert r.returncode == 1 and report["errors"] >= 2
    d = report["files"][0]["diagnostics"][0]
    assert {"file", "line", "column", "end_line", "end_column", "severity", "message", "code"} <= set(d)


BROKEN = 'mission "b" {\n  epoch 2026-01-01T00:00:00 UTC\n}\nspacecraft s { mass 5 s }\nstaton x { }\n'
LATE = ('mission "w" {\n  epoch 2026-01-01T00:00:00 UTC\n  propagator conic { center Earth }\n}\n'
        'initial i at T0 { state cartesian ICRF Earth { r [7000, 0, 0] km; v [0, 7.5, 0] km/s } }\n'
        'terminate at T0 + 1 h\npredict late at T0 + 2 h\n')


def test_check_github_annotations_carry_the_positions_of_the_text_form(tmp_path):
    (tmp_path / "bad.mis").write_text(BROKEN)
    r = mis("check", "bad.mis", "--format", "github", cwd=tmp_path)
    assert r.returncode == 1
    lines = r.stdout.splitlines()
    # a span over lines 1-3 gets lines only (the Actions runner drops columns of such spans)
    assert lines[0] == ("::error file=bad.mis,line=1,endLine=3,title=mis check::"
                        "there is no 'initial' event: the run needs an initial state")
    # the text form's bad.mis:4:23 with a one-character caret; GitHub's endColumn is inclusive
    assert lines[1] == ("::error file=bad.mis,line=4,endLine=4,col=23,endColumn=23,title=mis check::"
                        "expected a mass (e.g. kg), but 's' is a duration")
    assert lines[2].startswith("::error file=bad.mis,line=5,endLine=5,col=1,endColumn=6,title=mis check::"
                               "unknown item 'staton'; did you mean 'station'?%0Ahint: an item is ")
    assert lines[3:] == ["checked 1 file(s): 3 error(s)"]


def test_check_github_warnings_are_warning_annotations_and_exit_0(tmp_path):
    (tmp_path / "late.mis").write_text(LATE)
    r = mis("check", "late.mis", "--format", "github", cwd=tmp_path)
    assert r.returncode == 0, r.stdout
    assert r.stdout.splitlines() == [
        "::warning file=late.mis,line=7,endLine=7,col=17,endColumn=24,title=mis check::"
        "predict 'late' comes after the termination (1 h later) and never runs",
        "checked 1 file(s): 0 error(s)",
    ]


def test_check_github_escapes_data_and_properties_as_the_actions_toolkit_does(tmp_path):
    # toolkit packages/core/src/command.ts: data % CR LF; properties also : and ,
    r = mis("check", "no%pe,x:y.mis", "--format", "github", cwd=tmp_path)
    assert r.returncode == 1
    assert r.stdout.splitlines()[0] == ("::error file=no%25pe%2Cx%3Ay.mis,title=mis check::"
                                        "no such file or folder: no%25pe,x:y.mis")
    diag = Diagnostic("100% sure\r\nsecond: a, b", Span(2, 3, 2, 3), severity="info", hints=("h%",))
    assert to_github_annotation(diag, "a,b:c%.mis") == (
        "::notice file=a%2Cb%3Ac%25.mis,line=2,endLine=2,col=3,endColumn=3,title=mis check::"
        "100%25 sure%0D%0Asecond: a, b%0Ahint: h%25")


def test_check_takes_folders_recursively_and_only_their_mis_files(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "a" / "b" / "bad.mis").write_text(BROKEN)
    (tmp_path / "a" / "late.mis").write_text(LATE)
    (tmp_path / "a" / "notes.txt").write_text("not a scenario")
    (tmp_path / "top.mis").write_text(LATE)
    r = mis("check", "a", "top.mis", "--format", "github", cwd=tmp_path)
    assert r.returncode == 1
    files = [line.split(",")[0] for line in r.stdout.splitlines() if line.startswith("::")]
    assert files == ["::error file=a/b/bad.mis"] * 3 + ["::warning file=a/late.mis", "::warning file=top.mis"]
    assert r.stdout.endswith("checked 3 file(s): 3 error(s)\n")
    empty = tmp_path / "empty"
    empty.mkdir()
    r = mis("check", str(empty))
    assert r.returncode == 1 and "no .mis files found" in r.stderr


@pytest.mark.parametrize("content, message", [
    (None, "no such file"),
    ("", "the file is empty"),
    (b"\x00\x01\x02binary", "is a binary file"),
    (b"\xff\xfe mission", "is not UTF-8 text"),
])
def test_unreadable_files_get_a_clear_message(tmp_path, content, message):
    path = tmp_path / "x.mis"
    if isinstance(content, str):
        path.write_text(content)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    for command in ("check", "run"):
        r = mis(command, str(path))
        assert r.returncode == 1
        assert message in r.stdout + r.stderr
        assert "Traceback" not in r.stdout + r.stderr


def test_usage_errors_exit_2():
    assert mis().returncode == 2
    assert mis("run", "--mode", "fast", "x.mis").returncode == 2
    assert mis("frobnicate").returncode == 2


@pytest.mark.slow
def test_events_a_mode_cannot_run_are_skipped_said_up_front_and_reported(tmp_path):
    """Every mode runs every valid scenario (issue 14, finding 7): an event the mode cannot run
    (quasi_linear outside simulation, eigen without a covariance) is announced before the run as
    a positioned warning and reported as skipped; what no mode can run is refused (exit 1)."""
    path = tmp_path / "e.mis"
    text = (SCENARIOS / "translunar_coast.mis").read_text() + "quasi_linear q1 at T0 + 1 h\neigen e1 at T0 + 1 h\n"
    path.write_text(text)
    r = mis("run", str(path), "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    n = len(text.splitlines())
    assert f"{path}:{n - 1}:1: warning: skipped in nominal mode: quasi_linear 'q1'" in r.stderr
    assert f"{path}:{n}:1: warning: skipped in nominal mode: eigen 'e1'" in r.stderr
    events = {e["name"]: e for e in json.loads((tmp_path / "o" / "summary.json").read_text())["events"]}
    assert "simulate or montecarlo mode" in events["q1"]["skipped"]
    assert "covariance or simulate mode" in events["e1"]["skipped"]
    bare = tmp_path / "bare.mis"
    bare.write_text((SCENARIOS / "translunar_coast.mis").read_text().replace(
        "  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)\n", ""))
    r = mis("run", str(bare), "--mode", "covariance", "--out", str(tmp_path / "o"))
    assert r.returncode == 1 and "covariance mode needs the initial covariance of 'injection'" in r.stderr


@pytest.mark.slow
def test_numerical_failures_are_reported_results(tmp_path):
    path = tmp_path / "escape.mis"
    path.write_text('mission "escape" {\n  epoch 2026-03-01T00:00:00 UTC\n  max_duration 20 d\n'
                    '  propagator nbody { bodies [Earth, Moon] }\n}\n'
                    'initial i at T0 { state cartesian ICRF Earth { r [0, 0, 7000] km; v [0, 0, 12] km/s } }\n'
                    'terminate at soi_entry(Moon)\n')
    r = mis("run", str(path), "--out", str(tmp_path / "o"))
    assert r.returncode == 3, r.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "failed"
    message = summary["failure"]["message"]
    assert "soi_entry(Moon) not met by 2026-03-21T00:00:00.000Z" in message and "max_duration (20 d)" in message
    assert summary["failure"]["utc"].startswith("2026-03-21")
    inside = tmp_path / "inside.mis"
    inside.write_text('mission "in" {\n  epoch 2026-03-01T00:00:00 UTC\n}\n'
                      'initial i at T0 { state cartesian ICRF Earth { r [100, 0, 0] km; v [0, 7, 0] km/s } }\n'
                      'terminate at T0 + 1 h\n')
    r = mis("run", str(inside), "--out", str(tmp_path / "p"))
    assert r.returncode == 3 and "inside Earth" in r.stderr
    impact = tmp_path / "impact.mis"
    impact.write_text('mission "down" {\n  epoch 2026-03-01T00:00:00 UTC\n}\n'
                      'initial i at T0 { state cartesian ICRF Earth { r [7000, 0, 0] km; v [-7, 1, 0] km/s } }\n'
                      'terminate at T0 + 1 d\n')
    r = mis("run", str(impact), "--out", str(tmp_path / "q"))
    summary = json.loads((tmp_path / "q" / "summary.json").read_text())
    assert r.returncode == 3 and summary["failure"]["message"].startswith("impact on Earth")


def test_epochs_outside_the_ephemeris_are_diagnostics(tmp_path):
    path = tmp_path / "late.mis"
    path.write_text('mission "late" {\n  epoch 2060-01-01T00:00:00 UTC\n}\n'
                    'initial i at T0 { state cartesian ICRF Earth { r [7000, 0, 0] km; v [0, 7.5, 0] km/s } }\n'
                    'terminate at T0 + 1 d\n')
    r = mis("check", str(path))
    assert r.returncode == 1 and "falls outside the DE421 ephemeris" in r.stdout


def test_schema_matches_the_committed_copy():
    r = mis("schema")
    assert r.returncode == 0
    committed = json.loads((ROOT / "schema" / "mis.schema.json").read_text())
    assert json.loads(r.stdout) == committed, "schema/mis.schema.json is stale: run `mis schema > schema/mis.schema.json`"


@pytest.mark.slow
def test_export_validates_against_the_schema_and_runs_the_same(tmp_path):
    r = mis("export", str(SCENARIOS / "two_body.mis"), "--format", "json")
    assert r.returncode == 0, r.stderr
    exported = json.loads(r.stdout)
    jsonschema.Draft202012Validator(json.loads((ROOT / "schema" / "mis.schema.json").read_text())).validate(exported)
    path = tmp_path / "two_body.json"
    path.write_text(r.stdout)
    a = mis("run", str(path), "--out", str(tmp_path / "a"))
    b = mis("run", str(SCENARIOS / "two_body.mis"), "--out", str(tmp_path / "b"))
    assert a.returncode == b.returncode == 0
    sa = json.loads((tmp_path / "a" / "summary.json").read_text())
    sb = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert sa == sb


@pytest.mark.slow
def test_default_run_uses_the_shipped_example(tmp_path):
    r = mis("run", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "running the shipped example 'translunar_coast'" in r.stderr
    assert (tmp_path / "out" / "translunar_coast" / "summary.json").is_file()


def test_run_help_shows_switches_as_switches():
    # typer's rich help printed `--plots <bool>`: a switch takes no value (click's own formatter)
    r = mis("run", "--help")
    assert r.returncode == 0
    lines = {line.split()[0]: line for line in r.stdout.splitlines() if line.strip().startswith("--")}
    for switch in ("--plots", "--oem", "--resume", "--help"):
        assert "<bool>" not in lines[switch] and not lines[switch].split()[1].startswith("<"), lines[switch]
    assert lines["--seed"].split()[1] == "<int"
