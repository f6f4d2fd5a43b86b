"""`mis lsp` end to end over stdio (pytest-lsp), on the shipped scenarios and on broken
versions of them: every feature, checked against the language core it translates (the
diagnostics are those of `mis check`, positions converted to UTF-16 by the tests' own
reference conversion)."""

from __future__ import annotations

import asyncio

import pytest
import pytest_lsp
from lsp_support import (
    NON_ASCII,
    SCENARIOS,
    SERVER,
    apply_edits,
    broken_variants,
    change_text,
    doc_id,
    errors_logged,
    expected_diagnostics,
    open_text,
    position_of,
    shown,
    start,
    uri_of,
)
from lsprotocol import types as lsp
from pytest_lsp import LanguageClient, client_capabilities

from mis.grammar.format import format_text
from mis.interpreter.frontend.units import units_for
from mis.stdlib import catalog

pytestmark = pytest.mark.asyncio(loop_scope="module")
TWO_BODY = next(p for p in SCENARIOS if p.name == "two_body.mis")


@pytest_lsp.fixture(config=SERVER, scope="module")
async def client(lsp_client: LanguageClient):
    await start(lsp_client)
    yield
    await lsp_client.shutdown_session()


_versions: dict[str, int] = {}


async def show(client: LanguageClient, name: str, text: str) -> tuple[str, list[lsp.Diagnostic]]:
    """Open (or re-send) a document named `name` with `text`; its uri and diagnostics."""
    uri = f"file:///tmp/mis-lsp-tests/{name}"
    if uri in _versions:
        _versions[uri] += 1
        diags = await change_text(client, uri, text, _versions[uri])
    else:
        _versions[uri] = 1
        diags = await open_text(client, uri, text)
    return uri, diags


# ---- diagnostics -------------------------------------------------------------------------------------


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
async def test_diagnostics_of_shipped_scenarios_are_those_of_mis_check(client, path):
    text = path.read_text(encoding="utf-8")
    diags = await open_text(client, uri_of(path), text)
    assert shown(diags) == expected_diagnostics(text, str(path))
    assert errors_logged(client) == []


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
async def test_diagnostics_of_broken_scenarios_are_those_of_mis_check(client, path):
    for kind, text in broken_variants(path.read_text(encoding="utf-8")).items():
        uri, diags = await show(client, f"{path.stem}-{kind}.mis", text)
        assert diags, kind
        assert shown(diags) == expected_diagnostics(text, uri), kind
    assert errors_logged(client) == []


async def test_diagnostic_columns_are_utf16_after_non_ascii_text(client):
    uri, diags = await show(client, "non_ascii.mis", NON_ASCII)
    assert shown(diags) == expected_diagnostics(NON_ASCII, uri)
    by_message = {d.message.split("\n")[0].split(";")[0]: d for d in diags}
    epoc = by_message["unknown key 'epoc' in mission"]
    assert epoc.range.start == position_of(NON_ASCII, "epoc")
    assert epoc.range.start.character == len('mission "Δv für Mond 🚀" { ') + 1  # 🚀 is two UTF-16 units
    frmae = by_message["unknown key 'frmae' in maneuver"]
    assert frmae.range.start == position_of(NON_ASCII, "frmae", nth=1)


async def test_incremental_changes_update_the_diagnostics(client):
    text = TWO_BODY.read_text(encoding="utf-8")
    uri = "file:///tmp/mis-lsp-tests/incremental.mis"
    assert await open_text(client, uri, text) == []
    at = position_of(text, "frame VNC")
    client.text_document_did_change(
        lsp.DidChangeTextDocumentParams(
            text_document=lsp.VersionedTextDocumentIdentifier(uri=uri, version=2),
            content_changes=[
                lsp.TextDocumentContentChangePartial(
                    range=lsp.Range(start=at, end=lsp.Position(line=at.line, character=at.character + 5)),
                    text="frmae",
                )
            ],
        )
    )
    from lsp_support import diagnostics

    diags = await diagnostics(client, uri, 2)
    assert [d.message.split(";")[0] for d in diags] == ["unknown key 'frmae' in maneuver"]


async def test_a_burst_of_changes_is_checked_once_after_the_last(client):
    text = TWO_BODY.read_text(encoding="utf-8")
    uri, _ = await show(client, "burst.mis", text)
    await asyncio.sleep(0.3)
    first = _versions[uri] + 1
    for i in range(5):
        _versions[uri] += 1
        await change_text(client, uri, text.replace("1200 kg", f"120{i} kg"), _versions[uri], wait=False)
        await asyncio.sleep(0.02)
    from lsp_support import diagnostics

    assert await diagnostics(client, uri, _versions[uri]) == []
    skipped = [v for v in range(first + 1, _versions[uri]) if (uri, v) in client.published]
    assert skipped == []


async def test_closing_a_document_clears_its_diagnostics(client):
    uri, diags = await show(client, "closing.mis", "statoin x {}\n")
    assert diags
    client.text_document_did_close(lsp.DidCloseTextDocumentParams(text_document=doc_id(uri)))
    for _ in range(200):
        if len(client.diagnostics[uri]) == 0:
            break
        await asyncio.sleep(0.01)
    assert list(client.diagnostics[uri]) == []
    _versions.pop(uri)


async def test_a_missing_opm_file_is_the_diagnostic_of_mis_check(client, tmp_path):
    text = TWO_BODY.read_text(encoding="utf-8")
    start = text.index("  state keplerian")
    text = text[:start] + '  state opm "injection.opm"\n}' + text[text.index("}\n\nmaneuver") + 1 :]
    path = tmp_path / "opm.mis"
    path.write_text(text, encoding="utf-8")
    diags = await open_text(client, uri_of(path), text)
    assert shown(diags) == expected_diagnostics(text, str(path))
    (d,) = diags
    assert d.message.startswith("no such OPM file: injection.opm")
    assert d.range.start == position_of(text, '"injection.opm"')
    assert errors_logged(client) == []


# ---- completion and hover ----------------------------------------------------------------------------


async def complete_at(client, uri: str, pos: lsp.Position) -> list[str]:
    result = await client.text_document_completion_async(
        lsp.CompletionParams(text_document=doc_id(uri), position=pos)
    )
    items = result.items if isinstance(result, lsp.CompletionList) else (result or [])
    return [i.label for i in items]


async def test_completion_on_a_shipped_scenario(client):
    text = TWO_BODY.read_text(encoding="utf-8")
    uri, _ = await show(client, "completion.mis", text)
    assert await complete_at(client, uri, position_of(text, "1200 kg", 5)) == units_for("mass")
    keys = await complete_at(client, uri, position_of(text, "  engine main {", 2))
    assert keys[:2] == ["mass", "area"] and "engine" in keys
    names = [s.name for s in catalog.specs("propagator")]
    assert await complete_at(client, uri, position_of(text, "conic {")) == names
    assert (await complete_at(client, uri, position_of(text, "T0 + 1 d")))[:4] == [
        "T0",
        "leo",
        "raise",
        "terminate",
    ]


async def test_completion_item_edits_replace_the_partial_word_in_utf16(client):
    text = NON_ASCII.replace("frmae VNC", "frame VNC; min_el")
    uri, _ = await show(client, "completion-edit.mis", text)
    pos = position_of(text, "min_el", len("min_el"))
    result = await client.text_document_completion_async(
        lsp.CompletionParams(text_document=doc_id(uri), position=pos)
    )
    labels = [i.label for i in result.items]
    assert "frame" in labels and "dv" in labels
    item = result.items[labels.index("frame")]
    assert item.text_edit.range.start == position_of(text, "min_el")
    assert item.text_edit.range.end == pos


async def test_hover_on_a_shipped_scenario(client):
    text = TWO_BODY.read_text(encoding="utf-8")
    uri, _ = await show(client, "hover.mis", text)

    async def at(needle: str, delta: int = 0) -> str:
        h = await client.text_document_hover_async(
            lsp.HoverParams(text_document=doc_id(uri), position=position_of(text, needle, delta))
        )
        assert h is None or h.contents.kind == lsp.MarkupKind.Markdown
        return h.contents.value if h else ""

    assert "Specific impulse" in await at("isp")
    assert "**45 min** = 2700 s" in await at("45 min")
    assert "2026-01-01T00:45:00.000Z" in await at("T0 + 45 min", 3)
    assert catalog.spec("propagator", "conic").doc in await at("conic {")
    assert await at("\n\n", 1) == ""


# ---- navigation -------------------------------------------------------------------------------------

NAV = (
    'mission "Δv 🚀" {\n  epoch 2026-01-01T00:00:00 UTC\n}\n'
    "spacecraft sat { mass 1 kg; engine main { isp 300 s } }\n"
    "station gs { lat 1 deg }  # 🚀\n"
    "initial inj at T0 { state keplerian ICRF Earth { a 7000 km; e 0.1; i 1 deg } }\n"
    "maneuver m1 at inj + 1 h { dv [1, 0, 0] m/s; engine main }  # Δv 🚀\n"
    "maneuver m2 after m1 + 1 h { dv [1, 0, 0] m/s; engine main }\nterminate at m1 + 1 d\n"
)


async def test_definition_references_and_rename(client):
    uri, diags = await show(client, "nav.mis", NAV)
    assert diags == []
    ref = position_of(NAV, "m1 + 1 d")
    (loc,) = await client.text_document_definition_async(
        lsp.DefinitionParams(text_document=doc_id(uri), position=ref)
    )
    assert loc.range.start == position_of(NAV, "m1")
    refs = await client.text_document_references_async(
        lsp.ReferenceParams(
            text_document=doc_id(uri), position=ref, context=lsp.ReferenceContext(include_declaration=True)
        )
    )
    assert sorted(r.range.start.line for r in refs) == [6, 7, 8]
    prepared = await client.text_document_prepare_rename_async(
        lsp.PrepareRenameParams(text_document=doc_id(uri), position=ref)
    )
    assert prepared.placeholder == "m1"
    edit = await client.text_document_rename_async(
        lsp.RenameParams(text_document=doc_id(uri), position=ref, new_name="burn")
    )
    renamed = apply_edits(NAV, edit.changes[uri])
    assert renamed == NAV.replace("m1", "burn")
    with pytest.raises(Exception, match="keyword"):
        await client.text_document_rename_async(
            lsp.RenameParams(text_document=doc_id(uri), position=ref, new_name="at")
        )
    engine = position_of(NAV, "main", nth=1)
    refs = await client.text_document_references_async(
        lsp.ReferenceParams(
            text_document=doc_id(uri),
            position=engine,
            context=lsp.ReferenceContext(include_declaration=False),
        )
    )
    assert len(refs) == 2


# ---- outline, folding, semantic tokens, formatting, code actions ------------------------------------


async def test_document_symbols_folding_and_semantic_tokens(client):
    text = TWO_BODY.read_text(encoding="utf-8")
    uri, _ = await show(client, "outline.mis", text)
    symbols = await client.text_document_document_symbol_async(
        lsp.DocumentSymbolParams(text_document=doc_id(uri))
    )
    assert [s.name for s in symbols][1:] == ["spacecraft sat", "initial leo", "maneuver raise", "terminate"]
    assert symbols[1].children[0].name == "mass"
    folds = await client.text_document_folding_range_async(lsp.FoldingRangeParams(text_document=doc_id(uri)))
    assert lsp.FoldingRangeKind.Comment in {f.kind for f in folds}
    assert any(f.start_line == position_of(text, "initial leo").line for f in folds)
    tokens = await client.text_document_semantic_tokens_full_async(
        lsp.SemanticTokensParams(text_document=doc_id(uri))
    )
    data = tokens.data
    assert len(data) % 5 == 0 and data
    line = col = 0
    decoded = []
    for i in range(0, len(data), 5):
        line += data[i]
        col = data[i + 1] if data[i] else col + data[i + 1]
        decoded.append((line, col, data[i + 2], data[i + 3]))
    isp = position_of(text, "isp")
    assert any((ln, c, n) == (isp.line, isp.character, 3) for ln, c, n, _ in decoded)


async def test_formatting_gives_the_formatter_text(client):
    text = TWO_BODY.read_text(encoding="utf-8").replace("  mass 1200 kg", "mass   1200kg")
    uri, _ = await show(client, "formatting.mis", text)
    edits = await client.text_document_formatting_async(
        lsp.DocumentFormattingParams(
            text_document=doc_id(uri), options=lsp.FormattingOptions(tab_size=2, insert_spaces=True)
        )
    )
    assert apply_edits(text, edits) == format_text(text) == TWO_BODY.read_text(encoding="utf-8")


async def _actions(client, uri: str, text: str) -> list[lsp.CodeAction]:
    end = position_of(text, text[-1], 1, nth=text.count(text[-1]) - 1)
    return await client.text_document_code_action_async(
        lsp.CodeActionParams(
            text_document=doc_id(uri),
            range=lsp.Range(start=lsp.Position(line=0, character=0), end=end),
            context=lsp.CodeActionContext(diagnostics=[]),
        )
    )


async def test_code_actions_fix_a_typo_and_add_a_missing_field(client):
    text = NAV.replace("frame", "x").replace(
        "dv [1, 0, 0] m/s; engine main }  # Δv", "frme VNC; engine main }  # Δv"
    )
    uri, diags = await show(client, "actions.mis", text)
    messages = [d.message.split(";")[0] for d in diags]
    assert "unknown key 'frme' in maneuver" in messages and "missing 'dv' in events 1" in messages
    actions = await _actions(client, uri, text)
    by_title = {a.title: a for a in actions}
    fixed = apply_edits(text, by_title["replace with 'frame'"].edit.changes[uri])
    fixed = apply_edits(
        fixed,
        [
            e
            for e in (await _actions(client, (await show(client, "actions.mis", fixed))[0], fixed))
            if e.title == "Add missing 'dv'"
        ][0].edit.changes[uri],
    )
    _, diags = await show(client, "actions.mis", fixed)
    assert diags == []


async def test_the_server_keeps_answering_after_garbage(client):
    uri, diags = await show(client, "garbage.mis", '\x00\x01 { ] 🚀 ((( "unterminated\n}}}}')
    assert diags
    for request in (
        complete_at(client, uri, lsp.Position(line=0, character=3)),
        client.text_document_hover_async(
            lsp.HoverParams(text_document=doc_id(uri), position=lsp.Position(line=1, character=1))
        ),
    ):
        await request
    assert errors_logged(client) == []


async def test_utf8_position_encoding_when_the_client_prefers_it():
    """A client offering UTF-8 first (as Neovim does) gets byte columns."""
    client = await SERVER.start()
    try:
        caps = client_capabilities("neovim")
        caps.general = lsp.GeneralClientCapabilities(position_encodings=[lsp.PositionEncodingKind.Utf8])
        result = await client.initialize_session(lsp.InitializeParams(capabilities=caps))
        assert result.capabilities.position_encoding == lsp.PositionEncodingKind.Utf8
        uri = "file:///tmp/mis-lsp-tests/utf8.mis"
        diags = await open_text(client, uri, NON_ASCII)
        epoc = next(d for d in diags if "'epoc'" in d.message)
        line = NON_ASCII.split("\n")[epoc.range.start.line]
        assert epoc.range.start.character == len(line[: line.index("epoc")].encode("utf-8"))
        await client.shutdown_session()
    finally:
        await client.stop()


def _files() -> list[tuple[str, str]]:
    out = []
    for path in SCENARIOS:
        text = path.read_text(encoding="utf-8")
        out.append((path.name, text))
        out.extend((f"{path.stem}-{kind}.mis", broken) for kind, broken in broken_variants(text).items())
    return out


@pytest.mark.parametrize("name, text", _files(), ids=[n for n, _ in _files()])
async def test_every_feature_answers_on_real_and_broken_scenarios(client, name, text):
    uri, _ = await show(client, f"all-{name}", text)
    doc = doc_id(uri)
    lines = text.split("\n")
    probes = [
        lsp.Position(line=i, character=min(c, len(lines[i]))) for i in range(0, len(lines), 3) for c in (2, 9)
    ]
    for pos in probes:
        result = await client.text_document_completion_async(
            lsp.CompletionParams(text_document=doc, position=pos)
        )
        assert result is None or isinstance(result, lsp.CompletionList)
        await client.text_document_hover_async(lsp.HoverParams(text_document=doc, position=pos))
        await client.text_document_definition_async(lsp.DefinitionParams(text_document=doc, position=pos))
        await client.text_document_references_async(
            lsp.ReferenceParams(
                text_document=doc, position=pos, context=lsp.ReferenceContext(include_declaration=True)
            )
        )
    symbols = await client.text_document_document_symbol_async(lsp.DocumentSymbolParams(text_document=doc))
    assert isinstance(symbols, list)
    await client.text_document_folding_range_async(lsp.FoldingRangeParams(text_document=doc))
    tokens = await client.text_document_semantic_tokens_full_async(
        lsp.SemanticTokensParams(text_document=doc)
    )
    assert len(tokens.data) % 5 == 0
    await _actions(client, uri, text)
    edits = await client.text_document_formatting_async(
        lsp.DocumentFormattingParams(
            text_document=doc, options=lsp.FormattingOptions(tab_size=2, insert_spaces=True)
        )
    )
    assert apply_edits(text, edits or []) == format_text(text)
    assert errors_logged(client) == []
