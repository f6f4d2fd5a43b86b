"""The formatter (grammar/format.py): idempotent, meaning-preserving (the formatted text
loads to the same model), comment-preserving, and the documented style."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lsp_support import NON_ASCII, SCENARIOS

from mis.grammar.format import LINE_LIMIT, format_text, formatted, lex
from mis.interpreter.frontend.session import check_text
from mis.grammar.syntax import parse

HEADER = 'mission "x" {\n  epoch 2026-01-01T00:00:00 UTC\n}\n'


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_formatting_a_shipped_scenario_twice_gives_the_same_text(path):
    once = format_text(path.read_text(encoding="utf-8"))
    assert format_text(once) == once


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_a_formatted_scenario_loads_to_the_same_model(path):
    text = path.read_text(encoding="utf-8")
    before, after = check_text(text), check_text(format_text(text))
    assert before.loaded.scenario is not None
    assert after.loaded.scenario.model_dump() == before.loaded.scenario.model_dump()
    assert [d.message for d in after.diagnostics] == [d.message for d in before.diagnostics]


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_a_messy_scenario_formats_to_the_shipped_layout_of_its_tokens(path):
    """Mess up a scenario's indentation and the formatter gives a text with the same tree,
    the same comments and the same model."""
    text = path.read_text(encoding="utf-8")
    messy = "\n".join(
        "     " + line.strip() if i % 2 else line.strip() for i, line in enumerate(text.split("\n"))
    )
    out = format_text(messy)
    assert parse(out).diagnostics == []
    assert [c.text for c in parse(out).comments] == [c.text for c in parse(text).comments]
    assert check_text(out).loaded.scenario.model_dump() == check_text(text).loaded.scenario.model_dump()
    assert format_text(out) == out


def test_the_style_spacing_indentation_and_blank_lines():
    text = (
        HEADER + "\n\n\n"
        "spacecraft sat {   # the vehicle\n"
        "      mass 500kg\n"
        "engine main { isp 320 s ;}\n"
        "}\n"
        "maneuver m at T0+45min{ dv [ 100,0 ,-5, ] m/s;frame VNC }\n"
        "\n"
        "   # a comment on its own line\n"
        "world actual { offset -5 s; unmodeled_accel [1e-12, 0, 0] km/s^2 until T0+50h }\n"
    )
    assert format_text(text) == (
        HEADER + "\n"
        "spacecraft sat {  # the vehicle\n"
        "  mass 500 kg\n"
        "  engine main { isp 320 s }\n"
        "}\n"
        "maneuver m at T0 + 45 min { dv [100, 0, -5] m/s; frame VNC }\n"
        "\n"
        "# a comment on its own line\n"
        "world actual { offset -5 s; unmodeled_accel [1e-12, 0, 0] km/s^2 until T0 + 50 h }\n"
    )


def test_a_block_written_over_lines_gets_one_statement_per_line():
    text = HEADER + "station gs { lat 1 deg; lon 2 deg\n alt 1 km }\n"
    assert format_text(text) == HEADER + "station gs {\n  lat 1 deg\n  lon 2 deg\n  alt 1 km\n}\n"


def test_a_one_line_block_longer_than_the_limit_is_expanded():
    long = "station gs { " + "; ".join(f"lat {i}.000000000 deg" for i in range(12)) + " }\n"
    out = format_text(HEADER + long)
    assert all(len(line) <= LINE_LIMIT for line in out.split("\n"))
    assert out.count("\n  lat ") == 12
    assert format_text(out) == out


def test_line_breaks_inside_lists_are_kept_and_indented():
    text = (
        HEADER
        + "initial i at T0 {\n  state cartesian ICRF Earth {\n r [1,\n2, 3] km\n v [1, 2, 3] km/s }\n}\n"
    )
    out = format_text(text)
    assert "    r [1,\n      2, 3] km\n" in out
    assert format_text(out) == out


def test_comments_are_kept_exactly_including_non_ascii_ones():
    out = format_text(NON_ASCII)
    assert [c.text for c in parse(out).comments] == [c.text for c in parse(NON_ASCII).comments]
    assert "}  # 🚀🚀 für\n" in out


def test_crlf_files_stay_crlf():
    text = HEADER.replace("\n", "\r\n") + "station gs {  # c\r\n lat 1 deg\r\n}\r\n"
    out = format_text(text)
    assert out == (HEADER + "station gs {  # c\n  lat 1 deg\n}\n").replace("\n", "\r\n")


def test_a_file_that_does_not_parse_is_returned_unchanged_with_its_diagnostics():
    text = HEADER + "station gs {\n  lat 1 deg\n"
    out, diags = formatted(text)
    assert out == text
    assert diags and diags[0].code == "syntax"


def test_the_scanner_is_lossless():
    for text in [
        NON_ASCII,
        *(p.read_text(encoding="utf-8") for p in SCENARIOS),
        'a "open\n\\\n@ ~ 1e-3 km/s^2',
    ]:
        assert "".join(t.text for t in lex(text)) == text


_PIECES = [
    "\n",
    " ",
    ";",
    "{",
    "}",
    "[",
    "]",
    ",",
    "-",
    "+",
    "# c\n",
    "1",
    "2.5 km",
    "T0",
    "x",
    "\n\n",
    "station s {",
    "lat 1 deg",
    "maneuver m at T0 + 1 h {",
    "dv [1, 0, 0] m/s",
    "}",
]


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.sampled_from(SCENARIOS),
    st.lists(st.tuples(st.integers(0, 10_000), st.sampled_from(_PIECES)), max_size=4),
)
def test_edited_scenarios_that_parse_format_idempotently_to_the_same_tree(path, edits):
    text = path.read_text(encoding="utf-8")
    for at, piece in edits:
        i = at % (len(text) + 1)
        text = text[:i] + piece + text[i:]
    out, diags = formatted(text)
    if diags:
        assert out == text
        assert all(d.code != "format" for d in diags), "the formatter changed the meaning of a file"
        return
    assert format_text(out) == out
