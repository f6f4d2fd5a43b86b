"""CCSDS Tracking Data Message (TDM, CCSDS 503.0-B-2), KVN form, of the tracking data a
simulate run generated: the actual world's measurements with their noise and biases.

Written through ccsds-ndm-py (module `ccsds_ndm`, MPL-2.0), which lays out and validates the
KVN. One segment per station and vehicle: PARTICIPANT_1 the station, PARTICIPANT_2 the
vehicle, MODE = SEQUENTIAL, PATH = 1,2,1 (two-way), RANGE_UNITS = km, TIME_SYSTEM (UTC or
TDB), START_TIME and STOP_TIME; data lines `RANGE = epoch km` and `DOPPLER_INSTANTANEOUS =
epoch km/s` (the range rate, positive receding) in time order. mis's ground measurements are
range and range rate; it has no ground angle measurements, and its onboard optical ones have
no TDM keyword, so they are not written.

Each record is a dict with `et`, `kind`, `site`, `observed` (the simulated measurement, km or
km/s) and optionally `vehicle` (absent: the main one).
"""

from __future__ import annotations

from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import ccsds_ndm

from mis import __version__
from mis.interpreter.output.oem import TIME_SYSTEMS, epoch_text

KEYWORDS = {"range": "RANGE", "range_rate": "DOPPLER_INSTANTANEOUS"}


def tdm_message(records: Iterable[dict[str, Any]], vehicle: str, time_system: str = "UTC",
                creation_date: str | None = None, scenario: str = "") -> ccsds_ndm.Tdm:
    """The TDM of the records (see the module docstring); `vehicle` names the main vehicle."""
    if time_system not in TIME_SYSTEMS:
        raise ValueError(f"TDM time system '{time_system}': use one of {', '.join(TIME_SYSTEMS)}")
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for rec in records:
        if rec.get("kind") in KEYWORDS and "observed" in rec:
            groups.setdefault((rec["site"], rec.get("vehicle") or vehicle), []).append(rec)
    comment = f"mis {__version__}: simulated tracking data of scenario \"{scenario}\""
    header = ccsds_ndm.TdmHeader(originator="MIS",
                                 creation_date=creation_date or datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S"),
                                 comment=[comment.encode("ascii", "replace").decode("ascii")])
    segments = []
    for (site, craft), recs in groups.items():
        recs = sorted(recs, key=lambda r: r["et"])
        kinds = [k for k in KEYWORDS if any(r["kind"] == k for r in recs)]
        meta = ccsds_ndm.TdmMetadata(
            participant_1=site, participant_2=craft, time_system=time_system, mode="SEQUENTIAL", path="1,2,1",
            start_time=epoch_text(recs[0]["et"], time_system), stop_time=epoch_text(recs[-1]["et"], time_system),
            data_types=",".join(KEYWORDS[k] for k in kinds),
            **({"range_units": "km"} if "range" in kinds else {}))
        data = ccsds_ndm.TdmData(observations=[
            ccsds_ndm.TdmObservation(epoch=epoch_text(r["et"], time_system), keyword=KEYWORDS[r["kind"]],
                                     value=float(r["observed"])) for r in recs])
        segments.append(ccsds_ndm.TdmSegment(metadata=meta, data=data))
    return ccsds_ndm.Tdm(header=header, body=ccsds_ndm.TdmBody(segments=segments))


def write(records: Iterable[dict[str, Any]], path: Path, vehicle: str, **kw: Any) -> Path:
    path.write_text(tdm_message(records, vehicle, **kw).to_str("kvn"), encoding="ascii")
    return path
