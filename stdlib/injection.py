"""Injection conditions (JPL form) -> Cartesian state, as STEAP CONVRT (steap-subroutines §3.8).

The injection conditions are radius r (km), declination dec (rad), right ascension ra (rad),
speed v (km/s), flight-path angle gamma (rad, above the local horizontal) and azimuth (rad, from
north, clockwise toward east). They are inertial: to inject at an Earth-fixed longitude the
caller adds the Greenwich hour angle to get ra (and rotates the velocity if it is Earth-relative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Injection:
    """Injection conditions: r (km), dec, ra, gamma, azimuth (rad), v (km/s); see the module docstring."""

    r: float
    dec: float
    ra: float
    v: float
    gamma: float
    azimuth: float


def local_frame(dec: float, ra: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors (up, east, north) at declination dec and right ascension ra."""
    cd, sd, ca, sa = math.cos(dec), math.sin(dec), math.cos(ra), math.sin(ra)
    up = np.array([cd * ca, cd * sa, sd])
    east = np.array([-sa, ca, 0.0])
    north = np.array([-sd * ca, -sd * sa, cd])
    return up, east, north


def injection_to_cartesian(inj: Injection) -> np.ndarray:
    """State [x, y, z, vx, vy, vz] from injection conditions (STEAP CONVRT).

    v = v [sin(gamma) up + cos(gamma) (sin(az) east + cos(az) north)], which is CONVRT's
    x_dot = v (sin g cos d cos a - cos g sin az sin a - cos g cos az sin d cos a), etc.
    """
    up, east, north = local_frame(inj.dec, inj.ra)
    cg, sg = math.cos(inj.gamma), math.sin(inj.gamma)
    vel = inj.v * (sg * up + cg * (math.sin(inj.azimuth) * east + math.cos(inj.azimuth) * north))
    return np.concatenate([inj.r * up, vel])


