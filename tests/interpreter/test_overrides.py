"""`mis run/check --set PATH=VALUE` (issue 15 item 1): an override is the same edit made in the
file. The truth is an edited copy of the file, written here by plain text replacement."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from mis.grammar.diagnostics import Source
from mis.interpreter.frontend.overrides import apply
from mis.interpreter.frontend.session import check_text, with_overrides

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
MIS = Path(sys.executable).parent / "mis"
RAEB = (SCENARIOS / "raeb" / "raeb.mis").read_text()


def mis(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def test_a_run_with_set_is_the_run_of_the_edited_file(tmp_path):
    """A time (the maneuver's epoch), a number with a unit (its dv) and a plugin name (the
    propagator): summary.json is the one of the file edited by hand."""
    text = (SCENARIOS / "two_body.mis").read_text()
    edited = (text.replace("maneuver raise at T0 + 45 min { dv [100, 0, 0] m/s;",
                           "maneuver raise at T0 + 50 min { dv [120, 0, 0] m/s;")
                  .replace("propagator conic { center Earth }",
                           "propagator patched_conic { center Earth; bodies [Earth, Moon] }"))
    assert edited.count("T0 + 50 min") == 1 and "patched_conic" in edited
    (tmp_path / "edited.mis").write_text(edited)
    by_hand = mis("run", "edited.mis", "--out", "hand", cwd=tmp_path)
    assert by_hand.returncode == 0, by_hand.stderr
    by_set = mis("run", str(SCENARIOS / "two_body.mis"), "--out", str(tmp_path / "set"),
                 "--set", "raise.at=T0 + 50 min", "--set", "raise.dv=[120, 0, 0] m/s",
                 "--set", "mission.propagator=patched_conic { center Earth; bodies [Earth, Moon] }")
    assert by_set.returncode == 0, by_set.stderr
    hand = json.loads((tmp_path / "hand" / "summary.json").read_text())
    got = json.loads((tmp_path / "set" / "summary.json").read_text())
    assert got == hand
    plain = mis("run", str(SCENARIOS / "two_body.mis"), "--out", str(tmp_path / "plain"))
    assert plain.returncode == 0, plain.stderr
    assert json.loads((tmp_path / "plain" / "summary.json").read_text()) != got  # the overrides did something


def _same_as_file(specs: list[str], edited: str) -> None:
    """The model of the overridden text is the model of the file edited by hand."""
    got = with_overrides(Source(RAEB, str(SCENARIOS / "raeb" / "raeb.mis")), specs)
    want = check_text(edited, str(SCENARIOS / "raeb" / "raeb.mis"))
    assert got.ok and want.ok, (got.diagnostics, want.diagnostics)
    assert got.loaded.scenario.model_dump() == want.loaded.scenario.model_dump()


def test_paths_name_events_declarations_and_nested_keys():
    _same_as_file(["mc1.law=fixed_time_of_arrival", "loi.strategy=optimized",
                   "spacecraft.rae_b.mass=340 kg", "mc1.target.r_ca=2900 km",
                   "rae_b.engine.midcourse.isp=230 s", "terminate.at=loi + 3 d"],
                  RAEB.replace("law minimum_fuel", "law fixed_time_of_arrival")
                  .replace("strategy anti_velocity", "strategy optimized")
                  .replace("mass 333.39 kg", "mass 340 kg")
                  .replace("target Moon { r_ca 2838 km;", "target Moon { r_ca 2900 km;")
                  .replace("isp 226 s", "isp 230 s")
                  .replace("terminate at loi + 7 d", "terminate at loi + 3 d"))


def test_a_key_the_block_lacks_is_added():
    _same_as_file(["mission.mode=covariance"],
                  RAEB.replace("  ephemeris de421\n", "  ephemeris de421\n  mode covariance\n"))


def test_an_unknown_path_says_did_you_mean(tmp_path):
    r = mis("check", str(SCENARIOS / "raeb" / "raeb.mis"), "--set", "mc2.law=minimum_fuel")
    assert r.returncode == 1 and "Traceback" not in r.stderr + r.stdout
    assert "--set:1:1: error: no event or declaration 'mc2'" in r.stdout
    assert "did you mean 'mc1'?" in r.stdout
    r = mis("check", str(SCENARIOS / "raeb" / "raeb.mis"), "--set", "mc1.lwa=minimum_fuel")
    assert r.returncode == 1
    assert "--set:1:5: error: unknown key 'lwa'" in r.stdout and "did you mean 'law'?" in r.stdout
    r = mis("run", str(SCENARIOS / "raeb" / "raeb.mis"), "--out", str(tmp_path / "o"),
            "--set", "spacecraft.rae_c.mass=300 kg")
    assert r.returncode == 1 and "did you mean 'spacecraft.rae_b'?" in r.stderr
    assert not (tmp_path / "o").exists()


def test_a_bad_value_is_positioned_in_the_override(tmp_path):
    r = mis("run", str(SCENARIOS / "raeb" / "raeb.mis"), "--out", str(tmp_path / "o"),
            "--set", "mc1.law=minimum_fuel", "--set", "spacecraft.rae_b.mass=340 s")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    # the second override's line, the column of its unit
    assert "--set:2:27: error: expected a mass" in r.stderr
    assert "spacecraft.rae_b.mass=340 s" in r.stderr
    assert not (tmp_path / "o").exists()
    r = mis("check", str(SCENARIOS / "raeb" / "raeb.mis"), "--set", "loi.strategy=anti_velocty")
    assert r.returncode == 1 and "--set:1:14: error: unknown value 'anti_velocty'" in r.stdout
    r = mis("check", str(SCENARIOS / "raeb" / "raeb.mis"), "--set", "mc1.law")
    assert r.returncode == 1 and "an override is PATH=VALUE" in r.stdout


def test_diagnostics_elsewhere_stay_on_the_file_lines():
    """An override before an error of the file leaves that error on its own line."""
    bad = RAEB.replace("terminate at loi + 7 d", "terminate at loi + 7 parsecs")
    line = bad.splitlines().index("terminate at loi + 7 parsecs") + 1
    got = with_overrides(Source(bad, "raeb.mis"), ["mc1.law=minimum_fuel { }", "mission.mode=covariance"])
    want = check_text(bad, "raeb.mis")
    assert [(d.message, d.span.line, d.span.column) for d in got.diagnostics] == \
        [(d.message, d.span.line, d.span.column) for d in want.diagnostics]
    assert got.diagnostics and all(d.span.line == line for d in got.diagnostics)
    assert not got.in_overrides


def test_the_edit_is_in_the_text():
    applied = apply(Source(RAEB, "raeb.mis"), ["mc1.at=injection + 10 h"])
    assert "midcourse mc1 at injection + 10 h {" in applied.text and not applied.diagnostics


def test_several_statements_of_a_key_are_picked_by_name():
    text = "spacecraft a { mass 1 kg; engine x { isp 1 s }; engine y { isp 2 s } }\n"
    applied = apply(Source(text, "a.mis"), ["a.engine.y.isp=3 s"])
    assert applied.text == text.replace("isp 2 s", "isp 3 s") and not applied.diagnostics
    applied = apply(Source(text, "a.mis"), ["a.engine.isp=3 s"])
    [d] = applied.diagnostics
    assert "several 'engine'" in d.message and d.hints == ("a.engine.x.isp", "a.engine.y.isp")
    assert (d.span.line, d.span.column) == (1, 1)


def test_an_override_without_a_value_is_refused():
    [d] = apply(Source(RAEB, "raeb.mis"), ["mc1.law=minimum_fuel", "mc1.at= "]).diagnostics
    assert "has no value" in d.message and d.span.line == 2


def test_check_json_names_the_override():
    r = mis("check", str(SCENARIOS / "raeb" / "raeb.mis"), "--set", "rae_b.mass=3 s", "--format", "json")
    assert r.returncode == 1
    files = {f["file"]: f["diagnostics"] for f in json.loads(r.stdout)["files"]}
    [d] = files["--set"]
    assert (d["line"], d["column"], d["end_column"]) == (1, 14, 15) and "expected a mass" in d["message"]
    assert files[str(SCENARIOS / "raeb" / "raeb.mis")] == []


def test_a_repeated_key_at_the_end_of_the_path_must_be_picked():
    text = "spacecraft a { mass 1 kg; engine x { isp 1 s }; engine y { isp 2 s } }\n"
    [d] = apply(Source(text, "a.mis"), ["a.engine=z { isp 3 s }"]).diagnostics
    assert "several 'engine'" in d.message and d.hints == ("a.engine.x", "a.engine.y")
    applied = apply(Source(text, "a.mis"), ["a.engine.y=z { isp 3 s }"])
    assert applied.text == text.replace("engine y { isp 2 s }", "engine z { isp 3 s }")


def test_export_takes_the_overrides(tmp_path):
    r = mis("export", str(SCENARIOS / "two_body.mis"), "--set", "sat.mass=1000 kg")
    assert r.returncode == 0, r.stderr
    [sat] = json.loads(r.stdout)["spacecraft"]
    assert sat["name"] == "sat" and sat["mass"] == 1000.0
