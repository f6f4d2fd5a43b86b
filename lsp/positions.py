"""Positions between the language core and LSP: the one conversion helper.

The core counts 1-based lines and 1-based columns in code points (as lark does); LSP counts
0-based lines and 0-based columns in the code units of the negotiated position encoding,
UTF-16 by default (a character beyond the Basic Multilingual Plane, such as 🚀, is two
UTF-16 units, one code point, four UTF-8 bytes).

The two count lines differently, and both differ from `str.splitlines`: the core's lines end
at '\\n' only (a '\\r' before it is part of no column the core reports); LSP's end at '\\n',
'\\r\\n' and a lone '\\r' (LSP 3.17, "Text Documents"), never at a form feed, vertical tab,
U+001C..U+001E, U+0085, U+2028 or U+2029, which `splitlines` also takes for line breaks. So
a core position goes through its code-point offset: core (line, column) -> offset (core
lines) -> LSP position (LSP lines), and back.
"""

from __future__ import annotations

import bisect
import re
from dataclasses import dataclass

from mis.grammar.diagnostics import Span

UTF8, UTF16, UTF32 = "utf-8", "utf-16", "utf-32"


def _units(s: str, encoding: str) -> int:
    if encoding == UTF32 or s.isascii():
        return len(s)
    if encoding == UTF8:
        return len(s.encode("utf-8", "surrogatepass"))
    return len(s.encode("utf-16-le", "surrogatepass")) // 2


@dataclass(frozen=True, slots=True)
class Pos:
    """An LSP position: 0-based line, 0-based character in code units of the encoding."""

    line: int
    character: int


def lsp_line_starts(text: str) -> list[int]:
    """The offsets where LSP's lines start: after each '\\n', '\\r\\n' and lone '\\r'."""
    return [0, *(m.end() for m in _LSP_BREAK.finditer(text))]


def lsp_lines(text: str) -> list[str]:
    """The lines of a text as LSP counts them, each with its line break (`str.splitlines(True)`
    with LSP's three line breaks only); no empty last line."""
    starts = lsp_line_starts(text)
    return [text[a:b] for a, b in zip(starts, [*starts[1:], len(text)], strict=True) if a < b]


_LSP_BREAK = re.compile(r"\r\n|\r|\n")


class LineIndex:
    """Line starts of a text, converting code-point positions to and from LSP positions."""

    def __init__(self, text: str, encoding: str = UTF16):
        self.text = text
        self.encoding = encoding
        core = [0]
        i = text.find("\n")
        while i >= 0:
            core.append(i + 1)
            i = text.find("\n", i + 1)
        self.core_starts = core  # the core's lines: '\\n' only
        self.starts = lsp_line_starts(text) if "\r" in text else core  # LSP's lines

    def line_text(self, line0: int) -> str:
        """The text of a 0-based LSP line, without its line break."""
        if line0 < 0 or line0 >= len(self.starts):
            return ""
        end = self.starts[line0 + 1] if line0 + 1 < len(self.starts) else len(self.text)
        return self.text[self.starts[line0] : end].rstrip("\r\n")

    # core -> LSP
    def position(self, line: int, column: int) -> Pos:
        """The LSP position of a core 1-based line and 1-based code-point column."""
        line0 = min(max(line - 1, 0), len(self.core_starts) - 1)
        start = self.core_starts[line0]
        end = self.core_starts[line0 + 1] - 1 if line0 + 1 < len(self.core_starts) else len(self.text)
        return self._lsp(start + min(max(column - 1, 0), end - start))

    def _lsp(self, offset: int) -> Pos:
        """The LSP position of a code-point offset (inside a line break: the line's end)."""
        line0 = bisect.bisect_right(self.starts, offset) - 1
        text = self.line_text(line0)
        return Pos(line0, _units(text[: offset - self.starts[line0]], self.encoding))

    def range(self, span: Span | None) -> tuple[Pos, Pos]:
        """The LSP range of a core span (the file's start for a span-less diagnostic)."""
        if span is None:
            return Pos(0, 0), Pos(0, 0)
        return self.position(span.line, span.column), self.position(span.end_line, span.end_column)

    def position_of_offset(self, offset: int) -> Pos:
        return self._lsp(min(max(offset, 0), len(self.text)))

    # LSP -> core
    def offset(self, pos: Pos) -> int:
        """The code-point offset of an LSP position (a character past the line's end is its end)."""
        if pos.line >= len(self.starts):
            return len(self.text)
        text = self.line_text(max(pos.line, 0))
        start = self.starts[max(pos.line, 0)]
        if text.isascii() or self.encoding == UTF32:
            return start + min(max(pos.character, 0), len(text))
        units = 0
        for i, ch in enumerate(text):
            if units >= pos.character:
                return start + i
            units += _units(ch, self.encoding)
        return start + len(text)

    def line_column(self, offset: int) -> tuple[int, int]:
        """The core 1-based line and column of a code-point offset."""
        offset = min(max(offset, 0), len(self.text))
        line0 = bisect.bisect_right(self.core_starts, offset) - 1
        return line0 + 1, offset - self.core_starts[line0] + 1

    def span(self, start: int, end: int) -> Span:
        """A core span of the offsets [start, end)."""
        l1, c1 = self.line_column(start)
        l2, c2 = self.line_column(end)
        return Span(l1, c1, l2, c2, start, end)
