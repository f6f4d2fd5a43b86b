"""The geometry a flight director checks at a maneuver: the spin-axis/Sun angle and what each ground
station sees (MAESTRO: raeb-maestro §3.1 constraints, §1.5 verification outputs, §6 displays).

* Spin-axis/Sun angle: the angle between the thrust axis û (RAE-B is spin-stabilised and thrusts
  along its spin axis) and the direction from the vehicle to the Sun, acos(û · ŝ), 0 to 180 deg.
* Station geometry (geometric, instantaneous, no light time, as MAESTRO's predicts): the station's
  ICRF state from its Earth-fixed position through frames.earth_fixed_and_rate (the mission's
  Earth orientation model), ρ = r - r_s, range |ρ|, range rate ρ̇ = ρ·(v - v_s)/|ρ| (the velocity
  away from the station), elevation asin(ρ̂·û_up) above the ellipsoid normal and azimuth
  atan2(ρ·ê, ρ·n̂) from north toward east in the station's local (east, north, up) axes.
* Local time: the station's local mean time, UTC + east longitude / 15 deg per hour.
* Doppler shift at a carrier f: Δf = -k f ρ̇ / c, k = 2 for a coherent two-way link, 1 one-way
  (first order in ρ̇/c: 1e-5 at 3 km/s, below a hertz at S band).

Units: km, km/s, s, rad; frequencies in Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mis.stdlib.frames import earth_fixed_and_rate
from mis.stdlib.measurements import C_LIGHT, GeodeticStation, Station, station_state_and_jacobian

DAY = 86400.0


def sun_angle(axis: np.ndarray, sun_from_vehicle: np.ndarray) -> float:
    """The angle (rad) between the thrust axis and the vehicle-to-Sun direction."""
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    s = np.asarray(sun_from_vehicle, float) / np.linalg.norm(sun_from_vehicle)
    return math.acos(float(np.clip(u @ s, -1.0, 1.0)))


@dataclass(frozen=True)
class StationView:
    """What a station sees of the vehicle at one epoch."""

    range: float  # km
    range_rate: float  # km/s, positive moving away
    elevation: float | None  # rad; None for a station without a horizon (geocentric)
    azimuth: float | None  # rad, from north toward east, 0 to 2 pi


def _local_axes(lat: float, lon: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """East, north and up (the ellipsoid normal) of a geodetic station, Earth-fixed."""
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array([-so, co, 0.0]), np.array([-sl * co, -sl * so, cl]), np.array([cl * co, cl * so, sl])


def station_view(x_sc: np.ndarray, station: Station, et: float, model: str = "iau2006") -> StationView:
    """Range, range rate, elevation and azimuth of the vehicle (ICRF state relative to the Earth's
    centre, x_sc) from `station` at `et`."""
    earth = earth_fixed_and_rate(et, 0.0, model)
    st, _ = station_state_and_jacobian(station, et, 0.0, earth)
    x = np.asarray(x_sc, float)
    rho, rho_dot = x[:3] - st[:3], x[3:6] - st[3:6]
    rng = float(np.linalg.norm(rho))
    rate = float(rho @ rho_dot) / rng
    if not isinstance(station, GeodeticStation):
        return StationView(rng, rate, None, None)
    east, north, up = _local_axes(station.lat, station.lon)
    fixed = earth[0] @ rho  # ICRF -> Earth-fixed
    el = math.asin(float(np.clip(fixed @ up / rng, -1.0, 1.0)))
    az = math.atan2(float(fixed @ east), float(fixed @ north)) % (2.0 * math.pi)
    return StationView(rng, rate, el, az)


def local_mean_time(utc_seconds_of_day: float, lon: float) -> float:
    """The station's local mean time (s of its day): UTC + east longitude x 86400 s / 2 pi."""
    return (utc_seconds_of_day + lon / (2.0 * math.pi) * DAY) % DAY


def doppler_shift(frequency: float, range_rate: float, two_way: bool = True) -> float:
    """Δf = -k f ρ̇ / c (Hz), k = 2 two-way, 1 one-way; receding (ρ̇ > 0) lowers the frequency."""
    return -(2.0 if two_way else 1.0) * frequency * range_rate / C_LIGHT
