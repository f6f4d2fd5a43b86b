"""Markdown docs of items, keys and plugins, from the model's descriptions and docstrings and
the plugin catalogue: the text of hovers and of completion details."""

from __future__ import annotations

import inspect

from pydantic_core import PydanticUndefined

from mis.interpreter.frontend.model.base import MisModel
from mis.interpreter.frontend.units import mis_unit
from mis.lsp.model_info import KeyInfo, block_keys, describe_expected
from mis.stdlib import catalog


def class_doc(cls: type | None) -> str:
    """A class's own docstring (not one inherited from a base)."""
    if cls is None or cls is MisModel or not cls.__dict__.get("__doc__"):
        return ""
    return inspect.cleandoc(cls.__dict__["__doc__"])


def item_doc(keyword: str, cls: type[MisModel] | None) -> str:
    from mis.grammar.syntax import keywords

    kind = (
        "declaration" if keyword in keywords("DECL_KIND") else "schedule" if keyword == "measure" else "event"
    )
    parts = [f"**`{keyword}`** ({kind})"]
    doc = class_doc(cls)
    if doc:
        parts.append(doc)
    if cls is not None:
        keys = [k for k in block_keys(cls) if not (k.field and k.field in cls.plugin_lists)]
        if keys:
            parts.append(
                "Keys: "
                + ", ".join(f"`{k.key}`" + ("*" if k.required else "") for k in keys)
                + ("  \n(* required)" if any(k.required for k in keys) else "")
            )
    return "\n\n".join(parts)


def _default_text(ki: KeyInfo) -> str | None:
    info = ki.info
    if info is None or info.is_required():
        return None
    value = info.default
    if value is PydanticUndefined:
        made = info.default_factory() if info.default_factory is not None else None  # type: ignore[call-arg]
        return getattr(made, "plugin", None)  # a default plugin; empty lists say nothing
    if value is None:
        return None
    exp = ki.expected
    if exp.dim and isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{value:g} {mis_unit(exp.dim)}"
    if isinstance(value, tuple):
        return "[" + ", ".join(map(str, value)) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def key_doc(ki: KeyInfo) -> str:
    if ki.plugin is not None:
        return plugin_doc(*ki.plugin)
    parts = [f"**`{ki.key}`** in `{ki.cls.__name__}`: {describe_expected(ki.expected)}"]
    if ki.description:
        parts.append(ki.description)
    default = _default_text(ki)
    if ki.required:
        parts.append("Required.")
    elif default is not None:
        parts.append(f"Default: `{default}`.")
    if ki.expected.kind == "model" and len(ki.expected.models) == 1:
        doc = class_doc(ki.expected.models[0])
        if doc:
            parts.append(doc)
    return "\n\n".join(parts)


def plugin_doc(kind: str, name: str) -> str:
    spec = catalog.spec(kind, name)
    parts = [f"**`{name}`** ({kind} plugin)", spec.doc]
    if spec.params:
        rows = ["| parameter | kind | default | |", "|---|---|---|---|"]
        for p in spec.params:
            default = "required" if p.default is catalog.REQUIRED else _param_default(p)
            rows.append(f"| `{p.name}` | {p.kind} | {default} | {p.doc} |")
        parts.append("\n".join(rows))
    return "\n\n".join(parts)


def _param_default(p: catalog.Param) -> str:
    from mis.interpreter.frontend.units import DIMENSIONS

    if isinstance(p.default, tuple):
        return "`[" + ", ".join(map(str, p.default)) + "]`"
    if p.kind in DIMENSIONS and isinstance(p.default, (int, float)):
        return f"`{p.default:g} {mis_unit(p.kind)}`"
    return f"`{p.default}`"
