"""Fixed-angle onboard translunar guidance (NASA TN D-6461, Hamer & Johnson 1971).

References: fixed-angle-guidance.md §3 (midcourse: [M1]-[M9], eqs. (1)-(2), range updating [R1],
[R3]), §4 (approach: D [A1]-[A2], the closed-form approach dV [A3]-[A4], eq. (3), the K-ratio
second correction [A6], folding the second midcourse [M8]-[M9]), §7 (ambiguities), Appendix A.

Units km, km/s, s, rad. The method is a preflight calibration plus a trivial onboard lookup:

Midcourse (`calibrate_midcourse`, `fixed_angle_midcourse`). Preflight, every member of an ensemble
of injection-perturbed trajectories gets its exact linear fixed-time-of-arrival correction at T_F
toward the aim point at T_S (eqs. (1)-(2), [M1]-[M2], with the primes the OCR lost restored as the
digest does, §7 item 2; the same as guidance.fta_policy's Gamma), and
its range deviation dr = r_a - r_n at the position fix T_pf is recorded. The impulse applied is
the digest's -dV_F (§3.2 sign convention: [M2] defines dV_F = before - after). The fixed direction
is the principal axis of the ensemble's impulses (the least-squares single inertial direction),
signed so that the gain grows with dr (the digest leaves the sign for dr < 0 open, §7 item 5: a
signed gain along one axis covers it); its angles (beta in the nominal orbit plane from V_n toward
W x V_n, delta out of plane toward W = r x v) are reported relative to the nominal velocity at T_F
(the report's frame is unstated, §7 item 4). The gain along it is fitted (faired) against dr by a
polynomial and tabulated. Onboard: dr = measured range - nominal range at T_pf, dV = g(dr) u [M7].
The second midcourse at T_S (the velocity-deviation null) is [M4]; `second_midcourse` also gives
the reduced form [M6] (the digest's bracket reading, §7 item 1), equal by the symplectic [M5].

Approach (`approach_dv`, `calibrate_approach`, `approach_maneuver`). The star-line deviation
D = r_l,m cos th_m - r_l,n cos th_n [A1] (th the star-to-Moon-centre angle at the spacecraft)
predicts perilune radius and speed; preflight fits r_p(D), V_p(D); onboard the dV that puts the
predicted conic's perilune at r_p,n is the closed form [A3] with cos gamma = r_p V_p/(r_l V_l) [A4]
and V_l from vis-viva on the predicted conic (the digest's inferred usage), applied along the fixed
direction at lambda (90 deg) from the nominal selenocentric velocity in the nominal plane, the
root of lesser magnitude (posigrade). lambda is measured so that dV makes gamma + lambda with the
local horizontal (the digest's re-derivation). A second correction uses delta_D = K D_1 - D_2 [A6]
with K the mean D_2/D_1 of on-course calibration members; the second midcourse can be folded into
the approach magnitude, dV_add = (dr_p/dr_T,pf)(ddV/dr_p) dr_T,pf [M8]-[M9].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as poly

from mis.stdlib.guidance import fta_policy

# ---- frames and angles ------------------------------------------------------------------------


def velocity_frame(x_nominal) -> np.ndarray:
    """Rows V_hat, U_hat = W x V_hat (in plane, normal to V), W = r x v/|r x v| of a nominal state."""
    r, v = np.asarray(x_nominal, float)[:3], np.asarray(x_nominal, float)[3:6]
    v_hat = v / np.linalg.norm(v)
    w = np.cross(r, v)
    w /= np.linalg.norm(w)
    return np.array([v_hat, np.cross(w, v_hat), w])


def direction_angles(u, x_nominal) -> tuple[float, float]:
    """(beta, delta): in-plane angle from V_n toward U and out-of-plane angle toward W (module docstring)."""
    f = velocity_frame(x_nominal) @ (np.asarray(u, float) / np.linalg.norm(u))
    return math.atan2(f[1], f[0]), math.asin(max(-1.0, min(1.0, f[2])))


# ---- tables (faired curves) -------------------------------------------------------------------


@dataclass(frozen=True)
class Table:
    """A faired curve y(x): the polynomial fit (coefficients, low order first) tabulated on a grid;
    `lookup` interpolates the table linearly and extrapolates with the end slopes."""

    x: np.ndarray
    y: np.ndarray
    coefficients: np.ndarray
    rms_scatter: float

    def lookup(self, value: float) -> float:
        x, y = self.x, self.y
        if value < x[0]:
            return float(y[0] + (value - x[0]) * (y[1] - y[0]) / (x[1] - x[0]))
        if value > x[-1]:
            return float(y[-1] + (value - x[-1]) * (y[-1] - y[-2]) / (x[-1] - x[-2]))
        return float(np.interp(value, x, y))


def fair(xs, ys, degree: int = 1, n_table: int = 41) -> Table:
    """Least-squares polynomial of `degree` through (xs, ys), tabulated over their range; the rms
    scatter of the points about it (the report's 1-sigma "distance from each point to the line")."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    coef = poly.polyfit(xs, ys, degree)
    grid = np.linspace(float(xs.min()), float(xs.max()), n_table)
    scatter = float(np.sqrt(np.mean((poly.polyval(xs, coef) - ys) ** 2)))
    return Table(grid, poly.polyval(grid, coef), coef, scatter)


# ---- midcourse --------------------------------------------------------------------------------


def second_midcourse(phi_s_f, dx_f) -> tuple[np.ndarray, np.ndarray]:
    """The impulse that nulls the aim-point velocity deviation after the FTA first midcourse:
    -dV_S by [M4] (Phi3 - Phi4 Phi2^-1 Phi1) dx_F, negated, and by the reduced [M6], (Phi2^-1)^T dx_F."""
    phi = np.asarray(phi_s_f, float)
    p1, p2, p3, p4 = phi[:3, :3], phi[:3, 3:], phi[3:, :3], phi[3:, 3:]
    dx = np.asarray(dx_f, float)[:3]
    m4 = p3 @ dx - p4 @ np.linalg.solve(p2, p1 @ dx)
    return -m4, np.linalg.inv(p2).T @ dx


@dataclass(frozen=True)
class MidcourseCalibration:
    """The preflight midcourse calibration: the fixed direction and its angles at T_F, the gain table
    g(dr) (km -> km/s), the nominal range at the fix, the epochs, the ensemble's dr and exact impulses,
    their correlation coefficient, and the second-midcourse magnitude table |dV_S|(dr) with the
    in-plane angle psi of each dV_S from the nominal velocity at T_S."""

    direction: np.ndarray
    beta: float
    delta: float
    gain: Table
    r_fix_nominal: float
    t_fix: float
    t_burn: float
    t_aim: float
    dr: np.ndarray
    dv: np.ndarray
    correlation: float
    second: Table
    psi: np.ndarray


def _flown(propagator, t0: float, x0, times: Sequence[float]) -> list[np.ndarray]:
    out, t, x = [], t0, np.asarray(x0, float)
    for t_k in times:
        x = propagator.propagate(t, x, t_k).x1 if t_k != t else x
        t = t_k
        out.append(x.copy())
    return out


def calibrate_midcourse(propagator, t_inj: float, x_inj, deviations, t_fix: float, t_burn: float,
                        t_aim: float, degree: int = 1, n_table: int = 41) -> MidcourseCalibration:
    """Preflight (§3.3 steps 1-6) on the injection deviations (n x 6) about the nominal x_inj."""
    fix_n, burn_n, aim_n = _flown(propagator, t_inj, x_inj, (t_fix, t_burn, t_aim))
    phi = propagator.propagate(t_burn, burn_n, t_aim, stm=True).stm
    gamma = fta_policy(phi).gamma
    dr, dv, dv_s, psi = [], [], [], []
    for d in np.atleast_2d(np.asarray(deviations, float)):
        fix_a, burn_a = _flown(propagator, t_inj, np.asarray(x_inj, float) + d, (t_fix, t_burn))
        dx = burn_a - burn_n
        dr.append(float(np.linalg.norm(fix_a[:3]) - np.linalg.norm(fix_n[:3])))
        dv.append(gamma @ dx)  # = -dV_F of [M2]
        s = second_midcourse(phi, dx)[0]
        dv_s.append(float(np.linalg.norm(s)))
        psi.append(direction_angles(s, aim_n)[0])
    dr, dv = np.array(dr), np.array(dv)
    u = np.linalg.eigh(dv.T @ dv)[1][:, -1]
    u = u if float(np.sum(dr * (dv @ u))) >= 0.0 else -u
    beta, delta = direction_angles(u, burn_n)
    corr = float(np.corrcoef(dr, dv @ u)[0, 1])
    return MidcourseCalibration(u, beta, delta, fair(dr, dv @ u, degree, n_table),
                                float(np.linalg.norm(fix_n[:3])), t_fix, t_burn, t_aim, dr, dv, corr,
                                fair(dr, dv_s, degree, n_table), np.array(psi))


def fixed_angle_midcourse(calibration: MidcourseCalibration, range_measured: float) -> np.ndarray:
    """The onboard midcourse [M7]: dr = r_m - r_n(T_pf), dV = g(dr) u along the fixed direction."""
    return calibration.gain.lookup(range_measured - calibration.r_fix_nominal) * calibration.direction


def star_angle(x_rel_moon, star_hat) -> float:
    """theta: the angle at the spacecraft between the star and the Moon's centre (x relative to the Moon)."""
    rho = -np.asarray(x_rel_moon, float)[:3]
    s = np.asarray(star_hat, float) / np.linalg.norm(star_hat)
    return math.acos(max(-1.0, min(1.0, float(s @ rho) / float(np.linalg.norm(rho)))))


def star_deviation(r_l_measured: float, theta_measured: float, r_l_nominal: float,
                   theta_nominal: float) -> float:
    """D = r_l,m cos th_m - r_l,n cos th_n [A1] (= -s . (r_a - r_n), the deviation along the star line)."""
    return r_l_measured * math.cos(theta_measured) - r_l_nominal * math.cos(theta_nominal)


def star_deviation_far(r_l_nominal: float, theta_measured: float, theta_nominal: float) -> float:
    """[A2], near the SOI where th_n ~ 90 deg: D ~ r_l,n (cos th_m - cos th_n), no range needed."""
    return r_l_nominal * (math.cos(theta_measured) - math.cos(theta_nominal))


def approach_dv(r_l: float, v_l: float, gamma: float, lam: float, r_pn: float,
                mu: float) -> tuple[float, float]:
    """[A3]: the two signed dV (along the direction at gamma + lambda from the local horizontal) that
    put the post-burn perilune at r_pn, ordered by magnitude (the lesser first: posigrade). From
    h'^2 = r_pn^2 (V'^2 - 2 mu/r_l + 2 mu/r_pn) with h' = r_l (V_l cos g + dV cos(g + l)) and
    V'^2 = V_l^2 + 2 V_l dV cos l + dV^2 (the digest's re-derivation). nan if the radicand < 0."""
    cgl = math.cos(gamma + lam)
    den = r_pn * r_pn - r_l * r_l * cgl * cgl
    first = v_l * (r_l * r_l * math.cos(gamma) * cgl - r_pn * r_pn * math.cos(lam)) / den
    rad = ((r_l * r_l - r_pn * r_pn) * v_l * v_l * math.sin(lam) ** 2
           + (r_l * r_l * cgl * cgl - r_pn * r_pn) * (2.0 * mu / r_pn - 2.0 * mu / r_l))
    if rad < 0.0:
        return math.nan, math.nan
    second = r_pn * math.sqrt(rad) / den
    a, b = first + second, first - second
    return (a, b) if abs(a) <= abs(b) else (b, a)


def flight_path_angle(x_rel) -> float:
    """gamma: the flight-path angle above the local horizontal (negative approaching)."""
    r, v = np.asarray(x_rel, float)[:3], np.asarray(x_rel, float)[3:6]
    return math.asin(float(r @ v) / float(np.linalg.norm(r) * np.linalg.norm(v)))


def approach_direction(x_rel, lam: float) -> np.ndarray:
    """The unit vector in the plane of x at gamma + lambda from the local horizontal (lambda from V
    toward the radius vector), i.e. the [A3] direction; lambda = 90 deg is normal to V."""
    r, v = np.asarray(x_rel, float)[:3], np.asarray(x_rel, float)[3:6]
    r_hat = r / np.linalg.norm(r)
    w = np.cross(r, v)
    horizontal = np.cross(w / np.linalg.norm(w), r_hat)
    g = flight_path_angle(x_rel)
    return math.cos(g + lam) * horizontal + math.sin(g + lam) * r_hat


def perilune_sensitivity(r_l: float, r_p: float, v_p: float, ecc: float) -> float:
    """Eq. (3): dr_p/ddV ~ (r_l^2 - r_p^2)(1 + e)/(r_l V_p e) (s; /1000 for km per m/s)."""
    return (r_l * r_l - r_p * r_p) * (1.0 + ecc) / (r_l * v_p * ecc)


def perilune_sensitivity_exact(r_l: float, gamma: float, v_p: float, ecc: float) -> float:
    """The digest's exact first-order value for lambda = 90 deg: r_l |sin gamma| (1 + e)/(V_p e)."""
    return r_l * abs(math.sin(gamma)) * (1.0 + ecc) / (v_p * ecc)


def perilune(x_rel, mu: float) -> tuple[float, float, float]:
    """(r_p, V_p, e) of the conic through x (relative to the Moon)."""
    r, v = np.asarray(x_rel, float)[:3], np.asarray(x_rel, float)[3:6]
    h = float(np.linalg.norm(np.cross(r, v)))
    energy = float(v @ v) / 2.0 - mu / float(np.linalg.norm(r))
    e = math.sqrt(max(0.0, 1.0 + 2.0 * energy * h * h / (mu * mu)))
    r_p = h * h / (mu * (1.0 + e))
    return r_p, h / r_p, e


@dataclass(frozen=True)
class ApproachCalibration:
    """Preflight approach data at one maneuver epoch: the star, the nominal state (relative to the
    Moon) and its r_l, theta, the fixed dV direction at lambda from the nominal velocity, the faired
    r_p(D) and V_p(D), the target r_p,n, and the members' D, r_p, V_p."""

    star: np.ndarray
    x_nominal: np.ndarray
    r_l_nominal: float
    theta_nominal: float
    lam: float
    direction: np.ndarray
    rp_of_d: Table
    vp_of_d: Table
    r_pn: float
    mu: float
    d: np.ndarray
    r_p: np.ndarray
    v_p: np.ndarray


def calibrate_approach(x_nominal_rel, members_rel, star_hat, mu: float, r_pn: float, lam: float = math.pi / 2,
                       degree: int = 1, *, far: bool = False, perilunes=None) -> ApproachCalibration:
    """Fair r_p and V_p against D over members' states (n x 6, relative to the Moon, same epoch). D by
    [A1] (with the range), or by [A2] with `far`, as an onboard rule without a range computes it. r_p,
    V_p of each member's conic, or `perilunes` (n x 2: r_p, V_p; e.g. flown to closest approach in
    the full dynamics, as the report's trajectories were)."""
    xn = np.asarray(x_nominal_rel, float)
    s = np.asarray(star_hat, float) / np.linalg.norm(star_hat)
    r_ln, th_n = float(np.linalg.norm(xn[:3])), star_angle(xn, s)
    members = np.atleast_2d(np.asarray(members_rel, float))
    given = None if perilunes is None else np.atleast_2d(np.asarray(perilunes, float))
    ds, rps, vps = [], [], []
    for k, x in enumerate(members):
        if far:
            ds.append(star_deviation_far(r_ln, star_angle(x, s), th_n))
        else:
            ds.append(star_deviation(float(np.linalg.norm(x[:3])), star_angle(x, s), r_ln, th_n))
        r_p, v_p = (perilune(x, mu)[:2] if given is None else (float(given[k, 0]), float(given[k, 1])))
        rps.append(r_p)
        vps.append(v_p)
    ds, rps, vps = np.array(ds), np.array(rps), np.array(vps)
    return ApproachCalibration(s, xn, r_ln, th_n, lam, approach_direction(xn, lam), fair(ds, rps, degree),
                               fair(ds, vps, degree), float(r_pn), float(mu), ds, rps, vps)


@dataclass(frozen=True)
class ApproachManeuver:
    """The onboard approach maneuver: dV (km/s vector), its signed magnitude along the fixed direction
    (including dV_add), D, the predicted r_p and V_p, and the [A3] roots."""

    dv: np.ndarray
    magnitude: float
    d: float
    r_p: float
    v_p: float
    roots: tuple[float, float]


def approach_maneuver(cal: ApproachCalibration, theta_measured: float, r_l_measured: float | None = None,
                      dv_add: float = 0.0) -> ApproachManeuver:
    """Onboard: D from the measured star angle ([A1] with a measured range, else [A2]), the faired
    r_p(D), V_p(D), V_l by vis-viva on that conic at r_l, gamma by [A4] (approaching: gamma < 0),
    [A3] at the calibration's lambda (lesser root), plus dV_add ([M9]), along the fixed direction."""
    if r_l_measured is None:
        d, r_l = star_deviation_far(cal.r_l_nominal, theta_measured, cal.theta_nominal), cal.r_l_nominal
    else:
        d = star_deviation(r_l_measured, theta_measured, cal.r_l_nominal, cal.theta_nominal)
        r_l = r_l_measured
    r_p, v_p = cal.rp_of_d.lookup(d), cal.vp_of_d.lookup(d)
    v_l2 = v_p * v_p + 2.0 * cal.mu / r_l - 2.0 * cal.mu / r_p
    if not (r_p > 0.0 and v_l2 > 0.0):
        raise ValueError(f"D = {d:.1f} km is outside the calibration: the faired perilune "
                         f"(r_p = {r_p:.1f} km, "
                         f"V_p = {v_p:.4f} km/s) has no conic through r_l = {r_l:.1f} km")
    v_l = math.sqrt(v_l2)
    gamma = -math.acos(max(-1.0, min(1.0, r_p * v_p / (r_l * v_l))))  # [A4]
    roots = approach_dv(r_l, v_l, gamma, cal.lam, cal.r_pn, cal.mu)
    if not math.isfinite(roots[0]):
        raise ValueError(f"no dV along lambda = {cal.lam} rad reaches r_p,n from the faired conic "
                         "([A3] radicand < 0)")
    magnitude = roots[0] + dv_add
    return ApproachManeuver(magnitude * cal.direction, magnitude, d, r_p, v_p, roots)


def in_plane_lambda(x_rel, direction) -> float:
    """lambda of a direction relative to the state: the angle from V toward n = V x W (the side of the
    radius vector, as `approach_direction`) of its projection on the orbit plane."""
    f = velocity_frame(x_rel)
    d = np.asarray(direction, float)
    return math.atan2(float(d @ np.cross(f[0], f[2])), float(d @ f[0]))


def required_dv_along(x_rel, direction, mu: float, r_pn: float) -> float:
    """The signed dV along a fixed unit direction that puts the conic's perilune at r_pn: [A3] at the
    direction's in-plane lambda (exact for an in-plane direction), refined by the secant method on the
    conic perilune for any out-of-plane part (preflight truth for the second correction)."""
    x = np.asarray(x_rel, float)
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    r_l, v_l = float(np.linalg.norm(x[:3])), float(np.linalg.norm(x[3:]))
    m = approach_dv(r_l, v_l, flight_path_angle(x), in_plane_lambda(x, d), r_pn, mu)[0]

    def miss(mag: float) -> float:
        y = x.copy()
        y[3:] += mag * d
        return perilune(y, mu)[0] - r_pn

    m_prev, f_prev = m * (1.0 + 1e-3) + 1e-7, miss(m * (1.0 + 1e-3) + 1e-7)
    for _ in range(30):
        f = miss(m)
        if abs(f) <= 1e-9 * r_pn or f == f_prev:
            return m
        m, m_prev, f_prev = m - f * (m - m_prev) / (f - f_prev), m, f
    return m


@dataclass(frozen=True)
class SecondCorrection:
    """The second approach correction's calibration: K (the mean D_2/D_1 of on-course members) and the
    faired dV_2(delta_D), delta_D = K D_1 - D_2 [A6], along `direction` (fixed, normal to the nominal V)."""

    k: float
    table: Table
    direction: np.ndarray

    def dv(self, d1: float, d2: float) -> np.ndarray:
        return second_approach_dv(self.k, self.table, d1, d2, self.direction)


def k_ratio(d1, d2, on_course) -> float:
    """K: the mean D_2/D_1 over calibration members on course after the first maneuver (§4.5)."""
    d1, d2, mask = np.asarray(d1, float), np.asarray(d2, float), np.asarray(on_course, bool)
    return float(np.mean(d2[mask] / d1[mask]))


def calibrate_second_correction(d1, d2, dv2, on_course, direction, degree: int = 1) -> SecondCorrection:
    """K from the on-course members (§4.5: "on (or very near) the faired line"), then dV_2 faired
    against delta_D = K D_1 - D_2 over all members (fig. 14)."""
    k = k_ratio(d1, d2, on_course)
    delta = k * np.asarray(d1, float) - np.asarray(d2, float)
    return SecondCorrection(k, fair(delta, dv2, degree), np.asarray(direction, float))


def second_approach_dv(k: float, table: Table, d1: float, d2: float, direction) -> np.ndarray:
    """The second approach correction: dV_2 = g(delta_D) along its fixed direction,
    delta_D = K D_1 - D_2 [A6]."""
    return table.lookup(k * d1 - d2) * np.asarray(direction, float)


def folded_dv_add(dr_fix: float, drp_per_drfix: float = -0.065, ddv_per_drp: float = 0.0200e-3) -> float:
    """[M8]-[M9]: dV_add = (dr_p/dr_T,pf)(ddV/dr_p) dr_T,pf (km/s for dr in km; the report's -0.065
    and 0.0200 (m/s)/km by default, e.g. 1000 km -> -1.3 m/s)."""
    return drp_per_drfix * ddv_per_drp * dr_fix
