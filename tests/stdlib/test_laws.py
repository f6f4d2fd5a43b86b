"""Nonlinear midcourse laws (mis.stdlib.laws): on a lunar approach conic each law converges and the
corrected state, propagated, meets its targets; MFG is the minimum-norm correction (no FTA arrival
time does better, and it lies in the critical plane); the retro laws leave the circular orbit they
promise when insertion's retro strategies are fired on the propagated approach; the fixed-attitude
scan recovers a known ignition time and magnitude; and one MFG on an Earth-Moon patched conic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mis.stdlib.bplane import bplane
from mis.stdlib.burns import fuel_for_dv
from mis.stdlib.conics import Elements, cartesian_to_keplerian, keplerian_to_cartesian
from mis.stdlib.guidance import bplane_partials, two_vbp_policy
from mis.stdlib.insertion import (
    SolidRetro,
    retro_at_periapsis,
    retro_in_plane_at_radius,
    retro_out_of_plane,
)
from mis.stdlib.kepler import kepler_stm
from mis.stdlib.laws import (
    FixedArrivalPosition,
    FixedAttitude,
    FixedTargetEnergy,
    FixedTimeOfArrival,
    FlybyContext,
    MinimumMidcourseFuel,
    MinimumTotalFuel,
    VariableApproachDistance,
    VariableTargetEnergy,
    VariableTargetInclination,
    vad_periapsis,
    vti_aims,
)
from mis.stdlib.propagators.base import EventSpec
from mis.stdlib.propagators.conic import ConicPropagator, PatchedConicPropagator

MU = 4902.800076
Z = np.array([0.0, 0.0, 1.0])
DAY = 86400.0
R_D, I_D = 2838.0, math.radians(121.0)  # RAE-B's circular lunar orbit
AIM = {"r_ca": R_D, "inclination": I_D}
MASS = 330.0  # kg before the midcourse
OVERBURN = SolidRetro(impulse=2.8 * 80.0, propellant=80.0)  # ~0.78 km/s > v_p - v_c = 0.70 km/s
UNDERBURN = SolidRetro(impulse=2.8 * 70.0, propellant=70.0)  # ~0.67 km/s


def approach(r0: float, rp: float = R_D, c3: float = 0.6, i: float = I_D) -> np.ndarray:
    a = -MU / c3
    e = 1.0 - rp / a
    nu = -math.acos((a * (1.0 - e * e) / r0 - 1.0) / e)
    return keplerian_to_cartesian(Elements(a, e, i, 0.4, 0.7 + math.pi, nu), MU)


TRUTH = approach(200_000.0)  # aimed exactly at (R_D, I_D); B . K > 0, so IMPACT's signed i is +121 deg
ERROR = np.array([0.0, 0.0, 0.0, 0.002, -0.0015, 0.001])  # a 2.7 m/s velocity error
X = TRUTH + ERROR
PROP = ConicPropagator("Moon", MU)
CTX = FlybyContext("Moon", max_duration=10 * DAY, mu=MU, pole=Z, equator_pole=Z, mass=MASS, isp=226.0)


def at_periapsis(dv, t_ig: float = 0.0, x=X) -> tuple[float, np.ndarray]:
    """Fly the corrected state to periapsis (the integrated closest approach)."""
    x1 = np.asarray(x, float).copy()
    if t_ig:
        x1 = PROP.propagate(0.0, x1, t_ig).x1
    x1[3:] += dv
    arc = PROP.propagate(t_ig, x1, t_ig + 10 * DAY, events=[EventSpec("periapsis", "Moon", terminal=True)])
    assert arc.stopped_by is not None and arc.stopped_by.spec.kind == "periapsis"
    return arc.t1, arc.x1


def inclination(x) -> float:
    h = np.cross(x[:3], x[3:])
    return math.acos(h[2] / np.linalg.norm(h))


def retro_dv(retro: SolidRetro, dv) -> float:
    return retro.dv(MASS - fuel_for_dv(MASS, float(np.linalg.norm(dv)), 226.0))


@pytest.fixture(scope="module")
def mfg():
    return MinimumMidcourseFuel(AIM).correct(PROP, 0.0, X, CTX)


def test_mfg_meets_periapsis_radius_and_inclination_when_propagated(mfg):
    assert mfg.converged, mfg.reason
    _, x_p = at_periapsis(mfg.dv)
    assert np.linalg.norm(x_p[:3]) == pytest.approx(R_D, abs=1e-3)
    assert inclination(x_p) == pytest.approx(I_D, abs=1e-8)


def test_mfg_is_the_minimum_norm_correction(mfg):
    normal = mfg.extra["critical_plane_normal"]  # d(psi1)/du x d(psi2)/du
    assert abs(normal @ mfg.dv) < 1e-5 * np.linalg.norm(normal) * np.linalg.norm(mfg.dv)  # Appendix F
    t_mfg = mfg.achieved["t_ca"]
    for dt in (-3600.0, -600.0, 600.0, 3600.0):  # any fixed arrival time costs more
        fta = FixedTimeOfArrival(AIM, t_mfg + dt).correct(PROP, 0.0, X, CTX)
        assert fta.converged and np.linalg.norm(fta.dv) > np.linalg.norm(mfg.dv)
    # with a B-plane aim (B.T, B.R fixed, as 2VBP) it is the linear 2VBP (7.37) of the 2.7 m/s error
    bp = bplane(TRUTH, MU, Z)
    fixed_b = MinimumMidcourseFuel({"b_dot_t": bp.b_dot_t, "b_dot_r": bp.b_dot_r}).correct(PROP, 0.0, X, CTX)
    r, v, phi = kepler_stm(MU, TRUTH[:3], TRUTH[3:], 0.5 * bp.t_periapsis)
    linear = two_vbp_policy(bplane_partials(np.concatenate([r, v]), MU, Z, "exact"), phi).dv(ERROR)
    assert np.linalg.norm(linear - fixed_b.dv) < 1e-3 * np.linalg.norm(fixed_b.dv)  # measured 7e-6


def test_fta_meets_the_bplane_and_the_arrival_epoch():
    t_ca = bplane(TRUTH, MU, Z).t_periapsis + 1800.0
    fix = FixedTimeOfArrival(AIM, t_ca).correct(PROP, 0.0, X, CTX)
    assert fix.converged, fix.reason
    t_p, x_p = at_periapsis(fix.dv)
    assert t_p == pytest.approx(t_ca, abs=0.02)
    assert np.linalg.norm(x_p[:3]) == pytest.approx(R_D, abs=1e-3)
    assert inclination(x_p) == pytest.approx(I_D, abs=1e-8)


def test_fixed_arrival_position_reaches_the_position_at_the_epoch():
    t_f = 1.5 * DAY
    target = PROP.propagate(0.0, TRUTH, t_f).x1[:3] + np.array([50.0, -30.0, 20.0])
    fix = FixedArrivalPosition(target, t_f).correct(PROP, 0.0, X, CTX)
    assert fix.converged, fix.reason
    x = X.copy()
    x[3:] += fix.dv
    assert np.linalg.norm(PROP.propagate(0.0, x, t_f).x1[:3] - target) < 1e-3


def test_fte_meets_the_bplane_and_the_arrival_energy():
    fix = FixedTargetEnergy(AIM, 0.62).correct(PROP, 0.0, X, CTX)
    assert fix.converged, fix.reason
    _, x_p = at_periapsis(fix.dv)
    c3 = float(x_p[3:] @ x_p[3:]) - 2.0 * MU / np.linalg.norm(x_p[:3])
    assert c3 == pytest.approx(0.62, abs=1e-8) and np.linalg.norm(x_p[:3]) == pytest.approx(R_D, abs=1e-3)


def test_vte_lets_the_fixed_impulse_retro_circularise_at_the_target_radius():
    fix = VariableTargetEnergy(AIM, R_D, UNDERBURN).correct(PROP, 0.0, X, CTX)
    assert fix.converged, fix.reason
    t_p, x_p = at_periapsis(fix.dv)
    dv_r = retro_dv(UNDERBURN, fix.dv)  # the retro is stronger after the midcourse burned fuel
    assert dv_r == pytest.approx(fix.extra["retro_dv"], rel=1e-12)
    orbit = retro_at_periapsis(MU, x_p, t_p, dv_r).elements
    assert orbit.e < 1e-6 and orbit.a == pytest.approx(R_D, abs=0.01)
    assert orbit.i == pytest.approx(I_D, abs=1e-8)


def test_vti_aims_make_the_out_of_plane_retro_circular_at_the_target_inclination():
    s_hat, c3, dv_r = np.array([0.3, -0.8, 0.52]) / np.linalg.norm([0.3, -0.8, 0.52]), 0.6, 0.78
    aims = vti_aims(s_hat, c3, MU, R_D, I_D, dv_r, Z)
    assert len(aims) == 4  # two signs of sin A, two orientations (ORIENT)
    assert vti_aims(s_hat, c3, MU, R_D, I_D, 0.66, Z) == []  # an underburn cannot circularise at r_d
    for b in aims:
        state = _hyperbola_from_b(s_hat, b, c3)
        orbit = retro_out_of_plane(MU, state, 0.0, dv_r, I_D).elements
        assert orbit.e < 1e-9 and orbit.a == pytest.approx(R_D, rel=1e-9)
        assert orbit.i == pytest.approx(I_D, abs=1e-9)


def _hyperbola_from_b(s_hat: np.ndarray, b_vec: np.ndarray, c3: float) -> np.ndarray:
    """The incoming state 200,000 km out on the hyperbola with asymptote S, miss vector B, energy C3."""
    h = np.cross(b_vec, math.sqrt(c3) * s_hat)  # r x v far up the asymptote
    b = float(np.linalg.norm(b_vec))
    e = math.sqrt(1.0 + (b * c3 / MU) ** 2)
    p = float(h @ h) / MU
    # the periapsis direction is S cos(alpha) + B_hat sin(alpha) with cos(alpha) = 1/e (digest §2.4)
    peri = s_hat / e + (b_vec / b) * math.sqrt(e * e - 1.0) / e
    q = np.cross(h / np.linalg.norm(h), peri)
    nu = -math.acos((p / 200_000.0 - 1.0) / e)
    r = p / (1.0 + e * math.cos(nu))
    pos = r * (math.cos(nu) * peri + math.sin(nu) * q)
    vel = math.sqrt(MU / p) * (-math.sin(nu) * peri + (e + math.cos(nu)) * q)
    return np.concatenate([pos, vel])


def test_vti_law_follows_the_moving_aim_to_a_circular_orbit_after_the_retro():
    fix = VariableTargetInclination(R_D, I_D, OVERBURN).correct(PROP, 0.0, X, CTX)
    assert fix.converged and fix.extra["overburn"], fix.reason
    t_p, x_p = at_periapsis(fix.dv)
    assert np.linalg.norm(x_p[:3]) == pytest.approx(R_D, abs=1e-3)
    assert abs(inclination(x_p) - I_D) > math.radians(1.0)  # the approach is aimed off i_d ...
    orbit = retro_out_of_plane(MU, x_p, t_p, retro_dv(OVERBURN, fix.dv), I_D).elements
    assert orbit.e < 1e-6 and orbit.a == pytest.approx(R_D, abs=0.01)  # ... and the retro fixes it
    assert orbit.i == pytest.approx(I_D, abs=1e-7)


def test_vad_law_aims_inside_the_target_radius_so_the_in_plane_retro_circularises_there():
    fix = VariableApproachDistance(R_D, I_D, OVERBURN).correct(PROP, 0.0, X, CTX)
    assert fix.converged and fix.extra["overburn"], fix.reason
    t_p, x_p = at_periapsis(fix.dv)
    dv_r = retro_dv(OVERBURN, fix.dv)
    r_p = vad_periapsis(fix.achieved["c3"], MU, R_D, dv_r)
    assert np.linalg.norm(x_p[:3]) == pytest.approx(r_p, abs=1e-3)
    assert np.linalg.norm(x_p[:3]) < R_D
    orbit = retro_in_plane_at_radius(MU, x_p, t_p, dv_r, R_D, before_periapsis=True, i_d=I_D).elements
    assert orbit.e < 1e-6 and orbit.a == pytest.approx(R_D, abs=0.01)
    # an in-plane burn is the alpha = pi edge of |cos alpha| <= 1 (Appendix E), where the plane error
    # of insertion's retro grows as the square root of the aim residual: 1e-3 km gives ~1e-5 rad
    assert orbit.i == pytest.approx(I_D, abs=1e-4)


def test_vad_periapsis_is_the_appendix_e_root():
    c3, dv = 0.6, 0.75
    r_p = vad_periapsis(c3, MU, R_D, dv)
    h = r_p * math.sqrt(c3 + 2.0 * MU / r_p)
    v_c = math.sqrt(MU / R_D)
    # the dv^2 of an in-plane circularisation at r_d from this hyperbola (§2.6(b))
    assert c3 + 3.0 * MU / R_D - 2.0 * v_c * h / R_D == pytest.approx(dv * dv, rel=1e-12)
    assert math.isnan(vad_periapsis(c3, MU, R_D, 0.6))  # underburn: no r_p < r_d


def test_an_underburn_makes_vti_aim_at_the_nominal_orbit():
    fix = VariableTargetInclination(R_D, I_D, UNDERBURN).correct(PROP, 0.0, X, CTX)
    assert fix.converged and not fix.extra["overburn"]
    _, x_p = at_periapsis(fix.dv)
    assert np.linalg.norm(x_p[:3]) == pytest.approx(R_D, abs=1e-3)
    assert inclination(x_p) == pytest.approx(I_D, abs=1e-8)


@pytest.mark.slow
def test_mtf_picks_the_arrival_time_of_least_total_fuel():
    law = MinimumTotalFuel(AIM, R_D, I_D, UNDERBURN, step=600.0)
    fix = law.correct(PROP, 0.0, X, CTX)
    assert fix.converged, fix.reason
    best, t_star, t_mfg = fix.extra["total_fuel"], fix.extra["t_ca"], fix.extra["mfg_t_ca"]
    assert abs(t_star - t_mfg) > 60.0  # the trim fuel moves the optimum off the MFG arrival time
    for other in (t_star - 300.0, t_star + 300.0, t_star - 1800.0, t_star + 1800.0, t_mfg):
        assert law.cost(PROP, 0.0, X, CTX, other)[0]["total_fuel"] >= best
    assert fix.extra["midcourse_fuel"] + fix.extra["trim_fuel"] == pytest.approx(best)
    t_p, x_p = at_periapsis(fix.dv)
    assert t_p == pytest.approx(t_star, abs=0.02) and np.linalg.norm(x_p[:3]) == pytest.approx(R_D, abs=1e-3)


def test_fixed_attitude_scan_recovers_a_known_ignition_time_and_magnitude():
    u = np.array([0.6, -0.3, 0.74])
    u /= np.linalg.norm(u)
    t_ig, mag = 6000.0, 0.0043  # off the grid: the scan alone cannot hit the aim
    # the truth flies through the aim; the spacecraft lacks exactly mag u at t_ig
    x_ig = PROP.propagate(0.0, TRUTH, t_ig).x1
    x_ig[3:] -= mag * u
    x0 = PROP.propagate(t_ig, x_ig, 0.0).x1
    law = FixedAttitude(AIM, u, delays=np.arange(0.0, 14401.0, 3600.0),
                        magnitudes=np.linspace(0.001, 0.008, 8))
    fix = law.correct(PROP, 0.0, x0, CTX)
    assert fix.converged, fix.reason
    assert fix.t == pytest.approx(t_ig, abs=1.0) and fix.extra["magnitude"] == pytest.approx(mag, rel=1e-4)
    assert np.allclose(fix.dv / np.linalg.norm(fix.dv), u)
    _, x_p = at_periapsis(fix.dv, fix.t, x0)
    assert np.linalg.norm(x_p[:3]) == pytest.approx(R_D, abs=1e-2)
    unrefined = FixedAttitude(AIM, u, law.delays, law.magnitudes, refine=False).correct(PROP, 0.0, x0, CTX)
    assert not unrefined.converged and unrefined.reason  # the grid alone misses: a result, not an error


def test_non_convergence_is_returned_with_the_reason():
    ctx = FlybyContext("Moon", max_duration=10 * DAY, mu=MU, pole=Z, equator_pole=Z, max_iterations=2,
                       dv_max=1e-3)
    fix = FixedTargetEnergy(AIM, 0.9).correct(PROP, 0.0, X, ctx)
    assert not fix.converged and fix.reason
    with pytest.raises(ValueError, match="aim"):  # malformed arguments do raise
        MinimumMidcourseFuel({"b_dot_t": 1.0}).correct(PROP, 0.0, X, CTX)
    with pytest.raises(ValueError, match="mass"):
        VariableTargetEnergy(AIM, R_D, UNDERBURN).correct(PROP, 0.0, X, ctx)


@pytest.mark.slow
def test_mfg_on_an_earth_moon_patched_conic_beats_a_fixed_arrival_time():
    translunar = np.array([4434.002148619189, 4373.521176488878, 2409.900716802199,
                           -8.330680780256287, 6.524426450441229, 3.4870893954582063])
    t0, t1 = 8.0e8, 8.0e8 + 6 * 3600.0
    prop = PatchedConicPropagator("Earth", ("Earth", "Moon"))
    x1 = prop.propagate(t0, translunar, t1).x1
    ctx = FlybyContext("Moon", max_duration=3 * DAY)  # ecliptic B-plane pole, the Moon's IAU equator
    aim = {"r_ca": 3000.0, "inclination": math.radians(100.0)}
    mfg = MinimumMidcourseFuel(aim).correct(prop, t1, x1, ctx)
    assert mfg.converged, mfg.reason
    x = x1.copy()
    x[3:] += mfg.dv
    arc = prop.propagate(t1, x, t1 + 3 * DAY, events=[EventSpec("periapsis", "Moon", terminal=True)])
    rel = arc.x1 - prop.offset("Moon", arc.t1)
    assert np.linalg.norm(rel[:3]) == pytest.approx(3000.0, abs=1e-3)
    fta = FixedTimeOfArrival(aim, mfg.achieved["t_ca"] + 1800.0).correct(prop, t1, x1, ctx)
    assert fta.converged and np.linalg.norm(fta.dv) > np.linalg.norm(mfg.dv)
    assert cartesian_to_keplerian(rel, MU).e > 1.0
