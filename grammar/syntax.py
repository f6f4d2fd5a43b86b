"""Text to syntax tree: the lark LALR parser of grammar/mis.lark, with error recovery.

`parse(text)` never raises on bad input: it returns a `Document` with every item it could
read and a diagnostic for each syntax error (panic-mode recovery at statement boundaries,
missing closing braces inserted at the end). Every node keeps its `Span`.

The tree is deliberately generic below the item level (`key args... {block}` statements);
meaning is given by the scenario model (interpreter/frontend/model).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path
from typing import Any, Union

from lark import Lark, Token, Transformer, Tree, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken
from lark.lark import PostLex
from lark.parsers.lalr_analysis import Shift

from mis.grammar import grammar_text
from mis.grammar.diagnostics import Diagnostic, Span, did_you_mean

# ---- syntax tree ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Number:
    value: float
    text: str
    span: Span


@dataclass(frozen=True, slots=True)
class Quantity:
    magnitude: Value  # a Number, or a ListValue for vectors and matrices
    unit: str
    span: Span
    unit_span: Span


@dataclass(frozen=True, slots=True)
class String:
    value: str
    span: Span


@dataclass(frozen=True, slots=True)
class Name:
    name: str
    span: Span


@dataclass(frozen=True, slots=True)
class Epoch:
    text: str  # ISO-8601 calendar date/time
    scale: str | None  # UTC, TAI, TT, TDB or None (UTC)
    span: Span


@dataclass(frozen=True, slots=True)
class Call:
    name: str
    args: tuple[Value, ...]
    span: Span
    name_span: Span


@dataclass(frozen=True, slots=True)
class Attr:
    """A dotted name: a body constant `Moon.radius`, `Earth.gm`, or a path into the scenario
    `tli.dv.x` (a targeting control), whose parts after the second are `more`."""

    obj: str
    attr: str
    span: Span
    more: tuple[str, ...] = ()

    @property
    def parts(self) -> tuple[str, ...]:
        return (self.obj, self.attr, *self.more)


@dataclass(frozen=True, slots=True)
class ListValue:
    items: tuple[Value, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class BinOp:
    op: str  # '+', '-', '*' or '/'
    left: Value
    right: Value
    span: Span


@dataclass(frozen=True, slots=True)
class Neg:
    operand: Value
    span: Span


@dataclass(frozen=True, slots=True)
class Compare:
    op: str
    left: Value
    right: Value
    span: Span


@dataclass(frozen=True, slots=True)
class When:
    """A stopping condition as a time: `when altitude(Moon) < 120 km` (the condition's crossing)."""

    condition: Compare
    span: Span
    keyword_span: Span


@dataclass(frozen=True, slots=True)
class Ramp:
    start: Value
    end: Value
    span: Span


Value = Union[Number, Quantity, String, Name, Attr, Epoch, Call, ListValue, BinOp, Neg, Compare, When, Ramp]


@dataclass(frozen=True, slots=True)
class KeywordArg:
    keyword: str
    value: Value
    span: Span
    keyword_span: Span


Arg = Union[Value, KeywordArg]


@dataclass(frozen=True, slots=True)
class Block:
    statements: tuple[Statement, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Statement:
    key: str
    key_span: Span
    args: tuple[Arg, ...]
    block: Block | None
    span: Span


@dataclass(frozen=True, slots=True)
class Timing:
    """`at EXPR` or `after EXPR` of an event; for schedules, `from A to B every C` or `at [..]`."""

    keyword: str  # 'at' | 'after' | 'cadence'
    expr: Value | None
    span: Span
    start: Value | None = None
    stop: Value | None = None
    step: Value | None = None


@dataclass(frozen=True, slots=True)
class Item:
    category: str  # 'declaration' | 'schedule' | 'event' | 'let'
    keyword: str  # mission, spacecraft, ..., measure, initial, midcourse, ..., let
    keyword_span: Span
    name: str | None
    name_span: Span | None
    timing: Timing | None
    block: Block | None
    span: Span
    value: Value | None = None  # a `let`'s expression


@dataclass(frozen=True, slots=True)
class Comment:
    text: str
    span: Span


@dataclass
class Document:
    items: list[Item]
    comments: list[Comment]
    diagnostics: list[Diagnostic]
    text: str


# ---- positions --------------------------------------------------------------------------------


def token_span(tok: Token) -> Span:
    return Span(tok.line, tok.column, tok.end_line, tok.end_column, tok.start_pos, tok.end_pos)


def _meta_span(meta) -> Span:
    if getattr(meta, "empty", True):
        return Span(1, 1, 1, 1, 0, 0)
    return Span(meta.line, meta.column, meta.end_line, meta.end_column, meta.start_pos, meta.end_pos)


# ---- tree building ----------------------------------------------------------------------------


@v_args(meta=True)
class _Build(Transformer):
    """lark Tree -> the dataclasses above; one method per grammar rule."""

    def start(self, meta, children):
        return [c for c in children if isinstance(c, Item)]

    # values
    def number(self, meta, ch):
        tok = ch[0]
        return Number(float(tok), str(tok), token_span(tok))

    def quantity(self, meta, ch):
        mag, unit = ch
        if isinstance(mag, Token):
            mag = Number(float(mag), str(mag), token_span(mag))
        return Quantity(mag, str(unit), _meta_span(meta), token_span(unit))

    def string(self, meta, ch):
        tok = ch[0]
        raw = str(tok)[1:-1]
        return String(bytes(raw, "utf-8").decode("unicode_escape") if "\\" in raw else raw, token_span(tok))

    def name(self, meta, ch):
        return Name(str(ch[0]), token_span(ch[0]))

    def epoch(self, meta, ch):
        scale = str(ch[1]) if len(ch) > 1 else None
        return Epoch(str(ch[0]), scale, _meta_span(meta))

    def call(self, meta, ch):
        head, *args = ch
        return Call(str(head), tuple(a for a in args if a is not None), _meta_span(meta), token_span(head))

    def list(self, meta, ch):
        return ListValue(tuple(c for c in ch if c is not None), _meta_span(meta))

    def add(self, meta, ch):
        return BinOp("+", ch[0], ch[1], _meta_span(meta))

    def sub(self, meta, ch):
        return BinOp("-", ch[0], ch[1], _meta_span(meta))

    def mul(self, meta, ch):
        return BinOp("*", ch[0], ch[1], _meta_span(meta))

    def div(self, meta, ch):
        return BinOp("/", ch[0], ch[1], _meta_span(meta))

    def attr(self, meta, ch):
        return Attr(str(ch[0]), str(ch[1]), _meta_span(meta), tuple(str(c) for c in ch[2:]))

    def let(self, meta, ch):
        kw, name, value = ch
        return Item("let", "let", token_span(kw), str(name), token_span(name), None, None, _meta_span(meta), value)

    def neg(self, meta, ch):
        return Neg(ch[0], _meta_span(meta))

    def compare(self, meta, ch):
        return Compare(str(ch[1]), ch[0], ch[2], _meta_span(meta))

    def when(self, meta, ch):
        kw, left, op, right = ch
        span = _meta_span(meta)
        start = Span(left.span.line, left.span.column, span.end_line, span.end_column, left.span.start, span.end)
        return When(Compare(str(op), left, right, start), span, token_span(kw))

    def ramp(self, meta, ch):
        return Ramp(ch[0], ch[1], _meta_span(meta))

    def keyword(self, meta, ch):
        return ch[0]

    def keyword_arg(self, meta, ch):
        kw, value = ch
        return KeywordArg(str(kw), value, _meta_span(meta), token_span(kw))

    # structure
    def block(self, meta, ch):
        return Block(tuple(c for c in ch if isinstance(c, Statement)), _meta_span(meta))

    def statement(self, meta, ch):
        key, *rest = ch
        block = rest.pop() if rest and isinstance(rest[-1], Block) else None
        return Statement(str(key), token_span(key), tuple(rest), block, _meta_span(meta))

    def decl_name(self, meta, ch):
        tok = ch[0]
        text = str(tok)
        return (text[1:-1] if tok.type == "STRING" else text), token_span(tok)

    def declaration(self, meta, ch):
        kind, *rest = ch
        block = rest.pop() if rest and isinstance(rest[-1], Block) else None
        name, name_span = rest[0] if rest else (None, None)
        return Item("declaration", str(kind), token_span(kind), name, name_span, None, block, _meta_span(meta))

    def window_cadence(self, meta, ch):
        _, start, _, stop, _, step = ch
        return Timing("cadence", None, _meta_span(meta), start=start, stop=stop, step=step)

    def window_times(self, meta, ch):
        return Timing("at", ch[1], _meta_span(meta))

    def schedule(self, meta, ch):
        kw, name, *window, block = ch  # no window: a schedule read from a file (`file "x.tdm"`)
        return Item("schedule", "measure", token_span(kw), str(name), token_span(name), window[0] if window else None, block,
                    _meta_span(meta))

    def at(self, meta, ch):
        return Timing("at", ch[1], _meta_span(meta))

    def after(self, meta, ch):
        return Timing("after", ch[1], _meta_span(meta))

    def event(self, meta, ch):
        kind, *rest = ch
        name = None
        name_span = None
        if rest and isinstance(rest[0], Token) and rest[0].type == "NAME":
            tok = rest.pop(0)
            name, name_span = str(tok), token_span(tok)
        timing = rest.pop(0) if rest and isinstance(rest[0], Timing) else None
        block = rest.pop(0) if rest and isinstance(rest[0], Block) else None
        return Item("event", str(kind), token_span(kind), name, name_span, timing, block, _meta_span(meta))


# ---- the parser -------------------------------------------------------------------------------

_TERMINAL_WORDS = {
    "_NL": "end of line",
    "$END": "end of file",
    "LBRACE": "'{'",
    "RBRACE": "'}'",
    "LSQB": "'['",
    "RSQB": "']'",
    "LPAR": "'('",
    "RPAR": "')'",
    "COMMA": "','",
    "NAME": "a name",
    "NUMBER": "a number",
    "STRING": "a string",
    "UNIT": "a unit",
    "DATETIME": "a date",
    "TIMESCALE": "a time scale",
    "DECL_KIND": "a declaration",
    "EVENT_KIND": "an event",
    "MEASURE": "'measure'",
    "PLUS": "'+'",
    "MINUS": "'-'",
    "STAR": "'*'",
    "SLASH": "'/'",
    "EQUAL": "'='",
    "DOT": "'.'",
    "CMP": "a comparison",
    "WHEN": "'when'",
}


class _KeepNewlines(PostLex):
    """Makes every contextual lexer state accept newlines; the driver drops those in brackets."""

    always_accept = ("_NL",)

    def process(self, stream):
        return stream


def cache_dir() -> Path:
    """The user's cache folder of mis: $MIS_CACHE_DIR, else $XDG_CACHE_HOME/mis, else ~/.cache/mis.
    Outside the installed package, so a cache made once survives a non-editable install."""
    if os.environ.get("MIS_CACHE_DIR"):
        return Path(os.environ["MIS_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mis"


def _parser_cache(text: str) -> str | bool:
    """Where lark keeps the analysed LALR tables of this grammar text, this lark and this Python
    (lark's own cache: it checks the grammar's hash on load and rebuilds on a mismatch or a
    damaged file), or False when the cache folder cannot be made (then the tables are built)."""
    import hashlib
    import sys

    import lark

    key = hashlib.sha256(f"{text}|{lark.__version__}|{sys.version_info[:2]}".encode()).hexdigest()[:20]
    folder = cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return str(folder / f"grammar-{key}.lark")


@lru_cache(maxsize=1)
def parser() -> Lark:
    """The LALR parser of grammar/mis.lark; its tables are analysed once per grammar and cached
    (`_parser_cache`): loading them takes a few ms where building them takes about 70."""
    text = grammar_text()
    return Lark(
        text,
        parser="lalr",
        propagate_positions=True,
        postlex=_KeepNewlines(),
        maybe_placeholders=False,
        cache=_parser_cache(text),
    )


def keywords(kind: str) -> list[str]:
    """The words of a keyword terminal of the grammar (DECL_KIND, EVENT_KIND, TIMESCALE)."""
    import re

    for term in parser().terminals:
        if term.name == kind:
            return sorted(re.findall(r"[A-Za-z_]+", term.pattern.value.replace("\\b", "")))
    raise KeyError(kind)


def _describe(types) -> str:
    words = sorted({_TERMINAL_WORDS.get(t, f"'{t.lower()}'" if t.isalpha() else t) for t in types})
    words = [w for w in words if not w.startswith("'__")]
    if len(words) > 8:
        words = words[:8] + ["..."]
    return ", ".join(words)


def _describe_token(tok: Token) -> str:
    if tok.type == "$END":
        return "end of file"
    if tok.type == "_NL":
        return "end of line" if "\n" in tok else "';'"
    return f"'{tok}'"


class _Driver:
    """Feeds tokens to the LALR parser state, dropping newlines inside brackets and
    recovering from errors in panic mode (skip to the next statement boundary)."""

    MAX_ERRORS = 50

    def __init__(self, text: str, end_name: str = "end of file"):
        self.text = text
        self.end_name = end_name  # what follows the text: the end of the file, or the next item
        self.ip = parser().parse_interactive(text)
        self.state = self.ip.parser_state
        self.depth = 0
        self.diagnostics: list[Diagnostic] = []
        self.comments: list[Comment] = []
        self.last: Token | None = None
        self.opened: list[Token] = []  # open '{' tokens, to point at unclosed blocks

    def _accepts(self, type_: str) -> bool:
        """Whether the parser would shift a token of this type (after its reductions): tried
        on a copy, since an LALR state may reduce on a lookahead that fails later."""
        conf = self.state.parse_conf
        stack = list(self.state.state_stack)  # run the automaton on states only, no values
        while True:
            action = conf.states[stack[-1]].get(type_)
            if action is None:
                return False
            kind, arg = action
            if kind is Shift:
                return True
            if arg.expansion:
                del stack[-len(arg.expansion):]
            stack.append(conf.states[stack[-1]][arg.origin.name][1])
            if type_ == "$END" and stack[-1] == conf.end_state:
                return True

    def _expected(self) -> set[str]:
        return {t for t in self.state.parse_conf.states[self.state.position] if t.isupper() or t == "$END"}

    def _error(self, tok: Token, expected: set[str] | None = None) -> None:
        if len(self.diagnostics) >= self.MAX_ERRORS:
            return
        expected = expected if expected is not None else self._expected()
        span = token_span(tok) if tok.type != "$END" else self._end_span()
        message = f"unexpected {self.end_name if tok.type == '$END' else _describe_token(tok)}"
        hints: tuple[str, ...] = ()
        if tok.type == "NAME" and expected & {"DECL_KIND", "EVENT_KIND", "MEASURE"}:
            choices = keywords("DECL_KIND") + keywords("EVENT_KIND") + ["measure"]
            guess = did_you_mean(str(tok), choices)
            message = f"unknown item '{tok}'" + (f"; did you mean '{guess}'?" if guess else "")
            hints = ("an item is a declaration (" + ", ".join(keywords("DECL_KIND")) + "), a 'measure' schedule, or an event ("
                     + ", ".join(keywords("EVENT_KIND")) + ")",)
        elif "_NL" in expected and len(expected) > 4:
            message += "; expected end of line"  # listing every value form that could follow helps no one
        elif expected:
            message += f"; expected {_describe(expected)}"
        self.diagnostics.append(Diagnostic(message, span, code="syntax", hints=hints))

    def _end_span(self) -> Span:
        n = len(self.text)
        lines = self.text.split("\n")
        return Span(len(lines), len(lines[-1]) + 1, len(lines), len(lines[-1]) + 1, n, n)

    def _feed(self, tok: Token) -> None:
        self.state.feed_token(tok, tok.type == "$END")

    def _tokens(self):
        """Tokens from the contextual lexer; lexer errors become diagnostics and lexing goes on."""
        lexer_thread = self.ip.lexer_thread
        while True:
            try:
                for tok in lexer_thread.lex(self.state):
                    yield tok
                return
            except UnexpectedToken as e:  # a terminal valid somewhere, but not here
                yield _Bad(e.token)
            except UnexpectedCharacters as e:
                line_ctr = lexer_thread.state.line_ctr
                ch = self.text[line_ctr.char_pos : line_ctr.char_pos + 1]
                span = Span(e.line, e.column, e.line, e.column + 1, e.pos_in_stream, e.pos_in_stream + 1)
                if len(self.diagnostics) < self.MAX_ERRORS:
                    self.diagnostics.append(Diagnostic(f"unexpected character {ch!r}", span, code="syntax"))
                line_ctr.feed(ch)

    def run(self) -> list[Item]:
        skipping = False
        skipped_braces = 0  # '{' passed over while skipping: their blocks are skipped whole
        for tok in self._tokens():
            if isinstance(tok, _Bad):
                tok = tok.token
                if not skipping:
                    self._error(tok)
                    skipping = True
                if tok.type not in ("LBRACE", "RBRACE", "_NL"):
                    continue
            if tok.type in ("LSQB", "LPAR"):
                self.depth += 1
            elif tok.type in ("RSQB", "RPAR"):
                self.depth = max(0, self.depth - 1)
            elif tok.type in ("LBRACE", "RBRACE"):
                self.depth = 0  # brackets never span a block boundary
            elif tok.type == "_NL" and self.depth > 0 and not skipping:
                continue
            elif tok.type == "_NL" and not skipping and self.last is not None and self.last.type == "_NL":
                continue  # `sep: sep _NL` is left-recursive: a run of newlines would nest one tree level each
            if skipping:
                if tok.type == "LBRACE":
                    skipped_braces += 1
                    continue
                if tok.type == "RBRACE" and skipped_braces > 0:
                    skipped_braces -= 1
                    continue
                if skipped_braces > 0:
                    continue
                if tok.type in ("_NL", "RBRACE"):
                    self.depth = 0
                    if self._resync(tok):
                        skipping = False
                continue
            try:
                self._feed(tok)
            except UnexpectedToken:
                self._error(tok)
                if tok.type in ("_NL", "RBRACE") and self._resync(tok):
                    continue
                skipping = True
                skipped_braces = 1 if tok.type == "LBRACE" else 0
                continue
            if tok.type == "LBRACE":
                self.opened.append(tok)
            elif tok.type == "RBRACE" and self.opened:
                self.opened.pop()
            self.last = tok
        return self._finish()

    def _resync(self, tok: Token) -> bool:
        """Pop parser states until one accepts the boundary token `tok`, then feed it."""
        if tok.type == "RBRACE" and not self.opened:
            return True  # a stray '}' at top level: drop it
        while len(self.state.state_stack) > 1 and not self._accepts(tok.type):
            self.state.state_stack.pop()
            self.state.value_stack.pop()
        if self._accepts(tok.type):
            try:
                self._feed(tok)
            except UnexpectedToken:
                return False
            if tok.type == "RBRACE" and self.opened:
                self.opened.pop()
            return True
        return tok.type == "_NL"

    def _finish(self) -> list[Item]:
        end = Token("$END", "", len(self.text), 1, 1)
        pos = self.last or end
        # close blocks left open, pointing at the '{' that was never closed
        guard = 0
        while not self._accepts("$END") and guard < 1000:
            guard += 1
            if self._accepts("RBRACE"):
                if self.opened:
                    opener = self.opened.pop()
                    self.diagnostics.append(Diagnostic(
                        "this '{' is never closed; expected '}'", token_span(opener), code="syntax"))
                self._feed(Token.new_borrow_pos("RBRACE", "}", pos))
            elif self._accepts("_NL"):
                self._feed(Token.new_borrow_pos("_NL", "\n", pos))
            elif len(self.state.state_stack) > 1:
                if not self.diagnostics:
                    self._error(end)
                self.state.state_stack.pop()
                self.state.value_stack.pop()
            else:
                break
        try:
            tree = self.state.feed_token(end, True)
        except UnexpectedInput:
            return []
        if not isinstance(tree, Tree):
            return []
        too_deep = _too_deep(tree)
        if too_deep is not None:
            self.diagnostics.append(Diagnostic(
                f"nesting deeper than {MAX_NESTING} levels (blocks, brackets, calls, signs and + or - in a row)",
                too_deep, code="syntax", hints=("name an inner part with a declaration, or split the expression",)))
            return []
        return _Build().transform(tree)


# How deep blocks, lists, calls and operators may nest. Every later stage (the tree builder, the
# lowering, the formatter, the language server) walks the tree recursively, so the parser refuses
# deeper input rather than let it overflow the stack; real scenarios nest fewer than ten levels.
MAX_NESTING = 64
_NESTING_RULES = frozenset({"block", "list", "call", "add", "sub", "mul", "div", "neg", "compare", "when", "ramp"})


def _too_deep(tree: Tree) -> Span | None:
    """The span of the first node nested more than MAX_NESTING levels deep, found without
    recursion (the LALR parser builds trees of any depth; only the walks after it recurse)."""
    stack: list[tuple[Tree, int]] = [(tree, 0)]
    while stack:
        node, level = stack.pop()
        if node.data in _NESTING_RULES:
            level += 1
            if level > MAX_NESTING:
                return _meta_span(node.meta)
        stack.extend((c, level) for c in node.children if isinstance(c, Tree))
    return None


@dataclass(frozen=True, slots=True)
class _Bad:
    token: Token


def _collect_comments(text: str) -> list[Comment]:
    """Comments, found by a scan that respects strings (the lexer ignores them)."""
    out: list[Comment] = []
    line, col, i, n = 1, 1, 0, len(text)
    in_string = False
    while i < n:
        c = text[i]
        if in_string:
            if c == "\\":
                i += 2
                col += 2
                continue
            if c == '"' or c == "\n":
                in_string = False
        elif c == '"':
            in_string = True
        elif c == "#":
            j = text.find("\n", i)
            j = n if j < 0 else j
            body = text[i:j].rstrip("\r")
            out.append(Comment(body, Span(line, col, line, col + len(body), i, i + len(body))))
            col += j - i
            i = j
            continue
        if c == "\n":
            line += 1
            col = 1
        else:
            col += 1
        i += 1
    return out


def readable(text: str) -> str:
    """The text as the parser reads it: a leading byte-order mark as a space and a lone '\r' (an
    old Mac line ending, which LSP also counts as a line break) as '\n'. Each replacement keeps
    the length, so offsets and columns are those of the text as given."""
    if text.startswith("\ufeff"):
        text = " " + text[1:]
    return _LONE_CR.sub("\n", text) if "\r" in text else text


_LONE_CR = re.compile(r"\r(?!\n)")


def parse(text: str) -> Document:
    """Parse a .mis text. Never raises for bad input; errors are in `Document.diagnostics`."""
    return parse_chunks(text)[0]


# A parsed chunk: where it was (line, offset) and its Document there; keyed by its text and what
# follows it (an error at a chunk's end names the next item).
ChunkCache = dict[tuple[str, str], tuple[int, int, Document]]

_SCAN = re.compile(r'"(?:[^"\\\n]|\\.)*"?|#[^\n]*|\\\r?\n|[{}\[\]()]|\n')
_WORD_START = re.compile(r"[ \t\f]*[A-Za-z_]")
_WORD = re.compile(r"[ \t\f]*([A-Za-z_][A-Za-z0-9_]*)")


def boundaries(text: str) -> list[tuple[int, int]]:
    """(offset, line) of the start of each top-level chunk: the starts of the lines, outside any
    brace or bracket, that begin with a word (so each chunk is a run of whole items); the first
    is (0, 1)."""
    out = [(0, 1)]
    depth, line = 0, 1
    for m in _SCAN.finditer(text):
        tok = m.group()
        if tok == "\n":
            line += 1
            if depth == 0 and _WORD_START.match(text, m.end()):
                out.append((m.end(), line))
        elif tok in ("{", "[", "("):
            depth += 1
        elif tok in ("}", "]", ")"):
            depth = max(0, depth - 1)
        elif tok.startswith("\\"):
            line += 1
    return out


def parse_chunks(text: str, cache: ChunkCache | None = None) -> tuple[Document, ChunkCache]:
    """Parse `text` chunk by chunk (`boundaries`): the grammar is context-free at item boundaries,
    so a valid file parses to the same items as a whole, and an error is recovered from within
    its chunk (the items around it are kept, whatever state the error left the parser in).
    Chunks found in `cache` (an earlier version's, from the language server) are reused, moved
    to where they now are. Returns the Document and the cache of this version."""
    if "\x00" in text:
        span = Span(1, 1, 1, 1, 0, 0)
        return Document([], [], [Diagnostic("this is a binary file, not a .mis scenario", span, code="binary")],
                        text), {}
    given, text = text, readable(text)
    old = cache or {}
    new: ChunkCache = {}
    starts = boundaries(text)
    ends = [s for s, _ in starts[1:]] + [len(text)]
    items: list[Item] = []
    comments: list[Comment] = []
    diagnostics: list[Diagnostic] = []
    for (start, line), end in zip(starts, ends, strict=True):
        chunk = text[start:end]
        following = _WORD.match(text, end) if end < len(text) else None
        key = (chunk, f"'{following.group(1)}'" if following else "end of file")
        found = new.get(key) or old.get(key)
        if found is None:
            driver = _Driver(chunk, key[1])
            found = (1, 0, Document(driver.run(), _collect_comments(chunk), driver.diagnostics, chunk))
        was_line, was_offset, doc = found
        moved = (line - was_line, start - was_offset)
        here = Document(_shift(doc.items, *moved), _shift(doc.comments, *moved), _shift(doc.diagnostics, *moved),
                        chunk)
        new[key] = (line, start, here)
        items.extend(here.items)
        comments.extend(here.comments)
        diagnostics.extend(here.diagnostics)
    return Document(items, comments, diagnostics[:_Driver.MAX_ERRORS], given), new


# how `_shift` moves each field of a syntax-tree class: 0 kept as it is (text, numbers), 1 a Span,
# 2 a Span or None, 3 anything else (moved node by node)
_FIELDS: dict[type, tuple[tuple[str, int], ...]] = {}
_KEPT = {"str", "float", "int", "bool", "str | None", "float | None", "int | None", "bool | None"}


def _modes(cls: type) -> tuple[tuple[str, int], ...]:
    def mode(annotation: Any) -> int:
        text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", "")
        return 0 if text in _KEPT else 1 if text == "Span" else 2 if text == "Span | None" else 3

    return tuple((f.name, mode(f.type)) for f in fields(cls))


def shifted_span(s: Span, lines: int, offset: int) -> Span:
    """A span moved down `lines` lines and on `offset` code points (its columns kept)."""
    return Span(s.line + lines, s.column, s.end_line + lines, s.end_column, s.start + offset, s.end + offset)


def _shift(node: Any, lines: int, offset: int) -> Any:
    """A syntax tree (or diagnostics) with every span moved down `lines` lines and on `offset`
    code points (a chunk starts at a line start, so columns do not change)."""
    if not lines and not offset:
        return node
    if isinstance(node, Span):
        return shifted_span(node, lines, offset)
    if isinstance(node, (list, tuple)):
        return type(node)([_shift(x, lines, offset) for x in node])
    cls = type(node)
    modes = _FIELDS.get(cls)
    if modes is None:
        if not hasattr(cls, "__dataclass_fields__"):
            return node
        modes = _FIELDS[cls] = _modes(cls)
    values = []
    for name, mode in modes:
        v = getattr(node, name)
        if mode == 1 or (mode == 2 and v is not None):
            v = shifted_span(v, lines, offset)
        elif mode == 3:
            v = _shift(v, lines, offset)
        values.append(v)
    return cls(*values)
