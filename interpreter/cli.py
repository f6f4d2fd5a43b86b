"""The `mis` command line.

Exit status: 0 success; 1 the input has errors (diagnostics printed); 2 usage error;
3 the run finished with status "failed" (a numerical failure, reported in summary.json);
4 a simulate run finished with status "diverged" (its filter diverged: a warning names the epoch);
5 consistency mode: covariance mode and the Monte Carlo disagree (the verdict "disagree");
70 an internal error (a bug in mis: the message says so, without a traceback unless
MIS_DEBUG=1).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from enum import Enum
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any

from mis import __version__
from mis.grammar.diagnostics import Diagnostic, Source, render, render_all, to_github_lines, to_json_lines

# typer is imported when a command other than `mis check` or `mis --version` runs (`_app`): the
# commands are registered here and added to the typer app when it is built, and their
# annotations (strings, by the __future__ import) name `typer` only when typer reads them.
_COMMANDS: list[tuple[Callable[..., Any], dict[str, str]]] = []


def _command(name: str | None = None) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    def register(fn: Callable[..., Any]) -> Callable[..., Any]:
        _COMMANDS.append((fn, {"name": name} if name else {}))
        return fn

    return register


@lru_cache(maxsize=1)
def _app():
    """The typer app of every command (imports typer, which binds the module's `typer`)."""
    global typer
    import typer

    # Plain (click) help: typer's rich panels print every switch with a `<bool>` value it does not take
    # (`--plots <bool>`, even `--help <bool>`); click's formatter prints switches as switches.
    app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                      rich_markup_mode=None, help="mis: mission scenarios for lunar and interplanetary mission analysis.")
    app.callback()(_main)
    for fn, options in _COMMANDS:
        app.command(**options)(fn)
    return app


def __getattr__(name: str) -> Any:
    """`app` (the typer app) and `typer` are made on first use (PEP 562)."""
    if name == "app":
        return _app()
    if name == "typer":
        _app()
        return globals()["typer"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

EXIT_OK, EXIT_INPUT, EXIT_USAGE, EXIT_FAILED, EXIT_DIVERGED, EXIT_INTERNAL = 0, 1, 2, 3, 4, 70
EXIT_DISAGREE = 5
CONSISTENCY_SAMPLES = 400  # consistency mode's default: enough to resolve 15 % on a sigma (issue 14)
DEFAULT_EXAMPLE = "translunar_coast"


class Mode(str, Enum):
    nominal = "nominal"
    covariance = "covariance"
    simulate = "simulate"
    montecarlo = "montecarlo"
    consistency = "consistency"
    scan = "scan"
    od = "od"


class Format(str, Enum):
    human = "human"
    json = "json"


class CheckFormat(str, Enum):
    human = "human"
    json = "json"
    github = "github"


def _err(text: str) -> None:
    print(text, file=sys.stderr)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"mis {__version__}")
        raise typer.Exit(EXIT_OK)


def _main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """mis: mission scenarios for lunar and interplanetary mission analysis."""


def examples() -> dict[str, Path]:
    """The scenarios shipped with mis, by name."""
    from importlib.resources import files

    root = files("mis.scenarios")
    out = {}
    for entry in root.iterdir():
        if entry.name.endswith(".mis"):
            out[entry.name[:-4]] = Path(str(entry))
        elif entry.is_dir():
            for sub in entry.iterdir():
                if sub.name.endswith(".mis"):
                    out[f"{entry.name}/{sub.name[:-4]}"] = Path(str(sub))
    return out


@_command("examples")
def list_examples() -> None:
    """List the scenarios shipped with mis (run one with `mis run --example NAME`)."""
    for name, path in sorted(examples().items()):
        typer.echo(f"{name:32s} {path}")


ALLOW_READ_HELP = ("A folder outside the scenario's own folder tree that the files the scenario names (state opm) "
                   "may be read from; repeatable.")
SET_HELP = ("Override a scenario field, as if edited in the file: PATH is an event or declaration by name then the "
            "keys as written (mc1.at, mc1.law, spacecraft.rae_b.mass), VALUE in .mis syntax "
            "(mc1.at='injection + 10 h'); repeatable (docs/language.md, \"Overrides\").")
# annotation aliases as strings: typer.Option is evaluated when typer reads the signatures
AllowRead = "Annotated[list[Path] | None, typer.Option('--allow-read', metavar='DIR', help=ALLOW_READ_HELP)]"
SetOption = "Annotated[list[str] | None, typer.Option('--set', metavar='PATH=VALUE', help=SET_HELP)]"


def _print_diagnostics(diags: list[Diagnostic], source: Source, checked=None) -> None:
    """The diagnostics, each rendered against its text: the file, or the `--set` overrides."""
    if not diags:
        return
    if checked is None or checked.overrides is None:
        _err(render_all(diags, source))
        return
    _err("\n".join(render(d, where) for d, where in checked.place(diags)))


@_command()
def run(
    file: Annotated[Path | None, typer.Argument(help="The scenario (.mis, or its .json form).")] = None,
    mode: Annotated[Mode | None, typer.Option(help="Run mode (default: the scenario's `mode`).")] = None,
    out: Annotated[Path | None, typer.Option(help="Output folder (default: out/<scenario name>).")] = None,
    example: Annotated[str | None, typer.Option(help="Run a shipped scenario by name (see `mis examples`).")] = None,
    plots: Annotated[bool, typer.Option(
        "--plots", help="Also write OUT/plots/*.png, *.svg and OUT/report.html (needs matplotlib)."
    )] = False,
    oem: Annotated[bool, typer.Option("--oem", help="Also write OUT/run.oem (CCSDS OEM, UTC).")] = False,
    seed: Annotated[int | None, typer.Option(min=0, help="simulate, montecarlo: the seed (default: the "
                                                         "montecarlo block's, else 0).")] = None,
    samples: Annotated[int | None, typer.Option(help="montecarlo, consistency: the number of samples "
                                                     "(consistency: default 400).")] = None,
    workers: Annotated[int | None, typer.Option(help="montecarlo, scan: local worker processes.")] = None,
    scheduler: Annotated[str | None, typer.Option(help="montecarlo, scan: a Dask scheduler address.")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="montecarlo, scan: run only the samples "
                                                          "(points) missing from OUT/samples.duckdb.")] = False,
    allow_read: AllowRead = None,
    force_workers: Annotated[bool, typer.Option(
        "--force-workers", help="montecarlo: start more workers than this machine has cores.")] = False,
    set_: SetOption = None,
    scan: Annotated[str | None, typer.Option("--scan", metavar="NAME", help="Run the scan NAME of the file "
                                             "(--mode scan: its first); writes OUT/scan.csv too.")] = None,
) -> None:
    """Run a scenario; write OUT/run.mcap and OUT/summary.json."""
    from mis.interpreter.frontend.session import check_file

    os.environ.setdefault("MIS_COMPILE_NOTICE", "1")  # a first run says it compiles (compile_notice.py)
    if plots:
        from mis.interpreter.output.plots import INSTALL_HINT, available

        if not available():
            _err(f"error: {INSTALL_HINT}")
            raise typer.Exit(EXIT_USAGE)
    file = _scenario_file(file, example)
    checked = check_file(file, allow_read or (), set_ or ())
    _print_diagnostics(checked.diagnostics, checked.source, checked)
    if not checked.ok:
        raise typer.Exit(EXIT_INPUT)
    scenario = checked.loaded.scenario
    run_mode = mode.value if mode is not None else scenario.mission.mode
    if run_mode == "scan" or scan is not None:
        chosen = _chosen_scan(checked, scan, allow_read or (), set_ or ())
        run_mode = scenario.mission.mode  # each point runs as `mis run FILE --set ...` does

    from mis.interpreter.run.runner import skip_warnings, unsupported

    refused = _unsupported(unsupported, scenario, run_mode)
    if refused:
        _print_diagnostics(refused, checked.source, checked)
        raise typer.Exit(EXIT_INPUT)
    _print_diagnostics(skip_warnings(scenario, run_mode), checked.source, checked)  # up front: what the run passes over
    out_dir = out or Path("out") / file.name.removesuffix(".json").removesuffix(".mis")

    from mis.interpreter.run.execute import run as execute
    from mis.interpreter.run.progress import ProgressRecorder

    mc_block = scenario.montecarlo
    seed = seed if seed is not None else (mc_block.seed if mc_block else 0)
    if scan is not None or (mode is not None and mode.value == "scan"):
        result = _scan_run(chosen, checked, out_dir, run_mode, seed, workers, scheduler, resume, force_workers,
                           set_ or (), allow_read or ())
        run_mode = "scan"
    elif run_mode == "consistency":
        result = _montecarlo(scenario, out_dir, samples if samples is not None else CONSISTENCY_SAMPLES, seed,
                             workers if workers is not None else (mc_block.workers if mc_block else None),
                             scheduler, resume, consistency=True)
    elif run_mode == "montecarlo":
        result = _montecarlo(scenario, out_dir, samples if samples is not None else (mc_block.samples if mc_block else 100),
                             seed, workers if workers is not None else (mc_block.workers if mc_block else None),
                             scheduler, resume, force_workers)
    else:
        with ProgressRecorder(scenario) as progress:
            result = execute(scenario, run_mode, out_dir, [progress], seed=seed)
    _products(out_dir, plots, oem, scenario, run_mode)  # of a failed run too: they show where it failed
    _report(result, scenario.mission.title, run_mode, file, out_dir)


def _chosen_scan(checked, name: str | None, allow, sets):
    """The scan NAME of the checked file (the first with --mode scan), its values checked (exit 1
    with the diagnostics if one is bad)."""
    from mis.interpreter.frontend.session import file_scans, scan_values

    found = file_scans(checked)
    path = checked.source.path
    if not found:
        _err(f"{path}: error: the file has no scan (scan NAME {{ vary PATH from A to B step S; output ... }})")
        raise typer.Exit(EXIT_INPUT)
    chosen = found[0] if name is None else next((s for s in found if s.name == name), None)
    if chosen is None:
        _err(f"{path}: error: no scan '{name}' in the file; its scans: {', '.join(s.name for s in found)}")
        raise typer.Exit(EXIT_INPUT)
    if checked.loaded.scenario.mission.mode not in ("nominal", "covariance", "simulate"):
        _err(f"{path}: error: a scan runs each point in the mission's mode, which is nominal, covariance or "
             f"simulate, not {checked.loaded.scenario.mission.mode}")
        raise typer.Exit(EXIT_INPUT)
    bad = scan_values(checked, allow, sets, only=chosen.name)
    if bad:
        _err(render_all(bad, checked.source))
        raise typer.Exit(EXIT_INPUT)
    return chosen


def _scan_run(chosen, checked, out_dir: Path, mode: str, seed: int, workers: int | None, scheduler: str | None,
              resume: bool, force_workers: bool, sets, allow):
    """Scan mode: the points through the Monte Carlo executor (interpreter/montecarlo/scan.py)."""
    from mis.interpreter.montecarlo.executor import MonteCarloError, default_workers
    from mis.interpreter.montecarlo.scan import job, run_scan

    cores = default_workers()
    if workers is not None and workers > cores and scheduler is None and not force_workers:
        _err(f"note: {workers} workers capped at the {cores} core(s) this process may use "
             f"(--force-workers starts {workers})")
        workers = cores
    j = job(chosen, checked.source.text, checked.source.path, mode, seed, list(sets), [str(a) for a in allow])
    try:
        result = run_scan(chosen, j, checked.loaded.scenario, out_dir, workers=workers, scheduler=scheduler,
                          resume=resume)
    except MonteCarloError as e:
        _err(f"error: {e}")
        raise typer.Exit(EXIT_INPUT) from None
    b = result.scan or {}
    _err(f"scan {chosen.name}: {b.get('points')} points, {b.get('failed')} failed, "
         f"{b.get('elapsed_s', 0):.1f} s; wrote {out_dir / 'scan.csv'}")
    return result


def _scenario_file(file: Path | None, example: str | None) -> Path:
    """The file to run: FILE, or a shipped scenario by name (--example; the default example)."""
    if file is not None and example is not None:
        _err("error: give a FILE or --example, not both")
        raise typer.Exit(EXIT_USAGE)
    if file is None:
        name = example or DEFAULT_EXAMPLE
        found = examples()
        if name not in found:
            _err(f"error: no shipped scenario named '{name}'; `mis examples` lists them")
            raise typer.Exit(EXIT_USAGE)
        file = found[name]
        if example is None:
            _err(f"no FILE given: running the shipped example '{name}' ({file})")
    return file


def _report(result, title: str, run_mode: str, file: Path, out_dir: Path) -> None:
    """What a finished run says on the terminal, and its exit status."""
    for w in result.warnings:
        if w.get("code") != "skipped":  # those were said up front, positioned
            _err(f"{file}: warning: {w['message']}")
    if result.status == "diverged":
        _err(f"{title}: {run_mode} run diverged, {len(result.events)} events; "
             f"wrote {out_dir / 'run.mcap'} and {out_dir / 'summary.json'} (status \"diverged\")")
        raise typer.Exit(EXIT_DIVERGED)
    if result.status == "ok":
        if result.consistency is not None:
            from mis.interpreter.montecarlo.consistency import table

            typer.echo(table(result.consistency))
        _err(f"{title}: {run_mode} run ok, {len(result.events)} events; "
             f"wrote {out_dir / 'run.mcap'} and {out_dir / 'summary.json'}")
        if result.consistency is not None and result.consistency["verdict"] == "disagree":
            raise typer.Exit(EXIT_DISAGREE)
        return
    f = result.failure or {}
    _err(f"{file}: run failed at {f.get('event')} ({f.get('utc')}): {f.get('message')}")
    _err(f"wrote {out_dir / 'summary.json'} (status \"failed\") and {out_dir / 'run.mcap'}")
    raise typer.Exit(EXIT_FAILED)


def _unsupported(unsupported, scenario, mode: str) -> list[Diagnostic]:
    """What the mode cannot run; consistency mode runs covariance and Monte Carlo, so refuses what either
    refuses (once)."""
    if mode != "consistency":
        return unsupported(scenario, mode)
    import dataclasses

    out, seen = [], set()
    for d in [*unsupported(scenario, "covariance"), *unsupported(scenario, "montecarlo")]:
        message = d.message.replace("covariance mode needs", "consistency mode needs").replace(
            "montecarlo mode needs", "consistency mode needs")
        if (message, str(d.span)) not in seen:
            seen.add((message, str(d.span)))
            out.append(dataclasses.replace(d, message=message))
    return out


def _montecarlo(scenario, out_dir: Path, samples: int, seed: int, workers: int | None, scheduler: str | None,
                resume: bool, force_workers: bool = False, consistency: bool = False):
    from mis.interpreter.frontend.guards import MAX_SAMPLES
    from mis.interpreter.montecarlo.consistency import run_consistency
    from mis.interpreter.montecarlo.executor import MonteCarloError, default_workers
    from mis.interpreter.run.execute import run_montecarlo

    if samples <= 0:
        _err(f"error: --samples must be a positive number, not {samples}")
        raise typer.Exit(EXIT_USAGE)
    if samples > MAX_SAMPLES:
        _err(f"error: --samples {samples:,}: at most {MAX_SAMPLES:,} are allowed")
        raise typer.Exit(EXIT_USAGE)
    cores = default_workers()
    if workers is not None and workers > cores and scheduler is None and not force_workers:
        # more processes than cores only contend for them (and for memory): the run is no faster
        _err(f"note: {workers} workers capped at the {cores} core(s) this process may use "
             f"(--force-workers starts {workers})")
        workers = cores
    try:
        runner = run_consistency if consistency else run_montecarlo
        return runner(scenario, out_dir, samples=samples, seed=seed, workers=workers, scheduler=scheduler,
                      resume=resume)
    except MonteCarloError as e:
        _err(f"error: {e}")
        raise typer.Exit(EXIT_INPUT) from None


def _products(out_dir: Path, plots: bool, oem: bool, scenario, mode: str = "nominal") -> None:
    """The optional outputs of a run (--plots, --oem or the output block's `oem`) and those of its
    mode (MODE_PRODUCTS: simulate mode's tracking data as a TDM, od mode's estimate as an OPM and
    its reconstructed trajectory as an OEM), from its files."""
    MODE_PRODUCTS.get(mode, _no_products)(out_dir, scenario)
    if plots:
        from mis.interpreter.output.report import build

        report, written = build(out_dir)
        _err(f"wrote {len(written)} plot file(s) in {out_dir / 'plots'} and {report}")
    settings = scenario.output.oem
    if oem or settings is not None:
        from mis.interpreter.output import oem as oem_output
        from mis.interpreter.output.run_data import RunDataError, load

        options = {"ephemeris": scenario.mission.ephemeris}
        if settings is not None:
            options.update(center=settings.center, interpolation_degree=settings.interpolation_degree)
        try:
            path = oem_output.write(load(out_dir), out_dir / "run.oem", **options)
        except RunDataError as e:
            _err(f"error: no OEM: {e}")
        else:
            _err(f"wrote {path}")


def _tracking_tdm(out_dir: Path, scenario) -> None:
    """OUT/tracking.tdm: the simulated measurements, where the run's /residual records carry them
    (`observed`)."""
    from mis.interpreter.output import tdm
    from mis.interpreter.output.run_data import RunDataError, load

    try:
        run = load(out_dir)
    except RunDataError:
        return
    records = [rec for recs in run.residuals.values() for rec in recs if "observed" in rec]
    if records:
        path = tdm.write(records, out_dir / "tracking.tdm", str(run.primary), scenario=scenario.mission.title)
        _err(f"wrote {path}")


def _od_products(out_dir: Path, scenario) -> None:
    """OUT/estimate.opm (the estimate and its covariance) and OUT/estimate.oem (the trajectory flown
    from it): from the `od` block of summary.json and run.mcap."""
    from mis.interpreter.output import oem as oem_output
    from mis.interpreter.output import opm
    from mis.interpreter.output.run_data import RunDataError, load

    try:
        run = load(out_dir)
    except RunDataError:
        return
    block = run.summary.get("od")
    if not block:
        return
    _err(f"wrote {opm.write(block, out_dir / 'estimate.opm', str(run.primary), scenario=scenario.mission.title)}")
    try:
        path = oem_output.write(run, out_dir / "estimate.oem", ephemeris=scenario.mission.ephemeris)
    except RunDataError as e:
        _err(f"error: no OEM of the estimate: {e}")
    else:
        _err(f"wrote {path}")


def _no_products(out_dir: Path, scenario) -> None:
    return None


MODE_PRODUCTS = {"simulate": _tracking_tdm, "od": _od_products}


def _scenario_files(paths: list[Path]) -> tuple[list[Path], list[str]]:
    found, missing = [], []
    for p in paths:
        if p.is_dir():
            found.extend(sorted(q for q in p.rglob("*.mis") if q.is_file()))
        elif p.exists():
            found.append(p)
        else:
            missing.append(str(p))
    return found, missing


@_command()
def check(
    paths: Annotated[list[Path], typer.Argument(help="Scenario files and folders (searched for *.mis).")],
    format: Annotated[CheckFormat, typer.Option(
        "--format", help="human; json for tools; github for GitHub Actions annotations (docs/ci.md)."
    )] = CheckFormat.human,
    allow_read: AllowRead = None,
    set_: SetOption = None,
) -> None:
    """Validate scenarios against the language and the model; exit 1 if any has an error."""
    raise typer.Exit(_check(paths, format, allow_read or [], set_ or []))


def _check(paths: list[Path], format: CheckFormat, allow_read: list[Path], set_: list[str]) -> int:
    """`mis check`, without typer (`_fast` calls it directly): prints the report, returns the exit status."""
    from mis.interpreter.frontend.session import check_file, scan_values

    found, missing = _scenario_files(paths)
    results: list[tuple[str, list[Diagnostic]]] = [(m, [Diagnostic(f"no such file or folder: {m}", code="io")])
                                                   for m in missing]
    sources: dict[str, Source] = {}
    checks = {}
    for path in found:
        checked = check_file(path, allow_read, set_)
        if checked.ok:  # every value of every scan, as its own override (scans.check_values)
            checked.diagnostics.extend(scan_values(checked, allow_read, set_))
        results.append((str(path), checked.diagnostics))
        sources[str(path)] = checked.source
        checks[str(path)] = checked
    if not found and not missing:
        _err("error: no .mis files found")
        return EXIT_INPUT
    errors = sum(1 for _, ds in results for d in ds if d.severity == "error")
    machine = _split_overrides(results, checks)
    if format is CheckFormat.json:
        print(to_json_lines(machine))
    elif format is CheckFormat.github:
        annotations = to_github_lines(machine)
        if annotations:
            print(annotations)
        print(f"checked {len(found)} file(s): {errors} error(s)")
    else:
        for path, diags in results:
            if diags and path in checks and checks[path].overrides is not None:
                print("\n".join(render(d, where) for d, where in checks[path].place(diags)))
            elif diags:
                print(render_all(diags, sources.get(path, Source("", path))))
        print(f"checked {len(found)} file(s): {errors} error(s)")
    return EXIT_INPUT if errors else EXIT_OK


def _fast(argv: list[str]) -> int | None:
    """`mis --version` and a plain `mis check PATH... [--format F] [--allow-read DIR] [--set X]` without
    typer (start-up: issue 17); the exit status, or None for anything else (help, a usage error,
    another command), which typer parses."""
    if argv == ["--version"]:
        print(f"mis {__version__}")
        return EXIT_OK
    if not argv or argv[0] != "check":
        return None
    paths, values = [], {"--format": [], "--allow-read": [], "--set": []}
    rest = iter(argv[1:])
    for arg in rest:
        key, eq, value = arg.partition("=")
        if key in values:
            value = value if eq else next(rest, None)
            if value is None or (value.startswith("-") and not eq):
                return None
            values[key].append(value)
        elif arg.startswith("-"):
            return None
        else:
            paths.append(Path(arg))
    formats = values["--format"]
    if not paths or len(formats) > 1 or (formats and formats[0] not in CheckFormat.__members__):
        return None
    return _check(paths, CheckFormat(formats[0]) if formats else CheckFormat.human,
                  [Path(v) for v in values["--allow-read"]], values["--set"])


def _split_overrides(results: list[tuple[str, list[Diagnostic]]], checks: dict) -> list[tuple[str, list[Diagnostic]]]:
    """For --format json/github: the diagnostics positioned in the `--set` overrides under the
    file name `--set` (their line is the override's number), the others under their file."""
    out: list[tuple[str, list[Diagnostic]]] = []
    for path, diags in results:
        checked = checks.get(path)
        if checked is None or not checked.in_overrides:
            out.append((path, diags))
            continue
        out.append((path, [d for d in diags if not any(d is o for o in checked.in_overrides)]))
        out.append(("--set", list(checked.in_overrides)))
    return out


@_command()
def schema() -> None:
    """Print the JSON Schema of the scenario model (the JSON form of a scenario)."""
    from mis.interpreter.frontend.model.json_schema import scenario_schema

    typer.echo(json.dumps(scenario_schema(), indent=2))


@_command()
def export(
    file: Annotated[Path, typer.Argument(help="The scenario (.mis) for json; a run's output folder (or its "
                                              "run.mcap) for oem.")],
    format: Annotated[str, typer.Option("--format", help="json (the scenario model) or oem (a run's "
                                                         "trajectory as a CCSDS OEM).")] = "json",
    time_system: Annotated[str, typer.Option("--time-system", help="oem: UTC or TDB.")] = "UTC",
    allow_read: AllowRead = None,
    set_: SetOption = None,
) -> None:
    """Write a scenario's model as JSON (valid against `mis schema`), or a run's trajectory as an OEM."""
    from mis.interpreter.frontend.session import check_file

    if format == "oem":
        _export_oem(file, time_system.upper())
        return
    if format != "json":
        _err(f"error: unknown format '{format}'; use json or oem")
        raise typer.Exit(EXIT_USAGE)
    checked = check_file(file, allow_read or (), set_ or ())
    _print_diagnostics(checked.diagnostics, checked.source, checked)
    if not checked.ok:
        raise typer.Exit(EXIT_INPUT)
    typer.echo(checked.loaded.scenario.model_dump_json(indent=2, by_alias=True))


def _export_oem(path: Path, time_system: str) -> None:
    from mis.interpreter.output import oem
    from mis.interpreter.output.run_data import RunDataError, load

    if time_system not in oem.TIME_SYSTEMS:
        _err(f"error: unknown time system '{time_system}'; use {' or '.join(oem.TIME_SYSTEMS)}")
        raise typer.Exit(EXIT_USAGE)
    if path.suffix in (".mis", ".json") and path.name != "summary.json":
        _err(f"error: --format oem reads a run's output folder, not a scenario: run it first "
             f"(mis run {path} --oem writes OUT/run.oem)")
        raise typer.Exit(EXIT_USAGE)
    try:
        typer.echo(oem.oem_text(load(path), time_system=time_system), nl=False)
    except RunDataError as e:
        _err(f"error: {e}")
        raise typer.Exit(EXIT_INPUT) from None


@_command("inspect")
def inspect_mcap(
    file: Annotated[Path, typer.Argument(help="An MCAP file (a run's run.mcap).")],
    format: Annotated[Format, typer.Option("--format", help="human, or json for tools.")] = Format.human,
) -> None:
    """Print an MCAP file's channels, message counts and time span."""
    from dataclasses import asdict

    from mis.interpreter.output.files import incomplete
    from mis.interpreter.output.inspect import describe, inspect

    unfinished = incomplete(file.parent)  # the folder's summary.json says the run never ended
    try:
        info = inspect(file)
    except ValueError as e:
        _err(f"error: {e}" + (f"\n  = note: {unfinished}" if unfinished else ""))
        raise typer.Exit(EXIT_INPUT) from None
    if unfinished:
        _err(f"warning: incomplete: {unfinished}")
    if format is Format.json:
        typer.echo(json.dumps({**asdict(info), "incomplete": unfinished is not None}, indent=2))
    else:
        typer.echo(describe(info) + ("\n  status:    incomplete (the run did not finish)" if unfinished else ""))


class PlotFormat(str, Enum):
    png = "png"
    svg = "svg"


@_command()
def plot(
    folder: Annotated[Path, typer.Argument(help="A run's output folder (summary.json, run.mcap).")],
    format: Annotated[PlotFormat | None, typer.Option("--format", help="png or svg (default: both).")] = None,
) -> None:
    """Plot a run: write FOLDER/plots/*.png and *.svg, and FOLDER/report.html (needs matplotlib)."""
    from mis.interpreter.output.plots import FORMATS, INSTALL_HINT, available
    from mis.interpreter.output.report import build
    from mis.interpreter.output.run_data import RunDataError

    if not available():
        _err(f"error: {INSTALL_HINT}")
        raise typer.Exit(EXIT_USAGE)
    try:
        report, written = build(folder, (format.value,) if format else FORMATS)
    except RunDataError as e:
        _err(f"error: {e}")
        raise typer.Exit(EXIT_INPUT) from None
    for path in written:
        typer.echo(str(path))
    typer.echo(str(report))


@_command()
def fmt(
    paths: Annotated[list[Path], typer.Argument(help="Files and folders (searched for *.mis); - for stdin.")],
    check: Annotated[bool, typer.Option("--check", help="Change nothing; exit 1 if one would.")] = False,
) -> None:
    """Format scenarios in place; exit 1 if one does not parse, or with --check if one would change."""
    from mis.grammar.format import formatted
    from mis.interpreter.frontend.session import read_source

    if [str(p) for p in paths] == ["-"]:
        text = sys.stdin.read()
        new, diags = formatted(text)
        _print_diagnostics(diags, Source(text, "<stdin>"))
        if check:
            raise typer.Exit(EXIT_INPUT if diags or new != text else EXIT_OK)
        sys.stdout.write(new)
        raise typer.Exit(EXIT_INPUT if diags else EXIT_OK)
    found, missing = _scenario_files(paths)
    for m in missing:
        _err(f"{m}: error: no such file or folder")
    if not found and not missing:
        _err("error: no .mis files found")
        raise typer.Exit(EXIT_INPUT)
    failed, changed = len(missing), []
    for path in found:
        source, diags = read_source(path)
        if source is None:
            _print_diagnostics(diags, Source("", str(path)))
            failed += 1
            continue
        new, diags = formatted(source.text)
        if diags:
            _print_diagnostics(diags, source)
            failed += 1
        elif new != source.text:
            changed.append(path)
            if check:
                typer.echo(f"would reformat {path}")
            else:
                path.write_text(new, encoding="utf-8", newline="")
                typer.echo(f"reformatted {path}")
    verb = "would be reformatted" if check else "reformatted"
    typer.echo(f"{len(found)} file(s): {len(changed)} {verb}, {failed} could not be formatted", err=True)
    raise typer.Exit(EXIT_INPUT if failed or (check and changed) else EXIT_OK)


@_command("lsp")
def lsp_server(
    tcp: Annotated[int | None, typer.Option("--tcp", help="Serve on this TCP port, not stdio.")] = None,
) -> None:
    """Run the language server (on stdio, for editors)."""
    from mis.lsp.server import serve

    serve(tcp=tcp)


def main() -> None:
    """Entry point: `mis`. Usage errors exit 2; an internal error never shows a traceback."""
    try:
        status = _fast(sys.argv[1:])
        if status is not None:
            sys.exit(status)
        _app()(standalone_mode=True)
    except SystemExit:
        raise
    except KeyboardInterrupt:
        _err("interrupted")
        sys.exit(130)
    except Exception as e:  # a bug in mis, not bad input
        if os.environ.get("MIS_DEBUG"):
            raise
        _err(f"internal error: {type(e).__name__}: {e}\n(this is a bug in mis; MIS_DEBUG=1 shows the traceback)")
        sys.exit(EXIT_INTERNAL)


if __name__ == "__main__":
    main()
