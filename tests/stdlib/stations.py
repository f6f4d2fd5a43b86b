"""Ground-station geometry written directly from its definition, the truth the tests of
mis.stdlib.frames and mis.stdlib.measurements check the station models against."""

from __future__ import annotations

import math

import numpy as np

from mis.stdlib.frames import earth_fixed_and_rate, geodetic_to_ecef


def station_state(lat: float, lon: float, alt: float, et: float, dut1: float = 0.0,
                  model: str = "iau2006") -> np.ndarray:
    """ICRF state (6,) of a ground station relative to the Earth's centre, km and km/s.

    Geodetic lat, east lon (rad) and alt (km) on WGS-84; r = R^T p, v = (dR/dt)^T p with R the
    Earth-fixed matrix (the station is fixed in the Earth frame; plate motion is ignored).
    """
    p = geodetic_to_ecef(lat, lon, alt)
    rmat, rdot = earth_fixed_and_rate(et, dut1, model)
    return np.concatenate((rmat.T @ p, rdot.T @ p))


def geodetic_up(lat: float, lon: float, et: float, dut1: float = 0.0) -> np.ndarray:
    """Unit normal (3,) of the WGS-84 ellipsoid at (lat, lon), in ICRF."""
    normal = np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
    return earth_fixed_and_rate(et, dut1)[0].T @ normal
