"""CCSDS Orbit Ephemeris Message (OEM, CCSDS 502.0-B-3), KVN form, from a run's outputs.

What is written:
- the header: CCSDS_OEM_VERS = 3.0, COMMENT lines (scenario, mode), CREATION_DATE, ORIGINATOR;
- one segment per continuous arc of the vehicle's state records: a maneuver's two records at
  one epoch (before and after the ΔV) end one segment and start the next, as the standard asks
  of discontinuities; a record repeated at one epoch with the same state is written once;
- in each segment the META block: OBJECT_NAME, OBJECT_ID (the vehicle name, or the one given),
  CENTER_NAME (the run's centre, e.g. EARTH), REF_FRAME = ICRF, TIME_SYSTEM (UTC, or TDB, in
  which the run's epochs are exact), START_TIME and STOP_TIME (the segment's first and last
  epochs); no INTERPOLATION keywords (the records are up to output.state_step apart, which is
  too coarse for a low orbit: use a smaller step to interpolate);
- data lines `epoch x y z x_dot y_dot z_dot` in km and km/s;
- in covariance mode, a COVARIANCE_START ... COVARIANCE_STOP section per segment with each
  knowledge covariance of the segment (/covariance/<vehicle>; of several records at one epoch,
  the last, after that epoch's measurement updates): EPOCH, COV_REF_FRAME = ICRF and
  the lower triangle of the 6x6 matrix, row by row (km**2, km**2/s, km**2/s**2).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from mis import __version__
from mis.interpreter.output import files
from mis.interpreter.output.run_data import Run, RunDataError
from mis.stdlib.timescales import date_of_mjd, et_to_iso

TIME_SYSTEMS = ("UTC", "TDB")
SAME_EPOCH_S = 1e-6
# DE421 gives the outer planets as their system barycentres (mis.stdlib.bodies)
CENTER_NAMES = {"Jupiter": "JUPITER BARYCENTER", "Saturn": "SATURN BARYCENTER", "Uranus": "URANUS BARYCENTER",
                "Neptune": "NEPTUNE BARYCENTER", "Pluto": "PLUTO BARYCENTER"}


def tdb_epoch(et: float) -> str:
    """The TDB calendar epoch of an ET (J2000 = 2000-01-01T12:00:00 TDB), microseconds."""
    micro = round(et * 1e6) + 43200 * 10**6  # from 2000-01-01T00:00:00 TDB
    days, rest = divmod(micro, 86400 * 10**6)
    year, month, day = date_of_mjd(51544 + days)
    seconds, us = divmod(rest, 10**6)
    hms = f"{seconds // 3600:02d}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"
    return f"{year:04d}-{month:02d}-{day:02d}T{hms}.{us:06d}"


def epoch_text(et: float, time_system: str) -> str:
    return tdb_epoch(et) if time_system == "TDB" else et_to_iso(et, 6).removesuffix("Z")


def segments(et: np.ndarray, r: np.ndarray, v: np.ndarray) -> list[list[int]]:
    """Indices of the records of each continuous segment (see the module docstring)."""
    out: list[list[int]] = [[0]] if len(et) else []
    for k in range(1, len(et)):
        last = out[-1][-1]
        if et[k] - et[last] > SAME_EPOCH_S:
            out[-1].append(k)
        elif np.allclose(r[k], r[last], rtol=0, atol=1e-9) and np.allclose(v[k], v[last], rtol=0, atol=1e-12):
            continue  # the same record twice
        else:
            out.append([k])
    return out


def _covariance_block(record: dict[str, Any], time_system: str) -> list[str]:
    p = np.asarray(record["P"], dtype=float)[:6, :6]
    lines = [f"EPOCH = {epoch_text(record['et'], time_system)}", "COV_REF_FRAME = ICRF"]
    lines += [" ".join(f"{p[i, j]:.10e}" for j in range(i + 1)) for i in range(6)]
    return lines


def oem_text(run: Run, vehicle: str | None = None, time_system: str = "UTC", object_id: str | None = None,
             creation_date: str | None = None) -> str:
    """The OEM of one vehicle of the run (by default the main one: the summary's final vehicle)."""
    if time_system not in TIME_SYSTEMS:
        raise ValueError(f"OEM time system '{time_system}': use one of {', '.join(TIME_SYSTEMS)}")
    if not run.tracks:
        raise RunDataError(f"{run.folder} has no state records (no run.mcap, or an empty one): no OEM")
    vehicle = vehicle or str(run.primary)
    if vehicle not in run.tracks:
        raise RunDataError(f"no vehicle '{vehicle}' in {run.folder}; it has {', '.join(run.tracks)}")
    track = run.tracks[vehicle]
    created = creation_date or datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S")
    s = run.summary
    lines = ["CCSDS_OEM_VERS = 3.0",
             f"COMMENT mis {__version__}: scenario \"{s.get('scenario', '')}\", mode {s.get('mode', '')}, "
             f"status {s.get('status', '')}",
             f"CREATION_DATE = {created}", "ORIGINATOR = MIS"]
    # one covariance per epoch: the last recorded there (after the measurement updates of that epoch)
    by_epoch = {round(rec["et"] / SAME_EPOCH_S): rec for rec in run.covariances.get(vehicle, [])}
    covariances = sorted(by_epoch.values(), key=lambda rec: rec["et"])
    used: set[int] = set()
    for seg in segments(track.et, track.r, track.v):
        t_start, t_stop = float(track.et[seg[0]]), float(track.et[seg[-1]])
        center = CENTER_NAMES.get(track.center, track.center.upper())
        lines += ["", "META_START", f"OBJECT_NAME = {vehicle}", f"OBJECT_ID = {object_id or vehicle}",
                  f"CENTER_NAME = {center}", "REF_FRAME = ICRF", f"TIME_SYSTEM = {time_system}",
                  f"START_TIME = {epoch_text(t_start, time_system)}",
                  f"STOP_TIME = {epoch_text(t_stop, time_system)}", "META_STOP", ""]
        for k in seg:
            x, y, z = track.r[k]
            vx, vy, vz = track.v[k]
            lines.append(f"{epoch_text(float(track.et[k]), time_system)} {x:.6f} {y:.6f} {z:.6f} "
                         f"{vx:.9f} {vy:.9f} {vz:.9f}")
        inside = [i for i, rec in enumerate(covariances)
                  if i not in used and t_start - SAME_EPOCH_S <= rec["et"] <= t_stop + SAME_EPOCH_S
                  and all(math.isfinite(c) for row in rec["P"] for c in row)]
        if inside:
            lines += ["", "COVARIANCE_START", "COMMENT knowledge covariance of the state, ICRF axes"]
            for i in inside:
                lines += _covariance_block(covariances[i], time_system)
            lines.append("COVARIANCE_STOP")
            used.update(inside)
    # KVN is ASCII: a scenario title's other characters become '?'
    return ("\n".join(lines) + "\n").encode("ascii", "replace").decode("ascii")


def write(run: Run, path: Path, **kw: Any) -> Path:
    files.write_text(path, oem_text(run, **kw), encoding="ascii")
    return path
