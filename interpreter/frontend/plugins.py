"""The plugin registry seen by the scenario model: pydantic parameter models built from the
plugin catalogue's declarations (stdlib/catalog.py), one per plugin, and per plugin kind a
discriminated union of them on the field `plugin`.

So a plugin's one declaration drives validation, the JSON Schema, completion, hover and the
docs; registering a plugin is adding a `PluginSpec`.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Any, Literal, Union

from pydantic import Field, create_model

from mis.interpreter.frontend.model.base import Dim, MisModel, Ref
from mis.interpreter.frontend.model.types import UNCERTAIN
from mis.interpreter.frontend.units import DIMENSIONS
from mis.stdlib import catalog
from mis.stdlib.catalog import REQUIRED, Param, PluginSpec


def _annotation(p: Param) -> Any:
    bounds = {k: v for k, v in (("gt", p.gt), ("ge", p.ge), ("le", p.le)) if v is not None}
    if p.kind == "float":
        return Annotated[float, Field(description=p.doc, **bounds)]
    if p.kind == "int":
        return Annotated[int, Field(description=p.doc, **bounds)]
    if p.kind == "bool":
        return Annotated[bool, Field(description=p.doc)]
    if p.kind == "str":
        return Annotated[str, Field(description=p.doc)]
    if p.kind in ("body", "station", "sensor", "star", "motor", "engine"):
        return Annotated[str, Ref(p.kind), Field(description=p.doc)]
    if p.kind.startswith("uncertain:"):
        return Annotated[UNCERTAIN[p.kind.split(":", 1)[1]] | None, Field(description=p.doc)]
    if p.kind == "bodies":
        return Annotated[tuple[Annotated[str, Ref("body")], ...], Field(description=p.doc)]
    if p.kind == "choice":
        return Annotated[Literal[p.choices], Field(description=p.doc)]  # type: ignore[valid-type]
    if p.kind in DIMENSIONS:
        return Annotated[float, Dim(p.kind), Field(description=p.doc, **bounds)]
    raise ValueError(f"parameter {p.name}: unknown kind {p.kind!r}")


def _class_name(s: PluginSpec) -> str:
    return "".join(part.capitalize() for part in f"{s.name}_{s.kind}".split("_"))


@lru_cache(maxsize=None)
def params_model(kind: str, name: str) -> type[MisModel]:
    """The pydantic model of one plugin's parameters, with `plugin` as its discriminator."""
    s = catalog.spec(kind, name)
    fields: dict[str, Any] = {
        "plugin": (Literal[s.name], Field(description=f"The {kind} plugin: {s.name}.")),  # type: ignore[valid-type]
    }
    for p in s.params:
        fields[p.name] = (_annotation(p), ... if p.default is REQUIRED else p.default)
    model = create_model(_class_name(s), __base__=MisModel, __doc__=s.doc, **fields)
    model.positional = ("plugin", *(p.name for p in s.params if p.positional))
    model.where = f"{kind} {s.name}"  # how diagnostics name it: "law fixed_angle"
    return model


@lru_cache(maxsize=None)
def union(kind: str) -> Any:
    """The discriminated union of every plugin of a kind, or None if the kind has none yet."""
    members = tuple(params_model(kind, s.name) for s in catalog.specs(kind))
    if not members:
        return None
    if len(members) == 1:
        return members[0]
    return Annotated[Union[members], Field(discriminator="plugin")]  # noqa: UP007


def names(kind: str) -> list[str]:
    return [s.name for s in catalog.specs(kind)]
