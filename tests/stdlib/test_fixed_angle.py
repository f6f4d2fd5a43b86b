"""Fixed-angle onboard guidance (mis.stdlib.fixed_angle) on two-body cases: the closed-form approach dV [A3]
puts the propagated perilune on target and the onboard law reproduces it from a star angle; eq. (3) and
the exact sensitivity against the digest's numbers and finite differences; [M4] = [M6]; the preflight
midcourse calibration and its onboard use from a range measurement; the K-ratio second correction; the
printed [M9] and [R3] numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from mis.stdlib.conics import Elements, keplerian_to_cartesian
from mis.stdlib.fixed_angle import (
    approach_direction,
    approach_dv,
    approach_maneuver,
    calibrate_approach,
    calibrate_midcourse,
    calibrate_second_correction,
    direction_angles,
    fair,
    fixed_angle_midcourse,
    flight_path_angle,
    folded_dv_add,
    in_plane_lambda,
    perilune,
    perilune_sensitivity,
    perilune_sensitivity_exact,
    required_dv_along,
    second_midcourse,
    star_angle,
    star_deviation,
    velocity_frame,
)
from mis.stdlib.kepler import kepler_step, kepler_stm
from mis.stdlib.propagators.base import EventSpec
from mis.stdlib.propagators.conic import ConicPropagator

MU_MOON = 4902.8  # the digest's test hyperbola (§4.4)
MU_EARTH = 398600.436233
H = 3600.0
R_PN = 1900.0


# The inverse of fixed_angle.direction_angles: the direction the calibration's angles stand for.
def direction_from_angles(beta: float, delta: float, x_nominal) -> np.ndarray:
    """The inertial unit vector at (beta, delta) from the nominal velocity."""
    f = velocity_frame(x_nominal)
    return math.cos(delta) * (math.cos(beta) * f[0] + math.sin(beta) * f[1]) + math.sin(delta) * f[2]


def hyperbola_before_perilune(t_p: float, rp: float = R_PN, v_inf: float = 0.85) -> np.ndarray:
    a = -MU_MOON / v_inf**2
    x_p = keplerian_to_cartesian(Elements(a, 1.0 - rp / a, 0.3, 0.2, 0.5, 0.0), MU_MOON)
    r, v = kepler_step(MU_MOON, x_p[:3], x_p[3:], -t_p)
    return np.concatenate([r, v])


NOMINAL = hyperbola_before_perilune(14.6 * H)


def flown_perilune(x) -> float:
    arc = ConicPropagator("Moon", MU_MOON).propagate(0.0, x, 2.0 * 86400.0,
                                                      events=[EventSpec("periapsis", "Moon", terminal=True)])
    assert arc.stopped_by is not None
    return float(np.linalg.norm(arc.x1[:3]))


# ---- approach: the closed form ------------------------------------------------------------------


def test_eq_3_and_the_exact_sensitivity_reproduce_the_digest_numbers():
    r_l, v_l, gamma = np.linalg.norm(NOMINAL[:3]), np.linalg.norm(NOMINAL[3:]), flight_path_angle(NOMINAL)
    assert r_l == pytest.approx(56_652.0, abs=1.0) and v_l == pytest.approx(0.9464, abs=1e-4)
    assert math.degrees(gamma) == pytest.approx(-85.07, abs=0.01)
    r_p, v_p, e = perilune(NOMINAL, MU_MOON)
    assert perilune_sensitivity(r_l, r_p, v_p, e) / 1000.0 == pytest.approx(41.557, abs=1e-3)  # km per m/s
    exact = perilune_sensitivity_exact(r_l, gamma, v_p, e) / 1000.0
    d = approach_direction(NOMINAL, math.pi / 2)
    h = 1e-6

    def rp_after(dv: float) -> float:
        y = NOMINAL.copy()
        y[3:] += dv * d
        return perilune(y, MU_MOON)[0]

    fd = (rp_after(h) - rp_after(-h)) / (2 * h) / 1000.0
    assert exact == pytest.approx(41.449, abs=1e-3) and fd == pytest.approx(exact, rel=1e-6)


@pytest.mark.parametrize(("rp_actual", "lam_deg"), [(2100.0, 90.0), (1750.0, 90.0), (2300.0, 75.0)])
def test_closed_form_approach_dv_puts_the_propagated_perilune_on_target(rp_actual, lam_deg):
    x = hyperbola_before_perilune(14.6 * H, rp=rp_actual, v_inf=0.9)
    lam = math.radians(lam_deg)
    r_l, v_l = np.linalg.norm(x[:3]), np.linalg.norm(x[3:])
    roots = approach_dv(r_l, v_l, flight_path_angle(x), lam, R_PN, MU_MOON)
    d = approach_direction(x, lam)
    assert in_plane_lambda(x, d) == pytest.approx(lam, abs=1e-12)
    for dv in roots:  # both roots: "correcting to either side of the moon"
        y = x.copy()
        y[3:] += dv * d
        assert flown_perilune(y) == pytest.approx(R_PN, abs=1e-5)
    assert abs(roots[0]) < abs(roots[1])

    def miss(dv: float) -> float:
        y = x.copy()
        y[3:] += dv * d
        return perilune(y, MU_MOON)[0] - R_PN

    numeric = brentq(miss, -0.05, 0.05, xtol=1e-15)  # the small root, by root-finding on the conic
    assert roots[0] == pytest.approx(numeric, rel=1e-9)


def upstream_ensemble(n: int, seed: int, sigma_v: float = 1e-3, sigma_r: float = 10.0) -> np.ndarray:
    """Approach states at T_p = 14.6 h dispersed by errors 50 h before perilune (midcourse leftovers)."""
    x_up = hyperbola_before_perilune(50.0 * H)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        y = x_up + np.concatenate([rng.normal(size=3) * sigma_r, rng.normal(size=3) * sigma_v])
        r, v = kepler_step(MU_MOON, y[:3], y[3:], (50.0 - 14.6) * H)
        out.append(np.concatenate([r, v]))
    return np.array(out)


def star_near_90_degrees(x) -> np.ndarray:
    """A star in the orbit plane, 90 deg from the nominal range vector (§4.1)."""
    r_hat = x[:3] / np.linalg.norm(x[:3])
    h = np.cross(x[:3], x[3:])
    return np.cross(h / np.linalg.norm(h), r_hat)


def test_fixed_angle_approach_law_reproduces_the_closed_form_dv_on_a_one_parameter_family():
    """Members displaced along the star line only: D measures the whole deviation, the faired r_p(D), V_p(D)
    are exact to the fit, so the onboard law gives [A3]'s dV of each member's own conic."""
    star = star_near_90_degrees(NOMINAL)
    offsets = np.linspace(-300.0, 300.0, 41)
    members = np.array([NOMINAL + np.concatenate([-o * star, np.zeros(3)]) for o in offsets])
    cal = calibrate_approach(NOMINAL, members, star, MU_MOON, R_PN, degree=4)
    assert np.allclose(cal.d, offsets, atol=1e-6)  # D = -s . (r_a - r_n) [A1]
    for x in members[::5]:
        law = approach_maneuver(cal, star_angle(x, star), r_l_measured=float(np.linalg.norm(x[:3])))
        r_l, v_l = np.linalg.norm(x[:3]), np.linalg.norm(x[3:])
        closed = approach_dv(r_l, v_l, flight_path_angle(x), in_plane_lambda(x, cal.direction), R_PN, MU_MOON)
        assert law.magnitude == pytest.approx(closed[0], abs=2e-3 * abs(closed[0]) + 1e-7)
        y = x.copy()
        y[3:] += law.dv
        assert flown_perilune(y) == pytest.approx(R_PN, abs=0.5)


def test_fixed_angle_approach_on_a_dispersed_ensemble_controls_perilune_radius():
    star = star_near_90_degrees(NOMINAL)
    assert math.degrees(star_angle(NOMINAL, star)) == pytest.approx(90.0)
    cal = calibrate_approach(NOMINAL, upstream_ensemble(300, 4), star, MU_MOON, R_PN)
    before, after, diff, size = [], [], [], []
    for x in upstream_ensemble(60, 5):
        law = approach_maneuver(cal, star_angle(x, star))  # near the SOI: [A2], no range needed
        y = x.copy()
        y[3:] += law.dv
        before.append(perilune(x, MU_MOON)[0] - R_PN)
        after.append(perilune(y, MU_MOON)[0] - R_PN)
        exact = required_dv_along(x, cal.direction, MU_MOON, R_PN)
        diff.append(law.magnitude - exact)
        size.append(exact)
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    # measured: 116 km rms before, ~10 km after; the law's dV within ~0.25 m/s rms of the exact 2.8 m/s
    assert rms(after) < 0.15 * rms(before)
    assert rms(diff) < 0.15 * rms(size)


def test_k_ratio_second_correction_reduces_the_perilune_error_left_by_the_first():
    star = star_near_90_degrees(NOMINAL)
    cal = calibrate_approach(NOMINAL, upstream_ensemble(300, 4), star, MU_MOON, R_PN)
    dt = 10.0 * H  # from T_p = 14.6 h to 4.6 h
    nominal2 = np.concatenate(kepler_step(MU_MOON, NOMINAL[:3], NOMINAL[3:], dt))
    direction2 = approach_direction(nominal2, math.pi / 2)

    def after_first(members):
        rows = []
        for x in members:
            first = approach_maneuver(cal, star_angle(x, star))
            y = x.copy()
            y[3:] += first.dv
            y2 = np.concatenate(kepler_step(MU_MOON, y[:3], y[3:], dt))
            d2 = star_deviation(np.linalg.norm(y2[:3]), star_angle(y2, star), np.linalg.norm(nominal2[:3]),
                                star_angle(nominal2, star))  # [A1]: close in, with the range
            exact2 = required_dv_along(y2, direction2, MU_MOON, R_PN)
            rows.append((first.d, d2, exact2, perilune(y, MU_MOON)[0], y2))
        return rows

    rows = after_first(upstream_ensemble(300, 4))
    d1, d2, dv2, rp1 = (np.array([r[k] for r in rows]) for k in range(4))
    err = np.abs(rp1 - R_PN)
    second = calibrate_second_correction(d1, d2, dv2, err < np.percentile(err, 20), direction2)
    assert 0.2 < second.k < 0.6  # the report's K: 0.29 and 0.4
    one, two = [], []
    for d1_i, d2_i, _, rp1_i, y2 in after_first(upstream_ensemble(60, 5)):
        y = y2.copy()
        y[3:] += second.dv(d1_i, d2_i)
        one.append(rp1_i - R_PN)
        two.append(perilune(y, MU_MOON)[0] - R_PN)
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    assert rms(two) < 0.9 * rms(one)  # measured ~ -20 %; the report halves it on its n-body ensemble


def test_folded_second_midcourse_reproduces_the_printed_number():
    assert folded_dv_add(1000.0) * 1000.0 == pytest.approx(-1.3)  # [M9]: -1.3 m/s for 1000 km


# ---- midcourse --------------------------------------------------------------------------------

X_INJ = np.array([6563.0, 0.0, 0.0, 0.0, 10.95 * math.cos(0.5), 10.95 * math.sin(0.5)])  # ~70 h to 377,000 km


def test_second_midcourse_reduced_form_m6_equals_m4():
    r, v, phi = kepler_stm(MU_EARTH, *kepler_step(MU_EARTH, X_INJ[:3], X_INJ[3:], 10.0 * H), 50.0 * H)
    dx = np.array([40.0, -25.0, 10.0, 0.0, 0.0, 0.0])
    m4, m6 = second_midcourse(phi, dx)
    assert np.allclose(m4, m6, rtol=1e-7, atol=0.0)
    # and it nulls the aim-point velocity deviation left by the FTA first correction
    p1, p2 = phi[:3, :3], phi[:3, 3:]
    dv_after = -np.linalg.solve(p2, p1 @ dx[:3])  # eq. (2)
    dev_s = phi @ np.concatenate([dx[:3], dv_after])
    assert np.allclose(dev_s[:3], 0.0, atol=1e-9) and np.allclose(dev_s[3:] + m4, 0.0, atol=1e-12)


@pytest.fixture(scope="module")
def calibration():
    rng = np.random.default_rng(1)
    deviations = np.hstack([rng.normal(size=(200, 3)) * 3.0, rng.normal(size=(200, 3)) * 3e-3])  # 3 km, 3 m/s
    return calibrate_midcourse(ConicPropagator("Earth", MU_EARTH), 0.0, X_INJ, deviations, 9.5 * H, 10.0 * H,
                               60.0 * H)


def test_preflight_calibration_finds_a_strong_range_correlation_and_one_direction(calibration):
    assert calibration.correlation > 0.99  # fig. 1's "strong correlation" (measured 0.9995)
    along = calibration.dv @ calibration.direction
    assert np.sqrt(np.mean(along**2)) > 0.9 * np.sqrt(np.mean(np.sum(calibration.dv**2, axis=1)))
    x_burn = kepler_step(MU_EARTH, X_INJ[:3], X_INJ[3:], 10.0 * H)
    nominal = np.concatenate(x_burn)
    u = direction_from_angles(calibration.beta, calibration.delta, nominal)
    assert np.allclose(u, calibration.direction, atol=1e-12)
    assert direction_angles(u, nominal) == pytest.approx((calibration.beta, calibration.delta), abs=1e-12)
    for dr in (-500.0, 0.0, 300.0, 2000.0):  # the table follows the faired line, and extrapolates it
        assert calibration.gain.lookup(dr) == pytest.approx(np.polynomial.polynomial.polyval(
            dr, calibration.gain.coefficients), abs=1e-12)


def test_onboard_fixed_angle_midcourse_from_a_range_measurement_shrinks_the_aim_point_miss(calibration):
    prop = ConicPropagator("Earth", MU_EARTH)
    aim = prop.propagate(0.0, X_INJ, 60.0 * H).x1
    rng = np.random.default_rng(2)
    miss_before, miss_after, miss_noisy = [], [], []
    for _ in range(40):
        x = X_INJ + np.concatenate([rng.normal(size=3) * 3.0, rng.normal(size=3) * 3e-3])
        fix, burn = prop.propagate(0.0, x, 9.5 * H).x1, prop.propagate(0.0, x, 10.0 * H).x1
        r_m = float(np.linalg.norm(fix[:3]))
        for out, noise in ((miss_after, 0.0), (miss_noisy, 22.0 * rng.normal())):
            y = burn.copy()
            y[3:] += fixed_angle_midcourse(calibration, r_m + noise)
            out.append(np.linalg.norm(prop.propagate(10.0 * H, y, 60.0 * H).x1[:3] - aim[:3]))
        miss_before.append(np.linalg.norm(prop.propagate(10.0 * H, burn, 60.0 * H).x1[:3] - aim[:3]))
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    # measured: ~5800 km rms uncorrected, ~310 km with the fixed-angle law (the approximation error)
    assert rms(miss_after) < 0.1 * rms(miss_before)
    assert rms(miss_noisy) < 0.2 * rms(miss_before)  # sigma_r,mc = 22 km (Table I) is tolerable


def test_fair_reports_the_scatter_about_the_line():
    table = fair([0.0, 1.0, 2.0, 3.0], [0.1, 0.9, 2.1, 2.9])  # y = 0.06 + 0.96 x, residuals +-0.04, +-0.12
    assert table.rms_scatter == pytest.approx(math.sqrt(0.008), abs=1e-12)
    assert table.lookup(10.0) == pytest.approx(np.polynomial.polynomial.polyval(10.0, table.coefficients))
