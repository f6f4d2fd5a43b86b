"""The plugin reference (docs/plugins.md), generated from the plugin catalogue.

Every plugin's name, documentation and parameters come from its declaration in
stdlib/catalog.py and the pydantic parameter model built from it (interpreter/frontend/plugins.py),
so the reference cannot drift from what validation, completion and hover say.
Regenerate with `python -m mis.interpreter.frontend.plugin_docs > docs/plugins.md`.
"""

from __future__ import annotations

from typing import Any

from pydantic.fields import FieldInfo

from mis.interpreter.frontend import plugins
from mis.interpreter.frontend.model.scenario import Mission
from mis.interpreter.frontend.units import DIMENSIONS, parse_unit, units_for
from mis.stdlib import catalog
from mis.stdlib.catalog import Param, PluginSpec

REGENERATE = "python -m mis.interpreter.frontend.plugin_docs > docs/plugins.md"

# Per kind: its section title and how a plugin of that kind is written in a .mis file.
KIND_TEXT: dict[str, tuple[str, str]] = {
    "propagator": ("Propagators", "In the `mission` block: `propagator NAME { PARAM VALUE; ... }`."),
    "measurement": ("Measurement types", "In a `measure` schedule, with the station or sensor first: "
                    "`NAME SITE { sigma VALUE; ... }`."),
    "estimator": ("Estimators", "In the `mission` block: `estimator NAME { PARAM VALUE; ... }`; used by the "
                  "covariance, simulate and montecarlo modes."),
    "law": ("Guidance laws", "In a `midcourse` event: `law NAME` or `law NAME { PARAM VALUE; ... }`."),
}

# Parameter kinds that name something declared elsewhere (or a body), as the user reads them.
REFERENCE_KINDS = {"body": "body name", "bodies": "list of body names", "station": "station name",
                   "sensor": "sensor name", "star": "star name", "motor": "motor name",
                   "engine": "engine name"}


def kinds() -> list[str]:
    """The plugin kinds of the catalogue: the declared order, then any others it holds."""
    found = {s.kind for s in catalog.specs()}
    return [k for k in catalog.KINDS if k in found] + sorted(found - set(catalog.KINDS))


def default_plugins() -> dict[str, str]:
    """The plugin of each kind that a scenario gets when it names none (from the model's defaults)."""
    models = {plugins.params_model(s.kind, s.name): s for s in catalog.specs()}
    out = {}
    for field in Mission.model_fields.values():
        if field.default_factory is not None:
            made = field.default_factory()  # type: ignore[call-arg]
            if type(made) in models:
                out[models[type(made)].kind] = models[type(made)].name
    return out


# The worked example of "Adding a guidance law" (tests/test_law_plugin.py runs exactly this module).
EXAMPLE_LAW = '''"""A partial fixed-time-of-arrival correction: a fraction of STEAP's FTA ΔV = Γ δX̂ (7.24),
so that a correction made on an early, poor estimate does not over-correct."""

from mis.stdlib.catalog import Param
from mis.stdlib.guidance_laws import Request, Solution, declare

PLUGIN = declare(
    __name__, "partial_fta", "A fraction `gain` of the linear FTA correction Γ δX̂ (STEAP (7.24)).",
    (Param("gain", "float", "The fraction of the FTA ΔV commanded.", 0.5, gt=0.0, le=1.0),),
    equivalent="fta")


def solve(request: Request) -> Solution:
    import numpy as np

    dx_hat = request.estimated_deviation()
    if dx_hat is None:  # on the nominal there is no deviation to correct
        return Solution(np.zeros(3))
    return Solution(request.params.gain * request.policy().dv(dx_hat))
'''


def _adding_a_law() -> list[str]:
    return [
        "## Adding a guidance law", "",
        "A law is one Python module: its declaration (`PLUGIN`, pure Python, read by validation, "
        "the JSON Schema, completion, hover and this page) and its `solve(request) -> Solution` "
        "(what the midcourse event calls, with numpy imported inside). A built-in law is a module "
        "of [`stdlib/guidance_laws/`](../stdlib/guidance_laws/__init__.py), found there by name; "
        "a law of your own is any importable module named in the environment variable "
        "`MIS_PLUGINS` (comma-separated) or by an entry point of the group `mis.plugins`. "
        "`equivalent` names the linear policy (`fta`, `2vbp`, `3vbp`) that gives the law's "
        "statistics in covariance mode; `Request` (what a law may ask of the run: the state, the "
        "target, the propagator, the equivalent policy, the estimated deviation, ...) and "
        "`Solution` (the impulse, a later ignition, later impulses, the law's own report fields) "
        "are documented in `stdlib/guidance_laws/__init__.py`. For example, `partial_fta.py`:", "",
        "```python", EXAMPLE_LAW.rstrip("\n"), "```", "",
        "With `MIS_PLUGINS=partial_fta` (and the module on `PYTHONPATH`), `law partial_fta { gain 0.5 }` "
        "is checked, completed, hovered, in `mis schema` and run like any built-in law.", ""]


def render() -> str:
    """The Markdown plugin reference for every plugin in the catalogue, grouped by kind."""
    defaults = default_plugins()
    lines = [
        f"<!-- Generated by `{REGENERATE}`; do not edit by hand. -->",
        "# Plugin reference",
        "",
        "Every plugin of mis, generated from its declaration in "
        "[`stdlib/catalog.py`](../stdlib/catalog.py): the same declaration drives validation, "
        "the JSON Schema, completion and hover. Quantities are written with a unit of the "
        "dimension shown (the first unit listed is the one defaults are given in); inside mis "
        "and in the JSON form they are in km, s, kg, rad. The language itself is in "
        "[language.md](language.md).",
        "",
    ]
    for kind in kinds():
        lines += ["## " + KIND_TEXT.get(kind, (kind.capitalize(), ""))[0], ""]
        lines += [" ".join(x for x in (_kind_intro(kind), _default_line(kind, defaults)) if x), ""]
        lines += [f"- [`{s.name}`](#{_anchor(kind, s.name)})" for s in catalog.specs(kind)] + [""]
        for s in catalog.specs(kind):
            lines += _plugin_section(s)
        if kind == "law":
            lines += _adding_a_law()
    return "\n".join(lines).rstrip("\n") + "\n"


def _kind_intro(kind: str) -> str:
    return KIND_TEXT.get(kind, ("", f"A `{kind}` plugin: `{kind} NAME {{ PARAM VALUE; ... }}`."))[1]


def _default_line(kind: str, defaults: dict[str, str]) -> str:
    return f"Default: `{defaults[kind]}`." if kind in defaults else ""


def _anchor(kind: str, name: str) -> str:
    return f"{kind}-{name}".replace("_", "-")


def _plugin_section(s: PluginSpec) -> list[str]:
    model = plugins.params_model(s.kind, s.name)
    lines = [f'<a id="{_anchor(s.kind, s.name)}"></a>', "", f"### `{s.name}` ({s.kind})", "",
             model.__doc__ or s.doc, "", f"Written: `{_synopsis(s)}`", ""]
    if not s.params:
        return lines + ["No parameters.", ""]
    lines += ["| parameter | type | default | required | description |", "|---|---|---|---|---|"]
    for p in s.params:
        field = model.model_fields[p.name]
        cells = [f"`{p.name}`" + (" (positional)" if p.positional else ""), _type(p),
                 "—" if field.is_required() else _default(p, field), "yes" if field.is_required() else "no",
                 field.description or p.doc]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return lines + [""]


def _synopsis(s: PluginSpec) -> str:
    key = {"measurement": ""}.get(s.kind, s.kind + " ")
    positional = " ".join(p.name.upper() for p in s.params if p.positional)
    block = " { ... }" if any(not p.positional for p in s.params) else ""
    return f"{key}{s.name}{' ' + positional if positional else ''}{block}"


def _type(p: Param) -> str:
    """The parameter's type as the user writes it, with its bounds in the unit of its defaults."""
    dim = p.kind.split(":", 1)[1] if p.kind.startswith("uncertain:") else p.kind
    if dim in DIMENSIONS:
        units = ", ".join(f"`{u}`" for u in _units(dim))
        text = f"{dim.replace('_', ' ')} ({units})"
        if p.kind.startswith("uncertain:"):
            text = f"1-sigma {text} + partition (`solve_for`, `consider`, `ignore`)"
    elif p.kind == "choice":
        text = "one of " + ", ".join(f"`{c}`" for c in p.choices)
    else:
        text = REFERENCE_KINDS.get(p.kind, p.kind)
    unit = DIMENSIONS[dim][1] if dim in DIMENSIONS else ""
    bounds = [f"{op} {_number(_in_unit(v, unit))}" for op, v in ((">", p.gt), ("≥", p.ge), ("≤", p.le))
              if v is not None]
    return text + ("; " + ", ".join(bounds) if bounds else "")


def _units(dim: str) -> list[str]:
    """The units of a dimension, the one defaults are given in first."""
    first = DIMENSIONS[dim][1]
    return [first] + [u for u in units_for(dim) if u != first]


def _in_unit(value: float, unit: str) -> float:
    return value / parse_unit(unit).factor if unit else value


def _default(p: Param, field: FieldInfo) -> str:
    value: Any = field.default
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "`true`" if value else "`false`"
    if isinstance(value, (tuple, list)):
        return "`[" + ", ".join(str(v) for v in value) + "]`"
    if isinstance(value, (int, float)) and p.kind in DIMENSIONS:
        unit = DIMENSIONS[p.kind][1]
        return f"`{_number(_in_unit(value, unit))} {unit}`"
    if isinstance(value, (int, float)):
        return f"`{_number(value)}`"
    return f"`{value}`"


def _number(value: float) -> str:
    return str(value) if isinstance(value, int) else f"{value:.12g}"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def main() -> None:
    print(render(), end="")


if __name__ == "__main__":
    main()
