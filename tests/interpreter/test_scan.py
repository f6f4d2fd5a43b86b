"""`scan NAME { vary ...; output ... }` and `mis run FILE --scan NAME` (issue 15 items 2-3).

The truths: a scan's row is `mis run FILE --set ...` of the same point (run here through the CLI);
the fuel of a tangential burn is Tsiolkovsky's, the orbit after it vis-viva's; the points are the
ones the range written in the file names. Error paths: positioned diagnostics, exit status 1."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from mis.grammar.diagnostics import Source
from mis.grammar.syntax import parse
from mis.interpreter.frontend.scans import scans
from mis.interpreter.frontend.session import check_file, file_scans, scan_values

ROOT = Path(__file__).resolve().parents[2]
MIS = Path(sys.executable).parent / "mis"
TWO_BODY = (ROOT / "scenarios" / "two_body.mis").read_text()
G0 = 9.80665e-3  # km/s^2
MU_EARTH = 398600.435436  # km^3/s^2 (DE421's, the conic propagator's default)

SCAN = """
scan burn {
  vary raise.at from T0 + 30 min to T0 + 60 min step 15 min
  vary raise.dv over [[50, 0, 0] m/s, [150, 0, 0] m/s]
  output raise.dv raise.fuel total.fuel terminate.a terminate.e raise.r raise.t
}

scan paired {
  zip
  vary raise.at over [T0 + 30 min, T0 + 40 min]
  vary "spacecraft.sat.mass" over [1000 kg, 1100 kg]
  output total.fuel
}
"""


def mis(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def scanned(tmp_path_factory):
    """The scan `burn` of the two-body file, run once (one worker: in this process's child)."""
    folder = tmp_path_factory.mktemp("scan")
    (folder / "s.mis").write_text(TWO_BODY + SCAN)
    r = mis("run", "s.mis", "--scan", "burn", "--out", "out", "--workers", "1", cwd=folder)
    assert r.returncode == 0, r.stderr
    return folder


def test_the_points_are_the_range_and_list_written():
    doc = parse(TWO_BODY + SCAN)
    found, diags = scans(doc, Source(doc.text, "s.mis"), ["leo", "raise", "terminate"])
    assert not diags
    burn, paired = found
    assert burn.variables[0].values == ["T0 + 30 min", "T0 + 45 min", "T0 + 60 min"]
    assert burn.variables[0].numbers == [30.0, 45.0, 60.0] and burn.variables[0].anchor == "T0"
    assert burn.variables[1].values == ["[50, 0, 0] m/s", "[150, 0, 0] m/s"]
    assert burn.points == [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)]  # grid: the first is the slowest
    assert burn.overrides((2, 1)) == ["raise.at=T0 + 60 min", "raise.dv=[150, 0, 0] m/s"]
    assert paired.points == [(0, 0), (1, 1)]  # zip: one to one


def test_a_decimal_step_reaches_its_end():
    doc = parse(TWO_BODY + "scan s { vary raise.at from T0 + 14.99 h to T0 + 15.01 h step 0.01 h\n"
                "output total.fuel }\n")
    (scan,), diags = scans(doc, Source(doc.text, "s.mis"), ["leo", "raise", "terminate"])
    assert not diags
    assert scan.variables[0].values == ["T0 + 14.99 h", "T0 + 15 h", "T0 + 15.01 h"]


@pytest.mark.slow
def test_a_row_is_the_run_with_that_points_overrides(scanned):
    """Two points picked from the scan, each run with `mis run FILE --set ...`: the same numbers."""
    summary = json.loads((scanned / "out" / "summary.json").read_text())
    block = summary["scan"]
    assert summary["mode"] == "scan" and block["points"] == 6 and block["failed"] == 0
    for index in (1, 4):
        row = block["rows"][index]
        sets = [a for s in row["overrides"] for a in ("--set", s)]
        r = mis("run", "s.mis", "--out", f"point{index}", *sets, cwd=scanned)
        assert r.returncode == 0, r.stderr
        alone = json.loads((scanned / f"point{index}" / "summary.json").read_text())
        events = {e["name"]: e for e in alone["events"]}
        assert row["outputs"]["raise.dv"] == events["raise"]["dv_m_s"]
        assert row["outputs"]["raise.fuel"] == events["raise"]["fuel_kg"]
        assert row["outputs"]["terminate.a"] == events["terminate"]["elements"]["a_km"]
        assert row["outputs"]["terminate.e"] == events["terminate"]["elements"]["e"]
    rows = block["rows"]
    assert len({r["outputs"]["terminate.a"] for r in rows}) == 6  # every point is its own run


@pytest.mark.slow
def test_the_outputs_are_the_physics(scanned):
    """Validation: the fuel of each burn is Tsiolkovsky's (isp 320 s, 1200 kg), and the orbit after a
    tangential burn at radius r has the semi-major axis of vis-viva."""
    block = json.loads((scanned / "out" / "summary.json").read_text())["scan"]
    for row in block["rows"]:
        out = row["outputs"]
        dv = out["raise.dv"] / 1000.0
        assert out["raise.fuel"] == pytest.approx(1200 * (1 - math.exp(-dv / (320 * G0))), rel=1e-9)
        assert out["total.fuel"] == out["raise.fuel"]
        r = out["raise.r"]
        v = math.sqrt(MU_EARTH * (2 / r - 1 / 6778.0))
        a = 1 / (2 / r - (v + dv) ** 2 / MU_EARTH)
        assert out["terminate.a"] == pytest.approx(a, rel=2e-6)
        assert out["raise.t"] == pytest.approx(row["variables"]["raise.at"] / 60.0, abs=1e-9)


@pytest.mark.slow
def test_the_table_and_the_mcap_carry_every_point(scanned):
    from mcap.reader import make_reader

    with open(scanned / "out" / "scan.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 6 and table[0]["raise.at [min after T0]"] == "30.0"
    assert table[5]["raise.dv"] == "[150, 0, 0] m/s" and table[5]["status"] == "ok"
    block = json.loads((scanned / "out" / "summary.json").read_text())["scan"]
    assert float(table[3]["total.fuel [kg]"]) == block["rows"][3]["outputs"]["total.fuel"]
    assert block["minimum"]["total.fuel"]["index"] in (0, 2, 4)  # the 50 m/s burns cost least
    with open(scanned / "out" / "run.mcap", "rb") as f:
        messages = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/scan/burn"])]
    assert [m["index"] for m in messages] == list(range(6))
    assert messages[2]["outputs"] == block["rows"][2]["outputs"]


@pytest.mark.slow
def test_resume_reuses_the_points(scanned):
    r = mis("run", "s.mis", "--scan", "burn", "--out", "out", "--workers", "1", "--resume", cwd=scanned)
    assert r.returncode == 0, r.stderr
    block = json.loads((scanned / "out" / "summary.json").read_text())["scan"]
    assert block["reused"] == 6 and block["failed"] == 0


@pytest.mark.slow
def test_the_plots_show_each_output_and_the_map(scanned):
    pytest.importorskip("matplotlib")
    r = mis("plot", "out", "--format", "png", cwd=scanned)
    assert r.returncode == 0, r.stderr
    plots = {p.name for p in (scanned / "out" / "plots").glob("scan_*.png")}
    assert "scan_burn_total_fuel.png" in plots and "scan_burn_terminate_a.png" in plots
    assert "scan_burn_terminate_a_map.png" not in plots  # raise.dv is a list of vectors: no map axis
    import re

    report = (scanned / "out" / "report.html").read_text()
    rows = json.loads((scanned / "out" / "summary.json").read_text())["scan"]["rows"]
    cells = re.findall(r'<td data-scan-row="(\d+)" data-output="([^"]+)"[^>]*>([^<]+)</td>', report)
    assert len(cells) == 6 * 7
    for k, name, text in cells:
        assert float(text) == pytest.approx(rows[int(k)]["outputs"][name], rel=1e-5)


@pytest.mark.slow
def test_a_failed_point_is_a_row_with_its_reason(tmp_path):
    """A burn that drops the orbit into the Earth fails its run; the scan records it and goes on."""
    (tmp_path / "s.mis").write_text(TWO_BODY + """
scan deorbit {
  vary raise.dv over [[100, 0, 0] m/s, [-3000, 0, 0] m/s]
  output terminate.a total.fuel
}
""")
    r = mis("run", "s.mis", "--mode", "scan", "--out", "out", "--workers", "1", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "1 failed" in r.stderr
    rows = json.loads((tmp_path / "out" / "summary.json").read_text())["scan"]["rows"]
    assert rows[0]["status"] == "ok" and rows[1]["status"] == "failed"
    assert "run failed" in rows[1]["reason"] and rows[1]["outputs"]["terminate.a"] is None
    assert "run failed" in (tmp_path / "out" / "scan.csv").read_text().splitlines()[2]


BAD = [
    ("vary raize.at over [T0 + 1 h]\n  output total.fuel", "1:8", "no event or declaration 'raize'"),
    ("vary raise.at from T0 + 2 h to T0 + 1 h step 1 h\n  output total.fuel", "1:17", "the range is empty"),
    ("vary raise.at over []\n  output total.fuel", "1:22", "varies over no values"),
    ("vary raise.dv over [[1, 0, 0] m/s, [1, 0, 0] kg]\n  output total.fuel", "1:38",
     "raise.dv=[1, 0, 0] kg: expected a velocity"),
    ("vary raise.at over [T0 + 1 h]\n  output raise.dvv", "2:10", "no quantity 'dvv' of an event"),
    ("zip\n  vary raise.at over [T0 + 1 h]\n  vary raise.dv over [[1, 0, 0] m/s, [2, 0, 0] m/s]\n"
     "  output total.fuel", None, "zip pairs values one to one"),
]


@pytest.mark.parametrize(("body", "where", "message"), BAD)
def test_bad_scans_are_positioned_errors(tmp_path, body, where, message):
    (tmp_path / "s.mis").write_text(TWO_BODY + "scan bad {\n  " + body + "\n}\n")
    base = TWO_BODY.count("\n") + 1  # the line of `scan bad {`
    r = mis("run", "s.mis", "--scan", "bad", "--out", "out", cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert message in r.stderr
    if where is not None:
        line, col = where.split(":")
        assert f"s.mis:{base + int(line)}:{col}: error:" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()
    checked = mis("check", "s.mis", cwd=tmp_path)
    assert checked.returncode == 1 and message in checked.stdout


def test_an_unknown_scan_name_and_a_file_without_scans(tmp_path):
    (tmp_path / "s.mis").write_text(TWO_BODY + SCAN)
    r = mis("run", "s.mis", "--scan", "nope", cwd=tmp_path)
    assert r.returncode == 1 and "no scan 'nope'" in r.stderr and "burn, paired" in r.stderr
    (tmp_path / "plain.mis").write_text(TWO_BODY)
    r = mis("run", "plain.mis", "--mode", "scan", cwd=tmp_path)
    assert r.returncode == 1 and "has no scan" in r.stderr


def test_the_shipped_scans_check_value_by_value():
    for name, count in (("raeb_scans", 3), ("raeb_execution_scans", 2), ("raeb_retro_scan", 1)):
        checked = check_file(ROOT / "scenarios" / "raeb" / f"{name}.mis")
        assert checked.ok, checked.diagnostics
        assert len(file_scans(checked)) == count
        assert scan_values(checked) == []


def test_a_let_is_overridden_by_its_name():
    """`--set mc_ra=259.32 deg` is the file with `let mc_ra = 259.32 deg` (the execution scan's variable)."""
    from mis.interpreter.frontend.session import check_text, with_overrides

    path = ROOT / "scenarios" / "raeb" / "raeb_execution_scans.mis"
    text = path.read_text()
    got = with_overrides(Source(text, str(path)), ["mc_ra=259.32 deg"])
    want = check_text(text.replace("let mc_ra = 258.32 deg", "let mc_ra = 259.32 deg"), str(path))
    assert got.ok and want.ok
    assert got.loaded.scenario.model_dump() == want.loaded.scenario.model_dump()
    assert got.loaded.scenario.model_dump() != check_text(text, str(path)).loaded.scenario.model_dump()


def test_values_with_a_block_are_written_one_per_line(tmp_path):
    """`vary PATH { v1; v2 { ... } }`: a plugin with its parameters is a value; each point is its `--set`."""
    text = TWO_BODY + """
scan propagators {
  vary mission.propagator {
    conic { center Earth }
    patched_conic { center Earth; bodies [Earth, Moon] }
  }
  output terminate.a
}
"""
    doc = parse(text)
    (scan,), diags = scans(doc, Source(text, "s.mis"), ["leo", "raise", "terminate"])
    assert not diags
    assert scan.overrides((1,)) == ["mission.propagator=patched_conic { center Earth; bodies [Earth, Moon] }"]
    (tmp_path / "s.mis").write_text(text.replace("bodies [Earth, Moon]", "bodies [Earth, Mooon]"))
    r = mis("check", "s.mis", cwd=tmp_path)
    assert r.returncode == 1 and "mission.propagator=patched_conic" in r.stdout and "Mooon" in r.stdout


def test_constraint_margins_are_scan_outputs():
    """`EVENT.sun_angle`, `.sun_margin`, `.visibility_margin` (issue 15 item 4): the first burn's Sun
    angle and the least margins over the event's checked burns (a trim's three), from the records as
    summary.json has them; an event without constraints has none."""
    from mis.interpreter.montecarlo.scan import quantities

    def burn(name, parent, sun, margin, vis):
        return {"name": name, "parent": parent, "kind": "burn", "et": 10.0,
                "constraints": {"sun_angle": {"value_deg": sun, "margin_deg": margin},
                                "visibility": {"margin_deg": vis}}}

    events = [{"name": "i", "kind": "initial", "et": 0.0},
              {"name": "mc1", "kind": "midcourse", "et": 5.0, **burn("x", None, 168.0, -18.0, 14.2)},
              {"name": "trim", "kind": "trim", "et": 6.0},
              burn("trim_apsis", "trim", 74.0, 44.0, 21.2), burn("trim_plane", "trim", 26.8, -3.2, 20.9),
              burn("trim_circ", "trim", 106.0, 44.0, 14.9)]
    events[1]["name"] = "mc1"
    got = quantities(events, ["mc1.sun_angle", "mc1.sun_margin", "trim.sun_angle", "trim.sun_margin",
                              "trim.visibility_margin", "i.sun_margin"])
    assert got == {"mc1.sun_angle": 168.0, "mc1.sun_margin": -18.0, "trim.sun_angle": 74.0,
                   "trim.sun_margin": -3.2, "trim.visibility_margin": 14.9, "i.sun_margin": None}
