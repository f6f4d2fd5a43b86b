"""The syntax tree read with the model's types: what every name, key and value of a file is.

One walk over a parsed `Document` (it works on the partial trees of broken files too) gives
- the *symbols*: every definition and reference of a named thing (events, stations,
  spacecraft, sensors, stars, worlds, engines, motors, probes, schedules, bodies), for go to
  definition, references, rename and completion;
- the *facts*: what a piece of text is (an item keyword, a statement key and its field, a
  plugin name, one of a field's choices, a quantity of a dimension, a time expression...),
  for hover and semantic tokens.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any

from mis.grammar import syntax as st
from mis.grammar.diagnostics import Span
from mis.interpreter.frontend.lower import _field_by_key
from mis.interpreter.frontend.model.base import MisModel
from mis.interpreter.frontend.model.scenario import Engine, Motor, Probe
from mis.interpreter.frontend.model.targeting import TIME_QUANTITIES, Control, Cost, Goal
from mis.interpreter.frontend.model.types import GEOMETRIC_EVENTS
from mis.lsp.model_info import (
    Expected,
    KeyInfo,
    choices_of,
    discriminator,
    expected,
    item_class,
    key_info,
    member,
    plugin_of,
)

# declarations whose name defines a symbol of this kind
DECLARED = {
    "spacecraft": "spacecraft",
    "station": "station",
    "sensor": "sensor",
    "star": "star",
    "world": "world",
}
# statement models whose `name` defines a symbol (inside a spacecraft block)
NAMED_PARTS: dict[type, str] = {Engine: "engine", Motor: "motor", Probe: "probe"}
RENAMABLE = {
    "let",
    "event",
    "station",
    "spacecraft",
    "sensor",
    "star",
    "world",
    "engine",
    "motor",
    "probe",
    "schedule",
}
DURATION = Expected("quantity", dim="duration")


@dataclass(frozen=True, slots=True)
class Symbol:
    """One occurrence of a name: its kind, and whether it is where the thing is defined."""

    kind: str
    name: str
    span: Span
    definition: bool
    implicit: bool = False  # an unnamed event, named by its keyword (`terminate`)


@dataclass(frozen=True, slots=True)
class Fact:
    """What a stretch of text is. `what` is one of: item, key, keyword, plugin, choice, ref,
    def, quantity, unit, time, t0, call, epoch."""

    span: Span
    what: str
    node: Any = None  # the syntax node (Item, Statement, Quantity, a time expression, ...)
    cls: type[MisModel] | None = None  # the class of the block (item, key) or the member chosen (plugin)
    key: KeyInfo | None = None
    expected: Expected | None = None
    event: str | None = None  # for the time of an event: the event's name
    symbol: Symbol | None = None


@dataclass
class Index:
    symbols: list[Symbol] = field(default_factory=list)
    facts: list[Fact] = field(default_factory=list)
    classes: list[tuple[Span, type[MisModel]]] = field(
        default_factory=list
    )  # items and statements read as models
    _starts: list[int] = field(default_factory=list, repr=False)

    def finish(self) -> Index:
        self._resolve_vehicles()
        self.symbols.sort(key=lambda s: s.span.start)
        self.facts.sort(key=lambda f: (f.span.start, -f.span.end))
        self._starts = [f.span.start for f in self.facts]
        return self

    def _resolve_vehicles(self) -> None:
        """A `vehicle` reference (a schedule's) names a spacecraft or a probe: it becomes a reference
        of the kind defined under that name, for go to definition, references and rename."""
        defined = {(s.kind, s.name) for s in self.symbols if s.definition}

        def kind_of(sym: Symbol) -> Symbol:
            if sym.kind != "vehicle":
                return sym
            for kind in ("spacecraft", "probe"):
                if (kind, sym.name) in defined:
                    return replace(sym, kind=kind)
            return sym

        self.symbols = [kind_of(s) for s in self.symbols]
        self.facts = [replace(f, symbol=kind_of(f.symbol)) if f.symbol is not None else f for f in self.facts]

    # -- lookups
    def facts_at(self, offset: int) -> list[Fact]:
        """The facts whose span holds `offset`, innermost first."""
        hi = bisect.bisect_right(self._starts, offset)
        found = [
            f
            for f in self.facts[:hi]
            if f.span.start <= offset < f.span.end or (f.span.start == f.span.end == offset)
        ]
        return sorted(found, key=lambda f: (f.span.end - f.span.start, -f.span.start))

    def symbol_at(self, offset: int) -> Symbol | None:
        """The symbol under the cursor (the cursor may also sit just after its last character)."""
        for s in self.symbols:
            if s.span.start <= offset <= s.span.end:
                return s
            if s.span.start > offset:
                break
        return None

    def occurrences(self, kind: str, name: str) -> list[Symbol]:
        return [s for s in self.symbols if s.kind == kind and s.name == name]

    def definitions(self, kind: str, name: str) -> list[Symbol]:
        return [s for s in self.occurrences(kind, name) if s.definition]

    def names(self, kind: str) -> list[str]:
        """The names defined of a kind, in file order, each once."""
        out: dict[str, None] = {}
        for s in self.symbols:
            if s.kind == kind and s.definition:
                out.setdefault(s.name)
        return list(out)

    def class_at(self, span: Span) -> type[MisModel] | None:
        """The model class of the item or statement with exactly this span."""
        for s, cls in self.classes:
            if (s.line, s.column, s.end_line, s.end_column) == (
                span.line,
                span.column,
                span.end_line,
                span.end_column,
            ):
                return cls
        return None

    def definition_of(self, kind: str, name: str) -> Symbol | None:
        found = self.definitions(kind, name)
        return found[0] if found else None


def build(doc: st.Document) -> Index:
    """The index of a parsed document."""
    walker = _Walker({i.name: i for i in doc.items if i.category == "let" and i.name is not None})
    for item in doc.items:
        walker.item(item)
    return walker.index.finish()


class _Walker:
    def __init__(self, lets: dict[str, st.Item] | None = None) -> None:
        self.index = Index()
        self.unnamed: dict[str, int] = {}
        self.lets = lets or {}  # `let` items by name: a use of one hovers as its value

    # -- recording
    def fact(self, span: Span | None, what: str, node: Any = None, **kw: Any) -> None:
        if span is not None:
            self.index.facts.append(Fact(span, what, node, **kw))

    def symbol(
        self, kind: str, name: str, span: Span | None, definition: bool, implicit: bool = False
    ) -> None:
        if span is None:
            return
        sym = Symbol(kind, name, span, definition, implicit)
        self.index.symbols.append(sym)
        self.fact(span, "def" if definition else "ref", None, symbol=sym)

    # -- items
    def item(self, item: st.Item) -> None:
        if item.category == "let":  # `let h = 100 km`: its hover is the value (lsp/hover.py)
            self.fact(item.keyword_span, "keyword")
            if item.name_span is not None:
                self.fact(item.name_span, "let", item)
                self.index.symbols.append(Symbol("let", item.name, item.name_span, True))
            self.value(item.value, Expected("any"))
            return
        cls = item_class(item.keyword)
        self.fact(item.keyword_span, "item", item, cls=cls)
        if cls is not None:
            self.index.classes.append((item.span, cls))
        if item.category == "declaration":
            self._declaration(item, cls)
        elif item.category == "schedule":
            self._schedule(item)
        else:
            self._event(item)
        if item.block is not None:
            self.block(cls, item.block.statements)

    def _declaration(self, item: st.Item, cls: type[MisModel] | None) -> None:
        if item.name is None or item.name_span is None:
            return
        kind = DECLARED.get(item.keyword)
        if kind is not None:
            self.symbol(kind, item.name, item.name_span, True)
        elif cls is not None and cls.positional and cls.positional[0] != "title":  # `body Moon { ... }`
            self.value(st.Name(item.name, item.name_span), expected(cls, cls.positional[0]))

    def _schedule(self, item: st.Item) -> None:
        if item.name is not None:
            self.symbol("schedule", item.name, item.name_span, True)
        t = item.timing
        if t is None:
            return
        if t.keyword == "cadence":
            self.time(t.start)
            self.time(t.stop)
            self.value(t.step, DURATION)
            return
        self._keyword(t.span, "at")
        for x in t.expr.items if isinstance(t.expr, st.ListValue) else [t.expr]:
            self.time(x)

    def _event(self, item: st.Item) -> None:
        if item.name is not None:
            name = item.name
            self.symbol("event", name, item.name_span, True)
        else:  # named by its kind, as the lowering names it: terminate, predict_2, ...
            self.unnamed[item.keyword] = self.unnamed.get(item.keyword, 0) + 1
            n = self.unnamed[item.keyword]
            name = item.keyword if n == 1 else f"{item.keyword}_{n}"
            self.index.symbols.append(Symbol("event", name, item.keyword_span, True, implicit=True))
        if item.timing is not None:
            self._keyword(item.timing.span, item.timing.keyword)
            self.time(item.timing.expr, event=name)

    def _keyword(self, span: Span, word: str) -> None:
        self.fact(
            Span(
                span.line, span.column, span.line, span.column + len(word), span.start, span.start + len(word)
            ),
            "keyword",
        )

    # -- blocks
    def block(self, cls: type[MisModel] | None, statements: Iterable[st.Statement]) -> None:
        for s in statements:
            self.statement(cls, s)

    def statement(self, cls: type[MisModel] | None, s: st.Statement) -> None:
        ki = key_info(cls, s.key) if cls is not None else None
        self.fact(s.key_span, "key", s, cls=cls, key=ki)
        if ki is None:
            self._untyped(s)
            return
        exp = ki.expected
        if ki.plugin is not None:
            sub = plugins_model(ki)
            self.index.classes.append((s.span, sub))
            self.fact(s.key_span, "plugin", s, cls=sub, key=ki)
            self._model_args(sub, [st.Name(s.key, s.key_span), *s.args], s.block, skip_first=True)
            return
        models_exp = exp if exp.kind == "model" else exp.item if exp.kind == "list" and exp.item else None
        if models_exp is not None and models_exp.models:
            self._model_statement(s, ki, models_exp)
            return
        first = s.args[0] if s.args else None
        alt = ki.cls.altitudes.get(ki.field or "")
        if alt is not None and isinstance(first, st.Name) and first.name == "altitude":
            # `r_ca altitude 100 km`: the word is the altitude's field (model/base.py Altitude)
            self.fact(first.span, "key", s, cls=ki.cls, key=KeyInfo(first.name, ki.cls, alt.field))
            for a in s.args[1:]:
                self.value(a, expected(ki.cls, alt.field))
            return
        value = exp
        for a in s.args:
            if isinstance(a, st.KeywordArg):
                self.fact(a.keyword_span, "keyword")
                self.value(a.value, DURATION if a.keyword == "over" else Expected("any"))
            else:
                self.value(a, value)
                value = Expected("any")  # a plain field takes one value
        if s.block is None:
            return
        if exp.kind != "covariance":
            self.block(None, s.block.statements)
            return
        for inner in s.block.statements:  # sigma_r, sigma_v, correlation
            self.fact(inner.key_span, "key", inner)
            dim = {"sigma_r": "length", "sigma_v": "velocity"}.get(inner.key)
            for a in inner.args:
                self.value(a, Expected("quantity", dim=dim) if dim else Expected("list"))

    def _model_statement(self, s: st.Statement, ki: KeyInfo, models_exp: Expected) -> None:
        """A statement whose value is a model (`state cartesian ... { }`, `engine main { }`)."""
        first = s.args[0] if s.args and isinstance(s.args[0], st.Name) else None
        sub = member(models_exp, first.name if first else None)
        skip = False
        if discriminator(models_exp.models) is not None and first is not None:
            plugin = sub is not None and plugin_of(sub) is not None
            choices = Expected("choice", choices=tuple(choices_of(models_exp.models)))
            self.fact(first.span, "plugin" if plugin else "choice", s, cls=sub, key=ki, expected=choices)
            skip = True
        if sub is None:
            self._untyped(s)
            return
        self.index.classes.append((s.span, sub))
        if sub in (Control, Cost) or issubclass(sub, Goal):
            self._targeting(s, sub)
            return
        self._model_args(sub, list(s.args), s.block, skip_first=skip)

    def _targeting(self, s: st.Statement, sub: type[MisModel]) -> None:
        """`vary tli.dv.x guess ...`, `achieve apoapsis(Earth) at tli == ...`, `minimize ... at loi`
        (interpreter/frontend/model/targeting.py): the events and bodies they name, the quantity."""
        for a in s.args:
            v = a.value if isinstance(a, st.KeywordArg) else a
            if isinstance(a, st.KeywordArg):
                self.fact(a.keyword_span, "keyword")
            if isinstance(v, st.Compare) and isinstance(v.left, st.Name):
                self.symbol("event", v.left.name, v.left.span, False)
                self.value(v.right, Expected("any"))
            elif isinstance(v, st.Attr):  # tli.dv.x: the event is its first part
                n = len(v.obj)
                self.symbol("event", v.obj, Span(v.span.line, v.span.column, v.span.line, v.span.column + n,
                                                 v.span.start, v.span.start + n), False)
            elif isinstance(v, st.Call):
                self.fact(v.name_span, "target_quantity", v)
                ref = "event" if v.name in TIME_QUANTITIES else "body"
                for x in v.args:
                    self.value(x, Expected("ref", ref=ref))
            elif isinstance(v, st.Name) and isinstance(a, st.KeywordArg):
                self.symbol("event", v.name, v.span, False)
            elif isinstance(v, st.Name) and a is s.args[0]:
                self.fact(v.span, "target_quantity", v)
            elif isinstance(v, st.Name) and v.name in ("guess", "perturb", "max_step", "bounds", "tol"):
                field_ = {"bounds": "lower"}.get(v.name, v.name)
                self.fact(v.span, "key", s, cls=sub, key=KeyInfo(v.name, sub, field_))
            else:
                self.value(v, Expected("any"))

    def _model_args(
        self, sub: type[MisModel], args: list[st.Arg], block: st.Block | None, skip_first: bool
    ) -> None:
        positional = [a for a in args if not isinstance(a, st.KeywordArg)]
        for i, a in enumerate(positional):
            if skip_first and i == 0:
                continue
            name = sub.positional[i] if i < len(sub.positional) else None
            if name is None:
                self.value(a, Expected("any"))
                continue
            if name == "name" and sub in NAMED_PARTS and isinstance(a, st.Name):
                self.symbol(NAMED_PARTS[sub], a.name, a.span, True)
                continue
            self.value(a, expected(sub, name))
        for a in args:
            if isinstance(a, st.KeywordArg):
                self.fact(a.keyword_span, "keyword")
                name = _field_by_key(sub, a.keyword)
                self.value(a.value, expected(sub, name) if name else Expected("any"))
        if block is not None:
            self.block(sub, block.statements)

    def _untyped(self, s: st.Statement) -> None:
        for a in s.args:
            if isinstance(a, st.KeywordArg):
                self.fact(a.keyword_span, "keyword")
                self.value(a.value, Expected("any"))
            else:
                self.value(a, Expected("any"))
        if s.block is not None:
            self.block(None, s.block.statements)

    # -- values
    def value(self, v: Any, exp: Expected) -> None:
        if v is None:
            return
        k = exp.kind
        if k == "time":
            self.time(v)
        elif isinstance(v, st.Neg):
            self.value(v.operand, exp)
        elif isinstance(v, st.Quantity):
            self.fact(v.span, "quantity", v, expected=exp if exp.dim else None)
            self.fact(v.unit_span, "unit", v)
            if isinstance(v.magnitude, st.ListValue):
                for x in v.magnitude.items:
                    self.value(x, Expected("any"))
        elif isinstance(v, st.Name):
            if v.name in self.lets and k not in ("ref", "choice", "bool"):
                self._let_use(v)
            elif k == "ref" and exp.ref:
                self.symbol(exp.ref, v.name, v.span, False)
            elif k in ("choice", "bool"):
                self.fact(v.span, "choice", v, expected=exp)
            elif k == "condition":
                self.fact(v.span, "choice", v, expected=Expected("choice", choices=("dv", "miss")))
        elif isinstance(v, st.ListValue):
            item = exp.item if exp.kind == "list" and exp.item else Expected("any")
            if exp.kind == "list" and exp.dim:
                item = Expected("quantity", dim=exp.dim)
            if exp.kind == "profile":
                return
            for x in v.items:
                self.value(x, item)
        elif isinstance(v, st.Epoch):
            self.fact(v.span, "epoch", v)
        elif isinstance(v, st.Call):
            self.fact(v.name_span, "call", v)
            if k == "covariance" and v.name == "diag":
                for i, a in enumerate(v.args):
                    self.value(a, Expected("quantity", dim="length" if i < 3 else "velocity"))
            elif k == "profile" and v.name == "table":
                for row in v.args:
                    if isinstance(row, st.ListValue) and len(row.items) == 2:
                        self.value(row.items[0], DURATION)
                        self.value(row.items[1], Expected("quantity", dim=exp.dim))
            else:
                for a in v.args:
                    self.value(a, Expected("any"))
        elif isinstance(v, st.Ramp):
            inner = Expected("quantity", dim=exp.dim) if k == "profile" else Expected("any")
            self.value(v.start, inner)
            self.value(v.end, inner)
        elif isinstance(v, st.Compare):
            left = v.left
            self.value(left, exp)
            dim = {"dv": "velocity", "miss": "length"}.get(left.name) if isinstance(left, st.Name) else None
            self.value(v.right, Expected("quantity", dim=dim) if dim else Expected("any"))
        elif isinstance(v, st.BinOp):
            self.value(v.left, exp)
            self.value(v.right, exp)
        elif isinstance(v, list):
            for x in v:
                self.value(x, exp)

    def _let_use(self, v: st.Name) -> None:
        """A use of a `let` name: hovers as its value, goes to (and renames with) its definition."""
        self.fact(v.span, "let", self.lets[v.name])
        self.index.symbols.append(Symbol("let", v.name, v.span, False))

    def _condition(self, v: st.When) -> None:
        """`when altitude(Moon) < 120 km`: the quantity, its body, the value of its dimension."""
        self._keyword(v.keyword_span, "when")
        q = v.condition.left
        dim = None
        if isinstance(q, st.Call):
            self.fact(q.name_span, "quantity_name", q)
            for a in q.args:
                if isinstance(a, st.Name):
                    self.symbol("body", a.name, a.span, False)
            dim = quantity_dimension(q.name)
        self.value(v.condition.right, Expected("quantity", dim=dim) if dim else Expected("any"))

    def time(self, v: Any, event: str | None = None) -> None:
        """A time expression: `T0 + 14 h`, an epoch, `mc1 + 2 h`, `periapsis(Moon) - 1 h`."""
        if v is None:
            return
        self.fact(v.span, "time", v, event=event)
        self._time_part(v)

    def _time_part(self, v: Any) -> None:
        if isinstance(v, st.BinOp):
            self._time_part(v.left)
            self.value(v.right, DURATION)
        elif isinstance(v, st.Name):
            if v.name == "T0":
                self.fact(v.span, "t0", v)
            elif v.name in self.lets:
                self._let_use(v)
            else:
                self.symbol("event", v.name, v.span, False)
        elif isinstance(v, st.When):
            self._condition(v)
        elif isinstance(v, st.Call):
            self.fact(v.name_span, "call", v)
            if v.name in GEOMETRIC_EVENTS:
                for a in v.args:
                    if isinstance(a, st.Name):
                        self.symbol("body", a.name, a.span, False)
        elif isinstance(v, st.Epoch):
            self.fact(v.span, "epoch", v)
        elif isinstance(v, st.ListValue):
            for x in v.items:
                self.time(x)


def quantity_dimension(name: str) -> str | None:
    """The dimension of a quantity of stdlib/quantities.py ('ratio' for a plain number), or None."""
    from mis.stdlib import quantities

    q = quantities.QUANTITIES.get(name)
    return q.dimension if q is not None and q.dimension != "ratio" else None


def plugins_model(ki: KeyInfo) -> type[MisModel]:
    from mis.interpreter.frontend import plugins

    assert ki.plugin is not None
    return plugins.params_model(*ki.plugin)
