"""The shipped targeting scenarios (scenarios/targeting/) re-flown by independent means
(validation): the converged TLI of tli_polar.mis by scipy's solve_ivp with its own point-mass
forces of the Earth, Moon and Sun read by jplephem from the DE421 kernel (none of mis's
propagator, ephemeris wrapper or quantities), and the B-plane of mars_bplane.mis by
stdlib/bplane.py on the re-flown arrival state."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import skyfield_data
from jplephem.spk import SPK
from scipy.integrate import solve_ivp

from mis.stdlib import bplane, frames
from tests.interpreter.scenario_runs import Capture, checked_scenario
from mis.interpreter.run.execute import run

pytestmark = pytest.mark.slow  # each solves a targeting problem, then integrates days of flight in Python

ROOT = Path(__file__).resolve().parents[2]
KERNEL = Path(os.path.dirname(skyfield_data.__file__)) / "data" / "de421.bsp"
# GM (km^3/s^2) of DE421 (Folkner et al. 2008, IPN PR 42-178, table 8), typed here independently
GM = {"Sun": 132712440040.944, "Earth": 398600.436233, "Moon": 4902.800076, "Mars": 42828.375214,
      "Venus": 324858.592, "Jupiter": 126712764.8}
MOON_RADIUS = 1737.4


class Ephemeris:
    """Positions from the DE421 kernel through jplephem (km, ICRF), relative to the Earth or the
    solar-system barycentre."""

    def __init__(self):
        self.spk = SPK.open(str(KERNEL))

    def close(self):
        self.spk.close()

    def _ssb(self, body: str, et: float) -> np.ndarray:
        jd = 2451545.0 + et / 86400.0
        chain = {"Sun": [(0, 10)], "Earth": [(0, 3), (3, 399)], "Moon": [(0, 3), (3, 301)], "Mars": [(0, 4), (4, 499)],
                 "Venus": [(0, 2), (2, 299)], "Jupiter": [(0, 5)]}[body]
        return sum(self.spk[a, b].compute(jd) for a, b in chain)

    def rel(self, body: str, center: str, et: float) -> np.ndarray:
        return self._ssb(body, et) - self._ssb(center, et)


def _fly(eph: Ephemeris, center: str, bodies: list[str], et0: float, x0: np.ndarray, et1: float, events=None):
    def rhs(t, x):
        r = x[:3]
        a = -GM[center] * r / np.linalg.norm(r) ** 3
        for b in bodies:
            rb = eph.rel(b, center, t)
            d = rb - r
            a = a + GM[b] * (d / np.linalg.norm(d) ** 3 - rb / np.linalg.norm(rb) ** 3)
        return np.concatenate((x[3:], a))

    return solve_ivp(rhs, (et0, et1), x0, method="DOP853", rtol=1e-11, atol=1e-9, events=events, dense_output=True)


def _state_after(capture: Capture, vehicle: str, et: float) -> np.ndarray:
    """The last state recorded at `et` (the state after the event there)."""
    return [x for t, x in capture.states[vehicle] if abs(t - et) < 1e-6][-1]


def test_tli_polar_reflown_independently_reaches_a_100_km_lunar_periapsis():
    rec = Capture()
    result = run(checked_scenario((ROOT / "scenarios/targeting/tli_polar.mis").read_text()), "nominal", None, [rec])
    assert result.status == "ok", result.failure
    tli = next(e for e in result.events if e["name"] == "tli")
    loi = next(e for e in result.events if e["name"] == "loi")
    blocks = [e["targeting"] for e in result.events if e["kind"] == "targeting"]
    assert all(b["converged"] for b in blocks)
    eph = Ephemeris()
    try:
        _check_perilune(eph, result, tli, loi, _state_after(rec, "spacecraft", tli["et"]))
    finally:
        eph.close()


def _check_perilune(eph, result, tli, loi, x0):
    def perilune(t, x):
        d = x - np.concatenate([eph.rel("Moon", "Earth", t), np.zeros(3)])
        m = eph.rel("Moon", "Earth", t)
        dm = (eph.rel("Moon", "Earth", t + 1.0) - eph.rel("Moon", "Earth", t - 1.0)) / 2.0
        return float(d[:3] @ (x[3:] - dm)) if np.linalg.norm(x[:3] - m) < 60000 else 1.0

    perilune.direction = 1.0
    perilune.terminal = True
    sol = _fly(eph, "Earth", ["Moon", "Sun"], tli["et"], x0, tli["et"] + 8 * 86400.0, [perilune])
    t_p = sol.t_events[0][0]
    r_p = np.linalg.norm(sol.y_events[0][0][:3] - eph.rel("Moon", "Earth", t_p))
    assert r_p - MOON_RADIUS == pytest.approx(100.0, abs=0.1)  # the goal's tol; mis and the re-flight: 100.046 km
    assert t_p == pytest.approx(loi["et"], abs=5.0)
    # the lunar orbit after the insertion: circular at 100 km (sma goal), a day later still near it
    final = result.final["elements"]
    assert final["rp_km"] - MOON_RADIUS > 90 and final["ra_km"] - MOON_RADIUS < 110
    assert final["i_deg"] == pytest.approx(90.0, abs=0.1)


def test_mars_bplane_reflown_independently_meets_its_b_plane():
    rec = Capture()
    result = run(checked_scenario((ROOT / "scenarios/targeting/mars_bplane.mis").read_text()), "nominal", None, [rec])
    assert result.status == "ok", result.failure
    block = next(e for e in result.events if e["name"] == "aim")["targeting"]
    assert block["converged"]
    tcm = next(e for e in result.events if e["name"] == "tcm1")
    x0 = _state_after(rec, "probe", tcm["et"])  # Sun-centred (the mission's output centre)
    eph = Ephemeris()
    try:
        def closest(t, x):
            m = eph.rel("Mars", "Sun", t)
            dm = (eph.rel("Mars", "Sun", t + 1.0) - eph.rel("Mars", "Sun", t - 1.0)) / 2.0
            return float((x[:3] - m) @ (x[3:] - dm)) if np.linalg.norm(x[:3] - m) < 1e6 else -1.0

        closest.direction, closest.terminal = 1.0, True
        sol = _fly(eph, "Sun", ["Venus", "Earth", "Mars", "Jupiter"], tcm["et"], x0, tcm["et"] + 300 * 86400.0,
                   [closest])
        t_p, x_p = sol.t_events[0][0], sol.y_events[0][0]
        m = eph.rel("Mars", "Sun", t_p)
        dm = (eph.rel("Mars", "Sun", t_p + 1.0) - eph.rel("Mars", "Sun", t_p - 1.0)) / 2.0
    finally:
        eph.close()
    b = bplane.bplane(np.concatenate((x_p[:3] - m, x_p[3:] - dm)), GM["Mars"], frames.pole("Mars", t_p))
    assert b.b_dot_t == pytest.approx(8000.0, abs=3.0)  # mis: 8000.34; re-flown: 7999.03
    assert b.b_dot_r == pytest.approx(3000.0, abs=3.0)  # mis: 2999.89; re-flown: 2999.48
