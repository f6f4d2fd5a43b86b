"""`scan NAME { vary ...; output ... }`: the points of a parameter scan and their checks (issue 15).

A scan is a list of runs of the same file, each with its own `--set` overrides (overrides.py):
`vary PATH from A to B step S` (A, A+S, ... up to B inclusive; A and B numbers, quantities, or
`NAME ± quantity` with the same NAME, e.g. `injection + 5 h`), `vary PATH over [v1, v2, ...]`
(each value in .mis syntax, as written) and `vary PATH { v1; v2 { ... } }` (one value per line, for
values with a block: a plugin and its parameters) give each variable its values; `grid` (the default)
crosses them (the first variable is the slowest, MAESTRO's primary "P="), `zip` pairs them
(equal lengths); `output NAME ...` lists the summary quantities to tabulate (OUTPUTS below).

A point is `PATH=VALUE` text, applied exactly as `mis run FILE --set PATH=VALUE` applies it, so a
point is that run. `check` finds what is wrong with a scan from its text alone (a path that names
nothing, an empty range, an unknown output), cheaply enough for every check of the file;
`check_values` also checks every value of every variable as its own override (the diagnostics
of a bad value positioned at the value in the scan), which `mis check` and `mis run --scan` do.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from mis.grammar import syntax as st
from mis.grammar.diagnostics import Diagnostic, Source, Span, did_you_mean
from mis.interpreter.frontend.overrides import apply
from mis.interpreter.frontend.units import UnitError, dimension_name, parse_unit

MAX_POINTS = 10_000  # a scan of more points is refused at check time (guards.MAX_SAMPLES-like)

SCAN_KEYS: dict[str, str] = {
    "vary": "`vary PATH from A to B step S` or `vary PATH over [v1, v2, ...]`: a variable of the scan "
            "(PATH as `--set` takes it; a path of more than two names as a string).",
    "output": "`output NAME ...`: the summary quantities to tabulate (EVENT.dv, EVENT.fuel, EVENT.e, "
              "total.fuel, ca.r, ...).",
    "grid": "Cross the variables (the default): every combination, the first variable slowest.",
    "zip": "Pair the variables one to one (equal numbers of values).",
}

# EVENT.QTY: a quantity of one event of the scenario, by its name (the unit it is tabulated in, what it is)
EVENT_QUANTITIES: dict[str, tuple[str, str]] = {
    "dv": ("m/s", "the event's ΔV (`dv_m_s`), or the sum over the burns it made (a trim's, an insertion's)"),
    "fuel": ("kg", "the fuel it used (`fuel_kg`), or the sum over its burns"),
    "burn": ("s", "its burn time (`burn_s`), or the sum over its burns"),
    "t": ("h", "its epoch, in hours after the first initial event (a midcourse's ignition time)"),
    "a": ("km", "semi-major axis of the osculating elements after the event (after its last burn)"),
    "e": ("", "eccentricity, after the event"),
    "i": ("deg", "inclination, after the event (to the frame of its `elements`)"),
    "rp": ("km", "periapsis radius, after the event"),
    "ra": ("km", "apoapsis radius, after the event (empty for a hyperbola)"),
    "r": ("km", "radius at the event"),
    "raan": ("deg", "right ascension of the ascending node, after the event"),
    "argp": ("deg", "argument of periapsis, after the event"),
    "bt": ("km", "B·T of the event's B-plane (a predict's)"),
    "br": ("km", "B·R of the event's B-plane"),
    "b": ("km", "|B| of the event's B-plane"),
    "c3": ("km^2/s^2", "C3 of the event's B-plane"),
    "rca": ("km", "closest-approach radius of the event's B-plane"),
    "inc": ("deg", "approach inclination of the event's B-plane"),
    "sun_angle": ("deg", "the spin-axis/Sun angle at its (first) burn's ignition (`constraints`)"),
    "sun_margin": ("deg", "the least margin of the Sun-angle window over its burns (< 0: violated)"),
    "visibility_margin": ("deg", "the least elevation margin of its required stations over its burns "
                                 "(< 0: violated)"),
}
# GROUP.QTY: a quantity of the whole run
RUN_QUANTITIES: dict[str, tuple[str, str]] = {
    "total.fuel": ("kg", "the fuel of every burn of the run (the sum of the events' `fuel_kg`)"),
    "total.dv": ("m/s", "the ΔV of every burn that used fuel (midcourses, trims; not a solid retro)"),
    "total.trim_dv": ("m/s", "the ΔV of every trim's burns"),
    "total.trim_fuel": ("kg", "the fuel of every trim's burns"),
    "ca.tf": ("h", "the time of the first insertion (the closest approach it fires at) after the first "
                   "initial event"),
    "ca.r": ("km", "the radius at the first insertion's burn (the closest-approach radius when it fires at "
                   "periapsis)"),
    "ca.i": ("deg", "the inclination after the first insertion (the approach inclination for an in-plane "
                    "retro)"),
}


@dataclass
class Variable:
    """One `vary`: the override path and its values as .mis text, with where they are written."""

    path: str
    values: list[str]
    path_span: Span
    span: Span  # the values: the range `from A to B step S`, or the list
    value_spans: list[Span] = field(default_factory=list)  # each value of a list (the range's span otherwise)
    unit: str | None = None  # the unit of `numbers` (a range's step's; "" for plain numbers; None: not numeric)
    numbers: list[float | None] = field(default_factory=list)  # each value as a number in `unit`, or None
    anchor: str | None = None  # the name the numbers count from (`injection` of injection + 5 h)
    is_range: bool = False


@dataclass
class Scan:
    """A scan declaration: its variables, how they combine, the outputs, and its points."""

    name: str
    span: Span
    name_span: Span
    variables: list[Variable]
    combine: str  # 'grid' | 'zip'
    outputs: list[str]
    output_spans: list[Span] = field(default_factory=list)

    @property
    def points(self) -> list[tuple[int, ...]]:
        """Each point as the index of its value in each variable; grid: the first variable slowest."""
        sizes = [len(v.values) for v in self.variables]
        if not sizes:
            return []
        if self.combine == "zip":
            return [(k,) * len(sizes) for k in range(min(sizes))]
        out: list[tuple[int, ...]] = [()]
        for n in sizes:
            out = [p + (k,) for p in out for k in range(n)]
        return out

    def overrides(self, point: Sequence[int]) -> list[str]:
        """The `--set` texts of a point."""
        return [f"{v.path}={v.values[k]}" for v, k in zip(self.variables, point, strict=True)]

    def to_json(self) -> dict:
        return {"name": self.name, "combine": self.combine, "outputs": list(self.outputs),
                "variables": [{"path": v.path, "values": list(v.values), "unit": v.unit, "numbers": v.numbers,
                               "anchor": v.anchor} for v in self.variables]}


def scan_items(doc: st.Document) -> list[st.Item]:
    return [i for i in doc.items if i.category == "declaration" and i.keyword == "scan"]


def scans(doc: st.Document, source: Source, events: Sequence[str] = ()) -> tuple[list[Scan], list[Diagnostic]]:
    """The scans of a parsed file and what is wrong with them (their text only: paths, ranges, outputs).
    `events` are the scenario's event names (the EVENT of an output EVENT.QTY)."""
    out, diags, seen = [], [], {}
    for item in scan_items(doc):
        if item.name is None:
            diags.append(Diagnostic("a scan has a name: scan NAME { vary ...; output ... }", item.keyword_span,
                                    code="scan"))
            continue
        if item.name in seen:
            diags.append(Diagnostic(f"a second scan '{item.name}'", item.name_span, code="scan",
                                    hints=(f"the first is on line {seen[item.name].line}",)))
            continue
        seen[item.name] = item.name_span
        scan = _scan(item, source, events, diags)
        if scan is not None:
            out.append(scan)
    return out, diags


def _scan(item: st.Item, source: Source, events: Sequence[str], diags: list[Diagnostic]) -> Scan | None:
    combine, variables, outputs, spans = "grid", [], [], []
    before = len(diags)
    for s in item.block.statements if item.block else ():
        if s.key in ("grid", "zip") and not s.args and s.block is None:
            combine = s.key
        elif s.key == "vary":
            v = _variable(s, source, diags)
            if v is not None:
                variables.append(v)
        elif s.key == "output":
            for name, span in _output_names(s, diags):
                problem = output_problem(name, events)
                if problem is not None:
                    diags.append(Diagnostic(problem[0], span, code="scan", hints=problem[1]))
                outputs.append(name)
                spans.append(span)
        else:
            guess = did_you_mean(s.key, ["vary", "grid", "zip", "output"])
            diags.append(Diagnostic(f"'{s.key}' is not a statement of a scan", s.key_span, code="scan",
                                    hints=(f"did you mean '{guess}'?",) if guess else
                                    ("a scan has: vary PATH from A to B step S | vary PATH over [...]; grid | zip; "
                                     "output NAME ...",)))
    span = item.name_span or item.keyword_span
    if not variables and len(diags) == before:
        diags.append(Diagnostic(f"scan '{item.name}' varies nothing", span, code="scan",
                                hints=("vary PATH from A to B step S, or vary PATH over [v1, v2]",)))
    scan = Scan(item.name, item.span, span, variables, combine, outputs, spans)
    if len(diags) == before:
        _check_shape(scan, diags)
    return scan if len(diags) == before else None


def _check_shape(scan: Scan, diags: list[Diagnostic]) -> None:
    paths: dict[str, Span] = {}
    for v in scan.variables:
        if v.path in paths:
            diags.append(Diagnostic(f"'{v.path}' is varied twice in scan '{scan.name}'", v.path_span, code="scan"))
        paths[v.path] = v.path_span
    sizes = {len(v.values) for v in scan.variables}
    if scan.combine == "zip" and len(sizes) > 1:
        diags.append(Diagnostic(f"zip pairs values one to one, but the variables of scan '{scan.name}' have "
                                f"{', '.join(str(len(v.values)) for v in scan.variables)} values", scan.name_span,
                                code="scan", hints=("give each the same number of values, or cross them: grid",)))
    n = math.prod(len(v.values) for v in scan.variables) if scan.combine == "grid" else min(sizes, default=0)
    if n > MAX_POINTS:
        diags.append(Diagnostic(f"scan '{scan.name}' has {n:,} points: at most {MAX_POINTS:,} are allowed",
                                scan.name_span, code="scan", hints=("use fewer values or a larger step",)))


def _output_names(s: st.Statement, diags: list[Diagnostic]) -> list[tuple[str, Span]]:
    args = list(s.args)
    if len(args) == 1 and isinstance(args[0], st.ListValue):
        args = list(args[0].items)
    out = []
    for a in args:
        if isinstance(a, st.Attr):
            out.append((f"{a.obj}.{a.attr}", a.span))
        elif isinstance(a, st.String):
            out.append((a.value, a.span))
        else:
            diags.append(Diagnostic("an output is a dotted name: EVENT.QTY (mc1.dv, loi.e) or total.fuel, ca.r",
                                    getattr(a, "span", s.key_span), code="scan"))
    if not s.args:
        diags.append(Diagnostic("output lists the quantities to tabulate: output mc1.dv total.fuel", s.key_span,
                                code="scan"))
    return out


def output_problem(name: str, events: Sequence[str]) -> tuple[str, tuple[str, ...]] | None:
    """Why `name` is not an output of a scan of a scenario with these events, or None."""
    if name in RUN_QUANTITIES:
        head = name.split(".")[0]
        if head in events:
            return (f"'{name}' is ambiguous: the scenario has an event '{head}'",
                    (f"rename the event; {head}.* names the run's quantities ({', '.join(RUN_QUANTITIES)})",))
        return None
    head, _, qty = name.partition(".")
    if head in ("total", "ca"):
        guess = did_you_mean(name, list(RUN_QUANTITIES))
        return (f"no output '{name}'", (f"did you mean '{guess}'?",) if guess else
                (f"the run's quantities: {', '.join(RUN_QUANTITIES)}",))
    if head not in events:
        guess = did_you_mean(head, list(events))
        return (f"no event '{head}' in the scenario", (f"did you mean '{guess}.{qty}'?",) if guess else
                (f"the events: {', '.join(events)}; or the run's quantities {', '.join(RUN_QUANTITIES)}",))
    if qty not in EVENT_QUANTITIES:
        guess = did_you_mean(qty, list(EVENT_QUANTITIES))
        return (f"no quantity '{qty}' of an event", (f"did you mean '{head}.{guess}'?",) if guess else
                (f"an event's quantities: {', '.join(EVENT_QUANTITIES)}",))
    return None


def output_unit(name: str) -> str:
    if name in RUN_QUANTITIES:
        return RUN_QUANTITIES[name][0]
    return EVENT_QUANTITIES.get(name.partition(".")[2], ("",))[0]


# --- one variable --------------------------------------------------------------------------------


def _path(a: st.Arg) -> str | None:
    if isinstance(a, st.Attr):
        return f"{a.obj}.{a.attr}"
    if isinstance(a, st.String):
        return a.value
    if isinstance(a, st.Name):
        return a.name
    return None


def _variable(s: st.Statement, source: Source, diags: list[Diagnostic]) -> Variable | None:
    """`vary PATH from A to B step S` or `vary PATH over [v1, v2, ...]`."""
    args = list(s.args)
    path = _path(args[0]) if args else None
    if path is None:
        diags.append(Diagnostic("vary names a field: vary mc1.at from injection + 5 h to injection + 45 h step 5 h"
                                " (a path of more than two names as a string: \"spacecraft.rae_b.mass\")",
                                getattr(args[0], "span", s.key_span) if args else s.key_span, code="scan"))
        return None
    path_span = args[0].span
    if s.block is not None and len(args) == 1:  # vary PATH { v1; v2 { ... } }: values that take a block
        if not s.block.statements:
            diags.append(Diagnostic(f"'{path}' varies over no values", s.block.span, code="scan"))
            return None
        values = [source.text[v.span.start:v.span.end] for v in s.block.statements]
        return Variable(path, values, path_span, s.block.span, [v.span for v in s.block.statements],
                        None, [None] * len(values))
    kw = {a.keyword: a for a in args[1:] if isinstance(a, st.KeywordArg)}
    if "over" in kw and len(args) == 2:
        items = kw["over"].value
        if not isinstance(items, st.ListValue):
            diags.append(Diagnostic("over takes a list of values: over [v1, v2, ...]", items.span, code="scan"))
            return None
        if not items.items:
            diags.append(Diagnostic(f"'{path}' varies over no values", items.span, code="scan",
                                    hints=("give at least one value: over [v1, v2]",)))
            return None
        values = [source.text[v.span.start:v.span.end] for v in items.items]
        unit, numbers, anchor = _numbers(items.items, source)
        return Variable(path, values, path_span, items.span, [v.span for v in items.items], unit, numbers, anchor)
    rest = args[1:]
    if len(rest) == 3 and isinstance(rest[2], st.BinOp) and rest[2].op == "-" and isinstance(rest[2].left, st.Name) \
            and rest[2].left.name == "step":  # `step -20 min` parses as the difference `step - 20 min`
        neg = rest[2]
        rest = [rest[0], rest[1], neg.left, st.Neg(neg.right, Span.cover(neg.left.span, neg.right.span))]
    if (len(rest) == 4 and isinstance(rest[0], st.KeywordArg) and rest[0].keyword == "from"
            and isinstance(rest[1], st.KeywordArg) and rest[1].keyword == "to"
            and isinstance(rest[2], st.Name) and rest[2].name == "step" and not isinstance(rest[3], st.KeywordArg)):
        span = Span.cover(rest[0].span, rest[3].span)
        try:
            values, unit, numbers, anchor = _range(rest[0].value, rest[1].value, rest[3], source, span)
        except _RangeError as e:
            diags.append(Diagnostic(e.message, e.span, code="scan", hints=e.hints))
            return None
        return Variable(path, values, path_span, span, [span] * len(values), unit, numbers, anchor, True)
    diags.append(Diagnostic(f"vary {path}: give its values as from A to B step S, or over [v1, v2, ...]",
                            Span.cover(path_span, args[-1].span if len(args) > 1 else path_span), code="scan"))
    return None


class _RangeError(Exception):
    def __init__(self, message: str, span: Span, hints: tuple[str, ...] = ()):
        super().__init__(message)
        self.message, self.span, self.hints = message, span, hints


def _term(v: st.Value, source: Source) -> tuple[str | None, float, str | None]:
    """A range bound as (anchor text or None, value in mis units, its unit text or None)."""
    if isinstance(v, st.Neg):
        anchor, x, unit = _term(v.operand, source)
        if anchor is None:
            return None, -x, unit
    elif isinstance(v, st.Number):
        return None, v.value, None
    elif isinstance(v, st.Quantity) and isinstance(v.magnitude, st.Number):
        try:
            return None, v.magnitude.value * parse_unit(v.unit).factor, v.unit
        except UnitError as e:
            raise _RangeError(str(e), v.unit_span) from None
    elif isinstance(v, st.BinOp) and v.op in "+-" and isinstance(v.right, (st.Number, st.Quantity, st.Neg)):
        anchor, x, unit = _term(v.right, source)
        if anchor is None and not isinstance(v.left, (st.Number, st.Quantity)):
            return source.text[v.left.span.start:v.left.span.end], x if v.op == "+" else -x, unit
    raise _RangeError("a range bound is a number, a quantity, or NAME ± quantity (injection + 5 h)",
                      getattr(v, "span", None))


def _numbers(items: Sequence[st.Value], source: Source) -> tuple[str | None, list[float | None], str | None]:
    """The values of a list as numbers in the first one's unit, when all are numbers or quantities of
    one dimension counted from one name; else (None, [None...], None): the values are labels."""
    try:
        terms = [_term(v, source) for v in items]
    except _RangeError:
        return None, [None] * len(items), None
    units = {parse_unit(u).dimension if u else None for _, _, u in terms}
    if len({a for a, _, _ in terms}) > 1 or len(units) > 1:
        return None, [None] * len(items), None
    unit = terms[0][2] or ""
    factor = parse_unit(unit).factor if unit else 1.0
    return unit, [x / factor for _, x, _ in terms], terms[0][0]


def _range(a: st.Value, b: st.Value, s: st.Value, source: Source,
           span: Span) -> tuple[list[str], str, list[float | None], str | None]:
    (anchor_a, x0, unit_a), (anchor_b, x1, unit_b) = _term(a, source), _term(b, source)
    anchor_s, step, unit = _term(s, source)
    if anchor_s is not None:
        raise _RangeError("the step is a number or a quantity (5 h), not a time", s.span)
    if anchor_a != anchor_b:
        raise _RangeError(f"the range starts at '{anchor_a or 'a plain value'}' but ends at "
                          f"'{anchor_b or 'a plain value'}': give both ends from the same name", span)
    dims = {parse_unit(u).dimension if u else None for u in (unit_a, unit_b, unit)}
    if len(dims) > 1:
        names = sorted(dimension_name(d) if d else "plain number" for d in dims)
        raise _RangeError(f"the range mixes {' and '.join(names)}: give A, B and the step in one dimension", span)
    if step == 0 or not math.isfinite(step):
        raise _RangeError("the step of a range is not zero", s.span)
    count = math.floor((x1 - x0) / step * (1 + 1e-12) + 1e-9) + 1
    factor = parse_unit(unit).factor if unit else 1.0
    if count < 1:
        u = f" {unit}" if unit else ""
        raise _RangeError(f"the range is empty: from {x0 / factor:g}{u} to {x1 / factor:g}{u} in steps of "
                          f"{step / factor:g}{u} has no value", span,
                          ("the step goes from A towards B: change its sign or swap A and B",))
    if count > MAX_POINTS:
        raise _RangeError(f"the range has {count:,} values: at most {MAX_POINTS:,}", span)
    values, numbers = [], []
    for k in range(count):
        x = float(f"{(x0 + k * step) / factor:.12g}")
        text = f"{x:.12g}".replace("e+", "e") + (f" {unit}" if unit else "")
        if anchor_a is not None:
            text = f"{anchor_a} {'-' if x < 0 else '+'} {text.lstrip('-')}"
        values.append(text)
        numbers.append(x)
    return values, unit or "", numbers, anchor_a


# --- checks against the file ----------------------------------------------------------------------


def path_problems(scan: Scan, source: Source, base: Sequence[str] = ()) -> list[Diagnostic]:
    """Each variable's path resolved in the file as an override (overrides.apply: no parse of the
    value), its problems positioned at the path in the scan."""
    out = []
    for v in scan.variables:
        applied = apply(source, [*base, f"{v.path}={v.values[0]}"])
        for d in applied.diagnostics:
            out.append(Diagnostic(d.message, v.path_span, code="scan", hints=d.hints))
    return out


def check_values(scan: Scan, source: Source, base: Sequence[str] = (), allow: Sequence = ()) -> list[Diagnostic]:
    """Every value of every variable checked as the override `PATH=VALUE` of the file (with the
    overrides `base` before it): the errors each gives, positioned at the value in the scan."""
    from mis.interpreter.frontend.session import with_overrides

    out: list[Diagnostic] = []
    reference = with_overrides(source, list(base), allow=allow) if base else None
    known = {d.message for d in (reference.diagnostics if reference else ())}
    for v in scan.variables:
        for value, span in dict(zip(v.values, v.value_spans, strict=True)).items():
            checked = with_overrides(source, [*base, f"{v.path}={value}"], allow=allow)
            errors = [d for d in checked.diagnostics if d.severity == "error" and d.message not in known]
            out.extend(Diagnostic(f"{v.path}={value}: {d.message}", span, code="scan", hints=d.hints)
                       for d in errors)
            if errors and v.is_range:  # a range's values fail alike: the first says it
                break
    return out
