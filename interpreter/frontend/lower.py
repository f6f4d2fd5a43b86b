"""Syntax tree -> the scenario model's input (plain dicts and lists in mis units), led by the
model's types, recording the source span of every node and field at its path.

The output is exactly the JSON form of a scenario, so text and JSON are validated by the same
pydantic models. What the lowering checks itself is what only the text can say: which
statement keys a block knows (with "did you mean"), units and their dimensions, the shape
of values; everything else is pydantic's (interpreter/frontend/load.py maps its errors to spans).
"""

from __future__ import annotations

import math
import re
import types
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel

from mis.interpreter.frontend import plugins
from mis.interpreter.frontend.expressions import ExprError, expand, lets_of
from mis.grammar import syntax as st
from mis.grammar.diagnostics import Diagnostic, Span, did_you_mean, unknown_name
from mis.interpreter.frontend.model.base import Dim, Flag, MisModel
from mis.interpreter.frontend.model.scenario import (
    DECLARATIONS,
    EVENT_CLASSES,
    Condition,
    EventBase,
    Schedule,
    Window,
)
from mis.interpreter.frontend.model.targeting import (
    CONTROL_PATHS,
    COSTS,
    TIME_QUANTITIES,
    Control,
    Cost,
    Goal,
    control_dimension,
    goal_dimension,
)
from mis.interpreter.frontend.model.types import CROSSING_OPS, GEOMETRIC_EVENTS, Covariance, Epoch, Profile, TimeSpec
from mis.stdlib import quantities
from mis.interpreter.frontend.units import DIMENSIONS, UnitError, convert, dimension_unit


class _Bad(Exception):
    def __init__(self, message: str, span: Span | None, hints: tuple[str, ...] = (), fixes=()):
        super().__init__(message)
        self.message, self.span, self.hints, self.fixes = message, span, hints, tuple(fixes)


@dataclass(frozen=True, slots=True)
class _Type:
    """A field annotation taken apart: the base type, its metadata, and whether it is optional."""

    base: Any
    dim: str | None
    flag: bool

    @staticmethod
    def of(annotation: Any) -> _Type:
        dim, flag = None, False
        while True:
            origin = get_origin(annotation)
            if origin is Annotated:
                base, *meta = get_args(annotation)
                for m in meta:
                    if isinstance(m, Dim):
                        dim = m.name
                    elif isinstance(m, Flag):
                        flag = True
                annotation = base
                continue
            if origin in (Union, types.UnionType):
                members = [a for a in get_args(annotation) if a is not type(None)]
                if len(members) == 1:
                    annotation = members[0]
                    continue
            return _Type(annotation, dim, flag)

    def models(self) -> list[type[MisModel]]:
        """The model classes this type accepts (one, or the members of a union)."""
        if isinstance(self.base, type) and issubclass(self.base, BaseModel):
            return [self.base]
        if get_origin(self.base) in (Union, types.UnionType):
            out = []
            for a in get_args(self.base):
                t = _Type.of(a)
                out.extend(t.models())
            return out
        return []

    def sequence_item(self) -> Any | None:
        """The item annotation of list[X] / tuple[X, ...], else None."""
        origin = get_origin(self.base)
        if origin is list:
            return get_args(self.base)[0]
        if origin is tuple:
            args = get_args(self.base)
            if len(args) == 2 and args[1] is Ellipsis:
                return args[0]
        return None

    def fixed_tuple(self) -> tuple[Any, ...] | None:
        if get_origin(self.base) is tuple:
            args = get_args(self.base)
            if not (len(args) == 2 and args[1] is Ellipsis):
                return args
        return None


def _field_type(cls: type[MisModel], name: str) -> _Type:
    info = cls.model_fields[name]
    ann = info.annotation
    if info.metadata:
        ann = Annotated[(ann, *info.metadata)]
    return _Type.of(ann)


def _field_by_key(cls: type[MisModel], key: str) -> str | None:
    """The field a statement key (or keyword argument) fills: the field's name or its alias."""
    key = getattr(cls, "statement_keys", {}).get(key, key)
    for name, info in cls.model_fields.items():
        if info.alias == key or (info.alias is None and name == key):
            return name
    return None


def _header_fields(cls: type[MisModel]) -> tuple[str, ...]:
    """Fields written in an item's header rather than as statements (an event's kind, name, time)."""
    return ("kind", "name", "time") if issubclass(cls, EventBase) else ()


def _keys(cls: type[MisModel]) -> list[str]:
    """The statement keys a block of this model accepts."""
    singular = {v: k for k, v in getattr(cls, "statement_keys", {}).items()}
    out = []
    for name, info in cls.model_fields.items():
        if name in cls.positional or name in _header_fields(cls):
            continue
        out.append(singular.get(name, info.alias or name))
    for kind in cls.plugin_lists.values():
        out.extend(plugins.names(kind))
    return out


def _literal_choices(base: Any) -> tuple[Any, ...] | None:
    return get_args(base) if get_origin(base) is Literal else None


def _discriminator(cls: type[MisModel]) -> str | None:
    return cls.positional[0] if cls.positional else None


# ---- values --------------------------------------------------------------------------------------


def _number(v: st.Value) -> float:
    if isinstance(v, st.Number):
        return _finite(v.value, v)
    if isinstance(v, st.Neg):
        return -_number(v.operand)
    raise _Bad(f"expected a number, not {_describe(v)}", _span(v))


def _finite(x: float, v: st.Value) -> float:
    """`x` if it is a finite float: 1e309 reads as infinity, which no quantity of a mission is."""
    if not math.isfinite(x):
        text = getattr(v, "text", None) or "this value"
        if isinstance(v, st.Quantity) and isinstance(v.magnitude, st.Number):
            text = f"{v.magnitude.text} {v.unit}"
        raise _Bad(f"{text} is out of range: a number must be finite (below about 1.8e308 in km, s, kg, rad)",
                   _span(v))
    return x


def _span(v: Any) -> Span | None:
    return getattr(v, "span", None)


def _describe(v: Any) -> str:
    return {
        st.Number: "a number", st.Quantity: "a quantity", st.String: "a string", st.Name: "a name",
        st.Epoch: "an epoch", st.Call: "a call", st.ListValue: "a list", st.BinOp: "an expression",
        st.Neg: "a negative value", st.Compare: "a comparison", st.Ramp: "a ramp", st.Attr: "a body constant",
        st.When: "a condition",
    }.get(type(v), "a value")


def _quantity(v: st.Value, dim: str) -> float:
    """A scalar quantity converted to mis units after checking its dimension."""
    if isinstance(v, st.Neg):
        return -_quantity(v.operand, dim)
    if isinstance(v, st.Quantity) and isinstance(v.magnitude, st.Number):
        _finite(v.magnitude.value, v.magnitude)
        try:
            return _finite(convert(v.magnitude.value, v.unit, dim), v)
        except UnitError as e:
            raise _Bad(str(e), v.unit_span) from None
    if isinstance(v, st.Number):
        example = DIMENSIONS[dim][1]
        raise _Bad(f"missing unit: expected {_a(dim)} {dim.replace('_', ' ')}, e.g. {v.text} {example}", v.span)
    raise _Bad(f"expected {_a(dim)} {dim.replace('_', ' ')} (a number with a unit), not {_describe(v)}", _span(v))


def _vector(v: st.Value, dim: str | None, size: int | None) -> list[float]:
    """A vector `[x, y, z] km` (or a plain `[a, b]` when dim is None)."""
    if dim is not None:
        if not (isinstance(v, st.Quantity) and isinstance(v.magnitude, st.ListValue)):
            if isinstance(v, st.ListValue):
                items = [_quantity(x, dim) for x in v.items]  # [1 km, 2 km, 3 km]
                return _sized(items, size, v)
            raise _Bad(f"expected a vector like [1, 2, 3] {DIMENSIONS[dim][1]}, not {_describe(v)}", _span(v))
        try:
            factor = convert(1.0, v.unit, dim)
        except UnitError as e:
            raise _Bad(str(e), v.unit_span) from None
        return _sized([_finite(_number(x) * factor, x) for x in v.magnitude.items], size, v)
    if not isinstance(v, st.ListValue):
        raise _Bad(f"expected a list, not {_describe(v)}", _span(v))
    return _sized([_number(x) for x in v.items], size, v)


def _sized(items: list, size: int | None, v: st.Value) -> list:
    if size is not None and len(items) != size:
        raise _Bad(f"expected {size} components, got {len(items)}", _span(v))
    return items


def _a(word: str) -> str:
    return "an" if word[:1] in "aeiou" else "a"


def time_spec(v: st.Value, relation: str = "at", spans: dict[tuple, Span] | None = None,
              path: tuple = (), dynamic: bool = True) -> dict[str, Any]:
    """`T0 + 14 h`, an epoch, `mc1 + 2 h`, `periapsis(Moon) - 1 h`, `apoapsis(Earth, 3)`,
    `when altitude(Moon) < 120 km` -> a TimeSpec dict (recording the spans of the event and body
    names in `spans` under `path`). `dynamic`: the time may be an n-th occurrence or a condition
    (an event's own time, a midcourse's `execute`), which the runner locates."""
    spans = {} if spans is None else spans
    offset = 0.0
    while isinstance(v, st.BinOp):
        sign = 1.0 if v.op == "+" else -1.0
        offset += sign * _quantity(v.right, "duration")
        v = v.left
    out: dict[str, Any] = {"relation": relation, "offset": offset}
    if isinstance(v, st.Name):
        if v.name == "T0":
            out["base"] = "T0"
        else:
            out.update(base="event", event=v.name)
            spans[path + ("event",)] = v.span
    elif isinstance(v, st.Epoch):
        out.update(base="epoch", epoch={"iso": v.text, "scale": v.scale or "UTC"})
    elif isinstance(v, st.Call):
        out.update(_geometric(v, spans, path))
    elif isinstance(v, st.When):
        if offset:
            raise _Bad("a condition takes no offset: time another event from it (`after low + 1 h`)", v.span)
        out.update(base="condition", condition=_crossing(v.condition, spans, path + ("condition",)))
    else:
        hint = (("a stopping condition is written `when altitude(Moon) < 120 km`",)
                if isinstance(v, st.Compare) else ())
        raise _Bad(
            "expected a time: T0, an epoch, an event name, a geometric event such as "
            "periapsis(Moon), plus or minus durations, or a condition `when ...`", _span(v), hint)
    if not dynamic and (out.get("count", 1) != 1 or out["base"] == "condition"):
        raise _Bad("an n-th occurrence or a `when` condition is taken as an event's time (at or after) "
                   "and as a midcourse's `execute`, not here", _span(v))
    return out


def _geometric(v: st.Call, spans: dict[tuple, Span], path: tuple) -> dict[str, Any]:
    """`periapsis(Moon)`, `apoapsis(Earth, 3)` (the third), `impact(Mars, 125 km)` (an altitude)."""
    if v.name not in GEOMETRIC_EVENTS:
        raise unknown_as_bad("geometric event", v.name, GEOMETRIC_EVENTS, v.name_span)
    impact = v.name == "impact"
    if not 1 <= len(v.args) <= 2 or not isinstance(v.args[0], st.Name):
        raise _Bad(f"{v.name}(...) takes one body name, e.g. {v.name}(Moon)"
                   + (", and optionally an altitude: impact(Mars, 125 km)" if impact
                      else f", and optionally which occurrence: {v.name}(Moon, 2)"), v.span)
    out: dict[str, Any] = {"base": "geometric", "geometric": v.name, "body": v.args[0].name}
    spans[path + ("body",)] = v.args[0].span
    spans[path + ("geometric",)] = v.name_span
    if len(v.args) == 2 and impact:
        out["altitude"] = _quantity(v.args[1], "length")
    elif len(v.args) == 2:
        n = v.args[1]
        if not (isinstance(n, st.Number) and n.value.is_integer() and n.value >= 1):
            raise _Bad(f"the occurrence of {v.name}({v.args[0].name}, N) is a whole number from 1, e.g. "
                       f"{v.name}({v.args[0].name}, 2) for the second", _span(n))
        out["count"] = int(n.value)
        spans[path + ("count",)] = n.span
    return out


def _crossing(c: st.Compare, spans: dict[tuple, Span], path: tuple) -> dict[str, Any]:
    """`altitude(Moon) < 120 km` -> a Crossing dict, its value checked against the quantity's dimension."""
    q = c.left
    if not (isinstance(q, st.Call) and len(q.args) == 1 and isinstance(q.args[0], st.Name)):
        raise _Bad("a condition compares a quantity of a body with a value, e.g. `when altitude(Moon) < 120 km`"
                   f" (quantities: {', '.join(quantities.names())})", _span(q))
    if q.name not in quantities.QUANTITIES:
        raise unknown_as_bad("quantity", q.name, quantities.names(), q.name_span)
    if c.op not in CROSSING_OPS:
        raise _Bad(f"a condition is crossed with {', '.join(CROSSING_OPS)}, not {c.op}", c.span)
    spans[path + ("quantity",)] = q.name_span
    spans[path + ("body",)] = q.args[0].span
    spans[path + ("value",)] = _span(c.right)
    dim = quantities.QUANTITIES[q.name].dimension
    value = _number(c.right) if dim == "ratio" and isinstance(c.right, (st.Number, st.Neg)) else _quantity(c.right, dim)
    return {"quantity": q.name, "body": q.args[0].name, "op": c.op, "value": value}


def unknown_as_bad(kind: str, word: str, choices: Sequence[str], span: Span | None) -> _Bad:
    d = unknown_name(kind, word, choices, span, code="unknown-name")
    return _Bad(d.message, span, d.hints, d.fixes)


def _profile(args: Sequence[st.Arg], dim: str) -> dict[str, Any]:
    """`5 N`, `a -> b over T`, or `table([t, v], ...)` -> Profile dict."""
    pos = [a for a in args if not isinstance(a, st.KeywordArg)]
    kws = {a.keyword: a for a in args if isinstance(a, st.KeywordArg)}
    if len(pos) != 1:
        raise _Bad("expected one profile: a value, `a -> b over T`, or table([t, v], ...)", _span(args[0]) if args else None)
    v = pos[0]
    if isinstance(v, st.Ramp):
        if "over" not in kws:
            raise _Bad("a ramp needs its duration: `a -> b over T`", v.span)
        return {"times": [0.0, _quantity(kws["over"].value, "duration")],
                "values": [_quantity(v.start, dim), _quantity(v.end, dim)]}
    if isinstance(v, st.Call) and v.name == "table":
        times, values = [], []
        for row in v.args:
            if not (isinstance(row, st.ListValue) and len(row.items) == 2):
                raise _Bad("each table row is [time, value]", _span(row))
            times.append(_quantity(row.items[0], "duration"))
            values.append(_quantity(row.items[1], dim))
        return {"times": times, "values": values}
    return {"times": [0.0], "values": [_quantity(v, dim)]}


def _covariance_call(v: st.Value) -> dict[str, Any]:
    if not (isinstance(v, st.Call) and v.name == "diag"):
        raise _Bad("expected diag(σx, σy, σz, σvx, σvy, σvz) with units, or a block with sigma_r and sigma_v", _span(v))
    if len(v.args) != 6:
        raise _Bad(f"diag(...) takes 6 standard deviations (3 positions, 3 velocities), got {len(v.args)}", v.span)
    dims = ("length",) * 3 + ("velocity",) * 3
    return {"sigma": [_quantity(a, d) for a, d in zip(v.args, dims, strict=True)]}


def _condition(v: st.Value) -> dict[str, Any]:
    if not isinstance(v, st.Compare) or not isinstance(v.left, st.Name):
        raise _Bad("expected a condition such as `dv < 1 m/s` or `miss < 100 km`", _span(v))
    dims = {"dv": "velocity", "miss": "length"}
    if v.left.name not in dims:
        raise unknown_as_bad("condition quantity", v.left.name, list(dims), v.left.span)
    if v.op not in ("<", "<=", ">", ">="):
        raise _Bad("use <, <=, > or >= in a condition", v.span)
    return {"quantity": v.left.name, "op": v.op, "value": _quantity(v.right, dims[v.left.name])}


def _in(v: st.Value, dim: str) -> float:
    """A quantity of `dim`; a plain number for a ratio (an eccentricity)."""
    return _number(v) if dim == "ratio" and not isinstance(v, st.Quantity) else _quantity(v, dim)


def _words(args: Sequence[st.Arg], block: st.Block | None, words: Sequence[str], where: str) -> dict[str, st.Value]:
    """`guess 3 km/s perturb 1 m/s` (or the same as a block's statements) -> {word: value}."""
    pairs = [(a, b) for a, b in zip(args[::2], args[1::2], strict=False)]
    if len(args) % 2:
        raise _Bad(f"'{getattr(args[-1], 'name', '')}' needs a value" if isinstance(args[-1], st.Name)
                   else f"expected one of {', '.join(words)} before this value", _span(args[-1]))
    pairs += [(st.Name(s.key, s.key_span), s.args[0] if s.args else None) for s in (block.statements if block else ())]
    out: dict[str, st.Value] = {}
    for w, v in pairs:
        if not isinstance(w, st.Name):
            raise _Bad(f"expected one of {', '.join(words)}, not {_describe(w)}", _span(w))
        if w.name not in words:
            raise unknown_as_bad(f"word in `{where}`:", w.name, list(words), w.span)
        if v is None or isinstance(v, st.KeywordArg):
            raise _Bad(f"'{w.name}' needs a value", w.span)
        out[w.name] = v
    return out


def _control(args: Sequence[st.Arg], block: st.Block | None, spans: dict, path: tuple) -> dict[str, Any]:
    """`vary tli.dv.x guess 3.1 km/s perturb 1 m/s bounds [2.5, 3.5] km/s` -> Control."""
    first = args[0] if args else None
    if not isinstance(first, st.Attr):
        raise _Bad(f"expected what to vary: {CONTROL_PATHS}", _span(first))
    event, rest = first.parts[0], first.parts[1:]
    dim = control_dimension(rest)
    if dim is None:
        raise _Bad(f"'{'.'.join(first.parts)}' is not a control: vary {CONTROL_PATHS}", first.span)
    spans[path + ("event",)] = spans[path + ("path",)] = first.span
    out: dict[str, Any] = {"event": event, "path": list(rest)}
    for word, v in _words(args[1:], block, ("guess", "perturb", "max_step", "bounds"), "vary").items():
        spans[path + (word,)] = _span(v)
        if word == "bounds":
            if dim == "ratio" and not isinstance(v, st.Quantity):
                out["lower"], out["upper"] = _vector(v, None, 2)
            else:
                out["lower"], out["upper"] = _vector(v, dim, 2)
        else:
            out[word] = _in(v, dim)
    return out


def _quantity_call(v: st.Value | None, costs: bool) -> dict[str, Any]:
    """`apoapsis(Earth)`, `flight_time(tli)` (or, for a cost, `total_dv`) -> quantity and its argument."""
    names = [*quantities.names(), *TIME_QUANTITIES, *(COSTS if costs else ())]
    if costs and isinstance(v, st.Name) and v.name in COSTS:
        return {"quantity": v.name}
    if not (isinstance(v, st.Call) and len(v.args) == 1 and isinstance(v.args[0], st.Name)):
        if isinstance(v, (st.Name, st.Call)):
            word = v.name
            if word not in names:
                raise unknown_as_bad("quantity", word, names, getattr(v, "name_span", v.span))
            if word in COSTS:
                raise _Bad(f"{word} is a cost (`minimize {word}`), not a quantity at an event", v.span)
        raise _Bad("expected a quantity about a body such as apoapsis(Earth), or flight_time(EVENT)", _span(v))
    if v.name not in names:
        raise unknown_as_bad("quantity", v.name, names, v.name_span)
    key = "since" if v.name in TIME_QUANTITIES else "body"
    return {"quantity": v.name, key: v.args[0].name, "_span": v.args[0].span}


def _arg_span(out: dict[str, Any], spans: dict, path: tuple) -> None:
    span = out.pop("_span", None)
    for key in ("body", "since"):
        if key in out:
            spans[path + (key,)] = span


def _goal(args: Sequence[st.Arg], spans: dict, path: tuple) -> dict[str, Any]:
    """`apoapsis(Earth) at tli == 42164 km tol 1 km` (or `<=`, `>=` for a constraint) -> Goal."""
    out = _quantity_call(args[0] if args else None, costs=False)
    _arg_span(out, spans, path)
    at = args[1] if len(args) > 1 else None
    form = "QUANTITY(BODY) at EVENT == VALUE tol TOL"
    if not (isinstance(at, st.KeywordArg) and at.keyword == "at" and isinstance(at.value, st.Compare)
            and isinstance(at.value.left, st.Name)):
        raise _Bad(f"expected `at EVENT == VALUE` after the quantity: {form}", _span(at) or _span(args[0]))
    cmp_ = at.value
    if cmp_.op not in ("==", "<=", ">="):
        raise _Bad(f"use ==, <= or >= (not {cmp_.op}): {form}", cmp_.span)
    dim = goal_dimension(out["quantity"])
    spans[path + ("event",)] = cmp_.left.span
    spans[path + ("value",)] = _span(cmp_.right)
    out.update(event=cmp_.left.name, op=cmp_.op, value=_in(cmp_.right, dim))
    words = _words(args[2:], None, ("tol",), "achieve")
    if "tol" in words:
        spans[path + ("tol",)] = _span(words["tol"])
        out["tol"] = _in(words["tol"], dim)
    return out


def _cost(args: Sequence[st.Arg], spans: dict, path: tuple) -> dict[str, Any]:
    """`minimize total_dv`, `minimize fuel`, `minimize periapsis(Moon) at loi` -> Cost."""
    out = _quantity_call(args[0] if args else None, costs=True)
    _arg_span(out, spans, path)
    at = args[1] if len(args) > 1 else None
    if out["quantity"] in COSTS:
        if at is not None:
            raise _Bad(f"{out['quantity']} is counted over the block's events: it takes no `at`", _span(at))
        return out
    if not (isinstance(at, st.KeywordArg) and at.keyword == "at" and isinstance(at.value, st.Name)):
        raise _Bad("expected `at EVENT` after the quantity: minimize QUANTITY(BODY) at EVENT", _span(at) or _span(args[0]))
    spans[path + ("event",)] = at.value.span
    out["event"] = at.value.name
    if len(args) > 2:
        raise _Bad("minimize takes one quantity", _span(args[2]))
    return out


def _is_altitude(args: Sequence[st.Arg]) -> bool:
    """`altitude 100 km` as a radius's arguments (`altitude -100 km` reads as a subtraction)."""
    first = args[0] if args else None
    if isinstance(first, st.BinOp) and first.op == "-":
        first = first.left
    return isinstance(first, st.Name) and first.name == "altitude"


# ---- the lowering --------------------------------------------------------------------------------


class ItemMemo:
    """What the lowering and the validation made of each item of the last version of one file
    (the language server keeps one per open file: lsp/incremental.py). An item that is the same
    syntax-tree object as in the last version (an unchanged chunk, which the incremental parse
    reuses as it was) is not expanded, lowered or validated again when what its result depends on
    is the same: the `let` values (expansion), its path in the JSON form and, for an unnamed
    event, how many of its kind come before it (lowering), the bodies' radii (validation). The
    results are those a full check makes (tests/lsp/test_lsp_incremental.py)."""

    def __init__(self) -> None:
        self.lets: dict | None = None
        self.radii: dict | None = None
        self.expanded, self.lowered, self.validated = _Table(), _Table(), _Table()
        self.placed = _Table()  # model id -> the path its spans were attached at
        self.refs = _Table()  # model id -> its unknown names (interpreter/frontend/load.py check_names)
        self.names: dict | None = None  # the names references resolved to, in the last version
        # id of an item of a chunk that moved -> (the item, the item it moved from, lines, offset)
        self.origins: dict[int, tuple[st.Item, st.Item, int, int]] = {}

    def begin(self, lets: dict) -> None:
        """A new version, whose `let` values are `lets`: what the last version made is looked up,
        what this one makes is kept for the next."""
        for table in (self.expanded, self.lowered, self.validated, self.placed, self.refs):
            table.turn(keep=lets == self.lets)
        self.lets = lets

    def moved_expansion(self, item: st.Item) -> tuple | None:
        """For an item of a chunk that only moved (`origins`), its expansion is left to be made
        if the item it moved from had no expression errors (which would have to move too); the
        spans its expressions folded (the JSON form's `expressions`) move with it."""
        origin = self.origins.get(id(item))
        if origin is None or origin[0] is not item:
            return None
        before = self.expanded.old.get((id(origin[1]),))
        if before is None or before[0] is not origin[1] or before[2]:
            return None
        _, _, lines, offset = origin
        return (item, None, [], [st.shifted_span(s, lines, offset) for s in before[3]])

    def moved_lowering(self, item: st.Item, path: tuple, count: int | None) -> tuple | None:
        """The lowering of the item an unchanged item moved from, at the same path, with its spans
        moved (only one without diagnostics: a hint may name a line). The data is a copy, so the
        item is validated again and its model gets the new spans."""
        origin = self.origins.get(id(item))
        if origin is None or origin[0] is not item:
            return None
        _, was, lines, offset = origin
        before = self.lowered.old.get((id(was), path, count))
        if before is None or before[0] is not was or before[1].diagnostics:
            return None
        done = before[1]
        spans = {p: st.shifted_span(s, lines, offset) for p, s in done.spans.items()}
        return (item, _Lowered(dict(done.data), spans, done.failed, done.units, []))

    def same_place(self, model: Any, path: tuple) -> bool:
        """Whether a model of an item was at `path` in the last version too (so its spans are)."""
        before = self.placed.get((id(model),), model)
        self.placed.put((id(model),), (model, path))
        return before is not None and before[1] == path

    def radii_are(self, radii: dict) -> None:
        if radii != self.radii:
            self.radii = radii
            self.validated.old = {}


class _Table:
    """Results of the last version (`old`) and of this one (`new`), keyed by item and path; an
    entry holds the object it was made from, so an `id` reused by another object never matches."""

    def __init__(self) -> None:
        self.old: dict[tuple, tuple] = {}
        self.new: dict[tuple, tuple] = {}

    def get(self, key: tuple, source: Any) -> tuple | None:
        found = self.old.get(key)
        if found is None or found[0] is not source:
            return None
        self.new[key] = found
        return found

    def put(self, key: tuple, found: tuple) -> tuple:
        self.new[key] = found
        return found

    def turn(self, keep: bool) -> None:
        self.old, self.new = (self.new if keep else {}), {}


@dataclass
class _Lowered:
    """One item's lowering: its data and what it recorded (spans, refusals, units, diagnostics)."""

    data: Any
    spans: dict[tuple, Span]
    failed: set[tuple]
    units: dict[tuple, str]
    diagnostics: list[Diagnostic]


class Lowering:
    """One pass over a Document; collects diagnostics instead of stopping at the first. With a
    `memo` (ItemMemo), the items of the last version that did not change are taken from it."""

    def __init__(self, memo: ItemMemo | None = None) -> None:
        self.diagnostics: list[Diagnostic] = []
        self.spans: dict[tuple, Span] = {}
        self.failed: set[tuple] = set()  # paths whose value was refused here (no second report)
        self.units: dict[tuple, str] = {}  # the unit written at a path, to phrase limits in it
        self._current: tuple = ()  # the path of the value being converted
        self.memo = memo
        self._lets: dict = {}
        self._expansions: dict[int, tuple] = {}  # id of an item -> (item, its expansion or None, errors)
        self.text = ""  # the document's text
        self.folded: list[Span] = []  # where expansions replaced a let name or an expression
        self.lets: list[dict[str, Any]] = []  # the JSON form's `lets`

    def error(self, bad: _Bad, path: tuple | None = None) -> None:
        self.diagnostics.append(Diagnostic(bad.message, bad.span, code="invalid", hints=bad.hints, fixes=bad.fixes))
        if path is not None:
            self.failed.add(path)

    # -- items
    def document(self, doc: st.Document) -> dict[str, Any]:
        out: dict[str, Any] = {}
        self.text = doc.text
        seen_single: dict[str, st.Item] = {}
        names: dict[str, int] = {}
        for item in self._expanded([i for i in doc.items if i.keyword != "scan"]):  # scans: scans.py
            if item.category == "declaration":
                field, cls, many = DECLARATIONS[item.keyword]
                if many:
                    path = (field, len(out.setdefault(field, [])))
                elif field in seen_single:
                    self.error(_Bad(f"a second '{item.keyword}' block; there can be only one", item.keyword_span))
                    continue
                else:
                    seen_single[field] = item
                    path = (field,)
                data = self._item(item, path, None, Lowering._declaration, cls)
                if many:
                    out[field].append(data)
                else:
                    out[field] = data
            elif item.category == "schedule":
                path = ("schedules", len(out.setdefault("schedules", [])))
                out["schedules"].append(self._item(item, path, None, Lowering._schedule))
            else:
                index = len(out.get("events", []))
                out.setdefault("events", []).append(self._item(item, ("events", index), names, Lowering._event_at, names))
        if "mission" not in out:
            first = doc.items[0].span if doc.items else Span(1, 1, 1, 1)
            self.diagnostics.append(Diagnostic(
                "no 'mission' block: a scenario starts with mission \"TITLE\" { epoch ... }",
                Span(first.line, first.column, first.line, first.column), code="missing"))
            self.failed.add(("mission",))
        if self.lets:
            out["lets"] = self.lets
        written = self._written()
        if written:
            out["expressions"] = written
        return out

    def _declaration(self, item: st.Item, path: tuple, cls: type[MisModel]) -> dict[str, Any]:
        args = [st.Name(item.name, item.name_span)] if item.name is not None else []
        return self.model(cls, args, [], self._statements(item), path, item.span)

    def _schedule(self, item: st.Item, path: tuple) -> dict[str, Any]:
        data = self.model(Schedule, [st.Name(item.name, item.name_span)], [], self._statements(item), path, item.span)
        if item.timing is not None:  # none: the epochs come from the schedule's `file`
            data["window"] = self.window(item.timing, path + ("window",))
        return data

    def _event_at(self, item: st.Item, path: tuple, names: dict[str, int]) -> dict[str, Any]:
        return self.event(item, path[1], names)

    def _item(self, item: st.Item, path: tuple, names: dict[str, int] | None, lower, *args) -> Any:
        """`lower(lowering, expanded item, path, *args)` in a lowering of its own, merged into this
        one, or the memo's result for the same item at the same path (and, for an unnamed event,
        the same count of its kind before it: `names`), moved with the item if it moved."""
        unnamed = names is not None and item.name is None
        count = names.get(item.keyword, 0) if unnamed else None
        key = (id(item), path, count)
        memo = self.memo
        found = memo.lowered.get(key, item) if memo is not None else None
        if found is None and memo is not None:
            found = memo.moved_lowering(item, path, count)
        if found is None:
            sub = Lowering()
            data = lower(sub, self._expansion(item), path, *args)
            found = (item, _Lowered(data, sub.spans, sub.failed, sub.units, sub.diagnostics))
        elif unnamed:
            names[item.keyword] = count + 1
        if memo is not None:
            memo.lowered.put(key, found)
        done = found[1]
        self.spans.update(done.spans)
        self.failed |= done.failed
        self.units.update(done.units)
        self.diagnostics.extend(done.diagnostics)
        return done.data

    def _expansion(self, item: st.Item) -> st.Item:
        """The item with its lets and expressions evaluated (`_expanded` made it, or left it to be
        made here for an item that moved, whose lowering may come from the memo)."""
        found = self._expansions.get(id(item))
        if found is None or found[1] is None:  # its folded spans were moved with it (moved_expansion)
            found = (item, expand(item, self._lets, []), [], found[3] if found is not None else [])
            self._expansions[id(item)] = found
        return found[1]

    def _written(self) -> dict[str, str]:
        """The fields whose value was written with a let name or an expression: JSON path -> the text
        of the value as written (the innermost field whose span holds each expansion)."""
        out: dict[str, str] = {}
        fields_ = [(p, sp) for p, sp in self.spans.items() if p and isinstance(p[-1], str) and p not in self.failed]
        for f in self.folded:
            inside = [(sp.end - sp.start, p, sp) for p, sp in fields_ if sp.start <= f.start and f.end <= sp.end]
            if not inside:
                continue
            _, path, span = min(inside, key=lambda x: (x[0], -len(x[1])))
            out["/" + "/".join(str(k) for k in path)] = self._value_text(path, span)
        return dict(sorted(out.items()))

    def _value_text(self, path: tuple, span: Span) -> str:
        """A field's value as written: its statement without the key (`r [r_lo, 0 km, 0 km]` -> the list)."""
        text = self.text[span.start:span.end]
        key = str(path[-1])
        if path[-1] != "time" and text.startswith(key) and text[len(key):len(key) + 1] in (" ", "\t"):
            text = text[len(key):]
        return " ".join(text.split())

    def _expanded(self, items: list[st.Item]) -> list[st.Item]:
        """The items other than `let` (their expansions, `_expansion`, made as their lowering
        needs them), reporting the errors of evaluating the lets and expressions in them
        (interpreter/frontend/expressions.py)."""
        errors: list[ExprError] = []
        lets = lets_of(items, errors)
        memo = self.memo
        if memo is not None:
            memo.begin(lets)
        self._lets, self._expansions = lets, {}
        out = []
        for item in items:
            if item.category == "let":
                continue
            found = memo.expanded.get((id(item),), item) if memo is not None else None
            if found is None and memo is not None:
                found = memo.moved_expansion(item)
            if found is None:
                mine: list[ExprError] = []
                folded: list[Span] = []
                found = (item, expand(item, lets, mine, folded), mine, folded)
            if memo is not None:
                memo.expanded.put((id(item),), found)
            self._expansions[id(item)] = found
            self.folded.extend(found[3])  # the JSON form's `expressions` (_written)
            out.append(item)
            errors.extend(found[2])
        for item in items:
            if item.category == "let" and item.name in lets and item.value is not None:
                value, dim = lets[item.name]
                self.lets.append({"name": item.name, "expression": " ".join(
                    self.text[item.value.span.start:item.value.span.end].split()), "value": value,
                    "unit": dimension_unit(dim)})
        for e in errors:
            self.error(_Bad(e.message, e.span))
        return out

    @staticmethod
    def _statements(item: st.Item) -> tuple[st.Statement, ...]:
        return item.block.statements if item.block is not None else ()

    def event(self, item: st.Item, index: int, names: dict[str, int]) -> dict[str, Any]:
        cls = EVENT_CLASSES[item.keyword]
        path = ("events", index)
        if item.name is not None:
            name = item.name
        else:  # unnamed events are named by their kind: terminate, predict_2, ...
            names[item.keyword] = names.get(item.keyword, 0) + 1
            name = item.keyword if names[item.keyword] == 1 else f"{item.keyword}_{names[item.keyword]}"
        data = self.model(cls, [], [], self._statements(item), path, item.span)
        data["kind"] = item.keyword
        data["name"] = name
        self.spans[path + ("name",)] = item.name_span or item.keyword_span
        if item.timing is not None:
            self.spans[path + ("time",)] = _span(item.timing.expr) or item.timing.span
            try:
                data["time"] = time_spec(item.timing.expr, item.timing.keyword, self.spans, path + ("time",))
            except _Bad as bad:
                self.error(bad, path + ("time",))
        return data

    def window(self, timing: st.Timing | None, path: tuple) -> dict[str, Any]:
        if timing is None:
            return {}
        self.spans[path] = timing.span
        try:
            if timing.keyword == "cadence":
                return {"start": self._window_time(timing.start, path + ("start",)),
                        "stop": self._window_time(timing.stop, path + ("stop",)),
                        "step": _quantity(timing.step, "duration")}
            times = timing.expr.items if isinstance(timing.expr, st.ListValue) else (timing.expr,)
            return {"times": [self._window_time(t, path + ("times", i)) for i, t in enumerate(times)]}
        except _Bad as bad:
            self.error(bad, path)
            return {}

    def _window_time(self, v: st.Value | None, path: tuple) -> dict[str, Any]:
        """One time of a schedule's window, with the spans of the names it refers to."""
        if v is not None:
            self.spans[path] = v.span
        return time_spec(v, spans=self.spans, path=path, dynamic=False)

    # -- models
    def model(self, cls: type[MisModel], args: Sequence[st.Arg], kwargs: Sequence[st.KeywordArg],
              statements: Sequence[st.Statement], path: tuple, span: Span | None) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if span is not None:
            self.spans[path] = span
        positional = [a for a in args if not isinstance(a, st.KeywordArg)]
        keywords = [a for a in args if isinstance(a, st.KeywordArg)] + list(kwargs)
        for i, arg in enumerate(positional):
            if i >= len(cls.positional):
                self.error(_Bad(f"too many values: expected at most {len(cls.positional)}"
                                f" ({', '.join(cls.positional) or 'none'})", _span(arg)))
                break
            self._put(out, cls, cls.positional[i], [arg], path, _span(arg))
        for kw in keywords:
            name = _field_by_key(cls, kw.keyword)
            if name is None:
                self.error(_Bad(f"'{kw.keyword}' does not apply here", kw.keyword_span))
                continue
            self._put(out, cls, name, [kw.value], path, kw.span)
        groups: dict[str, list[st.Statement]] = {}
        for s in statements:
            groups.setdefault(s.key, []).append(s)
        for key, stmts in groups.items():
            self._statement_group(out, cls, key, stmts, path)
        return out

    def _statement_group(self, out: dict, cls: type[MisModel], key: str, stmts: list[st.Statement], path: tuple) -> None:
        name = _field_by_key(cls, key)
        if name is None or name in _header_fields(cls):
            for field, kind in cls.plugin_lists.items():
                if key in plugins.names(kind):
                    items = out.setdefault(field, [])
                    for s in stmts:
                        member = plugins.params_model(kind, key)
                        p = path + (field, len(items))
                        items.append(self.model(member, [st.Name(key, s.key_span), *s.args], [],
                                                s.block.statements if s.block else (), p, s.span))
                    return
            empty = [kind for kind in cls.plugin_lists.values() if not plugins.names(kind)]
            for s in stmts:
                d = unknown_name("key", key, _keys(cls), s.key_span, code="unknown-key", where=self._where(cls))
                hints = d.hints + tuple(f"this version of mis has no {kind} plugins yet" for kind in empty)
                self.error(_Bad(d.message, d.span, hints, d.fixes))
            return
        alt = cls.altitudes.get(name)
        if alt is not None and _is_altitude(stmts[0].args):
            for extra in stmts[1:]:
                self.error(_Bad(f"'{key}' is given twice", extra.key_span, (f"the first is on line {stmts[0].span.line}",)))
            self._altitude(out, key, name, alt.field, stmts[0], path)
            return
        t = _field_type(cls, name)
        item = t.sequence_item()
        if item is not None and _Type.of(item).models():
            items = []
            for j, s in enumerate(stmts):
                value = self._statement_value(s, _Type.of(item), path + (name, j))
                if value is not None:
                    items.append(value)
            out[name] = items
            self.spans[path + (name,)] = stmts[0].span
            return
        for extra in stmts[1:]:
            self.error(_Bad(f"'{key}' is given twice", extra.key_span,
                            (f"the first is on line {stmts[0].span.line}",)))
        value = self._statement_value(stmts[0], t, path + (name,))
        if name in out:  # `r_ca altitude 100 km` filled it already, or a positional argument did
            self.error(_Bad(f"'{key}' is given twice", stmts[0].key_span), path + (name,))
        elif value is not None:
            out[name] = value

    def _altitude(self, out: dict, key: str, radius: str, field: str, s: st.Statement, path: tuple) -> None:
        """`r_ca altitude 100 km`: the altitude is kept as written, in `field`; the model fills
        the radius from it (model/base.py, `MisModel.altitudes`)."""
        p = path + (field,)
        self.spans[p] = self.spans[path + (radius,)] = s.span
        first = s.args[0]
        values = list(s.args[1:]) if isinstance(first, st.Name) else [st.Neg(first.right, _span(first.right)), *s.args[1:]]
        try:
            if s.block is not None or len(values) != 1 or isinstance(values[0], st.KeywordArg):
                extra = s.block if not values else values[1] if len(values) > 1 else values[0]
                raise _Bad(f"'{key} altitude' takes one length, e.g. {key} altitude 100 km",
                           _span(extra) or s.key_span)
            self._note_unit(p, values[0])
            h = _quantity(values[0], "length")
        except _Bad as bad:
            self.error(bad, p)
            return
        if field in out:
            self.error(_Bad(f"the altitude is given twice ('{field}' and '{key} altitude')", s.key_span), p)
        else:
            out[field] = h

    def _where(self, cls: type[MisModel]) -> str:
        kind = cls.model_fields.get("kind")
        if kind is not None and kind.default:
            return str(kind.default)
        representation = cls.model_fields.get("representation")
        if representation is not None and get_args(representation.annotation):  # state keplerian
            return f"state {get_args(representation.annotation)[0]}"
        if isinstance(getattr(cls, "where", None), str):  # a plugin's parameters (interpreter/frontend/plugins.py)
            return cls.where
        name = cls.__name__.removesuffix("Decl")  # BodyDecl -> body, EphemerisSigma -> ephemeris_sigma
        return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()

    def _note_unit(self, path: tuple, v: Any) -> None:
        while isinstance(v, st.Neg):
            v = v.operand
        if isinstance(v, st.Quantity):
            self.units[path] = v.unit

    def _statement_value(self, s: st.Statement, t: _Type, path: tuple) -> Any:
        self.spans[path] = s.span
        self._current = path
        if s.args:
            self._note_unit(path, s.args[0])
        try:
            special = self._special(t, s.args, s.block)
            if special is not _NOT_SPECIAL:
                return special
            models = t.models()
            if models:
                cls = self._choose(models, s)
                return self.model(cls, list(s.args), [], s.block.statements if s.block else (), path, s.span)
            if s.block is not None:
                raise _Bad(f"'{s.key}' takes a value, not a block", s.block.span)
            positional = [a for a in s.args if not isinstance(a, st.KeywordArg)]
            if any(isinstance(a, st.KeywordArg) for a in s.args):
                kw = next(a for a in s.args if isinstance(a, st.KeywordArg))
                raise _Bad(f"'{kw.keyword}' does not apply to '{s.key}'", kw.keyword_span)
            if not positional:
                if t.base is bool:
                    return True
                raise _Bad(f"'{s.key}' needs a value", s.key_span)
            if len(positional) > 1:
                raise _Bad(f"'{s.key}' takes one value; for a list write [a, b, ...]", _span(positional[1]))
            return self.value(positional[0], t)
        except _Bad as bad:
            if bad.span is None:  # a value missing where the notation needs one (`epoch`, `t_ca {}`)
                bad.span = s.key_span
                if s.block is not None and not s.args:
                    bad.message += f", not a block: write `{s.key} VALUE`"
            self.error(bad, path)
            return None

    def _choose(self, models: list[type[MisModel]], s: st.Statement) -> type[MisModel]:
        """The member of a discriminated union named by a statement's first argument."""
        if len(models) == 1:
            return models[0]
        disc = _discriminator(models[0])
        options: dict[str, type[MisModel]] = {}
        for m in models:
            choices = _literal_choices(m.model_fields[disc].annotation) or ()
            for c in choices:
                options[str(c)] = m
        first = s.args[0] if s.args else None
        if not isinstance(first, st.Name):
            raise _Bad(f"'{s.key}' needs its {disc} first: one of {', '.join(options)}", _span(first) or s.key_span)
        if first.name not in options:
            raise unknown_as_bad(disc, first.name, list(options), first.span)
        return options[first.name]

    def _put(self, out: dict, cls: type[MisModel], name: str, args: list[st.Arg], path: tuple, span: Span | None) -> None:
        p = path + (name,)
        if span is not None:
            self.spans[p] = span
        self._note_unit(p, args[0] if args else None)
        self._current = p
        t = _field_type(cls, name)
        try:
            special = self._special(t, args, None)
            out[name] = special if special is not _NOT_SPECIAL else self.value(args[0], t)
        except _Bad as bad:
            bad.span = bad.span or span
            self.error(bad, p)

    def _special(self, t: _Type, args: Sequence[st.Arg], block: st.Block | None) -> Any:
        """Value types written in their own notations (times, epochs, profiles, covariances)."""
        base = t.base
        if not (isinstance(base, type) and issubclass(base, BaseModel)):
            return _NOT_SPECIAL
        pos = [a for a in args if not isinstance(a, st.KeywordArg)]
        first = pos[0] if pos else None
        if issubclass(base, TimeSpec):
            if first is None:
                raise _Bad("expected a time", None)
            return time_spec(first, spans=self.spans, path=self._current, dynamic=self._current[-1:] == ("execute",))
        if issubclass(base, Epoch):
            if not isinstance(first, st.Epoch):
                raise _Bad("expected an epoch such as 1973-06-10T12:15:00 UTC", _span(first))
            return {"iso": first.text, "scale": first.scale or "UTC"}
        if issubclass(base, Profile):
            dim = _Type.of(base.model_fields["values"].annotation if not base.model_fields["values"].metadata
                           else Annotated[(base.model_fields["values"].annotation, *base.model_fields["values"].metadata)]).dim
            return _profile(args, dim or "ratio")
        if issubclass(base, Covariance):
            if block is not None and first is None:
                return self._covariance_block(block)
            return _covariance_call(first)
        if issubclass(base, Condition):
            return _condition(first)
        if issubclass(base, Control):
            return _control(list(args), block, self.spans, self._current)
        if issubclass(base, Goal):
            return _goal(list(args), self.spans, self._current)
        if issubclass(base, Cost):
            return _cost(list(args), self.spans, self._current)
        return _NOT_SPECIAL

    def _covariance_block(self, block: st.Block) -> dict[str, Any]:
        got = {s.key: s for s in block.statements}
        unknown = [k for k in got if k not in ("sigma_r", "sigma_v", "correlation")]
        if unknown:
            raise unknown_as_bad("key in covariance", unknown[0], ["sigma_r", "sigma_v", "correlation"], got[unknown[0]].key_span)
        if "sigma_r" not in got or "sigma_v" not in got:
            raise _Bad("a covariance block needs sigma_r and sigma_v", block.span)
        sr = _quantity(got["sigma_r"].args[0], "length") if got["sigma_r"].args else 0.0
        sv = _quantity(got["sigma_v"].args[0], "velocity") if got["sigma_v"].args else 0.0
        out: dict[str, Any] = {"sigma": [sr] * 3 + [sv] * 3}
        if "correlation" in got and got["correlation"].args:
            rows = got["correlation"].args[0]
            if not isinstance(rows, st.ListValue):
                raise _Bad("correlation is a 6x6 list of lists", _span(rows))
            out["correlation"] = [_vector(r, None, 6) for r in rows.items]
        return out

    def value(self, v: st.Arg, t: _Type) -> Any:
        """One value, converted to what type `t` holds."""
        base = t.base
        special = self._special(t, [v], None)
        if special is not _NOT_SPECIAL:
            return special
        fixed = t.fixed_tuple()
        if fixed is not None:
            return _vector(v, t.dim, len(fixed)) if _Type.of(fixed[0]).base is float else self._list(v, fixed[0])
        item = t.sequence_item()
        if item is not None:
            it = _Type.of(item)
            if t.dim is not None:
                return _vector(v, t.dim, None)
            if get_origin(it.base) is tuple:  # a matrix
                if not isinstance(v, st.ListValue):
                    raise _Bad(f"expected a list of lists, not {_describe(v)}", _span(v))
                return [self.value(row, it) for row in v.items]
            return self._list(v, item)
        if t.dim is not None:
            return _quantity(v, t.dim)
        if base is float:
            return _number(v)
        if base is int:
            x = _number(v)
            if not float(x).is_integer():
                raise _Bad(f"expected a whole number, not {x:g}", _span(v))
            return int(x)
        if base is bool:
            if isinstance(v, st.Name) and v.name in ("true", "false", "yes", "no"):
                return v.name in ("true", "yes")
            raise _Bad("expected true or false", _span(v))
        choices = _literal_choices(base)
        if choices is not None:
            text = v.name if isinstance(v, st.Name) else v.value if isinstance(v, st.String) else None
            if isinstance(v, st.Number) and all(isinstance(c, int) for c in choices):
                if v.value in choices:
                    return int(v.value)
                raise _Bad(f"expected one of {', '.join(map(str, choices))}", v.span)
            if text is None:
                raise _Bad(f"expected one of {', '.join(map(str, choices))}, not {_describe(v)}", _span(v))
            if text not in choices:
                raise unknown_as_bad("value", text, [str(c) for c in choices], _span(v))
            return text
        if base is str:
            if isinstance(v, (st.Name, st.String)):
                return v.name if isinstance(v, st.Name) else v.value
            raise _Bad(f"expected a name, not {_describe(v)}", _span(v))
        raise _Bad(f"cannot read {_describe(v)} here", _span(v))

    def _list(self, v: st.Value, item: Any) -> list[Any]:
        if not isinstance(v, st.ListValue):
            return [self.value(v, _Type.of(item))]  # a single item stands for a list of one
        return [self.value(x, _Type.of(item)) for x in v.items]


_NOT_SPECIAL = object()
