"""A finished run read back from its outputs (DIR/summary.json, DIR/run.mcap and, for Monte Carlo,
DIR/samples.duckdb), for the plots, the report and the OEM export, which never see the runner.

The Monte Carlo samples reach the plots as `Run.samples`: `{"samples": N, "events": {NAME:
{"bplane": [[bdt_km, bdr_km], ...], "dv_m_s": [...]}}}`, over the samples with status "ok" (the
B-plane of a sample's actual trajectory, `bplane_actual`, where a simulated prediction reports it)
(either list absent where the event has no B-plane or ΔV), read from the executor's store
(interpreter/montecarlo/executor.py: one JSON result per sample, with its events as in summary.json).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

from mis.interpreter.output import files


class RunDataError(ValueError):
    """The folder does not hold a readable run; the message is user-facing."""


@dataclass
class Track:
    """A vehicle's state records in time order (a maneuver gives two records at its epoch)."""

    et: np.ndarray  # (n,) TDB s past J2000
    log_ns: np.ndarray  # (n,) the records' MCAP log times
    r: np.ndarray  # (n, 3) km, relative to the run's centre, ICRF
    v: np.ndarray  # (n, 3) km/s
    center: str


@dataclass
class Run:
    folder: Path
    summary: dict[str, Any]
    tracks: dict[str, Track] = field(default_factory=dict)
    body_positions: dict[str, dict[int, np.ndarray]] = field(default_factory=dict)  # body -> log ns -> r (km)
    covariances: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    measurements: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    residuals: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    samples: dict[str, Any] | None = None

    @property
    def events(self) -> list[dict[str, Any]]:
        return list(self.summary.get("events", []))

    @property
    def t0(self) -> float:
        """The first epoch of the run (ET): the origin of the report's and plots' elapsed times."""
        candidates = [e["et"] for e in self.events]
        candidates += [float(t.et[0]) for t in self.tracks.values() if len(t.et)]
        return min(candidates) if candidates else 0.0

    @property
    def primary(self) -> str | None:
        """The vehicle the events belong to: the summary's final vehicle, else the first recorded."""
        final = (self.summary.get("final") or {}).get("vehicle")
        return final if final in self.tracks else next(iter(self.tracks), None)

    @property
    def center(self) -> str:
        for t in self.tracks.values():
            return t.center
        return str((self.summary.get("final") or {}).get("center", "Earth"))

    def body_track(self, body: str, vehicle: str) -> np.ndarray | None:
        """The body's positions (km, relative to the centre) at the vehicle's state records, from /tf;
        None if the run does not carry them."""
        positions = self.body_positions.get(body)
        track = self.tracks[vehicle]
        if not positions or any(int(t) not in positions for t in track.log_ns):
            return None
        return np.array([positions[int(t)] for t in track.log_ns])


def _read_mcap(path: Path, run: Run) -> None:
    states: dict[str, list[tuple[int, int, dict[str, Any]]]] = {}
    try:
        with open(path, "rb") as f:
            for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
                topic, body = channel.topic, json.loads(message.data)
                kind, _, name = topic[1:].partition("/")
                if kind == "state":
                    states.setdefault(name, []).append((message.log_time, message.sequence, body))
                elif kind == "covariance":
                    run.covariances.setdefault(name, []).append(body)
                elif kind == "measurement":
                    run.measurements.setdefault(name, []).append(body)
                elif kind == "residual":
                    run.residuals.setdefault(name, []).append(body)
                elif topic == "/tf":
                    for tr in body.get("transforms", []):
                        p = tr["translation"]
                        run.body_positions.setdefault(tr["child_frame_id"], {})[message.log_time] = np.array(
                            [p["x"], p["y"], p["z"]])
    except (McapError, OSError, AssertionError, ValueError, KeyError) as e:
        raise RunDataError(f"{path} is not a readable run.mcap ({e})") from None
    for vehicle, rows in states.items():
        rows.sort(key=lambda row: (row[0], row[1]))
        bodies = [b for _, _, b in rows]
        run.tracks[vehicle] = Track(
            np.array([b["et"] for b in bodies]), np.array([t for t, _, _ in rows]),
            np.array([b["r_km"] for b in bodies]), np.array([b["v_km_s"] for b in bodies]),
            bodies[0]["center"])
    for vehicle in list(run.body_positions):  # a vehicle's own frame is not a body
        if vehicle in run.tracks:
            del run.body_positions[vehicle]
    for records in (*run.covariances.values(), *run.measurements.values(), *run.residuals.values()):
        records.sort(key=lambda rec: rec["et"])


def load(folder: Path) -> Run:
    """Read a run's folder (or its run.mcap or summary.json); RunDataError if it is not one."""
    folder = Path(folder)
    if folder.is_file():
        folder = folder.parent
    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        raise RunDataError(f"{folder} holds no summary.json: not the output folder of `mis run`")
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise RunDataError(f"{summary_path} is not readable JSON ({e})") from None
    unfinished = files.incomplete(folder)
    if unfinished is not None:
        raise RunDataError(unfinished)
    run = Run(folder, summary)
    if (folder / "run.mcap").is_file():
        _read_mcap(folder / "run.mcap", run)
    if (folder / "samples.duckdb").is_file():
        run.samples = _read_samples(folder)
    return run


def _read_samples(folder: Path) -> dict[str, Any]:
    """Per event, the B-plane points and ΔV of the successful samples in DIR/samples.duckdb."""
    from mis.interpreter.montecarlo.executor import MonteCarloError, read_store

    try:
        _, results = read_store(folder)
    except MonteCarloError as e:
        raise RunDataError(str(e)) from None
    events: dict[str, dict[str, list[Any]]] = {}
    ok = [r for r in results if r.get("status") == "ok"]
    for result in ok:
        listed = result.get("events") or []
        items = listed.items() if isinstance(listed, dict) else ((e.get("name"), e) for e in listed)
        for name, e in items:
            entry = events.setdefault(str(name), {})
            b = e.get("bplane_actual") or e.get("bplane") or {}  # the flown B-plane where a sample has it
            if b.get("bdt_km") is not None and b.get("bdr_km") is not None:
                entry.setdefault("bplane", []).append([b["bdt_km"], b["bdr_km"]])
            if e.get("dv_m_s") is not None:
                entry.setdefault("dv_m_s", []).append(e["dv_m_s"])
    return {"samples": len(ok), "events": {k: v for k, v in events.items() if v}}
