"""Running a scenario text in-process for the interpreter's tests: checked first (no error
diagnostics allowed), then run in the given mode (by default the run must end "ok"), with a
recorder keeping what the run streams."""

from __future__ import annotations

import numpy as np

from mis.interpreter.execute import run
from mis.interpreter.session import check_text


def run_text(source: str, mode: str = "nominal", seed: int = 0, ok: bool = True, recorders=()):
    result = run(checked_scenario(source), mode, None, list(recorders), seed=seed)
    if ok:
        assert result.status == "ok", result.failure
    return result


def checked_scenario(source: str):
    """The scenario of a text that has no error diagnostics."""
    checked = check_text(source)
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    return checked.loaded.scenario


class Capture:
    """A recorder (interpreter/runner.py Recorder) keeping what a run streams."""

    def __init__(self):
        self.states: dict[str, list] = {}  # vehicle -> [(et, x)]
        self.events: list[dict] = []
        self.records: list[dict] = []  # the covariance records of every vehicle, in order
        self.covariances: dict[str, list[dict]] = {}  # vehicle -> its covariance records
        self.measurements: list[dict] = []
        self.residuals: list[dict] = []
        self.result = None

    def state(self, vehicle, et, x):
        self.states.setdefault(vehicle, []).append((et, np.array(x)))

    def event(self, record):
        self.events.append(record)

    def covariance(self, vehicle, record):
        self.records.append(record)
        self.covariances.setdefault(vehicle, []).append(record)

    def measurement(self, site, record):
        self.measurements.append(record)

    def residual(self, site, record):
        self.residuals.append(record)

    def finish(self, result):
        self.result = result
