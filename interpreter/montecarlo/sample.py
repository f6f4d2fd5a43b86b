"""Monte Carlo mode: many simulate-mode samples of one scenario (STEAP SIMUL, MAESTRO §1.4).

A sample is a pure function of (scenario, seed, index): `sample(job, index)` runs simulate mode
with the random numbers of numpy.random.default_rng([seed, index]) and returns a compact record
of its events. The executor (interpreter/montecarlo/executor.py) maps it over local processes or a Dask
cluster and streams each record to OUT/samples.duckdb as it finishes; the statistics
(interpreter/montecarlo/statistics.py) become the `montecarlo` block of summary.json, next to the nominal
run's events, and are compared with covariance mode's predictions where both exist.
"""

from __future__ import annotations

import contextlib
from functools import lru_cache
from pathlib import Path
from typing import Any

from mis.interpreter.montecarlo.executor import Job, MonteCarloRun, run_samples


@lru_cache(maxsize=4)
def _prepared(job: Job) -> tuple[Any, Any]:
    """The scenario of a job and its initial states solved before the run, once per process."""
    import json

    from mis.interpreter.run.execute import environment, make_propagator_for
    from mis.interpreter.run.handlers.zero_iterate import solve_initial_states
    from mis.interpreter.frontend.load import load_json

    loaded = load_json(json.dumps(job.scenario))
    if not loaded.ok:
        raise ValueError("; ".join(d.message for d in loaded.diagnostics))
    s = loaded.scenario
    env = environment(s)
    solved = solve_initial_states(s, env, make_propagator_for(s)(env))
    return s, solved


def initialize(job: Job) -> None:
    """Per worker: load the scenario, solve its initial states, and run one warm-up sample (its result
    is dropped): the compiled propagators loaded, what a sample imports on first use (scipy.special
    for the NIS bounds) imported, and the per-epoch caches (the Earth orientation and the station
    states at the measurement epochs) filled. A sample is a pure function of (job, index), so the
    warm-up changes no result; a forked pool's workers inherit all of it (executor.start_method)."""
    _prepared(job)
    with contextlib.suppress(Exception):  # a sample that raises is that sample's failure, not the run's
        sample(job, 0)


def solved_states(job: Job) -> dict:
    """The initial states of the job's scenario as solved once per process (the nominal and
    covariance runs of a Monte Carlo reuse those of its samples)."""
    return _prepared(job)[1]


def sample(job: Job, index: int) -> dict[str, Any]:
    """One simulated sample: its status, events (ΔV, B-plane, elements) and final state."""
    from mis.interpreter.run.execute import run

    s, solved = _prepared(job)
    result = run(s, "simulate", None, [], seed=job.seed, index=index, solved=solved)
    # a diverged filter is a finished sample (its `simulation.diverged` says so; the summary counts them)
    out: dict[str, Any] = {"index": index, "status": "ok" if result.status == "diverged" else result.status,
                           "reason": (result.failure or {}).get("message", ""),
                           "events": [_compact(e) for e in result.events], "final": result.final}
    if result.simulation is not None:
        sim = result.simulation
        out["simulation"] = {"nis_mean": (sim.get("nis") or {}).get("mean"),
                             "diverged": (sim.get("divergence") or {}).get("diverged"),
                             "nees_final": sim["final"]["nees"],
                             "estimation_error_final": sim["final"]["estimation_error"],
                             "parameters": sim["parameters"]}
        probes = probe_simulations(result.events)
        if probes:
            out["simulation"]["probes"] = probes
    if result.failure is not None:
        out["failure"] = result.failure
    return out


def probe_simulations(events: list[dict[str, Any]]) -> dict[str, Any]:
    """Each released probe's `nees` and `estimation_error` at its stop (its stop's `simulation`)."""
    from mis.interpreter.montecarlo.statistics import probe_stops

    return {name: {k: stop["simulation"][k] for k in ("nees", "estimation_error")}
            for name, stop in probe_stops(events).items() if "simulation" in stop}


KEEP = ("name", "kind", "et", "utc", "dv_m_s", "dv_km_s", "fuel_kg", "burn_s", "mass_kg", "bplane", "elements",
        "target_errors", "skipped", "perilune", "estimated_elements", "elements_error", "estimated_bplane",
        "bplane_error", "bplane_actual", "bplane_delivery_error", "constraints")


def _compact(e: dict[str, Any]) -> dict[str, Any]:
    return {k: e[k] for k in KEEP if k in e}


def job_of(s: Any, seed: int) -> Job:
    """The Monte Carlo job of a scenario: its JSON form, the seed, simulate mode."""
    return Job(seed, s.model_dump(mode="json", by_alias=True), "simulate")


def montecarlo(s: Any, seed: int, samples: int, out: Path, *, workers: int | None, scheduler: str | None,
               resume: bool, on_start: Any = None) -> MonteCarloRun:
    job = job_of(s, seed)
    return run_samples(sample, job, samples, out, workers=workers, scheduler=scheduler, resume=resume,
                       initializer=initialize, on_start=on_start)
