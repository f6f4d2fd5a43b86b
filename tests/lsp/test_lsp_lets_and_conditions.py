"""The language server on `let` names and stopping conditions (issue 16): completion of let names
where a value is expected, go to definition, references and rename of a let, hover on its uses;
completion of quantities and bodies inside `when` and of bodies in geometric events, hover on a
quantity and on an n-th occurrence."""

from __future__ import annotations

import pytest

from mis.lsp import navigate
from mis.lsp.analysis import analyse
from mis.lsp.complete import complete
from mis.lsp.hover import hover
from mis.stdlib import quantities

TEXT = '''let h = 100 km
let dt = 2 * h / (1 km/s)
mission "m" { epoch 2026-02-28T16:27:47.799 UTC }
initial i at T0 { state cartesian ICRF Moon { r [h, 0 km, 0 km]; v [0, 1, 0] km/s } }
maneuver m at T0 + dt { dv [1, -2, 3] m/s }
predict low at when altitude(Moon) < h / 2
terminate at apoapsis(Moon, 2)
'''


def _labels(text: str) -> list[str]:
    return [c.label for c in complete(text, len(text))]


def test_go_to_definition_references_and_hover_on_the_uses_of_a_let():
    a = analyse(TEXT)
    use = TEXT.index("h / 2")
    (definition,) = navigate.definition(a.index, use)
    assert (definition.line, definition.column) == (1, 5)
    lines = sorted((s.line, s.column) for s in navigate.references(a.index, use))
    assert lines == [(1, 5), (2, 14), (4, 50), (6, 38)]
    assert "= 100 km" in hover(a, use).markdown


def test_rename_of_a_let_edits_every_use():
    a = analyse(TEXT)
    edits = navigate.rename(a.index, TEXT.index("dt"), "delay")
    assert sorted((s.line, s.column) for s, _ in edits) == [(2, 5), (5, 20)]
    text = TEXT
    for span, new in sorted(edits, key=lambda e: -e[0].start):
        text = text[:span.start] + new + text[span.end:]
    assert "let delay = 2 * h" in text and "at T0 + delay {" in text
    with pytest.raises(navigate.RenameError, match="reserved"):
        navigate.rename(a.index, TEXT.index("dt"), "Moon")
    with pytest.raises(navigate.RenameError, match="already"):
        navigate.rename(a.index, TEXT.index("dt"), "h")


@pytest.mark.parametrize("tail", ["spacecraft s { mass ", "maneuver m2 at T0 + ",
                                  "predict p at when altitude(Moon) < "])
def test_let_names_complete_where_a_value_is_expected(tail):
    assert {"h", "dt"} <= set(_labels(TEXT + tail))


def test_conditions_complete_quantities_bodies_and_units():
    assert _labels(TEXT + "predict p at when ") == list(quantities.names())
    assert "Moon" in _labels(TEXT + "predict p at when altitude(")
    assert _labels(TEXT + "predict p at when speed(Moon) > 1 ")[:2] == ["km/s", "m/s"]
    assert "when" in _labels(TEXT + "predict p at ")
    assert "Earth" in _labels(TEXT + "predict p at periapsis(")


def test_hover_on_a_quantity_and_on_an_nth_occurrence():
    a = analyse(TEXT)
    assert "radius minus the body's equatorial radius" in hover(a, TEXT.index("altitude(")).markdown
    h = hover(a, TEXT.index("apoapsis(")).markdown
    assert "N-th occurrence" in h and "at apoapsis(Moon, 2)" in h
