"""From a file to checked diagnostics or a finished run: the pipeline the CLI, the tests and
the language server share (text -> syntax -> model -> event graph -> runner -> recorders)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from mis.grammar.diagnostics import Diagnostic, Source, has_errors
from mis.grammar.syntax import Document
from mis.interpreter.frontend import gravity_file, guards, physical, targeting_checks
from mis.interpreter.frontend.files import FilePolicy, FileRefused, read_regular
from mis.interpreter.frontend.graph import EventGraph, build
from mis.interpreter.frontend.load import Loaded, load_json, load_text
from mis.interpreter.frontend import tdm_data
from mis.interpreter.frontend.lower import ItemMemo
from mis.interpreter.frontend.opm_state import resolve
from mis.interpreter.frontend.scans import path_problems, scan_items, scans

if TYPE_CHECKING:
    from mis.interpreter.frontend.overrides import Applied


@dataclass
class Checked:
    """A loaded scenario with every diagnostic of the file: syntax, model, names, graph."""

    source: Source
    loaded: Loaded
    graph: EventGraph | None = None
    diagnostics: list[Diagnostic] = field(default_factory=list)
    overrides: Applied | None = None  # the `--set` overrides applied to the text (overrides.py)
    in_overrides: list[Diagnostic] = field(default_factory=list)  # those of `diagnostics` positioned in them

    def place(self, diags: Sequence[Diagnostic]) -> list[tuple[Diagnostic, Source]]:
        """Each diagnostic with the text it is positioned in: the file, or the overrides (a
        diagnostic of a later stage, made on the edited text, is mapped back first)."""
        out = []
        for d in diags:
            if any(d is o for o in self.in_overrides):
                out.append((d, self.overrides.overrides))
            elif self.overrides is not None and not any(d is o for o in self.diagnostics):
                moved, in_set = self.overrides.origin(d)
                out.append((moved, self.overrides.overrides if in_set else self.source))
            else:
                out.append((d, self.source))
        return out

    @property
    def ok(self) -> bool:
        return self.loaded.scenario is not None and not has_errors(self.diagnostics)


def read_source(path: Path) -> tuple[Source | None, list[Diagnostic]]:
    """The text of a scenario file, or a diagnostic saying why it cannot be read (a regular
    file of at most 16 MiB, read without blocking: interpreter/frontend/files.py)."""
    try:
        raw = read_regular(path, str(path), "scenario file")
    except FileRefused as e:
        if e.reason == "missing":
            return None, [Diagnostic(f"no such file: {path}", code="io")]
        if e.reason == "directory":
            return None, [Diagnostic(f"{path} is a directory; give a .mis file", code="io")]
        return None, [Diagnostic(e.message, code="io")]
    if b"\x00" in raw:
        return None, [Diagnostic(f"{path} is a binary file, not a .mis scenario", code="binary")]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        return None, [Diagnostic(f"{path} is not UTF-8 text (byte {e.start})", code="encoding")]
    return Source(text, str(path)), []


def check_text(text: str, path: str = "<input>", json_form: bool = False, allow: Sequence[str | Path] = (),
               policy: FilePolicy | None = None, *, document: Document | None = None,
               memo: ItemMemo | None = None) -> Checked:
    """The diagnostics of a scenario's text; `path` is its file, whose folder the files the
    scenario names (`state opm "x.opm"`) are relative to (for `<input>`: the current directory),
    and which, with the folders `allow`, are the folders they may be read from (or `policy`).
    `document` is the .mis text already parsed, if it is, and `memo` what the lowering made of
    its last version (`load_text`: the language server's)."""
    source = Source(text, path)
    return finish(source, load_json(text) if json_form else load_text(text, document, memo),
                  policy or FilePolicy.for_scenario(path, allow))


def finish(source: Source, loaded: Loaded, policy: FilePolicy | None = None) -> Checked:
    """The steps after loading: the files the scenario names are read (interpreter/frontend/opm_state.py)
    under `policy` (default: the scenario's folder tree), then the event graph is built."""
    diags = list(loaded.diagnostics)
    graph = None
    if loaded.scenario is not None:
        policy = policy or FilePolicy.for_scenario(source.path)
        scenario, found = resolve(loaded.scenario, policy)
        scenario, tracking = tdm_data.resolve(scenario, policy)  # `measure NAME { file "x.tdm" }`
        found = [*found, *tracking]
        found = [*found, *gravity_file.resolve(scenario, policy)]
        if found or scenario is not loaded.scenario:
            loaded = Loaded(scenario, [*loaded.diagnostics, *found], loaded.document)
            diags.extend(found)
        diags.extend(physical.check(scenario))
        diags.extend(targeting_checks.check(scenario))
        graph = build(scenario, scenario.mission.epoch.et)
        written = loaded.document is not None and any(i.keyword == "initial" for i in loaded.document.items)
        # an initial event the file has but that was refused is reported where it is wrong, not as missing
        diags.extend(d for d in graph.diagnostics if not (written and d.code == "no-initial"))
        diags.extend(guards.check(scenario, graph))  # the predicted costs (interpreter/frontend/guards.py)
        if loaded.document is not None and scan_items(loaded.document) and not has_errors(diags):
            found_scans, scan_diags = scans(loaded.document, source, [e.name for e in scenario.events])
            diags.extend(scan_diags)
            diags.extend(d for scan in found_scans for d in path_problems(scan, source))
    diags.sort(key=lambda d: (d.span.line, d.span.column) if d.span else (0, 0))
    return Checked(source, loaded, graph, diags)


def check_file(path: Path, allow: Sequence[str | Path] = (), overrides: Sequence[str] = ()) -> Checked:
    """`check_text` of a file; the files it names are read from its folder tree and `allow`;
    `overrides` (`PATH=VALUE`, `mis run --set`) are applied to its text first (`with_overrides`)."""
    source, diags = read_source(path)
    if source is None:
        return Checked(Source("", str(path)), Loaded(None, diags), None, diags)
    if overrides:
        return with_overrides(source, list(overrides), path.suffix == ".json", allow)
    return check_text(source.text, str(path), json_form=path.suffix == ".json", allow=allow)


def with_overrides(source: Source, specs: list[str], json_form: bool = False,
                   allow: Sequence[str | Path] = (), policy: FilePolicy | None = None) -> Checked:
    """The check of `source` with the overrides `specs` applied to its text (overrides.py): the
    diagnostics of the edited text, each positioned in the file or in the override it comes from."""
    from mis.interpreter.frontend.overrides import apply  # only for `--set` (start-up)

    applied = apply(source, specs)
    if json_form:
        bad = Diagnostic("--set applies to .mis files; edit the JSON form, or run its .mis file",
                         code="bad-override")
        return Checked(source, Loaded(None, [bad]), None, [bad], applied)
    if applied.diagnostics:
        return Checked(source, Loaded(None, applied.diagnostics), None, list(applied.diagnostics), applied,
                       list(applied.diagnostics))
    checked = check_text(applied.text, source.path, allow=allow, policy=policy)
    placed = [applied.origin(d) for d in checked.diagnostics]
    checked.source = source
    checked.overrides = applied
    checked.diagnostics = [d for d, _ in placed]
    checked.in_overrides = [d for d, in_set in placed if in_set]
    return checked


def file_scans(checked: Checked) -> list:
    """The scans of a checked .mis file (scans.py), read from its own text (not the `--set` edit)."""
    from mis.grammar.syntax import parse
    from mis.interpreter.frontend.scans import scans as read_scans

    if checked.loaded.scenario is None or checked.source.path.endswith(".json"):
        return []
    found, _ = read_scans(parse(checked.source.text), checked.source,
                          [e.name for e in checked.loaded.scenario.events])
    return found


def scan_values(checked: Checked, allow: Sequence[str | Path] = (), base: Sequence[str] = (),
                only: str | None = None) -> list[Diagnostic]:
    """Every value of every variable of the file's scans (or of the scan `only`) checked as an
    override after `base` (scans.check_values); positioned at the values in the file."""
    from mis.interpreter.frontend.scans import check_values

    return [d for scan in file_scans(checked) if only in (None, scan.name)
            for d in check_values(scan, checked.source, base, allow)]
