"""`let NAME = EXPR` and arithmetic over quantities: evaluated at check time, dimension-checked,
usable wherever a quantity is; the formatter keeps the expression, the hover shows the value.
Truth: the arithmetic done by hand here on the constants of stdlib/bodies.py (Moon radius
1737.4 km, GM 4902.800076 km^3/s^2) and the unit factors (1 min = 60 s, 1 deg = pi/180 rad)."""

from __future__ import annotations

import math

import pytest

from mis.grammar.format import formatted
from mis.interpreter.frontend.session import check_text
from mis.lsp.analysis import analyse
from mis.lsp.hover import hover

HEADER = 'mission "m" { epoch 2026-02-28T16:27:47.799 UTC }\n'
LETS = """let h = 100 km
let r_lo = Moon.radius + h
let v_circ = sqrt(Moon.gm / r_lo)
let tilt = 30 deg
"""
TEXT = LETS + HEADER + """initial i at T0 {
  state cartesian ICRF Moon { r [r_lo, 0 km, 0 km]; v [0 km/s, v_circ * cos(tilt), v_circ * sin(tilt)] }
}
maneuver m at T0 + 2 * 30 min { dv [1, -2, 3] m/s }
terminate at T0 + (1 h + 30 min) / 2
"""


def scenario(text: str):
    checked = check_text(text)
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    return checked.loaded.scenario


def test_lets_and_expressions_evaluate_where_quantities_are_taken():
    s = scenario(TEXT)
    state = s.events[0].state
    v = math.sqrt(4902.800076 / 1837.4)
    assert state.r == pytest.approx((1837.4, 0.0, 0.0), abs=1e-12)
    assert state.v == pytest.approx((0.0, v * math.sqrt(3) / 2, v / 2), rel=1e-12)
    assert s.events[1].time.offset == 3600.0 and s.events[2].time.offset == 2700.0


@pytest.mark.parametrize(("let", "message"), [
    ("let a = 100 km + 2 s", "cannot add a duration to a length"),
    ("let b = sin(3 km)", "sin(...) takes an angle, not a length"),
    ("let c = Mars.colour", "'colour' is not a body constant"),
    ("let d = sqrt(2 km)", "sqrt(...) takes a positive value whose units have even powers"),
    ("let e = 1 km / 0", "division by zero"),
    ("let Moon = 3 km", "'Moon' is a reserved name"),
    ("let f = T0 + 1 h", "a let's value is a quantity"),
])
def test_a_mistake_in_an_expression_is_a_positioned_error(let, message):
    (d,) = [d for d in check_text(let + "\n" + TEXT).diagnostics if message in d.message]
    assert d.span.line == 1 and d.span.column >= 5


def test_a_let_of_the_wrong_dimension_is_refused_where_it_is_used():
    text = "let e = 1 km\n" + TEXT.replace("terminate at T0 + (1 h + 30 min) / 2", "terminate at T0 + e")
    (d,) = [d for d in check_text(text).diagnostics if d.severity == "error"]
    assert "expected a duration" in d.message and (d.span.line, d.span.column) == (11, 19)


def test_the_formatter_keeps_the_expressions_as_written():
    messy = TEXT.replace("let r_lo = Moon.radius + h", "let r_lo=Moon . radius+h").replace(
        "2 * 30 min", "2*30 min")
    out, diags = formatted(messy)
    assert diags == [] and out == formatted(TEXT)[0]
    assert "let r_lo = Moon.radius + h\n" in out and "at T0 + 2 * 30 min {" in out
    assert "terminate at T0 + (1 h + 30 min) / 2\n" in out


def test_hover_on_a_let_shows_its_value_in_mis_units():
    a = analyse(TEXT)
    h = hover(a, TEXT.index("v_circ"))
    assert h is not None and f"= {math.sqrt(4902.800076 / 1837.4):.10g} km/s" in h.markdown
    assert "= 1837.4 km" in hover(a, TEXT.index("r_lo")).markdown
    assert "= 1837.4 km" in hover(a, TEXT.index("[r_lo") + 1).markdown  # a use of the name


def test_a_body_declarations_constant_is_the_one_a_let_reads():
    s = scenario("body Moon { radius 1740 km }\n" + TEXT)
    assert s.events[0].state.r[0] == pytest.approx(1840.0, abs=1e-12)
    assert s.events[0].state.v[1] == pytest.approx(math.sqrt(4902.800076 / 1840.0) * math.sqrt(3) / 2, rel=1e-12)


def test_a_let_gives_an_altitude():
    text = "let h2 = 50 km * 2\n" + TEXT + "targeting aim at T0 + 10 min { target Moon { r_ca altitude h2 } }\n"
    aim = next(e for e in scenario(text).events if e.name == "aim")
    assert aim.target.r_ca == pytest.approx(1837.4, abs=1e-9) and aim.target.altitude == 100.0
    (d,) = [d for d in check_text("let altitude = 1 km\n" + TEXT).diagnostics if d.severity == "error"]
    assert d.message == "'altitude' is a reserved name"


def test_the_json_form_keeps_each_expression_and_its_value():
    """Issue 16, item 1: the JSON form holds the values in the fields, and beside them each let as
    written with its value, and each field written with an expression, as written."""
    text = TEXT.replace("terminate at T0 + (1 h + 30 min) / 2",
                        "predict low at when altitude(Moon) < h / 2\nterminate at T0 + (1 h + 30 min) / 2")
    data = scenario(text).model_dump(by_alias=True)
    lets = {x["name"]: x for x in data["lets"]}
    assert lets["r_lo"] == {"name": "r_lo", "expression": "Moon.radius + h", "value": pytest.approx(1837.4),
                            "unit": "km"}
    assert lets["v_circ"]["unit"] == "km/s" and lets["tilt"]["value"] == pytest.approx(math.pi / 6)
    assert data["expressions"] == {
        "/events/0/state/r": "[r_lo, 0 km, 0 km]",
        "/events/0/state/v": "[0 km/s, v_circ * cos(tilt), v_circ * sin(tilt)]",
        "/events/1/time": "T0 + 2 * 30 min",
        "/events/2/time/condition/value": "h / 2",
        "/events/3/time": "T0 + (1 h + 30 min) / 2",
    }
    assert data["events"][0]["state"]["r"] == pytest.approx((1837.4, 0.0, 0.0))  # the value itself
    assert data["events"][2]["time"]["condition"]["value"] == pytest.approx(50.0)
    again = check_text(scenario(text).model_dump_json(by_alias=True), json_form=True)  # `mis run` reads it back
    assert again.ok and again.loaded.scenario.lets == scenario(text).lets


def test_the_formatter_keeps_conditions_and_counts_as_written():
    text = TEXT + "predict low at when altitude(Moon) < h / 2\nterminate t2 at periapsis(Moon, 2)\n"
    messy = text.replace("when altitude(Moon) < h / 2", "when  altitude( Moon )<h/2").replace(
        "periapsis(Moon, 2)", "periapsis( Moon,2 )")
    out, diags = formatted(messy)
    assert diags == [] and out == formatted(text)[0]
    assert "predict low at when altitude(Moon) < h / 2\n" in out and "at periapsis(Moon, 2)\n" in out
