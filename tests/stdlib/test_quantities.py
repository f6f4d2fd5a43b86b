"""stdlib/quantities.py against closed forms (validation): a circular orbit and an ellipse built
from its elements, where every quantity is known analytically."""

import math

import numpy as np
import pytest

from mis.stdlib import quantities
from mis.stdlib.bodies import BODIES

EARTH = BODIES["Earth"]


def _ellipse(rp: float, ra: float, i: float, raan: float, argp: float, nu: float) -> np.ndarray:
    a, e = 0.5 * (rp + ra), (ra - rp) / (ra + rp)
    p = a * (1 - e * e)
    r = p / (1 + e * math.cos(nu))
    pf = np.array([r * math.cos(nu), r * math.sin(nu), 0.0])
    vf = math.sqrt(EARTH.gm / p) * np.array([-math.sin(nu), e + math.cos(nu), 0.0])
    cO, sO, ci, si, cw, sw = math.cos(raan), math.sin(raan), math.cos(i), math.sin(i), math.cos(argp), math.sin(argp)
    rot = np.array([
        [cO * cw - sO * sw * ci, -cO * sw - sO * cw * ci, sO * si],
        [sO * cw + cO * sw * ci, -sO * sw + cO * cw * ci, -cO * si],
        [sw * si, cw * si, ci],
    ])
    return np.concatenate((rot @ pf, rot @ vf))


def test_ellipse_quantities_match_the_elements_they_were_built_from():
    x = _ellipse(7000.0, 42164.0, math.radians(28.5), math.radians(40.0), math.radians(75.0), math.radians(30.0))
    v = lambda n: quantities.value(n, x, "Earth", 0.0)  # noqa: E731
    assert v("periapsis") == pytest.approx(7000.0, rel=1e-12)
    assert v("apoapsis") == pytest.approx(42164.0, rel=1e-12)
    assert v("apoapsis_altitude") == pytest.approx(42164.0 - EARTH.radius, rel=1e-12)
    assert v("sma") == pytest.approx(0.5 * (7000.0 + 42164.0), rel=1e-12)
    assert v("eccentricity") == pytest.approx((42164.0 - 7000.0) / 49164.0, rel=1e-12)
    assert v("inclination") == pytest.approx(math.radians(28.5), abs=1e-12)
    assert v("raan") == pytest.approx(math.radians(40.0), abs=1e-12)
    assert v("argp") == pytest.approx(math.radians(75.0), abs=1e-12)
    assert v("true_anomaly") == pytest.approx(math.radians(30.0), abs=1e-12)
    assert v("c3") == pytest.approx(-EARTH.gm / v("sma"), rel=1e-12)


def test_circular_orbit_radius_altitude_speed():
    r = 6678.0
    x = np.array([r, 0.0, 0.0, 0.0, math.sqrt(EARTH.gm / r), 0.0])
    assert quantities.value("altitude", x, "Earth", 0.0) == pytest.approx(r - EARTH.radius)
    assert quantities.value("speed", x, "Earth", 0.0) == pytest.approx(math.sqrt(EARTH.gm / r))
    assert quantities.value("radial_velocity", x, "Earth", 0.0) == 0.0
    assert quantities.value("inclination_icrf", x, "Earth", 0.0) == 0.0


def test_lunar_inclination_is_to_the_moon_equator_of_date():
    # a state in the Moon's equatorial plane of date has inclination 0 there but not in ICRF
    from mis.stdlib import frames

    rot = frames.body_equatorial("Moon", 1.0e8)
    moon = BODIES["Moon"]
    r = 1837.4
    x_eq = np.array([r, 0.0, 0.0, 0.0, math.sqrt(moon.gm / r), 0.0])
    x = np.concatenate((rot.T @ x_eq[:3], rot.T @ x_eq[3:]))
    assert quantities.value("inclination", x, "Moon", 1.0e8) == pytest.approx(0.0, abs=1e-9)
    assert quantities.value("inclination_icrf", x, "Moon", 1.0e8) > math.radians(15.0)
