"""The compiled n-body propagator (mis.stdlib.propagators.nbody) against the two-body analytic
solution, conservation laws (energy; the Jacobi constant of a circular restricted problem made
with a synthetic ephemeris), finite differences (STM, GM partials), an independent scipy +
jplephem integration of the translunar coast, jplephem's own ephemeris, the analytic J2 nodal
regression and the cannonball radiation-pressure formula; and its guards."""

from __future__ import annotations

import math
from importlib.resources import files
from types import SimpleNamespace

import numpy as np
import pytest
from jplephem.spk import SPK
from scipy.integrate import solve_ivp

from mis.stdlib import frames
from mis.stdlib.bodies import BODIES
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris, EphemerisRangeError, Segment
from mis.stdlib.kepler import kepler_step
from mis.stdlib.propagators.base import EventSpec, PropagationError
from mis.stdlib.propagators.nbody import NBodyPropagator
from mis.stdlib.timescales import to_et

MU_E, MU_M, MU_S = BODIES["Earth"].gm, BODIES["Moon"].gm, BODIES["Sun"].gm
DAY = 86400.0
ET0 = to_et("2026-03-01T00:00:00")  # scenarios/translunar_coast.mis
X_TLI = np.array([6182.037261, -2068.183615, -880.406631, 1.889645198, 9.446122846, 5.170167732])


def params(**kw) -> SimpleNamespace:
    base = dict(center="Earth", bodies=("Earth", "Moon", "Sun"), zonal=(), srp=False, srp_area=1e-6,
                srp_cr=1.3, srp_mass=1000.0, rtol=1e-12, atol=1e-12, max_step=DAY, max_steps=1_000_000,
                wall_time=600.0)
    base.update(kw)
    return SimpleNamespace(**base)


@pytest.fixture(scope="module")
def env() -> Environment:
    return Environment(Ephemeris())


@pytest.fixture(scope="module")
def kernel():
    k = SPK.open(str(files("skyfield_data").joinpath("data/de421.bsp")))
    yield k
    k.close()


def elements_state(a, e, inc, raan, argp, f, mu=MU_E) -> np.ndarray:
    p = a * (1.0 - e * e)
    r = p / (1.0 + e * math.cos(f))
    rp = np.array([r * math.cos(f), r * math.sin(f), 0.0])
    vp = math.sqrt(mu / p) * np.array([-math.sin(f), e + math.cos(f), 0.0])
    m = frames.r3(-raan) @ frames.r1(-inc) @ frames.r3(-argp)  # perifocal -> inertial
    return np.concatenate((m @ rp, m @ vp))


# ---- two-body truth --------------------------------------------------------------------------------


def test_one_body_matches_the_kepler_solution_to_1_mm_after_10_days(env):
    prop = NBodyPropagator(params(bodies=("Earth",), rtol=1e-13, atol=1e-13), env)
    x0 = elements_state(42164.0, 0.1, 0.9, 0.3, 1.2, 0.4)  # 10 revolutions
    arc = prop.propagate(ET0, x0, ET0 + 10 * DAY)
    r, v = kepler_step(MU_E, x0[:3], x0[3:], 10 * DAY)
    assert np.linalg.norm(arc.x1[:3] - r) < 1e-6  # km
    assert np.linalg.norm(arc.x1[3:] - v) < 1e-9


def test_energy_is_conserved_with_one_body_to_the_tolerance(env):
    prop = NBodyPropagator(params(bodies=("Earth",)), env)
    x0 = elements_state(12000.0, 0.3, 0.5, 0.0, 0.0, 0.0)
    arc = prop.propagate(ET0, x0, ET0 + 5 * DAY)  # 30 revolutions
    _, xs = arc.sample(600.0)
    energy = 0.5 * np.sum(xs[:, 3:] ** 2, axis=1) - MU_E / np.linalg.norm(xs[:, :3], axis=1)
    drift = np.max(np.abs(energy / energy[0] - 1.0))
    assert 0.0 < drift < 100 * 1e-12  # a few rtol per revolution


def _circular_moon(et0: float, days: int, a: float = 384400.0) -> tuple[Ephemeris, float]:
    """A test ephemeris: the Moon on a circle of radius a about the Earth in the ICRF xy plane,
    Chebyshev records of one day fitted here; the Earth at the Earth-Moon barycentre's origin."""
    n_rate = math.sqrt((MU_E + MU_M) / a**3)
    init, intlen, ncoef = et0 - DAY, DAY, 20
    nodes = np.cos(np.pi * (np.arange(ncoef) + 0.5) / ncoef)
    fit = (2.0 / ncoef) * np.cos(np.pi * np.outer(np.arange(ncoef), np.arange(ncoef) + 0.5) / ncoef)
    fit[0] *= 0.5
    records = days + 2
    coef = np.zeros((records, 3, ncoef))
    for i in range(records):
        theta = n_rate * (init + (i + 0.5 * (nodes + 1.0)) * intlen - et0)
        coef[i, 0] = fit @ (a * np.cos(theta))
        coef[i, 1] = fit @ (a * np.sin(theta))
    segments = {(3, 301): Segment(init, intlen, coef),
                (3, 399): Segment(init, intlen, np.zeros((records, 3, 2)))}
    return Ephemeris.from_segments(segments, init, init + records * intlen), n_rate


def test_jacobi_constant_is_conserved_in_a_circular_restricted_three_body_problem():
    eph, n_rate = _circular_moon(ET0, 12)
    prop = NBodyPropagator(params(bodies=("Earth", "Moon")), Environment(eph))
    # a Hohmann-like transfer, slightly out of the Moon's plane, that flies by the Moon at ~6400 km
    r_p, r_a = 6700.0, 384400.0
    angle = 4 * DAY * n_rate - math.pi
    v_p = math.sqrt(2.0 * MU_E * r_a / (r_p * (r_p + r_a)))
    x0 = np.array([r_p * math.cos(angle), r_p * math.sin(angle), 0.0,
                   -v_p * math.sin(angle), v_p * math.cos(angle), 0.15])
    arc = prop.propagate(ET0, x0, ET0 + 10 * DAY)
    assert arc.stopped_by is None
    omega = np.array([0.0, 0.0, n_rate])
    ts, xs = arc.sample(1800.0)
    jacobi = []
    for t, x in zip(ts, xs, strict=True):
        moon = prop.body_state("Moon", t)
        bary = MU_M / (MU_E + MU_M) * moon  # the barycentre relative to the Earth
        rho, rho_dot = x[:3] - bary[:3], x[3:] - bary[3:]  # barycentric, inertial
        u = MU_E / np.linalg.norm(x[:3]) + MU_M / np.linalg.norm(x[:3] - moon[:3])
        jacobi.append(2.0 * u - rho_dot @ rho_dot + 2.0 * omega @ np.cross(rho, rho_dot))
    jacobi = np.array(jacobi)
    distance_to_moon = min(np.linalg.norm(x[:3] - prop.body_state("Moon", t)[:3])
                           for t, x in zip(ts, xs, strict=True))
    assert distance_to_moon < 10000.0  # a close lunar flyby
    assert np.max(np.abs(jacobi / jacobi[0] - 1.0)) < 1e-10


# ---- partials ----------------------------------------------------------------------------------------


def _central_differences(propagate, x0: np.ndarray, steps: np.ndarray) -> np.ndarray:
    cols = []
    for j, h in enumerate(steps):
        dx = np.zeros(6)
        dx[j] = h
        cols.append((propagate(x0 + dx) - propagate(x0 - dx)) / (2.0 * h))
    return np.array(cols).T


STEPS = np.array([1e-1, 1e-1, 1e-1, 1e-4, 1e-4, 1e-4])


@pytest.mark.parametrize("case", ["translunar", "leo_zonal_srp"])
def test_stm_matches_central_finite_differences(env, case):
    if case == "translunar":
        prop = NBodyPropagator(params(rtol=1e-13, atol=1e-13), env)
        x0, dt = X_TLI, 2 * DAY
    else:
        prop = NBodyPropagator(params(zonal=("Earth", "Moon"), srp=True, srp_area=20e-6, srp_mass=100.0,
                                      rtol=1e-13, atol=1e-13), env)
        x0, dt = elements_state(6900.0, 0.01, 1.0, 0.5, 0.2, 0.0), 0.25 * DAY
    arc = prop.propagate(ET0, x0, ET0 + dt, stm=True)
    fd = _central_differences(lambda x: prop.propagate(ET0, x, ET0 + dt).x1, x0, STEPS)
    rel = np.abs(arc.stm - fd) / np.linalg.norm(fd, axis=0)  # per column
    assert rel.max() < 1e-6


def test_gm_partials_match_central_finite_differences(env):
    bodies = ("Earth", "Moon", "Sun")
    prop = NBodyPropagator(params(rtol=1e-13, atol=1e-13), env)
    dt = 2 * DAY
    arc = prop.propagate(ET0, X_TLI, ET0 + dt, gm_partials=bodies)
    assert arc.theta.shape == (6, 3) and arc.theta_names == bodies
    for p, body in enumerate(bodies):
        h = {"Earth": 1e-6, "Moon": 1e-4, "Sun": 1e-4}[body] * BODIES[body].gm  # above the integration noise
        finals = []
        for sign in (1.0, -1.0):
            shifted = Environment(env.ephemeris, gm_values={body: BODIES[body].gm + sign * h})
            shifted_prop = NBodyPropagator(params(rtol=1e-13, atol=1e-13), shifted)
            finals.append(shifted_prop.propagate(ET0, X_TLI, ET0 + dt).x1)
        fd = (finals[0] - finals[1]) / (2.0 * h)
        assert np.linalg.norm(arc.theta[:, p] - fd) < 1e-6 * np.linalg.norm(fd), body


# ---- against an independent integration ---------------------------------------------------------------


def _jplephem_reference(kernel, x0: np.ndarray, t0: float, t1: float, events=None):
    """Earth-centred point masses of the Earth, Moon and Sun, positions straight from jplephem."""

    def positions(t):
        d = t / DAY
        earth = kernel[3, 399].compute(2451545.0, d)
        moon = kernel[3, 301].compute(2451545.0, d) - earth
        sun = kernel[0, 10].compute(2451545.0, d) - kernel[0, 3].compute(2451545.0, d) - earth
        return moon, sun

    def rhs(t, y):
        r = y[:3]
        moon, sun = positions(t)
        a = -MU_E * r / np.linalg.norm(r) ** 3
        for mu, rb in ((MU_M, moon), (MU_S, sun)):
            a = a + mu * ((rb - r) / np.linalg.norm(rb - r) ** 3 - rb / np.linalg.norm(rb) ** 3)
        return np.concatenate((y[3:], a))

    return solve_ivp(rhs, (t0, t1), x0, method="DOP853", rtol=1e-13, atol=1e-13, dense_output=True,
                     events=events)


@pytest.fixture(scope="module")
def reference(kernel):
    return _jplephem_reference(kernel, X_TLI, ET0, ET0 + 3 * DAY)


def test_translunar_coast_matches_an_independent_scipy_jplephem_integration_within_10_m(env, reference):
    arc = NBodyPropagator(params(), env).propagate(ET0, X_TLI, ET0 + 3 * DAY)
    assert np.linalg.norm(arc.x1[:3] - reference.y[:3, -1]) < 0.010  # km
    for t in np.linspace(ET0 + 3600.0, ET0 + 3 * DAY - 3600.0, 9):  # and the dense output in between
        assert np.linalg.norm(arc.state(t)[:3] - reference.sol(t)[:3]) < 0.010


def test_dense_output_matches_a_propagation_that_ends_at_the_same_epoch_within_1_mm(env):
    prop = NBodyPropagator(params(), env)
    arc = prop.propagate(ET0, X_TLI, ET0 + 3 * DAY)
    for t in np.linspace(ET0 + 100.0, ET0 + 3 * DAY - 100.0, 13):
        direct = prop.propagate(ET0, X_TLI, t).x1
        assert np.linalg.norm(arc.state(t)[:3] - direct[:3]) < 1e-6
        assert np.linalg.norm(arc.state(t)[3:] - direct[3:]) < 1e-9


def test_ephemeris_positions_of_moon_and_sun_match_jplephem_within_1_m(env, kernel):
    prop = NBodyPropagator(params(), env)
    ets = np.concatenate((np.linspace(env.ephemeris.et_min + 1.0, env.ephemeris.et_max - 1.0, 400),
                          ET0 + np.linspace(0.0, 30 * DAY, 200)))
    worst = 0.0
    for et in ets:
        d = et / DAY
        earth = kernel[3, 399].compute(2451545.0, d)
        moon = kernel[3, 301].compute(2451545.0, d) - earth
        sun = kernel[0, 10].compute(2451545.0, d) - kernel[0, 3].compute(2451545.0, d) - earth
        forces = prop.body_positions(et)  # as the right-hand side sees them; events use body_state
        worst = max(worst, np.linalg.norm(prop.body_state("Moon", et)[:3] - moon),
                    np.linalg.norm(forces[0] - moon), np.linalg.norm(prop.body_state("Sun", et)[:3] - sun),
                    np.linalg.norm(forces[1] - sun))
    assert worst < 1e-3  # km


def test_periapsis_of_the_moon_is_located_within_1_ms_of_the_reference(env, kernel):
    prop = NBodyPropagator(params(), env)
    arc = prop.propagate(ET0, X_TLI, ET0 + 4 * DAY, events=[EventSpec("periapsis", "Moon", terminal=True)])
    assert arc.stopped_by is not None and arc.stopped_by.spec.kind == "periapsis"

    def moon_rdot(t, y):
        d = t / DAY
        moon = kernel[3, 301].compute_and_differentiate(2451545.0, d)
        earth = kernel[3, 399].compute_and_differentiate(2451545.0, d)
        rel = y[:3] - (moon[0] - earth[0])
        return rel @ (y[3:] - (moon[1] - earth[1]) / DAY)

    moon_rdot.direction = 1.0
    ref = _jplephem_reference(kernel, X_TLI, ET0, ET0 + 4 * DAY, events=[moon_rdot])
    t_ref = ref.t_events[0][0]
    assert abs(arc.t1 - t_ref) < 1e-3
    assert 3000.0 < np.linalg.norm(arc.x1[:3] - prop.body_state("Moon", arc.t1)[:3]) < 5000.0


# ---- ensembles -----------------------------------------------------------------------------------------


def test_propagate_many_equals_sequential_propagate_to_1e_9_km(env):
    prop = NBodyPropagator(params(), env)
    rng = np.random.default_rng(7)
    x0s = X_TLI + rng.normal(size=(16, 6)) * np.array([0.1, 0.1, 0.1, 1e-5, 1e-5, 1e-5])
    x1s = prop.propagate_many(ET0, x0s, ET0 + 3 * DAY)
    for x0, x1 in zip(x0s, x1s, strict=True):
        assert np.max(np.abs(prop.propagate(ET0, x0, ET0 + 3 * DAY).x1 - x1)) < 1e-9


def test_propagate_many_reports_members_that_hit_the_earth(env):
    prop = NBodyPropagator(params(), env)
    down = X_TLI.copy()
    down[3:] = -0.5 * down[:3] / np.linalg.norm(down[:3])  # falling straight down
    x1s, codes = prop.propagate_many(ET0, np.array([X_TLI, down]), ET0 + DAY, status=True)
    assert codes[0] == 0 and codes[1] != 0 and np.all(np.isnan(x1s[1])) and np.all(np.isfinite(x1s[0]))
    with pytest.raises(PropagationError, match="1 of 2 members"):
        prop.propagate_many(ET0, np.array([X_TLI, down]), ET0 + DAY)


# ---- perturbations ---------------------------------------------------------------------------------------


def test_j2_nodal_regression_matches_the_analytic_secular_rate_within_1_percent(env):
    prop = NBodyPropagator(params(bodies=("Earth",), zonal=("Earth",)), env)
    pole = frames.pole("Earth", ET0)
    equatorial = frames.body_equatorial("Earth", ET0)  # ICRF -> the IAU Earth equator
    a, e, inc = 7000.0, 0.001, math.radians(50.0)
    x0 = np.concatenate([equatorial.T @ v for v in np.split(elements_state(a, e, inc, 0.3, 0.0, 0.0), 2)])
    dt = 5 * DAY

    def raan(x):
        h = equatorial @ np.cross(x[:3], x[3:])
        return math.atan2(h[0], -h[1])

    arc = prop.propagate(ET0, x0, ET0 + dt)
    drift = (raan(arc.x1) - raan(x0) + math.pi) % (2 * math.pi) - math.pi
    p = a * (1.0 - e * e)
    n_rate = math.sqrt(MU_E / a**3)
    rate = -1.5 * n_rate * BODIES["Earth"].j2 * (BODIES["Earth"].radius / p) ** 2 * math.cos(inc)
    assert abs(drift / (rate * dt) - 1.0) < 0.01
    assert abs(pole @ np.array([0.0, 0.0, 1.0]) - 1.0) < 1e-4  # (the IAU pole is near the ICRF z axis)


def test_srp_acceleration_at_1_au_is_p_cr_area_over_mass(env):
    area, cr, mass = 12e-6, 1.4, 350.0  # km^2 (12 m^2), -, kg
    weak_sun = Environment(env.ephemeris, gm_values={"Sun": 1.0})  # so that on - off does not cancel
    on = NBodyPropagator(params(center="Sun", bodies=("Sun",), srp=True, srp_area=area, srp_cr=cr,
                                srp_mass=mass), weak_sun)
    off = NBodyPropagator(params(center="Sun", bodies=("Sun",)), weak_sun)
    r = 149597870.7 * np.array([0.6, -0.8, 0.0])  # 1 AU
    a_srp = on.acceleration(ET0, r) - off.acceleration(ET0, r)
    expected = 4.56e-6 * cr * (area * 1e6) / mass / 1e3  # N/m^2 m^2 / kg = m/s^2 -> km/s^2
    assert abs(np.linalg.norm(a_srp) / expected - 1.0) < 1e-12
    assert np.allclose(a_srp / np.linalg.norm(a_srp), r / np.linalg.norm(r), atol=1e-15)  # away from the Sun


# ---- events, directions, guards ------------------------------------------------------------------------


def test_every_equator_crossing_of_a_ten_day_low_orbit_is_located(env):
    prop = NBodyPropagator(params(bodies=("Earth",)), env)
    a = 6800.0
    x0 = elements_state(a, 0.001, 0.9, 0.0, 0.0, 0.3)
    dt = 10 * DAY
    arc = prop.propagate(ET0, x0, ET0 + dt, events=[EventSpec("node", "Earth")])
    revolutions = dt / (2 * math.pi * math.sqrt(a**3 / MU_E))
    assert abs(len(arc.events) - 2 * revolutions) <= 1.0  # > 300 hits: the hit buffers refill
    assert all(abs(h.state[2]) < 1e-5 for h in arc.events)  # km: 1e-6 s at 7.5 km/s
    assert np.all(np.diff([h.et for h in arc.events]) > 0.0)


def test_an_arc_aimed_at_the_moon_stops_at_its_surface(env):
    prop = NBodyPropagator(params(), env)
    moon = prop.body_state("Moon", ET0 + 2 * DAY)
    x0 = np.concatenate([moon[:3] + np.array([20000.0, 0.0, 0.0]), moon[3:] + np.array([-1.5, 0.0, 0.0])])
    arc = prop.propagate(ET0 + 2 * DAY, x0, ET0 + 3 * DAY)
    assert arc.stopped_by is not None and arc.stopped_by.spec == EventSpec("impact", "Moon", terminal=True)
    distance = np.linalg.norm(arc.x1[:3] - prop.body_state("Moon", arc.t1)[:3])
    assert abs(distance - BODIES["Moon"].radius) < 1e-6


def test_backward_propagation_returns_to_the_initial_state(env):
    prop = NBodyPropagator(params(), env)
    forward = prop.propagate(ET0, X_TLI, ET0 + 2 * DAY)
    back = prop.propagate(forward.t1, forward.x1, ET0)
    assert np.linalg.norm(back.x1[:3] - X_TLI[:3]) < 1e-5
    assert np.linalg.norm(back.state(ET0 + DAY)[:3] - forward.state(ET0 + DAY)[:3]) < 1e-5


def test_an_arc_shorter_than_the_time_resolution_is_one_step_of_it(env):
    prop = NBodyPropagator(params(), env)
    t1 = ET0 + 1e-7  # one unit in the last place of ET0 (1.2e-7 s)
    arc = prop.propagate(ET0, X_TLI, t1, stm=True)
    assert arc.t1 == t1 and arc.steps == 1
    assert np.allclose(arc.x1[:3], X_TLI[:3] + (t1 - ET0) * X_TLI[3:], rtol=0.0, atol=1e-12)
    assert np.allclose(arc.stm, np.eye(6), rtol=0.0, atol=1e-6)


def test_step_count_guard_raises_with_the_epoch_reached(env):
    prop = NBodyPropagator(params(max_steps=20), env)
    with pytest.raises(PropagationError, match="step-count guard") as err:
        prop.propagate(ET0, X_TLI, ET0 + 3 * DAY)
    assert ET0 < err.value.et < ET0 + 3 * DAY


def test_wall_time_guard_raises_with_the_epoch_reached(env):
    prop = NBodyPropagator(params(bodies=("Earth",), wall_time=1e-9), env)
    leo = elements_state(6800.0, 0.001, 0.9, 0.0, 0.0, 0.0)
    with pytest.raises(PropagationError, match="wall-time guard") as err:
        prop.propagate(ET0, leo, ET0 + 30 * DAY)
    assert ET0 < err.value.et < ET0 + 30 * DAY


def test_an_epoch_outside_de421_raises_ephemeris_range_error(env):
    prop = NBodyPropagator(params(), env)
    with pytest.raises(EphemerisRangeError):
        prop.propagate(ET0, X_TLI, env.ephemeris.et_max + DAY)
    with pytest.raises(EphemerisRangeError):
        prop.propagate_many(env.ephemeris.et_min - DAY, X_TLI[None, :], ET0)


def test_a_start_inside_the_earth_raises(env):
    with pytest.raises(PropagationError, match="inside Earth"):
        NBodyPropagator(params(), env).propagate(ET0, X_TLI * 0.5, ET0 + DAY)


def test_zonal_harmonics_of_a_body_that_does_not_attract_are_reported_when_propagating(env):
    prop = NBodyPropagator(params(bodies=("Earth", "Sun"), zonal=("Moon",)), env)
    with pytest.raises(PropagationError, match="zonal harmonics of Moon need Moon among the bodies") as err:
        prop.propagate(ET0, X_TLI, ET0 + DAY)
    assert err.value.et == ET0


def test_the_radiation_pressure_coefficient_is_a_dynamic_parameter_of_the_environment(env):
    """Environment.shifted({"srp.cr": δ}) moves the propagator's Cr: the central difference
    d r(t)/d Cr over 2 h at 1 AU from a weak Sun equals the closed form ½ (a_srp / Cr) t² (the
    acceleration is constant over the arc), the validation of od's and the filter's Θ
    column of `srp.cr` (to 1e-3: the integrator's noise at 1.5e8 km)."""
    area, cr, mass, dt, d = 12e-6, 1.3, 350.0, 7200.0, 0.05  # covariance.difference_step's
    weak_sun = Environment(env.ephemeris, gm_values={"Sun": 1.0})
    p = params(center="Sun", bodies=("Sun",), srp=True, srp_area=area, srp_cr=cr, srp_mass=mass)
    x0 = np.concatenate((149597870.7 * np.array([0.6, -0.8, 0.0]), np.zeros(3)))
    plus = NBodyPropagator(p, weak_sun.shifted({"srp.cr": d})).propagate(ET0, x0, ET0 + dt).x1
    minus = NBodyPropagator(p, weak_sun.shifted({"srp.cr": -d})).propagate(ET0, x0, ET0 + dt).x1
    theta = (plus - minus) / (2 * d)
    per_cr = 4.56e-6 * (area * 1e6) / mass / 1e3 * x0[:3] / np.linalg.norm(x0[:3])  # km/s^2 per unit Cr
    assert np.allclose(theta[:3], 0.5 * per_cr * dt**2, rtol=1e-3, atol=1e-12)  # 1.5e8 km at rtol 1e-12
    assert np.allclose(theta[3:], per_cr * dt, rtol=1e-3, atol=1e-15)
    assert weak_sun.shifted({"srp.cr": d}).shifted({"srp.cr": d}).srp_cr_delta == pytest.approx(2 * d)
