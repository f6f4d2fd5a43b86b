"""Measurement models: value and analytic partials w.r.t. the spacecraft state and named parameters.

Every model returns a ``Measurement``: the scalar value, the row ``h`` (1x6) of d(value)/d[r, v] and,
per parameter group, a row of partials with its component names. Sources: STEAP TRAKS and STAPRL
(steap-overview §11, steap-subroutines §12), TARPRL with the corrections of steap-subroutines §12.6,
and the onboard optical measurements of TN D-6461 (fixed-angle-guidance §5).

Units: km, km/s, rad, s (ET). Ground measurements take the spacecraft state relative to the Earth's
centre in ICRF axes; optical ones take spacecraft and body positions with any common origin and axes.

Parameter groups (``Measurement.partials`` keys; components in ``Measurement.names``):

- ``station``: (lat, lon, alt) of a ``GeodeticStation`` (WGS-84); the ``GeocentricStation`` has none.
- ``bias``: an additive measurement bias (STEAP BIAS), partial 1.
- ``target_position``: the observed body's position (x, y, z): d/dX_p = -d/dX (TRAKS C, D).
- ``target_elements``: the body's orbital elements (a, e, i, raan, argp, M) through TARPRL, if given.
- ``target_radius``: the body's radius, for the models that use it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import ClassVar, Protocol

import numpy as np

from mis.stdlib.conics import Elements
from mis.stdlib.frames import (
    WGS84_A,
    WGS84_F,
    earth_fixed_and_rate,
    elevation,
    elevation_above,
    geodetic_to_ecef,
    local_vertical,
)

C_LIGHT = 299792.458  # km/s, speed of light (exact, SI definition)
ELEMENT_NAMES = ("a", "e", "i", "raan", "argp", "M")


class MeasurementGeometryError(ValueError):
    """The geometry leaves a measurement or its partials undefined (zero range, inside the body...)."""


@dataclass(frozen=True)
class Measurement:
    """A modelled measurement: `value`, h = d(value)/d[r, v] (1x6), and d(value)/d(group) (1xk)."""

    value: float
    h: np.ndarray
    partials: Mapping[str, np.ndarray] = field(default_factory=dict)
    names: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    def flat(self) -> dict[str, float]:
        """Partials by scalar parameter: "station.lat", "bias", "target_elements.e", ..."""
        out: dict[str, float] = {}
        for group, row in self.partials.items():
            comps = self.names.get(group, ())
            if len(comps) <= 1 and row.size == 1:
                out[group] = float(row[0, 0])
            else:
                out.update({f"{group}.{c}": float(row[0, j]) for j, c in enumerate(comps)})
        return out


def _measurement(value: float, grad_state: np.ndarray, groups: dict[str, tuple[np.ndarray, tuple[str, ...]]],
                 bias: float) -> Measurement:
    groups = {**groups, "bias": (np.ones(1), ("bias",))}
    partials = {k: np.asarray(g, dtype=float).reshape(1, -1) for k, (g, _) in groups.items() if len(g)}
    names = {k: n for k, (g, n) in groups.items() if len(g)}
    h = np.asarray(grad_state, dtype=float).reshape(1, 6)
    return Measurement(float(value + bias), h, partials, names)


# ---- stations ------------------------------------------------------------------------------------


class Station(Protocol):
    """A station fixed on the rotating Earth: its Earth-fixed position and d(position)/d(parameters)."""

    names: ClassVar[tuple[str, ...]]  # the parameters, in the column order of the station partials

    def fixed_position(self) -> tuple[np.ndarray, np.ndarray]: ...

    def fixed_up(self) -> np.ndarray | None: ...


def _radial(lat: float, lon: float) -> np.ndarray:
    return np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])


@dataclass(frozen=True)
class GeodeticStation:
    """A WGS-84 station: geodetic latitude, east longitude (rad), height (km) (frames.geodetic_to_ecef)."""

    lat: float
    lon: float
    alt: float = 0.0
    names: ClassVar[tuple[str, ...]] = ("lat", "lon", "alt")

    def fixed_position(self) -> tuple[np.ndarray, np.ndarray]:
        """Earth-fixed p (3,) and dp/d(lat, lon, alt) (3x3), analytic."""
        e2 = WGS84_F * (2.0 - WGS84_F)
        sl, cl = math.sin(self.lat), math.cos(self.lat)
        so, co = math.sin(self.lon), math.cos(self.lon)
        w = 1.0 - e2 * sl * sl
        n = WGS84_A / math.sqrt(w)
        dn = n * e2 * sl * cl / w  # dN/dlat
        h = self.alt
        jac = np.array([
            [dn * cl * co - (n + h) * sl * co, -(n + h) * cl * so, cl * co],
            [dn * cl * so - (n + h) * sl * so, (n + h) * cl * co, cl * so],
            [dn * (1.0 - e2) * sl + (n * (1.0 - e2) + h) * cl, 0.0, sl],
        ])
        return geodetic_to_ecef(self.lat, self.lon, self.alt), jac

    def fixed_up(self) -> np.ndarray | None:
        """The ellipsoid normal: the horizon of the elevation mask."""
        return _radial(self.lat, self.lon)


@dataclass(frozen=True)
class GeocentricStation:
    """STEAP's station 1: idealised at the Earth's centre, no horizon and no location parameters."""

    names: ClassVar[tuple[str, ...]] = ()

    def fixed_position(self) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(3), np.zeros((3, 0))

    def fixed_up(self) -> np.ndarray | None:
        return None


def displaced(station: Station, offsets: Mapping[str, float]) -> Station:
    """The station moved by `offsets` in its own parameters (the components of its partials,
    `station.names`: lat, lon, alt of a GeodeticStation), e.g. an actual location drawn about the
    modelled one; every measurement model then evaluates at the moved station."""
    unknown = set(offsets) - set(station.names)
    if unknown:
        raise ValueError(f"{type(station).__name__} has no location parameters {sorted(unknown)}")
    return replace(station, **{k: getattr(station, k) + float(d) for k, d in offsets.items()})  # type: ignore[type-var]


def station_state_and_jacobian(station: Station, et: float, dut1: float = 0.0,
                               earth: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """ICRF state (6,) of the station relative to the Earth's centre and d(state)/d(parameters) (6xk).

    r = R^T p, v = (dR/dt)^T p with R, dR/dt = frames.earth_fixed_and_rate, so the station
    partials of STAPRL become [R^T; (dR/dt)^T] dp/d(parameters).
    """
    p, dp = station.fixed_position()
    rmat, rdot = earth_fixed_and_rate(et, dut1) if earth is None else earth
    return np.concatenate((rmat.T @ p, rdot.T @ p)), np.vstack((rmat.T @ dp, rdot.T @ dp))


@dataclass(frozen=True)
class StationGeometry:
    """A station at an epoch: its ICRF state (6,) relative to the Earth's centre, d(state)/d(parameters)
    (6xk) and its horizon's unit normal in ICRF (3,; None without a horizon). Read-only arrays."""

    state: np.ndarray
    jacobian: np.ndarray
    up: np.ndarray | None


@functools.lru_cache(maxsize=16384)
def station_geometry(station: Station, et: float, dut1: float = 0.0,
                     model: str = "iau2006") -> StationGeometry:
    """The station's geometry at `et` (station_state_and_jacobian and the ICRF horizon normal, with the
    Earth orientation of `model`), memoised: every Monte Carlo sample measures from the same stations
    at the same epochs (a station displaced by a drawn location error is another key)."""
    earth = earth_fixed_and_rate(et, dut1, model=model)
    state, jac = station_state_and_jacobian(station, et, dut1, earth)
    up = station.fixed_up()
    up_icrf = None if up is None else local_vertical(state, earth[0].T @ up)
    for a in (state, jac, up_icrf):
        if a is not None:
            a.setflags(write=False)
    return StationGeometry(state, jac, up_icrf)


@dataclass(frozen=True)
class Visibility:
    visible: bool
    elevation: float | None  # rad; None for the geocentric station (no horizon)
    reason: str


def visibility(x_sc: np.ndarray, station: Station, et: float, min_elevation: float = 0.0,
               dut1: float = 0.0, earth: tuple[np.ndarray, np.ndarray] | None = None,
               geometry: StationGeometry | None = None) -> Visibility:
    """Whether the spacecraft is above the station's elevation mask (geometric, at `et`).
    `earth`: the Earth-fixed rotation and its rate at `et`, if already known (several stations);
    `geometry`: the station's at `et` (station_geometry), if already known."""
    if geometry is not None:
        if geometry.up is None:
            return Visibility(True, None, "geocentric station: no horizon")
        el = elevation_above(geometry.state, np.asarray(x_sc, dtype=float), geometry.up)
    else:
        up = station.fixed_up()
        if up is None:
            return Visibility(True, None, "geocentric station: no horizon")
        earth = earth_fixed_and_rate(et, dut1) if earth is None else earth
        state, _ = station_state_and_jacobian(station, et, dut1, earth)
        up_icrf = earth[0].T @ up
        el = elevation(state, np.asarray(x_sc, dtype=float), up_icrf)
    if el < min_elevation:
        return Visibility(False, el, f"elevation {math.degrees(el):.3f} deg is below the mask "
                                     f"{math.degrees(min_elevation):.3f} deg")
    return Visibility(True, el, f"elevation {math.degrees(el):.3f} deg")


# ---- range and range-rate (TRAKS A, B) ------------------------------------------------------------


def _norm(x: np.ndarray) -> float:
    """|x| of a vector as np.linalg.norm computes it (sqrt of x.x), without its dispatch."""
    return math.sqrt(float(x.dot(x)))


_EYE3, _ZERO3 = np.eye(3), np.zeros((3, 3))
_DV_DV = np.hstack((_ZERO3, _EYE3, _ZERO3, _ZERO3))  # d v / d z, z = [r, v, r_s, v_s]
_DVS_DZ = np.hstack((_ZERO3, _ZERO3, _ZERO3, _EYE3))  # d v_s / d z
for _a in (_EYE3, _ZERO3, _DV_DV, _DVS_DZ):
    _a.setflags(write=False)


def _light_time(r, v, a, r_s, inv_c: float) -> float:
    """Down-leg light time: tau = |r - tau v + tau^2 a / 2 - r_s| / c by fixed-point iteration
    (contraction |v|/c ~ 1e-5, so three or four passes reach the last bit)."""
    tau = _norm(r - r_s) * inv_c
    for _ in range(30):
        new = _norm(r - tau * v + 0.5 * tau * tau * a - r_s) * inv_c
        if abs(new - tau) <= 4.0 * np.finfo(float).eps * new:
            return new
        tau = new
    return tau


def _link(x_sc: np.ndarray, st: np.ndarray, inv_c: float, accel: np.ndarray):
    """Range, range-rate and their gradients w.r.t. z = [r, v, r_s, v_s] (12,).

    The spacecraft state is at the reception epoch; the transmit position is r - tau v + tau^2 a / 2 and
    the transmit velocity v_t = v - tau a (`accel` a constant over tau; zero = straight line). Then
    rho = c tau and rho_dot = u.(v_t - v_s) / (1 + u.v_t / c) = d rho / dt_reception (exact for the
    model). inv_c = 0 gives the instantaneous geometric TRAKS quantities.
    """
    r, v, r_s, v_s = x_sc[:3], x_sc[3:6], st[:3], st[3:6]
    tau = _light_time(r, v, accel, r_s, inv_c)
    rho_vec = r - tau * v + 0.5 * tau * tau * accel - r_s
    rho = _norm(rho_vec)
    if rho == 0.0:
        raise MeasurementGeometryError("the spacecraft is at the station: the range direction is undefined")
    u = rho_vec / rho
    v_t = v - tau * accel
    eye = _EYE3
    e_mat = np.hstack((eye, -tau * eye, -eye, _ZERO3))  # d rho_vec / dz at fixed tau
    dn = 1.0 + inv_c * float(u @ v_t)
    dtau = inv_c * (u @ e_mat) / dn
    drho_vec = e_mat - v_t[:, None] * dtau[None, :]  # np.outer's product
    drho = u @ drho_vec
    du = (drho_vec - u[:, None] * drho[None, :]) / rho
    dv_t = _DV_DV - accel[:, None] * dtau[None, :]
    rel = v_t - v_s
    num = float(u @ rel)
    dnum = rel @ du + u @ (dv_t - _DVS_DZ)
    ddn = inv_c * (v_t @ du + u @ dv_t)
    rho_dot = num / dn
    return rho, drho, rho_dot, (dnum - rho_dot * ddn) / dn


def _ground(x_sc, station: Station, et: float, light_time: bool, acceleration, dut1: float, earth=None,
            geometry: StationGeometry | None = None):
    x = np.asarray(x_sc, dtype=float)
    if geometry is not None:
        st, dst = geometry.state, geometry.jacobian
    else:
        st, dst = station_state_and_jacobian(station, et, dut1, earth)
    accel = np.zeros(3) if acceleration is None else np.asarray(acceleration, dtype=float)
    return _link(x, st, 1.0 / C_LIGHT if light_time else 0.0, accel), dst


def station_range(x_sc: np.ndarray, station: Station, et: float, *, light_time: bool = False,
                  acceleration: np.ndarray | None = None, bias: float = 0.0,
                  dut1: float = 0.0, earth: tuple[np.ndarray, np.ndarray] | None = None,
                  geometry: StationGeometry | None = None) -> Measurement:
    """Range (km) from a ground station to the spacecraft at reception time `et` (TRAKS A).

    `x_sc`: spacecraft ICRF state relative to the Earth's centre at `et`. Without light time,
    rho = |r - r_s| and d rho/dr = rho_vec / rho, d rho/dv = 0 (TRAKS). With `light_time`, the down-leg
    light time tau is iterated with the station at `et` and the spacecraft at et - tau, reached from `x_sc`
    by r - tau v + tau^2 a / 2 (a = `acceleration`, e.g. the gravity at the spacecraft; the transmit
    position is then good to |jerk| tau^3 / 6, 0.2 m at tau = 1000 s in heliocentric cruise; without it
    |a| tau^2 / 2). Partials kept: the exact ones of that model w.r.t. the state at `et`, i.e.
    d rho/dr = u / (1 + u.v_t/c) and d rho/dv = -tau u / (1 + u.v_t/c); the dependence of `a` on r (a
    relative ~ (mu / r^3) tau^2 / 2 effect, 1e-13 near the Moon) is dropped. Light time is computed in the
    geocentric frame, which is locally inertial. Station partials: d rho/d(r_s, v_s) chained with
    ``station_state_and_jacobian`` (STAPRL).
    """
    (rho, drho, _, _), dst = _ground(x_sc, station, et, light_time, acceleration, dut1, earth, geometry)
    return _measurement(rho, drho[:6], {"station": (drho[6:] @ dst, station.names)}, bias)


def station_range_rate(x_sc: np.ndarray, station: Station, et: float, *, light_time: bool = False,
                       acceleration: np.ndarray | None = None, bias: float = 0.0,
                       dut1: float = 0.0, earth: tuple[np.ndarray, np.ndarray] | None = None,
                       geometry: StationGeometry | None = None) -> Measurement:
    """Range-rate (km/s) seen by a ground station at reception time `et` (TRAKS B).

    Without light time rho_dot = rho_vec . rho_vec_dot / rho, with d/dr = rho_vec_dot/rho -
    rho_vec rho_dot/rho^2 and d/dv = rho_vec/rho (TRAKS B); the station velocity is the Earth's rotation
    (dR/dt)^T p. With light time, the time derivative of the light-time range w.r.t. reception time,
    rho_dot = u.(v_t - v_s) / (1 + u.v_t/c) with v_t = v - tau a, and its exact partials for the model of
    ``station_range``.
    """
    (_, _, rdot, drdot), dst = _ground(x_sc, station, et, light_time, acceleration, dut1, earth, geometry)
    return _measurement(rdot, drdot[:6], {"station": (drdot[6:] @ dst, station.names)}, bias)


# ---- target-body ephemeris partials (TARPRL) -------------------------------------------------------


def element_position_jacobian(el: Elements) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) on an ellipse and d(position)/d(a, e, i, raan, argp, M) (3x6), STEAP TARPRL.

    TARPRL (1)-(13) and (a, c-f) as printed; (14) and the printed q are wrong (steap-subroutines
    §12.6) and are replaced by the total derivatives at fixed M: d nu/de = sin nu (2 + e cos nu)/(1 - e^2)
    and dr/de = -a cos nu. The axes are those of the elements (ICRF here, ecliptic in STEAP).
    """
    a, e, nu = el.a, el.e, el.nu
    if not 0.0 <= e < 1.0:
        raise MeasurementGeometryError(f"TARPRL needs an ellipse, got e = {e}")
    so, co = math.sin(el.raan), math.cos(el.raan)
    si, ci = math.sin(el.i), math.cos(el.i)
    su, cu = math.sin(el.argp + nu), math.cos(el.argp + nu)
    r = a * (1.0 - e * e) / (1.0 + e * math.cos(nu))  # (4)
    unit = np.array([co * cu - so * su * ci, so * cu + co * su * ci, su * si])  # (1)-(3) / r
    dunit = np.array([-co * su - so * cu * ci, -so * su + co * cu * ci, cu * si])  # d unit / d(argp + nu)
    root = math.sqrt(1.0 - e * e)
    dnu_de = math.sin(nu) * (2.0 + e * math.cos(nu)) / (1.0 - e * e)
    dnu_dm = (a / r) ** 2 * root  # (13)
    jac = np.column_stack([
        (r / a) * unit,  # a: x/a (the position at fixed e, M scales with a)
        -a * math.cos(nu) * unit + r * dnu_de * dunit,  # e
        r * np.array([so * su * si, -co * su * si, su * ci]),  # i
        r * np.array([-unit[1], unit[0], 0.0]),  # raan
        r * dunit,  # argp
        a * e * math.sin(nu) / root * unit + r * dnu_dm * dunit,  # M: s = dr/dM
    ])
    return r * unit, jac


# ---- onboard optical measurements (TRAKS C, D; TN D-6461) -----------------------------------------


def star_direction(ra: float, dec: float) -> np.ndarray:
    """Unit vector (u, v, w) of a star at right ascension `ra`, declination `dec` (rad)."""
    return np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])


def _line_of_sight(x_sc, target) -> tuple[np.ndarray, float]:
    rho_vec = np.asarray(target, dtype=float)[:3] - np.asarray(x_sc, dtype=float)[:3]
    rho = float(np.linalg.norm(rho_vec))
    if rho == 0.0:
        raise MeasurementGeometryError("the spacecraft is at the body's centre")
    return rho_vec, rho


def _inside(rho: float, radius: float) -> MeasurementGeometryError:
    return MeasurementGeometryError(
        f"the spacecraft is inside the body (range {rho} km <= radius {radius} km)")


def _target_groups(grad_r: np.ndarray, target_elements: Elements | None) -> dict:
    """d/dX_p = -d/dX, and through TARPRL to the elements if they are given."""
    groups = {"target_position": (-grad_r, ("x", "y", "z"))}
    if target_elements is not None:
        groups["target_elements"] = (-grad_r @ element_position_jacobian(target_elements)[1], ELEMENT_NAMES)
    return groups


def star_planet_angle(x_sc: np.ndarray, target: np.ndarray, star: np.ndarray, *,
                      target_elements: Elements | None = None, bias: float = 0.0) -> Measurement:
    """Star-planet angle alpha = acos(u . rho / rho), rho = X_p - X (rad), STEAP TRAKS C; it is also TN
    D-6461's star-to-body angle theta [R5].

    d alpha/dX = (1/sin alpha)(u/rho - rho_vec cos alpha / rho^2) as printed (verified, steap-overview
    §14 item 17); velocity partials 0; d/dX_p = -d/dX, chained with TARPRL for the elements.
    """
    rho_vec, rho = _line_of_sight(x_sc, target)
    s = np.asarray(star, dtype=float)
    s = s / np.linalg.norm(s)
    cos_a = max(-1.0, min(1.0, float(s @ rho_vec) / rho))
    sin_a = math.sqrt(1.0 - cos_a * cos_a)
    if sin_a < 1e-12:
        raise MeasurementGeometryError(
            "the star is along the line of sight to the body: d alpha is undefined")
    grad_r = (s / rho - rho_vec * cos_a / rho**2) / sin_a
    return _measurement(math.acos(cos_a), np.concatenate((grad_r, np.zeros(3))),
                        _target_groups(grad_r, target_elements), bias)


def apparent_diameter(x_sc: np.ndarray, target: np.ndarray, radius: float, *,
                      target_elements: Elements | None = None, bias: float = 0.0) -> Measurement:
    """Apparent planet diameter beta = 2 asin(R_p / rho) (rad), STEAP TRAKS D.

    d beta/dX = 2 R_p rho_vec / (rho^2 sqrt(rho^2 - R_p^2)) (verified, §14 item 17); velocity partials 0;
    d/dX_p = -d/dX; d beta/dR_p = 2 / sqrt(rho^2 - R_p^2).
    """
    rho_vec, rho = _line_of_sight(x_sc, target)
    if not rho > radius:
        raise _inside(rho, radius)
    root = math.sqrt(rho * rho - radius * radius)
    grad_r = 2.0 * radius * rho_vec / (rho * rho * root)
    groups = _target_groups(grad_r, target_elements)
    groups["target_radius"] = (np.array([2.0 / root]), ("target_radius",))
    return _measurement(2.0 * math.asin(radius / rho), np.concatenate((grad_r, np.zeros(3))), groups, bias)


def optical_range(x_sc: np.ndarray, target: np.ndarray, radius: float, *,
                  target_elements: Elements | None = None, bias: float = 0.0) -> Measurement:
    """Range to the body's centre from its semi-subtended angle alpha: r = R / sin alpha (km), TN D-6461
    [R4]. As a model of the range it is rho = |X_p - X| (d/dX = -rho_vec/rho); its noise is
    ``optical_range_sigma``. The radius partial is that of R / sin(alpha) at fixed measured alpha, r / R.
    """
    rho_vec, rho = _line_of_sight(x_sc, target)
    if not rho > radius:
        raise _inside(rho, radius)
    grad_r = -rho_vec / rho
    groups = _target_groups(grad_r, target_elements)
    groups["target_radius"] = (np.array([rho / radius]), ("target_radius",))
    return _measurement(rho, np.concatenate((grad_r, np.zeros(3))), groups, bias)


def optical_range_sigma(range_: float, radius: float, sigma_alpha: float) -> float:
    """1-sigma of r = R / sin alpha for a 1-sigma `sigma_alpha` on the semi-subtended angle, TN D-6461 [R4]:
    |dr/d alpha| sigma_alpha = r sqrt(r^2 - R^2) / R sigma_alpha (~ r^2 sigma_alpha / R)."""
    return range_ * math.sqrt(range_ * range_ - radius * radius) / radius * sigma_alpha


# ---- occultation -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Occultation:
    """Whether a body seen from an observer is hidden by another: `total` when the target's whole disk is
    behind the occulter, `occulted` when any part is (its limb or centre is then not measurable)."""

    occulted: bool
    total: bool
    by: str | None
    reason: str


def occultation(observer: np.ndarray, target: np.ndarray, target_radius: float,
                occulters: Mapping[str, tuple[np.ndarray, float]],
                target_name: str = "the target") -> Occultation:
    """Check a line of sight from `observer` to the body at `target` against `occulters` (name ->
    (position, radius)), all positions with a common origin (km). An occulter hides the target when it is
    nearer and the disks overlap: separation < (angular radius of occulter) + (that of the target)."""
    obs = np.asarray(observer, dtype=float)[:3]
    to_t = np.asarray(target, dtype=float)[:3] - obs
    d_t = float(np.linalg.norm(to_t))
    if not d_t > target_radius:
        return Occultation(True, True, None, f"the observer is inside {target_name}")
    ang_t = math.asin(target_radius / d_t)
    for name, (pos, radius) in occulters.items():
        to_o = np.asarray(pos, dtype=float)[:3] - obs
        d_o = float(np.linalg.norm(to_o))
        if not d_o > radius:
            return Occultation(True, True, name, f"the observer is inside {name}")
        if d_o - radius >= d_t:
            continue  # wholly beyond the target
        ang_o = math.asin(radius / d_o)
        sep = math.acos(max(-1.0, min(1.0, float(to_o @ to_t) / (d_o * d_t))))
        if sep < ang_o + ang_t:
            total = sep + ang_t <= ang_o
            how = "wholly" if total else "partly"
            return Occultation(True, total, name, (
                f"{target_name} is {how} behind {name}: separation {math.degrees(sep):.4f} deg, "
                f"angular radii {math.degrees(ang_o):.4f} deg ({name}) and {math.degrees(ang_t):.4f} deg "
                f"({target_name})"))
    return Occultation(False, False, None, f"{target_name} is in clear view")
