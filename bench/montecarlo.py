"""Benchmark: Monte Carlo throughput, goal 3 of issue 17, on the RAE-B Monte Carlo
(scenarios/raeb/raeb_montecarlo.mis: lunar zero iterate, tracking from three stations, two
midcourses, the solid-retro insertion).

    python bench/montecarlo.py [--samples 200] [--baseline 20] [--dask] [--profile 10]

Prints, all measured in this one run:
- the load average (the machine may be shared: the figures are only as good as it is quiet);
- the baseline: the same sample run back to back in this process after a warm-up (no executor,
  no store, no workers), wall and CPU ms per sample, the CPU seconds of the warm-up (the
  start-up a run pays once), and from these an estimate of the figures below on 2 idle cores;
- for `mis run --mode montecarlo --samples N --workers K`, K = 1 and 2 (the real command, a
  fresh process each): the wall time of the process, and the samples per second the executor
  reports (its `samples_per_s`: samples over the executor's wall time, worker start-up and the
  store included; the covariance and nominal runs of the summary are outside it);
- the ratio 2 workers / 1 worker (goal: >= 1.8 at 200 samples), the time 1000 samples take at
  the 2-worker rate (goal: under 10 s on 2 cores), and whether the samples of the two runs are
  the same bit for bit (every stored result, and the `montecarlo` statistics of summary.json);
- with --dask: the same N samples through `--scheduler` on a local Dask cluster of 2 worker
  processes started here, and whether its samples and statistics are bit-identical too;
- with --profile M: cProfile of M warm samples, the 25 functions of largest own time.
Each goal is printed as met or missed. On a shared machine, run it when the machine is quiet.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mis.interpreter.frontend.session import check_file
from mis.interpreter.montecarlo.executor import Job, read_store
from mis.interpreter.montecarlo.sample import sample

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "raeb" / "raeb_montecarlo.mis"
GOAL_SAMPLES, GOAL_S, GOAL_SCALING = 1000, 10.0, 1.8
# the parts of the montecarlo block that describe the run, not the samples
RUN_KEYS = ("store", "elapsed_s", "samples_per_s", "workers", "scheduler", "reused")


def mis_command() -> list[str]:
    script = Path(sys.executable).with_name("mis")
    if script.is_file():
        return [sys.executable, str(script)]
    return [sys.executable, "-m", "mis.interpreter.cli"]


def environment() -> dict[str, str]:
    path = os.pathsep.join(p for p in (str(ROOT / "src"), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path}


def job() -> Job:
    s = check_file(SCENARIO).loaded.scenario
    return Job(s.montecarlo.seed, s.model_dump(mode="json", by_alias=True), "simulate")


def baseline(j: Job, count: int) -> tuple[float, float, float]:
    """Wall and CPU seconds per sample, samples run in this process one after the other after a
    warm-up, and the CPU seconds of that warm-up (the zero iterate, the compiled propagator loaded,
    what a sample imports): the start-up every run pays once. CPU time is what a busy shared machine
    inflates least."""
    c = time.process_time()
    sample(j, 0)
    start = time.process_time() - c
    t, c = time.perf_counter(), time.process_time()
    for i in range(1, count + 1):
        out = sample(j, i)
        if out["status"] != "ok":
            raise SystemExit(f"sample {i} failed: {out['reason']}")
    return (time.perf_counter() - t) / count, (time.process_time() - c) / count, start


def profile(j: Job, count: int, top: int = 25) -> str:
    sample(j, 0)
    pr = cProfile.Profile()
    pr.enable()
    for i in range(1, count + 1):
        sample(j, i)
    pr.disable()
    text = io.StringIO()
    pstats.Stats(pr, stream=text).sort_stats("tottime").print_stats(top)
    return text.getvalue()


def montecarlo(samples: int, extra: list[str]) -> dict:
    """One `mis run` of the scenario; its wall time, the executor's figures, samples and statistics."""
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        r = subprocess.run([*mis_command(), "run", str(SCENARIO), "--samples", str(samples), *extra,
                            "--out", tmp], capture_output=True, text=True, env=environment(), cwd=ROOT)
        wall = time.perf_counter() - t
        if r.returncode != 0:
            raise SystemExit(f"mis run failed ({r.returncode}):\n{r.stdout}\n{r.stderr[-3000:]}")
        block = json.loads((Path(tmp) / "summary.json").read_text())["montecarlo"]
        _, results = read_store(tmp)
    stats = {k: v for k, v in block.items() if k not in RUN_KEYS}
    return {"wall_s": wall, "elapsed_s": block["elapsed_s"], "rate": block["samples_per_s"],
            "failures": block["failures"], "stats": json.dumps(stats, sort_keys=True),
            "samples": json.dumps(results, sort_keys=True)}


def same(a: dict, b: dict) -> str:
    return "identical" if a["samples"] == b["samples"] and a["stats"] == b["stats"] else "DIFFERENT"


def verdict(ok: bool) -> str:
    return "met" if ok else "missed"


def dask_run(samples: int) -> dict | None:
    try:
        from distributed import LocalCluster
    except ImportError:
        print("dask: distributed is not installed (pip install '.[dask]'), skipped")
        return None
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        return montecarlo(samples, ["--scheduler", cluster.scheduler_address])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--baseline", type=int, default=20, help="samples in the in-process baseline")
    ap.add_argument("--dask", action="store_true",
                    help="also run through --scheduler on a local Dask cluster")
    ap.add_argument("--profile", type=int, default=0, metavar="M", help="cProfile M warm samples")
    args = ap.parse_args()

    print(f"load average at the start: {os.getloadavg()[0]:.2f} "
          "(2 cores; above ~0.5 the figures are pessimistic)")
    j = job()
    per, cpu, start = baseline(j, args.baseline)
    print(f"baseline: {per * 1e3:.1f} ms per sample in one process ({1 / per:.1f} samples/s), "
          f"{cpu * 1e3:.1f} ms of CPU; start-up {start:.2f} s of CPU")
    one, two = start + args.samples * cpu, start + args.samples * cpu / 2
    print(f"estimate from CPU time for 2 idle cores (not a measurement): {args.samples} samples in "
          f"{one:.1f} s on 1 worker, {two:.1f} s on 2 ({one / two:.2f}x); {GOAL_SAMPLES} samples in "
          f"{start + GOAL_SAMPLES * cpu / 2:.1f} s")
    if args.profile:
        print(profile(j, args.profile))
    runs = {k: montecarlo(args.samples, ["--workers", str(k)]) for k in (1, 2)}
    for k, r in runs.items():
        print(f"{k} worker{'s' if k > 1 else ' '}: {args.samples} samples in {r['elapsed_s']:.2f} s "
              f"({r['rate']:.1f} samples/s; process wall {r['wall_s']:.1f} s with the covariance and nominal "
              f"runs), {r['failures']} failed; {r['rate'] * per / k:.2f} of the baseline per worker")
    scaling = runs[2]["rate"] / runs[1]["rate"]
    print(f"scaling 1 -> 2 workers at {args.samples} samples: {scaling:.2f}x "
          f"(goal >= {GOAL_SCALING}x: {verdict(scaling >= GOAL_SCALING)})")
    eta = GOAL_SAMPLES / runs[2]["rate"]
    print(f"{GOAL_SAMPLES} samples at the 2-worker rate: {eta:.1f} s, {runs[2]['rate']:.1f} samples/s "
          f"(goal < {GOAL_S:.0f} s: {verdict(eta < GOAL_S)})")
    identical = same(runs[1], runs[2])
    print(f"samples and statistics, 1 vs 2 workers: {identical} (goal identical: "
          f"{verdict(identical == 'identical')})")
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")
    if args.dask:
        d = dask_run(args.samples)
        if d is not None:
            print(f"dask, 2 local worker processes: {args.samples} samples in {d['elapsed_s']:.2f} s "
                  f"({d['rate']:.1f} samples/s)")
            ident = same(runs[1], d)
            print(f"samples and statistics, 1 worker vs dask: {ident} (goal identical: "
                  f"{verdict(ident == 'identical')})")


if __name__ == "__main__":
    main()
