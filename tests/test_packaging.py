"""Both install forms work: `pip install .` (a wheel: the top-level folders become mis.*) and
`pip install -e .` (a source checkout, through src/mis's package path)."""

from __future__ import annotations

import subprocess
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow  # builds and installs the package into new environments: not in the quick set


PROBE = """
import json, mis, mis.interpreter.cli, mis.grammar, mis.stdlib.catalog
from importlib.resources import files
print(json.dumps({
    "interpreter": mis.interpreter.__file__,
    "grammar": len(mis.grammar.grammar_text()),
    "scenarios": sorted(p.name for p in files("mis.scenarios").iterdir() if p.name.endswith(".mis")),
}))
"""


def _venv_with_our_dependencies(where: Path) -> Path:
    """A fresh venv that sees this environment's installed packages (no network for them)."""
    venv.EnvBuilder(with_pip=True).create(where)
    site = next((where / "lib").glob("python*/site-packages"))
    (site / "_parent.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return where / "bin" / "python"


@pytest.mark.parametrize("editable", [False, True], ids=["wheel", "editable"])
def test_install_forms_import_the_same_package(tmp_path, editable):
    import json

    python = _venv_with_our_dependencies(tmp_path / "venv")
    args = [str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation" if _has_hatchling() else "",
            *(["-e"] if editable else []), str(ROOT)]
    r = subprocess.run([a for a in args if a], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    out = subprocess.run([str(python), "-c", PROBE], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    where = Path(info["interpreter"]).resolve()
    if editable:
        assert where == ROOT / "interpreter" / "__init__.py"
    else:
        assert (tmp_path / "venv") in where.parents and where.parent.parent.name == "mis"
    assert info["grammar"] > 1000
    assert {"translunar_coast.mis", "two_body.mis"} <= set(info["scenarios"])


def _has_hatchling() -> bool:
    """With the build backend installed here, skip pip's isolated build (no download)."""
    try:
        import hatchling  # noqa: F401
    except ImportError:
        return False
    return True


def test_compile_cache_is_reused_after_a_wheel_install(tmp_path):
    """After `pip install .`, the first process compiles a kernel and says so; the second loads it
    from the cache (next to the installed sources, or the user cache folder when that is read-only)."""
    import os

    from mis.stdlib.propagators.compile_notice import MESSAGE

    python = _venv_with_our_dependencies(tmp_path / "venv")
    isolation = "--no-build-isolation" if _has_hatchling() else ""
    args = [str(python), "-m", "pip", "install", "-q", "--no-deps", isolation, str(ROOT)]
    r = subprocess.run([a for a in args if a], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    env["XDG_CACHE_HOME"], env["MIS_COMPILE_NOTICE"] = str(tmp_path / "user-cache"), "1"
    probe = "import mis.stdlib.propagators\nfrom mis.stdlib import kepler\nkepler._stumpff_series(0.1, 2)\n"
    runs = [subprocess.run([str(python), "-c", probe], capture_output=True, text=True, cwd=tmp_path, env=env,
                           timeout=300) for _ in range(2)]
    assert all(run.returncode == 0 for run in runs), runs[0].stderr + runs[1].stderr
    assert MESSAGE in runs[0].stderr
    assert runs[1].stderr == ""
