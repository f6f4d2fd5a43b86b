"""The one position conversion (lsp/positions.py) against the encodings themselves: a
column in UTF-16 code units is the length of the UTF-16 encoding of the line's text
before it (🚀 is two units, Δ and ü one), in UTF-8 the byte count, in UTF-32 the code
points; and converting back gives the same offset."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from lsp_support import NON_ASCII

from mis.grammar.diagnostics import Span
from mis.lsp.positions import UTF8, UTF16, UTF32, LineIndex, Pos

ENCODED = {UTF16: ("utf-16-le", 2), UTF8: ("utf-8", 1), UTF32: ("utf-32-le", 4)}


def _expected(text: str, offset: int, encoding: str) -> Pos:
    line = text.count("\n", 0, offset)
    start = text.rfind("\n", 0, offset) + 1
    codec, width = ENCODED[encoding]
    return Pos(line, len(text[start:offset].encode(codec)) // width)


def test_utf16_columns_count_surrogate_pairs_after_non_ascii_comments():
    text = "# Δv für Mond 🚀 x\nsat"
    lines = LineIndex(text)
    x = text.index("x")
    assert lines.position_of_offset(x) == Pos(0, len("# Δv für Mond ") + 2 + 1)
    assert lines.position(2, 1) == Pos(1, 0)
    assert lines.offset(Pos(0, 17)) == x


def test_span_to_range_matches_the_encodings_on_the_non_ascii_scenario():
    for encoding in (UTF16, UTF8, UTF32):
        lines = LineIndex(NON_ASCII, encoding)
        for needle in ("epoc", "frmae", "burn + 1 d", 'für Mond 🚀" {', "# Δv\n"):
            i = NON_ASCII.index(needle)
            j = i + len(needle)
            line, col = lines.line_column(i)
            end_line, end_col = lines.line_column(j)
            start, end = lines.range(Span(line, col, end_line, end_col, i, j))
            assert start == _expected(NON_ASCII, i, encoding)
            assert end == _expected(NON_ASCII, j, encoding)


def test_a_position_inside_a_surrogate_pair_or_past_the_line_end_is_clamped():
    text = "a🚀b\nnext"
    lines = LineIndex(text)
    assert lines.offset(Pos(0, 2)) == 2  # in the middle of 🚀: the character after it
    assert lines.offset(Pos(0, 99)) == 3  # past the end of the line: its end
    assert lines.offset(Pos(7, 0)) == len(text)  # past the last line: the end of the text
    assert lines.range(None) == (Pos(0, 0), Pos(0, 0))


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet=st.sampled_from(list("ab \n\tΔü🚀#{}\r")), max_size=60), st.data())
def test_offsets_round_trip_through_lsp_positions(text, data):
    offset = data.draw(st.integers(0, len(text)))
    for encoding in (UTF16, UTF8, UTF32):
        lines = LineIndex(text, encoding)
        pos = lines.position_of_offset(offset)
        assert pos == _expected(text, offset, encoding)
        assert lines.offset(pos) == offset
