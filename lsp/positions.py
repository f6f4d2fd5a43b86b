"""Positions between the language core and LSP: the one conversion helper.

The core counts 1-based lines and 1-based columns in code points (as lark does); LSP counts
0-based lines and 0-based columns in the code units of the negotiated position encoding,
UTF-16 by default (a character beyond the Basic Multilingual Plane, such as 🚀, is two
UTF-16 units, one code point, four UTF-8 bytes). Lines end at '\\n', as the parser counts them
(a '\\r' before it is part of no column the core reports).
"""

from __future__ import annotations

import bisect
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


class LineIndex:
    """Line starts of a text, converting code-point positions to and from LSP positions."""

    def __init__(self, text: str, encoding: str = UTF16):
        self.text = text
        self.encoding = encoding
        starts = [0]
        i = text.find("\n")
        while i >= 0:
            starts.append(i + 1)
            i = text.find("\n", i + 1)
        self.starts = starts

    def line_text(self, line0: int) -> str:
        """The text of a 0-based line, without its newline."""
        if line0 < 0 or line0 >= len(self.starts):
            return ""
        end = self.starts[line0 + 1] - 1 if line0 + 1 < len(self.starts) else len(self.text)
        return self.text[self.starts[line0] : end]

    # core -> LSP
    def position(self, line: int, column: int) -> Pos:
        """The LSP position of a 1-based line and 1-based code-point column."""
        line0 = min(max(line - 1, 0), len(self.starts) - 1)
        text = self.line_text(line0)
        col0 = min(max(column - 1, 0), len(text))
        return Pos(line0, _units(text[:col0], self.encoding))

    def range(self, span: Span | None) -> tuple[Pos, Pos]:
        """The LSP range of a core span (the file's start for a span-less diagnostic)."""
        if span is None:
            return Pos(0, 0), Pos(0, 0)
        return self.position(span.line, span.column), self.position(span.end_line, span.end_column)

    def position_of_offset(self, offset: int) -> Pos:
        line, column = self.line_column(offset)
        return self.position(line, column)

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
        """The 1-based line and column of a code-point offset."""
        offset = min(max(offset, 0), len(self.text))
        line0 = bisect.bisect_right(self.starts, offset) - 1
        return line0 + 1, offset - self.starts[line0] + 1

    def span(self, start: int, end: int) -> Span:
        """A core span of the offsets [start, end)."""
        l1, c1 = self.line_column(start)
        l2, c2 = self.line_column(end)
        return Span(l1, c1, l2, c2, start, end)
