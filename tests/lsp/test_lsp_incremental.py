"""The server's incremental parse (lsp/incremental.py) and the check of the document it
parsed (`session.check_text(..., document=)`, as lsp/analysis.analyse calls it) against the
core: after any sequence of edits, the Document is exactly `syntax.parse` of the text (items,
spans, comments, diagnostics), and the diagnostics are exactly `session.check_text`'s.
`syntax.parse` is itself chunked, so both are also held to an independent reference: the LALR
parser run over the whole file at once, which a file without syntax errors must parse to the
same items, spans and comments."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lsp_support import NON_ASCII, SCENARIOS

from mis.grammar import syntax
from mis.grammar.syntax import parse
from mis.interpreter.frontend.session import check_text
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


def whole_file(text: str) -> syntax.Document:
    """The independent reference: one driver (the LALR parser with its panic-mode recovery) over
    the whole text, no chunks, no cache, no shifted spans."""
    driver = syntax._Driver(text)
    return syntax.Document(driver.run(), syntax._collect_comments(text), driver.diagnostics, text)


def same_as_the_core(parser: IncrementalParser, text: str) -> bool:
    """The incremental Document is the core's; where the whole-file parse finds no syntax error, it
    is also the whole-file parse's (and has no error either). Returns whether the text was valid."""
    doc = parser.parse(text)
    core = parse(text)
    assert doc.items == core.items
    assert doc.comments == core.comments
    assert doc.diagnostics == core.diagnostics
    assert check_text(text, "f.mis", document=doc).diagnostics == check_text(text, "f.mis").diagnostics
    whole = whole_file(text) if "\x00" not in text else None
    if whole is None or whole.diagnostics:
        return False
    assert doc.items == whole.items and doc.comments == whole.comments and doc.diagnostics == []
    return True


def test_chunks_start_at_items_outside_brackets():
    text = (
        'mission "x" {\n  epoch 2026-01-01T00:00:00 UTC\n}\n# c\nstation s { lat [1,\n2] }\nterminate at T0\n'
    )
    starts = [text[i:].split("\n")[0] for i, _ in boundaries(text)]
    assert starts == ['mission "x" {', "station s { lat [1,", "terminate at T0"]


def test_every_shipped_scenario_parses_as_the_whole_file_does():
    assert len(TEXTS) >= 10
    for text in TEXTS:
        assert same_as_the_core(IncrementalParser(), text)


def test_an_edit_reparses_only_its_chunk():
    text = TEXTS[0]
    parser = IncrementalParser()
    assert same_as_the_core(parser, text)
    cached = dict(parser._cache)
    edited = text.replace("500 kg", "600 kg") if "500 kg" in text else text.replace("1200 kg", "1300 kg")
    assert edited != text
    assert same_as_the_core(parser, edited)  # and the whole-file parse of the edited text
    assert len(set(parser._cache) - set(cached)) == 1


def test_a_syntax_error_is_reported_on_its_line_and_every_item_is_kept():
    """A line of words after the header comments (the first comment line cut in two): the errors
    are on that line only, every item of the file is kept, and the Document is the whole-file
    parse's, diagnostics included (its panic-mode recovery also resumes at the next line)."""
    text = TEXTS[0]
    i = text.index("\n") // 2
    broken = text[:i] + "station s { lat 1 deg }\n" + text[i:]
    parser = IncrementalParser()
    assert same_as_the_core(parser, text)
    assert not same_as_the_core(parser, broken)
    doc, whole = parser.parse(broken), whole_file(broken)
    assert doc.diagnostics and {d.span.line for d in doc.diagnostics} == {2}
    assert [(it.keyword, it.name) for it in doc.items] == [(it.keyword, it.name) for it in parse(text).items]
    assert (doc.items, doc.comments, doc.diagnostics) == (whole.items, whole.comments, whole.diagnostics)
    assert same_as_the_core(parser, text)


@pytest.mark.slow
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(TEXTS), EDITS)
def test_incremental_parses_of_an_edited_file_are_the_cores(text, edits):
    parser = IncrementalParser()
    assert same_as_the_core(parser, text)
    for where, length, piece in edits:
        i = int(where * len(text))
        text = text[:i] + piece + text[i + length :]
        same_as_the_core(parser, text)
