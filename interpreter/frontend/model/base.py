"""The base of the scenario model: pydantic models in mis units, whose fields know their spans.

Every model is strict about its keys (`extra="forbid"`) and frozen. Field metadata tells the
text lowering (interpreter/frontend/lower.py) how a value is written in a .mis file:

- `Dim("length")`: a quantity with a unit of that dimension, stored in km/s/kg/rad;
- `Ref("station")`: a name that must resolve to a declared station (events, bodies, ...);
- `Positional` (class var `positional`): the names of the fields that a statement's
  positional arguments fill, in order (`engine main { ... }` fills `name`);
- `Altitude` (class var `altitudes`): a radius that may be written as an altitude above its
  body's radius (`r_ca altitude 100 km`), kept as written in its own field.

The JSON form of a scenario is the model's dump: the same field names, values in mis units.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, ClassVar, get_args

from pydantic import BaseModel, ConfigDict, PrivateAttr, ValidationInfo, model_validator

from mis.grammar.diagnostics import Span
from mis.stdlib.bodies import BODIES


@dataclass(frozen=True, slots=True)
class Dim:
    """The physical dimension of a quantity field (a key of interpreter.units.DIMENSIONS)."""

    name: str


@dataclass(frozen=True, slots=True)
class Ref:
    """A name that refers to a declaration or event of the given kind."""

    kind: str  # 'station', 'sensor', 'star', 'spacecraft', 'event', 'body', 'engine', 'motor', 'world', 'probe'


def ref_kind(annotation: Any) -> str | None:
    """The kind of the first Ref in a field's annotation (through Annotated, unions and lists), or None."""
    for m in getattr(annotation, "__metadata__", ()):
        if isinstance(m, Ref):
            return m.kind
    for a in get_args(annotation):
        found = ref_kind(a)
        if found:
            return found
    return None


@dataclass(frozen=True, slots=True)
class Flag:
    """A boolean written as a bare keyword statement (`solid`) or `name true|false`."""


@dataclass(frozen=True, slots=True)
class Altitude:
    """How a radius field may be given as an altitude: `r_ca altitude 100 km` (or the altitude
    field's own statement, `altitude 100 km`) keeps 100 in the field `field`, and the model fills
    the radius with the body's radius plus it. The body is named by the model's field
    `body_field`, or is the fixed `body`."""

    field: str
    body_field: str | None = None
    body: str = ""


def body_radii(bodies: Any) -> dict[str, float]:
    """The bodies' radii in force (km): stdlib/bodies.py, overridden by the `radius` of the raw
    `bodies` declarations that give one (anything malformed there is left to the validation)."""
    radii = {name: b.radius for name, b in BODIES.items()}
    for b in bodies if isinstance(bodies, list) else ():
        r = b.get("radius") if isinstance(b, dict) else None
        if isinstance(b, dict) and isinstance(b.get("name"), str) and isinstance(r, (int, float)) and r > 0:
            radii[b["name"]] = float(r)
    return radii


class MisModel(BaseModel):
    """Base of every scenario-model node."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True, allow_inf_nan=False)

    # fields filled, in order, by a statement's positional arguments
    positional: ClassVar[tuple[str, ...]] = ()
    # statements whose key is a plugin name of this kind are collected into this list field:
    # {"measurements": "measurement"} lets `range goldstone {...}` appear in a schedule
    plugin_lists: ClassVar[dict[str, str]] = {}
    # radius fields that may be written as an altitude: {"r_ca": Altitude("altitude", "body")}
    altitudes: ClassVar[dict[str, Altitude]] = {}

    _span: Span | None = PrivateAttr(default=None)
    _spans: dict[str, Span] = PrivateAttr(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _radius_from_altitude(cls, data: Any, info: ValidationInfo) -> Any:
        """Fill each radius given as an altitude: the body's radius in force (the validation
        context's `radii`, which holds the file's `body` overrides) plus the altitude. A radius
        given beside its altitude is kept (interpreter/frontend/physical.py checks they agree)."""
        if not cls.altitudes or not isinstance(data, dict):
            return data
        radii = (info.context or {}).get("radii") or body_radii(None)
        for radius, alt in cls.altitudes.items():
            h = data.get(alt.field)
            if data.get(radius) is not None or isinstance(h, bool) or not isinstance(h, (int, float)):
                continue
            body = data.get(alt.body_field, cls.model_fields[alt.body_field].default) if alt.body_field else alt.body
            if isinstance(body, str) and body in radii:
                data = {**data, radius: radii[body] + h}
        return data

    def span_of(self, field: str | None = None) -> Span | None:
        """The source span of the whole node, or of one of its fields (None for JSON input)."""
        if field is None:
            return self._span
        return self._spans.get(field, self._span)


@lru_cache(maxsize=None)
def _field_names(cls: type[MisModel]) -> tuple[str, ...]:
    return tuple(cls.model_fields)


def attach_spans(node: Any, path: tuple, table: dict[tuple, Span], placed: frozenset[int] = frozenset()) -> None:
    """Give every model in a validated tree the spans recorded at its path during lowering; the
    models whose ids are in `placed` have theirs already (the language server's memo: the same
    item at the same path as in the last version)."""
    if isinstance(node, MisModel):
        if id(node) in placed:
            return
        node._span = table.get(path)
        node._spans = {}
        for name in _field_names(type(node)):
            if path + (name,) in table:
                node._spans[name] = table[path + (name,)]
            attach_spans(getattr(node, name), path + (name,), table, placed)
    elif isinstance(node, (list, tuple)):
        for i, item in enumerate(node):
            attach_spans(item, path + (i,), table, placed)
    elif isinstance(node, dict):
        for key, item in node.items():
            attach_spans(item, path + (key,), table, placed)
