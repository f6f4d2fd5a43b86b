"""The MCAP recorder: JSON-encoded channels with JSON Schemas, log_time = simulation epoch.

log_time is the POSIX time (ns) of the record's UTC epoch, so viewers such as Foxglove show
the mission's calendar dates; the exact epoch is in each message's `et` (TDB s past J2000).
Epochs before 1970 cannot be represented as MCAP log times (an unsigned count from 1970).

Besides the contract's channels, the file carries the Foxglove channels of the run (/tf, /poses,
/scene: see foxglove.py), written by a FoxgloveRecorder through this recorder's writer, and a
metadata record `mis` (scenario, mode, status, centre, scene unit).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import Writer

from mis.interpreter.output import files, schemas
from mis.interpreter.output.foxglove import DEFAULT_BODIES, FoxgloveRecorder
from mis.stdlib.timescales import et_to_iso, et_to_unix_ns


class McapRecorder:
    def __init__(self, path: Path, center: str, *, foxglove: bool = True, env: Any = None,
                 bodies: Iterable[str] = DEFAULT_BODIES):
        """`env` and `bodies` serve the Foxglove channels: the environment of the run (its body
        radii and ephemeris; by default DE421 and the standard constants) and the bodies to show."""
        self._atomic = files.AtomicFile(path)  # renamed to `path` in finish(): never a half-written run.mcap
        self._file = self._atomic.file
        self._writer = Writer(self._file)
        self._writer.start(profile="", library="mis")
        self._center = center
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self._log_times: dict[float, int] = {}  # et -> ns: the channels of a record share its epoch
        self._viewer = FoxgloveRecorder(self.write, center, env, bodies, self.log_time) if foxglove else None

    def _channel(self, topic: str, schema: dict[str, Any]) -> int:
        if topic not in self._channels:
            title = schema["title"]
            if title not in self._schemas:
                self._schemas[title] = self._writer.register_schema(
                    title, "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", self._schemas[title])
        return self._channels[topic]

    def log_time(self, et: float) -> int:
        """The MCAP log time of an epoch: the POSIX time (ns) of its UTC epoch."""
        t = self._log_times.get(et)
        if t is None:
            t = self._log_times[et] = et_to_unix_ns(et)
        return t

    def write(self, topic: str, schema: dict[str, Any], et: float, message: dict[str, Any]) -> None:
        """One JSON message on `topic` (registered with `schema` on first use) at epoch `et`."""
        t = self.log_time(et)
        if t < 0:
            raise ValueError("MCAP log times cannot represent epochs before 1970-01-01")
        self._sequence += 1
        self._writer.add_message(self._channel(topic, schema), log_time=t, publish_time=t,
                                 data=json.dumps(message).encode(), sequence=self._sequence)

    def state(self, vehicle: str, et: float, x: np.ndarray) -> None:
        self.write(f"/state/{vehicle}", schemas.STATE, et, {
            "et": et, "utc": et_to_iso(et), "frame": "ICRF", "center": self._center,
            "r_km": [float(c) for c in x[:3]], "v_km_s": [float(c) for c in x[3:6]],
        })
        if self._viewer is not None:
            self._viewer.state(vehicle, et, x)

    def event(self, record: dict[str, Any]) -> None:
        self.write("/event", schemas.EVENT, record["et"], record)
        if self._viewer is not None:
            self._viewer.event(record)

    def covariance(self, vehicle: str, record: dict[str, Any]) -> None:
        self.write(f"/covariance/{vehicle}", schemas.COVARIANCE, record["et"], record)
        if self._viewer is not None:
            self._viewer.covariance(vehicle, record)

    def measurement(self, site: str, record: dict[str, Any]) -> None:
        self.write(f"/measurement/{site}", schemas.MEASUREMENT, record["et"], record)

    def residual(self, site: str, record: dict[str, Any]) -> None:
        """/residual/<site> (simulate mode)."""
        self.write(f"/residual/{site}", schemas.RESIDUAL, record["et"], record)

    def verification(self, event: str, record: dict[str, Any]) -> None:
        """/verification/<event>: a burn verification's history, one message per sample."""
        self.write(f"/verification/{event}", schemas.VERIFICATION, record["et"], record)

    def finish(self, result: Any) -> None:
        try:
            if self._viewer is not None:
                self._viewer.finish(result)
        finally:  # the contract's channels are complete whatever happens to the viewer's
            self._writer.add_metadata("mis", {
                "scenario": str(getattr(result, "scenario", "")), "mode": str(getattr(result, "mode", "")),
                "status": str(getattr(result, "status", "")), "center": self._center, "frame": "ICRF",
                "scene_unit": "km",
            })
            self._writer.finish()
            self._atomic.commit()
