"""One analysis of one version of a file: the checked scenario (exactly what `mis check`
reports), its syntax tree and the index of its names and facts. Every request about that
version is answered from it."""

from __future__ import annotations

from dataclasses import dataclass, field

from mis.grammar.diagnostics import Diagnostic
from mis.interpreter.frontend.files import FilePolicy
from mis.grammar.syntax import Document, parse
from mis.interpreter.frontend.graph import EventGraph
from mis.interpreter.frontend.model.scenario import Scenario
from mis.interpreter.frontend.session import Checked, check_text
from mis.lsp.incremental import IncrementalParser
from mis.lsp.index import Index, build


@dataclass
class Analysis:
    text: str
    path: str
    checked: Checked
    document: Document
    _index: Index | None = field(default=None, repr=False)

    @property
    def index(self) -> Index:
        """The names and facts of the file, made on first use (diagnostics do not need them)."""
        if self._index is None:
            self._index = build(self.document)
        return self._index

    @property
    def diagnostics(self) -> list[Diagnostic]:
        return self.checked.diagnostics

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
            policy: FilePolicy | None = None) -> Analysis:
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
    return Analysis(text, path, checked, document)
