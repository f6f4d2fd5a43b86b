"""The server's copy of an open document (pygls's `TextDocument`, two behaviours changed).

- Lines: pygls splits a document with `str.splitlines`, which also breaks lines at a form
  feed, vertical tab, U+001C..U+001E, U+0085, U+2028 and U+2029; LSP breaks them only at
  '\\n', '\\r\\n' and '\\r'. With one of those characters in a document, every incremental
  edit after it landed on the wrong line, and "Format Document" then wrote the wrong copy
  back over the user's text. Here the lines are LSP's (`positions.lsp_lines`); every pygls
  conversion (edits, positions) goes through `lines`.
- Source: pygls reads a document it does not hold from the disk (`source` of a URI never
  opened), on the server's event loop, whatever the file is (`/dev/zero`, a FIFO). Here a
  document the client has not opened is empty: the server reads a scenario's files only
  through the file policy (interpreter/frontend/files.py), in a worker, never a document itself.
"""

from __future__ import annotations

from collections.abc import Sequence

from pygls.workspace import TextDocument, Workspace

from mis.lsp.positions import lsp_lines


class MisTextDocument(TextDocument):
    @property
    def lines(self) -> Sequence[str]:
        return tuple(lsp_lines(self._source or ""))

    @property
    def source(self) -> str:
        return self._source or ""


class MisWorkspace(Workspace):
    """pygls's workspace, making `MisTextDocument`s."""

    def _create_text_document(self, doc_uri: str, source: str | None = None, version: int | None = None,
                              language_id: str | None = None) -> TextDocument:
        return MisTextDocument(doc_uri, source=source, version=version, language_id=language_id,
                               sync_kind=self._sync_kind, position_codec=self._position_codec)


def adopt(workspace: Workspace) -> Workspace:
    """Make pygls's workspace (made by pygls at `initialize`, before any document is open) a
    `MisWorkspace` in place, keeping its folders, sync kind and position encoding."""
    workspace.__class__ = MisWorkspace
    return workspace
