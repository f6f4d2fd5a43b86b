"""Go to definition, find references and rename, as plain data (spans and edits)."""

from __future__ import annotations

import re

from mis.grammar.diagnostics import Span
from mis.grammar.syntax import keywords
from mis.lsp.context import KEYWORDS
from mis.lsp.index import RENAMABLE, Index, Symbol
from mis.stdlib.bodies import BODIES

NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class RenameError(Exception):
    """Why a rename cannot be done; the message is shown to the user."""


def definition(index: Index, offset: int) -> list[Span]:
    s = index.symbol_at(offset)
    if s is None:
        return []
    return [d.span for d in index.definitions(s.kind, s.name)]


def references(index: Index, offset: int, include_declaration: bool = True) -> list[Span]:
    s = index.symbol_at(offset)
    if s is None:
        return []
    return [
        o.span
        for o in index.occurrences(s.kind, s.name)
        if (include_declaration or not o.definition) and not o.implicit
    ]


def prepare_rename(index: Index, offset: int) -> tuple[Span, str]:
    """The span of the name to rename and its text; RenameError if it cannot be renamed."""
    s = _renamable(index, offset)
    return s.span, s.name


def rename(index: Index, offset: int, new_name: str) -> list[tuple[Span, str]]:
    """The edits that rename the symbol under the cursor everywhere in the file."""
    s = _renamable(index, offset)
    if not NAME_RE.fullmatch(new_name):
        raise RenameError(
            f"'{new_name}' is not a name: use letters, digits and '_', starting with a letter or '_'"
        )
    reserved = set(keywords("DECL_KIND")) | set(keywords("EVENT_KIND")) | set(KEYWORDS) | {"measure", "T0"}
    if new_name in reserved:
        raise RenameError(f"'{new_name}' is a keyword of the language")
    if s.kind == "let" and (new_name in BODIES or new_name in ("T0", "altitude")):
        raise RenameError(f"'{new_name}' is a reserved name")
    if s.kind == "world" and new_name not in ("assumed", "actual"):
        raise RenameError("a world is either 'assumed' or 'actual'")
    if new_name != s.name and index.definitions(s.kind, new_name):
        raise RenameError(f"there is already a {s.kind} named '{new_name}'")
    return [(o.span, new_name) for o in index.occurrences(s.kind, s.name) if not o.implicit]


def _renamable(index: Index, offset: int) -> Symbol:
    s = index.symbol_at(offset)
    if s is None:
        raise RenameError("no name to rename here")
    if s.kind not in RENAMABLE:
        raise RenameError(f"'{s.name}' is a {s.kind} of the language and cannot be renamed")
    if s.implicit or any(o.implicit for o in index.definitions(s.kind, s.name)):
        raise RenameError(f"this event has no name of its own: name it first (`{s.name} NAME at ...`)")
    return s
