"""The B-plane (impact plane) of a hyperbolic approach: STEAP IMPACT, PARTL and their Jacobians.

References: steap-overview §12 and steap-subroutines §5.1 (IMPACT, after Kizner 1961), §5.3 (PARTL).
Units km, s, rad; x_rel = [r, v] relative to the body, in the frame of the reference `pole`.

Frame (IMPACT (1), (14)-(15)): S = incoming asymptote direction (V_inf / v_inf),
T = S x K / |S x K| with K the reference pole, R = S x T. STEAP takes K = ecliptic pole; here the
caller passes any unit pole (e.g. `ecliptic_pole_icrf()` for ICRF states, or the body's equator
pole). B lies in the plane through the body centre normal to S and points to the incoming
asymptote; |B| = b = sqrt(p |a|), the impact parameter.

Two times are reported, both measured from the current state (positive before periapsis):
* t_periapsis: the conic time to periapsis, IMPACT (28): sqrt(-a^3/mu) (e sinh F - F) with the
  sign flipped so that it counts down to periapsis;
* ltof: the linearised time of flight, -(r . S) / v_inf: the time to reach the B-plane moving
  along S at v_inf from the current position. On the conic it relates to t_periapsis exactly by
  t_periapsis - ltof = (mu / v_inf^3) (1 + F - exp(F) / e), F the hyperbolic anomaly (< 0 on approach).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mis.stdlib.conics import cartesian_to_keplerian, cross3, time_since_periapsis

OBLIQUITY_J2000 = math.radians(84381.448 / 3600.0)  # IAU 1976 obliquity of the ecliptic at J2000 (rad)


def ecliptic_pole_icrf() -> np.ndarray:
    """Unit pole of the J2000 ecliptic in ICRF axes: [0, -sin eps, cos eps], eps = 84381.448 arcsec."""
    return np.array([0.0, -math.sin(OBLIQUITY_J2000), math.cos(OBLIQUITY_J2000)])


@dataclass(frozen=True)
class BPlane:
    """B-plane of a hyperbolic state (km, s, rad). theta = atan2(B.R, B.T); inclination is the angle
    between the angular momentum and the reference pole, in [0, pi]."""

    s_hat: np.ndarray
    t_hat: np.ndarray
    r_hat: np.ndarray
    b_vec: np.ndarray
    b_mag: float
    b_dot_t: float
    b_dot_r: float
    theta: float
    ltof: float
    t_periapsis: float
    c3: float
    v_inf: float
    rp: float
    a: float
    e: float
    inclination: float


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n == 0.0 or not math.isfinite(n):
        raise ValueError(f"{what} has no direction")
    return v / n


def str_frame(s_hat: np.ndarray, pole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, R) of IMPACT (14)-(15): T = S x K / |S x K|, R = S x T. ValueError if S is along K."""
    k = _unit(np.asarray(pole, dtype=float), "the pole")
    t_vec = cross3(s_hat, k)
    if float(np.linalg.norm(t_vec)) < 1e-12:
        raise ValueError("the asymptote is along the reference pole: T = S x K is undefined")
    t_hat = t_vec / np.linalg.norm(t_vec)
    return t_hat, cross3(s_hat, t_hat)


def _asymptote_and_b(x: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(S, B, a, e) from IMPACT (2)-(13), (16) (Kizner's construction through P and Q)."""
    r_vec, v_vec = x[:3], x[3:6]
    r = float(np.linalg.norm(r_vec))
    w = cross3(r_vec, v_vec)
    c = float(np.linalg.norm(w))  # (2)
    p = c * c / mu  # (4)
    a = r / (2.0 - r * float(v_vec @ v_vec) / mu)  # (5)
    if not a < 0.0:
        raise ValueError(f"not a hyperbola relative to the body (a = {a} km)")
    e = math.sqrt(1.0 - p / a)  # (6)
    b = math.sqrt(p * abs(a))  # (7)
    r_dot = float(r_vec @ v_vec) / r
    cos_f, sin_f = (p - r) / (e * r), r_dot * c / (e * mu)  # (8), (9)
    z = (r / c) * v_vec - (r_dot / c) * r_vec  # (10): the unit transverse direction
    p_hat = (r_vec / r) * cos_f - z * sin_f  # (11)
    q_hat = (r_vec / r) * sin_f + z * cos_f  # (12)
    norm = math.hypot(a, b)
    s_hat = (-a * p_hat + b * q_hat) / norm  # (13)
    b_vec = (b * b * p_hat + a * b * q_hat) / norm  # (16)
    return s_hat, b_vec, a, e


def bplane(x_rel: np.ndarray, mu: float, pole: np.ndarray) -> BPlane:
    """B-plane parameters of a hyperbolic state relative to the body (STEAP IMPACT (1)-(18), (28))."""
    x = np.asarray(x_rel, dtype=float)
    s_hat, b_vec, a, e = _asymptote_and_b(x, mu)
    t_hat, r_hat = str_frame(s_hat, pole)
    b_dot_t, b_dot_r = float(b_vec @ t_hat), float(b_vec @ r_hat)  # (17), (18)
    r = float(np.linalg.norm(x[:3]))
    c3 = float(x[3:6] @ x[3:6]) - 2.0 * mu / r
    v_inf = math.sqrt(c3)
    h_hat = _unit(cross3(x[:3], x[3:6]), "the angular momentum")
    k = _unit(np.asarray(pole, dtype=float), "the pole")
    return BPlane(
        s_hat=s_hat, t_hat=t_hat, r_hat=r_hat, b_vec=b_vec,
        b_mag=float(np.linalg.norm(b_vec)), b_dot_t=b_dot_t, b_dot_r=b_dot_r,
        theta=math.atan2(b_dot_r, b_dot_t),
        ltof=-float(x[:3] @ s_hat) / v_inf,
        t_periapsis=-time_since_periapsis(cartesian_to_keplerian(x, mu), mu),
        c3=c3, v_inf=v_inf, rp=a * (1.0 - e), a=a, e=e,
        inclination=math.acos(max(-1.0, min(1.0, float(h_hat @ k)))),
    )


def _pole_frame(pole: np.ndarray) -> np.ndarray:
    """Rows e1, e2, k: a right-handed orthonormal frame whose third axis is the unit pole k."""
    k = _unit(np.asarray(pole, dtype=float), "the pole")
    seed = np.array([1.0, 0.0, 0.0]) if abs(k[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = _unit(seed - (seed @ k) * k, "the pole frame")
    return np.array([e1, cross3(k, e1), k])


def desired_b(
    s_hat: np.ndarray, v_inf: float, mu: float, r_ca: float, inclination: float, pole: np.ndarray,
    equator_pole: np.ndarray | None = None,
) -> tuple[float, float]:
    """(B.T*, B.R*) of the hyperbola with asymptote S, periapsis radius r_ca and inclination i (STEAP IMPACT
    optional part, (19)-(27)).

    i is relative to `equator_pole` (default `pole`, which defines T and R), signed by IMPACT's
    convention: cos i > 0 posigrade, cos i < 0 retrograde; the sign of sin i chooses between the two
    planes through S, and by (19)-(25) sin i > 0 is the one with B on the pole's side (B . K > 0).
    The printed verbal table (alpha, -alpha, 180 + alpha, 180 - alpha for posigrade-north,
    posigrade-south, retrograde-north, retrograde-south) agrees with this for posigrade orbits only;
    the formulas are what is implemented. Requires |tan i| >= |tan delta_s| (IMPACT (20)).
    """
    s = _unit(np.asarray(s_hat, dtype=float), "S")
    frame = _pole_frame(pole if equator_pole is None else equator_pole)
    sq = frame @ s  # (19): S in the equatorial frame
    theta_s, delta_s = math.atan2(sq[1], sq[0]), math.asin(max(-1.0, min(1.0, sq[2])))
    num, den = math.sin(delta_s) * math.cos(inclination), math.cos(delta_s) * math.sin(inclination)
    if abs(num) > abs(den) * (1.0 + 1e-12) + 1e-15:
        raise ValueError(f"inclination {inclination} rad is below the asymptote declination {delta_s} rad")
    d_theta = math.asin(max(-1.0, min(1.0, num / den))) if den != 0.0 else 0.0  # (20), Napier
    node = theta_s + d_theta  # (21)
    # (22)-(24) with the (+pi) branch resolved: W = S x R_A / |S x R_A| with W_z of the sign of cos i
    # is exactly W = cos i K + sin i (K x R_A), which stays defined when S lies in the equator.
    si = math.sin(inclination)
    w_hat = frame.T @ np.array([-si * math.sin(node), si * math.cos(node), math.cos(inclination)])
    b_hat = _unit(cross3(s, w_hat), "S x W")  # (25)
    b_mag = r_ca * math.sqrt(1.0 + 2.0 * mu / (r_ca * v_inf * v_inf))  # (26)
    t_hat, r_hat = str_frame(s, pole)
    return float(b_mag * b_hat @ t_hat), float(b_mag * b_hat @ r_hat)  # (27)


def linear_bplane(x: np.ndarray, pole: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """STEAP PARTL: straight-line B-plane (S ~ v / |v|) and its analytic partials.

    Returns ((B.T, B.R), d(B.T, B.R)/d(x, y, z, vx, vy, vz)) per PARTL (10) and the corrected
    partials of steap-overview §12. PARTL's K is the z axis of the state's frame; a different
    `pole` is handled by rotating the state so that the pole is z (B.T, B.R do not depend on the
    rotation about the pole). Valid near the SOI, where the asymptote ~ the velocity direction.
    """
    x = np.asarray(x, dtype=float)
    rot = np.eye(3) if pole is None else _pole_frame(pole)
    px, py, pz = rot @ x[:3]
    vx, vy, vz = rot @ x[3:6]
    u2 = vx * vx + vy * vy
    u, v = math.sqrt(u2), math.sqrt(u2 + vz * vz)
    if u == 0.0:
        raise ValueError("the velocity is along the pole: T is undefined")
    v2 = v * v
    rv_xy = px * vx + py * vy
    values = np.array([(px * vy - vx * py) / u, (rv_xy * vz - u2 * pz) / (u * v)])
    jac = np.zeros((2, 6))
    jac[0] = [vy / u, -vx / u, 0.0, -vy * rv_xy / u**3, vx * rv_xy / u**3, 0.0]
    k = vz / (u**3 * v**3)
    jac[1, :3] = [vx * vz / (u * v), vy * vz / (u * v), -u / v]
    jac[1, 3] = k * (u2 * (v2 * px - vx * vz * pz) - vx * (u2 + v2) * rv_xy)
    jac[1, 4] = k * (u2 * (v2 * py - vy * vz * pz) - vy * (u2 + v2) * rv_xy)
    jac[1, 5] = u * (rv_xy + pz * vz) / v**3
    block = np.zeros((6, 6))
    block[:3, :3] = block[3:, 3:] = rot
    return values, jac @ block


# ---- analytic Jacobian of the exact B-plane ------------------------------------------------------
# Forward-mode chain rule by hand: each quantity travels with its 3x6 (or 6,) derivative w.r.t. the
# state. S and B are written through the eccentricity vector E and angular momentum H, which is the
# IMPACT construction re-expressed: P = E/e, Q = h_hat x P, S = P/e + Q sqrt(e^2-1)/e and
# B = b (sqrt(e^2-1) P - Q)/e with b = h^2 / (mu sqrt(e^2-1)) (steap-subroutines §5.1 check).


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _unit_jet(v: np.ndarray, dv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = float(np.linalg.norm(v))
    u = v / n
    return u, (dv - np.outer(u, u @ dv)) / n


def _cross_jet(a, da, b, db) -> tuple[np.ndarray, np.ndarray]:
    return cross3(a, b), _skew(a) @ db - _skew(b) @ da


def _asymptote_jets(x: np.ndarray, mu: float):
    """(S, dS, B, dB), each derivative 3x6 w.r.t. the state."""
    r, v = x[:3], x[3:6]
    dr, dv = np.eye(3, 6), np.eye(3, 6, 3)
    rn = float(np.linalg.norm(r))
    drn = (r / rn) @ dr
    v2, rv = float(v @ v), float(r @ v)
    dv2, drv = 2.0 * v @ dv, v @ dr + r @ dv
    e_vec = ((v2 - mu / rn) * r - rv * v) / mu
    de_vec = (np.outer(r, dv2 + mu / rn**2 * drn) + (v2 - mu / rn) * dr - np.outer(v, drv) - rv * dv) / mu
    h_vec, dh_vec = _cross_jet(r, dr, v, dv)
    e = float(np.linalg.norm(e_vec))
    de = (e_vec / e) @ de_vec
    p_hat, dp_hat = _unit_jet(e_vec, de_vec)
    h_hat, dh_hat = _unit_jet(h_vec, dh_vec)
    q_hat, dq_hat = _cross_jet(h_hat, dh_hat, p_hat, dp_hat)
    root = math.sqrt(e * e - 1.0)
    k1, dk1 = 1.0 / e, -de / e**2
    k2, dk2 = root / e, de / (e * e * root)
    s_hat = k1 * p_hat + k2 * q_hat
    ds = k1 * dp_hat + np.outer(p_hat, dk1) + k2 * dq_hat + np.outer(q_hat, dk2)
    hn = float(np.linalg.norm(h_vec))
    b = hn * hn / (mu * root)
    db = 2.0 * hn * (h_hat @ dh_vec) / (mu * root) - hn * hn * e * de / (mu * root**3)
    b_hat = k2 * p_hat - k1 * q_hat
    db_hat = k2 * dp_hat + np.outer(p_hat, dk2) - k1 * dq_hat - np.outer(q_hat, dk1)
    return s_hat, ds, b * b_hat, b * db_hat + np.outer(b_hat, db)


def bplane_jacobian(x_rel: np.ndarray, mu: float, pole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact (B.T, B.R, ltof, c3) of `bplane` and their analytic 4x6 Jacobian w.r.t. [r, v].

    ltof is the linearised -(r . S) / v_inf (module docstring); c3 = v^2 - 2 mu / r.
    """
    x = np.asarray(x_rel, dtype=float)
    r, v = x[:3], x[3:6]
    if not float(v @ v) - 2.0 * mu / float(np.linalg.norm(r)) > 0.0:
        raise ValueError("not a hyperbola relative to the body (c3 <= 0)")
    s_hat, ds, b_vec, db = _asymptote_jets(x, mu)
    k = _unit(np.asarray(pole, dtype=float), "the pole")
    t_hat, dt_hat = _unit_jet(cross3(s_hat, k), -_skew(k) @ ds)  # d(S x K) = -K x dS
    r_hat, dr_hat = _cross_jet(s_hat, ds, t_hat, dt_hat)
    rn = float(np.linalg.norm(r))
    c3 = float(v @ v) - 2.0 * mu / rn
    dc3 = np.concatenate([2.0 * mu * r / rn**3, 2.0 * v])
    v_inf = math.sqrt(c3)
    dv_inf = dc3 / (2.0 * v_inf)
    rs = float(r @ s_hat)
    drs = np.concatenate([s_hat, np.zeros(3)]) + r @ ds
    values = np.array([b_vec @ t_hat, b_vec @ r_hat, -rs / v_inf, c3])
    jac = np.array([
        t_hat @ db + b_vec @ dt_hat,
        r_hat @ db + b_vec @ dr_hat,
        -drs / v_inf + rs * dv_inf / v_inf**2,
        dc3,
    ])
    return values, jac


def sphere_crossing_projection(x_rel, x_rel_dot) -> np.ndarray:
    """Pi (6x6): the deviation at the crossing of the sphere |r| = R from the deviation dx at the
    nominal crossing epoch, dx_c = Pi dx. A deviated trajectory crosses the sphere at t + dt with
    dt = -(r_hat . dr) / (r_hat . v) (first order in |r + dr + v dt| = R), where its state is
    dx + x_dot dt: Pi = I - x_dot [r_hat, 0]^T / (r_hat . v). x_rel and x_rel_dot are the state
    relative to the body and its time derivative at the crossing (km, km/s, km/s^2).

    Whatever is evaluated at a geometric event (the B-plane at SOI entry) varies this way when the
    event's epoch is free: with the Earth's pull on the approach the osculating B-plane drifts
    along the trajectory, so B at a fixed epoch and B at the crossing differ to first order."""
    x = np.asarray(x_rel, dtype=float)[:6]
    r_hat = _unit(x[:3], "the crossing position")
    radial_rate = float(r_hat @ x[3:6])
    if abs(radial_rate) <= 1e-12 * float(np.linalg.norm(x[3:6])):
        raise ValueError("the trajectory grazes the sphere (r_hat . v = 0): no crossing epoch")
    g = np.concatenate([r_hat, np.zeros(3)])
    return np.eye(6) - np.outer(np.asarray(x_rel_dot, dtype=float)[:6], g) / radial_rate
