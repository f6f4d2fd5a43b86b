"""Injection conditions -> Cartesian (STEAP CONVRT) against its printed formulas and its inverse."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mis.stdlib.conics import cartesian_to_keplerian
from mis.stdlib.injection import Injection, injection_to_cartesian, local_frame

MU_EARTH = 398600.4418


# The inverse of CONVRT (no run needs it): the truth of the round trip below.
def _wrap(angle: float) -> float:
    """Angle in [0, 2 pi) (a tiny negative angle would otherwise round to 2 pi)."""
    w = angle % (2.0 * math.pi)
    return 0.0 if w >= 2.0 * math.pi else w


def cartesian_to_injection(x: np.ndarray) -> Injection:
    """Injection conditions of a state (inverse of CONVRT).

    ra in [0, 2 pi), dec in [-pi/2, pi/2], gamma in [-pi/2, pi/2], azimuth in [0, 2 pi).
    At a pole ra is set to 0 (and east, north follow from it); for a vertical velocity the
    azimuth is set to 0. Raises ValueError for r = 0 or v = 0.
    """
    x = np.asarray(x, dtype=float)
    r_vec, v_vec = x[:3], x[3:6]
    r, v = float(np.linalg.norm(r_vec)), float(np.linalg.norm(v_vec))
    if r == 0.0 or v == 0.0:
        raise ValueError("injection conditions need r > 0 and v > 0")
    dec = math.atan2(r_vec[2], math.hypot(r_vec[0], r_vec[1]))
    ra = _wrap(math.atan2(r_vec[1], r_vec[0]))
    up, east, north = local_frame(dec, ra)
    v_up, v_east, v_north = float(v_vec @ up), float(v_vec @ east), float(v_vec @ north)
    gamma = math.atan2(v_up, math.hypot(v_east, v_north))
    azimuth = _wrap(math.atan2(v_east, v_north))
    return Injection(r, dec, ra, v, gamma, azimuth)


def angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2.0 * math.pi))


def convrt_as_printed(r, phi, theta, v, tau, sigma) -> np.ndarray:
    """STEAP CONVRT's component formulas, transcribed (steap-subroutines §3.8)."""
    cp, sp, ct, st_, ctau, stau, cs, ss = (
        math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
        math.cos(tau), math.sin(tau), math.cos(sigma), math.sin(sigma),
    )
    return np.array([
        r * cp * ct, r * cp * st_, r * sp,
        v * (stau * cp * ct - ctau * ss * st_ - ctau * cs * sp * ct),
        v * (stau * cp * st_ + ctau * ss * ct - ctau * cs * sp * st_),
        v * (stau * sp + ctau * cs * cp),
    ])


injections = st.builds(
    Injection,
    r=st.floats(6400.0, 1e6),
    dec=st.floats(-1.5, 1.5),
    ra=st.floats(0.0, 2 * math.pi, exclude_max=True),
    v=st.floats(0.1, 20.0),
    gamma=st.floats(-1.5, 1.5),
    azimuth=st.floats(0.0, 2 * math.pi, exclude_max=True),
)


@settings(max_examples=400, deadline=None)
@given(injections)
def test_injection_matches_convrt_component_formulas(inj):
    x = injection_to_cartesian(inj)
    expected = convrt_as_printed(inj.r, inj.dec, inj.ra, inj.v, inj.gamma, inj.azimuth)
    assert np.allclose(x, expected, rtol=0.0, atol=1e-12 * np.abs(expected).max())


@settings(max_examples=400, deadline=None)
@given(injections)
def test_injection_round_trip(inj):
    back = cartesian_to_injection(injection_to_cartesian(inj))
    assert back.r == pytest.approx(inj.r, rel=1e-14)
    assert back.v == pytest.approx(inj.v, rel=1e-14)
    assert back.dec == pytest.approx(inj.dec, abs=1e-12)
    assert back.gamma == pytest.approx(inj.gamma, abs=1e-12)
    assert angle_diff(back.ra, inj.ra) < 1e-12
    # the azimuth's conditioning degrades as cos(gamma) -> 0
    assert angle_diff(back.azimuth, inj.azimuth) < 1e-12 / math.cos(inj.gamma)


def test_injection_unit_directions_at_ra_zero_on_the_equator():
    def vel(gamma, az):
        return injection_to_cartesian(Injection(7000.0, 0.0, 0.0, 1.0, gamma, az))[3:]

    assert np.allclose(vel(0.0, math.pi / 2), [0, 1, 0], atol=1e-15)  # due east = +y
    assert np.allclose(vel(0.0, 0.0), [0, 0, 1], atol=1e-15)  # due north = +z
    assert np.allclose(vel(math.pi / 2, 0.3), [1, 0, 0], atol=1e-15)  # straight up = +x
    assert np.allclose(vel(0.0, math.pi), [0, 0, -1], atol=1e-15)  # due south


@settings(max_examples=200, deadline=None)
@given(st.floats(-1.4, 1.4), st.floats(0.0, 2 * math.pi), st.floats(0.0, 2 * math.pi))
def test_horizontal_injection_inclination_obeys_cos_i_equals_cos_dec_sin_az(dec, ra, az):
    # STEAP (4.10): W_z = cos(latitude) sin(azimuth) for a horizontal velocity
    x = injection_to_cartesian(Injection(7000.0, dec, ra, 8.0, 0.0, az))
    el = cartesian_to_keplerian(x, MU_EARTH)
    assert math.cos(el.i) == pytest.approx(math.cos(dec) * math.sin(az), abs=1e-12)


def test_flight_path_angle_is_elevation_of_velocity_above_horizontal():
    x = injection_to_cartesian(Injection(7000.0, 0.4, 1.0, 9.0, 0.25, 1.2))
    r, v = x[:3], x[3:]
    assert math.asin(r @ v / (np.linalg.norm(r) * np.linalg.norm(v))) == pytest.approx(0.25, abs=1e-14)


def test_zero_radius_or_speed_is_rejected():
    with pytest.raises(ValueError):
        cartesian_to_injection(np.array([0.0, 0, 0, 1.0, 0, 0]))
    with pytest.raises(ValueError):
        cartesian_to_injection(np.array([7000.0, 0, 0, 0.0, 0, 0]))
