"""Measurement models (mis.stdlib.measurements) against independent truths: central finite differences of
every analytic partial, the time derivative of range along a two-body trajectory, a light-time solve on
the exact conic, the station state from its definition (tests/stdlib/stations.py), the elevation mask,
TN D-6461's printed range accuracy, and constructed occultation geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from stations import station_state

from mis.stdlib.bodies import BODIES
from mis.stdlib.conics import Elements, keplerian_to_cartesian, mean_to_true, true_to_mean
from mis.stdlib.frames import earth_fixed_and_rate
from mis.stdlib.kepler import kepler_step
from mis.stdlib.measurements import (
    C_LIGHT,
    GeocentricStation,
    GeodeticStation,
    MeasurementGeometryError,
    apparent_diameter,
    element_position_jacobian,
    occultation,
    optical_range,
    optical_range_sigma,
    star_direction,
    star_planet_angle,
    station_range,
    station_range_rate,
    station_state_and_jacobian,
    visibility,
)

MU_E = BODIES["Earth"].gm
MU_M = BODIES["Moon"].gm
ET = 8.0e8  # 2025-05-09
X_SC = np.array([150000.0, 200000.0, 50000.0, -0.5, 0.8, 0.2])  # translunar coast, relative to the Earth
GOLDSTONE = GeodeticStation(math.radians(35.4267), math.radians(-116.8900), 1.0)
MOON_ELEMENTS = Elements(384400.0, 0.0549, math.radians(5.1), math.radians(125.0), math.radians(318.0), 1.3)
MOON = keplerian_to_cartesian(MOON_ELEMENTS, MU_E + MU_M)[:3]
STAR = star_direction(math.radians(101.287), math.radians(-16.716))  # Sirius
REL = 1e-6  # every analytic row matches central differences to REL x its norm


def central(f, x0: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Central-difference gradient of the scalar f at x0."""
    grad = np.empty(len(x0))
    for j, h in enumerate(steps):
        dx = np.zeros(len(x0))
        dx[j] = h
        grad[j] = (f(x0 + dx) - f(x0 - dx)) / (2.0 * h)
    return grad


def element_vector(el: Elements) -> np.ndarray:
    """(a, e, i, raan, argp, M), the TARPRL parameters."""
    return np.array([el.a, el.e, el.i, el.raan, el.argp, true_to_mean(el.nu, el.e)])


def assert_row(analytic: np.ndarray, numeric: np.ndarray) -> None:
    analytic = np.ravel(analytic)
    err = np.max(np.abs(analytic - numeric))
    assert err <= REL * np.linalg.norm(numeric), (analytic, numeric, err)


STATE_STEPS = np.array([0.1] * 3 + [1e-3] * 3)  # km, km/s: round-off eps rho / h stays < 1e-7


# ---- stations, range, range-rate ------------------------------------------------------------------


def test_geodetic_station_matches_frames_station_state():
    state, _ = station_state_and_jacobian(GOLDSTONE, ET)
    expected = station_state(GOLDSTONE.lat, GOLDSTONE.lon, GOLDSTONE.alt, ET)
    np.testing.assert_allclose(state, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("station", [GOLDSTONE, GeocentricStation()], ids=["geodetic", "geocentre"])
@pytest.mark.parametrize("model", [station_range, station_range_rate], ids=["range", "range_rate"])
@pytest.mark.parametrize("light_time", [False, True], ids=["geometric", "light_time"])
def test_ground_partials_match_central_differences(model, station, light_time):
    accel = -MU_E * X_SC[:3] / np.linalg.norm(X_SC[:3]) ** 3

    def value(x, st=station):
        return model(x, st, ET, light_time=light_time, acceleration=accel).value

    m = model(X_SC, station, ET, light_time=light_time, acceleration=accel)
    assert_row(m.h, central(value, X_SC, STATE_STEPS))
    if station.names:
        params = np.array([getattr(station, n) for n in station.names])
        steps = np.array([1e-3 if n in ("alt", "radius") else 1e-7 for n in station.names])

        def of_params(p):
            return value(X_SC, type(station)(**dict(zip(station.names, p, strict=True))))

        assert_row(m.partials["station"], central(of_params, params, steps))
    else:
        assert "station" not in m.partials


def test_geocentric_range_rate_is_radial_velocity():
    m = station_range_rate(X_SC, GeocentricStation(), ET)
    r = X_SC[:3]
    assert m.value == pytest.approx(float(r @ X_SC[3:]) / np.linalg.norm(r), rel=1e-15)
    assert station_range(X_SC, GeocentricStation(), ET).value == pytest.approx(np.linalg.norm(r), rel=1e-15)


@pytest.mark.parametrize("light_time", [False, True], ids=["geometric", "light_time"])
@pytest.mark.parametrize("station", [GOLDSTONE, GeocentricStation()], ids=["geodetic", "geocentre"])
def test_range_rate_is_the_time_derivative_of_range_along_a_two_body_trajectory(station, light_time):
    def along(dt):
        r, v = kepler_step(MU_E, X_SC[:3], X_SC[3:], dt)
        accel = -MU_E * r / np.linalg.norm(r) ** 3
        return np.concatenate((r, v)), accel

    def rng(dt):
        x, a = along(dt)
        return station_range(x, station, ET + dt, light_time=light_time, acceleration=a).value

    dt = 10.0  # fourth-order central difference: the station's Earth-rotation jerk drops out
    numeric = (8.0 * (rng(dt) - rng(-dt)) - (rng(2.0 * dt) - rng(-2.0 * dt))) / (12.0 * dt)
    x0, a0 = along(0.0)
    model = station_range_rate(x0, station, ET, light_time=light_time, acceleration=a0).value
    assert abs(model - numeric) <= 1e-9 * abs(numeric), (model, numeric)


def test_light_time_range_matches_a_solve_on_the_exact_conic():
    """c tau = |r_sc(t - tau) - r_station(t)| with r_sc from kepler_step (not the model's quadratic)."""
    r_s = station_state(GOLDSTONE.lat, GOLDSTONE.lon, GOLDSTONE.alt, ET)[:3]

    def mismatch(tau):
        r, _ = kepler_step(MU_E, X_SC[:3], X_SC[3:], -tau)
        return float(np.linalg.norm(r - r_s)) - C_LIGHT * tau

    tau = brentq(mismatch, 0.1, 2.0, xtol=1e-15)
    accel = -MU_E * X_SC[:3] / np.linalg.norm(X_SC[:3]) ** 3
    m = station_range(X_SC, GOLDSTONE, ET, light_time=True, acceleration=accel)
    assert m.value == pytest.approx(C_LIGHT * tau, abs=1e-9)
    geometric = station_range(X_SC, GOLDSTONE, ET).value
    assert abs(geometric - m.value) > 0.1  # the light-time correction is ~ v tau, here ~0.5 km


def test_visibility_is_false_below_the_elevation_mask():
    st, _ = station_state_and_jacobian(GOLDSTONE, ET)
    rot = earth_fixed_and_rate(ET)[0].T
    lat, lon = GOLDSTONE.lat, GOLDSTONE.lon
    up = rot @ np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])
    north = rot @ np.array([-math.sin(lat) * math.cos(lon), -math.sin(lat) * math.sin(lon), math.cos(lat)])
    el = math.radians(20.0)
    x = np.concatenate((st[:3] + 50000.0 * (math.cos(el) * north + math.sin(el) * up), np.zeros(3)))
    seen = visibility(x, GOLDSTONE, ET, min_elevation=math.radians(15.0))
    assert seen.visible and seen.elevation == pytest.approx(el, abs=1e-12)
    hidden = visibility(x, GOLDSTONE, ET, min_elevation=math.radians(25.0))
    assert not hidden.visible and "below the mask" in hidden.reason
    antipode = np.concatenate((-st[:3] * 10.0, np.zeros(3)))
    assert not visibility(antipode, GOLDSTONE, ET).visible
    assert visibility(antipode, GeocentricStation(), ET).visible


def test_bias_adds_to_the_value_with_unit_partial():
    plain = station_range(X_SC, GOLDSTONE, ET)
    biased = station_range(X_SC, GOLDSTONE, ET, bias=0.005)
    assert biased.value - plain.value == pytest.approx(0.005, abs=1e-10)
    flat = biased.flat()
    assert flat["bias"] == 1.0 and set(flat) == {"bias", "station.lat", "station.lon", "station.alt"}


# ---- optical -------------------------------------------------------------------------------------


def test_tarprl_element_partials_match_central_differences():
    el0 = element_vector(MOON_ELEMENTS)

    def position(p):
        return element_position_jacobian(Elements(*p[:5], mean_to_true(p[5], p[1])))[0]

    pos, jac = element_position_jacobian(MOON_ELEMENTS)
    np.testing.assert_allclose(pos, MOON, rtol=0, atol=1e-8)
    steps = np.array([1e-2, 1e-7, 1e-7, 1e-7, 1e-7, 1e-7])
    for k in range(3):
        assert_row(jac[k], central(lambda p, k=k: position(p)[k], el0, steps))


def _elements_from_vector(p):
    return Elements(*p[:5], mean_to_true(p[5], p[1]))


def _optical_cases():
    return {
        "star_planet_angle": lambda x, tgt, el=None: star_planet_angle(x, tgt, STAR, target_elements=el),
        "apparent_diameter": lambda x, tgt, el=None: apparent_diameter(x, tgt, 1737.4, target_elements=el),
        "optical_range": lambda x, tgt, el=None: optical_range(x, tgt, 1737.4, target_elements=el),
    }


@pytest.mark.parametrize("name", list(_optical_cases()))
def test_optical_partials_match_central_differences(name):
    model = _optical_cases()[name]
    m = model(X_SC, MOON, MOON_ELEMENTS)
    assert_row(m.h, central(lambda x: model(x, MOON).value, X_SC, STATE_STEPS))
    assert np.all(m.h[0, 3:] == 0.0)
    assert_row(m.partials["target_position"], central(lambda t: model(X_SC, t).value, MOON, np.full(3, 0.1)))
    el0 = element_vector(MOON_ELEMENTS)

    def of_elements(p):
        return model(X_SC, element_position_jacobian(_elements_from_vector(p))[0]).value

    steps = np.array([1e-2, 1e-7, 1e-7, 1e-7, 1e-7, 1e-7])
    assert_row(m.partials["target_elements"], central(of_elements, el0, steps))


def test_radius_partials_match_central_differences():
    beta = apparent_diameter(X_SC, MOON, 1737.4)
    numeric = central(lambda r: apparent_diameter(X_SC, MOON, r[0]).value, np.array([1737.4]),
                      np.array([0.01]))
    assert_row(beta.partials["target_radius"], numeric)
    # optical range at a fixed measured angle: r = R / sin(alpha)
    alpha = math.asin(1737.4 / np.linalg.norm(MOON - X_SC[:3]))
    numeric = central(lambda r: r[0] / math.sin(alpha), np.array([1737.4]), np.array([0.01]))
    assert_row(optical_range(X_SC, MOON, 1737.4).partials["target_radius"], numeric)


def test_star_planet_angle_is_the_angle_between_star_and_body():
    m = star_planet_angle(X_SC, MOON, STAR)
    rho = MOON - X_SC[:3]
    expected = math.atan2(np.linalg.norm(np.cross(STAR, rho)), STAR @ rho)
    assert m.value == pytest.approx(expected, abs=1e-14)


def test_optical_range_sigma_reproduces_tn_d6461_29_km():
    """TN D-6461: 10 arcsec on the Earth's semi-subtended angle gives 29 km at r ~ 61,900 km."""
    sigma = optical_range_sigma(61900.0, 6378.165, math.radians(10.0 / 3600.0))
    assert round(sigma) == 29


def test_undefined_geometry_raises_a_measurement_error():
    inside = np.concatenate((MOON + np.array([100.0, 0.0, 0.0]), np.zeros(3)))
    with pytest.raises(MeasurementGeometryError, match="inside the body"):
        apparent_diameter(inside, MOON, 1737.4)
    along = np.concatenate((MOON - 1e5 * STAR, np.zeros(3)))
    with pytest.raises(MeasurementGeometryError, match="along the line of sight"):
        star_planet_angle(along, MOON, STAR)


# ---- occultation ---------------------------------------------------------------------------------


def test_occultation_by_a_nearer_body():
    """The Moon (radius 1737.4 km, 384,400 km away) placed at a chosen separation gamma from the Earth's
    centre as seen from 20,000 km: hidden wholly, partly, or clear, by the disks' angular radii."""
    earth, observer = np.zeros(3), np.array([-20000.0, 0.0, 0.0])
    ang_o, ang_t = math.asin(6378.0 / 20000.0), math.asin(1737.4 / 384400.0)

    def moon_at(gamma):
        return observer + 384400.0 * np.array([math.cos(gamma), math.sin(gamma), 0.0])

    def seen(gamma):
        return occultation(observer, moon_at(gamma), 1737.4, {"Earth": (earth, 6378.0)}, "Moon")

    total = seen(ang_o - 2.0 * ang_t)
    assert total.occulted and total.total and total.by == "Earth" and "wholly behind Earth" in total.reason
    partial = seen(ang_o - 0.5 * ang_t)  # the centre is hidden, a sliver of the limb is not
    assert partial.occulted and not partial.total and "partly" in partial.reason
    grazing = seen(ang_o + 0.5 * ang_t)  # the centre is in view, the limb is not
    assert grazing.occulted and not grazing.total
    clear = seen(ang_o + 2.0 * ang_t)
    assert not clear.occulted and clear.by is None
    beyond = occultation(observer, earth, 6378.0, {"Moon": (moon_at(0.0), 1737.4)}, "Earth")
    assert not beyond.occulted  # the Moon is behind the Earth, not in front of it
    inside = occultation(earth, moon_at(0.0), 1737.4, {"Earth": (earth, 6378.0)}, "Moon")
    assert inside.occulted and "inside Earth" in inside.reason
