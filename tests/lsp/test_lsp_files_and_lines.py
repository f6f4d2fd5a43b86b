"""`mis lsp` over stdio on what an attacker or a careless user gives it (issue 20):

- documents holding characters `str.splitlines` takes for line breaks and LSP does not (form
  feed, vertical tab, \\x1c, U+0085, U+2028): an incremental edit lands where the client put
  it, and "Format Document" gives the formatter's text of the client's copy (the truth: the
  tests' own edit of the text, with LSP's line breaks `\\n` only, and `format_text`);
- the file policy: a document outside the workspace folders reads no file; inside, files
  outside, devices and FIFOs are refused at once, no byte of a file is in a diagnostic, and
  the server keeps answering other documents (every wait has a timeout);
- a request about a document the client never opened reads nothing from the disk."""

from __future__ import annotations

import asyncio
import os

import pytest
import pytest_lsp
from lsp_support import SCENARIOS, SERVER, apply_edits, diagnostics, doc_id, open_text, position_of, start
from lsprotocol import types as lsp
from pytest_lsp import LanguageClient

from mis.grammar.format import format_text

pytestmark = pytest.mark.asyncio(loop_scope="module")
TWO_BODY = next(p for p in SCENARIOS if p.name == "two_body.mis")
BREAKS = {"form_feed": "\f", "vertical_tab": "\v", "file_separator": "\x1c", "next_line": "\x85",
          "line_separator": "\u2028"}
SECRET = "SECRET-7f3a9c-root:x:0:0:hunter2"
OPM_SCENARIO = """mission "files" {{ epoch 2026-01-01T00:00:00 UTC }}
spacecraft probe {{ mass 500 kg }}
initial injection at T0 {{
  state opm "{name}"
}}
terminate at T0 + 1 h
"""


@pytest_lsp.fixture(config=SERVER, scope="module")
async def client(lsp_client: LanguageClient):
    await start(lsp_client)
    yield
    await lsp_client.shutdown_session()


def edit(uri: str, version: int, start: lsp.Position, length: int,
         text: str) -> lsp.DidChangeTextDocumentParams:
    """Replace `length` UTF-16 units from `start` (on one line) by `text`."""
    end = lsp.Position(line=start.line, character=start.character + length)
    return lsp.DidChangeTextDocumentParams(
        text_document=lsp.VersionedTextDocumentIdentifier(uri=uri, version=version),
        content_changes=[
            lsp.TextDocumentContentChangePartial(range=lsp.Range(start=start, end=end), text=text)
        ],
    )


@pytest.mark.parametrize("char", BREAKS.values(), ids=BREAKS.keys())
async def test_edits_and_formatting_keep_a_document_with_a_splitlines_break(client, char):
    text = TWO_BODY.read_text(encoding="utf-8")
    text = text.replace("spacecraft", f"# a comment with {char} inside it, and {char} again\nspacecraft", 1)
    uri = f"file:///tmp/mis-lsp-tests/breaks-{ord(char):x}.mis"
    await asyncio.wait_for(open_text(client, uri, text), 30)
    at = position_of(text, "1200 kg")  # after the character, on a later line
    client.text_document_did_change(edit(uri, 2, at, 4, "1300"))
    expected = text.replace("1200 kg", "1300 kg", 1)
    assert await asyncio.wait_for(diagnostics(client, uri, 2), 30) == []
    # mangle the layout after the edit, so that formatting has something to do
    at = position_of(expected, "  mass 1300 kg")
    client.text_document_did_change(edit(uri, 3, at, 2, ""))
    expected = expected.replace("  mass 1300 kg", "mass 1300 kg", 1)
    await asyncio.wait_for(diagnostics(client, uri, 3), 30)
    edits = await asyncio.wait_for(client.text_document_formatting_async(lsp.DocumentFormattingParams(
        text_document=doc_id(uri), options=lsp.FormattingOptions(tab_size=2, insert_spaces=True))), 30)
    formatted = apply_edits(expected, edits)
    assert formatted == format_text(expected)
    assert "  mass 1300 kg" in formatted and formatted.count(char) == 2


async def test_a_document_outside_the_workspace_reads_no_file(client):
    uri = "file:///etc/x.mis"  # the server resolved "passwd" against /etc
    (d,) = await asyncio.wait_for(open_text(client, uri, OPM_SCENARIO.format(name="passwd")), 30)
    assert d.message.startswith("passwd is outside any folder the language server may read")
    assert "workspace" in d.message and "root:" not in d.message
    untitled = OPM_SCENARIO.format(name="x.opm")
    (d,) = await asyncio.wait_for(open_text(client, "untitled:Untitled-1", untitled), 30)
    assert d.message.startswith("x.opm is outside any folder")


async def test_files_a_workspace_document_may_not_read_are_refused_without_blocking(client, tmp_path):
    os.mkfifo(tmp_path / "pipe.opm")
    (tmp_path / "notes.opm").write_text(f"{SECRET}\nX = {SECRET}\n", encoding="utf-8")
    cases = {"/etc/passwd": "is outside", "/dev/zero": "is outside",
             "../../../../../../etc/passwd": "is outside", "pipe.opm": "is a FIFO",
             "notes.opm": "is not a usable OPM"}
    for k, (name, words) in enumerate(cases.items()):
        uri = (tmp_path / f"s{k}.mis").as_uri()
        (d,) = await asyncio.wait_for(open_text(client, uri, OPM_SCENARIO.format(name=name)), 30)
        message = d.message
        assert words in message, (name, message)
        assert "hunter2" not in message and "7f3a9c" not in message and "root:x" not in message
    # and the server still answers
    symbols = await asyncio.wait_for(client.text_document_document_symbol_async(
        lsp.DocumentSymbolParams(text_document=doc_id((tmp_path / "s0.mis").as_uri()))), 30)
    assert symbols


async def test_a_request_about_an_unopened_fifo_reads_nothing(client, tmp_path):
    """pygls read an unopened document from the disk on the event loop: a FIFO wedged the server."""
    os.mkfifo(tmp_path / "never.mis")
    uri = (tmp_path / "never.mis").as_uri()
    result = await asyncio.wait_for(client.text_document_hover_async(
        lsp.HoverParams(text_document=doc_id(uri), position=lsp.Position(line=0, character=0))), 20)
    assert result is None
    folds = await asyncio.wait_for(client.text_document_folding_range_async(
        lsp.FoldingRangeParams(text_document=doc_id(uri))), 20)
    assert not folds
