"""Run a checked scenario: build the environment, the propagator and the recorders, walk the
graph. Imports the numeric core (numpy, scipy), so the language server never imports it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mis.interpreter.run.modes import CovarianceMode, NominalMode, OdMode, SampleMode
from mis.interpreter.run.context import Failure, RunContext, Vehicle
from mis.interpreter.navigation.generalized import ActualLayer
from mis.interpreter.frontend.graph import EventGraph, build
from mis.interpreter.run.handlers.zero_iterate import solve_initial_states
from mis.interpreter.frontend.model.scenario import Scenario
from mis.interpreter.navigation.covariance import CovarianceLayer
from mis.interpreter.output import files
from mis.interpreter.output.mcap_recorder import McapRecorder
from mis.interpreter.output.recorder import QuietRecorder
from mis.interpreter.output.summary import SummaryRecorder
from mis.interpreter.run.runner import Recorder, Runner, RunResult
from mis.interpreter.navigation.simulation import SampleLayer, actual_environment, actual_world
from mis.stdlib import catalog
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris


def environment(s: Scenario) -> Environment:
    """The assumed world's environment: the mission's ephemeris and the scenario's body constants."""
    return Environment(
        Ephemeris(s.mission.ephemeris),
        earth_orientation=s.mission.earth_orientation,
        gm_values={b.name: b.gm for b in s.bodies if b.gm is not None},
        radii={b.name: b.radius for b in s.bodies if b.radius is not None},
        soi_radii={b.name: b.soi_radius for b in s.bodies if b.soi_radius is not None},
        j2_values={b.name: b.j2 for b in s.bodies if b.j2 is not None},
        gravity_fields={b.name: _gravity_field(b.gravity) for b in s.bodies if b.gravity is not None},
    )


def _gravity_field(g: Any) -> Any:
    """The coefficients of a `gravity` declaration: read when the scenario was checked (the file
    policy: interpreter/frontend/gravity_file.py), or the shipped field, which needs no file."""
    if g._field is not None:
        return g._field
    if g.file is None:
        from mis.stdlib import gravity_field

        return gravity_field.shipped(g.degree)
    raise ValueError(f"the gravity field file {g.file} was not read: a scenario loaded without its check "
                     "(such as a Monte Carlo worker's copy) has no file policy to read it under")


def make_propagator_for(s: Scenario):
    """(environment, center=None) -> the mission's propagator plugin, built for that world/centre."""
    spec = catalog.spec("propagator", s.mission.propagator.plugin)

    def make_propagator(e: Environment, center: str | None = None):
        params = s.mission.propagator
        if center is not None and center != params.center:
            params = params.model_copy(update={"center": center})
        return catalog.load(spec)(params, e)

    return make_propagator


WINDOW_MARGIN = 86400.0  # s, either side of the reach


def reach(s: Scenario, graph: EventGraph, start: float) -> tuple[float, float]:
    """The span a run can reach, for the ephemeris refits of its shifted environments: from the
    earliest known epoch to the latest known one or the last stop the runner may look for a
    geometric event at (start + max_duration), plus the max_duration a handler (a midcourse's
    targeting, a prediction, a probe release) may propagate on from a stop; a day's margin."""
    known = [start, graph.t0, *(n.et for n in graph.nodes.values() if n.et is not None)]
    d = s.mission.max_duration
    return min(known) - WINDOW_MARGIN, max(*known, start + d) + d + WINDOW_MARGIN


def context(s: Scenario, mode: str, *, seed: int = 0, index: int = 0, solved: dict | None = None,
            ) -> tuple[RunContext, EventGraph]:
    """The run context and event graph of a run of `s` in `mode` (a Failure: it cannot start)."""
    env = environment(s)
    make_propagator = make_propagator_for(s)
    propagator = make_propagator(env)
    sc = s.vehicle()
    t0 = s.mission.epoch.et
    vehicle = Vehicle(sc.name if sc else "spacecraft", t0, None, sc.mass if sc else None)
    if solved is None:
        solved = solve_initial_states(s, env, propagator)
    graph = build(s, t0, {name: v.et for name, v in solved.items()})
    start = min((n.et for n in graph.nodes.values() if n.kind == "initial" and n.et is not None), default=t0)
    env.window = reach(s, graph, start)  # a shifted ephemeris is refit there only
    ctx = RunContext(s, mode, env, propagator, vehicle, start, s.mission.center, graph=graph,
                     make_propagator=make_propagator, solved=solved)
    ctx.strategy = strategy(mode, ctx, seed, index)
    return ctx, graph


def run(s: Scenario, mode: str, out: Path | None, recorders: list[Recorder] | None = None, *,
        seed: int = 0, index: int = 0, solved: dict | None = None) -> RunResult:
    """Run a scenario in `mode`; with `out`, write out/run.mcap and out/summary.json. A simulation
    draws its random numbers from numpy.random.default_rng([seed, index]). `solved`: the initial
    states already solved (a Monte Carlo worker solves them once). General targeting blocks are
    solved first (interpreter/run/general_targeting.py), and the run flies their solution."""
    recs = list(recorders or [])
    if out is not None:
        files.begin(out, s.mission.title, mode)  # summary.json says "running" until the run ends
        recs += [McapRecorder(out / "run.mcap", s.mission.center, env=environment(s)),
                 SummaryRecorder(out / "summary.json")]
    targeted: dict = {}
    if any(e.kind == "targeting" and e.general for e in s.events):
        from mis.interpreter.run.general_targeting import solve_all

        s, targeted = solve_all(s)
    try:
        ctx, graph = context(s, mode, seed=seed, index=index, solved=solved)
    except Failure as e:
        return failed_before_start(s, mode, e, recs)
    ctx.targeted = targeted
    return Runner(ctx, graph, recs).run()


def strategy(mode: str, ctx: RunContext, seed: int, index: int) -> NominalMode:
    """The layers a run in `mode` carries (run/modes.py), by the mode's builder in STRATEGIES."""
    return STRATEGIES.get(mode, _nominal)(ctx, seed, index)


def _nominal(ctx: RunContext, seed: int, index: int) -> NominalMode:
    return NominalMode()


def _covariance(ctx: RunContext, seed: int, index: int) -> NominalMode:
    """A covariance layer, with the generalized covariance's actual moments when the scenario has
    a `world actual` (STEAP ch. 8)."""
    s = ctx.scenario
    nav = CovarianceLayer(s, ctx.graph, ctx.env, ctx.make_propagator)
    if actual_world(s) is not None:
        nav.actual = ActualLayer(nav, s, ctx.env)
    return CovarianceMode(nav)


def _simulate(ctx: RunContext, seed: int, index: int) -> NominalMode:
    """A covariance layer and one sample of the actual world, drawn from default_rng([seed, index])."""
    s, env, make = ctx.scenario, ctx.env, ctx.make_propagator
    nav = CovarianceLayer(s, ctx.graph, env, make)
    ctx.seed, ctx.sample_index = seed, index
    actual_env = actual_environment(s, env)
    return SampleMode(nav, SampleLayer(nav, np.random.default_rng([seed, index]), make(actual_env),
                                       actual_world(s), make_propagator=make, actual_env=actual_env))


def _od(ctx: RunContext, seed: int, index: int) -> NominalMode:
    """The estimation problem of the scenario's tracking data (interpreter/navigation/od.py)."""
    return OdMode(ctx)


STRATEGIES = {"nominal": _nominal, "covariance": _covariance, "simulate": _simulate, "od": _od}


def run_montecarlo(s: Scenario, out: Path, *, samples: int, seed: int, workers: int | None = None,
                   scheduler: str | None = None, resume: bool = False,
                   recorders: list[Recorder] | None = None) -> RunResult:
    """Monte Carlo mode: `samples` simulated samples (streamed to OUT/samples.duckdb), covariance
    mode's predictions when there is an initial covariance, and the nominal run (its trajectory in
    run.mcap and its events in summary.json) carrying the `montecarlo` block of statistics."""
    from mis.interpreter.montecarlo import statistics
    from mis.interpreter.montecarlo.sample import job_of, montecarlo, solved_states

    if any(e.kind == "targeting" and e.general for e in s.events):  # solved once, on the nominal: each
        from mis.interpreter.run.general_targeting import solve_all  # sample's run then starts converged

        s = solve_all(s)[0]
    out.mkdir(parents=True, exist_ok=True)
    # the folder says "running" once the job is accepted (a refused --resume leaves the last run as it was)
    mc = montecarlo(s, seed, samples, out, workers=workers, scheduler=scheduler, resume=resume,
                    on_start=lambda: files.begin(out, s.mission.title, "montecarlo"))
    try:  # solved once per process: those of the samples when they ran here (the covariance and nominal
        solved = solved_states(job_of(s, seed))  # runs reuse them), else now
    except Failure:
        solved = None  # the runs below report it
    has_covariance = any(e.kind == "initial" and e.covariance is not None for e in s.events)
    predicted = run(s, "covariance", None, solved=solved) if has_covariance else None
    criteria = [statistics.Criterion(c.path, c.min, c.max, c.name)
                for c in (s.montecarlo.criteria if s.montecarlo else [])]
    cov = {"events": predicted.events} if predicted is not None and predicted.status == "ok" else None
    block = statistics.montecarlo_summary(mc.results, seed, criteria, covariance_summary=cov)
    block.update(store=str(mc.store), elapsed_s=mc.elapsed_s, samples_per_s=mc.rate, workers=workers,
                 scheduler=scheduler, reused=mc.reused)
    recs = [*(recorders or []), _MonteCarloBlock(block),
            McapRecorder(out / "run.mcap", s.mission.center, env=environment(s)), SummaryRecorder(out / "summary.json")]
    result = run(s, "nominal", None, recs, solved=solved)
    result.mode = "montecarlo"
    return result


class _MonteCarloBlock(QuietRecorder):
    """Attaches the statistics to the nominal run's result before the summary is written."""

    def __init__(self, block: dict):
        self.block = block

    def finish(self, result: RunResult) -> None:
        result.mode = "montecarlo"
        result.montecarlo = self.block
        if self.block.get("diverged"):  # a diverged filter is a result, here of some of the samples
            n, total = self.block["diverged"], self.block["samples"]
            result.warnings.append({"message": f"the filter diverged in {n} of {total} samples "
                                               "(samples.duckdb: simulation.diverged)",
                                    "et": None, "utc": None, "code": "diverged"})


def failed_before_start(s: Scenario, mode: str, e: Failure, recorders: list[Recorder]) -> RunResult:
    """A run that could not start (an initial state that does not converge): a reported result."""
    result = RunResult(s.mission.title, mode, "failed", failure={
        "event": e.event, "et": e.et, "utc": None, "message": str(e)})
    for r in recorders:
        r.finish(result)
    return result
