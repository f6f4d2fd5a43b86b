"""Named values and arithmetic: `let NAME = EXPR` and expressions over quantities.

An expression is quantities, `let` names, body constants (`Moon.radius`, `Earth.gm`), `+ - * /`,
parentheses and the functions sqrt, sin, cos; it is evaluated at check time to a value in mis
units (km, s, kg, rad) and its dimension, which `+` and `-` require to agree, sin and cos to be an
angle or a ratio. Before the lowering, each `let` name and each expression that evaluates is
replaced in the syntax tree by the quantity it stands for (in mis units, at the span written), so
every field that takes a quantity takes an expression, and the field's dimension check applies.
Expressions that hold a time base (`T0 + 14 h`, `mc1 + 2 h`) are left for the times' notation.
"""

from __future__ import annotations

import math
from dataclasses import fields, is_dataclass, replace
from typing import Any

from mis.grammar import syntax as st
from mis.interpreter.frontend.units import Dimension, UnitError, dimension_name, parse_unit
from mis.stdlib.bodies import BODIES

NONE: Dimension = (0, 0, 0, 0)
ATTRIBUTES: dict[str, tuple[str, Dimension]] = {
    "radius": ("radius", (1, 0, 0, 0)),
    "gm": ("gm", (3, -2, 0, 0)),
    "mu": ("gm", (3, -2, 0, 0)),
    "j2": ("j2", NONE),
}
FUNCTIONS = ("sqrt", "sin", "cos")


class ExprError(Exception):
    """A user-facing error in an expression, at a span."""

    def __init__(self, message: str, span: st.Span | None):
        super().__init__(message)
        self.message, self.span = message, span


class _NotNumeric(Exception):
    """The expression holds a name, epoch or string: it is not arithmetic (`T0 + 1 h`)."""


Value = tuple[float, Dimension]


def evaluate(v: Any, lets: dict[str, Value]) -> Value:
    """The value (mis units) and dimension of an expression; ExprError for a mistake in it."""
    if isinstance(v, st.Number):
        return v.value, NONE
    if isinstance(v, st.Quantity) and isinstance(v.magnitude, st.Number):
        try:
            unit = parse_unit(v.unit)
        except UnitError as e:
            raise ExprError(str(e), v.unit_span) from None
        return v.magnitude.value * unit.factor, unit.dimension
    if isinstance(v, st.Name):
        if v.name in lets:
            return lets[v.name]
        raise _NotNumeric
    if isinstance(v, st.Attr):
        return _attribute(v, lets)
    if isinstance(v, st.Neg):
        x, d = evaluate(v.operand, lets)
        return -x, d
    if isinstance(v, st.BinOp):
        return _binop(v, lets)
    if isinstance(v, st.Call) and v.name in FUNCTIONS:
        return _call(v, lets)
    raise _NotNumeric


def _attribute(v: st.Attr, lets: dict[str, Value]) -> Value:
    if v.more:
        raise ExprError(f"'{'.'.join(v.parts)}' is not a body constant (BODY.radius, BODY.gm, BODY.j2)", v.span)
    if v.obj not in BODIES:
        raise ExprError(f"unknown body '{v.obj}' (one of {', '.join(BODIES)})", v.span)
    if v.attr not in ATTRIBUTES:
        raise ExprError(f"'{v.attr}' is not a body constant (one of {', '.join(ATTRIBUTES)})", v.span)
    field, dim = ATTRIBUTES[v.attr]
    if f"{v.obj}.{field}" in lets:  # a `body` declaration's override (`lets_of`)
        return lets[f"{v.obj}.{field}"]
    return float(getattr(BODIES[v.obj], field)), dim


def _binop(v: st.BinOp, lets: dict[str, Value]) -> Value:
    (a, da), (b, db) = evaluate(v.left, lets), evaluate(v.right, lets)
    if v.op in ("+", "-"):
        if da != db:
            raise ExprError(f"cannot {'add' if v.op == '+' else 'subtract'} {_a(dimension_name(db))} "
                            f"{'to' if v.op == '+' else 'from'} {_a(dimension_name(da))}", v.span)
        return (a + b if v.op == "+" else a - b), da
    if v.op == "*":
        return a * b, _dims(da, db, 1)
    if b == 0.0:
        raise ExprError("division by zero", v.right.span)
    return a / b, _dims(da, db, -1)


def _call(v: st.Call, lets: dict[str, Value]) -> Value:
    if len(v.args) != 1:
        raise ExprError(f"{v.name}(...) takes one value", v.span)
    x, d = evaluate(v.args[0], lets)
    if v.name == "sqrt":
        if x < 0 or any(p % 2 for p in d):
            raise ExprError("sqrt(...) takes a positive value whose units have even powers (km^2, km^3/s^2 ...)"
                            if x >= 0 else "sqrt(...) of a negative value", v.span)
        return math.sqrt(x), (d[0] // 2, d[1] // 2, d[2] // 2, d[3] // 2)
    if d not in (NONE, (0, 0, 0, 1)):
        raise ExprError(f"{v.name}(...) takes an angle, not {_a(dimension_name(d))}", v.span)
    return (math.sin(x) if v.name == "sin" else math.cos(x)), NONE


def _dims(a: Dimension, b: Dimension, sign: int) -> Dimension:
    return (a[0] + sign * b[0], a[1] + sign * b[1], a[2] + sign * b[2], a[3] + sign * b[3])


def _a(word: str) -> str:
    word = word.replace("_", " ")
    return ("an " if word[:1] in "aeiou" else "a ") + word


def as_value(x: float, dim: Dimension, span: st.Span) -> st.Value:
    """A value in mis units as the syntax of a quantity: `1837.4 km`, `4902.8 km^3*s^-2`."""
    number = st.Number(x, repr(x), span)
    unit = "*".join(f"{sym}^{p}" if p != 1 else sym for sym, p in zip(("km", "s", "kg", "rad"), dim, strict=True) if p)
    return st.Quantity(number, unit, span, span) if unit else number


def _foldable(v: Any, lets: dict[str, Value]) -> bool:
    """Whether a value is an expression to evaluate (not a plain number or quantity)."""
    if isinstance(v, st.Name):
        return v.name in lets
    if isinstance(v, st.Neg):
        return _foldable(v.operand, lets)
    if isinstance(v, st.Attr):  # a body constant; `tli.dv.x`, a path into the scenario, stays as written
        return v.obj in BODIES and not v.more
    return isinstance(v, st.BinOp) or (isinstance(v, st.Call) and v.name in FUNCTIONS)


def expand(node: Any, lets: dict[str, Value], errors: list[ExprError], folded: list[st.Span] | None = None) -> Any:
    """`node` (a syntax tree) with its expressions and `let` names replaced by their values (their
    spans appended to `folded`: where the JSON form keeps the text as written)."""
    if isinstance(node, (list, tuple)):
        return type(node)(expand(x, lets, errors, folded) for x in node)
    if not is_dataclass(node) or isinstance(node, (st.Span, st.Number, st.Quantity)):
        return node
    if _foldable(node, lets):
        try:
            out = as_value(*evaluate(node, lets), node.span)
            if folded is not None:
                folded.append(node.span)
            return out
        except _NotNumeric:
            pass
        except ExprError as e:
            errors.append(e)
            return node
    changes = {}
    for f in fields(node):
        old = getattr(node, f.name)
        new = expand(old, lets, errors, folded)
        if new is not old:
            changes[f.name] = new
    return replace(node, **changes) if changes else node


def lets_of(items: list[st.Item], errors: list[ExprError]) -> dict[str, Value]:
    """The values of the `let` items, in order (a let may use the lets before it)."""
    lets = _overrides(items)
    for item in items:
        if item.category != "let" or item.name is None:
            continue
        if item.name in lets or item.name in BODIES or item.name in ("T0", "altitude"):
            errors.append(ExprError(f"'{item.name}' is already defined" if item.name in lets
                                    else f"'{item.name}' is a reserved name", item.name_span))
            continue
        try:
            lets[item.name] = evaluate(item.value, lets)
        except _NotNumeric:
            errors.append(ExprError("a let's value is a quantity: numbers with units, other lets, body "
                                    "constants (Moon.radius), + - * /, sqrt, sin, cos", _span(item.value)))
        except ExprError as e:
            errors.append(e)
    return lets


def _overrides(items: list[st.Item]) -> dict[str, Value]:
    """The constants a `body` declaration gives as plain quantities (`body Moon { radius 1740 km }`),
    under `BODY.field` (a key no `let` name can be), so that `Moon.radius` is the one in force."""
    out: dict[str, Value] = {}
    fields_ = {field for field, _ in ATTRIBUTES.values()}
    for item in items:
        if item.category != "declaration" or item.keyword != "body" or item.block is None:
            continue
        for s in item.block.statements:
            if s.key in fields_ and len(s.args) == 1:
                try:
                    out[f"{item.name}.{s.key}"] = evaluate(s.args[0], {})
                except (ExprError, _NotNumeric):
                    pass  # the lowering reports it
    return out


def _span(v: Any) -> st.Span | None:
    return getattr(v, "span", None)
