"""docs/plugins.md is the plugin reference generated from the catalogue. Truth: the catalogue's
declarations (stdlib/catalog.py) and the pydantic models built from them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mis.interpreter.frontend import plugins
from mis.interpreter.frontend.plugin_docs import REGENERATE, render
from mis.stdlib import catalog

DOCS = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"


def test_docs_plugins_md_is_the_generated_reference():
    assert DOCS.read_text(encoding="utf-8") == render(), f"docs/plugins.md is out of date: run `{REGENERATE}`"


def test_module_main_prints_the_reference():
    out = subprocess.run([sys.executable, "-m", "mis.interpreter.frontend.plugin_docs"], capture_output=True,
                         text=True, check=True, timeout=120)
    assert out.stdout == render()


def _section(text: str, spec: catalog.PluginSpec) -> str:
    start = text.index(f"### `{spec.name}` ({spec.kind})")
    end = text.find("\n### ", start + 1)
    return text[start:] if end < 0 else text[start:end]


@pytest.mark.parametrize("spec", catalog.specs(), ids=lambda s: f"{s.kind}-{s.name}")
def test_every_catalog_plugin_and_parameter_appears(spec):
    section = _section(render(), spec)
    assert spec.doc in section
    model = plugins.params_model(spec.kind, spec.name)
    for p in spec.params:
        row = next((line for line in section.splitlines() if line.startswith(f"| `{p.name}`")), None)
        assert row is not None, f"{spec.kind} {spec.name}: parameter {p.name} missing"
        required = model.model_fields[p.name].is_required()
        assert ("| yes |" if required else "| no |") in row


def test_every_kind_has_its_section():
    text = render()
    for kind in {s.kind for s in catalog.specs()}:
        assert f"({kind})" in text
    assert "Default: `nbody`." in text and "Default: `kalman`." in text
