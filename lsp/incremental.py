"""`syntax.parse` for a file being edited: the same Document, reusing the trees of the
top-level chunks of text that did not change since the last parse.

`syntax.parse` itself parses a file chunk by chunk (`syntax.boundaries`: the starts of the
lines, outside any brace or bracket, that begin with a word), each chunk a run of whole items
with its error recovery of its own. So a version of the file differs from the last only in the
chunks an edit touched: the others, with or without errors, are taken from the last version's
cache and moved to where they now are. tests/lsp checks that the Document is always
`syntax.parse`'s.
"""

from __future__ import annotations

from mis.grammar.syntax import ChunkCache, Document, boundaries, parse_chunks

__all__ = ["IncrementalParser", "boundaries"]


class IncrementalParser:
    """Parses successive versions of one file; not shared between files."""

    def __init__(self) -> None:
        self._cache: ChunkCache = {}

    def parse(self, text: str) -> Document:
        doc, self._cache = parse_chunks(text, self._cache)
        return doc
