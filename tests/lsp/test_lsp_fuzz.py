"""Property tests: random byte strings and random edits of the shipped scenarios, fed to the
parser, to the language server's analysis and to the server itself. No exception escapes,
the server keeps answering every request, and after any sequence of incremental edits its
diagnostics are still exactly `mis check`'s for the text the editor holds."""

from __future__ import annotations

import pytest
import pytest_lsp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lsp_support import (
    SCENARIOS,
    SERVER,
    diagnostics,
    doc_id,
    errors_logged,
    expected_diagnostics,
    lsp_position,
    open_text,
    shown,
)
from lsp_support import start as initialize
from lsprotocol import types as lsp
from pytest_lsp import LanguageClient

from mis.grammar.format import formatted
from mis.interpreter.frontend.session import check_text
from mis.grammar.syntax import parse
from mis.lsp.actions import code_actions
from mis.lsp.analysis import analyse
from mis.lsp.complete import complete
from mis.lsp.hover import hover
from mis.lsp.navigate import RenameError, definition, references, rename
from mis.lsp.outline import folds, outline, semantic_tokens

pytestmark = pytest.mark.slow  # fuzzes the language server for minutes: not in the quick set (-m 'not slow')

TEXTS = [p.read_text(encoding="utf-8") for p in SCENARIOS]
# pieces of the language and of the text around it, with the characters str.splitlines takes
# for line breaks and LSP does not (pygls's document once split lines at them: issue 20)
PIECES = st.sampled_from(
    [
        "{",
        "}",
        "[",
        "]",
        "(",
        ")",
        ",",
        ";",
        "\n",
        "\f",
        "\v",
        "\x1c",
        "\x85",
        "\u2028",
        " ",
        "+",
        "-",
        "->",
        "<",
        "#",
        '"',
        "at",
        "after",
        "T0",
        "km",
        "m/s",
        "1",
        "2.5",
        "1e-3",
        "mission",
        "station",
        "midcourse",
        "state",
        "cartesian",
        "Earth",
        "Moon",
        "periapsis(",
        "diag(",
        "Δv",
        "für",
        "🚀",
        "\t",
        "2026-01-01T00:00:00",
        "UTC",
        "measure",
        "from",
        "every",
        "@",
        "\\\n",
        "x",
    ]
)
INSERT = st.one_of(
    PIECES, st.text(alphabet=st.characters(blacklist_categories=("Cs", "Zl", "Zp", "Cc")), max_size=8)
)
EDITS = st.lists(st.tuples(st.floats(0, 1), st.integers(0, 12), INSERT), min_size=1, max_size=6)


def edited(text: str, edits) -> list[tuple[int, int, str]]:
    """(start, end, new text) per edit, offsets into the text as it is before each one."""
    out = []
    for where, length, new in edits:
        start = int(where * len(text))
        end = min(len(text), start + length)
        out.append((start, end, new))
        text = text[:start] + new + text[end:]
    return out


def apply(text: str, changes) -> str:
    for first, end, new in changes:
        text = text[:first] + new + text[end:]
    return text


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_parse_never_raises_on_random_bytes(raw):
    for text in (raw.decode("utf-8", "replace"), raw.decode("latin-1")):
        doc = parse(text)
        assert doc.text == text
        check_text(text)
        formatted(text)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(TEXTS), EDITS, st.data())
def test_the_analysis_never_raises_on_edited_scenarios(text, edits, data):
    text = apply(text, edited(text, edits))
    parse(text)
    a = analyse(text)
    for _ in range(3):
        offset = data.draw(st.integers(0, len(text)))
        complete(text, offset, a.index)
        hover(a, offset)
        definition(a.index, offset)
        references(a.index, offset)
        try:
            rename(a.index, offset, "renamed")
        except RenameError:
            pass
        code_actions(a, max(0, offset - 20), offset)
    outline(a.document)
    folds(text)
    semantic_tokens(a)
    formatted(text)


# ---- the server ---------------------------------------------------------------------------------------


@pytest_lsp.fixture(config=SERVER, scope="module")
async def client(lsp_client: LanguageClient):
    await initialize(lsp_client)
    yield
    await lsp_client.shutdown_session()


def _position(text: str, offset: int) -> lsp.Position:
    return lsp_position(text, offset)  # the reference conversion (lsp_support)


_count = {"n": 0}


@pytest.mark.asyncio(loop_scope="module")
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(TEXTS), EDITS, st.integers(0, 10_000))
async def test_the_server_keeps_answering_and_stays_in_step_under_random_edits(client, text, edits, probe):
    _count["n"] += 1
    uri = f"file:///tmp/mis-lsp-fuzz/edit{_count['n']}.mis"
    await open_text(client, uri, text)
    version = 1
    for first, end, new in edited(text, edits):
        version += 1
        client.text_document_did_change(
            lsp.DidChangeTextDocumentParams(
                text_document=lsp.VersionedTextDocumentIdentifier(uri=uri, version=version),
                content_changes=[
                    lsp.TextDocumentContentChangePartial(
                        range=lsp.Range(start=_position(text, first), end=_position(text, end)), text=new
                    )
                ],
            )
        )
        text = text[:first] + new + text[end:]
    pos = _position(text, probe % (len(text) + 1))
    await client.text_document_completion_async(lsp.CompletionParams(text_document=doc_id(uri), position=pos))
    await client.text_document_hover_async(lsp.HoverParams(text_document=doc_id(uri), position=pos))
    await client.text_document_document_symbol_async(lsp.DocumentSymbolParams(text_document=doc_id(uri)))
    await client.text_document_semantic_tokens_full_async(lsp.SemanticTokensParams(text_document=doc_id(uri)))
    await client.text_document_formatting_async(
        lsp.DocumentFormattingParams(
            text_document=doc_id(uri), options=lsp.FormattingOptions(tab_size=2, insert_spaces=True)
        )
    )
    assert shown(await diagnostics(client, uri, version)) == expected_diagnostics(text, uri)
    client.text_document_did_close(lsp.DidCloseTextDocumentParams(text_document=doc_id(uri)))
    assert errors_logged(client) == []


@pytest.mark.asyncio(loop_scope="module")
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300))
async def test_the_server_answers_on_random_bytes(client, raw):
    _count["n"] += 1
    uri = f"file:///tmp/mis-lsp-fuzz/bytes{_count['n']}.mis"
    text = raw.decode("utf-8", "replace")
    diags = await open_text(client, uri, text)
    assert shown(diags) == expected_diagnostics(text, uri)
    end = _position(text, len(text))
    await client.text_document_completion_async(lsp.CompletionParams(text_document=doc_id(uri), position=end))
    await client.text_document_hover_async(lsp.HoverParams(text_document=doc_id(uri), position=end))
    client.text_document_did_close(lsp.DidCloseTextDocumentParams(text_document=doc_id(uri)))
    assert errors_logged(client) == []
