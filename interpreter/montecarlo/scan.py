"""Scan mode: one run per point of a `scan` declaration, through the Monte Carlo executor (issue 15).

A point is the file with the point's `--set` overrides (interpreter/frontend/scans.py), checked and
run exactly as `mis run FILE --set PATH=VALUE ...` runs it (in the scenario's mode), so a row of the
scan is that run. `point(job, index)` is the executor's sample function: the executor runs the
points on local workers or a Dask cluster, shows the progress, streams each to OUT/samples.duckdb
and resumes (`--resume`); a point whose overrides do not check, or whose run fails, is a row with
status `failed` and its reason. The rows become OUT/scan.csv, the `scan` block of summary.json
(carried by the run of the file without the points' overrides, whose trajectory is in run.mcap),
and one `/scan/NAME` message per point in run.mcap.

The outputs are named quantities of a run's summary (scans.EVENT_QUANTITIES, RUN_QUANTITIES):
`quantities(events, names)` reads them from the run's events as summary.json has them.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from mis.interpreter.frontend.scans import Scan, output_unit
from mis.interpreter.montecarlo.executor import Job, MonteCarloRun, run_samples
from mis.interpreter.output.recorder import QuietRecorder

SCAN_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mis.ScanPoint",
    "description": "One point of a scan: its overrides, the values of its variables, its outputs.",
    "type": "object",
    "properties": {
        "scan": {"type": "string"},
        "index": {"type": "integer"},
        "status": {"type": "string", "enum": ["ok", "failed"]},
        "reason": {"type": ["string", "null"]},
        "overrides": {"type": "array", "items": {"type": "string"}},
        "variables": {"type": "object"},
        "outputs": {"type": "object"},
    },
    "required": ["scan", "index", "status", "overrides", "outputs"],
}


# --- one point, on a worker -----------------------------------------------------------------------


def point(job: Job, index: int) -> dict[str, Any]:
    """Point `index` of the scan: the file checked with its overrides and run; its outputs."""
    from mis.grammar.diagnostics import Source
    from mis.interpreter.frontend.session import with_overrides
    from mis.interpreter.run.execute import run

    o = job.options
    sets = list(o["points"][index])
    checked = with_overrides(Source(o["text"], o["path"]), [*o["base"], *sets], allow=o["allow"])
    row: dict[str, Any] = {"index": index, "overrides": sets}
    if not checked.ok:
        first = next(d for d in checked.diagnostics if d.severity == "error")
        return {**row, "status": "failed", "reason": f"the overrides do not check: {first.message}",
                "outputs": {}}
    result = run(checked.loaded.scenario, o["mode"], None, [], seed=job.seed)
    reason = None
    if result.status == "failed":
        f = result.failure or {}
        reason = f"run failed at {f.get('event')}: {f.get('message')}"
    return {**row, "status": "failed" if result.status == "failed" else "ok", "reason": reason,
            "outputs": quantities(result.events, o["outputs"])}


def quantities(events: list[dict[str, Any]], names: list[str]) -> dict[str, float | None]:
    """The outputs `names` of a run, from its events (summary.json's): None where the run has no value."""
    burns: dict[str, list[dict[str, Any]]] = {}
    for e in events:
        if e.get("parent"):
            burns.setdefault(e["parent"], []).append(e)
    by_name = {e["name"]: e for e in events}
    t0 = next((e["et"] for e in events if e.get("kind") == "initial"), events[0]["et"] if events else 0.0)
    return {name: _finite(_quantity(name, events, by_name, burns, t0)) for name in names}


def _finite(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and math.isfinite(x) else None


def _sum(items: list[dict[str, Any]], key: str) -> float | None:
    values = [e[key] for e in items if isinstance(e.get(key), int | float)]
    return sum(values) if values else None


def _own_or_burns(e: dict[str, Any], burns: list[dict[str, Any]], key: str) -> float | None:
    return e[key] if isinstance(e.get(key), int | float) else _sum(burns, key)


ELEMENT_KEYS = {"a": "a_km", "e": "e", "i": "i_deg", "rp": "rp_km", "ra": "ra_km", "r": "r_km",
                "raan": "raan_deg", "argp": "argp_deg"}
BPLANE_KEYS = {"bt": "bdt_km", "br": "bdr_km", "b": "b_km", "c3": "c3_km2_s2", "rca": "rp_km",
               "inc": "inclination_deg"}


def _quantity(name: str, events: list[dict[str, Any]], by_name: dict[str, dict[str, Any]],
              burns: dict[str, list[dict[str, Any]]], t0: float) -> Any:
    if name.startswith(("total.", "ca.")):
        return _run_quantity(name, events, burns, t0)
    head, _, qty = name.partition(".")
    e = by_name.get(head)
    if e is None:
        return None
    mine = burns.get(head, [])
    if qty in ("dv", "fuel", "burn"):
        return _own_or_burns(e, mine, {"dv": "dv_m_s", "fuel": "fuel_kg", "burn": "burn_s"}[qty])
    if qty == "t":
        return (e["et"] - t0) / 3600.0
    if qty in ELEMENT_KEYS:
        source = mine[-1] if mine and mine[-1].get("elements") else e
        return (source.get("elements") or {}).get(ELEMENT_KEYS[qty])
    if qty in CONSTRAINT_KEYS:
        return _constraint(qty, [c for c in (b.get("constraints") for b in (e, *mine)) if c])
    return (e.get("bplane") or {}).get(BPLANE_KEYS.get(qty, ""))


CONSTRAINT_KEYS = {"sun_angle": ("sun_angle", "value_deg"), "sun_margin": ("sun_angle", "margin_deg"),
                   "visibility_margin": ("visibility", "margin_deg")}


def _constraint(qty: str, checks: list[dict[str, Any]]) -> float | None:
    """A constraint quantity over an event's checked burns: the first burn's Sun angle, or the
    least margin (the burn nearest to, or furthest past, its limit)."""
    group, key = CONSTRAINT_KEYS[qty]
    values = [c[group][key] for c in checks if isinstance((c.get(group) or {}).get(key), int | float)]
    if not values:
        return None
    return values[0] if qty == "sun_angle" else min(values)


def _run_quantity(name: str, events: list[dict[str, Any]], burns: dict[str, list[dict[str, Any]]],
                  t0: float) -> Any:
    if name == "total.fuel":
        return _sum(events, "fuel_kg") or 0.0
    if name == "total.dv":
        return sum(e.get("dv_m_s") or 0.0 for e in events if isinstance(e.get("fuel_kg"), int | float))
    trims = [b for e in events if e.get("kind") == "trim" for b in burns.get(e["name"], [])]
    if name == "total.trim_dv":
        return _sum(trims, "dv_m_s") or 0.0
    if name == "total.trim_fuel":
        return _sum(trims, "fuel_kg") or 0.0
    insertion = next((e for e in events if e.get("kind") == "insertion"), None)
    if insertion is None:
        return None
    if name == "ca.tf":
        return (insertion["et"] - t0) / 3600.0
    first = (burns.get(insertion["name"]) or [{}])[0]
    return (first.get("elements") or {}).get({"ca.r": "r_km", "ca.i": "i_deg"}[name])


# --- the scan -------------------------------------------------------------------------------------


def job(scan: Scan, text: str, path: str, mode: str, seed: int, base: list[str], allow: list[str]) -> Job:
    """The executor's job of a scan: the file's text and every point's overrides (its fingerprint
    makes a `--resume` refuse the store of another file or scan)."""
    points = [scan.overrides(p) for p in scan.points]
    return Job(seed, None, "scan", {"scan": scan.to_json(), "text": text, "path": path, "mode": mode,
                                    "points": points, "base": list(base), "allow": [str(a) for a in allow],
                                    "outputs": list(scan.outputs)})


def run_points(j: Job, out: Path, *, workers: int | None, scheduler: str | None, resume: bool,
               on_start: Any = None) -> MonteCarloRun:
    return run_samples(point, j, len(j.options["points"]), out, workers=workers, scheduler=scheduler,
                       resume=resume, on_start=on_start)


def block(scan: Scan, mc: MonteCarloRun, workers: int | None, scheduler: str | None) -> dict[str, Any]:
    """summary.json's `scan` block: the variables, the outputs, one row per point, the minima."""
    rows = []
    for k, (p, r) in enumerate(zip(scan.points, mc.results, strict=True)):
        rows.append({"index": k, "status": r.get("status"), "reason": r.get("reason"),
                     "overrides": scan.overrides(p),
                     "variables": {v.path: v.numbers[i] if v.numbers[i] is not None else v.values[i]
                                   for v, i in zip(scan.variables, p, strict=True)},
                     "outputs": {n: (r.get("outputs") or {}).get(n) for n in scan.outputs}})
    minima = {}
    for n in scan.outputs:
        found = [(row["outputs"][n], row["index"]) for row in rows if row["outputs"].get(n) is not None]
        if found:
            value, index = min(found)
            minima[n] = {"value": value, "index": index, "overrides": rows[index]["overrides"]}
    return {"name": scan.name, "combine": scan.combine, "points": len(rows),
            "failed": sum(1 for r in rows if r["status"] != "ok"),
            "variables": [{"path": v.path, "values": v.values, "numbers": v.numbers, "unit": v.unit,
                           "anchor": v.anchor} for v in scan.variables],
            "outputs": [{"name": n, "unit": output_unit(n)} for n in scan.outputs],
            "rows": rows, "minimum": minima, "store": str(mc.store), "elapsed_s": mc.elapsed_s,
            "points_per_s": mc.rate, "reused": mc.reused, "workers": workers, "scheduler": scheduler}


def csv_text(b: dict[str, Any]) -> str:
    """OUT/scan.csv: one row per point; a variable's column holds its number where it has one
    (the header gives the unit and the name it counts from), else its value as written."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["index", "status", *(_heading(v) for v in b["variables"]),
                *(f"{o['name']} [{o['unit']}]" if o["unit"] else o["name"] for o in b["outputs"]), "reason"])
    for row in b["rows"]:
        w.writerow([row["index"], row["status"], *(row["variables"][v["path"]] for v in b["variables"]),
                    *("" if row["outputs"][o["name"]] is None else repr(row["outputs"][o["name"]])
                      for o in b["outputs"]), row["reason"] or ""])
    return buf.getvalue()


def _heading(v: dict[str, Any]) -> str:
    if not v["unit"]:
        return v["path"]
    return f"{v['path']} [{v['unit']}" + (f" after {v['anchor']}]" if v.get("anchor") else "]")


def run_scan(scan: Scan, j: Job, scenario: Any, out: Path, *, workers: int | None = None,
             scheduler: str | None = None, resume: bool = False) -> Any:
    """Scan mode: the points (OUT/samples.duckdb), OUT/scan.csv, and the run of the file itself
    (run.mcap, summary.json) carrying the `scan` block and the `/scan/NAME` records."""
    from mis.interpreter.output import files
    from mis.interpreter.output.mcap_recorder import McapRecorder
    from mis.interpreter.output.summary import SummaryRecorder
    from mis.interpreter.run.execute import environment, run

    out.mkdir(parents=True, exist_ok=True)
    mc = run_points(j, out, workers=workers, scheduler=scheduler, resume=resume,
                    on_start=lambda: files.begin(out, scenario.mission.title, "scan"))
    b = block(scan, mc, workers, scheduler)
    files.write_text(out / "scan.csv", csv_text(b))
    mcap = McapRecorder(out / "run.mcap", scenario.mission.center, env=environment(scenario))
    result = run(scenario, j.options["mode"], None, [_ScanBlock(b, mcap, scenario.mission.epoch.et), mcap,
                                                      SummaryRecorder(out / "summary.json")], seed=j.seed)
    result.mode = "scan"
    return result


class _ScanBlock(QuietRecorder):
    """Attaches the scan block to the file's own run and writes one /scan/NAME message per point
    into its run.mcap (at the mission epoch), before the other recorders finish."""

    def __init__(self, b: dict[str, Any], mcap: Any, et: float):
        self.block, self.mcap, self.et = b, mcap, et

    def finish(self, result: Any) -> None:
        result.mode = "scan"
        result.scan = self.block
        for row in self.block["rows"]:
            self.mcap.write(f"/scan/{self.block['name']}", SCAN_SCHEMA, self.et, {"scan": self.block["name"], **row})
        if self.block["failed"]:
            result.warnings.append({"message": f"{self.block['failed']} of {self.block['points']} scan points "
                                               "failed (scan.csv: status, reason)", "et": None, "utc": None,
                                    "code": "scan"})
