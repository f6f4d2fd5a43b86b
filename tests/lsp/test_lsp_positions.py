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
    """LSP's position of an offset, counted character by character: lines end at '\\n', '\\r\\n'
    and a lone '\\r' (nothing else); an offset between '\\r' and '\\n' is the end of its line."""
    if 0 < offset < len(text) and text[offset - 1] == "\r" and text[offset] == "\n":
        offset -= 1
    line, start, i = 0, 0, 0
    while i < offset:
        if text[i] == "\n" or (text[i] == "\r" and text[i + 1 : i + 2] != "\n"):
            line, start = line + 1, i + 1
        i += 1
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
@given(st.text(alphabet=st.sampled_from([*"ab \n\tΔü🚀#{}\r\f\v\x1c\x85", "\u2028"]), max_size=60),
       st.data())
def test_offsets_round_trip_through_lsp_positions(text, data):
    offset = data.draw(st.integers(0, len(text)))
    inside_crlf = 0 < offset < len(text) and text[offset - 1 : offset + 1] == "\r\n"
    for encoding in (UTF16, UTF8, UTF32):
        lines = LineIndex(text, encoding)
        pos = lines.position_of_offset(offset)
        assert pos == _expected(text, offset, encoding)
        assert lines.offset(pos) == offset - inside_crlf  # inside a CR LF: the end of its line


def test_only_lf_crlf_and_cr_break_lines_for_lsp_and_only_lf_for_the_core():
    text = "a\fb\vc\x1cd\x85e\u2028f\u2029g\rh\r\ni\nj"
    lines = LineIndex(text)
    assert lines.starts == [0, text.index("h"), text.index("i"), text.index("j")]
    assert lines.position_of_offset(text.index("g")) == Pos(0, 12)  # seven characters splitlines breaks at
    assert lines.position_of_offset(text.index("h")) == Pos(1, 0)
    # the core's line 1 column 15 ("h": its lines end at '\\n' only) is LSP's line 1 column 0
    assert lines.line_column(text.index("h")) == (1, 15) and lines.position(1, 15) == Pos(1, 0)
    assert lines.position(2, 1) == Pos(2, 0) and lines.position(3, 1) == Pos(3, 0)
