"""The ephemeris refit of a shifted environment restricted to the run's window (Environment.window,
interpreter/run/execute.py reach). Truths: inside the window the windowed refit is the full refit (the
positions to 1e-12 of themselves, 1e-9 of the displacement; the refit records to 1e-9 of their
change), every record
outside it is the unshifted ephemeris's, bit for bit; a covariance run with the Moon's six elements
and a simulated sample drawing them give the same results as with the full refit."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scenario_runs import Capture, checked_scenario

from mis.interpreter.run import execute
from mis.interpreter.run.execute import run
from mis.stdlib import ephemeris_elements as ee
from mis.stdlib.bodies import BODIES
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.frames import ARCSEC

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

T_2026 = 8.25e8  # ET s, 2026-02-23
WINDOW = (T_2026, T_2026 + 30 * 86400.0)
DELTAS = {
    "Moon": np.array([1.0, 1e-7, 2 * ARCSEC, 1 * ARCSEC, 1 * ARCSEC, 1 * ARCSEC]),
    "Mars": np.array([5.0, 1e-8, 0.01 * ARCSEC, 0.01 * ARCSEC, 0.01 * ARCSEC, 0.01 * ARCSEC]),
}


def names(body: str) -> dict[str, float]:
    return {f"ephem.{body}.{el}": float(d) for el, d in zip(ee.ELEMENTS, DELTAS[body], strict=True)}


def timed(env: Environment, deltas: dict[str, float]) -> tuple[Environment, float]:
    start = time.perf_counter()
    out = env.shifted(deltas)
    return out, time.perf_counter() - start


@pytest.mark.parametrize("body", DELTAS)
def test_a_windowed_refit_is_the_full_refit_inside_the_window_and_the_ephemeris_outside(body):
    base = Ephemeris()
    full, t_full_first = timed(Environment(base), names(body))
    windowed, t_window_first = timed(Environment(base, window=WINDOW), names(body))
    _, t_full = timed(Environment(base), {**names(body), f"ephem.{body}.a": 2.0})  # nodes cached on `base`
    _, t_window = timed(Environment(base, window=WINDOW), {**names(body), f"ephem.{body}.a": 2.0})
    print(f"\n{body}: a shifted environment, full span {t_full_first:.3f} s first / {t_full:.3f} s "
          f"cached; 30 d window {t_window_first:.4f} s / {t_window:.4f} s")
    center = BODIES[body].parent
    rng = np.random.default_rng(5)
    worst_position, worst_displacement = 0.0, 0.0
    for et in rng.uniform(*WINDOW, 40):
        x0 = base.state(body, center, et)
        want, got = full.ephemeris.state(body, center, et), windowed.ephemeris.state(body, center, et)
        assert np.linalg.norm(want[:3] - x0[:3]) > 0.1  # the body has moved
        worst_position = max(worst_position, np.linalg.norm(got[:3] - want[:3]) / np.linalg.norm(want[:3]))
        worst_displacement = max(worst_displacement,
                                 np.linalg.norm(got[:3] - want[:3]) / np.linalg.norm(want[:3] - x0[:3]))
    # measured: 1e-16 of the position, 1e-11 of the displacement (Kepler's Newton iterations stop
    # when the records refit together have converged: fewer records, another last bit)
    print(f"{body}: windowed - full, at most {worst_position:.1e} of the position, "
          f"{worst_displacement:.1e} of the displacement")
    assert worst_position <= 1e-12 and worst_displacement <= 1e-9
    for key, seg in base.segments.items():
        inside = ee.records_in(seg, WINDOW)
        moved = windowed.ephemeris.segments[key].coefficients
        refit = full.ephemeris.segments[key].coefficients
        outside = np.ones(seg.coefficients.shape[0], dtype=bool)
        outside[inside] = False
        np.testing.assert_array_equal(moved[outside], seg.coefficients[outside])
        change = np.max(np.abs(refit[inside] - seg.coefficients[inside]))
        assert np.max(np.abs(moved[inside] - refit[inside])) <= 1e-9 * change
        if change > 0:
            assert 0 < inside.stop - inside.start < seg.coefficients.shape[0] // 100
    assert ee.records_in(base.segments[(3, 301)], None) == slice(0, 14080)


COAST = '''mission "window" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
  max_duration 20 d
}}
body Moon {{ ephemeris_sigma {partition} {{ a 1 km; e 1e-6; i 1 arcsec; raan 1 arcsec; argp 1 arcsec;
  mean_anomaly 1 arcsec }} }}
station madrid {{ lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 10 deg }}
initial injection at T0 {{
  state cartesian ICRF Earth {{
    r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s
  }}
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}}
measure dsn from T0 + 3 h to T0 + 8 h every 20 min {{
  range madrid {{ sigma 10 m }}
  range_rate madrid {{ sigma 1 mm/s }}
}}
predict p at T0 + 9 h {{ to soi_entry(Moon) }}
terminate stop at T0 + 10 h
'''


def test_runs_with_the_window_give_the_full_refits_results(monkeypatch):
    """Covariance mode with the Moon's six elements considered (12 shifted environments for Θ) and a
    simulated sample drawing them: the same records, B-plane and final error as with the full refit."""
    cov = sim = checked_scenario(COAST.format(partition="consider"))
    s_reach = execute.reach(cov, *_graph(cov))
    assert s_reach[1] - s_reach[0] < 45 * 86400.0  # 10 h + 2 x 20 d + 2 d

    def both():
        rec = Capture()
        start = time.perf_counter()
        c = run(cov, "covariance", None, [rec])
        t_cov = time.perf_counter() - start
        start = time.perf_counter()
        m = run(sim, "simulate", None, [], seed=2)
        t_sim = time.perf_counter() - start
        assert c.status == "ok" and m.status == "ok", (c.failure, m.failure)
        return c, rec.records, m, t_cov, t_sim

    c_w, r_w, m_w, tc_w, ts_w = both()
    monkeypatch.setattr(execute, "reach", lambda s, graph, start: None)  # the full refit
    c_f, r_f, m_f, tc_f, ts_f = both()
    print(f"\ncovariance run (12 shifted environments): full {tc_f:.2f} s, window {tc_w:.2f} s; "
          f"simulated sample: full {ts_f:.2f} s, window {ts_w:.2f} s")
    assert len(r_w) == len(r_f) > 10
    for a, b in zip(r_w, r_f, strict=True):
        p, q = np.array(a["P"]), np.array(b["P"])
        assert np.max(np.abs(p - q)) <= 1e-9 * np.max(np.abs(q))
    bw, bf = (next(e for e in c.events if e["name"] == "p")["bplane"] for c in (c_w, c_f))
    assert bw["sigma_bdt_km"] == pytest.approx(bf["sigma_bdt_km"], rel=1e-9)
    assert m_w.simulation["parameters"] == m_f.simulation["parameters"]
    for part in ("r_km", "v_km_s"):
        assert m_w.simulation["final"]["actual_deviation"][part] == pytest.approx(
            m_f.simulation["final"]["actual_deviation"][part], rel=1e-9, abs=1e-12)


def _graph(s):
    from mis.interpreter.frontend.graph import build

    t0 = s.mission.epoch.et
    return build(s, t0), t0
