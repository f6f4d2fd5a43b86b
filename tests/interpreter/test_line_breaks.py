"""`mis check` shows the source line of a diagnostic as the parser counts lines (at '\\n' only):
a form feed, vertical tab, \\x1c, U+0085 or U+2028 in a comment is text, so the line shown under
`file:line:col` is the line the position names (str.splitlines, which breaks at them, showed
a line above it; issue 20). The truth: the file's lines split at '\\n' by the test."""

from __future__ import annotations

import pytest

from mis.grammar.diagnostics import render_all
from mis.interpreter.frontend.session import check_text

BREAKS = ["\f", "\v", "\x1c", "\x85", "\u2028", "\u2029"]


@pytest.mark.parametrize("char", BREAKS, ids=[f"U+{ord(c):04X}" for c in BREAKS])
def test_the_line_shown_is_the_line_of_the_position(char):
    text = (f'# a comment with {char} inside\nmission "x" {{ epoch 2026-01-01T00:00:00 UTC }}\n'
            "spacecraft probe { mass 500 kg; colour 1 }\n")
    checked = check_text(text)
    d = next(d for d in checked.diagnostics if "colour" in d.message)
    assert (d.span.line, d.span.column) == (3, 33)
    shown = render_all([d], checked.source).splitlines()
    assert shown[1].endswith("| " + text.split("\n")[2])
