"""A guidance law added as one module (the worked example of docs/plugins.md, written to a test
module and named by MIS_PLUGINS) is seen everywhere a built-in law is: `mis check` (with its
parameter bounds), the JSON Schema, the language server's completion and hover, and a run.
Truth for the run: the built-in `fta` law of the same simulated sample, scaled by the gain (the
estimate at the midcourse is the same, so the partial correction is exactly gain x FTA's linear
Γ δX̂, before fta's nonlinear completion)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mis.interpreter.frontend.plugin_docs import EXAMPLE_LAW, render

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

ROOT = Path(__file__).resolve().parents[1]
SIMULATE = ROOT / "scenarios" / "raeb" / "raeb_simulate.mis"


@pytest.fixture(scope="module")
def plugin(tmp_path_factory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("plugin")
    (folder / "partial_fta.py").write_text(EXAMPLE_LAW, encoding="utf-8")
    path = os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "MIS_PLUGINS": "partial_fta", "PYTHONPATH": path}


def mis(env: dict[str, str], *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mis.interpreter.cli", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def until_mc1(law: str) -> str:
    """raeb_simulate.mis up to its first midcourse, with `law`, then a stop an hour after it."""
    text = SIMULATE.read_text(encoding="utf-8")
    cut = text.index("measure cruise")
    return text[:cut].replace("  law b_plane_2\n", f"  law {law}\n", 1) + "terminate stop at mc1 + 1 h\n"


def test_the_worked_example_is_in_docs_plugins_md():
    assert EXAMPLE_LAW in render()


def test_check_and_schema_know_the_new_law(plugin, tmp_path):
    good, bad = tmp_path / "good.mis", tmp_path / "bad.mis"
    good.write_text(until_mc1("partial_fta { gain 0.5 }"), encoding="utf-8")
    bad.write_text(until_mc1("partial_fta { gain 2 }"), encoding="utf-8")
    assert mis(plugin, "check", str(good)).returncode == 0
    out = mis(plugin, "check", str(bad))
    assert out.returncode == 1 and "bad.mis:" in out.stdout + out.stderr and "gain" in out.stdout + out.stderr
    schema = mis(plugin, "schema")
    assert schema.returncode == 0 and '"partial_fta"' in schema.stdout
    assert '"partial_fta"' not in mis({**plugin, "MIS_PLUGINS": ""}, "schema").stdout


def test_a_run_of_the_new_law_commands_gain_times_fta(plugin, tmp_path):
    dv = {}
    for law, name in (("partial_fta { gain 0.5 }", "partial"), ("fta", "fta")):
        path = tmp_path / f"{name}.mis"
        path.write_text(until_mc1(law), encoding="utf-8")
        out = mis(plugin, "run", str(path), "--mode", "simulate", "--seed", "3", "--out", str(tmp_path / name))
        assert out.returncode == 0, out.stdout + out.stderr
        summary = json.loads((tmp_path / name / "summary.json").read_text())
        mc1 = next(e for e in summary["events"] if e["name"] == "mc1")
        assert mc1["law"] == ("partial_fta" if name == "partial" else "fta")
        # fta's linear Γ δX̂ before its nonlinear completion (what partial_fta scales)
        dv[name] = mc1["dv_computed_m_s"] if name == "partial" else mc1["completion"]["linear_dv_m_s"]
    assert dv["fta"] > 1.0  # a real correction of the injection error
    assert dv["partial"] == pytest.approx(0.5 * dv["fta"], rel=1e-12)


def test_the_language_server_completes_and_hovers_the_new_law(plugin, tmp_path):
    script = f"""
import asyncio, sys
from lsprotocol import types as lsp
from pytest_lsp import ClientServerConfig
sys.path.insert(0, {str(ROOT / "tests" / "lsp")!r})
from lsp_support import make_client, open_text, position_of, start

async def main():
    config = ClientServerConfig(server_command=[sys.executable, "-m", "mis.interpreter.cli", "lsp"],
                                client_factory=make_client)
    client = await config.start()
    await start(client)
    text = {until_mc1("partial_fta { gain 0.5 }")!r}
    uri = "file://{tmp_path}/x.mis"
    await open_text(client, uri, text)
    doc = lsp.TextDocumentIdentifier(uri=uri)
    items = await client.text_document_completion_async(lsp.CompletionParams(
        text_document=doc, position=position_of(text, "partial_fta", 0)))
    hover = await client.text_document_hover_async(lsp.HoverParams(
        text_document=doc, position=position_of(text, "partial_fta", 3)))
    labels = [i.label for i in (items.items if hasattr(items, "items") else items)]
    print("COMPLETION", "partial_fta" in labels, "fta" in labels)
    print("HOVER", "fraction" in hover.contents.value)
    await client.shutdown_session()

asyncio.run(main())
"""
    out = subprocess.run([sys.executable, "-c", script], env=plugin, capture_output=True, text=True, timeout=300)
    assert "COMPLETION True True" in out.stdout, out.stdout + out.stderr
    assert "HOVER True" in out.stdout, out.stdout + out.stderr
