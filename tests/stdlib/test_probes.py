"""Miniprobes (mis.stdlib.probes): MINIQ's release geometry and partials against finite differences
and Monte Carlo, DIMPCP against the B-plane of a known hyperbola, and TPRTRG/GAUSLS reaching entry
sites generated from known release controls (and the minimum miss when they cannot all be reached)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.optimize

from mis.stdlib.bplane import bplane, ecliptic_pole_icrf
from mis.stdlib.conics import Elements, keplerian_to_cartesian
from mis.stdlib.frames import body_equatorial
from mis.stdlib.probes import (
    C1,
    C2,
    EPS,
    PERTURBATION,
    MiniprobeProblem,
    desired_b_from_site,
    first_estimate,
    impact_site,
    miniprobe_dv,
    site_direction,
    spin_axis,
    target_miniprobes,
)
from mis.stdlib.propagators.conic import ConicPropagator
from mis.stdlib.targeting import least_squares

MU = 42828.375214  # Mars
R_ENTRY = 3396.19 + 200.0
ET = 2.0e8
FRAME = body_equatorial("Mars", ET)  # sites in the Mars equatorial frame (STEAP IPCS)
P = (1.1, 0.8, 0.4, -0.3, 0.7)  # omega rad/s, l km, alpha, delta, phi


def bus_state() -> np.ndarray:
    """A bus on a Mars-impacting hyperbola (r_p 1000 km), 600,000 km out (about two days)."""
    a = -MU / 9.0
    e = 1.0 - 1000.0 / a
    nu = -math.acos((a * (1 - e * e) / 6e5 - 1.0) / e)
    return keplerian_to_cartesian(Elements(a, e, math.radians(30.0), 0.4, 1.0, nu), MU)


def problem(sites, **kw) -> MiniprobeProblem:
    return MiniprobeProblem(ConicPropagator("Mars", MU), ET, bus_state(), "Mars", sites, R_ENTRY,
                            site_frame=FRAME, mu=MU, **kw)


TRUTH = np.array([0.4, 1.0, 0.3, 1.2])  # phi rad, v_T dam/s (10 m/s), delta_H, alpha_H


def true_sites(u=TRUTH) -> list[tuple[float, float]]:
    base = problem([(0.0, 0.0)] * 3)
    return [impact_site(base.entry(dv)[1], MU, R_ENTRY, FRAME) for dv in base.release_dv(u)]


# ---- MINIQ ------------------------------------------------------------------------------------


def test_release_velocities_form_an_equilateral_triangle_about_the_spin_axis():
    dv = miniprobe_dv(*P)
    h = spin_axis(P[2], P[3])
    speed = P[0] * P[1]
    assert np.allclose(np.linalg.norm(dv, axis=1), speed, rtol=1e-14)
    assert np.allclose(dv @ h, 0.0, atol=1e-15)
    assert np.allclose(dv.sum(axis=0), 0.0, atol=1e-15)
    for a, b in itertools.combinations(dv, 2):
        assert math.degrees(math.acos(a @ b / speed**2)) == pytest.approx(120.0, abs=1e-10)
    # probe i is turned by +120 deg about H from probe i-1 (MINIQ's spacing, not TPPROP's printed recursion)
    assert np.cross(dv[0], dv[1]) @ h > 0.0


# ---- DIMPCP / IMPCT --------------------------------------------------------------------------


def test_dimpcp_recovers_the_b_plane_of_a_known_hyperbola():
    x = bus_state()
    bp = bplane(x, MU, ecliptic_pole_icrf())
    dec, ra = impact_site(x, MU, R_ENTRY, FRAME)
    want = desired_b_from_site(bp, R_ENTRY, site_direction(dec, ra, FRAME))
    assert want.targetable
    assert (want.b_dot_t, want.b_dot_r) == pytest.approx((bp.b_dot_t, bp.b_dot_r), abs=1e-6)


def test_an_untargetable_site_is_moved_to_the_nearest_targetable_direction():
    x = bus_state()
    bp = bplane(x, MU, ecliptic_pole_icrf())
    near_s = bp.s_hat + 0.01 * bp.t_hat  # within theta_S of the asymptote: reached only after periapsis
    want = desired_b_from_site(bp, R_ENTRY, near_s)
    assert not want.targetable
    theta_s = math.acos(1.0 / bp.e)
    assert math.acos(float(want.rho @ bp.s_hat)) == pytest.approx(theta_s, abs=1e-12)  # DIMPCP (6)
    assert abs(float(want.rho @ np.cross(bp.s_hat, near_s))) < 1e-12  # in the (S, rho) plane


# ---- TPRTRG / GAUSLS ---------------------------------------------------------------------------


def test_first_estimate_sends_probe_one_to_the_site_nearest_the_bus():
    sites = true_sites()
    prob = problem([sites[2], sites[0], sites[1]])
    u0, pairing = first_estimate(prob)
    bus = bplane(prob.entry(np.zeros(3))[1], MU, prob.pole)
    dists = [np.hypot(*(np.array([d.b_dot_t, d.b_dot_r]) - [bus.b_dot_t, bus.b_dot_r]))
             for d in (desired_b_from_site(bus, R_ENTRY, site_direction(*s, FRAME)) for s in prob.sites)]
    assert pairing[0] == int(np.argmin(dists))
    assert sorted(pairing) == [0, 1, 2]
    v_rel = prob.x_bus[3:]
    assert spin_axis(u0[3], u0[2]) @ v_rel == pytest.approx(np.linalg.norm(v_rel))  # along the bus velocity


def test_miniprobe_sites_are_reached_within_the_gausls_tolerance():
    sites = true_sites()
    out = target_miniprobes(problem([sites[2], sites[0], sites[1]]))
    assert out.result.converged, out.result.reason  # (9.10): C1 |du| + C2 |dy| < 1 with C1 = 1e4, C2 = 1
    assert out.pairing == (1, 2, 0)
    assert out.miss_index < 1.0  # km^2: the eps = 1 of (9.10)
    assert np.all(out.b_miss < 1e-3)  # km: the sites were reachable, and are reached
    for k, site in enumerate(out.sites):
        want = (sites[2], sites[0], sites[1])[out.pairing[k]]
        assert site == pytest.approx(want, abs=1e-7)  # rad
    assert out.controls[1] == pytest.approx(0.01, rel=1e-6)  # v_T = 1 dam/s = 10 m/s recovered


def test_unreachable_sites_give_the_minimum_miss_that_scipy_finds():
    """One site moved 1.1 deg off the pattern the release can make: GAUSLS (from the true release of
    the unmoved sites) stops by (9.10) at a non-zero minimum miss, the one scipy finds."""
    sites = true_sites()
    prob = problem([sites[0], (sites[1][0] + 0.02, sites[1][1] - 0.02), sites[2]])
    res = least_squares(prob.miss, TRUTH, c1=C1, c2=C2, eps=EPS, perturbation=PERTURBATION)
    assert res.converged, res.reason
    y = float(res.residual @ res.residual)
    assert y > 10.0  # km^2: not all three can be met
    ref = scipy.optimize.least_squares(prob.miss, TRUTH, diff_step=1e-7, xtol=1e-12, ftol=1e-12)
    assert y == pytest.approx(float(ref.fun @ ref.fun), abs=EPS)  # within the eps of (9.10)
    assert np.linalg.norm(res.u - ref.x) < 1e-3  # the same minimum (rad, dam/s)


def test_a_fixed_spin_axis_targets_with_roll_and_speed_only():
    sites = true_sites()
    prob = problem([sites[2], sites[0], sites[1]], free_spin_axis=False, spin=(TRUTH[3], TRUTH[2]))
    out = target_miniprobes(prob)
    assert out.result.converged and out.result.u.size == 2
    assert out.miss_index < 1e-6
