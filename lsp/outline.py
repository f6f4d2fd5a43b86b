"""The shape of a file, as plain data: the outline (items and their statements), folding
ranges (blocks, multi-line lists, comment runs) and semantic tokens (what each word is)."""

from __future__ import annotations

from dataclasses import dataclass, field

from mis.grammar import syntax as st
from mis.grammar.diagnostics import Span
from mis.grammar.format import lex
from mis.lsp.analysis import Analysis
from mis.lsp.context import KEYWORDS, TIMESCALES
from mis.lsp.index import Fact

# ---- outline -------------------------------------------------------------------------------------


@dataclass
class Outline:
    """kind: an item keyword (mission, station, midcourse, measure, ...) or 'statement'."""

    name: str
    detail: str
    kind: str
    span: Span
    selection: Span
    children: list[Outline] = field(default_factory=list)


def outline(doc: st.Document) -> list[Outline]:
    out = []
    for item in doc.items:
        name = item.keyword + (f" {item.name}" if item.name is not None else "")
        detail = _source(doc.text, item.timing.span) if item.timing is not None else ""
        children = _statements(doc.text, item.block) if item.block is not None else []
        out.append(
            Outline(name, detail, item.keyword, item.span, item.name_span or item.keyword_span, children)
        )
    return out


def _statements(text: str, block: st.Block) -> list[Outline]:
    out = []
    for s in block.statements:
        detail = " ".join(_source(text, a.span) for a in s.args)
        children = _statements(text, s.block) if s.block is not None else []
        out.append(Outline(s.key, detail, "statement", s.span, s.key_span, children))
    return out


def _source(text: str, span: Span, limit: int = 60) -> str:
    if not text or span.end <= span.start:
        return ""
    one = " ".join(text[span.start : span.end].split())
    return one if len(one) <= limit else one[: limit - 1] + "…"


# ---- folding -------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Fold:
    start_line: int  # 1-based, the line of the opening bracket
    end_line: int  # 1-based, the last line folded away
    kind: str  # 'region' | 'comment'


def folds(text: str) -> list[Fold]:
    """Blocks and brackets over several lines (folded up to the line before their closer),
    and runs of two or more comment lines."""
    out: list[Fold] = []
    stack: list[int] = []
    comment_run: list[int] = []
    code_on_line: set[int] = set()
    for t in lex(text):
        if t.kind in ("ws", "nl", "cont", "semi"):
            continue
        if t.kind == "comment":
            if t.line not in code_on_line:
                if comment_run and comment_run[-1] != t.line - 1:
                    _comment_fold(comment_run, out)
                    comment_run = []
                comment_run.append(t.line)
            continue
        code_on_line.add(t.line)
        if t.text in ("{", "[", "("):
            stack.append(t.line)
        elif t.text in ("}", "]", ")") and stack:
            start = stack.pop()
            if t.line - 1 > start:
                out.append(Fold(start, t.line - 1, "region"))
            elif t.line > start:
                out.append(Fold(start, t.line, "region"))
    _comment_fold(comment_run, out)
    return sorted(set(out), key=lambda f: (f.start_line, f.end_line))


def _comment_fold(run: list[int], out: list[Fold]) -> None:
    if len(run) >= 2:
        out.append(Fold(run[0], run[-1], "comment"))


# ---- semantic tokens -----------------------------------------------------------------------------

TOKEN_TYPES = (
    "keyword",
    "property",
    "function",
    "enumMember",
    "variable",
    "event",
    "type",
    "number",
    "string",
    "comment",
    "operator",
)
TOKEN_MODIFIERS = ("declaration", "readonly", "defaultLibrary")


@dataclass(frozen=True, slots=True)
class SemanticToken:
    span: Span  # on one line
    type: str
    modifiers: tuple[str, ...] = ()


_PRIORITY = ("def", "ref", "plugin", "choice", "key", "item", "keyword", "unit", "t0", "call", "quantity_name")


def semantic_tokens(a: Analysis) -> list[SemanticToken]:
    """Every token of the file with what it is: comments, strings, numbers, operators, and
    the words as the index reads them (keys, plugins, choices, names, units, keywords)."""
    by_start: dict[int, list[Fact]] = {}
    for f in a.index.facts:
        if f.what in _PRIORITY:
            by_start.setdefault(f.span.start, []).append(f)
    out: list[SemanticToken] = []
    line_start = 0
    prev_kind = ""
    for t in lex(a.text):
        if t.kind in ("nl", "cont"):
            line_start = t.start + len(t.text)
            continue
        if t.kind in ("ws",):
            continue
        text = t.text.rstrip("\r")
        span = Span(
            t.line,
            t.start - line_start + 1,
            t.line,
            t.start - line_start + 1 + len(text),
            t.start,
            t.start + len(text),
        )
        kind = _classify(t.kind, t.text, by_start.get(t.start, ()), prev_kind)
        if kind is not None and text:
            out.append(SemanticToken(span, *kind))
        prev_kind = t.kind if t.kind != "comment" else prev_kind
    return out


def _classify(kind: str, text: str, facts, prev_kind: str) -> tuple[str, tuple[str, ...]] | None:
    if kind == "comment":
        return "comment", ()
    if kind == "string":
        return "string", ()
    if kind in ("number", "datetime"):
        return "number", ()
    if kind == "op":
        return "operator", ()
    if kind != "word":
        return None
    exact = [f for f in facts if f.span.end - f.span.start == len(text)]
    if exact:
        f = min(exact, key=lambda f: _PRIORITY.index(f.what))
        w = f.what
        if w in ("def", "ref") and f.symbol is not None:
            mods = ("declaration",) if w == "def" else ()
            if f.symbol.kind == "event":
                return "event", mods
            if f.symbol.kind == "body":
                return "variable", ("readonly", "defaultLibrary")
            return "variable", mods
        return {
            "plugin": ("function", ()),
            "choice": ("enumMember", ()),
            "key": ("property", ()),
            "item": ("keyword", ()),
            "keyword": ("keyword", ()),
            "unit": ("type", ()),
            "t0": ("variable", ("readonly", "defaultLibrary")),
            "call": ("function", ()),
            "quantity_name": ("function", ()),
        }[w]
    if prev_kind == "datetime" and text in TIMESCALES:
        return "enumMember", ()
    if text in KEYWORDS or text == "measure":
        return "keyword", ()
    return None
