"""Running a scenario text in-process for the interpreter's tests: checked first (no error
diagnostics allowed), then run in the given mode (by default the run must end "ok"), with a
recorder keeping what the run streams."""

from __future__ import annotations

import numpy as np

from mis.interpreter.run.execute import run
from mis.interpreter.frontend.session import check_text

# A translunar coast tracked for 8 h from three stations, with small injection errors (0.1 km,
# 0.1 m/s: the linearised filter of simulate mode stays in the linear regime); {world} and {bias}
# (a bias on Madrid's range rate) are filled in by the tests.
TRACKED_COAST = '''mission "tracked coast" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
}}
station goldstone {{ lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }}
station madrid {{ lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 10 deg }}
station canberra {{ lat -35.4014 deg; lon 148.9817 deg; alt 0.7 km; min_elevation 10 deg }}
{world}
initial injection at T0 {{
  state cartesian ICRF Earth {{
    r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s
  }}
  covariance diag(0.1 km, 0.1 km, 0.1 km, 0.1 m/s, 0.1 m/s, 0.1 m/s)
}}
measure dsn from T0 + 30 min to T0 + 8 h every 10 min {{
  range goldstone {{ sigma 10 m }}
  range_rate madrid {{ sigma 10 mm/s{bias} }}
  range_rate canberra {{ sigma 10 mm/s }}
}}
terminate at T0 + 8 h
'''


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
    """A recorder (interpreter/run/runner.py Recorder) keeping what a run streams."""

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


def covariance_run(scenario):
    """A covariance-mode run of a scenario model that must end "ok": (result, covariance records)."""
    rec = Capture()
    result = run(scenario, "covariance", None, [rec])
    assert result.status == "ok", result.failure
    return result, rec.records


def final_covariance(scenario) -> dict:
    """The last covariance record of a covariance-mode run."""
    return covariance_run(scenario)[1][-1]
