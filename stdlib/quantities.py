"""Named quantities of a state about a body: the one vocabulary that targeting goals (`achieve`),
optimizer costs and constraints, stopping conditions (`when ...`) and scans read a state with.

A quantity is a function of the state relative to a body's centre (km, km/s, ICRF axes) and of the
body (its GM, equatorial radius and, for the angles, its pole): ``value(name, x_rel, body, et)``.
Angles are measured in the body's equatorial frame of date (stdlib/frames.body_equatorial), so
`inclination` about the Moon is the selenographic inclination an analyst means; `inclination_icrf`
keeps the ICRF equator. Each entry states its dimension, a key of the front end's unit table
(interpreter/frontend/units.py DIMENSIONS: "length", "angle", "velocity", "ratio", "c3"), which the
front end checks a goal's or a condition's unit against. The module imports numpy and the numeric
modules only when a value is computed, so that `mis check` and the language server read the
names, dimensions and docs without them.

Time-like quantities that depend on more than the state (flight time since an event) are the run's
business, not this module's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from mis.stdlib.bodies import BODIES, Body

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True, slots=True)
class Quantity:
    """One named quantity: its dimension (a key of the front end's unit table), a one-line doc, and
    ``fn(x_rel, body, et) -> float`` in km, km/s, rad, s, km^2/s^2."""

    name: str
    dimension: str
    doc: str
    fn: Callable[[np.ndarray, Body, float], float]


def _r(x: np.ndarray) -> float:
    return math.sqrt(float(x[0]) ** 2 + float(x[1]) ** 2 + float(x[2]) ** 2)


def _v(x: np.ndarray) -> float:
    return math.sqrt(float(x[3]) ** 2 + float(x[4]) ** 2 + float(x[5]) ** 2)


def equatorial_state(x_rel: np.ndarray, body: Body, et: float) -> np.ndarray:
    """The state rotated into the body's equatorial frame of date (Earth: the ICRF itself, whose
    equator is the mean equator of J2000 to 0.1 arcsec)."""
    import numpy as np

    from mis.stdlib import frames

    if body.name == "Earth":
        return np.asarray(x_rel, dtype=float)
    rot = frames.body_equatorial(body.name, et)
    x = np.asarray(x_rel, dtype=float)
    return np.concatenate((rot @ x[:3], rot @ x[3:6]))


def elements(x_rel: np.ndarray, body: Body, et: float) -> Any:
    """Osculating classical elements about the body, angles in its equatorial frame of date."""
    from mis.stdlib import conics

    return conics.cartesian_to_keplerian(equatorial_state(x_rel, body, et), body.gm)


def _energy(x: np.ndarray, body: Body, et: float) -> float:
    return 0.5 * _v(x) ** 2 - body.gm / _r(x)


def _pole(body: Body, et: float) -> np.ndarray:
    import numpy as np

    from mis.stdlib import frames

    return np.array([0.0, 0.0, 1.0]) if body.name == "Earth" else frames.pole(body.name, et)


def _inclination_icrf(x: np.ndarray, body: Body, et: float) -> float:
    hx, hy, hz = (x[1] * x[5] - x[2] * x[4], x[2] * x[3] - x[0] * x[5], x[0] * x[4] - x[1] * x[3])
    return math.acos(max(-1.0, min(1.0, float(hz) / math.sqrt(float(hx * hx + hy * hy + hz * hz)))))


def _bplane(x: np.ndarray, body: Body, et: float) -> Any:
    from mis.stdlib import bplane

    return bplane.bplane(x, body.gm, _pole(body, et))


QUANTITIES: dict[str, Quantity] = {
    q.name: q
    for q in (
        Quantity("radius", "length", "distance from the body's centre", lambda x, b, t: _r(x)),
        Quantity("distance", "length", "distance from the body's centre (a synonym of radius)",
                 lambda x, b, t: _r(x)),
        Quantity("altitude", "length", "radius minus the body's equatorial radius",
                 lambda x, b, t: _r(x) - b.radius),
        Quantity("speed", "velocity", "speed relative to the body", lambda x, b, t: _v(x)),
        Quantity("radial_velocity", "velocity", "r . v / |r|: > 0 climbing",
                 lambda x, b, t: float(x[:3] @ x[3:6]) / _r(x)),
        Quantity("sma", "length", "osculating semi-major axis (< 0 for a hyperbola)",
                 lambda x, b, t: -b.gm / (2.0 * _energy(x, b, t))),
        Quantity("eccentricity", "ratio", "osculating eccentricity",
                 lambda x, b, t: elements(x, b, t).e),
        Quantity("inclination", "angle", "inclination to the body's equator of date",
                 lambda x, b, t: elements(x, b, t).i),
        Quantity("inclination_icrf", "angle", "inclination to the ICRF equator", _inclination_icrf),
        Quantity("raan", "angle", "right ascension of the ascending node, body equator of date",
                 lambda x, b, t: elements(x, b, t).raan),
        Quantity("argp", "angle", "argument of periapsis, body equator of date",
                 lambda x, b, t: elements(x, b, t).argp),
        Quantity("true_anomaly", "angle", "osculating true anomaly",
                 lambda x, b, t: elements(x, b, t).nu),
        Quantity("periapsis", "length", "osculating periapsis radius",
                 lambda x, b, t: elements(x, b, t).rp),
        Quantity("periapsis_altitude", "length", "osculating periapsis radius minus the body radius",
                 lambda x, b, t: elements(x, b, t).rp - b.radius),
        Quantity("apoapsis", "length", "osculating apoapsis radius (inf when open)",
                 lambda x, b, t: elements(x, b, t).ra),
        Quantity("apoapsis_altitude", "length", "osculating apoapsis radius minus the body radius",
                 lambda x, b, t: elements(x, b, t).ra - b.radius),
        Quantity("energy", "c3", "v^2/2 - mu/r", _energy),
        Quantity("c3", "c3", "twice the energy: v_inf^2 when open",
                 lambda x, b, t: 2.0 * _energy(x, b, t)),
        Quantity("b_dot_t", "length", "B.T of the approach hyperbola (T in the body's equator)",
                 lambda x, b, t: _bplane(x, b, t).b_dot_t),
        Quantity("b_dot_r", "length", "B.R of the approach hyperbola",
                 lambda x, b, t: _bplane(x, b, t).b_dot_r),
    )
}


def names() -> tuple[str, ...]:
    """Every quantity name, for completion, hover and the docs."""
    return tuple(QUANTITIES)


def value(name: str, x_rel: np.ndarray, body: str | Body, et: float) -> float:
    """The quantity `name` of the state `x_rel` about `body` at ephemeris time `et` (s past J2000)."""
    import numpy as np

    b = BODIES[body] if isinstance(body, str) else body
    return float(QUANTITIES[name].fn(np.asarray(x_rel, dtype=float), b, et))
