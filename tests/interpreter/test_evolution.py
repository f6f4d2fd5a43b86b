"""The `evolution` event and the `gravity` declaration from a .mis text: the histories it reports,
a SHADR file read under the file policy giving the same run as the shipped field it copies, and
the positioned diagnostics and reported failures of bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scenario_runs import Capture

from mis.interpreter.frontend.session import check_text
from mis.interpreter.run.execute import run
from mis.stdlib import gravity_field

SCENARIO = '''mission "evolution test" {{
  epoch 1973-06-17T11:03:57.184 UTC
  ephemeris de421
  center Moon
  propagator {propagator} {{ center Moon; bodies [Moon, Earth, Sun]; harmonics [Moon] }}
}}
output {{ state_step 1 d }}
body Moon {{ {gravity} }}
spacecraft rae_b {{ mass 330 kg }}
initial post_trim at T0 {{
  state cartesian ICRF Moon {{
    r [-2120.2426783150, -1473.2853552342, 1178.1831072233] km
    v [-0.87307630541602, 0.73579473750642, -0.65108558104348] km/s
  }}
}}
evolution year at T0 {{ span 6 d; step 1 d; osculating_step 1 h }}
terminate at T0 + 6 d
'''


def _text(propagator: str = "averaged", gravity: str = "gravity { degree 4 }") -> str:
    return SCENARIO.format(propagator=propagator, gravity=gravity)


def _run(text: str, path: str = "<input>"):
    checked = check_text(text, path)
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    cap = Capture()
    result = run(checked.loaded.scenario, "nominal", None, [cap])
    return result, next(e for e in result.events if e["kind"] == "evolution")


def test_evolution_reports_mean_and_osculating_histories():
    result, ev = _run(_text())
    assert result.status == "ok", result.failure
    mean, osc = ev["mean"], ev["osculating"]
    assert mean["t_days"] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0] and len(osc["t_days"]) == 6 * 24 + 1
    # the osculating history starts at the initial state: a circular 2838 km orbit at 116.5 deg
    assert osc["a_km"][0] == pytest.approx(2837.977, abs=1e-3) and osc["e"][0] < 1e-12
    assert osc["i_deg"][0] == pytest.approx(116.5013, abs=1e-3)
    # the mean runs through the middle of the osculating envelope (MAESTRO Fig. 2.1)
    t_osc, e_osc, i_osc = (np.array(osc[k]) for k in ("t_days", "e", "i_deg"))
    for day in (2.0, 4.0, 6.0):
        near = np.abs(t_osc - day) < 0.25
        assert e_osc[near].min() - 1e-5 < mean["e"][int(day)] < e_osc[near].max() + 1e-5
        assert i_osc[near].min() - 1e-3 < mean["i_deg"][int(day)] < i_osc[near].max() + 1e-3
    assert ev["averaging"]["startup"]["window_s"] == pytest.approx(2 * math.pi * math.sqrt(2838.0**3 / 4902.8),
                                                                  rel=0.01)
    assert ev["mean_e_final"] == mean["e"][-1]


def test_a_shadr_file_gives_the_run_of_the_shipped_field_it_holds(tmp_path):
    """The shipped GL0660B written to a file and read back to degree 4 gives the same histories as
    `gravity { degree 4 }` (the file path and the shipped path meet in the same coefficients)."""
    (tmp_path / "field.tab").write_text(gravity_field.shipped_text())
    path = str(tmp_path / "evolution.mis")
    _, from_file = _run(_text(gravity='gravity "field.tab" { degree 4 }'), path)
    _, shipped = _run(_text())
    assert from_file["mean"]["e"] == shipped["mean"]["e"]
    _, degree8 = _run(_text(gravity="gravity { degree 8 }"))
    assert degree8["mean"]["e"] != shipped["mean"]["e"]  # the degree read matters


def test_evolution_without_the_averaged_propagator_is_a_reported_failure():
    result = run(check_text(_text(propagator="nbody")).loaded.scenario, "nominal", None, [])
    assert result.status == "failed"
    assert "needs the mission's propagator to be `averaged`" in result.failure["message"]


@pytest.mark.parametrize(("gravity", "content", "words"), [
    ('gravity "missing.tab" { degree 4 }', None, "no such gravity field file: missing.tab"),
    ('gravity "bad.tab" { degree 4 }', " 1738.0, 4902.8, 0.0, 8, 8, 0\n", "not a usable SHADR gravity field"),
    ('gravity "../outside.tab" { degree 4 }', None, "outside the scenario's folder"),
    ("gravity { degree 12 }", None, "goes to degree 8, not 12"),
])
def test_bad_gravity_declarations_are_positioned_diagnostics(tmp_path, gravity, content, words):
    folder = tmp_path / "s"
    folder.mkdir()
    if content is not None:
        (folder / "bad.tab").write_text(content)
    (tmp_path / "outside.tab").write_text(gravity_field.shipped_text())
    text = _text(gravity=gravity)
    checked = check_text(text, str(folder / "evolution.mis"))
    errors = [d for d in checked.diagnostics if d.severity == "error"]
    assert len(errors) == 1 and words in errors[0].message, [d.message for d in errors]
    assert errors[0].span is not None and errors[0].span.line == text.splitlines().index(
        next(line for line in text.splitlines() if "gravity" in line)) + 1
    if content is not None:
        assert any("bad.tab:1:" in h for h in errors[0].hints)


def test_a_field_for_another_body_is_refused():
    checked = check_text(_text().replace("body Moon {", "body Mars {"))
    assert any("for the Moon only" in d.message for d in checked.diagnostics if d.severity == "error")


def test_a_copy_loaded_from_the_json_form_keeps_the_declared_field(tmp_path):
    """A Monte Carlo worker re-loads the scenario from its JSON form, without the check: the
    shipped field keeps its declared degree; a file that was not read is an error, not the
    shipped field in its place."""
    import json

    from mis.interpreter.frontend.load import load_json
    from mis.interpreter.run.execute import environment

    s = check_text(_text()).loaded.scenario
    again = load_json(json.dumps(s.model_dump(mode="json", by_alias=True))).scenario
    assert environment(again).gravity_field("Moon")[2] == 4.0
    (tmp_path / "field.tab").write_text(gravity_field.shipped_text())
    s = check_text(_text(gravity='gravity "field.tab" { degree 4 }'), str(tmp_path / "e.mis")).loaded.scenario
    assert environment(s).gravity_field("Moon")[2] == 4.0
    again = load_json(json.dumps(s.model_dump(mode="json", by_alias=True))).scenario
    with pytest.raises(ValueError, match="field.tab was not read"):
        environment(again)


def test_mis_run_of_a_bad_gravity_file_exits_1_with_a_positioned_error(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    (tmp_path / "bad.tab").write_text(" 1738.0, 4902.8, 0.0, 8, 8, 1\n 2, 0, oops, 0.0\n")
    scenario = tmp_path / "e.mis"
    text = _text(gravity='gravity "bad.tab" { degree 4 }')
    scenario.write_text(text)
    out = subprocess.run([str(Path(sys.executable).parent / "mis"), "run", str(scenario), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 1, out.stderr
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "gravity" in s)
    assert f"e.mis:{line}:" in out.stderr and "bad.tab:2:8: 'oops' is not a number" in out.stderr
    assert "Traceback" not in out.stderr
