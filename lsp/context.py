"""The cursor's context in text that is being written (and so, often, does not parse).

The text before the cursor is scanned with the formatter's lossless scanner: braces give the
enclosing item and statements (each `{` is opened by a header: `midcourse mc1 at T0 { ...`,
`execution { ...`), statement boundaries give the tokens of the statement being written, and
the model (model_info) gives, for each enclosing block, the class it is read as. Which
keywords may come next is asked of the LALR parser itself (its interactive state).
"""

from __future__ import annotations

import re
from bisect import bisect_right
from dataclasses import dataclass, field
from functools import lru_cache

from lark.exceptions import LarkError

from mis.grammar import syntax
from mis.grammar.format import UNIT_RE, Tok, lex
from mis.grammar.syntax import boundaries
from mis.interpreter.frontend.model.base import MisModel
from mis.lsp.model_info import Expected, KeyInfo, discriminator, item_class, key_info, member

KEYWORDS = ("at", "after", "from", "to", "until", "every", "over")
TIMESCALES = ("UTC", "TAI", "TT", "TDB")
COVARIANCE_KEYS = ("sigma_r", "sigma_v", "correlation")


@dataclass
class Frame:
    """An open block and the tokens of the header that opened it."""

    tokens: list[Tok]
    cls: type[MisModel] | None = None
    covariance: bool = False  # a covariance block (sigma_r, sigma_v, correlation)


@dataclass
class Arg:
    keyword: str | None
    tokens: list[Tok] = field(default_factory=list)


@dataclass
class Context:
    offset: int
    prefix: str  # the part of a word before the cursor
    replace: tuple[int, int]  # offsets of the word being completed
    frames: list[Frame]
    tokens: list[Tok]  # significant tokens of the current statement (or item header), before `prefix`
    start: int  # offset of the statement's first token (the cursor when there is none)
    spaced: bool  # whitespace between the last token and the word being completed
    inert: bool = False  # in a comment or a string: nothing to complete

    @property
    def depth(self) -> int:
        return len(self.frames)

    @property
    def cls(self) -> type[MisModel] | None:
        return self.frames[-1].cls if self.frames else None

    @property
    def in_covariance(self) -> bool:
        return bool(self.frames) and self.frames[-1].covariance


def _ends_operand(t: Tok) -> bool:
    return t.kind in ("number", "datetime", "string", "word") or t.text in ("]", ")")


_PREFIX = re.compile(r"[A-Za-z_%][A-Za-z0-9_%]*(?:[*/^]-?[A-Za-z0-9_%]*)*$")


@lru_cache(maxsize=4)
def _chunk_starts(text: str) -> list[int]:
    return [start for start, _ in boundaries(text)]


def _item_start(text: str, offset: int) -> int:
    """The start of the top-level chunk (syntax.boundaries: a line outside any brace or bracket
    that begins with a word) the offset is in: the lexer's state there is the file start's, so
    the context is read from there, not from the file start (completion on a long file)."""
    starts = _chunk_starts(text)
    return starts[bisect_right(starts, offset) - 1]


def context(text: str, offset: int) -> Context:
    offset = min(max(offset, 0), len(text))
    m = _PREFIX.search(text, max(0, offset - 200), offset)
    prefix = m.group() if m is not None and m.end() == offset else ""
    head = offset - len(prefix)
    toks = lex(text, _item_start(text, head), head)
    last = toks[-1] if toks else None
    # the cursor is in a comment, or in a string still open
    inert = last is not None and (
        last.kind == "comment"
        or last.kind == "string"
        and not (len(last.text) > 1 and last.text.endswith('"'))
    )
    spaced = last is not None and last.kind in ("ws", "nl", "cont")
    frames: list[Frame] = []
    current: list[Tok] = []
    depth = 0  # brackets in the current statement
    for t in toks:
        if t.kind in ("ws", "cont", "comment"):
            continue
        if t.kind in ("nl", "semi"):
            if depth == 0:
                current = []
            continue
        if t.kind == "punct" and t.text == "{":
            frames.append(Frame(current))
            current, depth = [], 0
            continue
        if t.kind == "punct" and t.text == "}":
            if frames:
                frames.pop()
            current, depth = [], 0
            continue
        if t.text in ("[", "("):
            depth += 1
        elif t.text in ("]", ")"):
            depth = max(0, depth - 1)
        current.append(t)
    _resolve(frames)
    start = current[0].start if current else head
    return Context(offset, prefix, (head, offset), frames, current, start, spaced, inert)


def _resolve(frames: list[Frame]) -> None:
    """Give each open block the model class it is read as."""
    cls: type[MisModel] | None = None
    for i, frame in enumerate(frames):
        words = frame.tokens
        if i == 0:
            cls = item_class(words[0].text) if words and words[0].kind == "word" else None
        elif cls is None or not words or words[0].kind != "word":
            cls = None
        else:
            ki = key_info(cls, words[0].text)
            cls = statement_class(ki, words[1:]) if ki is not None else None
            if ki is not None and ki.expected.kind == "covariance":
                frame.covariance = True
        frame.cls = cls


def model_expected(ki: KeyInfo) -> Expected | None:
    """The union (or single model) a statement's value is read as, if it is a model."""
    exp = ki.expected
    if exp.kind == "model":
        return exp
    if exp.kind == "list" and exp.item is not None and exp.item.models:
        return exp.item
    return None


def statement_class(ki: KeyInfo, args: list[Tok]) -> type[MisModel] | None:
    """The class of a statement's block, given the tokens of its arguments."""
    exp = model_expected(ki)
    if exp is None:
        return None
    if ki.plugin is not None:
        return exp.models[0]
    first = args[0].text if args and args[0].kind == "word" else None
    return member(exp, first)


def split_args(tokens: list[Tok]) -> list[Arg]:
    """The arguments of a statement (tokens after its key): each value, with the keyword
    (`from`, `over`, ...) that introduces it. A value runs on while tokens join it: a unit
    after a number or `]`, a time scale after a date, `(` after a name, operators."""
    args: list[Arg] = []
    cur: Arg | None = None
    pending: str | None = None
    depth = 0
    prev: Tok | None = None
    for t in tokens:
        if depth == 0 and t.kind == "word" and t.text in KEYWORDS:
            pending, cur, prev = t.text, None, t
            continue
        joins = (
            cur is not None
            and prev is not None
            and (
                depth > 0
                or not _ends_operand(prev)
                or not (t.kind in ("number", "datetime", "string", "word") or t.text == "[")
                or _unit_after(prev, t)
                or (prev.kind == "datetime" and t.text in TIMESCALES)
            )
        )
        if not joins:
            cur = Arg(pending)
            args.append(cur)
            pending = None
        assert cur is not None
        cur.tokens.append(t)
        if t.text in ("[", "("):
            depth += 1
        elif t.text in ("]", ")"):
            depth = max(0, depth - 1)
        prev = t
    if pending is not None:
        args.append(Arg(pending))
    return args


def _unit_after(prev: Tok, t: Tok) -> bool:
    return (
        (prev.kind == "number" or prev.text == "]")
        and t.kind == "word"
        and UNIT_RE.fullmatch(t.text) is not None
    )


# ---- keywords from the parser ----------------------------------------------------------------------

_TERMINAL_WORDS = {
    "AT": "at",
    "AFTER": "after",
    "FROM": "from",
    "TO": "to",
    "UNTIL": "until",
    "EVERY": "every",
    "OVER": "over",
    "MEASURE": "measure",
}


def accepted_keywords(text: str, ctx: Context) -> list[str]:
    """The keywords the LALR parser would accept at the cursor, from its interactive state
    after the current item header (top level) or statement (in a block)."""
    fragment = text[ctx.start : ctx.replace[0]] if ctx.tokens else ""
    source = ("mission {\n" if ctx.depth else "") + fragment
    try:
        ip = syntax.parser().parse_interactive(source)
        depth = 0
        for tok in ip.lexer_thread.lex(ip.parser_state):
            if tok.type in ("LSQB", "LPAR"):
                depth += 1
            elif tok.type in ("RSQB", "RPAR"):
                depth = max(0, depth - 1)
            elif tok.type == "_NL" and depth:
                continue
            ip.feed_token(tok)
        accepted = ip.accepts()
    except (LarkError, IndexError, KeyError):
        return []
    words: list[str] = []
    for term in sorted(accepted):
        if term in _TERMINAL_WORDS:
            words.append(_TERMINAL_WORDS[term])
        elif term in ("DECL_KIND", "EVENT_KIND", "TIMESCALE"):
            words.extend(syntax.keywords(term))
    return words


def discriminated(ki: KeyInfo) -> bool:
    exp = model_expected(ki)
    return exp is not None and ki.plugin is None and discriminator(exp.models) is not None
