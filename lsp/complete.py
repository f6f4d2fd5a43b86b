"""Completion at the cursor, as plain data: keywords the parser accepts there, the statement
keys of the enclosing block (from the model), plugin names and parameters, the values a
field takes (its choices, body names, names of declared stations, events, ...), units of
the dimension a quantity must have, and time expressions."""

from __future__ import annotations

from dataclasses import dataclass

from mis.grammar.format import Tok
from mis.interpreter.frontend.lower import _field_by_key
from mis.interpreter.frontend.model.scenario import NoPlugin
from mis.interpreter.frontend.model.targeting import COSTS, TIME_QUANTITIES, Control, Cost, Goal
from mis.interpreter.frontend.model.types import GEOMETRIC_EVENTS
from mis.grammar.syntax import parse
from mis.interpreter.frontend.units import units_for
from mis.lsp.context import (
    COVARIANCE_KEYS,
    KEYWORDS,
    TIMESCALES,
    Arg,
    Context,
    _ends_operand,
    accepted_keywords,
    context,
    model_expected,
    split_args,
    statement_class,
)
from mis.lsp.docs import item_doc, key_doc
from mis.lsp.index import DURATION, Index, build
from mis.lsp.model_info import (
    ANY,
    Expected,
    KeyInfo,
    block_keys,
    choices_of,
    describe_expected,
    discriminator,
    expected,
    item_class,
    key_info,
)
from mis.stdlib import catalog, quantities
from mis.stdlib.bodies import BODIES, BODY_NAMES


@dataclass(frozen=True, slots=True)
class Completion:
    """kind: keyword, key, plugin, value, unit, reference, event, body, function."""

    label: str
    kind: str
    detail: str = ""
    documentation: str = ""  # markdown
    insert_text: str | None = None
    sort: str = ""
    replace: tuple[int, int] | None = None  # offsets of the text the completion replaces


def complete(text: str, offset: int, index: Index | None = None) -> list[Completion]:
    """The completions at a code-point offset of `text`. `index` gives the declared names
    (the last analysis of the file); without it the text is parsed here."""
    ctx = context(text, offset)
    if ctx.inert:
        return []
    if index is None:
        index = build(parse(text))
    items = _Completer(text, ctx, index).run()
    seen: set[str] = set()
    out = []
    for c in items:
        if c.label not in seen:
            seen.add(c.label)
            out.append(
                Completion(
                    c.label,
                    c.kind,
                    c.detail,
                    c.documentation,
                    c.insert_text,
                    c.sort or f"5{len(out):04d}",
                    ctx.replace,
                )
            )
    return out


class _Completer:
    def __init__(self, text: str, ctx: Context, index: Index):
        self.text, self.ctx, self.index = text, ctx, index

    def run(self) -> list[Completion]:
        ctx = self.ctx
        if self.in_scan():
            return self.scan_statement()
        if not ctx.tokens:
            if ctx.depth == 0:
                return self.item_keywords()
            if ctx.in_covariance:
                return [Completion(k, "key", "covariance") for k in COVARIANCE_KEYS]
            return self.keys()
        if ctx.depth == 0:
            return self.header()
        if ctx.in_covariance:
            key = ctx.tokens[0].text
            dim = {"sigma_r": "length", "sigma_v": "velocity"}.get(key)
            arg, _, _ = self.position(split_args(ctx.tokens[1:]))
            return self.value(arg, Expected("quantity", dim=dim) if dim else ANY)
        return self.statement()

    # -- scans (interpreter/frontend/scans.py: not a model block)
    def in_scan(self) -> bool:
        frames = self.ctx.frames
        return len(frames) == 1 and bool(frames[0].tokens) and frames[0].tokens[0].text == "scan"

    def scan_statement(self) -> list[Completion]:
        from mis.interpreter.frontend.scans import EVENT_QUANTITIES, RUN_QUANTITIES, SCAN_KEYS

        toks = self.ctx.tokens
        if not toks:
            return [Completion(k, "key", "scan", doc) for k, doc in SCAN_KEYS.items()]
        if toks[0].text != "output":
            return []
        if len(toks) >= 2 and toks[-1].text == "." and toks[-2].kind == "word":
            head = toks[-2].text
            return [Completion(n.split(".", 1)[1], "choice", unit, doc) for n, (unit, doc) in RUN_QUANTITIES.items()
                    if n.startswith(head + ".")] or \
                [Completion(q, "choice", unit, doc) for q, (unit, doc) in EVENT_QUANTITIES.items()]
        events = sorted({sym.name for sym in self.index.symbols if sym.kind == "event" and sym.definition})
        return [*(Completion(n, "choice", unit, doc) for n, (unit, doc) in RUN_QUANTITIES.items()),
                *(Completion(f"{e}.dv", "choice", "m/s", f"`{e}`: " + EVENT_QUANTITIES["dv"][1]) for e in events)]

    # -- items and keys
    def item_keywords(self) -> list[Completion]:
        out = []
        for word in accepted_keywords(self.text, self.ctx):
            cls = item_class(word)
            kind = "declaration" if word in _decl_words() else "schedule" if word == "measure" else "event"
            out.append(Completion(word, "keyword", kind, item_doc(word, cls)))
        return out

    def keys(self) -> list[Completion]:
        cls = self.ctx.cls
        if cls is None:
            return []
        out = []
        keys = [k for k in block_keys(cls) if not (k.field and k.field in cls.plugin_lists)]
        for i, k in enumerate(keys):
            detail = describe_expected(k.expected) if k.plugin is None else f"{k.plugin[0]} plugin"
            out.append(
                Completion(
                    k.key,
                    "plugin" if k.plugin else "key",
                    detail + (" (required)" if k.required else ""),
                    key_doc(k),
                    sort=f"{0 if k.required else 1}{i:03d}",
                )
            )
        return out

    # -- item headers
    def header(self) -> list[Completion]:
        toks = self.ctx.tokens
        head = toks[0].text
        rest = toks[1:]
        if head in _decl_words():
            if not rest and self.ctx.spaced:
                cls = item_class(head)
                if cls is not None and cls.positional and cls.positional[0] != "title":
                    return self.start(expected(cls, cls.positional[0]))
            return []
        if head == "measure":
            if not rest:
                return []
            return self.timing(
                rest[1:],
                {
                    "from": Expected("time"),
                    "to": Expected("time"),
                    "every": DURATION,
                    "at": Expected("list", item=Expected("time")),
                },
            )
        if rest and rest[0].kind == "word" and rest[0].text not in KEYWORDS:
            rest = rest[1:]  # the event's name
        elif not rest and not self.ctx.spaced:
            return []
        return self.timing(rest, {"at": Expected("time"), "after": Expected("time")}, after=True)

    def timing(
        self, toks: list[Tok], by_keyword: dict[str, Expected], after: bool = False
    ) -> list[Completion]:
        when = _after_when(toks)
        if when is not None:
            return self.condition(when)
        args = split_args(toks)
        arg, _, fresh = self.position(args)
        if arg is None or (fresh and arg.keyword is None):
            return self.keywords(set(by_keyword))
        exp = by_keyword.get(arg.keyword or "", ANY)
        return self.value(arg, exp, after=after and arg.keyword == "after")

    # -- statements
    def statement(self) -> list[Completion]:
        cls = self.ctx.cls
        key = self.ctx.tokens[0]
        if cls is None or key.kind != "word":
            return []
        ki = key_info(cls, key.text)
        if ki is None:
            return []
        when = _after_when(self.ctx.tokens[1:])
        if when is not None and ki.expected.kind == "time":
            return self.condition(when)
        args = split_args(self.ctx.tokens[1:])
        arg, index, fresh = self.position(args)
        mexp = model_expected(ki)
        target = next((m for m in (mexp.models if mexp else ()) if m in (Control, Cost) or issubclass(m, Goal)), None)
        if target is not None:
            return self.targeting(target, arg, index, fresh)
        exp = self.expected_at(ki, args, arg, index)
        out = self.value(arg, exp) if arg is not None else self.start(exp)
        if fresh or arg is None:
            out += self.keywords(self.applicable_keywords(ki, args))
        return out

    def expected_at(self, ki: KeyInfo, args: list[Arg], arg: Arg | None, index: int) -> Expected:
        """What the argument at the cursor is: positional `index`, or the keyword's field."""
        mexp = model_expected(ki)
        words = [t for a in args for t in a.tokens]
        if arg is not None and arg.keyword is not None:
            if mexp is not None:
                sub = statement_class(ki, words)
                name = _field_by_key(sub, arg.keyword) if sub is not None else None
                return expected(sub, name) if sub is not None and name else ANY
            if ki.expected.kind == "profile" and arg.keyword == "over":
                return DURATION
            return ANY
        if mexp is not None:
            if ki.plugin is not None:
                sub = mexp.models[0]
                name = sub.positional[index + 1] if index + 1 < len(sub.positional) else None
                return expected(sub, name) if name else ANY
            if index == 0 and discriminator(mexp.models) is not None:
                return Expected("choice", choices=tuple(choices_of(mexp.models)), models=mexp.models)
            sub = statement_class(ki, words)
            if sub is None or sub is NoPlugin:
                return ANY
            name = sub.positional[index] if index < len(sub.positional) else None
            return expected(sub, name) if name else ANY
        return ki.expected if index == 0 else ANY

    def targeting(self, model: type, arg: Arg | None, index: int, fresh: bool) -> list[Completion]:
        """`vary EVENT.PATH guess .. perturb .. max_step .. bounds ..`, `achieve QUANTITY(BODY) at EVENT ==
        VALUE tol TOL`, `minimize total_dv` (interpreter/frontend/model/targeting.py)."""
        toks = arg.tokens if arg is not None else []
        opened = _open_bracket(toks) if toks else None
        if opened is not None and opened[1].text == "(":
            callee = toks[opened[0] - 1].text if opened[0] > 0 else ""
            return self.names("event" if callee in TIME_QUANTITIES else "body")
        if arg is not None and arg.keyword == "at" and (not toks or (len(toks) == 1 and not fresh)):
            return self.names("event")
        if arg is not None and not fresh and toks and toks[-1].kind == "number":
            return []  # a unit follows: the lowering checks its dimension
        if index == 0 and (arg is None or (arg.keyword is None and len(toks) <= 1)):
            if model is Control:
                return self.names("event")
            names = [*quantities.names(), *TIME_QUANTITIES] + ([*COSTS] if model is Cost else [])
            return [Completion(n, "function" if n not in COSTS else "value", "quantity",
                               insert_text=n if n in COSTS else f"{n}(") for n in names]
        if model is Control:
            return [Completion(w, "keyword", "vary") for w in ("guess", "perturb", "max_step", "bounds")]
        if model is Cost:
            return self.keywords({"at"})
        return [*self.keywords({"at"}), Completion("tol", "keyword", "the goal's tolerance")]

    def applicable_keywords(self, ki: KeyInfo, args: list[Arg]) -> set[str]:
        mexp = model_expected(ki)
        if mexp is not None:
            sub = statement_class(ki, [t for a in args for t in a.tokens])
            return {k for k in KEYWORDS if sub is not None and _field_by_key(sub, k) is not None}
        if ki.expected.kind == "profile" and any(t.text == "->" for a in args for t in a.tokens):
            return {"over"}
        return set()

    def keywords(self, allowed: set[str]) -> list[Completion]:
        words = [w for w in accepted_keywords(self.text, self.ctx) if w in allowed]
        return [Completion(w, "keyword", "keyword", sort=f"3{w}") for w in words]

    # -- values
    def position(self, args: list[Arg]) -> tuple[Arg | None, int, bool]:
        """The argument at the cursor (None: a new positional one), its positional index, and
        whether the cursor starts a fresh argument."""
        if not args:
            return None, 0, True
        last = args[-1]
        index = sum(1 for a in args[:-1] if a.keyword is None)
        if not last.tokens:
            return last, index, True
        t = last.tokens[-1]
        open_brackets = sum(1 for x in last.tokens if x.text in ("[", "(")) - sum(
            1 for x in last.tokens if x.text in ("]", ")")
        )
        if (
            (self.ctx.spaced or self.ctx.prefix)
            and open_brackets <= 0
            and _ends_operand(t)
            and t.kind != "number"
            and t.text != "]"
            and t.kind != "datetime"
        ):
            return None, index + (1 if last.keyword is None else 0), True
        return last, index, False

    def value(self, arg: Arg | None, exp: Expected, after: bool = False) -> list[Completion]:
        """Completions inside (or at the start of) one argument of type `exp`."""
        if arg is None or not arg.tokens:
            return self.start(exp, after=after)
        toks = arg.tokens
        opened = _open_bracket(toks)
        if opened is not None:
            i, bracket = opened
            inner = _since_comma(toks[i + 1 :])
            if bracket.text == "(":
                callee = toks[i - 1].text if i > 0 and toks[i - 1].kind == "word" else ""
                argi = _commas(toks[i + 1 :])
                if callee in GEOMETRIC_EVENTS and not inner:
                    return self.names("body")
                if callee == "diag" and inner and inner[-1].kind == "number":
                    return self.units("length" if argi < 3 else "velocity")
                return []
            if exp.kind == "profile":  # a table row [t, v]
                if inner and inner[-1].kind == "number":
                    return self.units("duration" if _commas(toks[i + 1 :]) == 0 else exp.dim)
                return []
            item = exp.item if exp.kind == "list" and exp.item is not None and not exp.dim else ANY
            return self.value(Arg(None, inner), item, after=after)
        last = toks[-1]
        if last.kind == "op" and last.text in "+-*/" and exp.kind in ("time", "quantity", "list", "any"):
            return self.lets()
        if last.kind == "number" or last.text == "]":
            dim = "duration" if exp.kind == "time" else exp.dim
            if exp.kind == "condition":
                dim = {"dv": "velocity", "miss": "length"}.get(toks[0].text)
            return self.units(dim)
        if last.kind == "datetime":
            return [Completion(s, "value", "time scale") for s in TIMESCALES]
        return []

    def start(self, exp: Expected, after: bool = False) -> list[Completion]:
        """Completions where a value of type `exp` begins."""
        k = exp.kind
        if k == "time":
            out = [
                Completion(
                    "T0",
                    "value",
                    "the mission epoch",
                    "Times count from T0, the mission's `epoch`.",
                    sort="1T0",
                )
            ]
            for name in self.index.names("event"):
                out.append(Completion(name, "event", "event", sort=("0" if after else "2") + name))
            for g in GEOMETRIC_EVENTS:
                out.append(
                    Completion(
                        g,
                        "function",
                        "geometric event: resolved when the trajectory gets there",
                        insert_text=f"{g}(",
                        sort=f"4{g}",
                    )
                )
            out.append(Completion("when", "keyword", "a stopping condition: when altitude(Moon) < 120 km",
                                  insert_text="when ", sort="6when"))
            return out
        if k == "quantity" or exp.dim:
            return self.lets()
        if k == "ref" and exp.ref:
            return self.names(exp.ref)
        if k == "list" and exp.item is not None and not exp.dim:
            return self.start(exp.item, after=after)  # a single item stands for a list of one
        if k in ("choice", "bool"):
            return self.choices(exp)
        if k == "covariance":
            return [Completion("diag", "function", "diag(σx, σy, σz, σvx, σvy, σvz)", insert_text="diag(")]
        if k == "condition":
            return [
                Completion("dv", "value", "the correction's ΔV"),
                Completion("miss", "value", "the miss distance"),
            ]
        if k == "profile":
            return [Completion("table", "function", "table([t, value], ...)", insert_text="table(")]
        return []

    def lets(self) -> list[Completion]:
        """The `let` names, where a quantity is expected."""
        return [Completion(n, "reference", "let", sort=f"2{n}") for n in self.index.names("let")]

    def condition(self, toks: list[Tok]) -> list[Completion]:
        """Inside `when QUANTITY(BODY) OP VALUE` (the tokens after `when`): quantities, bodies, lets, units."""
        from mis.lsp.hover import quantity_doc
        from mis.lsp.index import quantity_dimension
        from mis.stdlib import quantities

        opened = _open_bracket(toks)
        if opened is not None:
            i, _ = opened
            return self.names("body") if not toks[i + 1:] else []
        ops = [j for j, t in enumerate(toks) if t.kind == "op" and t.text in ("<", "<=", ">", ">=", "==")]
        if not ops or (len(toks) == 1 and not self.ctx.spaced and toks[0].kind == "word"):
            return [Completion(q, "function", quantities.QUANTITIES[q].doc, quantity_doc(q), insert_text=f"{q}(")
                    for q in quantities.names()]
        right = toks[ops[0] + 1:]
        if not right or right[-1].kind == "op":
            return self.lets()
        if right[-1].kind == "number":
            return self.units(quantity_dimension(toks[0].text))
        return []

    def choices(self, exp: Expected) -> list[Completion]:
        out = []
        models = choices_of(exp.models) if exp.models else {}
        for c in exp.choices:
            m = models.get(c)
            doc = ""
            found = _plugin_spec(m) if m is not None else None
            if found is not None:
                doc = found.doc
                out.append(Completion(c, "plugin", f"{found.kind} plugin", doc))
                continue
            if m is not None and m.__doc__:
                doc = m.__doc__
            out.append(Completion(c, "value", "", doc))
        return out

    def names(self, kind: str) -> list[Completion]:
        if kind == "body":
            return [Completion(b, "body", f"body (GM {BODIES[b].gm:.12g} km^3/s^2)") for b in BODY_NAMES]
        if kind == "vehicle":  # a spacecraft, or a probe it releases (interpreter/frontend/model/scenario.py)
            return [*self.names("spacecraft"), *self.names("probe")]
        return [
            Completion(n, "event" if kind == "event" else "reference", kind) for n in self.index.names(kind)
        ]

    def units(self, dim: str | None) -> list[Completion]:
        if not dim:
            return []
        from mis.interpreter.frontend.units import parse_unit

        out = []
        for i, u in enumerate(units_for(dim)):
            out.append(
                Completion(
                    u,
                    "unit",
                    f"{dim.replace('_', ' ')}: 1 {u} = {parse_unit(u).factor:.9g} mis units",
                    sort=f"0{i:03d}",
                )
            )
        return out


def _decl_words() -> list[str]:
    from mis.grammar.syntax import keywords

    return keywords("DECL_KIND")


def _plugin_spec(cls: type) -> catalog.PluginSpec | None:
    from mis.lsp.model_info import plugin_of

    found = plugin_of(cls)
    return catalog.spec(*found) if found else None


def _after_when(toks: list[Tok]) -> list[Tok] | None:
    """The tokens after a `when` (a stopping condition being written), or None."""
    for i, t in enumerate(toks):
        if t.kind == "word" and t.text == "when":
            return toks[i + 1:]
    return None


def _open_bracket(toks: list[Tok]) -> tuple[int, Tok] | None:
    """The innermost bracket still open at the end of `toks`, with its index."""
    stack: list[int] = []
    for i, t in enumerate(toks):
        if t.text in ("[", "("):
            stack.append(i)
        elif t.text in ("]", ")") and stack:
            stack.pop()
    return (stack[-1], toks[stack[-1]]) if stack else None


def _commas(toks: list[Tok]) -> int:
    depth, n = 0, 0
    for t in toks:
        if t.text in ("[", "("):
            depth += 1
        elif t.text in ("]", ")"):
            depth -= 1
        elif t.text == "," and depth == 0:
            n += 1
    return n


def _since_comma(toks: list[Tok]) -> list[Tok]:
    depth, start = 0, 0
    for i, t in enumerate(toks):
        if t.text in ("[", "("):
            depth += 1
        elif t.text in ("]", ")"):
            depth -= 1
        elif t.text == "," and depth == 0:
            start = i + 1
    return toks[start:]
