"""The one formatter of .mis text, used by `mis fmt` and by the language server's formatting.

It re-emits the file's own tokens with canonical whitespace, so a formatted file parses to
exactly the same tree (checked after formatting: if the trees differed, the text would be
left unchanged). The style:

- Indentation: 2 spaces per block level; a line continuing an open `[` or `(` is indented
  one more level per open bracket. Line breaks inside brackets are kept as written (a
  matrix may keep one row per line); a trailing comma before a `]` on the same line goes.
- One statement per line. A block written on one line stays on one line, with its
  statements separated by `; `: `propagator nbody { bodies [Earth, Moon]; rtol 1e-11 }`,
  unless the line would be longer than `LINE_LIMIT`; then it is expanded. A block written
  over several lines gets one statement per line and its `}` on a line of its own.
- Spacing: one space between words and values, around binary operators and around `->`
  (`T0 + 14 h`, `0.02 kg/s -> 0.01 kg/s over 900 s`), none after a unary minus (`-5 m`),
  a space between a number and its unit (`10 min`, `[1, 0, 0] km/s`), none inside brackets
  and calls (`diag(1 km, 1 m/s)`, `[Earth, Moon]`), `, ` between list items.
- Blank lines between items and statements are kept, runs of them collapsed to one; none at
  the start or end of a block or of the file. The file ends with one newline, in the file's
  own newline style (LF, or CRLF if it used CRLF).
- Comments keep their text exactly (only trailing whitespace goes, as on every line). A
  comment on its own line is indented to its block; a comment after code on the same line
  stays there, two spaces after the code.

A file that does not parse is returned unchanged, with its syntax diagnostics.

`lex` is the formatter's lossless scanner (the concatenated token texts are the input); it
never fails, and the language server uses it to find the cursor's context in broken text.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields, is_dataclass
from typing import Any

from mis.grammar import syntax
from mis.grammar.diagnostics import Diagnostic

LINE_LIMIT = 100
INDENT = "  "

# ---- the scanner --------------------------------------------------------------------------------

# Token kinds: nl, ws, cont (a backslash line continuation), semi, comment, string, datetime,
# number, word (names, keywords and units such as km/s^2 or %), op, dot, punct, error.
_PATTERNS = [
    ("nl", r"\r?\n"),
    ("ws", r"[ \t\f]+"),
    ("cont", r"\\\r?\n"),
    ("semi", r";"),
    ("comment", r"#[^\n]*"),
    ("string", r'"(?:[^"\\\n]|\\.)*"?'),  # an unterminated string runs to the end of the line
    ("datetime", r"\d{4}-\d{2}-\d{2}(?:T\d{2}:\d{2}(?::\d{2}(?:\.\d+)?)?)?"),
    ("number", r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"),
    ("word", r"(?:[A-Za-z_][A-Za-z0-9_]*|%)(?:\^-?\d+)?(?:[*/](?:[A-Za-z_][A-Za-z0-9_]*|%)(?:\^-?\d+)?)*"),
    ("op", r"->|<=|>=|==|!=|[<>+\-*/=]"),
    ("dot", r"\."),  # a body constant: Moon.radius
    ("punct", r"[{}\[\](),]"),
    ("error", r"."),
]
_TOKEN_RE = re.compile("|".join(f"(?P<{name}>{pattern})" for name, pattern in _PATTERNS), re.DOTALL)
UNIT_RE = re.compile(
    r"(?:km|m|cm|mm|AU|au|s|ms|min|h|d|day|days|yr|kg|g|N|kN|mN|lbf|deg|rad|mrad|urad|arcsec|arcmin"
    r"|%|ppm|W|Hz)(?:\^-?\d+)?(?:[*/](?:km|m|cm|mm|AU|au|s|ms|min|h|d|day|yr|kg|g|N|kN|mN|deg|rad"
    r"|mrad|arcsec|arcmin)(?:\^-?\d+)?)*"
)


@dataclass(frozen=True, slots=True)
class Tok:
    kind: str
    text: str
    start: int  # offset in code points
    line: int  # 1-based line of the token's first character


def lex(text: str, start: int = 0, end: int | None = None) -> list[Tok]:
    """Every token of `text` (of `text[start:end]`, offsets still in `text`, lines counted from 1
    at `start`), whitespace and comments included, in order."""
    out: list[Tok] = []
    line = 1
    for m in _TOKEN_RE.finditer(text, start, len(text) if end is None else end):
        kind = m.lastgroup or "error"
        out.append(Tok(kind, m.group(), m.start(), line))
        if kind in ("nl", "cont"):
            line += 1
    return out


# ---- the formatter -------------------------------------------------------------------------------


def format_text(text: str) -> str:
    """`text` in the canonical style; unchanged if it does not parse."""
    return formatted(text)[0]


def formatted(text: str) -> tuple[str, list[Diagnostic]]:
    """The formatted text and, when it could not be formatted, the diagnostics saying why."""
    doc = syntax.parse(text)
    if doc.diagnostics:
        return text, list(doc.diagnostics)
    given, text = text, syntax.readable(text)  # a byte-order mark goes; a lone '\r' is a newline
    toks = [t for t in lex(text) if t.kind not in ("ws", "cont")]
    newline = "\r\n" if "\r\n" in text else "\n"
    unary = {n.span.start for n in _nodes(doc.items) if isinstance(n, syntax.Neg)}
    expanded: set[int] = set()
    while True:
        printer = _Printer(toks, unary, expanded)
        lines = printer.run()
        too_long = {
            printer.inline_on_line[i]
            for i, line in enumerate(lines)
            if len(line) > LINE_LIMIT and i in printer.inline_on_line
        }
        if not too_long:
            break
        expanded |= too_long
    out = newline.join(lines) + newline if lines else ""
    check = syntax.parse(out)
    if (
        check.diagnostics
        or _shape(check.items) != _shape(doc.items)
        or [c.text.rstrip() for c in check.comments] != [c.text.rstrip() for c in doc.comments]
    ):
        return given, [
            Diagnostic(
                "the formatter would change the meaning of this file, so it is left as it is "
                "(this is a bug in mis)",
                code="format",
            )
        ]
    return out, []


class _Printer:
    """One pass over the significant tokens, building the output lines."""

    def __init__(self, toks: list[Tok], unary: set[int], expanded: set[int]):
        self.toks = toks
        self.unary = unary
        self.inline_blocks = self._one_line_blocks(toks) - expanded
        self.lines: list[str] = []
        self.cur: list[str] = []  # pieces of the line being built
        self.indent = 0
        self.depth = 0  # open expanded blocks
        self.brackets = 0  # open '[' and '('
        self.inline: list[int] = []  # open one-line blocks (their '{' token index)
        self.prev: str | None = None  # role of the previous piece on this line
        self.nl_run = 0  # newlines since the last token: 2 or more make a blank line
        self.break_pending = False  # the line ends before the next token (a comment may trail)
        self.semi_pending = False  # a ';' separates statements of a one-line block
        self.inline_on_line: dict[int, int] = {}  # output line -> its outermost one-line block

    @staticmethod
    def _one_line_blocks(toks: list[Tok]) -> set[int]:
        stack, out = [], set()
        for i, t in enumerate(toks):
            if t.text == "{" and t.kind == "punct":
                stack.append(i)
            elif t.text == "}" and t.kind == "punct" and stack:
                j = stack.pop()
                if toks[j].line == t.line:
                    out.add(j)
        return out

    def run(self) -> list[str]:
        for i, t in enumerate(self.toks):
            if t.kind == "nl":
                self._newline()
            elif t.kind == "semi":
                self._semicolon()
            elif t.kind == "comment":
                self._comment(t.text.rstrip("\r"))
            elif t.kind == "punct" and t.text == "{":
                self._open_block(i)
            elif t.kind == "punct" and t.text == "}":
                self._close_block()
            else:
                self._token(t)
        self._flush()
        while self.lines and not self.lines[-1]:
            self.lines.pop()
        return self.lines

    # -- lines
    def _flush(self) -> None:
        if self.cur:
            self.lines.append((INDENT * self.indent + "".join(self.cur)).rstrip())
        self.cur = []
        self.prev = None
        self.break_pending = False

    def _start_piece(self, closer: bool = False) -> None:
        """Before a token: end the pending line, put a blank line if the source had one."""
        if self.break_pending:
            self._flush()
        if not self.cur:
            if self.nl_run >= 2 and not closer and self._blank_allowed():
                self.lines.append("")
            self.indent = self.depth + self.brackets
        self.nl_run = 0

    def _blank_allowed(self) -> bool:
        if not self.lines or not self.lines[-1]:
            return False
        return not self.lines[-1].endswith(("{", "[", "("))

    def _put(self, piece: str, role: str) -> None:
        if self.cur:
            self.cur.append(self._space(self.prev, role) + piece)
        else:
            self.cur.append(piece)
        self.prev = role

    @staticmethod
    def _space(prev: str | None, role: str) -> str:
        if prev is None or role in (",", ")", "]", ";", "dot") or prev in ("(", "[", "unary", "dot"):
            return ""
        if role == "(" and prev in ("value", ")", "]"):  # a call, `diag(`; a group after an operator keeps its space
            return ""
        return " "

    # -- token kinds
    def _newline(self) -> None:
        if self.inline:
            return
        if self.cur:
            self._flush()
        self.nl_run += 1

    def _semicolon(self) -> None:
        if self.brackets:
            return
        if self.inline:
            self.semi_pending = True
        elif self.cur:
            self.break_pending = True

    def _comment(self, text: str) -> None:
        if self.cur:
            self.cur.append("  " + text)
            self.prev = "comment"
            return
        self._start_piece()
        self.cur.append(text)
        self.prev = "comment"
        self.break_pending = True

    def _open_block(self, i: int) -> None:
        self._separate()
        self._start_piece()
        if i in self.inline_blocks:
            if not self.inline:
                self.inline_on_line[len(self.lines)] = i
            self.inline.append(i)
            self._put("{", "{")
        else:
            self._put("{", "{")
            self.depth += 1
            self.break_pending = True

    def _close_block(self) -> None:
        self.semi_pending = False
        if self.inline:
            self.inline.pop()
            if self.prev == "{":
                self.cur.append("}")
            else:
                self.cur.append(" }")
            self.prev = "}"
            return
        if self.cur:
            self._flush()
        self.depth = max(0, self.depth - 1)
        self.brackets = 0
        self._start_piece(closer=True)
        self.cur.append("}")
        self.prev = "}"
        self.break_pending = True

    def _separate(self) -> None:
        if self.semi_pending:
            self.semi_pending = False
            if self.cur and self.prev != "{":
                self.cur.append(";")
                self.prev = ";"

    def _token(self, t: Tok) -> None:
        self._separate()
        text = t.text
        if t.kind == "punct" and text in ("]", ")"):
            self.brackets = max(0, self.brackets - 1)
            self._start_piece(closer=True)
            if self.cur and self.cur[-1] == "," and text == "]":
                self.cur.pop()  # a trailing comma on the same line
            self._put(text, text)
            return
        self._start_piece()
        if t.kind == "punct":
            self._put(text, text)
            if text in ("[", "("):
                self.brackets += 1
        elif t.kind == "op" and text == "-" and t.start in self.unary:
            self._put(text, "unary")
        elif t.kind == "dot":
            self._put(text, "dot")
        else:
            self._put(text, "op" if t.kind == "op" else "value")


# ---- the meaning check ---------------------------------------------------------------------------


def _shape(node: Any) -> Any:
    """A syntax tree without its positions, to compare the trees of two texts."""
    if is_dataclass(node) and not isinstance(node, type):
        return (type(node).__name__,) + tuple(
            _shape(getattr(node, f.name)) for f in fields(node) if not f.name.endswith("span")
        )
    if isinstance(node, (list, tuple)):
        return tuple(_shape(x) for x in node)
    return node


def _nodes(node: Any):
    """Every dataclass node of a syntax tree, depth first."""
    if is_dataclass(node) and not isinstance(node, type):
        yield node
        for f in fields(node):
            yield from _nodes(getattr(node, f.name))
    elif isinstance(node, (list, tuple)):
        for x in node:
            yield from _nodes(x)
