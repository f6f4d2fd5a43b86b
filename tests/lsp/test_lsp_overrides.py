"""The language server sees the `--set` overrides (issue 15 item 1): `initializationOptions.overrides`
or the setting `mis.overrides` (workspace/didChangeConfiguration) give the diagnostics of `mis check
--set ...`; those made in an override's text are shown at the top of the file, naming it."""

from __future__ import annotations

import pytest
import pytest_lsp
from lsp_support import SCENARIOS, SERVER, WORKSPACE, diagnostics, errors_logged, open_text, uri_of
from lsprotocol import types as lsp
from pytest_lsp import LanguageClient, client_capabilities

from mis.lsp.analysis import analyse

TWO_BODY = next(p for p in SCENARIOS if p.name == "two_body.mis")


def test_an_analysis_with_overrides_has_the_diagnostics_of_check_set():
    text = TWO_BODY.read_text()
    assert analyse(text, str(TWO_BODY)).diagnostics == []
    bad_value = analyse(text, str(TWO_BODY), overrides=["raise.dv=[1, 0, 0] kg"]).diagnostics
    assert len(bad_value) == 1 and bad_value[0].span.line == 1
    assert bad_value[0].message.startswith("in the override --set 'raise.dv=[1, 0, 0] kg':20: expected a velocity")
    in_file = analyse(text, str(TWO_BODY), overrides=["terminate.at=raise - 1 d"]).diagnostics
    lines = {d.span.line: d.message for d in in_file}  # one in the file, one in the override's text
    assert "maneuver 'raise' comes after the termination" in lines[25]
    assert lines[1].startswith("in the override --set 'terminate.at=raise - 1 d'")
    assert analyse(text, str(TWO_BODY), overrides=["raise.at=T0 + 50 min"]).diagnostics == []
    navigation = analyse(text, str(TWO_BODY), overrides=["raize.at=T0 + 1 h"])
    assert "no event or declaration 'raize'" in navigation.diagnostics[0].message
    assert navigation.scenario is not None  # hover and completion still read the file's own model


@pytest_lsp.fixture(config=SERVER, scope="module")
async def client(lsp_client: LanguageClient):
    await lsp_client.initialize_session(lsp.InitializeParams(
        capabilities=client_capabilities("visual-studio-code"),
        initialization_options={"debounce_ms": 50, "overrides": ["raise.dv=[1, 0, 0] kg"]},
        workspace_folders=[lsp.WorkspaceFolder(uri=f.resolve().as_uri(), name=f.name) for f in WORKSPACE]))
    yield
    await lsp_client.shutdown_session()


@pytest.mark.asyncio(loop_scope="module")
async def test_the_server_applies_the_configured_overrides(client):
    uri = uri_of(TWO_BODY)
    diags = await open_text(client, uri, TWO_BODY.read_text())
    assert [d.message for d in diags] == [
        "in the override --set 'raise.dv=[1, 0, 0] kg':20: expected a velocity (e.g. km/s), but 'kg' is a mass"]
    client.published.pop((uri, 1))
    client.workspace_did_change_configuration(lsp.DidChangeConfigurationParams(settings={"mis": {"overrides": []}}))
    assert await diagnostics(client, uri, 1) == []
    assert errors_logged(client) == []
