"""`earth_orientation` in the mission block: the default IAU 2006/2000A with the NAIF EOP, or the
STEAP-era `iau1976`, for the ground stations' measurements. Truth: the range from the MCAP
state record to the station placed by mis.stdlib.frames in the same model, at each measurement."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from mis.stdlib import frames

MIS = Path(sys.executable).parent / "mis"
SCENARIO = '''mission "ranged coast" {{
  epoch 1973-06-10T12:15:00 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
  mode covariance{model}
}}
station goldstone {{ lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }}
initial injection at T0 {{
  state cartesian ICRF Earth {{ r [-1000, -6500, -2000] km; v [8.0, -2.5, -4.0] km/s }}
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}}
measure dsn from T0 + 1 h to T0 + 4 h every 30 min {{ range goldstone {{ sigma 10 m }} }}
terminate at T0 + 4 h
'''
GOLDSTONE = (math.radians(35.4267), math.radians(-116.89), 1.0)


def ranges(tmp_path: Path, model: str | None) -> list[tuple[float, float, float]]:
    """(et, mis's range, the range recomputed from the state record) per measurement, km."""
    folder = tmp_path / (model or "default")
    folder.mkdir()
    (folder / "s.mis").write_text(SCENARIO.format(model=f"\n  earth_orientation {model}" if model else ""))
    r = subprocess.run([str(MIS), "run", str(folder / "s.mis"), "--out", str(folder)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with open(folder / "run.mcap", "rb") as f:
        messages = [(c.topic, json.loads(m.data)) for _, c, m in make_reader(f).iter_messages()]
    states = {round(b["et"], 3): b for t, b in messages if t.startswith("/state/")}
    out = []
    for topic, b in messages:
        if topic == "/measurement/goldstone":
            rot = frames.earth_fixed_and_rate(b["et"], 0.0, model or "iau2006")[0]
            st = rot.T @ frames.geodetic_to_ecef(*GOLDSTONE)  # the station, ITRF -> ICRF
            x = states[round(b["et"], 3)]
            out.append((b["et"], b["value"], float(np.linalg.norm(np.array(x["r_km"]) - st[:3]))))
    assert len(out) >= 3
    return out


def test_each_model_places_the_station_where_frames_does(tmp_path):
    new, old = ranges(tmp_path, None), ranges(tmp_path, "iau1976")
    for (_, value, truth) in new + old:
        assert value == pytest.approx(truth, abs=1e-6)  # km
    # UT1 - UTC was 0.22 s on 1973-06-10: the STEAP-era station is ~85 m away along its parallel
    shifts = [abs(a[1] - b[1]) for a, b in zip(new, old, strict=True)]
    assert max(shifts) > 0.01
