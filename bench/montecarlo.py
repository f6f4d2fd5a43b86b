"""Benchmark: the RAE-B Monte Carlo (scenarios/raeb/raeb_montecarlo.mis: lunar zero iterate,
tracking from three stations, two midcourses, the solid-retro insertion) with 1 and 2 workers.

Baseline, measured in the same run: the same simulate-mode sample run back to back in this
process (no executor, no store, no worker start-up). Prints, for `mis run --mode montecarlo
--samples N --workers K` (the real command, a fresh process each), the wall time, the samples
per second the executor reports, the scaling from 1 to 2 workers, the executor's efficiency
against the baseline, and the time 1000 samples would take at the measured rate (issue goal:
under 60 s on 2 cores).

    python bench/montecarlo.py [--samples 200] [--baseline 20]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mis.interpreter.montecarlo.sample import sample
from mis.interpreter.montecarlo.executor import Job
from mis.interpreter.frontend.session import check_file

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "raeb" / "raeb_montecarlo.mis"
MIS = Path(sys.executable).parent / "mis"
GOAL_SAMPLES, GOAL_S = 1000, 60.0


def baseline(count: int) -> float:
    """Seconds per sample, samples run in this process one after the other (after a warm-up)."""
    checked = check_file(SCENARIO)
    s = checked.loaded.scenario
    job = Job(s.montecarlo.seed, s.model_dump(mode="json", by_alias=True), "simulate")
    sample(job, 0)  # solves the zero iterate, loads the compiled propagator
    t = time.perf_counter()
    for i in range(1, count + 1):
        out = sample(job, i)
        if out["status"] != "ok":
            raise SystemExit(f"sample {i} failed: {out['reason']}")
    return (time.perf_counter() - t) / count


def montecarlo(samples: int, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        r = subprocess.run([str(MIS), "run", str(SCENARIO), "--samples", str(samples), "--workers", str(workers),
                            "--out", tmp], capture_output=True, text=True)
        wall = time.perf_counter() - t
        if r.returncode != 0:
            raise SystemExit(f"mis run failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
        block = json.loads((Path(tmp) / "summary.json").read_text())["montecarlo"]
    return {"wall_s": wall, "elapsed_s": block["elapsed_s"], "rate": block["samples_per_s"],
            "failures": block["failures"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--baseline", type=int, default=20, help="samples in the in-process baseline")
    args = ap.parse_args()

    per = baseline(args.baseline)
    print(f"baseline: {per * 1e3:.1f} ms per sample in one process ({1 / per:.2f} samples/s)")
    runs = {k: montecarlo(args.samples, k) for k in (1, 2)}
    for k, r in runs.items():
        print(f"{k} worker{'s' if k > 1 else ' '}: {args.samples} samples in {r['elapsed_s']:.1f} s "
              f"(wall {r['wall_s']:.1f} s with the covariance and nominal runs), {r['rate']:.2f} samples/s, "
              f"{r['failures']} failed; {r['rate'] * per / k:.2f} of the baseline per worker")
    scaling = runs[2]["rate"] / runs[1]["rate"]
    print(f"scaling 1 -> 2 workers: {scaling:.2f}x")
    eta = GOAL_SAMPLES / runs[2]["rate"]
    verdict = "meets" if eta < GOAL_S else "misses"
    print(f"{GOAL_SAMPLES} samples at the 2-worker rate: {eta:.0f} s ({verdict} the {GOAL_S:.0f} s goal)")


if __name__ == "__main__":
    main()
