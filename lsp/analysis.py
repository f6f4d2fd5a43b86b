"""One analysis of one version of a file: the checked scenario (exactly what `mis check`
reports), its syntax tree and the index of its names and facts. Every request about that
version is answered from it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from mis.grammar.diagnostics import Diagnostic, Source, Span
from mis.interpreter.frontend.files import FilePolicy
from mis.grammar.syntax import Document, parse
from mis.interpreter.frontend.graph import EventGraph
from mis.interpreter.frontend.model.scenario import Scenario
from mis.interpreter.frontend.session import Checked, check_text, with_overrides
from mis.lsp.incremental import IncrementalParser
from mis.lsp.index import Index, build


@dataclass
class Analysis:
    text: str
    path: str
    checked: Checked
    document: Document
    _index: Index | None = field(default=None, repr=False)
    overridden: Checked | None = None  # the check with the client's `mis.overrides` (`--set`), if any

    @property
    def index(self) -> Index:
        """The names and facts of the file, made on first use (diagnostics do not need them)."""
        if self._index is None:
            self._index = build(self.document)
        return self._index

    @property
    def diagnostics(self) -> list[Diagnostic]:
        """`mis check`'s; with overrides, `mis check --set ...`'s: those made in an override's text
        are shown at the top of the file, naming the override."""
        if self.overridden is None:
            return self.checked.diagnostics
        out = []
        for d, where in self.overridden.place(self.overridden.diagnostics):
            if where is self.overridden.source:
                out.append(d)
                continue
            spec = where.line_text(d.span.line) if d.span is not None else ""
            column = f":{d.span.column}" if d.span is not None else ""
            out.append(replace(d, message=f"in the override --set '{spec}'{column}: {d.message}",
                               span=Span(1, 1, 1, 1, 0, 0), fixes=()))
        return out

    @property
    def scenario(self) -> Scenario | None:
        return self.checked.loaded.scenario

    @property
    def graph(self) -> EventGraph | None:
        return self.checked.graph

    @property
    def t0(self) -> float | None:
        """T0 (ET), when the mission header is valid: the loader checks the rest of a file with
        a broken header against a stand-in header, which has no source spans."""
        s = self.scenario
        if s is None or s.mission.span_of() is None:
            return None
        return s.mission.epoch.et


def analyse(text: str, path: str = "<input>", parser: IncrementalParser | None = None,
            policy: FilePolicy | None = None, overrides: Sequence[str] = ()) -> Analysis:
    """The analysis of a text, through `mis check`'s pipeline (`session.check_text`); with
    `parser` (the file's incremental parser) the unchanged parts of the last version are not
    parsed, lowered or validated again; the files it names are read under `policy` (default:
    the text's folder tree, as `mis check`)."""
    if parser is None:
        checked, document = check_text(text, path, policy=policy), None
    else:
        with parser.lock:  # one version at a time through the file's cache and memo
            document = parser.parse(text)
            checked = check_text(text, path, policy=policy, document=document, memo=parser.memo)
    if document is None:
        document = checked.loaded.document if checked.loaded.document is not None else parse(text)
    overridden = None
    if overrides and not path.endswith(".json"):  # the navigation stays the file's own
        overridden = with_overrides(Source(text, path), list(overrides), policy=policy)
    return Analysis(text, path, checked, document, overridden=overridden)
