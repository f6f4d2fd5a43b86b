"""The published JSON Schema of the scenario model (`mis schema`, schema/mis.schema.json).

Values in the JSON form are in mis units (km, s, kg, rad); each quantity field's description
says which. The committed copy is checked against this function by a test.
"""

from __future__ import annotations

from typing import Any

from pydantic.json_schema import GenerateJsonSchema

from mis import __version__
from mis.interpreter.frontend.model.scenario import Scenario
from mis.interpreter.frontend.units import mis_unit

SCHEMA_ID = "https://mis.dev/schema/mis.schema.json"


class _WithUnits(GenerateJsonSchema):
    """Adds the mis unit of every quantity field to its description."""

    def field_title_should_be_set(self, schema: Any) -> bool:
        return False


def scenario_schema() -> dict[str, Any]:
    schema = Scenario.model_json_schema(by_alias=True, schema_generator=_WithUnits)
    _annotate_units(Scenario, schema)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": f"mis scenario (mis {__version__.split('.')[0]}.x)",
        **{k: v for k, v in schema.items() if k != "title"},
    }


def _annotate_units(root: type, schema: dict[str, Any]) -> None:
    """Append "[unit: km]" to the description of each field declared with a dimension."""
    from mis.interpreter.frontend.lower import _field_type  # the lowering knows how to read annotations

    defs = schema.get("$defs", {})
    for cls in _models(root):
        target = defs.get(cls.__name__) if cls is not root else schema
        if not target:
            continue
        for name, info in cls.model_fields.items():
            t = _field_type(cls, name)
            prop = target.get("properties", {}).get(info.alias or name)
            if t.dim is not None and prop is not None:
                unit = mis_unit(t.dim)
                prop["description"] = (prop.get("description", "") + f" [unit: {unit}]").strip()


def _models(root: type) -> list[type]:
    from mis.interpreter.frontend.lower import _field_type
    from mis.interpreter.frontend.model.base import MisModel

    seen: list[type] = []
    stack = [root]
    while stack:
        cls = stack.pop()
        if cls in seen:
            continue
        seen.append(cls)
        for name in cls.model_fields:
            t = _field_type(cls, name)
            stack.extend(m for m in t.models() if issubclass(m, MisModel))
            item = t.sequence_item()
            if item is not None:
                from mis.interpreter.frontend.lower import _Type

                stack.extend(m for m in _Type.of(item).models() if issubclass(m, MisModel))
    return seen
