"""`--set PATH=VALUE`: a scenario field overridden from the command line (issue 15).

An override is applied to the text: the statement PATH names is replaced by `key VALUE` in the
block of the item PATH names (or added at the end of that block), `mc1.at` / `mc1.after`
replace the event's timing, and the edited text is then parsed, lowered and checked as a file
is. So an override gets exactly the diagnostics of the same edit made in the file; those that
fall in the override's text are positioned in it (`--set:N:COL`, N the N-th override), the
others are mapped back to the file's own lines.

PATH is a `let` by its name (`--set dv_mc=38 m/s` replaces its value), an event or declaration by
name (`mc1`, `loi`), or a declaration by its kind and
name (`spacecraft.rae_b`), or an item by its keyword when the file has one of that kind
(`mission`, `terminate`); then statement keys as written in the file (`target.r_ca`), a
statement picked by its first argument where several share a key (`engine.midcourse.isp`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from mis.grammar.diagnostics import Diagnostic, Fix, Source, Span, did_you_mean
from mis.grammar.syntax import Block, Document, Item, Name, Statement, parse

TIMING_KEYS = ("at", "after")


@dataclass(frozen=True)
class _Edit:
    """One splice of the text: [start, end) replaced by text of `new_len` characters, of which
    the override `index`'s value begins at `value_at` (an offset in the edited text)."""

    start: int
    end: int
    new_len: int
    index: int
    value_at: int
    value_col: int  # the value's column (0-based) in the override's line
    key_col: int = 0  # the column of the path's last key, which the edit writes before the value


@dataclass
class Applied:
    """The edited text, the overrides as a Source of their own (line N: the N-th `--set`), and
    the diagnostics found before any parse of the edited text (a bad path)."""

    text: str
    original: Source
    overrides: Source
    diagnostics: list[Diagnostic] = field(default_factory=list)
    edits: list[_Edit] = field(default_factory=list)

    def origin(self, diag: Diagnostic) -> tuple[Diagnostic, bool]:
        """The diagnostic positioned where it was made: (in the file, False) or (in the
        overrides, True)."""
        if diag.span is None:
            return diag, False
        start, in_set = self._back(diag.span.start)
        end, end_set = self._back(max(diag.span.end, diag.span.start))
        if in_set is not None and end_set != in_set:
            end = (in_set, len(self._set_line(in_set)))
        elif in_set is None and end_set is not None:
            end = start
        span = self._span(start, end, in_set)
        fixes = tuple(f for f in diag.fixes if in_set is None and self._back(f.span.start)[1] is None)
        fixes = tuple(Fix(f.title, self._span(self._back(f.span.start), self._back(f.span.end), None), f.replacement)
                      for f in fixes)
        return replace(diag, span=span, fixes=fixes), in_set is not None

    def _set_line(self, index: int) -> str:
        return self.overrides.line_text(index + 1)

    def _back(self, offset: int):
        """An offset of the edited text -> (offset in the file, None) or ((override, column), index)."""
        for e in reversed(self.edits):
            if offset < e.start:
                continue
            if offset >= e.start + e.new_len:
                offset -= e.new_len - (e.end - e.start)
                continue
            line = self._set_line(e.index)
            key_len = line.index("=") - e.key_col
            if offset >= e.value_at:
                col = e.value_col + (offset - e.value_at)
            else:  # in the key the edit wrote: the path's last key
                col = e.key_col + min(max(offset - (e.value_at - 1 - key_len), 0), key_len)
            return (e.index, min(max(col, 0), len(line))), e.index
        return offset, None

    def _span(self, start, end, in_set: int | None) -> Span:
        if in_set is not None:
            (_, c0), (_, c1) = start, end
            base = sum(len(self.overrides.line_text(i + 1)) + 1 for i in range(in_set))
            return Span(in_set + 1, c0 + 1, in_set + 1, max(c1, c0) + 1, base + c0, base + max(c1, c0))
        return _position(self.original.text, start, max(start, end))


def _position(text: str, start: int, end: int) -> Span:
    def line_col(o: int) -> tuple[int, int]:
        o = min(max(o, 0), len(text))
        line = text.count("\n", 0, o) + 1
        return line, o - (text.rfind("\n", 0, o) + 1) + 1

    (l0, c0), (l1, c1) = line_col(start), line_col(end)
    return Span(l0, c0, l1, c1, start, end)


def split(spec: str) -> tuple[str, str] | None:
    """`PATH=VALUE` -> (PATH, VALUE), or None if there is no `=`."""
    if "=" not in spec:
        return None
    path, value = spec.split("=", 1)
    return path.strip(), value.strip()


def apply(source: Source, specs: list[str]) -> Applied:
    """The text of `source` with the overrides `specs` (each `PATH=VALUE`) applied in order."""
    overrides = Source("\n".join(s.replace("\n", " ") for s in specs), "--set")
    out = Applied(source.text, source, overrides)
    for index in range(len(specs)):
        problem = _apply_one(out, index, overrides.line_text(index + 1))
        if problem is not None:
            out.diagnostics.append(problem)
    return out


def _whole(out: Applied, index: int, message: str, hints: tuple[str, ...] = (), upto: int | None = None) -> Diagnostic:
    line = out.overrides.line_text(index + 1)
    end = len(line) if upto is None else upto
    base = sum(len(out.overrides.line_text(i + 1)) + 1 for i in range(index))
    return Diagnostic(message, Span(index + 1, 1, index + 1, end + 1, base, base + end), code="bad-override",
                      hints=hints)


def _apply_one(out: Applied, index: int, line: str) -> Diagnostic | None:
    parts = split(line)
    if parts is None:
        return _whole(out, index, f"an override is PATH=VALUE, got '{line}'",
                      ("for example: --set mc1.at='injection + 10 h'",))
    path, value = parts
    segments = path.split(".")
    if not path or any(not s for s in segments):
        return _whole(out, index, f"bad override path '{path}'", ("a path is NAME.key[.key...], e.g. mc1.law",),
                      upto=len(line.split("=", 1)[0]))
    doc = parse(out.text)
    item, rest = _item(doc, segments)
    if item is None:
        message, hint = rest
        return _whole(out, index, message, (hint,), upto=len(line.split("=", 1)[0]))
    if not value:
        return _whole(out, index, f"the override of '{path}' has no value", ("write PATH=VALUE, VALUE in .mis syntax",))
    value_col = line.index("=") + 1 + (len(line.split("=", 1)[1]) - len(line.split("=", 1)[1].lstrip()))
    if item.category == "let" and not rest and item.value is not None:  # `let NAME = VALUE`: its value
        at, end = item.value.span.start, item.value.span.end
        _splice(out, index, at, end, value, at, value_col)
        return None
    if not rest:
        return _whole(out, index, f"'{path}' names the item, not one of its fields",
                      (f"name a field: {path}.KEY",), upto=len(line.split("=", 1)[0]))
    if item.category == "event" and len(rest) == 1 and rest[0] in TIMING_KEYS:
        new = f"{rest[0]} {value}"
        if item.timing is not None:
            at, end, lead = item.timing.span.start, item.timing.span.end, ""
        else:
            anchor = item.name_span or item.keyword_span
            at, end, lead = anchor.end, anchor.end, " "
        _splice(out, index, at, end, lead + new, at + len(lead) + len(rest[0]) + 1, value_col)
        return None
    return _statement(out, index, item, rest, value, value_col, path)


def _statement(out: Applied, index: int, item: Item, rest: list[str], value: str, value_col: int,
               path: str) -> Diagnostic | None:
    block: Block | None = item.block
    holder_end = item.span.end
    while True:
        key = rest[0]
        statements = [s for s in (block.statements if block else ()) if s.key == key]
        if len(rest) > 1 and len(statements) > 1 or (statements and len(rest) > 1 and _first_name(statements[0]) == rest[1]):
            chosen = [s for s in statements if _first_name(s) == rest[1]]
            if not chosen:
                names = [n for n in (_first_name(s) for s in statements) if n]
                return _whole(out, index, f"several '{key}' in '{_prefix(path, rest)}': pick one by name",
                              tuple(f"{_prefix(path, rest)}.{key}.{n}.{'.'.join(rest[1:])}"
                                    for n in names), upto=len(path))
            statements, rest = chosen, [rest[0], *rest[2:]]
        if len(rest) == 1 and len(statements) > 1:
            names = [n for n in (_first_name(s) for s in statements) if n]
            return _whole(out, index, f"several '{key}' in '{_prefix(path, rest)}': pick one by name",
                          tuple(f"{path}.{n}" for n in names), upto=len(path))
        if len(rest) == 1:
            break
        if not statements:
            keys = sorted({s.key for s in (block.statements if block else ())})
            guess = did_you_mean(key, keys)
            where = _prefix(path, rest)
            hints = (f"did you mean '{guess}'?",) if guess else ((f"'{where}' has: {', '.join(keys)}",) if keys else ())
            return _whole(out, index, f"'{where}' has no '{key}' block", hints, upto=len(path))
        if len(statements) > 1:
            return _whole(out, index, f"several '{key}' in '{_prefix(path, rest)}'", (), upto=len(path))
        holder_end, block, rest = statements[0].span.end, statements[0].block, rest[1:]
    key = rest[0]
    new = f"{key} {value}"
    if statements:
        s = statements[-1]
        _splice(out, index, s.span.start, s.span.end, new, s.span.start + len(key) + 1, value_col)
    elif block is not None:
        at = block.span.end - 1
        _splice(out, index, at, at, f"\n{new}\n", at + 1 + len(key) + 1, value_col)
    else:
        _splice(out, index, holder_end, holder_end, f" {{\n{new}\n}}", holder_end + 3 + len(key) + 1, value_col)
    return None


def _prefix(path: str, rest: list[str]) -> str:
    """The part of `path` before the keys `rest` still to walk."""
    segments = path.split(".")
    return ".".join(segments[:len(segments) - len(rest)])


def _first_name(s: Statement) -> str | None:
    if s.args and isinstance(s.args[0], Name):
        return s.args[0].name
    return None


def _splice(out: Applied, index: int, start: int, end: int, new: str, value_at: int, value_col: int) -> None:
    out.text = out.text[:start] + new + out.text[end:]
    path = out.overrides.line_text(index + 1).split("=", 1)[0]
    key_col = len(path.rstrip()) - len(path.rstrip().rsplit(".", 1)[-1])
    out.edits.append(_Edit(start, end, len(new), index, value_at, value_col, key_col))


def _item(doc: Document, segments: list[str]) -> tuple[Item, list[str]] | tuple[None, tuple[str, str]]:
    """The item the path starts with and the rest of the path, or None and (message, hint)."""
    head = segments[0]
    named = [i for i in doc.items if i.name == head and i.category != "declaration"]
    if len(named) == 1:
        return named[0], segments[1:]
    kind = [i for i in doc.items if i.keyword == head]
    if kind:
        if len(segments) > 1:
            by_name = [i for i in kind if i.name == segments[1]]
            if len(by_name) == 1:
                return by_name[0], segments[2:]
        if len(kind) == 1:
            only = kind[0]
            keys = {s.key for s in (only.block.statements if only.block else ())}
            if len(segments) > 2 and only.name and segments[1] not in keys and did_you_mean(segments[1], [only.name]):
                return None, (f"no {head} '{segments[1]}' in the file", f"did you mean '{head}.{only.name}'?")
            return only, segments[1:]
        names = [i.name for i in kind if i.name]
        guess = did_you_mean(segments[1], names) if len(segments) > 1 else None
        hint = f"did you mean '{head}.{guess}'?" if guess else f"the file's {head}s: {', '.join(names)}"
        return None, (f"no {head} '{segments[1] if len(segments) > 1 else ''}' in the file", hint)
    decls = [i for i in doc.items if i.name == head]
    if len(decls) == 1:
        return decls[0], segments[1:]
    names = sorted({i.name for i in doc.items if i.name and i.category != "declaration"}
                   | {f"{i.keyword}.{i.name}" if i.name else i.keyword for i in doc.items if i.category == "declaration"}
                   | {i.keyword for i in doc.items if not i.name})
    guess = did_you_mean(head, names) or did_you_mean(head, [n.split(".")[-1] for n in names])
    if guess and guess not in names:
        guess = next(n for n in names if n.split(".")[-1] == guess)
    hint = f"did you mean '{guess}'?" if guess else f"the file has: {', '.join(names)}"
    return None, (f"no event or declaration '{head}' in the file", hint)
