"""The lunar zero iterate (mis.stdlib.zero_iterate): the launch-plane geometry of (4.10)-(4.16), the
patched-conic solution against Kepler propagation and the hyperbola it was asked for, and the
refined injection propagated through an Earth-Moon-Sun point-mass field (DE421) to the targets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mis.interpreter.frontend import plugins
from mis.stdlib import catalog
from mis.stdlib.bodies import BODIES, soi_radius
from mis.stdlib.bplane import bplane
from mis.stdlib.conics import cartesian_to_keplerian
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.kepler import kepler_step
from mis.stdlib.timescales import to_et
from mis.stdlib.zero_iterate import (
    LaunchSite,
    LunarTargets,
    launch_right_ascension,
    lunar_zero_iterate,
    plane_normal,
    refine_lunar,
    soi_to_periapsis_time,
)

MU_E, MU_M = BODIES["Earth"].gm, BODIES["Moon"].gm
CAPE = LaunchSite(math.radians(28.5), math.radians(-80.6), math.radians(90.0), 6378.14 + 185.0)
# RAE-B: closest approach June 15, 1973, 05:15 GMT (Appendix B), 2838 km at 116.5 deg, C3 0.62
RAEB = LunarTargets(to_et("1973-06-15T05:15:00"), 2838.0, math.radians(116.5), c3=0.62)


@pytest.fixture(scope="module")
def ephemeris() -> Ephemeris:
    return Ephemeris()


@pytest.fixture(scope="module")
def zero(ephemeris):
    return lunar_zero_iterate(CAPE, RAEB, ephemeris=ephemeris, tol=1e-6)


@pytest.mark.parametrize("k", [1, -1])
def test_launch_plane_contains_the_asymptote_at_the_launch_azimuth(k):
    s = np.array([0.6, -0.7, 0.25])
    s /= np.linalg.norm(s)
    w = plane_normal(s, CAPE.latitude, math.radians(80.0), k)
    assert np.linalg.norm(w) == pytest.approx(1.0, abs=1e-14) and abs(w @ s) < 1e-14
    assert w[2] == pytest.approx(math.cos(CAPE.latitude) * math.sin(math.radians(80.0)), abs=1e-15)  # (4.10)


def test_launch_right_ascension_puts_the_site_in_the_plane_at_its_azimuth():
    s = np.array([0.6, -0.7, 0.25])
    s /= np.linalg.norm(s)
    az = math.radians(80.0)
    w = plane_normal(s, CAPE.latitude, az)
    ra = launch_right_ascension(w, CAPE.latitude, az)  # (4.16)
    lat = CAPE.latitude
    site = np.array([math.cos(lat) * math.cos(ra), math.cos(lat) * math.sin(ra), math.sin(lat)])  # (4.17)
    assert abs(site @ w) < 1e-14
    east = np.array([-math.sin(ra), math.cos(ra), 0.0])
    north = np.cross(site, east)
    motion = np.cross(w, site)  # the direction of flight at the site
    assert math.atan2(motion @ east, motion @ north) == pytest.approx(az, abs=1e-12)


def test_patched_conic_zero_iterate_meets_its_targets(zero, ephemeris):
    assert zero.converged, zero.reason
    # the injection is a perigee on the parking radius
    r, v = zero.x_injection[:3], zero.x_injection[3:]
    assert np.linalg.norm(r) == pytest.approx(CAPE.parking_radius, rel=1e-12) and abs(r @ v) < 1e-9
    # Kepler from injection reaches the SOI pierce point at t_SI (the Moon frozen there)
    moon = ephemeris.state("Moon", "Earth", zero.t_si)
    r_si, v_si = kepler_step(MU_E, r, v, zero.t_si - zero.t_injection)
    assert np.linalg.norm(r_si - moon[:3] - zero.x_si_moon[:3]) < 1e-6
    assert np.linalg.norm(v_si - moon[3:] - zero.x_si_moon[3:]) < 1e-9
    # the Moon-relative hyperbola is the one asked for
    el = cartesian_to_keplerian(zero.x_si_moon, MU_M)
    assert el.a == pytest.approx(-MU_M / 0.62, abs=1e-5)
    assert el.rp == pytest.approx(2838.0, abs=1e-5)
    h = np.cross(zero.x_si_moon[:3], zero.x_si_moon[3:])
    assert math.acos(h @ zero.lunar_pole / np.linalg.norm(h)) == pytest.approx(math.radians(116.5), abs=1e-9)
    t_peri = bplane(zero.x_si_moon, MU_M, zero.lunar_pole).t_periapsis
    assert zero.t_si + t_peri == pytest.approx(RAEB.t_ca, abs=1e-6)  # (4.21)-(4.22)
    dt = soi_to_periapsis_time(MU_M, -MU_M / 0.62, 2838.0, soi_radius("Moon"))
    assert zero.t_si == pytest.approx(RAEB.t_ca - dt, abs=1e-6)
    assert np.linalg.norm(zero.x_si_moon[:3]) == pytest.approx(soi_radius("Moon"), rel=1e-14)
    # a translunar injection: ~10.9 km/s, some 4 days out
    assert 10.8 < np.linalg.norm(v) < 11.0 and 3.0 < (RAEB.t_ca - zero.t_injection) / 86400.0 < 5.0


def test_launch_time_puts_the_site_under_the_plane(zero):
    from mis.stdlib.frames import gmst_1982
    assert 0.0 <= zero.coast < 86400.0
    gmst, _ = gmst_1982(zero.launch_time)
    assert math.remainder(gmst + CAPE.longitude - zero.launch_ra, 2 * math.pi) == pytest.approx(0.0, abs=1e-7)


def test_an_azimuth_that_cannot_reach_the_moon_is_reported(ephemeris):
    equator = LaunchSite(math.radians(2.0), 0.0, math.radians(90.0), 6563.0)
    moon = ephemeris.state("Moon", "Earth", RAEB.t_ca)[:3]
    assert abs(math.degrees(math.asin(moon[2] / np.linalg.norm(moon)))) > 5.0  # (4.13) must fail
    res = lunar_zero_iterate(equator, RAEB, ephemeris=ephemeris)
    assert not res.converged and "(4.13)" in res.reason


def test_refined_injection_meets_the_targets_in_nbody(zero, ephemeris):
    params = plugins.params_model("propagator", "nbody")
    model = params(plugin="nbody", center="Earth", bodies=("Earth", "Moon", "Sun"), rtol=1e-11, atol=1e-11)
    prop = catalog.load(catalog.spec("propagator", "nbody"))(model, Environment(ephemeris))
    ref = refine_lunar(zero, prop, ephemeris=ephemeris)
    assert ref.aim.converged and ref.result.converged, (ref.aim.reason, ref.result.reason)
    first = ref.aim.history[0]
    assert abs(first[0]) > 1000.0  # s: the patched conic alone arrives far off the time ...
    assert abs(first[3]) > 100.0  # km: ... and the energy; the refinement is doing real work
    v = ref.arrival.values
    assert ref.arrival.stop == "ca"
    assert v["t_ca"] == pytest.approx(RAEB.t_ca, abs=0.5)
    assert v["r_ca"] == pytest.approx(2838.0, abs=0.1)
    assert v["inclination"] == pytest.approx(math.radians(116.5), abs=1e-5)
    assert v["a_ca"] == pytest.approx(-MU_M / 0.62, abs=0.2)
    # RAE-B's June 1973 analyses flew 110 h from launch (injection at +15 min) at C3 0.62 (raeb-maestro §4.1)
    assert 105.0 < (RAEB.t_ca - ref.t_injection) / 3600.0 < 115.0
    # flown again from the refined injection, independently of the targeter's bookkeeping
    events_arc = prop.propagate(ref.t_injection, ref.x_injection, RAEB.t_ca + 3600.0)
    ts = np.linspace(RAEB.t_ca - 60.0, RAEB.t_ca + 60.0, 2401)
    dist = [np.linalg.norm(events_arc.state(t)[:3] - ephemeris.state("Moon", "Earth", t)[:3]) for t in ts]
    assert min(dist) == pytest.approx(2838.0, abs=0.1)
    assert ts[int(np.argmin(dist))] == pytest.approx(RAEB.t_ca, abs=0.1)
