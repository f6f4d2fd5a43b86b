"""The targeter (mis.stdlib.targeting) and the target functions (mis.stdlib.targets), checked against
known geometry: a conic flyby whose true velocity is known, a known transfer for position
targets, analytic systems with known roots, scipy's least squares, and impossible targets."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize

from mis.stdlib.bplane import bplane
from mis.stdlib.conics import Elements, keplerian_to_cartesian
from mis.stdlib.kepler import kepler_step
from mis.stdlib.propagators.conic import ConicPropagator
from mis.stdlib.targeting import cubic_line_minimum, least_squares, solve
from mis.stdlib.targets import FlybyProblem, orbit_frame, rotated_injection, spherical_dv, target_flyby

MU_MARS = 42828.375214
MU_EARTH = 398600.436233
Z = np.array([0.0, 0.0, 1.0])


def approach(rp: float, v_inf: float, i: float, raan: float, argp: float, r0: float) -> np.ndarray:
    """The incoming state at radius r0 of the Mars hyperbola (rp, v_inf, i, raan, argp)."""
    a = -MU_MARS / v_inf**2
    e = 1.0 - rp / a
    nu = -math.acos((a * (1.0 - e * e) / r0 - 1.0) / e)
    return keplerian_to_cartesian(Elements(a, e, i, raan, argp, nu), MU_MARS)


def mars_problem(x0, desired, **kw) -> FlybyProblem:
    kw.setdefault("max_duration", 20 * 86400.0)
    return FlybyProblem(ConicPropagator("Mars"), 0.0, x0, "Mars", desired, mu=MU_MARS, pole=Z, equator_pole=Z,
                        **kw)


# ---- flybys on a conic -------------------------------------------------------------------------


def test_b_plane_and_time_targets_recover_the_true_velocity_of_a_known_hyperbola():
    truth = approach(5000.0, 3.0, math.radians(50.0), 0.3, 0.5, 700000.0)
    bp = bplane(truth, MU_MARS, Z)
    t_ca = bp.t_periapsis  # from t0 = 0
    start = truth + np.array([0, 0, 0, 0.004, -0.003, 0.002])  # a 5 m/s error
    problem = mars_problem(start, {"b_dot_t": bp.b_dot_t, "b_dot_r": bp.b_dot_r, "t_ca": t_ca})
    res = target_flyby(problem, tol=[1e-6, 1e-6, 1e-6])
    assert res.converged, res.reason
    # the unique nearby solution is the true hyperbola: the correction undoes the error
    assert np.linalg.norm(res.u + np.array([0.004, -0.003, 0.002])) < 1e-10
    assert res.iterations <= 5


def test_auxiliary_r_ca_and_inclination_targets_give_the_requested_periapsis_and_plane():
    x0 = approach(6000.0, 3.0, math.radians(40.0), 0.3, 0.5, 700000.0)
    problem = mars_problem(x0, {"r_ca": 4000.0, "inclination": math.radians(75.0), "t_ca": 230000.0})
    assert problem.residual_names == ["b_dot_t", "b_dot_r", "t_ca"]
    res = target_flyby(problem, tol=[1e-4, 1e-4, 1e-3])
    assert res.converged, res.reason
    ev = problem.evaluate(res.u)
    assert ev.stop == "ca"  # t_CA: integrated to closest approach, through the SOI
    r_ca_state = ev.x_rel  # integrated to CA: read the periapsis off the state itself
    assert abs(float(r_ca_state[:3] @ r_ca_state[3:])) < 1e-6 * np.linalg.norm(r_ca_state[:3])
    assert np.linalg.norm(r_ca_state[:3]) == pytest.approx(4000.0, abs=1e-3)
    h = np.cross(r_ca_state[:3], r_ca_state[3:])
    assert math.degrees(math.acos(h[2] / np.linalg.norm(h))) == pytest.approx(75.0, abs=1e-5)
    assert ev.t == pytest.approx(230000.0, abs=1e-3)


def test_soi_stop_evaluates_conic_targets_at_the_sphere():
    x0 = approach(6000.0, 3.0, math.radians(40.0), 0.3, 0.5, 700000.0)
    problem = mars_problem(x0, {"a_si": -4000.0, "b_dot_t": 7000.0, "b_dot_r": 100.0})
    assert problem.stop == "soi"
    ev = problem.evaluate(np.zeros(3))
    assert np.linalg.norm(ev.x_rel[:3]) == pytest.approx(problem.soi, rel=1e-9)
    assert ev.values["a_si"] == pytest.approx(-MU_MARS / 9.0, rel=1e-12)
    res = target_flyby(problem, tol=1e-6)
    assert res.converged, res.reason
    assert problem.evaluate(res.u).values["a_si"] == pytest.approx(-4000.0, abs=1e-6)


def test_outer_targeting_recovers_a_trajectory_that_misses_the_soi():
    x0 = approach(900000.0, 3.0, math.radians(40.0), 0.3, 0.5, 1.5e6)  # misses the 577,000 km SOI
    problem = mars_problem(x0, {"r_ca": 5000.0, "inclination": math.radians(60.0)})
    res = target_flyby(problem, tol=1e-4, dv_max=0.5)
    assert res.converged, res.reason
    outer = res.stages[0]
    assert outer.converged and outer.achieved.size == 2  # B.T = B.R = 0 on the artificial SOI
    ev = problem.evaluate(res.u)
    assert ev.b_plane.rp == pytest.approx(5000.0, abs=1e-3)


# ---- position targets: a known conic gives the truth ------------------------------------------


def _leo_problem(control: str) -> tuple[FlybyProblem, np.ndarray, np.ndarray]:
    # the transfer from r1 with v1 reaches r2 after tof (Kepler's equation), so v1 is the one
    # zero-revolution solution of Lambert's problem (r1, r2, tof) that the targeting must find
    r1, v1 = np.array([7000.0, -1200.0, 900.0]), np.array([4.2213091, 5.3976868, 6.1879753])
    tof = 4.0 * 3600.0
    r2, _ = kepler_step(MU_EARTH, r1, v1, tof)
    x0 = np.concatenate([r1, v1 + np.array([0.08, -0.05, 0.03])])  # ~100 m/s off the transfer
    problem = FlybyProblem(ConicPropagator("Earth"), 0.0, x0, "Earth",
                           {"x_f": r2[0], "y_f": r2[1], "z_f": r2[2]}, t_final=tof, control=control)
    return problem, v1, x0


@pytest.mark.parametrize(("control", "dv_max"), [("cartesian", 0.5), ("spherical", 0.05)])
def test_final_position_targets_recover_the_velocity_of_a_known_transfer(control, dv_max):
    problem, v1, x0 = _leo_problem(control)
    assert problem.stop == "time"
    res = solve(problem.residual, np.zeros(3), np.zeros(3), tol=1e-7, dv_max=dv_max, perturbation=1e-7,
                max_iterations=50)
    assert res.converged, res.reason
    _, x_start = problem.initial_state(res.u)
    assert np.linalg.norm(x_start[3:] - v1) < 1e-9


def test_spherical_controls_are_steap_4_41():
    x = np.array([7000.0, 100.0, -300.0, 0.5, 7.4, 1.2])
    c = np.array([0.3, 0.2, -0.1])
    v_new = x[3:] + spherical_dv(x, c)
    v = np.linalg.norm(x[3:])
    assert np.linalg.norm(v_new) == pytest.approx(v + 0.3, rel=1e-14)  # c1: speed increase
    w = np.cross(x[:3], x[3:])
    w /= np.linalg.norm(w)
    assert math.asin(float(v_new @ w) / np.linalg.norm(v_new)) == pytest.approx(-0.1, abs=1e-14)  # c3
    in_plane = v_new - (v_new @ w) * w
    turned = math.acos(float(in_plane @ x[3:]) / (np.linalg.norm(in_plane) * v))
    assert turned == pytest.approx(0.2, abs=1e-12)  # c2: rotation toward U


def test_injection_time_control_rotates_the_state_with_the_reference_orbit():
    """MULTAR (5)-(6) on a circular reference orbit: rotating the reference's own state by
    psi = phi(t1) phi(t0)^T gives its state at t1."""
    rad, n, k = 384400.0, 2.66e-6, math.sqrt(0.19)
    def ref(t: float) -> np.ndarray:
        c, s = math.cos(n * t), math.sin(n * t)
        return rad * np.array([c, 0.9 * s, k * s, -n * s, 0.9 * n * c, k * n * c])

    moved = rotated_injection(ref(0.0), orbit_frame(ref(0.0)), orbit_frame(ref(7200.0)))
    assert np.allclose(moved, ref(7200.0), rtol=0, atol=1e-9)


# ---- failure is a result -----------------------------------------------------------------------


def test_negative_r_ca_is_reported_not_raised():
    x0 = approach(6000.0, 3.0, math.radians(40.0), 0.3, 0.5, 700000.0)
    res = target_flyby(mars_problem(x0, {"r_ca": -100.0, "inclination": math.radians(60.0)}), tol=1e-3)
    assert not res.converged
    assert "r_ca must be positive" in res.reason


def test_inclination_below_the_asymptote_declination_is_unreachable():
    x0 = approach(6000.0, 3.0, math.radians(40.0), 0.3, 0.5, 700000.0)
    s = bplane(x0, MU_MARS, Z).s_hat
    too_low = 0.5 * math.asin(abs(s[2]))  # below the asymptote's declination: no such plane
    res = target_flyby(mars_problem(x0, {"r_ca": 5000.0, "inclination": too_low}), tol=1e-3)
    assert not res.converged
    assert "below the asymptote declination" in res.reason


def test_a_target_with_no_root_is_reported():
    res = solve(lambda u: np.array([u[0] ** 2 + 1.0]), [1.0], [0.0], tol=1e-6)
    assert not res.converged and res.reason
    assert res.achieved[0] >= 1.0


# ---- the algorithms ----------------------------------------------------------------------------


def test_newton_converges_quadratically():
    res = solve(lambda u: np.array([u[0] ** 2 + u[1] - 3.0, u[0] - u[1] ** 3 + 1.0]), [1.0, 1.0], [0.0, 0.0],
                tol=1e-12, jacobian="central", perturbation=1e-6)
    assert res.converged and res.method == "newton"
    errs = [float(np.linalg.norm(r)) for r in res.history]
    k = next(i for i in range(1, len(errs)) if errs[i] < 1e-3)
    assert errs[k + 1] < 10.0 * errs[k] ** 2


def test_a_bad_step_is_cut_by_a_quarter():
    # Newton from u = 3 on atan overshoots to -9.49; one REDUC = 1/4 cut gives an accepted step
    res = solve(lambda u: np.arctan(u), [3.0], [0.0], tol=1e-12, max_iterations=1,
                jacobian=lambda u: [[1 / (1 + u[0] ** 2)]])
    newton = -math.atan(3.0) * 10.0
    assert res.iterations == 1
    assert res.u[0] == pytest.approx(3.0 + 0.25 * newton, rel=1e-14)


def test_descent_fallback_converges_where_newton_is_told_to_fail():
    fun = lambda u: np.arctan(u)  # noqa: E731
    alone = solve(fun, [3.0, 3.0], [0.0, 0.0], tol=1e-10, max_bad_steps=0, fallback=False)
    assert not alone.converged and "bad step" in alone.reason
    rescued = solve(fun, [3.0, 3.0], [0.0, 0.0], tol=1e-10, max_bad_steps=0)
    assert rescued.converged and rescued.method == "descent"
    assert np.linalg.norm(rescued.u) < 1e-10


def test_descent_parabolic_line_search_is_exact_on_a_quadratic_loss():
    """(4.53) through y(0), y(h), y'(0) is exact for a quadratic: along the gradient of an
    isotropic quadratic the first step lands on the minimum."""
    c = np.array([1.0, -2.0, 0.5])
    res = solve(lambda u: u - c, np.zeros(3), np.zeros(3), tol=1e-9, method="descent")
    assert res.converged and res.iterations == 1


def test_conjugate_gradient_beats_steepest_descent_on_an_ill_conditioned_quadratic():
    a = np.array([[10.0, 0.0], [0.0, 1.0]])
    fun = lambda u: a @ u - np.array([1.0, 1.0])  # noqa: E731
    kw = {"tol": 1e-8, "method": "descent", "max_iterations": 200, "jacobian": lambda u: a}
    steepest = solve(fun, [0.0, 0.0], [0.0, 0.0], **kw)
    cg = solve(fun, [0.0, 0.0], [0.0, 0.0], cg_steps=1, **kw)
    assert cg.converged and steepest.converged
    assert cg.iterations <= 3 < steepest.iterations


def test_dv_max_limits_every_step():
    res = solve(lambda u: u**3 - 8.0, [0.5, 0.4], [0.0, 0.0], tol=1e-10, dv_max=0.3, max_iterations=60)
    assert res.converged
    assert np.allclose(res.u, [2.0, 2.0])
    us = [np.cbrt(r + 8.0) for r in res.history]
    steps = [np.linalg.norm(b - a) for a, b in zip(us[:-1], us[1:], strict=True)]
    assert max(steps) <= 0.3 + 1e-9


def test_per_control_dv_max_bounds_each_component():
    res = solve(lambda u: u - np.array([5.0, 100.0]), [0.0, 0.0], [0.0, 0.0], tol=1e-9, dv_max=[1.0, 50.0],
                max_iterations=20)
    us = [r + np.array([5.0, 100.0]) for r in res.history]
    steps = np.abs(np.diff(us, axis=0))
    assert res.converged and np.all(steps <= np.array([1.0, 50.0]) + 1e-12)


def test_fewer_targets_than_controls_take_the_minimum_norm_step():
    a = np.array([[1.0, 2.0, -1.0], [0.5, -1.0, 3.0]])
    b = np.array([2.0, -1.0])
    res = solve(lambda u: a @ u, np.zeros(3), b, tol=1e-12)
    assert res.converged and res.iterations == 1
    assert np.allclose(res.u, np.linalg.pinv(a) @ b, atol=1e-12)


def test_gausls_minimum_miss_matches_scipy_least_squares():
    t = np.linspace(0.0, 1.0, 8)
    data = 2.0 * np.exp(-1.3 * t) + 0.05 * np.sin(9.0 * t)  # no exact fit: a non-zero minimum miss
    miss = lambda u: u[0] * np.exp(-u[1] * t) - data  # noqa: E731
    ours = least_squares(miss, [1.0, 0.0], c1=1e4, c2=1e6, eps=1e-3)
    ref = scipy.optimize.least_squares(miss, [1.0, 0.0], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert ours.converged, ours.reason
    assert np.allclose(ours.u, ref.x, atol=1e-6)
    assert float(ours.residual @ ours.residual) > 1e-3  # the minimum is a miss


def test_solve_hands_overdetermined_problems_to_gausls():
    fun = lambda u: np.array([u[0], u[1], u[0] + u[1]])  # noqa: E731
    res = solve(fun, [0.0, 0.0], [1.0, 1.0, 3.0], tol=1e-9, miss_test=(1e4, 1e4, 1e-6))
    assert res.converged and res.method in ("gauss", "descent")
    assert np.allclose(res.u, [4.0 / 3.0, 4.0 / 3.0], atol=1e-7)


def test_thposm_cubic_line_minimum():
    assert cubic_line_minimum(1.0, -2.0, 0.0, 1.0, 2.0) == pytest.approx(1.0)  # the digest's check
    f = lambda x: 0.3 * x**3 - x**2 - 0.5 * x + 2.0  # noqa: E731
    x_min = (2.0 + math.sqrt(4.0 + 4.0 * 0.9 * 0.5)) / (2.0 * 0.9)
    got = cubic_line_minimum(f(0.0), -0.5, f(1.5), f(3.0), 3.0)
    assert got == pytest.approx(x_min, rel=1e-12)
    assert cubic_line_minimum(0.0, 1.0, 1.0, 2.0, 2.0) is None  # rising: no minimum inside
