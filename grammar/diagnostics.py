"""One diagnostic type for the parser, the model, the event graph, the plugins and the runner.

The CLI (`mis check`, `mis run`), the JSON output and the language server all render the same
`Diagnostic`; nothing else in the project invents its own error format.

Positions are 1-based lines and 1-based columns counted in code points, as lark reports them;
the language server converts to LSP's 0-based UTF-16 columns at its boundary.
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal

Severity = Literal["error", "warning", "info"]


@dataclass(frozen=True, slots=True)
class Span:
    """A range of source text: [start, end) offsets plus line/column of both ends (1-based)."""

    line: int
    column: int
    end_line: int
    end_column: int
    start: int = 0
    end: int = 0

    def to_json(self) -> dict[str, int]:
        return {
            "line": self.line,
            "column": self.column,
            "end_line": self.end_line,
            "end_column": self.end_column,
        }

    @staticmethod
    def cover(first: Span, last: Span) -> Span:
        return Span(first.line, first.column, last.end_line, last.end_column, first.start, last.end)


@dataclass(frozen=True, slots=True)
class Fix:
    """A text edit that resolves a diagnostic (applied by code actions)."""

    title: str
    span: Span
    replacement: str


@dataclass(frozen=True, slots=True)
class Diagnostic:
    message: str
    span: Span | None = None
    severity: Severity = "error"
    code: str = "error"
    hints: tuple[str, ...] = ()
    fixes: tuple[Fix, ...] = ()

    def to_json(self, path: str | None = None) -> dict[str, object]:
        out: dict[str, object] = {
            "severity": self.severity,
            "code": self.code,
            "message": self.message,
            "hints": list(self.hints),
        }
        if path is not None:
            out["file"] = path
        if self.span is not None:
            out.update(self.span.to_json())
        return out


def did_you_mean(word: str, choices: Iterable[str]) -> str | None:
    """The closest known name to `word`, if one is close enough to be the intended one."""
    pool = sorted(set(choices))
    lowered = {c.lower(): c for c in pool}
    if word.lower() in lowered and lowered[word.lower()] != word:
        return lowered[word.lower()]
    match = difflib.get_close_matches(word, pool, n=1, cutoff=0.6)
    return match[0] if match else None


def unknown_name(kind: str, word: str, choices: Iterable[str], span: Span | None, code: str,
                 where: str | None = None) -> Diagnostic:
    """`unknown <kind> 'word' [in <where>]`, with a "did you mean" hint and fix when a close
    name exists, else the list of known names."""
    pool = list(choices)
    guess = did_you_mean(word, pool)
    head = f"unknown {kind} '{word}'" + (f" in {where}" if where else "")
    if guess is not None:
        fixes = (Fix(f"replace with '{guess}'", span, guess),) if span is not None else ()
        return Diagnostic(f"{head}; did you mean '{guess}'?", span, code=code, fixes=fixes)
    hint = ("known: " + ", ".join(sorted(pool)[:12]) + (" ..." if len(pool) > 12 else ""),) if pool else ()
    return Diagnostic(head, span, code=code, hints=hint)


@dataclass
class Source:
    """A text with a name, able to show the line of a span."""

    text: str
    path: str = "<input>"
    _lines: list[str] = field(default_factory=list, repr=False)

    def line_text(self, line: int) -> str:
        if not self._lines:
            # the parser's lines, which end at '\n' only (splitlines also ends them at \f, \v, U+2028...)
            self._lines = [line.removesuffix("\r") for line in self.text.split("\n")]
        if 1 <= line <= len(self._lines):
            return self._lines[line - 1]
        return ""


def render(diag: Diagnostic, source: Source | None) -> str:
    """`file:line:col: severity: message`, the source line and a caret under the span."""
    path = source.path if source is not None else "<input>"
    if diag.span is None:
        head = f"{path}: {diag.severity}: {diag.message}"
        return "\n".join([head, *(f"  = hint: {h}" for h in diag.hints)])
    span = diag.span
    head = f"{path}:{span.line}:{span.column}: {diag.severity}: {diag.message}"
    lines = [head]
    if source is not None:
        text = source.line_text(span.line)
        if text or span.column == 1:
            expanded = text.expandtabs(1)
            width = span.end_column - span.column if span.end_line == span.line else len(text) - span.column + 1
            width = max(1, width)
            lines.append(f"  {span.line:>4} | {expanded}")
            lines.append("       | " + " " * (span.column - 1) + "^" + "~" * (width - 1))
    lines.extend(f"  = hint: {h}" for h in diag.hints)
    return "\n".join(lines)


def render_all(diags: Sequence[Diagnostic], source: Source | None) -> str:
    return "\n".join(render(d, source) for d in diags)


def to_json_lines(results: Sequence[tuple[str, Sequence[Diagnostic]]]) -> str:
    """The machine-readable form of `mis check --format json`."""
    files = [
        {"file": path, "diagnostics": [d.to_json(path) for d in diags]}
        for path, diags in results
    ]
    errors = sum(1 for _, ds in results for d in ds if d.severity == "error")
    return json.dumps({"files": files, "errors": errors}, indent=2)


# GitHub Actions workflow commands (`::error file=...,line=...::message`), escaped as the
# Actions toolkit does (packages/core/src/command.ts): data `%`, CR, LF; properties also `:`, `,`.
_GITHUB_COMMANDS = {"error": "error", "warning": "warning", "info": "notice"}


def github_escape_data(text: str) -> str:
    return text.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def github_escape_property(text: str) -> str:
    return github_escape_data(text).replace(":", "%3A").replace(",", "%2C")


def to_github_annotation(diag: Diagnostic, path: str, title: str = "mis check") -> str:
    """One diagnostic as a GitHub Actions annotation. The runner drops columns of a span over
    several lines, so those get lines only; GitHub's endColumn is inclusive (the toolkit
    defaults it to the start column), ours is exclusive, hence the - 1."""
    props: list[tuple[str, object]] = [("file", path)]
    if diag.span is not None:
        span = diag.span
        props += [("line", span.line), ("endLine", span.end_line)]
        if span.end_line == span.line:
            props += [("col", span.column), ("endColumn", max(span.column, span.end_column - 1))]
    props.append(("title", title))
    head = ",".join(f"{k}={github_escape_property(str(v))}" for k, v in props)
    message = "\n".join([diag.message, *(f"hint: {h}" for h in diag.hints)])
    return f"::{_GITHUB_COMMANDS[diag.severity]} {head}::{github_escape_data(message)}"


def to_github_lines(results: Sequence[tuple[str, Sequence[Diagnostic]]]) -> str:
    """The form of `mis check --format github`: one annotation per line."""
    return "\n".join(to_github_annotation(d, path) for path, diags in results for d in diags)


def has_errors(diags: Iterable[Diagnostic]) -> bool:
    return any(d.severity == "error" for d in diags)
