"""`syntax.parse` for a file being edited: the same Document, reusing the trees of the
top-level chunks of text that did not change since the last parse.

`syntax.parse` itself parses a file chunk by chunk (`syntax.boundaries`: the starts of the
lines, outside any brace or bracket, that begin with a word), each chunk a run of whole items
with its error recovery of its own. So a version of the file differs from the last only in the
chunks an edit touched: the others, with or without errors, are taken from the last version's
cache and moved to where they now are. tests/lsp checks that the Document is always
`syntax.parse`'s.

The items of a chunk that neither changed nor moved are the same objects as in the last version,
so the check after the parse takes what it made of them from the file's `memo`
(interpreter/frontend/lower.py `ItemMemo`): only the items an edit touched are lowered and
validated again; the names, the event graph and the physical checks, which relate the items, are
made again from the whole model. tests/lsp/test_lsp_incremental.py checks, over random edits, that
the diagnostics are always a full `mis check`'s.
"""

from __future__ import annotations

import threading

from mis.grammar.syntax import ChunkCache, Document, boundaries, parse_chunks
from mis.interpreter.frontend.lower import ItemMemo

__all__ = ["IncrementalParser", "boundaries"]


class IncrementalParser:
    """Parses successive versions of one file; not shared between files. The server analyses in
    worker threads: an analysis holds `lock` while it parses and checks (the cache and the memo
    are of one version at a time)."""

    def __init__(self) -> None:
        self._cache: ChunkCache = {}
        self.memo = ItemMemo()  # what the check made of the last version's items
        self.lock = threading.Lock()

    def parse(self, text: str) -> Document:
        old = self._cache
        doc, self._cache = parse_chunks(text, old)
        self.memo.origins = _origins(old, self._cache)
        return doc


def _origins(old: ChunkCache, new: ChunkCache) -> dict[int, tuple]:
    """Each item of a chunk that only moved since the last version: id -> (the item, the item it
    was, lines and code points it moved by), for the memo to move what it made of it."""
    out = {}
    for key, (line, start, doc) in new.items():
        was = old.get(key)
        if was is None or was[2] is doc:
            continue
        lines, offset = line - was[0], start - was[1]
        for item, before in zip(doc.items, was[2].items, strict=True):
            out[id(item)] = (item, before, lines, offset)
    return out
