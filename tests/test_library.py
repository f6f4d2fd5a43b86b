"""The scenario library: every `scenarios/**/*.mis` (a glob, so files added later are covered)
as another team's CI takes it (docs/ci.md): `mis check` clean, `mis fmt --check` clean, its JSON
form (`mis export`) valid against the published schema/mis.schema.json by an independent
validator (jsonschema), a short run in its declared mode, and a header comment saying what it
shows. Also the pre-commit hooks this repository publishes (.pre-commit-hooks.yaml)."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import jsonschema
import pytest
import yaml
from typer.testing import CliRunner

from mis.interpreter.cli import app

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = sorted((ROOT / "scenarios").rglob("*.mis"))
MIS = Path(sys.executable).parent / "mis"
# montecarlo scenarios run a few samples in one process; the other modes run as declared
SHORT = {"montecarlo": ("--samples", "4", "--workers", "1")}

library = pytest.mark.parametrize("path", LIBRARY,
                                  ids=[p.relative_to(ROOT / "scenarios").as_posix() for p in LIBRARY])


def mis(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The installed entry point; Python warnings are errors in it too."""
    env = {**os.environ, "PYTHONWARNINGS": "error"}
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, timeout=600, cwd=cwd, env=env)


@pytest.fixture(scope="module")
def schema_validator() -> jsonschema.protocols.Validator:
    schema = json.loads((ROOT / "schema" / "mis.schema.json").read_text())
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def json_form(path: Path) -> dict:
    r = mis("export", str(path), "--format", "json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_the_library_has_scenarios_in_folders():
    assert len(LIBRARY) >= 4 and any(p.parent != ROOT / "scenarios" for p in LIBRARY)


@library
def test_check_passes(path):
    r = mis("check", str(path))
    assert r.returncode == 0, r.stdout
    assert r.stdout.endswith("checked 1 file(s): 0 error(s)\n")


@library
def test_fmt_check_passes(path):
    r = mis("fmt", "--check", str(path))
    assert r.returncode == 0, r.stdout + r.stderr


@library
def test_json_form_validates_against_the_published_schema(path, schema_validator):
    errors = sorted(schema_validator.iter_errors(json_form(path)), key=lambda e: list(e.absolute_path))
    assert not errors, "\n".join(f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in errors[:10])


@library
def test_runs_in_its_declared_mode(path, tmp_path):
    mode = json_form(path)["mission"]["mode"]
    r = mis("run", str(path), "--out", str(tmp_path), *SHORT.get(mode, ()))
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["mode"] == mode
    assert (tmp_path / "run.mcap").stat().st_size > 0


@library
def test_starts_with_a_comment_saying_what_it_shows(path):
    lines = path.read_text(encoding="utf-8").splitlines()
    block = []
    for line in lines:
        if not line.startswith("#"):
            break
        block.append(line.lstrip("#").strip())
    words = " ".join(block).split()
    assert len(words) >= 12, f"{path.name}: begin with a '#' comment block that says what the scenario shows"


def hooks() -> dict[str, dict]:
    return {h["id"]: h for h in yaml.safe_load((ROOT / ".pre-commit-hooks.yaml").read_text())}


def test_pre_commit_hooks_are_the_project_commands():
    found = hooks()
    assert set(found) == {"mis-check", "mis-fmt"}
    assert found["mis-check"]["entry"] == "mis check" and found["mis-fmt"]["entry"] == "mis fmt --check"
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    for hook in found.values():
        assert hook["language"] == "python"  # pre-commit pip-installs this repository for it
        assert shlex.split(hook["entry"])[0] in scripts
        files = re.compile(hook["files"])
        assert all(files.search(p.as_posix()) for p in LIBRARY) and not files.search("scenario.json")


@pytest.mark.parametrize("hook_id", ["mis-check", "mis-fmt"])
def test_pre_commit_hooks_pass_a_shipped_scenario_and_fail_a_broken_one(hook_id, tmp_path):
    # pre-commit runs `entry` with the staged file names appended
    argv = shlex.split(hooks()[hook_id]["entry"])[1:]
    good = CliRunner().invoke(app, [*argv, str(ROOT / "scenarios" / "two_body.mis")])
    assert good.exit_code == 0, good.output
    bad = tmp_path / "bad.mis"
    bad.write_text('mission "x" {\n epoch 2026-01-01T00:00:00 UTC\n')
    assert CliRunner().invoke(app, [*argv, str(bad)]).exit_code == 1


def test_the_ci_recipe_runs_these_commands_and_names_these_hooks():
    workflow, config = (yaml.safe_load(block) for block in
                        re.findall(r"```yaml\n(.*?)```", (ROOT / "docs" / "ci.md").read_text(), re.S))
    steps = [step.get("run", "") for job in workflow["jobs"].values() for step in job["steps"]]
    assert "mis check --format github scenarios/" in steps and "mis fmt --check scenarios/" in steps
    assert {h["id"] for repo in config["repos"] for h in repo["hooks"]} == set(hooks())
