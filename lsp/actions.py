"""Code actions, as plain data: the diagnostics' own fixes ("did you mean"), and adding a
missing required field (or a missing mission header) with a placeholder value."""

from __future__ import annotations

import re
from dataclasses import dataclass

from mis.grammar import syntax as st
from mis.grammar.diagnostics import Diagnostic, Span
from mis.interpreter.frontend.lower import _field_by_key
from mis.interpreter.frontend.units import DIMENSIONS
from mis.lsp.analysis import Analysis
from mis.lsp.model_info import Expected, choices_of, discriminator, expected, key_of, member
from mis.lsp.positions import LineIndex

MISSING = re.compile(r"^missing '([^']+)'")
MISSION_HEADER = 'mission "TITLE" {\n  epoch 2000-01-01T12:00:00 TDB\n}\n\n'


@dataclass(frozen=True, slots=True)
class Action:
    title: str
    edits: tuple[tuple[Span, str], ...]
    diagnostic: Diagnostic | None = None
    preferred: bool = False


def code_actions(a: Analysis, start: int, end: int) -> list[Action]:
    """The actions for the diagnostics that touch the code-point range [start, end]."""
    lines = LineIndex(a.text)
    lo, hi = lines.line_column(start), lines.line_column(end)
    out: list[Action] = []
    for d in a.diagnostics:
        if d.span is None or (d.span.end_line, d.span.end_column) < lo or (d.span.line, d.span.column) > hi:
            continue
        for fix in d.fixes:
            out.append(Action(fix.title, ((fix.span, fix.replacement),), d, preferred=True))
        m = MISSING.match(d.message)
        if m is not None:
            action = _add_field(a, d, m.group(1))
            if action is not None:
                out.append(action)
        elif d.code == "missing" and "'mission'" in d.message:
            at = _after_leading_comments(a.text, lines)
            out.append(Action("Add a mission header", ((at, MISSION_HEADER),), d))
    return out


def _after_leading_comments(text: str, lines: LineIndex) -> Span:
    offset = 0
    for line in text.split("\n"):
        if line.strip().startswith("#") or not line.strip():
            offset += len(line) + 1
            continue
        break
    offset = min(offset, len(text))
    return lines.span(offset, offset)


# ---- a missing field -----------------------------------------------------------------------------


def _add_field(a: Analysis, d: Diagnostic, field_key: str) -> Action | None:
    owner = _owner(a.document, d.span)
    cls = a.index.class_at(d.span)
    if owner is None or cls is None:
        return None
    name = _field_by_key(cls, field_key)
    if name is None:
        return None
    key = key_of(cls, name)
    statement = f"{key} {placeholder(expected(cls, name), a)}".rstrip()
    edit = _insert_statement(a.text, owner, statement)
    if edit is None:
        return None
    return Action(f"Add missing '{key}'", (edit,), d)


def _owner(doc: st.Document, span: Span) -> st.Item | st.Statement | None:
    """The item or statement whose span is the diagnostic's."""

    def same(s: Span) -> bool:
        return (s.line, s.column, s.end_line, s.end_column) == (
            span.line,
            span.column,
            span.end_line,
            span.end_column,
        )

    def visit(block: st.Block | None) -> st.Statement | None:
        for s in block.statements if block is not None else ():
            if same(s.span):
                return s
            found = visit(s.block)
            if found is not None:
                return found
        return None

    for item in doc.items:
        if same(item.span):
            return item
        found = visit(item.block)
        if found is not None:
            return found
    return None


def _insert_statement(text: str, owner: st.Item | st.Statement, statement: str) -> tuple[Span, str] | None:
    lines = LineIndex(text)
    block = owner.block
    if block is None:
        end = owner.span.end
        return lines.span(end, end), f" {{ {statement} }}"
    close = block.span.end - 1  # the '}'
    if close < 0 or text[close : close + 1] != "}":
        return None
    open_ = block.span.start
    if "\n" not in text[open_:close]:
        if not block.statements:
            return lines.span(open_, close + 1), f"{{ {statement} }}"
        last = block.statements[-1].span.end
        return lines.span(last, last), f"; {statement}"
    line_start = text.rfind("\n", 0, close) + 1
    before = text[line_start:close]
    if before.strip():  # code before the '}' on its line: put the statement on a line of its own
        indent = len(text[line_start:]) - len(text[line_start:].lstrip(" \t"))
        return lines.span(close, close), f"\n{' ' * (indent + 2)}{statement}\n{' ' * indent}"
    indent = len(before)
    return lines.span(line_start, line_start), f"{' ' * (indent + 2)}{statement}\n"


def placeholder(exp: Expected, a: Analysis | None = None, depth: int = 0) -> str:
    """A value of the expected kind for the user to edit: `1 km`, `T0`, `Earth`, `[0, 0, 0] km/s`."""
    k = exp.kind
    if k == "quantity" and exp.dim:
        return f"1 {DIMENSIONS[exp.dim][1]}"
    if k == "list":
        if exp.dim:
            return "[" + ", ".join(["0"] * (exp.size or 3)) + f"] {DIMENSIONS[exp.dim][1]}"
        if exp.item is not None and exp.item.kind == "ref":
            return f"[{placeholder(exp.item, a)}]"
        return "[]"
    if k == "ref":
        if exp.ref == "body":
            return "Earth"
        names = a.index.names(exp.ref or "") if a is not None else []
        return names[0] if names else "NAME"
    if k in ("choice", "bool"):
        return exp.choices[0] if exp.choices else ""
    if k == "time":
        return "T0"
    if k == "epoch":
        return "2000-01-01T12:00:00 TDB"
    if k == "covariance":
        return "diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)"
    if k == "profile":
        return f"1 {DIMENSIONS[exp.dim][1]}" if exp.dim else "1"
    if k == "condition":
        return "dv < 1 m/s"
    if k == "number":
        return "0"
    if k == "integer":
        return "1"
    if k == "text":
        return '"TEXT"'
    if k == "model" and depth < 3:
        return _model_placeholder(exp, a, depth)
    return ""


def _model_placeholder(exp: Expected, a: Analysis | None, depth: int) -> str:
    disc = discriminator(exp.models)
    head: list[str] = []
    if disc is not None:
        choices = choices_of(exp.models)
        if not choices:
            return ""
        first = next(iter(choices))
        head.append(first)
        cls = member(exp, first)
    else:
        cls = exp.models[0]
    if cls is None:
        return " ".join(head)
    required = [n for n, info in cls.model_fields.items() if info.is_required() and n != disc]
    positional = [n for n in cls.positional if n != disc]
    for n in positional:
        if n in required:
            head.append(placeholder(expected(cls, n), a, depth + 1))
            required.remove(n)
        else:
            break
    body = [f"{key_of(cls, n)} {placeholder(expected(cls, n), a, depth + 1)}".rstrip() for n in required]
    text = " ".join(h for h in head if h)
    if body:
        text += (" " if text else "") + "{ " + "; ".join(body) + " }"
    return text
