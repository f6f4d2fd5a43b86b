"""Shared helpers of the language-server tests: the shipped scenarios, broken variants of
them, a text editor's view of positions (0-based lines, UTF-16 columns, computed here
independently of the server's own conversion), and a client that talks to `mis lsp` over
stdio (pytest-lsp), recording the diagnostics of each document version.

pytest-asyncio runs in its default strict mode: the async tests of a module are marked
`pytest.mark.asyncio(loop_scope="module")` and share one server per module."""

from __future__ import annotations

import asyncio
import sys
import tempfile
from pathlib import Path

from lsprotocol import types as lsp
from pygls.protocol import default_converter
from pytest_lsp import ClientServerConfig, LanguageClient, client_capabilities
from pytest_lsp.client import DEFAULT_CLIENT_FEATURES, register_lsp_features

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").rglob("*.mis"))


def lsp_position(text: str, offset: int) -> lsp.Position:
    """The LSP (UTF-16) position of a code-point offset, counted character by character: LSP's
    lines end at '\\n', '\\r\\n' and a lone '\\r', nothing else (not at '\\f', '\\v', U+2028...);
    an offset between '\\r' and '\\n' is the end of its line."""
    if 0 < offset < len(text) and text[offset - 1] == "\r" and text[offset] == "\n":
        offset -= 1
    line, start = 0, 0
    for i in range(offset):
        if text[i] == "\n" or (text[i] == "\r" and text[i + 1 : i + 2] != "\n"):
            line, start = line + 1, i + 1
    return lsp.Position(line=line, character=len(text[start:offset].encode("utf-16-le")) // 2)


def utf16_position(text: str, line: int, column: int) -> lsp.Position:
    """The LSP position of a core 1-based line and 1-based code-point column (the core's lines
    end at '\\n' only): the reference conversion the tests check the server's against."""
    lines = text.split("\n")
    line0 = min(line - 1, len(lines) - 1)
    offset = sum(len(x) + 1 for x in lines[:line0]) + min(column - 1, len(lines[line0]))
    return lsp_position(text, offset)


def position_of(text: str, needle: str, delta: int = 0, nth: int = 0) -> lsp.Position:
    """The LSP position of the `nth` occurrence of `needle` (plus `delta` code points)."""
    i = -1
    for _ in range(nth + 1):
        i = text.index(needle, i + 1)
    return lsp_position(text, i + delta)


def uri_of(path: Path) -> str:
    return path.resolve().as_uri()


WORKSPACE = [ROOT, Path(tempfile.gettempdir())]  # the shipped scenarios, the tests' own files


async def start(client: LanguageClient) -> None:
    """Initialize with the project and the temporary folder as the workspace folders: the
    server reads the files a document names only inside them (interpreter/frontend/files.py)."""
    await client.initialize_session(
        lsp.InitializeParams(
            capabilities=client_capabilities("visual-studio-code"),
            initialization_options={"debounce_ms": 150},
            workspace_folders=[lsp.WorkspaceFolder(uri=f.resolve().as_uri(), name=f.name) for f in WORKSPACE],
        )
    )


async def open_text(client: LanguageClient, uri: str, text: str, version: int = 1) -> list[lsp.Diagnostic]:
    """Open a document and wait for the diagnostics of that version."""
    client.text_document_did_open(
        lsp.DidOpenTextDocumentParams(
            text_document=lsp.TextDocumentItem(uri=uri, language_id="mis", version=version, text=text)
        )
    )
    return await diagnostics(client, uri, version)


async def change_text(
    client: LanguageClient, uri: str, text: str, version: int, wait: bool = True
) -> list[lsp.Diagnostic] | None:
    """Replace the whole text of an open document and wait for its diagnostics."""
    client.text_document_did_change(
        lsp.DidChangeTextDocumentParams(
            text_document=lsp.VersionedTextDocumentIdentifier(uri=uri, version=version),
            content_changes=[lsp.TextDocumentContentChangeWholeDocument(text=text)],
        )
    )
    return await diagnostics(client, uri, version) if wait else None


async def diagnostics(
    client: LanguageClient, uri: str, version: int, timeout: float = 30.0
) -> list[lsp.Diagnostic]:
    """The diagnostics the server published for `uri` at `version` (waiting for them)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while (uri, version) not in client.published:  # type: ignore[attr-defined]
        if loop.time() > deadline:
            raise TimeoutError(f"no diagnostics for {uri} version {version}")
        await asyncio.sleep(0.005)
    return client.published[(uri, version)]  # type: ignore[attr-defined]


def _record_diagnostics(client: LanguageClient, params: lsp.PublishDiagnosticsParams) -> None:
    client.diagnostics[params.uri] = params.diagnostics
    client.published[(params.uri, params.version)] = list(params.diagnostics)  # type: ignore[attr-defined]


def make_client() -> LanguageClient:
    """pytest-lsp's test client, recording diagnostics by document version."""
    client = LanguageClient(converter_factory=default_converter)
    features = dict(DEFAULT_CLIENT_FEATURES)
    features[lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS] = _record_diagnostics
    register_lsp_features(client, features)
    client.published = {}  # type: ignore[attr-defined]
    return client


def errors_logged(client: LanguageClient) -> list[str]:
    return [m.message for m in client.log_messages if m.type == lsp.MessageType.Error]


SERVER = ClientServerConfig(
    server_command=[sys.executable, "-m", "mis.interpreter.cli", "lsp"], client_factory=make_client
)


NON_ASCII = (
    "# Δv für Mond 🚀: a header comment with non-ASCII text\n"
    'mission "Δv für Mond 🚀" { epoc 2026-01-01T00:00:00 UTC }  # 🚀 then an error after the emoji\n'
    "spacecraft sat { mass 1200 kg }\n"
    "initial leo at T0 {  # Δv\n"
    "  state keplerian ICRF Earth { a 6778 km; e 0.001; i 51.6 deg }\n"
    "}\n"
    "maneuver burn at T0 + 45 min { dv [100, 0, 0] m/s; frame VNC }  # 🚀🚀 für\n"
    "# 🚀 frmae is a typo after non-ASCII on the same line:\n"
    "maneuver b2 at T0 + 50 min { dv [1, 0, 0] m/s; frmae VNC }  # Δv\n"
    "terminate at burn + 1 d\n"
)


def _in_code(text: str, old: str, new: str) -> str | None:
    """`text` with the first `old` outside a comment replaced by `new` (None if there is none)."""
    lines = text.split("\n")
    for k, line in enumerate(lines):
        code = line.split("#", 1)[0]
        if old in code:
            lines[k] = line.replace(old, new, 1)
            return "\n".join(lines)
    return None


def broken_variants(text: str) -> dict[str, str]:
    """Broken versions of a valid scenario: each breaks it in one way a user does (in its code,
    not its comments)."""
    out = {}
    for kind, old, new in (("key_typo", "epoch", "epoc"), ("wrong_dimension", " kg", " km"),
                           ("unknown_event", "at T0", "at nowhere_event")):
        broken = _in_code(text, old, new)
        if broken is not None:
            out[kind] = broken
    if "}" in text:
        i = text.rfind("}")
        out["unclosed_block"] = text[:i] + text[i + 1 :]
    out["stray_characters"] = text + "\n@@ ~~ ??\n"
    out["unknown_item"] = "statoin gs { lat 1 deg }\n" + text
    return out


def offset_of(text: str, pos: lsp.Position) -> int:
    """The code-point offset of an LSP (UTF-16) position: the reference inverse."""
    line, i = 0, 0
    while line < pos.line and i < len(text):
        if text[i] == "\n" or (text[i] == "\r" and text[i + 1 : i + 2] != "\n"):
            line += 1
        i += 1
    units = 0
    while i < len(text) and text[i] not in "\r\n" and units < pos.character:
        units += len(text[i].encode("utf-16-le")) // 2
        i += 1
    return i


def apply_edits(text: str, edits: list[lsp.TextEdit]) -> str:
    spans = [(offset_of(text, e.range.start), offset_of(text, e.range.end), e.new_text) for e in edits]
    for start, end, new in sorted(spans, reverse=True):
        text = text[:start] + new + text[end:]
    return text


def expected_diagnostics(text: str, path: str) -> list[tuple]:
    """`mis check`'s diagnostics of a text, as (range, severity, message) an editor shows."""
    from mis.interpreter.frontend.session import check_text

    if path.startswith("file:"):  # a document's URI: its file, whose folder the files it names are in
        from urllib.parse import unquote, urlparse

        path = unquote(urlparse(path).path)
    out = []
    for d in check_text(text, path).diagnostics:
        if d.span is None:
            start = end = lsp.Position(line=0, character=0)
        else:
            start = utf16_position(text, d.span.line, d.span.column)
            end = utf16_position(text, d.span.end_line, d.span.end_column)
        severity = {"error": 1, "warning": 2, "info": 3}[d.severity]
        out.append(
            (
                (start.line, start.character, end.line, end.character),
                severity,
                "\n".join([d.message, *(f"hint: {h}" for h in d.hints)]),
            )
        )
    return out


def shown(diags: list[lsp.Diagnostic]) -> list[tuple]:
    return [
        (
            (d.range.start.line, d.range.start.character, d.range.end.line, d.range.end.character),
            int(d.severity),
            d.message,
        )
        for d in diags
    ]


def doc_id(uri: str) -> lsp.TextDocumentIdentifier:
    return lsp.TextDocumentIdentifier(uri=uri)
