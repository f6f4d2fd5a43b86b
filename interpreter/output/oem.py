"""CCSDS Orbit Ephemeris Message (OEM, CCSDS 502.0-B-3), KVN form, from a run's outputs.

Written through ccsds-ndm-py (module `ccsds_ndm`, MPL-2.0, a Rust implementation of the NDM
standards): mis builds the message's objects (header, segments with metadata, state vectors and
covariances) and the library writes and validates the KVN, so the layout, keywords and number
formats are the library's, not a hand-written writer's.

What is written:
- the header: CCSDS_OEM_VERS = 3.0, COMMENT (scenario, mode, status), CREATION_DATE, ORIGINATOR;
- one segment per continuous arc of the vehicle's state records: a maneuver's two records at
  one epoch (before and after the ΔV) end one segment and start the next, as the standard asks
  of discontinuities; a record repeated at one epoch with the same state is written once;
- in each segment the META block: OBJECT_NAME, OBJECT_ID (the vehicle name, or the one given),
  CENTER_NAME (the mission's `center`, or `output { oem { center Moon } }`: the states are then
  moved to that body with the run's ephemeris, and the covariances, unchanged by a known
  translation, stay as they are), REF_FRAME = ICRF, TIME_SYSTEM (UTC, or TDB), START_TIME and
  STOP_TIME (the segment's first and last epochs), INTERPOLATION = HERMITE and
  INTERPOLATION_DEGREE (7 by default: 4 records with their velocities; `oem {
  interpolation_degree N }`, odd, changes it);
- data lines `epoch x y z x_dot y_dot z_dot` in km and km/s;
- in covariance mode, a COVARIANCE_START ... COVARIANCE_STOP section per segment with each
  knowledge covariance of the segment (/covariance/<vehicle>; of several records at one epoch,
  the last, after that epoch's measurement updates): EPOCH, COV_REF_FRAME = ICRF and
  the lower triangle of the 6x6 matrix, row by row (km**2, km**2/s, km**2/s**2).

Epochs are the records' own, to the microsecond, in the chosen time system. Offsets from T0
count TDB seconds, so an event at `T0 + 1 d` after a UTC epoch falls up to 30 µs away from
the round UTC time (TDB - TT's yearly term): the epochs say so rather than round it away.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import ccsds_ndm
import numpy as np

from mis import __version__
from mis.interpreter.output import files
from mis.interpreter.output.run_data import Run, RunDataError
from mis.stdlib.timescales import date_of_mjd, et_to_iso

TIME_SYSTEMS = ("UTC", "TDB")
INTERPOLATION = "HERMITE"
INTERPOLATION_DEGREE = 7  # Hermite on 4 records with their velocities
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


def center_name(body: str) -> str:
    return CENTER_NAMES.get(body, body.upper())


def _moved(track_center: str, center: str | None, ephemeris: str, ets: np.ndarray) -> np.ndarray:
    """(n, 6) state of the run's centre relative to `center` at each epoch (zeros: no change)."""
    out = np.zeros((len(ets), 6))
    if center is None or center == track_center:
        return out
    from mis.stdlib.ephemeris import Ephemeris

    eph = Ephemeris(ephemeris)
    for k, et in enumerate(ets):
        out[k] = eph.state(track_center, center, float(et))
    return out


def oem_message(run: Run, vehicle: str | None = None, time_system: str = "UTC", object_id: str | None = None,
                creation_date: str | None = None, center: str | None = None, ephemeris: str = "de421",
                interpolation_degree: int = INTERPOLATION_DEGREE) -> ccsds_ndm.Oem:
    """The OEM of one vehicle of the run (by default the main one: the summary's final vehicle),
    centred on the run's centre or on `center` (with the states moved by `ephemeris`)."""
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
    # KVN is ASCII: a scenario title's other characters become '?'
    comment = (f"mis {__version__}: scenario \"{s.get('scenario', '')}\", mode {s.get('mode', '')}, "
               f"status {s.get('status', '')}").encode("ascii", "replace").decode("ascii")
    header = ccsds_ndm.OdmHeader(creation_date=created, originator="MIS", comment=[comment])
    # one covariance per epoch: the last recorded there (after the measurement updates of that epoch)
    by_epoch = {round(rec["et"] / SAME_EPOCH_S): rec for rec in run.covariances.get(vehicle, [])}
    covariances = sorted(by_epoch.values(), key=lambda rec: rec["et"])
    used: set[int] = set()
    shift = _moved(track.center, center, ephemeris, track.et)
    states = np.hstack([track.r, track.v]) + shift
    out_center = center_name(center or track.center)
    segs = []
    for seg in segments(track.et, track.r, track.v):
        t_start, t_stop = float(track.et[seg[0]]), float(track.et[seg[-1]])
        # a segment too short for the interpolation's records gets no interpolation keywords
        degree = min(interpolation_degree, 2 * len(seg) - 1)
        meta = ccsds_ndm.OemMetadata(
            object_name=vehicle, object_id=object_id or vehicle, center_name=out_center, ref_frame="ICRF",
            time_system=time_system, start_time=epoch_text(t_start, time_system),
            stop_time=epoch_text(t_stop, time_system),
            interpolation=INTERPOLATION if len(seg) > 1 else None,
            interpolation_degree=degree if len(seg) > 1 else None)
        vectors = [ccsds_ndm.StateVectorAcc(epoch_text(float(track.et[k]), time_system),
                                            *(float(c) for c in states[k])) for k in seg]
        inside = [i for i, rec in enumerate(covariances)
                  if i not in used and t_start - SAME_EPOCH_S <= rec["et"] <= t_stop + SAME_EPOCH_S
                  and all(math.isfinite(c) for row in rec["P"] for c in row)]
        matrices = [ccsds_ndm.OemCovarianceMatrix(
            epoch_text(covariances[i]["et"], time_system), np.asarray(covariances[i]["P"], dtype=float)[:6, :6],
            "ICRF", ["knowledge covariance of the state, ICRF axes"] if j == 0 else []) for j, i in enumerate(inside)]
        used.update(inside)
        segs.append(ccsds_ndm.OemSegment(meta, ccsds_ndm.OemData(vectors, matrices or None)))
    return ccsds_ndm.Oem(header, segs)


def oem_text(run: Run, **kw: Any) -> str:
    """The OEM (see oem_message) as KVN text, validated by the library."""
    return oem_message(run, **kw).to_str("kvn")


def write(run: Run, path: Path, **kw: Any) -> Path:
    files.write_text(path, oem_text(run, **kw), encoding="ascii")
    return path
