"""B-plane (STEAP IMPACT), desired B from (r_ca, i), the PARTL linear B-plane and the Jacobians,
checked against numerical integration, an independent geometric construction and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from mis.stdlib.bplane import (
    OBLIQUITY_J2000,
    bplane,
    bplane_jacobian,
    desired_b,
    ecliptic_pole_icrf,
    linear_bplane,
    sphere_crossing_projection,
)
from mis.stdlib.conics import Elements, keplerian_to_cartesian, true_to_hyperbolic

MU_MARS = 42828.375214
Z = np.array([0.0, 0.0, 1.0])


def hyperbola(mu, rp, v_inf, i, raan, argp, nu_frac) -> tuple[np.ndarray, Elements]:
    """Approach state on the hyperbola (rp, v_inf), at nu = nu_frac * (asymptote true anomaly)."""
    a = -mu / v_inf**2
    e = 1.0 - rp / a
    el = Elements(a, e, i, raan, argp, nu_frac * math.acos(-1.0 / e))
    return keplerian_to_cartesian(el, mu), el


def two_body(mu):
    def rhs(_, y):
        return np.concatenate([y[3:], -mu * y[:3] / np.linalg.norm(y[:3]) ** 3])

    return rhs


def state_scales(x):
    """|r| for the position columns and |v| for the velocity columns (floored away from zero)."""
    return np.repeat([max(np.linalg.norm(x[:3]), 1.0), max(np.linalg.norm(x[3:]), 1e-3)], 3)


def central_jacobian(f, x, rel_step=1e-4):
    """Fourth-order central differences (5-point stencil), steps rel_step * state_scales(x)."""
    cols = []
    for j, scale in enumerate(state_scales(x)):
        h = rel_step * scale
        step = np.zeros(x.size)
        step[j] = h
        cols.append((-f(x + 2 * step) + 8 * f(x + step) - 8 * f(x - step) + f(x - 2 * step)) / (12.0 * h))
    return np.column_stack(cols)


def jacobian_relative_error(j_analytic, j_numeric, x):
    """Largest difference of the sensitivities to relative state changes (columns times |r| or |v|),
    relative to the largest such sensitivity of the same output."""
    d = state_scales(x)
    a, n = j_analytic * d, j_numeric * d
    return float(np.max(np.abs(a - n) / np.abs(n).max(axis=1, keepdims=True)))


# ---- the exact B-plane against numerical integration -----------------------------------------------


@pytest.mark.parametrize("v_inf, rp, i, nu_frac", [(3.0, 4000.0, 0.6, -0.9), (0.8, 3600.0, 2.5, -0.5),
                                                   (9.0, 20000.0, 1.2, -0.99)])
def test_bplane_rp_and_periapsis_time_match_numerical_integration(v_inf, rp, i, nu_frac):
    x, el = hyperbola(MU_MARS, rp, v_inf, i, 0.4, 1.0, nu_frac)
    bp = bplane(x, MU_MARS, Z)

    def periapsis(_, y):
        return y[:3] @ y[3:]

    periapsis.terminal, periapsis.direction = True, 1.0
    sol = solve_ivp(two_body(MU_MARS), (0.0, 1e9), x, method="DOP853", rtol=1e-12, atol=1e-9,
                    events=periapsis)
    t_num = float(sol.t_events[0][0])
    assert bp.rp == pytest.approx(np.linalg.norm(sol.y_events[0][0][:3]), rel=1e-9)
    assert bp.t_periapsis == pytest.approx(t_num, rel=1e-9)
    # ltof against the conic time to periapsis: t_p - ltof = (mu/v_inf^3)(1 + F - e^F / e)
    f_anom = true_to_hyperbolic(el.nu, el.e)
    gap = MU_MARS / v_inf**3 * (1.0 + f_anom - math.exp(f_anom) / el.e)
    assert t_num - bp.ltof == pytest.approx(gap, rel=1e-8, abs=1e-8 * t_num)
    assert bp.c3 == pytest.approx(v_inf**2, rel=1e-12) and bp.a == pytest.approx(el.a, rel=1e-12)


def test_b_vector_and_asymptote_match_the_far_incoming_trajectory():
    """Integrate back to r = k |a|: the velocity direction tends to S (error ~ 1/k^2) and the offset
    of the position from the line through the centre along S tends to B (error ~ |a| / r = 1/k)."""
    x, el = hyperbola(MU_MARS, 4000.0, 3.0, 0.6, 0.4, 1.0, -0.6)
    bp = bplane(x, MU_MARS, ecliptic_pole_icrf())
    k = 1e5

    def far(_, y):
        return np.linalg.norm(y[:3]) - k * abs(el.a)

    far.terminal = True
    sol = solve_ivp(two_body(MU_MARS), (0.0, -1e12), x, method="DOP853", rtol=1e-12, atol=1e-9,
                    events=far)
    y = sol.y_events[0][0]
    s_num = y[3:] / np.linalg.norm(y[3:])
    b_num = y[:3] - (y[:3] @ s_num) * s_num
    assert np.linalg.norm(s_num - bp.s_hat) < 10.0 / k**2
    assert np.linalg.norm(b_num - bp.b_vec) < 2.0 / k * bp.b_mag


@settings(max_examples=200, deadline=None)
@given(st.floats(0.5, 10.0), st.floats(3500.0, 50000.0), st.floats(0.01, math.pi - 0.01),
       st.floats(0.0, 6.28), st.floats(0.0, 6.28), st.floats(-0.98, 0.98))
def test_bplane_frame_and_impact_parameter(v_inf, rp, i, raan, argp, nu_frac):
    x, el = hyperbola(MU_MARS, rp, v_inf, i, raan, argp, nu_frac)
    k = ecliptic_pole_icrf()
    bp = bplane(x, MU_MARS, k)
    frame = np.array([bp.s_hat, bp.t_hat, bp.r_hat])
    assert np.allclose(frame @ frame.T, np.eye(3), atol=1e-13) and np.linalg.det(frame) > 0.0
    assert abs(bp.t_hat @ k) < 1e-13 and bp.r_hat @ k < 0.0  # T in the reference plane, R "south"
    h = np.linalg.norm(np.cross(x[:3], x[3:]))
    assert bp.b_mag == pytest.approx(math.sqrt(el.p * abs(el.a)), rel=1e-12)  # b = sqrt(p |a|)
    assert bp.b_mag == pytest.approx(h / v_inf, rel=1e-10)
    assert abs(bp.b_vec @ bp.s_hat) < 1e-11 * bp.b_mag
    assert math.hypot(bp.b_dot_t, bp.b_dot_r) == pytest.approx(bp.b_mag, rel=1e-12)
    assert bp.rp == pytest.approx(rp, rel=1e-10) and bp.v_inf == pytest.approx(v_inf, rel=1e-10)
    assert math.cos(bplane(x, MU_MARS, Z).inclination) == pytest.approx(math.cos(i), abs=1e-12)


def test_bplane_rejects_closed_orbits_and_a_polar_asymptote():
    with pytest.raises(ValueError, match="hyperbola"):
        bplane(np.array([4000.0, 0, 0, 0, 3.0, 0]), MU_MARS, Z)
    polar = np.array([0.0, 5000.0, -1e6, 0.0, 0.0, 3.0])
    with pytest.raises(ValueError, match="pole"):
        bplane(polar, MU_MARS, bplane(polar, MU_MARS, np.array([1.0, 0, 0])).s_hat)


def test_ecliptic_pole_is_tilted_by_the_j2000_obliquity():
    k = ecliptic_pole_icrf()
    assert math.degrees(math.acos(k @ Z)) == pytest.approx(23.4392911, abs=1e-7)
    assert k[0] == 0.0 and k[1] < 0.0 and math.degrees(OBLIQUITY_J2000) == pytest.approx(23.4392911, abs=1e-7)


# ---- Jacobians against central differences ----------------------------------------------------------

OBLIQUE = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
poles = st.sampled_from([Z, ecliptic_pole_icrf(), OBLIQUE])


@settings(max_examples=100, deadline=None)
@given(st.floats(0.5, 8.0), st.floats(3500.0, 30000.0), st.floats(0.05, 3.09), st.floats(0.0, 6.28),
       st.floats(0.0, 6.28), st.floats(-0.95, -0.2), poles)
def test_bplane_jacobian_matches_central_differences(v_inf, rp, i, raan, argp, nu_frac, pole):
    x, _ = hyperbola(MU_MARS, rp, v_inf, i, raan, argp, nu_frac)
    values, jac = bplane_jacobian(x, MU_MARS, pole)
    bp = bplane(x, MU_MARS, pole)
    assert np.allclose(values, [bp.b_dot_t, bp.b_dot_r, bp.ltof, bp.c3], rtol=1e-10, atol=1e-9)

    def exact(y):
        b = bplane(y, MU_MARS, pole)
        return np.array([b.b_dot_t, b.b_dot_r, b.ltof, b.c3])

    assert jacobian_relative_error(jac, central_jacobian(exact, x), x) < 1e-6


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3), st.lists(st.floats(-10.0, 10.0), min_size=3,
       max_size=3).filter(lambda v: math.hypot(v[0], v[1]) > 0.1), st.one_of(st.none(), poles))
def test_partl_partials_match_central_differences(r, v, pole):
    x = np.array(r + v)
    values, jac = linear_bplane(x, pole)
    if pole is not None and np.linalg.norm(np.cross(x[3:], pole)) < 0.1 * np.linalg.norm(x[3:]):
        return  # too close to the T-singularity for differencing
    numeric = central_jacobian(lambda y: linear_bplane(y, pole)[0], x)
    assert jacobian_relative_error(jac, numeric, x) < 1e-6


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3), st.lists(st.floats(-10.0, 10.0), min_size=3,
       max_size=3).filter(lambda v: math.hypot(v[0], v[1]) > 0.1))
def test_partl_values_match_the_straight_line_asymptote(r, v):
    # PARTL (6)-(7): B = r - (r.v / v^2) v, projected on T = S x K/|S x K|, R = S x T with S = v/|v|
    r, v = np.array(r), np.array(v)
    s = v / np.linalg.norm(v)
    t = np.cross(s, Z) / np.linalg.norm(np.cross(s, Z))
    b = r - (r @ v) / (v @ v) * v
    values, _ = linear_bplane(np.concatenate([r, v]))
    assert values == pytest.approx([b @ t, b @ np.cross(s, t)], rel=1e-10, abs=1e-9 * (1 + np.linalg.norm(r)))


def test_partl_approaches_the_exact_bplane_far_from_the_body():
    errors = []
    for nu_frac in (-0.9, -0.99, -0.999, -0.9999):
        x, _ = hyperbola(MU_MARS, 4000.0, 3.0, 0.6, 0.4, 1.0, nu_frac)
        bp = bplane(x, MU_MARS, Z)
        linear, _ = linear_bplane(x)
        errors.append((np.linalg.norm(x[:3]), math.hypot(linear[0] - bp.b_dot_t, linear[1] - bp.b_dot_r)))
    assert all(e2 < 0.2 * e1 for (_, e1), (_, e2) in zip(errors, errors[1:], strict=False))
    assert errors[-1][1] < 1e-3 * 7483.3  # b of this hyperbola, km


# ---- desired B from (r_ca, i): STEAP IMPACT's optional part ------------------------------------------


def impact_printed(s_hat, v_inf, mu, r_ca, i, pole_ecl):
    """IMPACT (19)-(27) step by step, with the (+pi) of (21) taken when W_z has the wrong sign
    (equator frame = the state frame, so phi_ECEQ = identity)."""
    theta_s, delta_s = math.atan2(s_hat[1], s_hat[0]), math.asin(s_hat[2])
    node = theta_s + math.asin(math.tan(delta_s) / math.tan(i))
    r_a = np.array([math.cos(node), math.sin(node), 0.0])
    w = np.cross(s_hat, r_a)
    w /= np.linalg.norm(w)
    if w[2] * math.cos(i) < 0.0:
        w = -w  # Omega + pi
    b_hat = np.cross(s_hat, w) / np.linalg.norm(np.cross(s_hat, w))
    b = r_ca * math.sqrt(1.0 + 2.0 * mu / (r_ca * v_inf**2)) * b_hat
    t = np.cross(s_hat, pole_ecl) / np.linalg.norm(np.cross(s_hat, pole_ecl))
    return b @ t, b @ np.cross(s_hat, t)


@pytest.mark.parametrize("i_deg", [50.0, -50.0, 180.0 + 50.0, 180.0 - 50.0, 89.0, 120.0])
def test_desired_b_follows_the_printed_impact_steps(i_deg):
    s = np.array([0.5, -0.6, 0.35])
    s /= np.linalg.norm(s)
    got = desired_b(s, 3.0, MU_MARS, 4000.0, math.radians(i_deg), ecliptic_pole_icrf(), Z)
    expected = impact_printed(s, 3.0, MU_MARS, 4000.0, math.radians(i_deg), ecliptic_pole_icrf())
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.5, 8.0), st.floats(3500.0, 30000.0), st.floats(0.02, math.pi - 0.02), st.floats(0.0, 6.28),
       st.floats(0.0, 6.28), st.floats(-0.95, -0.1))
def test_desired_b_reproduces_a_hyperbola_with_the_requested_rca_and_inclination(
    v_inf, rp, i, raan, argp, nu_frac
):
    """A hyperbola built from elements (inclination i to the equator z, periapsis rp) gives back its own
    B.T, B.R from desired_b with i signed by the side of B (the convention of desired_b)."""
    x, _ = hyperbola(MU_MARS, rp, v_inf, i, raan, argp, nu_frac)
    k = ecliptic_pole_icrf()
    bp = bplane(x, MU_MARS, k)
    signed = i if bp.b_vec @ Z > 0.0 else -i
    assert bplane(x, MU_MARS, Z).inclination == pytest.approx(i, abs=1e-10)
    got = desired_b(bp.s_hat, bp.v_inf, MU_MARS, rp, signed, k, Z)
    assert got == pytest.approx((bp.b_dot_t, bp.b_dot_r), abs=1e-8 * bp.b_mag)
    other = desired_b(bp.s_hat, bp.v_inf, MU_MARS, rp, -signed, k, Z)
    if abs(bp.s_hat @ Z) > 1e-3 and abs(math.cos(i)) > 1e-3:  # the two planes through S differ
        assert math.dist(other, got) > 1e-6 * bp.b_mag


@pytest.mark.parametrize("i_deg", [30.0, -30.0, 210.0, 150.0, 90.0, -90.0])
def test_desired_b_periapsis_state_has_the_requested_rca_and_inclination(i_deg):
    """Build the periapsis state from S and the returned B (P = (S + sqrt(e^2-1) B_hat)/e, W = B_hat x S)
    and check its B-plane, r_ca, and inclination to the equator (posigrade iff cos i > 0)."""
    mu, v_inf, r_ca = MU_MARS, 2.5, 3800.0
    s = np.array([0.3, 0.8, -0.25])
    s /= np.linalg.norm(s)
    k = ecliptic_pole_icrf()
    bt, br = desired_b(s, v_inf, mu, r_ca, math.radians(i_deg), k, Z)
    t = np.cross(s, k) / np.linalg.norm(np.cross(s, k))
    b_vec = bt * t + br * np.cross(s, t)
    e = 1.0 + r_ca * v_inf**2 / mu
    b_hat = b_vec / np.linalg.norm(b_vec)
    p_hat, w_hat = (s + math.sqrt(e * e - 1.0) * b_hat) / e, np.cross(b_hat, s)
    v_p = math.sqrt(v_inf**2 + 2.0 * mu / r_ca)
    x = np.concatenate([r_ca * p_hat, v_p * np.cross(w_hat, p_hat)])
    bp = bplane(x, mu, k)
    assert (bp.b_dot_t, bp.b_dot_r) == pytest.approx((bt, br), rel=1e-10, abs=1e-8)
    assert bp.rp == pytest.approx(r_ca, rel=1e-12) and np.allclose(bp.s_hat, s, atol=1e-12)
    assert math.cos(bplane(x, mu, Z).inclination) == pytest.approx(math.cos(math.radians(i_deg)), abs=1e-12)
    # IMPACT's sign: sin i > 0 puts B (the side the asymptote passes) on the pole's side
    equatorial = bplane(x, mu, Z)
    signed = equatorial.inclination if float(equatorial.b_vec @ Z) >= 0.0 else -equatorial.inclination
    assert signed == pytest.approx(math.remainder(math.radians(i_deg), 2 * math.pi))


def test_desired_b_rejects_an_inclination_below_the_asymptote_declination():
    s = np.array([0.6, 0.0, 0.8])  # declination 53 deg
    with pytest.raises(ValueError, match="declination"):
        desired_b(s, 3.0, MU_MARS, 4000.0, math.radians(40.0), Z)
    desired_b(s, 3.0, MU_MARS, 4000.0, math.radians(60.0), np.array([1.0, 0, 0]), Z)  # feasible


def test_desired_b_handles_an_equatorial_asymptote():
    # delta_s = 0: S x R_A of the printed (23) vanishes; the closed form still gives the two planes
    s = np.array([1.0, 0.0, 0.0])
    for i_deg in (20.0, -20.0, 160.0):
        bt, br = desired_b(s, 3.0, MU_MARS, 4000.0, math.radians(i_deg), Z)
        b_mag = 4000.0 * math.sqrt(1.0 + 2.0 * MU_MARS / (4000.0 * 9.0))
        assert math.hypot(bt, br) == pytest.approx(b_mag, rel=1e-12)
        # here W = (0, sin i, cos i), B_hat = S x W = (0, -cos i, sin i), T = S x z = -y, R = S x T = -z
        assert (bt, br) == pytest.approx((b_mag * math.cos(math.radians(i_deg)),
                                          -b_mag * math.sin(math.radians(i_deg))), abs=1e-9)


def test_sphere_crossing_projection_matches_the_perturbed_trajectorys_own_crossing():
    """Π δx against the truth of the perturbed trajectory: integrated (two-body about the Moon plus a
    constant perturbing acceleration, so that the osculating B-plane drifts) until it crosses the
    sphere through the nominal's crossing point, its state there minus the nominal's. Second-order
    agreement: halving δx quarters the difference."""
    mu, accel = 4902.800076, np.array([3e-7, -2e-7, 1e-7])  # km^3/s^2, km/s^2 (the Earth's pull at the SOI)

    def rhs(_, y):
        return np.concatenate([y[3:], -mu * y[:3] / np.linalg.norm(y[:3]) ** 3 + accel])

    x, _ = hyperbola(mu, 3000.0, 0.8, math.radians(116.5), 0.3, 1.1, -0.9)
    radius = float(np.linalg.norm(x[:3]))
    x_dot = rhs(0.0, x)
    pi = sphere_crossing_projection(x, x_dot)
    direction = np.array([20.0, -35.0, 15.0, 2e-3, 1e-3, -3e-3])

    inward = float(x[:3] @ x[3:]) < 0.0

    def crossing(dx):
        def hit(_, y):
            return np.linalg.norm(y[:3]) - radius

        y0 = x + dx
        outside = np.linalg.norm(y0[:3]) > radius
        span = (0.0, 5000.0) if outside == inward else (0.0, -5000.0)  # toward the sphere
        sol = solve_ivp(rhs, span, y0, events=hit, rtol=1e-12, atol=1e-9, dense_output=True)
        return sol.sol(sol.t_events[0][0]) - x

    errors = []
    for scale in (1.0, 0.5):
        dx = scale * direction
        truth = crossing(dx)
        errors.append(np.linalg.norm((truth - pi @ dx) / state_scales(x)))
        assert abs(float(x[:3] @ (pi @ dx)[:3])) < 1e-9 * radius  # stays on the sphere
    assert errors[0] < 1e-3 and 3.0 < errors[0] / errors[1] < 5.0
