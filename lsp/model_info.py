"""What the scenario model says about the text at a point: which class a block is read as,
which keys it accepts, what each key's value is (a quantity of a dimension, a reference to
a station, one of some choices, a time, a plugin...), and the docs of all of them.

Everything here is read from the model classes and the plugin catalogue, the same sources
the lowering (interpreter/frontend/lower.py) reads, so completion and hover follow the model.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, lru_cache

from pydantic.fields import FieldInfo

from mis.interpreter.frontend import plugins
from mis.interpreter.frontend.lower import _field_by_key, _field_type, _literal_choices, _Type
from mis.interpreter.frontend.model.base import MisModel, Ref, ref_kind
from mis.interpreter.frontend.model.scenario import DECLARATIONS, EVENT_CLASSES, Condition, Schedule
from mis.interpreter.frontend.model.types import Covariance, Epoch, Profile, TimeSpec
from mis.stdlib import catalog

# keys a block accepts in the model but the text sets elsewhere (the header, the lowering)
_SET_ELSEWHERE = {"kind", "time", "window"}


@dataclass(frozen=True, slots=True)
class Expected:
    """What a value is: `kind` is one of time, epoch, profile, covariance, condition, model,
    ref, choice, bool, quantity, number, integer, text, list, any."""

    kind: str
    dim: str | None = None  # quantities, vectors, profiles
    ref: str | None = None  # a reference kind: station, event, body, ...
    choices: tuple[str, ...] = ()
    models: tuple[type[MisModel], ...] = ()
    item: Expected | None = None  # the items of a list
    size: int | None = None  # fixed-size vectors

    @property
    def plugin_kind(self) -> str | None:
        """The plugin kind, when the value is a plugin (a union on `plugin`)."""
        for m in self.models:
            found = plugin_of(m)
            if found is not None:
                return found[0]
        return None


ANY = Expected("any")


@dataclass(frozen=True, slots=True)
class KeyInfo:
    """A statement key of a block: a field of the block's class, or a plugin name of a
    plugin list (`range` in a measurement schedule)."""

    key: str
    cls: type[MisModel]
    field: str | None
    plugin: tuple[str, str] | None = None  # (kind, name)

    @property
    def info(self) -> FieldInfo | None:
        return self.cls.model_fields[self.field] if self.field else None

    @property
    def description(self) -> str:
        if self.plugin is not None:
            return catalog.spec(*self.plugin).doc
        return (self.info.description or "") if self.info else ""

    @property
    def required(self) -> bool:
        return bool(self.info and self.info.is_required())

    @property
    def expected(self) -> Expected:
        if self.plugin is not None:
            return Expected("model", models=(plugins.params_model(*self.plugin),))
        return expected(self.cls, self.field)


# ---- classes -------------------------------------------------------------------------------------


def item_class(keyword: str) -> type[MisModel] | None:
    """The model class of an item's block: `station` -> Station, `midcourse` -> MidcourseEvent."""
    if keyword in DECLARATIONS:
        return DECLARATIONS[keyword][1]
    if keyword in EVENT_CLASSES:
        return EVENT_CLASSES[keyword]
    if keyword == "measure":
        return Schedule
    return None


@cache
def _plugin_classes() -> dict[type, tuple[str, str]]:
    return {plugins.params_model(s.kind, s.name): (s.kind, s.name) for s in catalog.specs()}


def plugin_of(cls: type) -> tuple[str, str] | None:
    """(kind, name) when `cls` is a plugin's parameter model."""
    return _plugin_classes().get(cls)


@cache
def discriminator(models: tuple[type[MisModel], ...]) -> str | None:
    """The field whose value picks a member of a union (`plugin`, `representation`)."""
    if len(models) < 2 and not (models and plugin_of(models[0])):
        return None
    first = models[0]
    return first.positional[0] if first.positional else None


@cache
def choices_of(models: tuple[type[MisModel], ...]) -> dict[str, type[MisModel]]:
    """The values of a union's discriminator, each with the member it picks."""
    disc = discriminator(models)
    out: dict[str, type[MisModel]] = {}
    if disc is None:
        return out
    for m in models:
        info = m.model_fields.get(disc)
        for c in (_literal_choices(info.annotation) or ()) if info else ():
            out[str(c)] = m
    return out


@lru_cache(maxsize=4096)
def member(exp: Expected, first: str | None) -> type[MisModel] | None:
    """The class a model-valued statement is read as, given its first argument (if a name)."""
    if not exp.models:
        return None
    if len(exp.models) == 1:
        return exp.models[0]
    return choices_of(exp.models).get(first or "")


# ---- keys and fields -----------------------------------------------------------------------------


def key_of(cls: type[MisModel], field: str) -> str:
    """The key a field is written with: its alias (`from`) or singular (`engine` for engines)."""
    singular = {v: k for k, v in getattr(cls, "statement_keys", {}).items()}
    if field in singular:
        return singular[field]
    return cls.model_fields[field].alias or field


@cache
def block_keys(cls: type[MisModel]) -> tuple[KeyInfo, ...]:
    """The statement keys a block of `cls` accepts, in the model's order."""
    out = []
    for name in cls.model_fields:
        if name in cls.positional or name in _SET_ELSEWHERE or (name == "name" and issubclass_event(cls)):
            continue
        out.append(KeyInfo(key_of(cls, name), cls, name))
    for kind in cls.plugin_lists.values():
        out.extend(KeyInfo(n, cls, None, (kind, n)) for n in plugins.names(kind))
    return tuple(out)


def issubclass_event(cls: type) -> bool:
    return "kind" in getattr(cls, "model_fields", {}) and cls in EVENT_CLASSES.values()


@lru_cache(maxsize=4096)
def key_info(cls: type[MisModel], key: str) -> KeyInfo | None:
    """What a statement key means in a block of `cls`, if anything."""
    name = _field_by_key(cls, key)
    if name is not None and name not in ("kind", "time"):
        return KeyInfo(key, cls, name)
    for kind in cls.plugin_lists.values():
        if key in plugins.names(kind):
            return KeyInfo(key, cls, None, (kind, key))
    return None


def ref_of(cls: type[MisModel], field: str) -> str | None:
    """The reference kind of a field holding names (`station`, `event`, `body`, ...)."""
    info = cls.model_fields[field]
    for m in info.metadata:
        if isinstance(m, Ref):
            return m.kind
    return ref_kind(info.annotation)


@cache
def expected(cls: type[MisModel], field: str) -> Expected:
    """What the value of a field is, as the lowering reads it."""
    return _expected(_field_type(cls, field), ref_of(cls, field))


def _expected(t: _Type, ref: str | None) -> Expected:
    base = t.base
    if isinstance(base, type) and issubclass(base, MisModel):
        if issubclass(base, TimeSpec):
            return Expected("time")
        if issubclass(base, Epoch):
            return Expected("epoch")
        if issubclass(base, Profile):
            return Expected("profile", dim=expected(base, "values").dim)
        if issubclass(base, Covariance):
            return Expected("covariance")
        if issubclass(base, Condition):
            return Expected("condition")
    fixed = t.fixed_tuple()
    if fixed is not None:
        return Expected("list", dim=t.dim, item=_expected(_Type.of(fixed[0]), ref), size=len(fixed))
    item = t.sequence_item()
    if item is not None:
        it = _Type.of(item)
        return Expected("list", dim=t.dim, item=_expected(it, ref or ref_kind(item)))
    models = tuple(t.models())
    if models:
        return Expected("model", models=models)
    if t.dim is not None:
        return Expected("quantity", dim=t.dim)
    choices = _literal_choices(base)
    if choices is not None:
        return Expected("choice", choices=tuple(str(c) for c in choices))
    if base is bool:
        return Expected("bool", choices=("true", "false"))
    if base is float:
        return Expected("number")
    if base is int:
        return Expected("integer")
    if base is str:
        return Expected("ref", ref=ref) if ref else Expected("text")
    return ANY


def describe_expected(exp: Expected) -> str:
    """A short phrase for hover and completion details: 'a velocity (km/s)', 'a station'."""
    from mis.interpreter.frontend.units import mis_unit

    if exp.kind == "quantity" and exp.dim:
        return f"{_a(exp.dim)} {exp.dim.replace('_', ' ')} (mis unit {mis_unit(exp.dim)})"
    if exp.kind == "list":
        if exp.dim:
            n = f"{exp.size}-" if exp.size else ""
            return f"a {n}vector of {exp.dim.replace('_', ' ')} (mis unit {mis_unit(exp.dim)})"
        inner = describe_expected(exp.item) if exp.item else "values"
        return f"a list of {inner.removeprefix('a ').removeprefix('an ')}"
    if exp.kind == "ref" and exp.ref:
        return f"{_a(exp.ref)} {exp.ref} name"
    if exp.kind in ("choice", "bool"):
        return "one of " + ", ".join(f"`{c}`" for c in exp.choices)
    if exp.kind == "model":
        kind = exp.plugin_kind
        if kind:
            return f"{_a(kind)} {kind} plugin: " + (
                ", ".join(f"`{c}`" for c in choices_of(exp.models)) or "none available yet"
            )
        names = choices_of(exp.models)
        return "a block" + (": one of " + ", ".join(f"`{c}`" for c in names) if names else "")
    return {
        "time": "a time: `T0 + 14 h`, an epoch, `EVENT + 2 h` or `periapsis(Moon)`",
        "epoch": "an epoch such as `1973-06-10T12:15:00 UTC`",
        "profile": "a value, a ramp `a -> b over T`, or `table([t, v], ...)`",
        "covariance": "`diag(σx, σy, σz, σvx, σvy, σvz)` or a block with sigma_r, sigma_v",
        "condition": "a condition such as `dv < 1 m/s`",
        "number": "a number",
        "integer": "a whole number",
        "text": "a name or a string",
    }.get(exp.kind, "a value")


def _a(word: str) -> str:
    return "an" if word[:1] in "aeiou" else "a"
