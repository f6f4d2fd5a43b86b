"""An independent re-flight of an Earth-centred translunar arc, to check what a run's targeter or
propagator claims with something that shares none of their code: scipy's solve_ivp (DOP853, rtol
and atol 1e-12, its own step control and dense output) on the point masses of the Earth, Moon and
Sun (the force model of `propagator nbody { bodies [Earth, Moon, Sun] }`, module doc of
stdlib/propagators/nbody.py), the body positions read straight from the DE421 kernel by jplephem
(not from mis's ephemeris or its compiled Chebyshev records), and the closest approach to the
Moon located by solve_ivp's own event search on r_rel . v_rel = 0."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files

import numpy as np
from jplephem.spk import SPK
from scipy.integrate import solve_ivp

from mis.stdlib import frames
from mis.stdlib.bodies import BODIES, soi_radius

DAY = 86400.0
MU_E, MU_M, MU_S = BODIES["Earth"].gm, BODIES["Moon"].gm, BODIES["Sun"].gm


@lru_cache(maxsize=1)
def _kernel() -> SPK:
    return SPK.open(str(files("skyfield_data").joinpath("data/de421.bsp")))


def moon_and_sun(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geocentric Moon position and velocity (km, km/s) and Sun position at ET t, from jplephem."""
    k, d = _kernel(), t / DAY
    earth, earth_v = k[3, 399].compute_and_differentiate(2451545.0, d)
    moon, moon_v = k[3, 301].compute_and_differentiate(2451545.0, d)
    sun = k[0, 10].compute(2451545.0, d) - k[0, 3].compute(2451545.0, d) - earth
    return moon - earth, (moon_v - earth_v) / DAY, sun


def _rhs(t: float, y: np.ndarray) -> np.ndarray:
    r = y[:3]
    moon, _, sun = moon_and_sun(t)
    a = -MU_E * r / np.linalg.norm(r) ** 3
    for mu, rb in ((MU_M, moon), (MU_S, sun)):
        a = a + mu * ((rb - r) / np.linalg.norm(rb - r) ** 3 - rb / np.linalg.norm(rb) ** 3)
    return np.concatenate((y[3:], a))


@dataclass(frozen=True)
class LunarArrival:
    """The closest approach of the re-flown arc: its epoch, the Moon-relative state there, the
    perilune radius, C3 (v^2 - 2 mu/r), the entry epoch of the Moon's sphere of influence (nan if
    the arc starts inside) and the angular momentum (for an inclination to a pole of choice)."""

    t_ca: float
    x_moon: np.ndarray
    r_ca: float
    c3: float
    t_soi: float
    h_hat: np.ndarray

    def inclination(self, et: float | None = None) -> float:
        """To the lunar equator of date at et (default t_ca): the IAU pole of the Moon."""
        return math.acos(float(self.h_hat @ frames.pole("Moon", self.t_ca if et is None else et)))


def closest_approach(t0: float, x0, max_days: float = 6.0) -> LunarArrival:
    """Fly the geocentric ICRF state x0 from t0 to its first closest approach to the Moon."""

    def rdot(t, y):
        moon, moon_v, _ = moon_and_sun(t)
        return float((y[:3] - moon) @ (y[3:] - moon_v))

    def soi(t, y):
        return float(np.linalg.norm(y[:3] - moon_and_sun(t)[0])) - soi_radius("Moon")

    rdot.terminal, rdot.direction, soi.direction = True, 1.0, -1.0
    sol = solve_ivp(_rhs, (t0, t0 + max_days * DAY), np.asarray(x0, dtype=float), method="DOP853",
                    rtol=1e-12, atol=1e-12, events=[rdot, soi])
    if not sol.t_events[0].size:
        raise AssertionError("the re-flown arc does not reach a closest approach to the Moon")
    t_ca, y = float(sol.t_events[0][0]), sol.y_events[0][0]
    moon, moon_v, _ = moon_and_sun(t_ca)
    rel = np.concatenate((y[:3] - moon, y[3:] - moon_v))
    r, v = float(np.linalg.norm(rel[:3])), float(np.linalg.norm(rel[3:]))
    h = np.cross(rel[:3], rel[3:])
    t_soi = float(sol.t_events[1][0]) if sol.t_events[1].size else math.nan
    return LunarArrival(t_ca, rel, r, v * v - 2.0 * MU_M / r, t_soi, h / np.linalg.norm(h))


def state_after(states: list[tuple[float, np.ndarray]], et: float) -> np.ndarray:
    """The last recorded state at epoch et (the state after an impulse there)."""
    found = [x for t, x in states if t == et]
    if not found:
        raise AssertionError(f"no state recorded at {et}")
    return np.asarray(found[-1], dtype=float)
