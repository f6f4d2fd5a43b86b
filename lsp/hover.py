"""Hover text, as plain data: the docs of keywords, keys and plugins, a quantity's value in
mis units (km, s, kg, rad), a time expression's resolved epoch, what a name refers to."""

from __future__ import annotations

from dataclasses import dataclass

from mis.grammar import syntax as st
from mis.grammar.diagnostics import Span
from mis.interpreter.frontend.expressions import as_value, lets_of
from mis.interpreter.frontend.graph import describe_root
from mis.interpreter.frontend.lower import _Bad, time_spec
from mis.interpreter.frontend.units import DIMENSIONS, UnitError, convert, dimension_name, mis_unit, parse_unit
from mis.interpreter.frontend.model.targeting import COSTS, TIME_QUANTITIES
from mis.lsp.analysis import Analysis
from mis.lsp.docs import class_doc, item_doc, key_doc, plugin_doc
from mis.lsp.index import Fact, Symbol
from mis.lsp.model_info import Expected, choices_of, describe_expected, plugin_of
from mis.stdlib import quantities
from mis.stdlib.bodies import BODIES, soi_radius
from mis.stdlib.timescales import EpochError, et_to_iso, to_et


@dataclass(frozen=True, slots=True)
class Hover:
    markdown: str
    span: Span


KEYWORD_DOCS = {
    "at": "`at TIME`: the event happens at TIME.",
    "after": "`after EVENT + DT`: at that time, and ordered after EVENT when both fall at one epoch.",
    "from": "`from TIME`: the start of an interval.",
    "to": "`to TIME`: the end of a measurement window.",
    "until": "`until TIME`: the end of an interval.",
    "every": "`every DT`: the measurement cadence.",
    "over": "`a -> b over DT`: a linear ramp over a duration.",
}

CALL_DOCS = {
    "diag": "`diag(σx, σy, σz, σvx, σvy, σvz)`: a diagonal covariance from 1-sigma values "
    "(three lengths, three velocities).",
    "table": "`table([t, value], ...)`: a piecewise-linear profile over burn time, held at its last value.",
}
GEOMETRIC_DOCS = {
    "periapsis": "the next periapsis about the body",
    "apoapsis": "the next apoapsis about the body",
    "closest_approach": "the closest approach to the body",
    "soi_entry": "entry into the body's sphere of influence",
    "soi_exit": "exit from the body's sphere of influence",
    "impact": "impact on the body's surface",
    "node": "the next crossing of the body's ICRF equatorial plane",
    "ascending_node": "the next crossing of the body's ICRF equatorial plane northward",
    "descending_node": "the next crossing of the body's ICRF equatorial plane southward",
}


def hover(analysis: Analysis, offset: int) -> Hover | None:
    """The hover at a code-point offset of the analysed text, if there is something to say."""
    facts = analysis.index.facts_at(offset)
    if not facts:
        return None
    inner = facts[0]
    text = _describe(analysis, inner)
    enclosing_time = next((f for f in facts[1:] if f.what == "time"), None)
    if enclosing_time is not None and inner.what != "time":
        resolved = _time(analysis, enclosing_time)
        text = "\n\n".join(x for x in (text, resolved) if x)
    if not text:
        return None
    return Hover(text, inner.span)


def _describe(a: Analysis, f: Fact) -> str:
    w = f.what
    if w == "item":
        return item_doc(f.node.keyword, f.cls)
    if w == "key":
        if f.key is None:
            return "" if f.cls is None else f"`{f.node.key}` is not a key of `{f.cls.__name__}`"
        return key_doc(f.key)
    if w == "plugin":
        found = plugin_of(f.cls) if f.cls is not None else None
        return plugin_doc(*found) if found else ""
    if w == "choice":
        return _choice(f)
    if w in ("def", "ref") and f.symbol is not None:
        return _symbol(a, f.symbol)
    if w == "quantity":
        return _quantity(f.node, f.expected)
    if w == "unit":
        return _unit(f.node.unit)
    if w == "time":
        return _time(a, f)
    if w == "let":
        return _let(a, f.node)
    if w == "t0":
        t0 = a.t0
        return "**T0**, the mission epoch" + (f": {_iso(t0)}" if t0 is not None else "")
    if w == "epoch":
        return _epoch(f.node)
    if w == "target_quantity":
        return _target_quantity(f.node.name)
    if w == "call":
        name = f.node.name
        if name in GEOMETRIC_DOCS:
            return (
                f"**`{name}(BODY)`**: a geometric event, {GEOMETRIC_DOCS[name]}; "
                "resolved when the trajectory gets there."
                + ("" if name == "impact" else f" `{name}(BODY, N)`: its N-th occurrence, counted from the initial state.")
            )
        return CALL_DOCS.get(name, "")
    if w == "quantity_name":
        return quantity_doc(f.node.name)
    return ""  # keywords: their meaning is in the item's or key's hover


def _quantity_line(name: str) -> str:
    """A quantity of stdlib/quantities.py: its call form, doc and dimension."""
    q = quantities.QUANTITIES.get(name)
    return "" if q is None else f"**`{name}(BODY)`**: {q.doc} ({q.dimension.replace('_', ' ')}; stdlib/quantities.py)"


def _target_quantity(name: str) -> str:
    """A quantity of a targeting goal or cost (stdlib/quantities.py, model/targeting.py)."""
    if name in quantities.QUANTITIES:
        return _quantity_line(name)
    if name in TIME_QUANTITIES:
        return f"**`{name}(EVENT)`**: {TIME_QUANTITIES[name]} (duration)"
    if name in COSTS:
        dim, doc = COSTS[name]
        return f"**`{name}`**: {doc} ({dim})"
    return ""


def quantity_doc(name: str) -> str:
    """A quantity of stdlib/quantities.py, as a stopping condition reads it."""
    line = _quantity_line(name)
    return line and (f"{line}; `when {name}(BODY) < VALUE` is the epoch it crosses the value (downward; "
                     "`>` upward, `==` either way).")


def _let(a: Analysis, item: st.Item) -> str:
    """`let NAME = EXPR`: the value it evaluates to, in mis units."""
    lets = lets_of(a.document.items, [])
    if item.name not in lets:
        return f"**`{item.name}`**: a named value (not evaluated: see its diagnostic)"
    x, dim = lets[item.name]
    name = dimension_name(dim)
    unit = mis_unit(name) if name in DIMENSIONS else getattr(as_value(x, dim, item.span), "unit", "")
    text = f"{x:.10g} {unit}" if unit and unit != "1" else f"{x:.10g}"
    return f"**`{item.name}`** = {text}\n\n{name.replace('_', ' ')}"


def _choice(f: Fact) -> str:
    node = f.node
    if isinstance(node, st.Statement):  # a discriminator: the statement's first argument
        node = node.args[0] if node.args else None
    word = node.name if isinstance(node, st.Name) else ""
    exp = f.expected or Expected("any")
    parts = [f"**`{word}`**"]
    if f.cls is not None:
        doc = class_doc(f.cls)
        if doc:
            parts.append(doc)
    if f.key is not None and f.key.description:
        parts.append(f"`{f.key.key}`: {f.key.description}")
    if exp.choices:
        parts.append("One of " + ", ".join(f"`{c}`" for c in exp.choices) + ".")
    elif exp.models:
        parts.append("One of " + ", ".join(f"`{c}`" for c in choices_of(exp.models)) + ".")
    return "\n\n".join(parts)


def _symbol(a: Analysis, s: Symbol) -> str:
    if s.kind == "body":
        b = BODIES.get(s.name)
        if b is None:
            return f"unknown body `{s.name}`"
        soi = soi_radius(s.name)
        return f"**{s.name}** (body)\n\nGM {b.gm:.12g} km^3/s^2, equatorial radius {b.radius:g} km" + (
            f", sphere of influence {soi:.6g} km" if soi != float("inf") else ""
        )
    found = a.index.definition_of(s.kind, s.name)
    if found is None:
        return f"**`{s.name}`**: no {s.kind} of this name is declared"
    line = a.text.split("\n")[found.span.line - 1].strip()
    parts = [
        f"**{s.kind} `{s.name}`**" + (" (unnamed: named by its kind)" if found.implicit else ""),
        f"```mis\n{line}\n```",
        f"defined on line {found.span.line}",
    ]
    graph = a.graph
    if s.kind == "event" and graph is not None and s.name in graph.nodes:
        node = graph.nodes[s.name]
        if node.et is not None:
            parts.append(f"at {_iso(node.et)}")
        elif node.dynamic:
            parts.append(
                f"at {describe_root(node.root)}" + _offset_text(node.offset) + ", found during the run"
            )
    return "\n\n".join(parts)


def _quantity(q: st.Quantity, exp: Expected | None) -> str:
    unit = q.unit
    try:
        u = parse_unit(unit)
    except UnitError as e:
        return str(e)
    dim = exp.dim if exp is not None and exp.dim else dimension_name(u.dimension)
    try:
        factor = convert(1.0, unit, dim) if exp is not None and exp.dim else u.factor
    except UnitError as e:
        return str(e)
    target = mis_unit(dim) if exp is not None and exp.dim or dim in _named_dims() else ""
    mag = q.magnitude
    if isinstance(mag, st.Number):
        value = f"{mag.value * factor:.12g}"
        written = f"{mag.text} {unit}"
    elif isinstance(mag, st.ListValue):
        nums = [
            x.value
            if isinstance(x, st.Number)
            else -x.operand.value
            if isinstance(x, st.Neg) and isinstance(x.operand, st.Number)
            else None
            for x in mag.items
        ]
        if any(n is None for n in nums):
            return ""
        value = "[" + ", ".join(f"{n * factor:.12g}" for n in nums) + "]"
        written = "[" + ", ".join(f"{n:g}" for n in nums) + f"] {unit}"
    else:
        return ""
    head = f"**{written}** = {value} {target}".rstrip()
    what = describe_expected(exp) if exp is not None and exp.dim else dim.replace("_", " ")
    return f"{head}\n\n{what}"


def _named_dims() -> set[str]:
    from mis.interpreter.frontend.units import DIMENSIONS

    return set(DIMENSIONS)


def _unit(unit: str) -> str:
    try:
        u = parse_unit(unit)
    except UnitError as e:
        return str(e)
    dim = dimension_name(u.dimension)
    target = mis_unit(dim) if dim in _named_dims() else ""
    return f"**`{unit}`**: {dim.replace('_', ' ')}; 1 {unit} = {u.factor:.12g} {target}".rstrip()


def _iso(et: float) -> str:
    return f"{et_to_iso(et)} (UTC; ET {et:.3f} s, TDB seconds past J2000)"


def _offset_text(seconds: float) -> str:
    if not seconds:
        return ""
    sign = "+" if seconds > 0 else "-"
    return f" {sign} {abs(seconds):g} s"


def _epoch(e: st.Epoch) -> str:
    try:
        et = to_et(e.text, e.scale or "UTC")
    except EpochError as err:
        return str(err)
    return f"**{e.text} {e.scale or 'UTC'}** = {_iso(et)}"


def _time(a: Analysis, f: Fact) -> str:
    """The epoch of a time expression, when it is known before the run."""
    graph = a.graph
    if f.event is not None and graph is not None and f.event in graph.nodes:
        node = graph.nodes[f.event]
        if node.et is not None:
            return f"**at {_iso(node.et)}**" + _after_t0(a, node.et)
        if node.dynamic:
            return (
                f"at {describe_root(node.root)}"
                + _offset_text(node.offset)
                + (": a condition, located" if node.root[1] == "when" else ": a geometric event, found")
                + " when the trajectory gets there"
            )
    try:
        spec = time_spec(f.node)
    except _Bad as bad:
        return bad.message
    base, offset = spec["base"], spec["offset"]
    if base == "T0":
        t0 = a.t0
        return f"**at {_iso(t0 + offset)}**" + _after_t0(a, t0 + offset) if t0 is not None else ""
    if base == "epoch":
        try:
            et = to_et(spec["epoch"]["iso"], spec["epoch"]["scale"]) + offset
        except EpochError as err:
            return str(err)
        return f"**at {_iso(et)}**" + _after_t0(a, et)
    if base == "event":
        node = graph.nodes.get(spec["event"]) if graph is not None else None
        if node is not None and node.et is not None:
            return f"**at {_iso(node.et + offset)}**" + _after_t0(a, node.et + offset)
        if node is not None and node.dynamic:
            return f"{spec['event']}{_offset_text(offset)}: after a geometric event, found during the run"
        return ""
    if base == "condition":
        return "a condition, located when the trajectory gets there"
    return (
        f"at {spec['geometric']}({spec['body']}){_offset_text(offset)}: a geometric event, "
        "found when the trajectory gets there"
    )


def _after_t0(a: Analysis, et: float) -> str:
    t0 = a.t0
    if t0 is None:
        return ""
    dt = et - t0
    return f"  \nT0 {'+' if dt >= 0 else '-'} {abs(dt):.6g} s ({abs(dt) / 3600:.6g} h)"
