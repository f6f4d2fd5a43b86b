"""Orbit insertion (mis.stdlib.insertion): COPINS and NONINS land on the requested orbit (propagated
and read back), the tangent modifications are tangent, and MAESTRO's retro strategies give the
post-retro orbits their geometry predicts on constructed hyperbolas."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from mis.stdlib.conics import Elements, cartesian_to_keplerian, keplerian_to_cartesian
from mis.stdlib.insertion import (
    SolidRetro,
    _tangent_ellipses,
    coplanar_insertion,
    nonplanar_insertion,
    optimise_retro,
    ra_dec,
    retro_at_periapsis,
    retro_fixed_attitude,
    retro_in_plane_at_radius,
    retro_out_of_plane,
)
from mis.stdlib.propagators.conic import ConicPropagator
from mis.stdlib.trims import trim_cost

MU = 4902.800076  # the Moon
TWO_PI = 2.0 * math.pi


def hyperbola(rp: float, c3: float, i: float, raan: float, argp: float,
              nu: float) -> tuple[np.ndarray, Elements]:
    a = -MU / c3
    el = Elements(a, 1.0 - rp / a, i, raan, argp, nu)
    return keplerian_to_cartesian(el, MU), el


def after(ins) -> Elements:
    """Fly the approach conic to the insertion epoch, apply dv there, read the elements back."""
    return cartesian_to_keplerian(ins.x_before + np.concatenate([np.zeros(3), ins.dv]), MU)


def flown(x0, ins) -> np.ndarray:
    return ConicPropagator("Moon", MU).propagate(0.0, x0, ins.t).x1


def angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, TWO_PI))


# ---- COPINS ----------------------------------------------------------------------------------


def test_coplanar_insertion_lands_on_the_requested_ellipse():
    x0, el_h = hyperbola(2000.0, 0.64, math.radians(30.0), 0.7, 1.0, math.radians(-100.0))
    ins = coplanar_insertion(x0, MU, 4000.0, 0.6, 2.5)  # apoapsis toward the incoming leg: they cross
    assert ins.feasible and ins.option == 0 and ins.dt > 0.0
    assert np.allclose(flown(x0, ins), ins.x_before, rtol=0, atol=1e-7)  # the epoch is on the approach
    el = after(ins)
    assert el.a == pytest.approx(4000.0, rel=1e-10) and el.e == pytest.approx(0.6, abs=1e-11)
    assert angle_diff(el.argp, el_h.argp + 2.5) < 1e-10  # periapsis d_omega ahead
    assert el.i == pytest.approx(el_h.i, abs=1e-12) and angle_diff(el.raan, el_h.raan) < 1e-12


def test_coplanar_insertion_takes_the_cheaper_of_two_intersections():
    x0, el_h = hyperbola(2000.0, 0.64, math.radians(30.0), 0.7, 1.0, math.radians(-100.0))
    ins = coplanar_insertion(x0, MU, 4000.0, 0.6, 2.5)
    # both crossings, by brute force along the branch ahead, and the dv at each
    th = np.linspace(el_h.nu, math.acos(-1.0 / el_h.e) - 1e-6, 400001)
    gap = 4000.0 * 0.64 / (1 + 0.6 * np.cos(th - 2.5)) - el_h.p / (1 + el_h.e * np.cos(th))
    crossings = th[:-1][np.sign(gap[:-1]) != np.sign(gap[1:])]
    assert len(crossings) == 2
    dvs = []
    for nu in crossings:
        x_h = keplerian_to_cartesian(Elements(el_h.a, el_h.e, el_h.i, el_h.raan, el_h.argp, nu), MU)
        x_e = keplerian_to_cartesian(Elements(4000.0, 0.6, el_h.i, el_h.raan, el_h.argp + 2.5, nu - 2.5), MU)
        dvs.append(float(np.linalg.norm(x_e[3:] - x_h[3:])))
    assert np.linalg.norm(ins.dv) == pytest.approx(min(dvs), rel=1e-4)
    assert max(dvs) - min(dvs) > 1e-3  # km/s: a real choice


def _max_gap(p_h, e_h, omega, a, e) -> float:
    """max over the hyperbola's branch of r_E(th) - r_H(th): zero where an ellipse inside touches it."""
    th = np.linspace(-math.acos(-1.0 / e_h) + 1e-3, math.acos(-1.0 / e_h) - 1e-3, 20001)
    return float(np.max(a * (1 - e * e) / (1 + e * np.cos(th - omega)) - p_h / (1 + e_h * np.cos(th))))


def _direct_tangents(p_h, e_h, omega, ecc, a_lo, a_hi) -> list[float]:
    """The a where the family (a, ecc(a)) first touches the hyperbola, by scanning and brentq."""
    grid = np.linspace(a_lo, a_hi, 300)
    gaps = [_max_gap(p_h, e_h, omega, a, ecc(a)) for a in grid]
    pieces = zip(grid[:-1], grid[1:], gaps[:-1], gaps[1:], strict=True)
    return [brentq(lambda a: _max_gap(p_h, e_h, omega, a, ecc(a)), lo, hi, xtol=1e-9)
            for lo, hi, g0, g1 in pieces if g0 < 0.0 <= g1]


def test_corrected_copins_quadratics_give_tangent_ellipses():
    """COPINS (9) (with its printed b corrected to c), (11) and (13) against a direct search for the
    tangent ellipse, holding r_p, r_a or e of a desired ellipse (a 3000, e 0.4) inside the hyperbola."""
    p_h, e_h, omega, a_d, e_d = 2000.0 * 2.261, 1.261, 0.3, 3000.0, 0.4
    found = _tangent_ellipses(p_h, e_h, omega, a_d, e_d)
    r_p, r_a = a_d * (1 - e_d), a_d * (1 + e_d)
    direct = {  # W (§4.5.2 numbering) -> the tangent ellipses found by the direct search
        2: _direct_tangents(p_h, e_h, omega, lambda a: 1 - r_p / a, r_p * 1.001, 15000.0),  # hold r_p (9)
        1: _direct_tangents(p_h, e_h, omega, lambda a: r_a / a - 1, 0.5 * r_a * 1.001, r_a),  # hold r_a (11)
        3: _direct_tangents(p_h, e_h, omega, lambda a: e_d, 100.0, 8000.0),  # hold e (13)
    }
    assert all(direct.values())  # each family touches the hyperbola somewhere on its branch
    for weight, roots in direct.items():
        quadratic = sorted(a for a, _, w in found if w == weight)
        for a_direct in roots:
            assert any(abs(a - a_direct) < 1e-4 * a_direct for a in quadratic), (weight, quadratic, roots)


def test_no_intersection_gives_the_least_loss_tangent_insertion():
    x0, el_h = hyperbola(2000.0, 0.64, math.radians(30.0), 0.7, 1.0, math.radians(-100.0))
    ins = coplanar_insertion(x0, MU, 3000.0, 0.4, 0.3)  # inside the hyperbola: no crossing
    assert ins.feasible and ins.option in (1, 2, 3)
    el = after(ins)
    v = ins.x_before[3:]
    assert np.linalg.norm(np.cross(v, ins.dv)) < 1e-6 * np.linalg.norm(v) * np.linalg.norm(ins.dv)  # tangent
    held = {1: el.ra - 4200.0, 2: el.rp - 1800.0, 3: el.e - 0.4}[ins.option]
    assert abs(held) < 1e-6
    loss = ins.option * (abs(el.rp - 1800.0) + abs(el.ra - 4200.0))  # (4.56)
    assert ins.loss == pytest.approx(loss, rel=1e-6)


# ---- NONINS ----------------------------------------------------------------------------------


def test_nonplanar_insertion_lands_in_the_requested_plane():
    x0, _ = hyperbola(2500.0, 0.6, math.radians(30.0), 0.7, 1.0, math.radians(-120.0))
    i, raan, argp = math.radians(60.0), math.radians(100.0), math.radians(30.0)
    ins = nonplanar_insertion(x0, MU, 3000.0, 0.2, i, raan, argp)
    assert ins.feasible and ins.option in (1, 2, 3)
    assert np.allclose(flown(x0, ins), ins.x_before, rtol=0, atol=1e-7)
    el = after(ins)
    assert el.i == pytest.approx(i, abs=1e-11) and angle_diff(el.raan, raan) < 1e-11
    assert angle_diff(el.argp, argp) < 1e-9  # the modified ellipse keeps the desired omega
    held = {1: el.rp - 2400.0, 2: el.ra - 3600.0, 3: el.e - 0.2}[ins.option]  # NONINS (10), (11), (12)
    assert abs(held) < 1e-6
    assert el.a == pytest.approx(ins.elements.a, rel=1e-10)


def test_nonplanar_insertion_into_the_plane_already_flown_is_refused():
    x0, el_h = hyperbola(2500.0, 0.6, math.radians(30.0), 0.7, 1.0, math.radians(-120.0))
    ins = nonplanar_insertion(x0, MU, 3000.0, 0.2, el_h.i, el_h.raan, 0.0)
    assert not ins.feasible and "coplanar" in ins.reason


# ---- MAESTRO's solid retro -------------------------------------------------------------------


def test_solid_retro_dv_falls_with_the_mass_at_ignition():
    retro = SolidRetro(impulse=120.0, propellant=50.0, case=8.0)  # kN s, kg
    assert retro.dv(300.0) == pytest.approx(2.4 * math.log(300.0 / 250.0), rel=1e-14)
    assert retro.dv(290.0) > retro.dv(300.0)  # more midcourse fuel burned: a hotter retro
    assert retro.mass_after(300.0) == pytest.approx(242.0)


def test_anti_velocity_retro_at_periapsis_circularises_maestros_example():
    """§2.6(c): C3 = 0.6, dv = 0.7 circularise at mu/r_p = [dv + sqrt(2 dv^2 - C3)]^2: 2829 km."""
    r_p = MU / (0.7 + math.sqrt(2 * 0.49 - 0.6)) ** 2
    assert r_p == pytest.approx(2829.0, abs=0.5)
    x0, _ = hyperbola(r_p, 0.6, math.radians(110.0), 0.2, 0.4, math.radians(-90.0))
    firing = retro_at_periapsis(MU, x0, 0.0, 0.7)
    assert firing.elements.e < 1e-10 and firing.elements.a == pytest.approx(r_p, rel=1e-10)


def test_out_of_plane_retro_at_periapsis_circularises_and_tilts_the_plane():
    """Appendix D (5)-(8): an overburn turned out of plane by A leaves a circle tilted by beta."""
    r_p, c3, dv, i0 = 2829.0, 0.6, 0.75, math.radians(110.0)
    x0, _ = hyperbola(r_p, c3, i0, 0.2, 0.4, math.radians(-90.0))
    v_p, v_c = math.sqrt(c3 + 2 * MU / r_p), math.sqrt(MU / r_p)
    cos_a = (v_c**2 - dv**2 - v_p**2) / (2 * v_p * dv)
    beta = math.asin(dv * math.sqrt(1 - cos_a**2) / v_c)  # (8)
    for i_d, sign in ((math.radians(120.0), 1.0), (math.radians(100.0), -1.0)):
        firing = retro_out_of_plane(MU, x0, 0.0, dv, i_d)
        assert firing.elements.e < 1e-10 and firing.elements.a == pytest.approx(r_p, rel=1e-10)
        # the plane turns by beta about the periapsis radius, and its inclination toward i_d
        h0 = np.cross(firing.x_before[:3], firing.x_before[3:])
        h1 = np.cross(firing.x_after[:3], firing.x_after[3:])
        tilt = math.acos(float(h0 @ h1) / (np.linalg.norm(h0) * np.linalg.norm(h1)))
        assert tilt == pytest.approx(beta, rel=1e-10)
        assert sign * (firing.elements.i - i0) > 0.0


def test_in_plane_retro_at_the_target_radius_circularises_there():
    """Appendix E: with dv = dv_c(r_d) = sqrt(C3 + 3 mu/r - 2 h sqrt(mu/r^3)) fired at r_d before
    periapsis the post-retro orbit is the circle r_d, in the approach plane."""
    r_p, c3, r_d = 2000.0, 0.6, 2838.0
    h = r_p * math.sqrt(c3 + 2 * MU / r_p)
    dv = math.sqrt(c3 + 3 * MU / r_d - 2 * h * math.sqrt(MU / r_d**3))
    x0, el_h = hyperbola(r_p, c3, math.radians(110.0), 0.2, 0.4, math.radians(-120.0))
    firing = retro_in_plane_at_radius(MU, x0, 0.0, dv, r_d)
    assert np.linalg.norm(firing.x_before[:3]) == pytest.approx(r_d, rel=1e-12)
    assert firing.t < 0.0 or cartesian_to_keplerian(firing.x_before, MU).nu < 0.0  # before periapsis
    assert firing.elements.e < 1e-9 and firing.elements.a == pytest.approx(r_d, rel=1e-9)
    # In the plane up to the conditioning of the corner: this dv makes cos a = -1 exactly, so rounding
    # of size delta leaves sin a = sqrt(2 delta) and tilts the plane by dv sqrt(2 delta) / v_c. delta is
    # a few eps times the cancellation in dv^2 = C3 + 3 mu/r - 2 h sqrt(mu/r^3); with 8 roundings each
    # that bounds the tilt on any IEEE machine (~1.4e-7 rad; one CPU gives < 1e-12, another 6.3e-8).
    cancellation = (c3 + 3 * MU / r_d + 2 * h * math.sqrt(MU / r_d**3)) / dv**2
    delta = 8 * cancellation * np.finfo(float).eps
    tilt = dv * math.sqrt(2 * delta) / math.sqrt(MU / r_d)
    assert tilt < 2e-7  # 3.4e-6 deg: no plane change
    assert firing.elements.i == pytest.approx(el_h.i, abs=tilt)


def test_optimised_retro_needs_no_more_trim_than_the_fixed_strategies():
    """Appendix B's worked example hyperbola (true lunar equator), RAE-B's orbit r_d = 2838 km,
    i_d = 116.5 deg, an overburning retro of 0.72 km/s."""
    el = Elements(-7880.09, 1.392407, math.radians(120.335), math.radians(-74.131) % TWO_PI,
                  math.radians(139.715), math.radians(-60.0))
    x0 = keplerian_to_cartesian(el, MU)
    r_d, i_d, dv = 2838.0, math.radians(116.5), 0.72
    fixed = [retro_at_periapsis(MU, x0, 0.0, dv), retro_out_of_plane(MU, x0, 0.0, dv, i_d),
             retro_in_plane_at_radius(MU, x0, 0.0, dv, r_d, i_d=i_d)]
    costs = [trim_cost(MU, f.x_after, r_d, i_d).total for f in fixed]
    best = optimise_retro(MU, x0, 0.0, dv, r_d, i_d)
    assert best.trim.total <= min(costs)
    assert best.trim.total < 0.5 * costs[0]  # well below the early anti-velocity model
    assert np.linalg.norm(best.dv) == pytest.approx(dv, rel=1e-14)  # the fixed impulse, re-aimed


def test_fixed_attitude_retro_at_the_anti_velocity_attitude_is_the_periapsis_circle():
    """§2.6(c)'s circularising retro held at the anti-velocity attitude of periapsis: the least trim
    into the circle it makes (r_d = r_p, the approach plane) is zero, fired at periapsis."""
    r_p = MU / (0.7 + math.sqrt(2 * 0.49 - 0.6)) ** 2
    x0, el = hyperbola(r_p, 0.6, math.radians(110.0), 0.2, 0.4, math.radians(-60.0))
    x_p = keplerian_to_cartesian(Elements(el.a, el.e, el.i, el.raan, el.argp, 0.0), MU)
    ra, dec = ra_dec(-x_p[3:])
    firing = retro_fixed_attitude(MU, x0, 0.0, 0.7, ra, dec, r_p, el.i)
    assert firing.trim.total < 1e-6  # km/s
    assert abs(math.remainder(cartesian_to_keplerian(firing.x_before, MU).nu, TWO_PI)) < 1e-3
    assert firing.elements.e < 1e-6 and firing.attitude == pytest.approx((ra, dec), abs=1e-12)


def test_fixed_attitude_retro_fires_where_a_dense_independent_search_finds_the_least_trim():
    """Off the anti-velocity attitude by 3 deg and 2 deg: the firing point against a brute-force
    search of 3001 firing anomalies, each state built from the hyperbola's elements (not by
    stepping along it)."""
    el = Elements(-7880.09, 1.392407, math.radians(120.335), math.radians(-74.131) % TWO_PI,
                  math.radians(139.715), math.radians(-60.0))
    x0 = keplerian_to_cartesian(el, MU)
    x_p = keplerian_to_cartesian(Elements(el.a, el.e, el.i, el.raan, el.argp, 0.0), MU)
    ra0, dec0 = ra_dec(-x_p[3:])
    ra, dec, dv, r_d, i_d = ra0 + math.radians(3.0), dec0 - math.radians(2.0), 0.72, 2838.0, math.radians(116.5)
    firing = retro_fixed_attitude(MU, x0, 0.0, dv, ra, dec, r_d, i_d)
    u = np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])
    best = (math.inf, 0.0)
    for nu in np.linspace(-math.radians(30.0), math.radians(30.0), 3001):
        x = keplerian_to_cartesian(Elements(el.a, el.e, el.i, el.raan, el.argp, float(nu)), MU)
        try:
            cost = trim_cost(MU, x + np.concatenate([np.zeros(3), dv * u]), r_d, i_d).total
        except ValueError:
            continue
        best = min(best, (cost, float(nu)))
    assert firing.trim.total <= best[0] + 1e-9
    assert firing.trim.total == pytest.approx(best[0], abs=2e-5)  # the grid samples a kinked minimum
    nu_fire = cartesian_to_keplerian(firing.x_before, MU).nu
    assert abs(math.remainder(nu_fire - best[1], TWO_PI)) < math.radians(0.05)


def test_fixed_attitude_retro_along_the_velocity_captures_nothing():
    x0, el = hyperbola(2829.0, 0.6, math.radians(110.0), 0.2, 0.4, math.radians(-60.0))
    x_p = keplerian_to_cartesian(Elements(el.a, el.e, el.i, el.raan, el.argp, 0.0), MU)
    with pytest.raises(ValueError, match="no firing within 30 deg"):
        retro_fixed_attitude(MU, x0, 0.0, 0.7, *ra_dec(x_p[3:]), 2838.0, el.i)
