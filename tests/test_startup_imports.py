"""What start-up imports (issue 17, goal 1; the times are bench/startup.py's): `mis check` loads
no numeric library, and the run path (runner, executor, handlers, the compiled n-body propagator)
loads scipy.optimize and scipy.integrate only when a computation asks for them."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NUMERIC = ("numpy", "scipy", "cvxpy", "numba")


def _modules(code: str) -> set[str]:
    code += "\nprint('\\n'.join(sorted(sys.modules)))\n"
    run = subprocess.run([sys.executable, "-c", "import sys\n" + code], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    return set(run.stdout.split())


def test_mis_check_imports_nothing_numeric():
    scenario = ROOT / "scenarios" / "translunar_coast.mis"
    loaded = _modules("from mis.interpreter.cli import app\n"
                      f"try:\n    app(['check', {str(scenario)!r}])\n"
                      "except SystemExit as e:\n    assert not e.code\n")
    assert not {m for m in loaded if m.split(".")[0] in NUMERIC}


def test_run_path_imports_no_scipy_optimize_or_integrate():
    loaded = _modules("import mis.interpreter.run.runner, mis.interpreter.run.execute\n"
                      "import mis.stdlib.propagators.nbody, mis.stdlib.propagators.integrators\n")
    assert "numba" in loaded  # the compiled propagator is there
    assert not {m for m in loaded if m.startswith(("scipy.optimize", "scipy.integrate"))}


def test_mis_check_entry_point_runs_without_typer():
    scenario = ROOT / "scenarios" / "translunar_coast.mis"
    loaded = _modules("from mis.interpreter.cli import main\n"
                      f"sys.argv = ['mis', 'check', {str(scenario)!r}]\n"
                      "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code\n")
    assert "mis.interpreter.frontend.session" in loaded and "typer" not in loaded


BROKEN = 'mission "b" {\n  epoch 2026-01-01T00:00:00 UTC\n}\nspacecraft s { mass 5 s }\nstaton x { }\n'


@pytest.mark.parametrize("args", [
    ["check", "{bad}"], ["check", "{bad}", "--format", "json"], ["check", "--format=github", "{bad}", "{good}"],
    ["check", "{good}", "--set", "injection.at=T0 + 1 h"], ["check", "{good}", "--set", "nowhere.x=1"],
    ["check", "{missing}"], ["check", "{folder}"], ["check", "{good}", "--allow-read", "{folder}"],
])
def test_check_without_typer_says_what_the_typer_command_says(args, tmp_path, capsys):
    """`mis check` takes a path past typer (start-up): the same output and exit status."""
    from typer.testing import CliRunner

    from mis.interpreter.cli import _fast, app

    (tmp_path / "bad.mis").write_text(BROKEN)
    names = {"bad": tmp_path / "bad.mis", "good": ROOT / "scenarios" / "translunar_coast.mis",
             "missing": tmp_path / "none.mis", "folder": tmp_path}
    argv = [a.format(**names) for a in args]
    status = _fast(argv)
    fast = capsys.readouterr()
    typed = CliRunner().invoke(app, argv)
    assert status == typed.exit_code and fast.out == typed.stdout and fast.err == typed.stderr


@pytest.mark.parametrize("args", [["check"], ["check", "--help"], ["check", "x.mis", "--format", "xml"],
                                  ["check", "x.mis", "--unknown"], ["check", "x.mis", "--set"], ["run"], []])
def test_check_without_typer_leaves_usage_and_other_commands_to_typer(args):
    from mis.interpreter.cli import _fast

    assert _fast(args) is None


def test_grammar_tables_are_cached_and_a_damaged_cache_is_rebuilt(tmp_path):
    """The LALR tables are analysed once into the user's cache folder (not the package, so a
    non-editable install keeps them); a damaged cache file is built again, to the same parse."""
    code = ("from mis.grammar import syntax\n"
            f"doc = syntax.parse(open({str(ROOT / 'scenarios' / 'translunar_coast.mis')!r}).read())\n"
            "print(len(doc.items), len(doc.diagnostics), [i.keyword for i in doc.items])\n")
    env = {**os.environ, "MIS_CACHE_DIR": str(tmp_path / "cache")}
    runs = []
    for damage in (None, b"garbage", None):
        if damage is not None:
            for f in (tmp_path / "cache").iterdir():
                f.write_bytes(damage)
        run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
        assert run.returncode == 0 and not run.stderr, run.stderr
        runs.append(run.stdout)
        assert len(list((tmp_path / "cache").glob("grammar-*.lark"))) == 1
    assert runs[0] == runs[1] == runs[2] and runs[0].startswith("5 0")
    assert next((tmp_path / "cache").iterdir()).stat().st_size > 10000  # written again after the damage
