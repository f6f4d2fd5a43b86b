"""The failures of the reliability audit (issue 20) and the check-time mistakes of issue 16 (item 5),
kept as regression cases. Each bad input must give its diagnostic at the place in the text it is
about (the truth: the line and column of that text in the case's own input), from `mis check`
as `file:line:col: error: ...` with exit 1 and never an internal error; each input that used to
crash but is valid must check clean, format, and run."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from mis.grammar.format import formatted
from mis.interpreter.frontend.session import check_text
from mis.grammar.syntax import MAX_NESTING, parse
from mis.lsp.analysis import analyse

ROOT = Path(__file__).resolve().parents[2]
TWO_BODY = (ROOT / "scenarios" / "two_body.mis").read_text(encoding="utf-8")
RAEB = (ROOT / "scenarios" / "raeb" / "raeb_covariance.mis").read_text(encoding="utf-8")
MIS = Path(sys.executable).parent / "mis"
DEEP = 600  # deeper than the recursion limit allowed before (about 486 levels, 490 lines)
NOT_PSD = (
    "covariance { sigma_r 1 km; sigma_v 1 m/s; correlation [[1, 0.9, -0.9, 0, 0, 0], "
    "[0.9, 1, 0.9, 0, 0, 0], [-0.9, 0.9, 1, 0, 0, 0], [0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0], "
    "[0, 0, 0, 0, 0, 1]] }"
)


@dataclass(frozen=True)
class Case:
    name: str
    base: str
    old: str
    new: str
    message: str  # a part of the diagnostic's message
    anchor: str  # the text the diagnostic points at: its first occurrence in the case's input
    exact: bool = True  # the column too (else only the line)

    def text(self) -> str:
        assert self.old in self.base, self.name
        return self.base.replace(self.old, self.new, 1)

    def position(self) -> tuple[int, int]:
        text = self.text()
        at = text.index(self.anchor)
        return text.count("\n", 0, at) + 1, at - (text.rfind("\n", 0, at) + 1) + 1


NESTING = f"nesting deeper than {MAX_NESTING} levels"
CASES = [
    # crashes: RecursionError, ValueError, OverflowError
    Case(
        "nested_blocks",
        TWO_BODY,
        "mass 1200 kg",
        "mass 1200 kg\n  x " + "{ y " * DEEP + "}" * DEEP,
        NESTING,
        "x {",
        exact=False,
    ),
    Case(
        "nested_lists",
        TWO_BODY,
        "mass 1200 kg",
        "mass " + "[" * DEEP + "1" + "]" * DEEP + " kg",
        NESTING,
        "mass [",
        exact=False,
    ),
    Case(
        "nested_signs",
        TWO_BODY,
        "mass 1200 kg",
        "mass " + "-" * DEEP + "1200 kg",
        NESTING,
        "mass -",
        exact=False,
    ),
    Case(
        "nested_calls",
        TWO_BODY,
        "mass 1200 kg",
        "mass " + "f(" * DEEP + "1" + ")" * DEEP,
        NESTING,
        "mass f(",
        exact=False,
    ),
    Case(
        "long_sum", TWO_BODY, "at T0 + 45 min", "at T0 + 45 min" + " + 1 s" * DEEP, NESTING, "T0 + 45 min +"
    ),
    Case(
        "unit_power_4301_digits",
        TWO_BODY,
        "mass 1200 kg",
        "mass 1200 kg^" + "9" * 4301,
        "the power of 'kg' is too large",
        "kg^",
    ),
    Case(
        "unit_power_overflow", TWO_BODY, "a 6778 km", "a 1 AU^300", "the power of 'AU' is too large", "AU^300"
    ),
    Case(
        "unit_factor_overflow",
        TWO_BODY,
        "a 6778 km",
        "a 1 AU^9*AU^9*AU^9*AU^9*AU^9",
        "is too large or too small to convert",
        "AU^9*",
    ),
    # input the checker accepted and the run turned into an internal error
    Case(
        "covariance_not_semi_definite",
        RAEB,
        "covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)",
        NOT_PSD,
        "the correlation matrix is not positive semi-definite",
        "covariance {",
    ),
    Case("covariance_not_finite", RAEB, "diag(1 km,", "diag(1e309 km,", "1e309 is out of range", "1e309"),
    Case(
        "parking_radius_inside_earth",
        RAEB,
        "parking_radius 6563.14 km",
        "parking_radius 5000 km",
        "parking_radius 5000 km puts the parking orbit inside Earth",
        "parking_radius 5000",
    ),
    Case(
        "zero_thrust",
        TWO_BODY,
        "engine main { isp 320 s }",
        "engine main { isp 320 s; thrust 0 N }",
        "the thrust ends at 0",
        "thrust 0 N",
    ),
    Case(
        "zero_flow",
        TWO_BODY,
        "engine main { isp 320 s }",
        "engine main { isp 320 s; flow 0.02 kg/s -> 0 kg/s over 10 s }",
        "the flow ends at 0",
        "flow 0.02",
    ),
    # numbers: finite, in range
    Case("infinite_mass", TWO_BODY, "mass 1200 kg", "mass 1e309 kg", "1e309 is out of range", "1e309"),
    Case("infinite_a", TWO_BODY, "a 6778 km", "a 1e309 km", "1e309 is out of range", "1e309"),
    Case("infinite_e", TWO_BODY, "e 0.001", "e 1e309", "1e309 is out of range", "1e309"),
    Case(
        "infinite_dv",
        TWO_BODY,
        "dv [100, 0, 0] m/s",
        "dv [1e309, 0, 0] m/s",
        "1e309 is out of range",
        "1e309",
    ),
    Case("conversion_overflow", TWO_BODY, "a 6778 km", "a 1e301 AU", "1e301 AU is out of range", "1e301 AU"),
    Case("inclination_300", TWO_BODY, "i 51.6 deg", "i 300 deg", "'i' must be <= 180 deg", "i 300"),
    Case(
        "target_inclination_270",
        RAEB,
        "inclination 116.5 deg\n      c3",
        "inclination 270 deg\n      c3",
        "'inclination' must be <= 180 deg",
        "inclination 270",
    ),
    Case(
        "orbit_inclination_negative",
        RAEB,
        "radius 2838 km; inclination 116.5 deg",
        "radius 2838 km; inclination -5 deg",
        "'inclination' must be >= 0",
        "inclination -5",
    ),
    # radii inside bodies, a second terminate
    Case(
        "r_ca_below_the_surface",
        RAEB,
        "r_ca 2838 km",
        "r_ca 100 km",
        "a radius is measured from the body's centre; the surface is at 1737.4 km",
        "r_ca 100",
    ),
    Case(
        "insertion_orbit_inside",
        RAEB,
        "orbit circular { radius 2838 km",
        "orbit circular { radius 100 km",
        "radius 100 km puts the insertion orbit inside Moon",
        "radius 100 km",
    ),
    Case(
        "second_terminate",
        TWO_BODY,
        "terminate at T0 + 1 d",
        "terminate at T0 + 1 d\nterminate again at T0 + 2 d",
        "a second 'terminate' event ('again')",
        "again",
    ),
    # errors that had no position
    Case(
        "epoch_without_value",
        TWO_BODY,
        "epoch 2026-01-01T00:00:00 UTC",
        "epoch",
        "expected an epoch",
        "epoch\n",
    ),
    Case(
        "schedule_unknown_event",
        RAEB,
        "measure early from injection + 30 min",
        "measure early from nosuch + 30 min",
        "unknown event 'nosuch'",
        "nosuch",
    ),
    Case("t_ca_block", RAEB, "t_ca 1973-06-15T05:15:00 UTC", "t_ca {}", "expected a time", "t_ca {}"),
]

VALID = {
    "comment_lines": "# a comment\n" * DEEP + TWO_BODY,
    "blank_lines": TWO_BODY.replace("spacecraft sat {", "spacecraft sat {" + "\n" * DEEP),
    "byte_order_mark": "\ufeff" + TWO_BODY,
    "cr_line_endings": TWO_BODY.replace("\n", "\r"),
    "bom_and_crlf": "\ufeff" + TWO_BODY.replace("\n", "\r\n"),
}


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_each_bad_input_has_its_diagnostic_where_the_text_is(case):
    text = case.text()
    diags = [d for d in check_text(text).diagnostics if case.message in d.message]
    assert diags, [d.message for d in check_text(text).diagnostics]
    line, column = case.position()
    assert diags[0].span is not None and diags[0].span.line == line
    if case.exact:
        assert diags[0].span.column == column
    else:
        assert diags[0].span.column >= column
    analyse(text)  # the language server's path says the same without raising
    formatted(text)


def test_a_radius_below_the_surface_offers_the_altitude_reading_as_a_fix():
    case = next(c for c in CASES if c.name == "r_ca_below_the_surface")
    (d,) = [d for d in check_text(case.text()).diagnostics if d.code == "inside-body"]
    # the number read as an altitude, written as one or as the radius 1737.4 km (Moon, bodies.py) + 100 km
    assert [f.replacement for f in d.fixes] == ["r_ca altitude 100 km", "r_ca 1837.4 km"]
    assert d.hints == ("for 100 km above the surface, write r_ca altitude 100 km (or r_ca 1837.4 km)",)


@pytest.mark.parametrize("kind", ["blocks", "lists", "signs", "calls", "sums"])
def test_nesting_at_the_stated_limit_is_read_and_one_deeper_is_refused(kind):
    def nested(n: int) -> str:  # n levels, counting the spacecraft's block for the first four
        return {
            "blocks": TWO_BODY.replace(
                "mass 1200 kg", "mass 1200 kg\n  x " + "{ y " * (n - 1) + "}" * (n - 1)
            ),
            "lists": TWO_BODY.replace("mass 1200 kg", "mass " + "[" * (n - 1) + "1" + "]" * (n - 1) + " kg"),
            "signs": TWO_BODY.replace("mass 1200 kg", "mass " + "-" * (n - 1) + "1200 kg"),
            "calls": TWO_BODY.replace("mass 1200 kg", "mass " + "f(" * (n - 1) + "1" + ")" * (n - 1)),
            "sums": TWO_BODY.replace("at T0 + 45 min", "at T0" + " + 1 s" * n),
        }[kind]

    assert not [d for d in parse(nested(MAX_NESTING)).diagnostics if "nesting" in d.message]
    analyse(nested(MAX_NESTING))
    formatted(nested(MAX_NESTING))
    assert [d for d in parse(nested(MAX_NESTING + 1)).diagnostics if NESTING in d.message]


@pytest.mark.parametrize("name", list(VALID))
def test_inputs_that_crashed_or_were_refused_check_clean_and_format(name):
    text = VALID[name]
    assert check_text(text).diagnostics == []
    assert analyse(text).diagnostics == []
    out, diags = formatted(text)
    assert diags == [] and check_text(out).diagnostics == []
    assert formatted(out)[0] == out
    assert "\ufeff" not in out and "\r" not in out.replace("\r\n", "")


def test_mis_check_reports_every_case_positioned_and_never_crashes(tmp_path):
    paths = []
    for case in CASES:
        path = tmp_path / f"{case.name}.mis"
        path.write_text(case.text(), encoding="utf-8", newline="")
        paths.append(path)
    r = subprocess.run([str(MIS), "check", *map(str, paths)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 1
    assert "internal error" not in r.stdout + r.stderr and "Traceback" not in r.stdout + r.stderr
    for case, path in zip(CASES, paths, strict=True):
        line, column = case.position()
        found = re.findall(rf"^{re.escape(str(path))}:(\d+):(\d+): error: (.*)$", r.stdout, re.M)
        hits = [(int(a), int(b)) for a, b, m in found if case.message in m]
        assert hits, (case.name, found)
        assert hits[0][0] == line and (hits[0][1] == column if case.exact else hits[0][1] >= column), (
            case.name
        )


def test_the_valid_inputs_run_end_to_end(tmp_path):
    path = tmp_path / "all.mis"
    text = "\ufeff" + ("# a comment\n" * DEEP + TWO_BODY).replace("\n", "\r")
    path.write_text(text, encoding="utf-8", newline="")
    r = subprocess.run(
        [str(MIS), "run", str(path), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert "nominal run ok, 3 events" in r.stderr


def test_deeply_nested_json_is_a_positioned_error_not_a_recursion_error():
    from mis.interpreter.frontend.load import load_json

    text = '{"mission": {"title": "x"},\n "events": ' + "[" * 3000 + "]" * 3000 + "}"
    (d,) = load_json(text).diagnostics
    assert d.message == f"nesting deeper than {MAX_NESTING} levels"
    assert (d.span.line, d.span.column) == (2, 12 + MAX_NESTING - 1)  # the 65th bracket: 2 levels before it


def test_a_refused_initial_event_is_reported_where_it_is_wrong_not_also_as_missing():
    case = next(c for c in CASES if c.name == "covariance_not_semi_definite")
    assert [d.code for d in check_text(case.text()).diagnostics] == ["invalid"]
    assert (
        "there is no 'initial' event"
        in check_text(TWO_BODY.replace("initial leo", "maneuver leo")).diagnostics[0].message
    )
