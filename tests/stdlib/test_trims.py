"""Trims (mis.stdlib.trims): Hohmann and plane-change dv against closed forms and vis-viva, Sun's
corrected two-impulse method against a brute-force two-parameter optimisation and against Kepler
propagation of its own impulses, and the targeted trim in an n-body field."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from mis.interpreter.frontend import plugins
from mis.stdlib import catalog
from mis.stdlib.conics import Elements, cartesian_to_keplerian, keplerian_to_cartesian
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.frames import body_equatorial
from mis.stdlib.kepler import kepler_step
from mis.stdlib.propagators.conic import ConicPropagator
from mis.stdlib.trims import (
    hohmann_dv,
    orbit_to_reference,
    plane_change_dv,
    plane_change_velocity,
    sun_transfer,
    sun_transfer_best,
    targeted_circular_trim,
    trim_cost,
)

MU = 4902.800076
R_D, I_D = 2838.0, math.radians(116.5)


def vis_viva(r: float, a: float) -> float:
    return math.sqrt(MU * (2.0 / r - 1.0 / a))


def ellipse_state(a=3500.0, e=0.2, i=120.0, raan=0.4, argp=0.7, nu=1.1) -> np.ndarray:
    return keplerian_to_cartesian(Elements(a, e, math.radians(i), raan, argp, nu), MU)


# ---- MAESTRO's trim model ---------------------------------------------------------------------


def test_hohmann_between_circles_matches_the_closed_form():
    r1, r2 = 3500.0, 2838.0
    dv1, dv2, case = hohmann_dv(MU, r1, r1, r2)
    closed = (math.sqrt(MU / r1) * (1 - math.sqrt(2 * r2 / (r1 + r2)))
              + math.sqrt(MU / r2) * (math.sqrt(2 * r1 / (r1 + r2)) - 1))
    assert case == 1 and dv1 + dv2 == pytest.approx(closed, rel=1e-14)


@pytest.mark.parametrize(("r_p", "r_a"), [(2500.0, 3800.0), (2000.0, 2700.0)])
def test_hohmann_from_an_ellipse_matches_vis_viva(r_p, r_a):
    dv1, dv2, case = hohmann_dv(MU, r_p, r_a, R_D)
    a0 = 0.5 * (r_p + r_a)
    if r_a > R_D:  # case 1: at apoapsis, lower the opposite apsis to r_d
        a1 = 0.5 * (r_a + R_D)
        expect = (abs(vis_viva(r_a, a1) - vis_viva(r_a, a0)), abs(math.sqrt(MU / R_D) - vis_viva(R_D, a1)))
    else:  # case 2: at periapsis, raise the opposite apsis to r_d
        a1 = 0.5 * (r_p + R_D)
        expect = (abs(vis_viva(r_p, a1) - vis_viva(r_p, a0)), abs(math.sqrt(MU / R_D) - vis_viva(R_D, a1)))
    assert case == (1 if r_a > R_D else 2)
    assert (dv1, dv2) == pytest.approx(expect, rel=1e-13)


def test_plane_change_is_2_v_sin_half_angle_and_maestros_22_94_m_s_per_degree():
    v = math.sqrt(MU / R_D)
    dv = plane_change_dv(R_D * v, R_D, math.radians(10.0))  # a circle: h = r v at every node
    assert dv == pytest.approx(2 * v * math.sin(math.radians(5.0)), rel=1e-14)
    per_degree = plane_change_dv(R_D * v, R_D, math.radians(1e-3)) / 1e-3
    assert per_degree * 1000.0 == pytest.approx(22.94, abs=0.005)  # m/s per degree (raeb-maestro §2.7)


def test_plane_change_velocity_turns_the_plane_by_di_about_the_node():
    r_node, v_minus = np.array([2900.0, 0.0, 0.0]), np.array([0.3, 1.2, 0.4])
    v_plus = plane_change_velocity(r_node, v_minus, 0.2)
    assert np.linalg.norm(v_plus) == pytest.approx(np.linalg.norm(v_minus), rel=1e-15)
    h0, h1 = np.cross(r_node, v_minus), np.cross(r_node, v_plus)
    assert math.acos(h0 @ h1 / (np.linalg.norm(h0) * np.linalg.norm(h1))) == pytest.approx(0.2, rel=1e-12)
    dv = plane_change_dv(float(np.linalg.norm(h0)), float(np.linalg.norm(r_node)), 0.2)
    assert np.linalg.norm(v_plus - v_minus) == pytest.approx(dv, rel=1e-12)


def test_trim_of_a_circle_at_the_right_radius_is_the_plane_change_alone():
    x = keplerian_to_cartesian(Elements(R_D, 0.0, math.radians(120.0), 0.3, 0.0, 1.0), MU)
    cost = trim_cost(MU, x, R_D, I_D, m0=300.0, isp=226.0)
    assert cost.dv1 == pytest.approx(0.0, abs=1e-12) and cost.dv2 == pytest.approx(0.0, abs=1e-12)
    assert cost.dv3 == pytest.approx(2 * math.sqrt(MU / R_D) * math.sin(math.radians(3.5) / 2), rel=1e-12)
    assert cost.fuel == pytest.approx(300.0 * (1 - math.exp(-cost.total / (9.80665e-3 * 226.0))), rel=1e-12)


def test_plane_change_is_made_at_the_larger_radius_node():
    x = ellipse_state(argp=0.0)  # periapsis at the ascending node: the descending node is at apoapsis
    cost = trim_cost(MU, x, R_D, I_D)
    r_a = 3500.0 * 1.2  # case 1: the intermediate orbit has apsides r_d and r_a
    assert cost.case == 1 and cost.r_node == pytest.approx(r_a, rel=1e-12)
    h_i = math.sqrt(MU * 2 * r_a * R_D / (r_a + R_D))
    assert cost.dv3 == pytest.approx(2 * math.sin(abs(cost.delta_i) / 2) * h_i / r_a, rel=1e-12)


# ---- Sun's two-impulse method -----------------------------------------------------------------


def _brute_force_sun(x: np.ndarray, h_d: np.ndarray) -> float:
    """min over (omega1, v_rT1) of |dV1| + |dV2| for a 180 deg transfer from x to the circle R_D in
    the plane h_d, built from vectors (no use of Sun's formulae)."""
    r1 = np.linalg.norm(x[:3])
    r_hat = x[:3] / r1
    h_hat = np.cross(x[:3], x[3:]) / np.linalg.norm(np.cross(x[:3], x[3:]))
    t_hat = np.cross(h_hat, r_hat)
    p = 2 * r1 * R_D / (r1 + R_D)
    v_final = -math.sqrt(MU / R_D) * np.cross(h_d, r_hat)

    def total(z):
        w1, v_r = z
        t_tr = math.cos(w1) * t_hat + math.sin(w1) * h_hat
        v1 = v_r * r_hat + math.sqrt(MU * p) / r1 * t_tr
        v2 = v_r * r_hat - math.sqrt(MU * p) / R_D * t_tr  # the antipodal point of the same conic
        return float(np.linalg.norm(v1 - x[3:]) + np.linalg.norm(v_final - v2))

    options = {"xatol": 1e-13, "fatol": 1e-15, "maxiter": 20000}
    best = min((minimize(total, z0, method="Nelder-Mead", options=options)
                for z0 in ([0.0, 0.0], [0.1, 0.05], [-0.1, -0.05])), key=lambda r: r.fun)
    return float(best.fun)


@pytest.mark.parametrize("nu", [0.4, 1.1, 2.5, 4.0])
def test_sun_method_matches_brute_force_two_parameter_optimisation(nu):
    x = ellipse_state(nu=nu)
    sun = sun_transfer(MU, x, R_D, I_D)
    assert sun.dv == pytest.approx(_brute_force_sun(x, sun.h_desired), abs=1e-11)


def test_sun_impulses_fly_to_the_desired_circle():
    x = ellipse_state()
    sun = sun_transfer(MU, x, R_D, I_D)
    r, v = kepler_step(MU, sun.x1[:3], sun.x1[3:], sun.tof)
    assert np.allclose(r, sun.x2[:3], rtol=0, atol=1e-7)
    final = cartesian_to_keplerian(np.concatenate([r, v + sun.dv2_vec]), MU)
    assert final.e < 1e-11 and final.a == pytest.approx(R_D, rel=1e-11)
    assert final.i == pytest.approx(I_D, abs=1e-11)
    assert np.linalg.norm(sun.dv1_vec) == pytest.approx(sun.dv1, rel=1e-12)  # step 6, corrected split
    assert np.linalg.norm(sun.dv2_vec) == pytest.approx(sun.dv2, rel=1e-10)


def test_sun_radial_speed_and_plane_angles_follow_the_corrected_equations():
    x = ellipse_state()
    sun = sun_transfer(MU, x, R_D, I_D)
    v_r1 = float(x[:3] @ x[3:]) / np.linalg.norm(x[:3])
    assert sun.v_rt1 == pytest.approx(v_r1 * sun.dv2 / (sun.dv1 + sun.dv2), rel=1e-12)  # step 8, (10)
    assert sun.omega1 + sun.omega2 == pytest.approx(sun.sigma, abs=1e-15)  # (13)
    # (12) without its minus sign, in the digest's normalisation
    n = sun.n
    r1 = np.linalg.norm(x[:3])
    v_t1 = float(np.linalg.norm(np.cross(x[:3], x[3:]))) / r1 / math.sqrt(MU / r1)
    rho1, rho2 = math.sqrt(2 * n / (n + 1)) / v_t1, math.sqrt(2 / (n + 1))
    ratio = math.sin(sun.omega2) / math.sin(sun.omega1)
    expect = n * math.sqrt((1 - 2 * rho2 * math.cos(sun.omega2) + rho2**2)
                           / (1 - 2 * rho1 * math.cos(sun.omega1) + rho1**2))
    assert ratio == pytest.approx(expect, rel=1e-8)


@pytest.mark.parametrize("nu", [0.3, 1.0, 1.7, 2.6, 4.4, 5.9])
def test_sun_from_a_circle_of_the_desired_radius_is_the_one_impulse_plane_change(nu):
    """From the circle r_d (n = 1, v_T1 = 1) the cost sqrt A + sqrt B = 2 sin(w1/2) + 2 sin(w2/2) is
    concave in w1: the optimum is at an end, one impulse turning the velocity by sigma about r,
    closed form 2 v sin(|sigma|/2); the interior root of (12) is the maximum, 4 v sin(sigma/4)."""
    x = keplerian_to_cartesian(Elements(R_D, 0.0, math.radians(120.0), 0.3, 0.0, nu), MU)
    sun = sun_transfer(MU, x, R_D, I_D)
    v = math.sqrt(MU / R_D)
    assert sun.dv == pytest.approx(2.0 * v * math.sin(0.5 * abs(sun.sigma)), rel=1e-10)
    assert min(abs(sun.omega1), abs(sun.omega2)) < 1e-9


def test_sun_reduces_to_hohmann_between_coplanar_circles():
    x = keplerian_to_cartesian(Elements(3500.0, 0.0, I_D, 0.3, 0.0, 0.8), MU)
    sun = sun_transfer(MU, x, R_D, I_D)
    dv1, dv2, _ = hohmann_dv(MU, 3500.0, 3500.0, R_D)
    assert sun.sigma == pytest.approx(0.0, abs=1e-12)
    assert sun.dv == pytest.approx(dv1 + dv2, rel=1e-12)


def test_step9_rotation_is_the_orbit_plane_frame():
    x = ellipse_state()
    el = cartesian_to_keplerian(x, MU)
    m = orbit_to_reference(el.raan, el.i, el.argp + el.nu)
    r_hat = x[:3] / np.linalg.norm(x[:3])
    h_hat = np.cross(x[:3], x[3:]) / np.linalg.norm(np.cross(x[:3], x[3:]))
    assert np.allclose(m, np.column_stack([r_hat, np.cross(h_hat, r_hat), h_hat]), atol=1e-14)
    sun = sun_transfer(MU, x, R_D, I_D)
    assert np.allclose(m @ sun.rtn1, sun.dv1_vec, atol=1e-15)


def test_best_departure_point_beats_every_sampled_point_and_the_hohmann_plus_plane_change():
    """36 points one revolution apart in time, each checked: a plane of inclination i_d passes
    through a point iff its declination is at most 180 deg - i_d = 63.5 deg (step 3), which the
    i = 120 deg orbit (declinations up to 60 deg) meets everywhere."""
    x = ellipse_state()
    best = sun_transfer_best(MU, x, R_D, I_D)
    period = cartesian_to_keplerian(x, MU).period(MU)
    checked = 0
    for t in np.linspace(0.0, period, 37)[:-1]:
        r, v = kepler_step(MU, x[:3], x[3:], t)
        assert abs(r[2]) / np.linalg.norm(r) <= math.sin(I_D)
        assert best.dv <= sun_transfer(MU, np.concatenate([r, v]), R_D, I_D).dv + 1e-12
        checked += 1
    assert checked == 36
    assert best.dv < trim_cost(MU, x, R_D, I_D).total


def test_sun_refuses_a_departure_point_no_plane_of_the_inclination_passes_through():
    """Step 3: above declination 180 deg - i_d (63.5 deg) no plane of inclination i_d contains r."""
    x = keplerian_to_cartesian(Elements(R_D, 0.0, math.radians(90.0), 0.3, 0.0, math.radians(70.0)), MU)
    assert math.degrees(math.asin(x[2] / np.linalg.norm(x[:3]))) == pytest.approx(70.0)
    with pytest.raises(ValueError, match="no plane of inclination"):
        sun_transfer(MU, x, R_D, I_D)


# ---- targeted trim ----------------------------------------------------------------------------


def test_targeted_trim_on_a_conic_is_sun_exactly():
    x = ellipse_state()
    trim = targeted_circular_trim(ConicPropagator("Moon", MU), 0.0, x, R_D, I_D, mu=MU, depart="best")
    assert trim.result.converged and trim.result.iterations == 0
    assert trim.total == pytest.approx(sun_transfer_best(MU, x, R_D, I_D).dv, rel=1e-9)


def test_targeted_trim_reaches_the_circle_in_an_nbody_field():
    """The Moon-centred point-mass field of the Moon, Earth and Sun (DE421); the state and pole are
    in ICRF axes with the IAU lunar pole: the trim ends on a circle of radius r_d at i_d."""
    env = Environment(Ephemeris())
    model = plugins.params_model("propagator", "nbody")(plugin="nbody", center="Moon",
                                                        bodies=("Moon", "Earth", "Sun"))
    prop = catalog.load(catalog.spec("propagator", "nbody"))(model, env)
    et0 = -8.38e8  # June 1973
    rot = body_equatorial("Moon", et0)  # ICRF -> lunar equatorial
    x_eq = ellipse_state()
    x = np.concatenate([rot.T @ x_eq[:3], rot.T @ x_eq[3:]])
    pole = rot[2]
    trim = targeted_circular_trim(prop, et0, x, R_D, I_D, mu=MU, pole=pole, tol=1e-4)
    assert trim.result.converged, trim.result.reason
    assert trim.result.iterations >= 1  # the Earth's pull moves the arrival: the targeter had work to do
    assert abs(trim.total - sun_transfer(MU, x_eq, R_D, I_D).dv) < 2e-3  # km/s: near the two-body optimum
    r, v = trim.x_final[:3], trim.x_final[3:]
    assert np.linalg.norm(r) == pytest.approx(R_D, abs=1e-4)
    assert abs(float(r @ v)) < 1e-9 * np.linalg.norm(r) * np.linalg.norm(v)
    assert np.linalg.norm(v) == pytest.approx(math.sqrt(MU / np.linalg.norm(r)), rel=1e-12)
    h = np.cross(r, v)
    assert math.acos(float(h @ pole) / np.linalg.norm(h)) == pytest.approx(I_D, abs=1e-10)
