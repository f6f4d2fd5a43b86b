"""Tests of mis.stdlib.frames against published values, hand computation and DE421."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stations import geodetic_up, station_state

from mis.stdlib import frames
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.timescales import to_et

DEG = math.pi / 180.0
ARCSEC = DEG / 3600.0
DSS14 = (35.4259 * DEG, -116.8895 * DEG, 1.002)  # Goldstone DSS-14: geodetic lat, east lon, alt km
ETS = st.floats(min_value=-9.0e8, max_value=1.6e9)  # 1971 .. 2050


def earth_fixed(et: float, dut1: float = 0.0, model: str = "iau2006") -> np.ndarray:
    return frames.earth_fixed_and_rate(et, dut1, model)[0]


def earth_angular_velocity(et: float, dut1: float = 0.0) -> np.ndarray:
    """Angular velocity (3,) of the Earth-fixed frame in ICRF components, rad/s: [w]x = (dR/dt)^T R."""
    rmat, rdot = frames.earth_fixed_and_rate(et, dut1)
    skew = rdot.T @ rmat
    return np.array([skew[2, 1], skew[0, 2], skew[1, 0]])


@pytest.fixture(scope="module")
def eph() -> Ephemeris:
    return Ephemeris()


def _assert_rotation(rmat: np.ndarray) -> None:
    assert rmat.shape == (3, 3)
    np.testing.assert_allclose(rmat @ rmat.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(rmat) == pytest.approx(1.0, abs=1e-14)


@settings(max_examples=40, deadline=None)
@given(et=ETS)
def test_every_frame_matrix_is_orthonormal_with_det_plus_one(et: float) -> None:
    _assert_rotation(frames.ecliptic_j2000())
    _assert_rotation(frames.earth_fixed_and_rate(et)[0])
    for body in ("Sun", "Earth", "Moon", "Mars"):
        _assert_rotation(frames.body_equatorial(body, et))


def test_ecliptic_pole_in_icrf_is_zero_minus_sin_eps_cos_eps() -> None:
    eps = 84381.448 * ARCSEC
    pole = frames.ecliptic_j2000().T @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(pole, [0.0, -math.sin(eps), math.cos(eps)], atol=1e-16)
    # the equinox is shared: ICRF x is ecliptic x
    np.testing.assert_allclose(frames.ecliptic_j2000() @ [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], atol=1e-16)


@pytest.mark.parametrize("epoch", ["2000-01-01T12:00:00", "2000-03-20T00:00:00", "2000-09-01T00:00:00"])
def test_sun_lies_on_the_ecliptic_j2000_within_arcseconds(eph: Ephemeris, epoch: str) -> None:
    et = to_et(epoch, "TDB")
    sun = frames.ecliptic_j2000() @ eph.position("Sun", "Earth", et)
    latitude = math.asin(sun[2] / np.linalg.norm(sun))
    assert abs(latitude) < 2.0 * ARCSEC  # the Earth wobbles about the EMB by < 1"


def test_moon_pole_and_prime_meridian_at_j2000_equal_the_iau_2009_values_by_hand() -> None:
    # Archinal et al. (2011) Table 2 at d = T = 0, where E_i are the constant terms
    e = [125.045, 250.089, 260.008, 176.625, 357.529, 311.589, 134.963, 276.617, 34.226, 15.134,
         119.743, 239.961, 25.053]
    s = [math.sin(x * DEG) for x in e]
    c = [math.cos(x * DEG) for x in e]
    alpha0 = (269.9949 - 3.8787 * s[0] - 0.1204 * s[1] + 0.0700 * s[2] - 0.0172 * s[3]
              + 0.0072 * s[5] - 0.0052 * s[9] + 0.0043 * s[12])
    delta0 = (66.5392 + 1.5419 * c[0] + 0.0239 * c[1] - 0.0278 * c[2] + 0.0068 * c[3]
              - 0.0029 * c[5] + 0.0009 * c[6] + 0.0008 * c[9] - 0.0009 * c[12])
    w = (38.3213 + 3.5610 * s[0] + 0.1208 * s[1] - 0.0642 * s[2] + 0.0158 * s[3] + 0.0252 * s[4]
         - 0.0066 * s[5] - 0.0047 * s[6] - 0.0046 * s[7] + 0.0028 * s[8] + 0.0052 * s[9]
         + 0.0040 * s[10] + 0.0019 * s[11] - 0.0044 * s[12])
    (ra, dec, pm), _ = frames.rotation_angles("Moon", 0.0)
    assert math.degrees(ra) == pytest.approx(alpha0, abs=1e-12)
    assert math.degrees(dec) == pytest.approx(delta0, abs=1e-12)
    assert math.degrees(pm) == pytest.approx(w, abs=1e-12)
    a, d = alpha0 * DEG, delta0 * DEG
    expected_pole = [math.cos(d) * math.cos(a), math.cos(d) * math.sin(a), math.sin(d)]
    np.testing.assert_allclose(frames.pole("Moon", 0.0), expected_pole, atol=1e-15)


def test_body_equatorial_axes_are_pole_and_ascending_node() -> None:
    et = 5.0e8
    for body in ("Moon", "Mars", "Sun", "Earth"):
        rmat = frames.body_equatorial(body, et)
        z_icrf = np.array([0.0, 0.0, 1.0])
        node = np.cross(z_icrf, frames.pole(body, et))
        np.testing.assert_allclose(rmat[2], frames.pole(body, et), atol=1e-15)
        np.testing.assert_allclose(rmat[0], node / np.linalg.norm(node), atol=1e-15)


def test_mars_pole_at_j2000_is_the_iau_2009_value() -> None:
    (ra, dec, w), _ = frames.rotation_angles("Mars", 0.0)
    assert (math.degrees(ra), math.degrees(dec), math.degrees(w)) == pytest.approx(
        (317.68143, 52.88650, 176.630), abs=1e-12)


@pytest.mark.parametrize("start", ["2000-01-01T12:00:00", "2025-06-01T00:00:00"])
def test_lunar_orbit_pole_is_inclined_about_6_7_deg_to_the_iau_lunar_pole(eph: Ephemeris, start: str) -> None:
    # Cassini state: the lunar equator is 1.54 deg from the ecliptic, on the far side from the
    # orbit (5.14 deg), so the DE421 orbit normal sits ~6.7 deg from the IAU pole
    et0 = to_et(start)
    for k in range(31):
        et = et0 + k * 86400.0
        moon = eph.state("Moon", "Earth", et)
        h = np.cross(moon[:3], moon[3:])
        h_lunar_eq = frames.body_equatorial("Moon", et) @ (h / np.linalg.norm(h))
        inclination = math.degrees(math.acos(h_lunar_eq[2]))
        assert 6.5 < inclination < 6.9


def test_gmst_1982_matches_vallado_example_3_5() -> None:
    # Vallado, Fundamentals of Astrodynamics, Example 3-5: 1992-08-20 12:14 UT1 -> 152.578787886 deg
    et = to_et("1992-08-20T12:14:00", "UTC")  # with dut1 = 0, UT1 = UTC
    gmst, rate = frames.gmst_1982(et)
    assert math.degrees(gmst) == pytest.approx(152.578787886, abs=1e-6)
    assert rate == pytest.approx(7.292115855e-5, rel=1e-9)  # 1.00273790935 revolutions per UT1 day


def test_nutation_1980_matches_meeus_example_22a() -> None:
    # Meeus, Astronomical Algorithms, Example 22.a: 1987-04-10 0h TD (JDE 2446895.5)
    t = (2446895.5 - 2451545.0) / 36525.0
    (dpsi, deps, eps_a, _), _ = frames.nutation_1980(t)
    assert dpsi / ARCSEC == pytest.approx(-3.788, abs=2e-3)  # 35 of the 106 terms: 0.7 mas here
    assert deps / ARCSEC == pytest.approx(9.443, abs=2e-3)
    assert eps_a / ARCSEC == pytest.approx((23 * 60 + 26) * 60 + 27.407, abs=1e-3)


def test_earth_fixed_matches_vallado_example_3_15_j2000_position() -> None:
    # Vallado Example 3-15 (IAU-76/FK5): 2004-04-06 07:51:28.386009 UTC, dUT1 = -0.4399619 s; the
    # ITRF position in J2000 without the EOP nutation corrections. Polar motion (xp = -0.140682",
    # yp = 0.333309") is not modelled here: it accounts for ~16 m.
    et = to_et("2004-04-06T07:51:28.386009")
    r_itrf = np.array([-1033.4793830, 7901.2952754, 6380.3565958])
    r_j2000 = earth_fixed(et, dut1=-0.4399619, model="iau1976").T @ r_itrf  # Vallado: IAU-76/FK5
    assert np.linalg.norm(r_j2000 - [5102.5096, 6123.01152, 6378.1363]) < 0.025


def test_earth_angular_velocity_is_the_iers_rate_about_the_pole_of_date() -> None:
    et = to_et("2025-03-01T06:00:00")
    omega = earth_angular_velocity(et)
    assert np.linalg.norm(omega) == pytest.approx(7.292115e-5, rel=1e-6)
    pole_of_date = earth_fixed(et)[2]
    angle = math.acos(min(1.0, omega @ pole_of_date / np.linalg.norm(omega)))
    # the rotation is about the CIP, which polar motion keeps within 0.6" of the ITRF pole
    assert 0.05 * ARCSEC < angle < 0.6 * ARCSEC
    # precession has carried the pole ~0.14 deg from ICRF z by 2025
    assert 0.1 * DEG < math.acos(pole_of_date[2]) < 0.2 * DEG


def test_goldstone_radius_and_velocity_are_omega_r_cos_lat() -> None:
    lat, lon, alt = DSS14
    state = station_state(lat, lon, alt, to_et("2025-03-01T06:00:00"))
    radius = np.linalg.norm(state[:3])
    assert radius == pytest.approx(6372.0, abs=1.0)
    speed = np.linalg.norm(state[3:])
    omega = 7.292115e-5
    assert speed == pytest.approx(omega * radius * math.cos(lat), rel=3e-3)  # geodetic vs geocentric lat
    p = frames.geodetic_to_ecef(lat, lon, alt)
    assert speed == pytest.approx(omega * math.hypot(p[0], p[1]), rel=1e-6)  # exactly: distance from axis


@pytest.mark.parametrize("epoch", ["1975-05-05T00:00:00", "2000-01-01T12:00:00", "2025-03-01T06:00:00"])
def test_station_velocity_is_the_central_difference_of_station_position(epoch: str) -> None:
    lat, lon, alt = DSS14
    et, h = to_et(epoch), 1.0
    fd = (station_state(lat, lon, alt, et + h)[:3] - station_state(lat, lon, alt, et - h)[:3])
    velocity = station_state(lat, lon, alt, et)[3:]
    assert np.abs(fd / (2.0 * h) - velocity).max() < 1e-9


def test_earth_fixed_rate_is_the_central_difference_of_the_matrix() -> None:
    et, h = 7.0e8, 1.0  # truncation error of the difference ~ omega^3 h^2 / 6 = 7e-14
    rmat_dot = frames.earth_fixed_and_rate(et)[1]
    fd = (earth_fixed(et + h) - earth_fixed(et - h)) / (2.0 * h)
    assert np.abs(fd - rmat_dot).max() < 1e-12


def test_elevation_straight_above_the_station_is_90_deg() -> None:
    lat, lon, alt = DSS14
    et = to_et("2025-03-01T06:00:00")
    station = station_state(lat, lon, alt, et)
    up = geodetic_up(lat, lon, et)
    above = np.concatenate((station[:3] + 40000.0 * up, np.zeros(3)))
    assert math.degrees(frames.elevation(station, above, up)) == pytest.approx(90.0, abs=1e-6)
    radial = np.concatenate((station[:3] * 7.0, np.zeros(3)))
    assert math.degrees(frames.elevation(station, radial)) == pytest.approx(90.0, abs=1e-6)
    # geodetic and geocentric verticals differ by ~0.19 deg at Goldstone's latitude
    tilt = math.degrees(frames.elevation(station, above))
    assert 89.7 < tilt < 89.9


def test_elevation_matches_an_earth_fixed_enu_computation() -> None:
    lat, lon, alt = DSS14
    et = to_et("2025-03-01T06:00:00")
    station = station_state(lat, lon, alt, et)
    up = geodetic_up(lat, lon, et)
    # east, north, up of the WGS-84 ellipsoid in Earth-fixed axes
    east = np.array([-math.sin(lon), math.cos(lon), 0.0])
    north = np.array([-math.sin(lat) * math.cos(lon), -math.sin(lat) * math.sin(lon), math.cos(lat)])
    zenith = np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
    rmat = earth_fixed(et)
    for az, el in ((0.0, 10.0), (90.0, 0.0), (200.0, 45.0), (315.0, 80.0)):
        a, e = az * DEG, el * DEG
        los = math.cos(e) * (math.cos(a) * north + math.sin(a) * east) + math.sin(e) * zenith
        sc = np.concatenate((station[:3] + 2.0e5 * (rmat.T @ los), np.zeros(3)))
        assert math.degrees(frames.elevation(station, sc, up)) == pytest.approx(el, abs=1e-5)


def test_unknown_body_has_no_rotation_model() -> None:
    with pytest.raises(ValueError, match="no IAU rotation model for 'Vulcan'"):
        frames.pole("Vulcan", 0.0)


@pytest.mark.parametrize(("body", "h"), [("Mars", 3600.0), ("Moon", 60.0)])  # the Moon's periodic terms
def test_body_equatorial_rate_matches_finite_differences(body, h):
    et = 8.5e8
    rmat, rdot = frames.body_equatorial_and_rate(body, et)
    np.testing.assert_allclose(rmat, frames.body_equatorial(body, et), atol=1e-15)
    fd = (frames.body_equatorial(body, et + h) - frames.body_equatorial(body, et - h)) / (2 * h)
    np.testing.assert_allclose(rdot, fd, rtol=0, atol=1e-6 * np.abs(fd).max() + 1e-20)
