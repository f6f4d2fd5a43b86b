"""The server's incremental parse (lsp/incremental.py) and its check of a parsed document
(lsp/analysis.check_document) against the core: after any sequence of edits, the Document
is exactly `syntax.parse` of the text (items, spans, comments, diagnostics), and the
diagnostics are exactly `session.check_text`'s."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lsp_support import NON_ASCII, SCENARIOS

from mis.interpreter.frontend.session import check_text
from mis.grammar.syntax import parse
from mis.lsp.analysis import check_document
from mis.lsp.incremental import IncrementalParser, boundaries

TEXTS = [p.read_text(encoding="utf-8") for p in SCENARIOS] + [NON_ASCII]
PIECES = st.sampled_from(
    [
        "{",
        "}",
        "[",
        "]",
        "(",
        ")",
        ",",
        ";",
        "\n",
        "\n\n",
        " ",
        "-",
        "#",
        '"',
        "\\\n",
        "at",
        "T0",
        "km",
        "1",
        "x",
        "Δv 🚀",
        "station s { lat 1 deg }\n",
        "terminate at T0 + 1 d\n",
        "maneuver m at T0 { dv [1, 0, 0] m/s }\n",
        "\x00",
        "\r\n",
    ]
)
EDITS = st.lists(st.tuples(st.floats(0, 1), st.integers(0, 6), PIECES), min_size=1, max_size=8)


def same_as_the_core(parser: IncrementalParser, text: str) -> None:
    doc = parser.parse(text)
    core = parse(text)
    assert doc.items == core.items
    assert doc.comments == core.comments
    assert doc.diagnostics == core.diagnostics
    assert check_document(text, "f.mis", doc).diagnostics == check_text(text, "f.mis").diagnostics


def test_chunks_start_at_items_outside_brackets():
    text = (
        'mission "x" {\n  epoch 2026-01-01T00:00:00 UTC\n}\n# c\nstation s { lat [1,\n2] }\nterminate at T0\n'
    )
    starts = [text[i:].split("\n")[0] for i, _ in boundaries(text)]
    assert starts == ['mission "x" {', "station s { lat [1,", "terminate at T0"]


def test_an_edit_reparses_only_its_chunk():
    text = TEXTS[0]
    parser = IncrementalParser()
    same_as_the_core(parser, text)
    cached = dict(parser._cache)
    edited = text.replace("500 kg", "600 kg") if "500 kg" in text else text.replace("1200 kg", "1300 kg")
    same_as_the_core(parser, edited)
    assert len(set(parser._cache) - set(cached)) == 1


def test_a_syntax_error_makes_the_whole_file_parse_as_one():
    """The core's error recovery depends on what came before the error: here a line of words
    after the header comments makes it drop every item of the file, which parsing the chunks
    from the error on would not."""
    text = TEXTS[0]
    i = text.index("\n") // 2
    broken = text[:i] + "station s { lat 1 deg }\n" + text[i:]
    parser = IncrementalParser()
    same_as_the_core(parser, text)
    same_as_the_core(parser, broken)
    same_as_the_core(parser, text)


@pytest.mark.slow
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(TEXTS), EDITS)
def test_incremental_parses_of_an_edited_file_are_the_cores(text, edits):
    parser = IncrementalParser()
    same_as_the_core(parser, text)
    for where, length, piece in edits:
        i = int(where * len(text))
        text = text[:i] + piece + text[i + length :]
        same_as_the_core(parser, text)
