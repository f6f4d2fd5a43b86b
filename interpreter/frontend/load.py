"""Load a scenario from .mis text or its JSON form: parse, lower, validate, check names.

`load_text` / `load_json` never raise for bad input: they return the scenario (or None) and
every diagnostic found, positioned where the text allows.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, get_args, get_origin

from pydantic import TypeAdapter, ValidationError

from mis.grammar.diagnostics import Diagnostic, Span, has_errors, unknown_name
from mis.interpreter.frontend.lower import ItemMemo, Lowering
from mis.interpreter.frontend.model.base import MisModel, Ref, attach_spans, body_radii, ref_kind
from mis.interpreter.frontend.model.scenario import Scenario
from mis.grammar.syntax import MAX_NESTING, Document, parse
from mis.interpreter.frontend.units import parse_unit
from mis.stdlib.bodies import BODY_NAMES


@dataclass
class Loaded:
    scenario: Scenario | None
    diagnostics: list[Diagnostic] = field(default_factory=list)
    document: Document | None = None

    @property
    def ok(self) -> bool:
        """A scenario without errors: the only kind that is run."""
        return self.scenario is not None and not has_errors(self.diagnostics)


def load_text(text: str, document: Document | None = None, memo: ItemMemo | None = None) -> Loaded:
    """`document`, when given, is `text` already parsed (the language server's incremental
    parse, lsp/incremental.py), so that it is not parsed again; `memo` (the language server's,
    of the file's last version) spares lowering and validating the items that did not change."""
    if not text.strip():
        return Loaded(None, [Diagnostic("the file is empty; a scenario starts with mission \"TITLE\" { epoch ... }",
                                        Span(1, 1, 1, 1), code="empty")])
    doc = document if document is not None else parse(text)
    lowering = Lowering(memo)
    data = lowering.document(doc)
    diags = doc.diagnostics + lowering.diagnostics
    scenario = _validate(data, _Where(lowering.spans, lowering.failed, lowering.units), diags, memo)
    diags.sort(key=lambda d: (d.span.line, d.span.column) if d.span else (0, 0))
    return Loaded(scenario, _dedupe(diags), doc)


def load_json(text: str) -> Loaded:
    deep = _too_deep_json(text)
    if deep is not None:
        return Loaded(None, [Diagnostic(f"nesting deeper than {MAX_NESTING} levels", deep, code="json")])
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        return Loaded(None, [Diagnostic(f"invalid JSON: {e.msg}", Span(e.lineno, e.colno, e.lineno, e.colno + 1),
                                        code="json")])
    if not isinstance(data, dict):
        return Loaded(None, [Diagnostic("a JSON scenario is an object", None, code="json")])
    diags: list[Diagnostic] = []
    scenario = _validate(data, _Where({}, set(), {}), diags)
    return Loaded(scenario, diags)


_JSON_SCAN = re.compile(r'"(?:[^"\\]|\\.)*"|[\[{]|[\]}]')


def _too_deep_json(text: str) -> Span | None:
    """Where JSON nests more than MAX_NESTING levels (the text's own limit), found by a scan:
    json.loads and the validation after it recurse, and would overflow the stack."""
    depth = 0
    for m in _JSON_SCAN.finditer(text):
        c = m.group()[0]
        if c in "[{":
            depth += 1
            if depth > MAX_NESTING:
                line = text.count("\n", 0, m.start()) + 1
                column = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1
                return Span(line, column, line, column + 1, m.start(), m.start() + 1)
        elif c in "]}":
            depth -= 1
    return None


def _dedupe(diags: list[Diagnostic]) -> list[Diagnostic]:
    seen, out = set(), []
    for d in diags:
        key = (d.message, d.span)
        if key not in seen:
            seen.add(key)
            out.append(d)
    return out


@dataclass
class _Where:
    """What the lowering recorded about paths: spans, refused values, units written."""

    spans: dict[tuple, Span]
    failed: set[tuple]
    units: dict[tuple, str]


_TAGS = ("kind", "plugin", "representation")


def _path(loc: tuple, data: Any) -> tuple:
    """A pydantic error location as a path into the data: union tags dropped."""
    path: list = []
    node = data
    for elem in loc:
        if isinstance(node, dict) and elem not in node and any(node.get(t) == elem for t in _TAGS):
            continue  # the tag pydantic adds for a discriminated-union member
        path.append(elem)
        node = node.get(elem) if isinstance(node, dict) else node[elem] \
            if isinstance(node, list) and isinstance(elem, int) and elem < len(node) else None
    return tuple(path)


def _kept_spans(spans: dict[tuple, Span], data: dict, kept: dict, moved: dict[str, dict[int, int]],
                ) -> dict[tuple, Span]:
    """The spans at the paths of the scenario built from the items kept: an item's spans are
    renumbered where items before it were left out, and go with it where it was left out; the
    spans inside a list validated as a whole are not kept."""
    whole = {k for k, v in data.items() if isinstance(v, list) and kept.get(k) is v}
    if not moved and not whole:
        return spans
    out: dict[tuple, Span] = {}
    for path, span in spans.items():
        if not _is_item_path(path, data):
            out[path] = span
        elif path[0] in moved:
            i = moved[path[0]].get(path[1])
            if i is not None:
                out[(path[0], i) + path[2:]] = span
        elif path[0] not in whole:
            out[path] = span
    return out


def _validate_item(name: str, i: int, item: Any, where: _Where, context: dict, memo: ItemMemo | None,
                   ) -> tuple[Any, list[Diagnostic]]:
    """The model of item `i` of the list `name` (None if invalid) and its diagnostics."""
    key = (name, i)
    found = memo.validated.get(key, item) if memo is not None else None
    if found is not None:
        return found[1], found[2]
    diags: list[Diagnostic] = []
    try:
        model = _item_adapter(name).validate_python(item, context=context)
    except ValidationError as e:
        _report(e, key, item, where, diags)
        model = None
    if memo is not None:
        memo.validated.put(key, (item, model, diags))
    return model, diags


@lru_cache(maxsize=None)
def _item_adapter(field: str) -> TypeAdapter:
    """The validator of one item of a list field of the scenario (built once: building it is most
    of the cost of a check)."""
    return TypeAdapter(get_args(Scenario.model_fields[field].annotation)[0])


def _validate(data: dict, where: _Where, diags: list[Diagnostic], memo: ItemMemo | None = None) -> Scenario | None:
    """Validate item by item (each event, station, ...), report every error, and build the
    scenario from the items that are valid, so that the rest of the file (names, times) is
    still checked and the model is usable by the language server. An item is validated once:
    the scenario is built from the items' models; `memo` has those of the items unchanged since
    the last version (interpreter/frontend/lower.py)."""
    kept: dict[str, Any] = {}
    dropped: dict[str, set[str]] = {}  # names of the items left out, so references to them stay quiet
    moved: dict[str, dict[int, int]] = {}  # list -> index of each item kept, where some were left out
    placed: set[int] = set()  # the models whose spans are those of the last version (memo)
    context = {"radii": body_radii(data.get("bodies"))}  # a radius given as an altitude (model/base.py)
    if memo is not None:
        memo.radii_are(context["radii"])
    for name, value in data.items():
        info = Scenario.model_fields.get(name)
        if info is None or not isinstance(value, list) or get_origin(info.annotation) is not list:
            kept[name] = value
            continue
        good: list[Any] = []
        index: dict[int, int] = {}
        for i, item in enumerate(value):
            model, found = _validate_item(name, i, item, where, context, memo)
            diags.extend(found)
            if model is None:
                _note_names(name, item, dropped)
                continue
            index[i] = len(good)
            if memo is not None and memo.same_place(model, (name, len(good))):
                placed.add(id(model))
            good.append(model)
        kept[name] = good
        if len(good) < len(value):
            moved[name] = index
    spans = _kept_spans(where.spans, data, kept, moved)
    try:
        scenario = Scenario.model_validate(kept, context=context)
    except ValidationError as e:
        _report(e, (), kept, where, diags)
        # check the rest of the file against a stand-in header; the result is never `ok`
        kept["mission"] = {"title": "(invalid mission)", "epoch": {"iso": "2000-01-01T12:00:00", "scale": "TDB"}}
        try:
            scenario = Scenario.model_validate(kept, context=context)
        except ValidationError:
            return None
        spans = {k: v for k, v in spans.items() if k[:1] != ("mission",)}
    attach_spans(scenario, (), spans, frozenset(placed))
    diags.extend(check_names(scenario, dropped, memo, frozenset(placed)))
    return scenario


_ITEM_KINDS = {"events": "event", "stations": "station", "sensors": "sensor", "stars": "star",
               "spacecraft": "spacecraft", "worlds": "world"}
_PARTS = {"engines": "engine", "motors": "motor", "probes": "probe"}


def _note_names(collection: str, item: Any, dropped: dict[str, set[str]]) -> None:
    """The names an invalid item (and, for a spacecraft, its parts) would have declared."""
    kind = _ITEM_KINDS.get(collection)
    if kind is None or not isinstance(item, dict):
        return
    if isinstance(item.get("name"), str):
        dropped.setdefault(kind, set()).add(item["name"])
    for key, part in _PARTS.items():
        for p in item.get(key) or []:
            if isinstance(p, dict) and isinstance(p.get("name"), str):
                dropped.setdefault(part, set()).add(p["name"])


def _is_item_path(path: tuple, data: dict) -> bool:
    return len(path) >= 2 and isinstance(path[1], int) and isinstance(data.get(path[0]), list)


def _report(e: ValidationError, prefix: tuple, data: Any, where: _Where, diags: list[Diagnostic]) -> None:
    for err in e.errors():
        path = prefix + _path(tuple(err["loc"]), data)
        d = _from_pydantic(err, path, where)
        if d is not None:
            diags.append(d)


def _locate(path: tuple, spans: dict[tuple, Span]) -> Span | None:
    for i in range(len(path), -1, -1):
        if path[:i] in spans:
            return spans[path[:i]]
    return None


def _from_pydantic(err: dict[str, Any], path: tuple, where: _Where) -> Diagnostic | None:
    for i in range(len(path) + 1):
        if path[:i] in where.failed:
            return None  # the lowering has already said what is wrong here
    kind = err["type"]
    if kind == "value_error" and any(f[:len(path)] == path for f in where.failed):
        return None  # a validator of a block some of whose fields the lowering has refused (and dropped)
    span = _locate(path, where.spans)
    field_name = next((str(x) for x in reversed(path) if isinstance(x, str)), "")
    if kind == "missing":
        msg = f"missing '{field_name}'" + (f" in {_describe_path(path[:-1])}" if len(path) > 1 else "")
    elif kind == "extra_forbidden":
        msg = f"unknown key '{field_name}'" + (f" in {_describe_path(path[:-1])}" if len(path) > 1 else "")
    elif kind in _LIMITS:
        op, key = _LIMITS[kind]
        msg = f"'{field_name}' must be {op} {_limit_text(err.get('ctx', {}).get(key), where.units.get(path))}"
    elif kind == "value_error":
        msg = str(err["msg"]).removeprefix("Value error, ")
    else:
        msg = f"'{field_name}': {err['msg'][0].lower()}{err['msg'][1:]}" if field_name else err["msg"]
    return Diagnostic(msg, span, code="invalid")


_LIMITS = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
           "less_than": ("<", "lt"), "less_than_equal": ("<=", "le")}


def _limit_text(limit: Any, unit: str | None) -> str:
    """A bound of a field (in mis units) in the unit the user wrote, e.g. '90 deg'."""
    if not isinstance(limit, (int, float)):
        return str(limit)
    if unit is None or limit == 0:
        return f"{limit:g}"
    return f"{limit / parse_unit(unit).factor:.6g} {unit}"


def _describe_path(path: tuple) -> str:
    return " ".join(str(p) for p in path)


# ---- names -----------------------------------------------------------------------------------------


def namespaces(s: Scenario) -> dict[str, list[str]]:
    """The names each kind of reference can resolve to."""
    return {
        "body": list(BODY_NAMES),
        "station": [x.name for x in s.stations],
        "sensor": [x.name for x in s.sensors],
        "star": [x.name for x in s.stars],
        "spacecraft": [x.name for x in s.spacecraft],
        "vehicle": [*(x.name for x in s.spacecraft), *s.probe_vehicles()],
        "event": [e.name for e in s.events],
        "engine": [e.name for sc in s.spacecraft for e in sc.engines],
        "motor": [m.name for sc in s.spacecraft for m in sc.motors],
        "probe": [p.name for sc in s.spacecraft for p in sc.probes],
        "world": [w.name for w in s.worlds],
    }


def check_names(s: Scenario, dropped: dict[str, set[str]] | None = None, memo: ItemMemo | None = None,
                placed: frozenset[int] = frozenset()) -> list[Diagnostic]:
    """Unknown references (with "did you mean") and duplicate names, anywhere in the model; the
    names in `dropped` (of items reported invalid already) count as known. With `memo`, an item
    at the same place as in the last version (`placed`) has the last version's unknown names
    when the names are the same."""
    spaces = namespaces(s)
    for kind, names in (dropped or {}).items():
        spaces[kind] = [*spaces.get(kind, []), *sorted(names)]
    diags: list[Diagnostic] = []
    reuse = None
    if memo is not None:
        items = {id(x) for name in type(s).model_fields if isinstance(v := getattr(s, name), list)
                 for x in v if isinstance(x, MisModel)}
        reuse = _Reuse(memo, items, placed, spaces == memo.names)
        memo.names = spaces
    _walk_refs(s, spaces, diags, reuse=reuse)
    for kind in ("station", "sensor", "star", "spacecraft", "event", "world"):
        items = {"station": s.stations, "sensor": s.sensors, "star": s.stars, "spacecraft": s.spacecraft,
                 "event": s.events, "world": s.worlds}[kind]
        seen: dict[str, MisModel] = {}
        for x in items:
            if x.name in seen:
                diags.append(Diagnostic(f"duplicate {kind} name '{x.name}'", x.span_of("name"), code="duplicate",
                                        hints=(_first_at(seen[x.name]),) if seen[x.name].span_of() else ()))
            else:
                seen[x.name] = x
    diags.extend(_probe_schedules(s))
    diags.extend(_retro_law_engines(s))
    diags.extend(_verify_engines(s))
    if len(s.spacecraft) > 1:
        for e in s.events:
            if e.vehicle is None:
                diags.append(Diagnostic(f"event '{e.name}' must name its vehicle: there are several spacecraft",
                                        e.span_of("name"), code="ambiguous"))
    return diags


def _probe_schedules(s: Scenario) -> list[Diagnostic]:
    """A schedule of a probe that no `probe_release` releases would never be processed."""
    released = {e.probe for e in s.events if e.kind == "probe_release"}
    probes = s.probe_vehicles()
    out = []
    for sched in s.schedules:
        if sched.vehicle in probes and probes[sched.vehicle][0] not in released:
            out.append(Diagnostic(
                f"schedule '{sched.name}' measures probe '{sched.vehicle}', which no probe_release releases",
                sched.span_of("vehicle"), code="unreleased-probe",
                hints=(f"add `probe_release NAME at TIME {{ probe {probes[sched.vehicle][0]} }}`",)))
    return out


def _retro_law_engines(s: Scenario) -> list[Diagnostic]:
    """A law that sizes a solid retro (a `motor` parameter: VTE, MTF, VTI, VAD; MAESTRO §3.1.6)
    needs the mass left after the midcourse, hence the midcourse engine's isp, and the motor's
    own isp and propellant (its total impulse). No other mission's value stands in."""
    out = []
    for e in s.events:
        motor = getattr(e.law, "motor", None) if e.kind == "midcourse" else None
        if motor is None:
            continue
        law = e.law.plugin
        if e.engine is None:
            out.append(Diagnostic(
                f"law {law} sizes the retro from the mass left after the midcourse, which needs the "
                f"midcourse engine's isp: midcourse '{e.name}' names no `engine`", e.law.span_of("plugin")
                or e.span_of("law") or e.span_of("name"), code="missing-isp",
                hints=("add `engine NAME` to the midcourse (an engine of the spacecraft, with its isp)",)))
        sc = s.vehicle(e.vehicle)
        m = next((mo for mo in (sc.motors if sc else []) if mo.name == motor), None)
        if m is not None and (m.isp is None or m.propellant is None):
            missing = " and ".join(k for k in ("isp", "propellant") if getattr(m, k) is None)
            out.append(Diagnostic(
                f"law {law} needs the solid motor '{motor}' with isp and propellant (a fixed total impulse); "
                f"it has no {missing}", m.span_of("name") or e.law.span_of("motor"), code="missing-isp"))
    return out


def _verify_engines(s: Scenario) -> list[Diagnostic]:
    """A burn verification flies the burn finitely (MAESTRO §2.1): it needs the event's engine with
    a flow or thrust profile (an isp alone gives no burn time)."""
    out = []
    for e in s.events:
        if getattr(e, "verify", None) is None:
            continue
        sc = s.vehicle(e.vehicle)
        engine = next((en for en in (sc.engines if sc else []) if en.name == e.engine), None)
        if e.engine is None or (engine is not None and engine.flow is None and engine.thrust is None):
            what = (f"{e.kind} '{e.name}' names no `engine`" if e.engine is None
                    else f"engine '{e.engine}' has no `flow` or `thrust` profile")
            out.append(Diagnostic(
                f"a burn verification flies the burn with its engine's thrust and flow: {what}",
                e.span_of("verify") or e.span_of("name"), code="verify-engine",
                hints=("give the event `engine NAME`, an engine with `flow` or `thrust` "
                       "(e.g. `flow 0.02404 kg/s -> 0.01202 kg/s over 900 s`)",)))
    return out


def _first_at(node: MisModel) -> str:
    span = node.span_of()
    return f"the first is on line {span.line}" if span else ""


@lru_cache(maxsize=None)
def _ref_fields(cls: type[MisModel]) -> tuple[tuple[str, str | None], ...]:
    """Each field of a model class with the kind of name it refers to (None: not a reference)."""
    return tuple((name, ref_kind(info.annotation) or next((m.kind for m in info.metadata if isinstance(m, Ref)), None))
                 for name, info in cls.model_fields.items())


@dataclass
class _Reuse:
    """For `_walk_refs`: the items' models (their diagnostics are kept in the memo) and those at
    the same place as in the last version, whose diagnostics are the memo's when the names are."""

    memo: ItemMemo
    items: set[int]
    placed: frozenset[int]
    same_names: bool


def _walk_refs(node: Any, spaces: dict[str, list[str]], diags: list[Diagnostic],
               known: dict[str, set[str]] | None = None, reuse: _Reuse | None = None) -> None:
    known = known if known is not None else {k: set(v) for k, v in spaces.items()}
    if reuse is not None and isinstance(node, MisModel) and id(node) in reuse.items:
        key = (id(node),)
        found = reuse.memo.refs.get(key, node) if reuse.same_names and id(node) in reuse.placed else None
        if found is None:
            mine: list[Diagnostic] = []
            _walk_refs(node, spaces, mine, known)
            found = reuse.memo.refs.put(key, (node, mine))
        diags.extend(found[1])
        return
    if isinstance(node, MisModel):
        for name, kind in _ref_fields(type(node)):
            value = getattr(node, name)
            if kind is not None and value is not None:
                values = value if isinstance(value, (list, tuple)) else [value]
                for v in values:
                    if isinstance(v, str) and v not in known[kind]:
                        diags.append(unknown_name(kind, v, spaces[kind], node.span_of(name), code="unknown-name"))
            if isinstance(value, (MisModel, list, tuple)):
                _walk_refs(value, spaces, diags, known, reuse)
    elif isinstance(node, (list, tuple)):
        for item in node:
            _walk_refs(item, spaces, diags, known, reuse)
