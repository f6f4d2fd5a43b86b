"""What start-up imports (issue 17, goal 1; the times are bench/startup.py's): `mis check` loads
no numeric library, and the run path (runner, executor, handlers, the compiled n-body propagator)
loads scipy.optimize and scipy.integrate only when a computation asks for them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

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
