"""`mis lsp`: the language server (pygls 2, lsprotocol). It only translates between LSP and
the language core: every answer comes from the pure functions of the lsp/ modules (context,
complete, hover, navigate, outline, actions), which take text and offsets and return plain
data, and from `interpreter.format`.

Diagnostics are published on open and on every change, debounced: an edit after a pause is
checked at once; while edits keep coming faster than `debounce` seconds apart, only the last
one is checked, `debounce` after it. The check is `mis check`'s pipeline (on a parse that
reuses the unchanged items of the last version: lsp/incremental.py), run in a worker thread
so that completion and hover stay answered meanwhile. The files a document names are read
under the file policy (interpreter/frontend/files.py) with the workspace folders as the roots: none for a
document outside them. The documents are pygls's with LSP's line breaks and no reads from the
disk (lsp/document.py).

Imports nothing numeric (numpy, scipy, cvxpy): the model, the plugin catalogue, the units
and the time scales the server needs are pure Python.
"""

from __future__ import annotations

import asyncio
import logging
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import wraps
from typing import Any, TypeVar
from urllib.parse import unquote, urlparse

from lsprotocol import types as lsp
from pygls.exceptions import JsonRpcException
from pygls.lsp.server import LanguageServer

from mis import __version__
from mis.interpreter.frontend.files import FilePolicy
from mis.grammar.format import format_text
from mis.lsp import convert
from mis.lsp.actions import code_actions
from mis.lsp.analysis import Analysis, analyse
from mis.lsp.complete import complete
from mis.lsp.document import adopt
from mis.lsp.hover import hover
from mis.lsp.incremental import IncrementalParser
from mis.lsp.navigate import RenameError, definition, prepare_rename, references, rename
from mis.lsp.outline import folds, outline, semantic_tokens
from mis.lsp.positions import LineIndex, Pos

DEBOUNCE = 0.15
TRIGGER_CHARACTERS = [" ", "(", "[", ","]
F = TypeVar("F", bound=Callable[..., Any])


class RequestFailed(JsonRpcException):
    """LSP's RequestFailed: the request was valid but cannot be carried out (a rename)."""

    CODE = -32803


@dataclass
class _State:
    """What the server keeps of one open document."""

    analysis: Analysis | None = None
    version: int | None = None  # the version `analysis` is of
    pending: asyncio.Future | None = None  # an analysis under way
    pending_version: int | None = None
    task: asyncio.Task | None = None  # the debounced diagnostics of the last change
    last_change: float = -1e9
    parser: IncrementalParser = field(default_factory=IncrementalParser)
    lines: LineIndex | None = None  # of the last text positions were asked about


class MisLanguageServer(LanguageServer):
    def __init__(self) -> None:
        super().__init__("mis", __version__, text_document_sync_kind=lsp.TextDocumentSyncKind.Incremental)
        self.states: dict[str, _State] = {}
        self.debounce = DEBOUNCE
        self.overrides: tuple[str, ...] = ()  # `mis.overrides`: the `--set PATH=VALUE` every check applies

    # -- documents
    def state(self, uri: str) -> _State:
        return self.states.setdefault(uri, _State())

    def lines(self, uri: str, text: str) -> LineIndex:
        """Positions in the encoding negotiated with the client (UTF-16 unless it chose another),
        made once per version of the text (the requests about one version share them)."""
        encoding = self.workspace.position_encoding
        encoding = getattr(encoding, "value", encoding) or "utf-16"
        st = self.state(uri)
        if st.lines is None or st.lines.encoding != encoding or st.lines.text != text:
            st.lines = LineIndex(text, encoding)
        return st.lines

    async def analysis(self, uri: str) -> tuple[Analysis, LineIndex]:
        """The analysis of the document's current version (made now if there is none)."""
        doc = self.workspace.get_text_document(uri)
        text, version = doc.source, doc.version
        st = self.state(uri)
        if st.analysis is not None and st.version == version and st.analysis.text == text:
            return st.analysis, self.lines(uri, text)
        if st.pending is not None and st.pending_version == version:
            found = await asyncio.shield(st.pending)
            if found.text == text:
                return found, self.lines(uri, text)
        policy = self.policy(uri)
        future = asyncio.ensure_future(asyncio.to_thread(analyse, text, _path(uri), st.parser, policy,
                                                         self.overrides))
        st.pending, st.pending_version = future, version
        found = await asyncio.shield(future)
        if st.pending is future:
            st.pending = None
        if st.version is None or version is None or version >= st.version:  # never go back to an older one
            st.analysis, st.version = found, version
        return found, self.lines(uri, text)

    def policy(self, uri: str) -> FilePolicy:
        """The files a document may name: inside the workspace folders, if the document is in
        one of them; none otherwise (interpreter/frontend/files.py)."""
        folders = [_file_path(f.uri) for f in self.workspace.folders.values()]
        if self.workspace.root_uri:
            folders.append(_file_path(self.workspace.root_uri))
        return FilePolicy.for_workspace(_file_path(uri), [f for f in folders if f])

    def changed(self, uri: str, immediately: bool = False) -> None:
        """Schedule the diagnostics of a document that has just changed."""
        st = self.state(uri)
        loop = asyncio.get_running_loop()
        now = loop.time()
        delay = 0.0 if immediately or now - st.last_change > self.debounce else self.debounce
        st.last_change = now
        if st.task is not None:
            st.task.cancel()
        st.task = loop.create_task(self.publish(uri, delay))

    async def publish(self, uri: str, delay: float) -> None:
        try:
            if delay:
                await asyncio.sleep(delay)
            doc = self.workspace.get_text_document(uri)
            version = doc.version
            found, lines = await self.analysis(uri)
            if self.workspace.get_text_document(uri).version != version or uri not in self.states:
                return  # a newer change has its own task
            diagnostics = [convert.diagnostic(d, lines) for d in found.diagnostics]
            self.text_document_publish_diagnostics(
                lsp.PublishDiagnosticsParams(uri=uri, version=version, diagnostics=diagnostics)
            )
            await asyncio.to_thread(lambda: found.index)  # ready for completion and hover
        except asyncio.CancelledError:
            raise
        except Exception:  # a bug in mis: say so in the client's log, keep serving
            self.log_error("diagnostics", traceback.format_exc())

    def set_overrides(self, value: object) -> None:
        """The client's `mis.overrides` (a list of `PATH=VALUE`, as `mis check --set`); every open
        document is checked again with them."""
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            return
        if tuple(value) == self.overrides:
            return
        self.overrides = tuple(value)
        for uri, st in self.states.items():
            st.analysis, st.version = None, None
            self.changed(uri, immediately=True)

    def closed(self, uri: str) -> None:
        st = self.states.pop(uri, None)
        if st is not None and st.task is not None:
            st.task.cancel()
        self.text_document_publish_diagnostics(lsp.PublishDiagnosticsParams(uri=uri, diagnostics=[]))

    def log_error(self, where: str, text: str) -> None:
        self.window_log_message(
            lsp.LogMessageParams(
                type=lsp.MessageType.Error, message=f"mis: internal error in {where}: {text}"
            )
        )

    def markdown(self) -> bool:
        caps = self.client_capabilities.text_document
        formats = (
            caps.completion.completion_item.documentation_format
            if caps and caps.completion and caps.completion.completion_item
            else None
        )
        return bool(formats) and lsp.MarkupKind.Markdown in formats

    def hover_markdown(self) -> bool:
        caps = self.client_capabilities.text_document
        formats = caps.hover.content_format if caps and caps.hover else None
        return formats is None or lsp.MarkupKind.Markdown in formats


def _path(uri: str) -> str:
    parsed = urlparse(uri)
    return unquote(parsed.path) if parsed.scheme == "file" else uri


def _file_path(uri: str) -> str | None:
    """The local path of a `file:` URI (None for `untitled:` and other schemes)."""
    parsed = urlparse(uri)
    return unquote(parsed.path) if parsed.scheme == "file" and parsed.path else None


def _guarded(default: Any = None) -> Callable[[F], F]:
    """Answer `default` (and log the traceback to the client) if a handler fails: one bug must
    not take the server down, and the user's editor keeps working."""

    def wrap(fn: F) -> F:
        @wraps(fn)
        async def run(ls: MisLanguageServer, params: Any) -> Any:
            try:
                return await fn(ls, params)
            except JsonRpcException:
                raise
            except Exception:
                ls.log_error(fn.__name__, traceback.format_exc())
                return default

        return run  # type: ignore[return-value]

    return wrap


# The features, each registered by `feature` in _FEATURES (filled once, as this module is imported)
# and given to each server by make_server: pygls's decorator needs the server object, and the
# features are module-level functions so that each stands alone.
_FEATURES: list[tuple[str, Any, Callable[..., Any]]] = []


def feature(name: str, options: Any = None) -> Callable[[F], F]:
    """Register `fn` as the handler of the LSP method `name` (with its server options)."""

    def register(fn: F) -> F:
        _FEATURES.append((name, options, fn))
        return fn

    return register


@feature(lsp.INITIALIZE)
def initialize(ls: MisLanguageServer, params: lsp.InitializeParams) -> None:
    adopt(ls.workspace)  # LSP's line breaks, no reads from the disk (lsp/document.py)
    options = params.initialization_options
    if isinstance(options, dict) and isinstance(options.get("debounce_ms"), (int, float)):
        ls.debounce = max(0.0, float(options["debounce_ms"]) / 1000.0)
    if isinstance(options, dict) and "overrides" in options:
        ls.overrides = tuple(v for v in options["overrides"] or () if isinstance(v, str))


@feature(lsp.WORKSPACE_DID_CHANGE_CONFIGURATION)
def did_change_configuration(ls: MisLanguageServer, params: lsp.DidChangeConfigurationParams) -> None:
    """`{"mis": {"overrides": [...]}}` (or `{"mis.overrides": [...]}`): the overrides of every check."""
    settings = params.settings if isinstance(params.settings, dict) else {}
    mis = settings.get("mis") if isinstance(settings.get("mis"), dict) else {}
    if "overrides" in mis:
        ls.set_overrides(mis["overrides"])
    elif "mis.overrides" in settings:
        ls.set_overrides(settings["mis.overrides"])


@feature(lsp.TEXT_DOCUMENT_DID_OPEN)
def did_open(ls: MisLanguageServer, params: lsp.DidOpenTextDocumentParams) -> None:
    ls.changed(params.text_document.uri, immediately=True)


@feature(lsp.TEXT_DOCUMENT_DID_CHANGE)
def did_change(ls: MisLanguageServer, params: lsp.DidChangeTextDocumentParams) -> None:
    ls.changed(params.text_document.uri)


@feature(lsp.TEXT_DOCUMENT_DID_CLOSE)
def did_close(ls: MisLanguageServer, params: lsp.DidCloseTextDocumentParams) -> None:
    ls.closed(params.text_document.uri)


@feature(
    lsp.TEXT_DOCUMENT_COMPLETION, lsp.CompletionOptions(trigger_characters=TRIGGER_CHARACTERS)
)
@_guarded(None)
async def completion(ls: MisLanguageServer, params: lsp.CompletionParams) -> lsp.CompletionList | None:
    uri = params.text_document.uri
    doc = ls.workspace.get_text_document(uri)
    text = doc.source
    lines = ls.lines(uri, text)
    st = ls.state(uri)
    if st.analysis is None:  # the first request may come before the first analysis
        await ls.analysis(uri)
    index = st.analysis.index if st.analysis is not None else None  # the last one: names change slowly
    offset = lines.offset(Pos(params.position.line, params.position.character))
    items = complete(text, offset, index)
    markdown = ls.markdown()
    return lsp.CompletionList(
        is_incomplete=False, items=[convert.completion(c, lines, markdown) for c in items]
    )


@feature(lsp.TEXT_DOCUMENT_HOVER)
@_guarded(None)
async def on_hover(ls: MisLanguageServer, params: lsp.HoverParams) -> lsp.Hover | None:
    found, lines = await ls.analysis(params.text_document.uri)
    h = hover(found, lines.offset(Pos(params.position.line, params.position.character)))
    if h is None:
        return None
    kind = lsp.MarkupKind.Markdown if ls.hover_markdown() else lsp.MarkupKind.PlainText
    return lsp.Hover(
        contents=lsp.MarkupContent(kind=kind, value=h.markdown), range=convert.range_(lines, h.span)
    )


@feature(lsp.TEXT_DOCUMENT_DEFINITION)
@_guarded([])
async def on_definition(ls: MisLanguageServer, params: lsp.DefinitionParams) -> list[lsp.Location]:
    uri = params.text_document.uri
    found, lines = await ls.analysis(uri)
    spans = definition(found.index, lines.offset(Pos(params.position.line, params.position.character)))
    return [lsp.Location(uri=uri, range=convert.range_(lines, s)) for s in spans]


@feature(lsp.TEXT_DOCUMENT_REFERENCES)
@_guarded([])
async def on_references(ls: MisLanguageServer, params: lsp.ReferenceParams) -> list[lsp.Location]:
    uri = params.text_document.uri
    found, lines = await ls.analysis(uri)
    spans = references(
        found.index,
        lines.offset(Pos(params.position.line, params.position.character)),
        params.context.include_declaration,
    )
    return [lsp.Location(uri=uri, range=convert.range_(lines, s)) for s in spans]


@feature(lsp.TEXT_DOCUMENT_PREPARE_RENAME)
@_guarded(None)
async def on_prepare_rename(ls: MisLanguageServer, params: lsp.PrepareRenameParams):
    found, lines = await ls.analysis(params.text_document.uri)
    try:
        span, name = prepare_rename(
            found.index, lines.offset(Pos(params.position.line, params.position.character))
        )
    except RenameError as e:
        raise RequestFailed(str(e)) from None
    return lsp.PrepareRenamePlaceholder(range=convert.range_(lines, span), placeholder=name)


@feature(lsp.TEXT_DOCUMENT_RENAME)
@_guarded(None)
async def on_rename(ls: MisLanguageServer, params: lsp.RenameParams) -> lsp.WorkspaceEdit | None:
    uri = params.text_document.uri
    found, lines = await ls.analysis(uri)
    try:
        edits = rename(
            found.index,
            lines.offset(Pos(params.position.line, params.position.character)),
            params.new_name,
        )
    except RenameError as e:
        raise RequestFailed(str(e)) from None
    return lsp.WorkspaceEdit(changes={uri: [convert.edit(s, t, lines) for s, t in edits]})


@feature(lsp.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
@_guarded([])
async def on_symbols(ls: MisLanguageServer, params: lsp.DocumentSymbolParams) -> list[lsp.DocumentSymbol]:
    found, lines = await ls.analysis(params.text_document.uri)
    return [convert.symbol(o, lines) for o in outline(found.document)]


@feature(lsp.TEXT_DOCUMENT_FOLDING_RANGE)
@_guarded([])
async def on_folding(ls: MisLanguageServer, params: lsp.FoldingRangeParams) -> list[lsp.FoldingRange]:
    doc = ls.workspace.get_text_document(params.text_document.uri)
    lines = ls.lines(params.text_document.uri, doc.source)
    return [convert.folding(f, lines) for f in folds(doc.source)]


@feature(lsp.TEXT_DOCUMENT_SEMANTIC_TOKENS_FULL, convert.LEGEND)
@_guarded(lsp.SemanticTokens(data=[]))
async def on_semantic_tokens(ls: MisLanguageServer, params: lsp.SemanticTokensParams) -> lsp.SemanticTokens:
    found, lines = await ls.analysis(params.text_document.uri)
    return convert.semantic_tokens(semantic_tokens(found), lines)


@feature(
    lsp.TEXT_DOCUMENT_CODE_ACTION, lsp.CodeActionOptions(code_action_kinds=[lsp.CodeActionKind.QuickFix])
)
@_guarded([])
async def on_code_action(ls: MisLanguageServer, params: lsp.CodeActionParams) -> list[lsp.CodeAction]:
    uri = params.text_document.uri
    found, lines = await ls.analysis(uri)
    start = lines.offset(Pos(params.range.start.line, params.range.start.character))
    end = lines.offset(Pos(params.range.end.line, params.range.end.character))
    out = []
    for a in code_actions(found, start, end):
        diags = [convert.diagnostic(a.diagnostic, lines)] if a.diagnostic is not None else None
        out.append(
            lsp.CodeAction(
                title=a.title,
                kind=lsp.CodeActionKind.QuickFix,
                diagnostics=diags,
                is_preferred=a.preferred or None,
                edit=lsp.WorkspaceEdit(changes={uri: [convert.edit(s, t, lines) for s, t in a.edits]}),
            )
        )
    return out


@feature(lsp.TEXT_DOCUMENT_FORMATTING)
@_guarded([])
async def on_formatting(ls: MisLanguageServer, params: lsp.DocumentFormattingParams) -> list[lsp.TextEdit]:
    doc = ls.workspace.get_text_document(params.text_document.uri)
    text = doc.source
    new = await asyncio.to_thread(format_text, text)
    if new == text:
        return []
    lines = ls.lines(params.text_document.uri, text)
    end = lines.position_of_offset(len(text))
    return [
        lsp.TextEdit(
            range=lsp.Range(start=lsp.Position(line=0, character=0), end=convert.position(end)),
            new_text=new,
        )
    ]


def make_server() -> MisLanguageServer:
    """A server with every feature registered."""
    server = MisLanguageServer()
    for name, options, fn in _FEATURES:
        server.feature(name, options)(fn)
    return server


def serve(tcp: int | None = None, host: str = "127.0.0.1") -> None:
    """Run the server on stdio, or on a TCP port (for debugging)."""
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr, format="mis lsp: %(levelname)s %(message)s")
    server = make_server()
    if tcp is not None:
        server.start_tcp(host, tcp)
    else:
        server.start_io()


if __name__ == "__main__":
    serve()
