"""Start-up: what a user waits for before mis does anything, for goal 1 of issue 17.

    python bench/startup.py [--repeats 3] [--top 8]

Each figure is the median of --repeats fresh processes (the machine may be shared):
- import time (`python -X importtime`, the sum over top-level imports) of `mis --version`,
  `mis check scenarios/translunar_coast.mis` and `mis run scenarios/translunar_coast.mis`, with
  the largest top-level imports of each; goal: `mis check` under 0.3 s of imports, and
  `mis --version` too;
- the whole `mis run scenarios/translunar_coast.mis` process against the whole process of
  bench/plain_coast.py, an independent plain scipy + jplephem script doing the same coast (the
  same force model, tolerances, events and B-plane; it imports nothing of mis), both timed here;
  goal: mis at least 5x faster. A bare `python -c pass` is timed for scale.
The run's numba cache is warmed first (a compile there is reported, not timed).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "translunar_coast.mis"
PLAIN = ROOT / "bench" / "plain_coast.py"
IMPORT_GOAL_S = 0.3
RUN_GOAL = 5.0


def mis_command() -> list[str]:
    """The installed `mis` script when it sits beside this interpreter, else `python -m`."""
    script = Path(sys.executable).with_name("mis")
    if script.is_file():
        return [sys.executable, str(script)]
    return [sys.executable, "-m", "mis.interpreter.cli"]


def environment() -> dict[str, str]:
    path = os.pathsep.join(p for p in (str(ROOT / "src"), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path}


def wall(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, subprocess.CompletedProcess]:
    t = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    elapsed = time.perf_counter() - t
    if out.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{out.stderr[-2000:]}")
    return elapsed, out


def import_times(stderr: str) -> dict[str, float]:
    """Cumulative seconds of each top-level import in `-X importtime` output."""
    top: dict[str, float] = defaultdict(float)
    for line in stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        _, cumulative, name = line[len("import time:"):].split("|")
        if not name.startswith("  "):  # depth 0: one space after the bar
            top[name.strip()] += int(cumulative) / 1e6
    return top


def median_imports(cmd: list[str], env, cwd, repeats: int) -> tuple[float, dict[str, float]]:
    timed = [cmd[0], "-X", "importtime", *cmd[1:]]
    runs = [import_times(wall(timed, env, cwd)[1].stderr) for _ in range(repeats)]
    totals = [sum(r.values()) for r in runs]
    names = {n for r in runs for n in r}
    return statistics.median(totals), {n: statistics.median(r.get(n, 0.0) for r in runs) for n in names}


def verdict(ok: bool) -> str:
    return "met" if ok else "missed"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--top", type=int, default=8, help="how many top-level imports to list per command")
    args = ap.parse_args()
    env, mis = environment(), mis_command()
    print(f"start-up, median of {args.repeats} processes; {os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.2f}; "
          f"mis as: {' '.join(Path(c).name for c in mis)}")
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        run = [*mis, "run", str(SCENARIO), "--out", str(cwd / "out")]
        first, out = wall(run, env, cwd)
        compiled = "compiling the propagator" in out.stderr
        print(f"warm-up mis run: {first:.2f} s" + (" (it compiled the numba cache)" if compiled else ""))
        commands = {"mis --version": [*mis, "--version"], "mis check": [*mis, "check", str(SCENARIO)],
                    "mis run": run}
        imports = {}
        for label, cmd in commands.items():
            total, top = median_imports(cmd, env, cwd, args.repeats)
            imports[label] = total
            largest = sorted(top.items(), key=lambda kv: -kv[1])[:args.top]
            print(f"{label:14s} imports {total:6.3f} s: " + ", ".join(f"{n} {s:.3f}" for n, s in largest))
        bare = statistics.median(wall([sys.executable, "-c", "pass"], env, cwd)[0]
                                 for _ in range(args.repeats))
        times = {label: statistics.median(wall(cmd, env, cwd)[0] for _ in range(args.repeats))
                 for label, cmd in commands.items()}
        plain_runs = [wall([sys.executable, str(PLAIN)], env, cwd) for _ in range(args.repeats)]
        t_plain = statistics.median(t for t, _ in plain_runs)
        theirs = json.loads(plain_runs[0][1].stdout)
        ours = json.loads((cwd / "out" / "summary.json").read_text())["events"][-1]
    print(f"whole process: python -c pass {bare:.3f} s | " +
          " | ".join(f"{label} {t:.3f} s" for label, t in times.items()) + f" | plain coast {t_plain:.3f} s")
    print(f"same coast: closest approach at ET {ours['et']:.3f} (mis) vs {theirs['arrival_et']:.3f} (plain), "
          f"radius {ours['elements']['rp_km']:.4f} vs {theirs['rp_km']:.4f} km")
    ratio = t_plain / times["mis run"]
    goals = [
        (f"mis check imports {imports['mis check']:.3f} s < {IMPORT_GOAL_S} s",
         imports["mis check"] < IMPORT_GOAL_S),
        (f"mis --version imports {imports['mis --version']:.3f} s < {IMPORT_GOAL_S} s",
         imports["mis --version"] < IMPORT_GOAL_S),
        (f"mis run of the coast {ratio:.2f}x the plain scipy process >= {RUN_GOAL:g}x", ratio >= RUN_GOAL),
    ]
    for text, ok in goals:
        print(f"goal: {text}: {verdict(ok)}")


if __name__ == "__main__":
    main()
