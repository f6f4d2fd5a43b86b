"""The compiled propagator is compiled once: the first process that needs a kernel says so at once
(compile_notice), and a second process loads it from numba's cache without a word. The cache
check keys on forces.py's content, so a reinstall of the same files keeps the compiled kernels."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from mis.stdlib.propagators.compile_notice import MESSAGE
from mis.stdlib.propagators.integrators import drop_stale_cache

ROOT = Path(__file__).resolve().parents[2]

# one small cached mis kernel, compiled (or loaded) in a process where the notice is on, as
# `mis run` turns it on (MIS_COMPILE_NOTICE, read when the propagators package is imported)
PROBE = """
import mis.stdlib.propagators
from mis.stdlib import kepler
kepler._stumpff_series(0.1, 2)
"""


def _run_probe(python: str, env: dict[str, str], cwd: Path) -> str:
    out = subprocess.run([python, "-c", PROBE], capture_output=True, text=True, env=env, cwd=cwd, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stderr


def test_second_process_reuses_the_compile_cache(tmp_path):
    path = os.pathsep.join(p for p in (str(ROOT / "src"), os.environ.get("PYTHONPATH", "")) if p)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": path,
           "MIS_COMPILE_NOTICE": "1"}
    first = _run_probe(sys.executable, env, tmp_path)
    assert MESSAGE in first and "kernels compiled" in first
    assert _run_probe(sys.executable, env, tmp_path) == ""


def _cache_with(tmp_path: Path, forces_text: str) -> tuple[Path, Path, Path]:
    cache, forces = tmp_path / "cache", tmp_path / "forces.py"
    forces.write_text(forces_text)
    drop_stale_cache(cache, "integrators", forces)
    kernel = cache / "integrators.trial_step-1.py311.nbi"
    kernel.write_text("compiled")
    return cache, forces, kernel


def test_cache_survives_a_reinstall_of_the_same_forces(tmp_path):
    cache, forces, kernel = _cache_with(tmp_path, "force model v1\n")
    forces.write_text("force model v1\n")  # a reinstall: the same content, a newer mtime
    os.utime(forces, (kernel.stat().st_mtime + 100, kernel.stat().st_mtime + 100))
    drop_stale_cache(cache, "integrators", forces)
    assert kernel.exists()


def test_cache_dropped_when_forces_changes(tmp_path):
    cache, forces, kernel = _cache_with(tmp_path, "force model v1\n")
    forces.write_text("force model v2\n")
    drop_stale_cache(cache, "integrators", forces)
    assert not kernel.exists()
    assert len(list(cache.glob("integrators.forces-*.stamp"))) == 1
