"""Orbit insertion from an approach hyperbola: STEAP COPINS/NONINS and MAESTRO's solid-retro strategies.

References: steap-overview.md §3 (4.5: (4.56)-(4.58)), §14 items 7-8; steap-subroutines.md §8.2-§8.3
(COPINS, NONINS); raeb-maestro.md §1.2, §1.4, §2.6 (retro models, Appendices D and E), §2.8
(Appendix B).

States are relative to the target body in its equatorial frame (z = the body's pole), km, km/s;
`mu` is the body's GM; `t` the epoch of the given state. Everything is impulsive and conic
(STEAP's decision event and MAESTRO's "approximate" approach analysis).

* `coplanar_insertion` (COPINS): the ellipse (a, e) whose periapsis is `d_omega` ahead of the
  hyperbola's, in the hyperbola's plane. Intersections solve x + y cos th + z sin th = 0 (COPINS
  (6)-(7), in the equivalent form th = atan2(z, y) +- acos(-x/sqrt(y^2+z^2)), D = y^2+z^2-x^2 >= 0);
  of two the smaller |dv| is taken. Without an intersection the ellipse is made tangent (D = 0) in
  three ways, by the quadratics in a of COPINS (9) [the printed "+3 r_p^2 b" corrected to c, which
  re-derivation confirms], (11) and (13), and the least loss eps = W (|dr_p| + |dr_a|) (4.56) is
  taken. The weights follow §4.5.2, as steap-overview §14 item 7 recommends over COPINS's own
  numbering: W = 1 for varying r_p holding r_a (one later trim at apoapsis restores r_p), W = 2 for
  varying r_a holding r_p (a trim at periapsis), W = 3 for varying a holding e (two trims).
* `nonplanar_insertion` (NONINS): the ellipse (a, e, i, raan, argp) entered where the hyperbola
  crosses the desired plane, along X = C_H x C_E (NONINS (4)-(5)); a and e are modified so the
  ellipse passes through that point by holding r_p (10), holding r_a (11) or holding e (12), with
  a = (r_a + r_p)/2 and e = (r_a - r_p)/(r_a + r_p) (the printed denominator r_a r_p is a typo,
  §14 item 8). Loss eps = W_M W_R (|dr_a| + |dr_p|) (4.57) with W_M = 1, 2, 3 in NONINS's printed
  order (hold r_p, hold r_a, hold e; the digest flags no correction here) and W_R = 1 on the
  incoming ray, 2 on the outgoing; dv = v_E - v_H (4.58).
* A fixed-impulse solid retro (`SolidRetro`) and MAESTRO's strategies: anti-velocity at periapsis;
  out of plane at periapsis (VTI, Appendix D (5)-(9)); in plane at the target radius (VAD,
  Appendix E); and the optimised attitude and ignition time of Appendix B (`optimise_retro`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from mis.stdlib.conics import (
    Elements,
    cartesian_to_keplerian,
    cross3,
    keplerian_to_cartesian,
    time_since_periapsis,
)
from mis.stdlib.kepler import kepler_step
from mis.stdlib.trims import TrimCost, trim_cost


@dataclass(frozen=True)
class Insertion:
    """An insertion manoeuvre: dv at epoch t (dt after the decision), the states just before and
    after it, the ellipse entered, the modification used (0: the desired ellipse itself; COPINS /
    NONINS options 1-3 as in the module docstring), the loss, and whether one exists (STEAP IEX)."""

    feasible: bool
    dv: np.ndarray
    t: float
    dt: float
    x_before: np.ndarray
    x_after: np.ndarray
    elements: Elements | None
    option: int
    loss: float
    reason: str = ""


def _infeasible(t: float, x: np.ndarray, reason: str) -> Insertion:
    nan = np.full(3, math.nan)
    return Insertion(False, nan, math.nan, math.nan, x, x, None, -1, math.inf, reason)


def _hyperbola(x: np.ndarray, mu: float) -> Elements:
    el = cartesian_to_keplerian(x, mu)
    if not el.e > 1.0:
        raise ValueError(f"the approach orbit is not hyperbolic (e = {el.e})")
    return el


def _wrap_pm(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def _reachable(el: Elements, nu: float) -> bool:
    """On the real branch (1 + e cos nu > 0) and not yet passed (nu >= the current anomaly)."""
    return 1.0 + el.e * math.cos(nu) > 1e-12 and nu >= el.nu - 1e-12


def _dt(el: Elements, nu: float, mu: float) -> float:
    """Conic time from the current anomaly to nu on the hyperbola."""
    at = Elements(el.a, el.e, el.i, el.raan, el.argp, nu)
    return time_since_periapsis(at, mu) - time_since_periapsis(el, mu)


def _build(el_h: Elements, nu: float, el_e: Elements, t: float, mu: float, option: int,
           loss: float) -> Insertion:
    """dv = v_E - v_H where the hyperbola (at nu) and the ellipse el_e meet."""
    x_h = keplerian_to_cartesian(Elements(el_h.a, el_h.e, el_h.i, el_h.raan, el_h.argp, nu), mu)
    x_e = keplerian_to_cartesian(el_e, mu)
    dt = _dt(el_h, nu, mu)
    x_after = np.concatenate([x_h[:3], x_e[3:]])
    return Insertion(True, x_e[3:] - x_h[3:], t + dt, dt, x_h, x_after, el_e, option, loss)


# ---- COPINS ----------------------------------------------------------------------------------


def _coplanar_roots(p_h: float, e_h: float, p_e: float, e_e: float, omega: float) -> list[float]:
    """Hyperbola anomalies th where r_H = p_H/(1 + e_H cos th) meets r_E = p_E/(1 + e_E cos(th - w)):
    x + y cos th + z sin th = 0 with COPINS (7) x, y, z; none if D = y^2 + z^2 - x^2 < 0."""
    x = p_h - p_e
    y = p_h * e_e * math.cos(omega) - p_e * e_h
    z = p_h * e_e * math.sin(omega)
    rho = math.hypot(y, z)
    if rho == 0.0 or abs(x) > rho * (1.0 + 1e-9):
        return []
    phi, half = math.atan2(z, y), math.acos(max(-1.0, min(1.0, -x / rho)))
    return [_wrap_pm(phi + half), _wrap_pm(phi - half)] if half > 0.0 else [_wrap_pm(phi)]


def _apsis_held(r: float, p_h: float, b: float, c: float) -> tuple[float, float, float]:
    """a^2 D = A a^2 + B a + C with the apsis r held: COPINS (9) for r = r_p (its printed
    "+3 r_p^2 b" corrected to c, as re-derived); (11) for r = r_a is the same with c -> -c."""
    return (4 * r * r * b + 4 * r * p_h - 2 * r * c,
            -2 * p_h * p_h * r - 4 * r**3 * b - 2 * p_h * r * r + 3 * r * r * c,
            p_h * p_h * r * r + r**4 * b - c * r**3)


def _tangent_ellipses(p_h: float, e_h: float, omega: float, a_d: float, e_d: float):
    """(a, e, W) of the tangent ellipses (D = 0): COPINS (9) (corrected), (11) and (13), weighted
    by §4.5.2's numbering (steap-overview §14 item 7)."""
    b, c = e_h * e_h - 1.0, 2.0 * p_h * e_h * math.cos(omega)
    r_p, r_a = a_d * (1.0 - e_d), a_d * (1.0 + e_d)
    d = 1.0 - e_d * e_d
    options = [  # (quadratic coefficients in a, e(a), W)
        (_apsis_held(r_p, p_h, b, c), lambda a: 1.0 - r_p / a, 2),  # (9): hold r_p, vary r_a
        (_apsis_held(r_a, p_h, b, -c), lambda a: r_a / a - 1.0, 1),  # (11): hold r_a, vary r_p
        ((d * d * b, 2 * p_h * d - c * d * e_d, -d * p_h**2), lambda a: e_d, 3),  # (13): hold e, vary a
    ]
    out = []
    for coeffs, ecc, weight in options:
        for root in np.roots(coeffs):
            if abs(root.imag) > 1e-9 * abs(root.real) or not root.real > 0.0:
                continue
            a, e = float(root.real), float(ecc(float(root.real)))
            if 0.0 <= e < 1.0:
                out.append((a, e, weight))
    return out


def coplanar_insertion(x, mu: float, a: float, e: float, d_omega: float, t: float = 0.0) -> Insertion:
    """COPINS: impulsive insertion from the hyperbola x into the coplanar ellipse (a, e) whose periapsis
    lies d_omega ahead (in the direction of motion) of the hyperbola's periapsis (module docstring)."""
    x = np.asarray(x, float)
    el_h = _hyperbola(x, mu)
    p_e = a * (1.0 - e * e)
    ellipse = lambda a_, e_, nu: Elements(a_, e_, el_h.i, el_h.raan, el_h.argp + d_omega, nu - d_omega)  # noqa: E731
    direct = [_build(el_h, nu, ellipse(a, e, nu), t, mu, 0, 0.0)
              for nu in _coplanar_roots(el_h.p, el_h.e, p_e, e, d_omega) if _reachable(el_h, nu)]
    if direct:
        return min(direct, key=lambda ins: float(np.linalg.norm(ins.dv)))
    found = []
    for a_m, e_m, weight in _tangent_ellipses(el_h.p, el_h.e, d_omega, a, e):
        loss = weight * (abs(a_m * (1 - e_m) - a * (1 - e)) + abs(a_m * (1 + e_m) - a * (1 + e)))  # (4.56)
        found += [_build(el_h, nu, ellipse(a_m, e_m, nu), t, mu, weight, loss)
                  for nu in _coplanar_roots(el_h.p, el_h.e, a_m * (1 - e_m * e_m), e_m, d_omega)
                  if _reachable(el_h, nu)]
    if not found:
        return _infeasible(t, x, "no reachable intersection or tangent ellipse (COPINS IEX = 1)")
    return min(found, key=lambda ins: (ins.loss, float(np.linalg.norm(ins.dv))))


# ---- NONINS ----------------------------------------------------------------------------------


def plane_normal(i: float, raan: float) -> np.ndarray:
    """NONINS (3): C = A x B = (sin raan sin i, -cos raan sin i, cos i)."""
    return np.array([math.sin(raan) * math.sin(i), -math.cos(raan) * math.sin(i), math.cos(i)])


def _anomaly_of(direction: np.ndarray, i: float, raan: float, argp: float) -> float:
    """True anomaly of a direction lying in the plane (i, raan) of an orbit with periapsis argp."""
    p_hat = keplerian_to_cartesian(Elements(1.0, 0.0, i, raan, argp, 0.0), 1.0)[:3]
    q_hat = np.cross(plane_normal(i, raan), p_hat)
    return math.atan2(float(direction @ q_hat), float(direction @ p_hat))


def _modified_apsides(r_i: float, f_e: float, r_p: float, r_a: float, e_d: float):
    """NONINS (9)-(12): (r_p, r_a, W_M) of the ellipses through radius r_i at anomaly f_e."""
    cf, out = math.cos(f_e), []
    den = 2.0 * r_p - r_i * (1.0 + cf)
    if den > 0.0:  # (10): hold r_p, vary r_a
        out.append((r_p, r_i * r_p * (1.0 - cf) / den, 1))
    den = 2.0 * r_a - r_i * (1.0 - cf)
    if den > 0.0:  # (11): hold r_a, vary r_p
        out.append((r_i * r_a * (1.0 + cf) / den, r_a, 2))
    a_m = r_i * (1.0 + e_d * cf) / (1.0 - e_d * e_d)  # (12): hold e, vary a
    out.append((a_m * (1.0 - e_d), a_m * (1.0 + e_d), 3))
    return [(rp, ra, w) for rp, ra, w in out if 0.0 < rp <= ra * (1.0 + 1e-12)]


def nonplanar_insertion(x, mu: float, a: float, e: float, i: float, raan: float, argp: float,
                        t: float = 0.0) -> Insertion:
    """NONINS: impulsive insertion from the hyperbola x into the ellipse (a, e, i, raan, argp) of the
    body-equatorial frame, at a crossing of the desired plane (module docstring)."""
    x = np.asarray(x, float)
    el_h = _hyperbola(x, mu)
    line = np.cross(plane_normal(el_h.i, el_h.raan), plane_normal(i, raan))  # (4)
    if float(np.linalg.norm(line)) < 1e-10:
        return _infeasible(t, x, "the planes coincide: use coplanar_insertion")
    line = math.copysign(1.0, line[2] or 1.0) * line / np.linalg.norm(line)  # (5): the northern point
    r_p, r_a = a * (1.0 - e), a * (1.0 + e)
    found = []
    for direction in (line, -line):
        nu_h = _anomaly_of(direction, el_h.i, el_h.raan, el_h.argp)  # (6)
        if not _reachable(el_h, nu_h):
            continue
        r_i = el_h.p / (1.0 + el_h.e * math.cos(nu_h))  # (7)
        f_e = _anomaly_of(direction, i, raan, argp)
        w_r = 1 if nu_h < 0.0 else 2  # incoming / outgoing ray
        for rp_m, ra_m, w_m in _modified_apsides(r_i, f_e, r_p, r_a, e):
            a_m, e_m = 0.5 * (ra_m + rp_m), (ra_m - rp_m) / (ra_m + rp_m)
            loss = w_m * w_r * (abs(ra_m - r_a) + abs(rp_m - r_p))  # (4.57)
            ellipse = Elements(a_m, e_m, i, raan, argp, f_e)
            found.append(_build(el_h, nu_h, ellipse, t, mu, w_m, loss))  # (4.58)
    if not found:
        return _infeasible(t, x, "no crossing of the desired plane lies ahead on the hyperbola (IEX = 1)")
    return min(found, key=lambda ins: (ins.loss, float(np.linalg.norm(ins.dv))))


# ---- MAESTRO's fixed-impulse solid retro ----------------------------------------------------


@dataclass(frozen=True)
class SolidRetro:
    """A solid retro motor of fixed total impulse (kN s = kg km/s) and propellant mass (kg); the
    empty case (kg) is jettisoned after burnout. Its dv depends on the mass at ignition (MAESTRO
    §3.1.6): dv = c ln(m0/(m0 - m_p)), c = impulse/propellant."""

    impulse: float
    propellant: float
    case: float = 0.0

    def dv(self, m0: float) -> float:
        if not m0 > self.propellant:
            raise ValueError(f"the mass at ignition {m0} kg must exceed the propellant {self.propellant} kg")
        return self.impulse / self.propellant * math.log(m0 / (m0 - self.propellant))

    def mass_after(self, m0: float, jettison: bool = True) -> float:
        return m0 - self.propellant - (self.case if jettison else 0.0)


@dataclass(frozen=True)
class RetroFiring:
    """An impulsive retro firing: the strategy, epoch, states before and after, the dv vector, its
    attitude (RA, Dec in the body-equatorial frame), the post-retro elements and trim cost."""

    strategy: str
    t: float
    x_before: np.ndarray
    dv: np.ndarray
    x_after: np.ndarray
    attitude: tuple[float, float]
    elements: Elements
    trim: TrimCost | None = None
    iterations: int = 0


def ra_dec(direction: np.ndarray) -> tuple[float, float]:
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    return math.atan2(u[1], u[0]), math.asin(max(-1.0, min(1.0, float(u[2]))))


def unit_from_ra_dec(ra: float, dec: float) -> np.ndarray:
    return np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])


def state_at_anomaly(mu: float, x, t: float, nu: float) -> tuple[float, np.ndarray]:
    """The epoch and state at true anomaly nu on the conic through (t, x)."""
    el = cartesian_to_keplerian(np.asarray(x, float), mu)
    dt = _dt(el, nu, mu)
    r, v = kepler_step(mu, np.asarray(x[:3], float), np.asarray(x[3:], float), dt)
    return t + dt, np.concatenate([r, v])


def _fire(strategy: str, mu: float, t: float, x: np.ndarray, dv: np.ndarray, trim=None,
          iterations: int = 0) -> RetroFiring:
    x_after = x + np.concatenate([np.zeros(3), dv])
    return RetroFiring(strategy, t, x, dv, x_after, ra_dec(dv), cartesian_to_keplerian(x_after, mu), trim,
                       iterations)


def _inclination(x: np.ndarray) -> float:
    h = cross3(x[:3], x[3:])
    return math.acos(max(-1.0, min(1.0, h[2] / np.linalg.norm(h))))


def retro_at_periapsis(mu: float, x, t: float, dv: float) -> RetroFiring:
    """Anti-velocity at periapsis (MAESTRO's early model; §2.6(c))."""
    t_p, x_p = state_at_anomaly(mu, x, t, 0.0)
    return _fire("anti_velocity_periapsis", mu, t_p, x_p, -dv * x_p[3:] / np.linalg.norm(x_p[3:]))


def retro_out_of_plane(mu: float, x, t: float, dv: float, i_d: float | None = None) -> RetroFiring:
    """VTI, Appendix D: at periapsis along V_p cos A + H sin A with cos A = (v_c^2 - dv^2 - v_p^2)/(2 v_p dv)
    (5), so that |v_p + dv| = v_c = sqrt(mu/r_p), a circular orbit; the sign of sin A (6) is the one
    whose plane is nearer i_d. If |cos A| > 1 the retro cannot circularise: anti-velocity (A = pi)."""
    t_p, x_p = state_at_anomaly(mu, x, t, 0.0)
    r_p, v_p = float(np.linalg.norm(x_p[:3])), float(np.linalg.norm(x_p[3:]))
    v_hat, h_hat = x_p[3:] / v_p, np.cross(x_p[:3], x_p[3:]) / (r_p * v_p)
    cos_a = (mu / r_p - dv * dv - v_p * v_p) / (2.0 * v_p * dv)
    if abs(cos_a) > 1.0:
        return replace(retro_at_periapsis(mu, x, t, dv), strategy="out_of_plane_periapsis")
    sin_a = math.sqrt(1.0 - cos_a * cos_a)
    options = [dv * (v_hat * cos_a + s * h_hat * sin_a) for s in (1.0, -1.0)]
    return _fire("out_of_plane_periapsis", mu, t_p, x_p, _pick_by_inclination(x_p, options, i_d))


def _pick_by_inclination(x: np.ndarray, options: list[np.ndarray], i_d: float | None) -> np.ndarray:
    """The dv whose post-retro plane is nearest i_d ("the direction that minimises the inclination error")."""
    if i_d is None or len(options) == 1:
        return options[0]
    return min(options, key=lambda d: abs(_inclination(x + np.concatenate([np.zeros(3), d])) - i_d))


def retro_in_plane_at_radius(mu: float, x, t: float, dv: float, r_c: float, *, before_periapsis: bool = True,
                             i_d: float | None = None) -> RetroFiring:
    """VAD, Appendix E: fire at radius r_c (the desired radius) before (IVTI > 0) or after periapsis,
    cos th = (p/r_c - 1)/e, to null the radial speed, sin g = -v_r/dv, and make the speed circular,
    cos a = (v_c - v_th)/(dv cos g) (a = pi if |cos a| > 1, an in-plane underburn);
    dV = dv [(th cos a + H sin a) cos g + R sin g], the sign of sin a chosen toward i_d.
    If the hyperbola does not reach r_c (r_p > r_c, MAESTRO's case 1) it fires at periapsis."""
    x = np.asarray(x, float)
    el = _hyperbola(x, mu)
    cos_th = (el.p / r_c - 1.0) / el.e
    if r_c < el.rp or abs(cos_th) > 1.0:
        return replace(retro_at_periapsis(mu, x, t, dv), strategy="in_plane_radius")
    th = math.acos(cos_th) * (-1.0 if before_periapsis else 1.0)
    t_f, x_f = state_at_anomaly(mu, x, t, th)
    r_hat = x_f[:3] / np.linalg.norm(x_f[:3])
    h_hat = np.cross(x_f[:3], x_f[3:])
    h_hat /= np.linalg.norm(h_hat)
    th_hat = np.cross(h_hat, r_hat)
    v_r, v_th = float(x_f[3:] @ r_hat), float(x_f[3:] @ th_hat)
    sin_g = max(-1.0, min(1.0, -v_r / dv))
    cos_g = math.sqrt(1.0 - sin_g * sin_g)
    cos_a = (math.sqrt(mu / r_c) - v_th) / (dv * cos_g) if cos_g > 0.0 else -1.0
    signs = (1.0, -1.0)
    if abs(cos_a) > 1.0:
        cos_a, signs = -1.0, (0.0,)
    sin_a = math.sqrt(1.0 - cos_a * cos_a)
    options = [dv * ((th_hat * cos_a + s * h_hat * sin_a) * cos_g + r_hat * sin_g) for s in signs]
    return _fire("in_plane_radius", mu, t_f, x_f, _pick_by_inclination(x_f, options, i_d))


def _trim_after(mu: float, x_fire: np.ndarray, dv_vec: np.ndarray, r_d: float, i_d: float) -> float:
    """The post-retro trim dv (MAESTRO's Hohmann + plane change); inf if the orbit is still open."""
    try:
        return trim_cost(mu, x_fire + np.concatenate([np.zeros(3), dv_vec]), r_d, i_d).total
    except ValueError:
        return math.inf


class _FiringGrid:
    """Appendix B's inner problem on one approach conic: the firing anomaly in `window` (clipped to
    the anomalies ahead) with the least trim for a given retro dv vector, by a grid (double minima
    occur, Fig 3.25; the grid states are computed once) and bounded Brent about the best two grid
    minima."""

    def __init__(self, mu: float, x: np.ndarray, t: float, window, n_grid: int, r_d: float, i_d: float):
        el = _hyperbola(x, mu)
        limit = math.acos(-1.0 / el.e) - 1e-6
        self.lo, self.hi = max(window[0], el.nu, -limit), min(window[1], limit)
        if self.lo >= self.hi:
            raise ValueError("no firing anomaly of the window lies ahead on the hyperbola")
        self.mu, self.x, self.t, self.r_d, self.i_d = mu, x, t, r_d, i_d
        self.grid = np.linspace(self.lo, self.hi, n_grid)
        self.states = [state_at_anomaly(mu, x, t, nu)[1] for nu in self.grid]

    def trim_at(self, nu: float, dv_vec: np.ndarray) -> float:
        x_fire = state_at_anomaly(self.mu, self.x, self.t, nu)[1]
        return _trim_after(self.mu, x_fire, dv_vec, self.r_d, self.i_d)

    def best(self, dv_vec: np.ndarray) -> tuple[float, float]:
        """(least trim, its firing anomaly)."""
        costs = np.array([_trim_after(self.mu, s, dv_vec, self.r_d, self.i_d) for s in self.states])
        n, step = len(costs), self.grid[1] - self.grid[0]
        minima = [k for k in range(n)
                  if costs[k] <= costs[max(k - 1, 0)] and costs[k] <= costs[min(k + 1, n - 1)]]
        best = (math.inf, math.nan)
        for k in sorted(minima, key=lambda j: costs[j])[:2]:
            if not math.isfinite(costs[k]):
                continue
            bounds = (max(self.lo, self.grid[k] - step), min(self.hi, self.grid[k] + step))
            from scipy.optimize import minimize_scalar  # lazily: mis run starts faster

            opt = minimize_scalar(lambda nu: self.trim_at(nu, dv_vec), bounds=bounds, method="bounded",
                                  options={"xatol": 1e-8})
            best = min(best, (float(opt.fun), float(opt.x)), (float(costs[k]), float(self.grid[k])))
        return best


def retro_fixed_attitude(mu: float, x, t: float, dv: float, ra: float, dec: float, r_d: float, i_d: float, *,
                         window: tuple[float, float] = (-math.radians(30.0), math.radians(30.0)),
                         n_grid: int = 41) -> RetroFiring:
    """MAESTRO's retro fire analysis at one trial attitude (raeb-maestro §1.2 method 1, §3.5): the
    retro's thrust held at (RA, Dec) of the body-equatorial frame, fired at the anomaly of `window`
    (about periapsis) with the least post-retro trim (Appendix B's inner problem, `_FiringGrid`).
    Scanned over a grid of attitudes, its post-retro eccentricity and trim ΔV make the summary
    contour map of §3.5 from which the flight director isolates the good attitude range.

    Raises ValueError when no firing anomaly of the window is ahead, or when no firing there at this
    attitude closes the orbit (the trim cost is infinite everywhere).
    """
    x = np.asarray(x, float)
    u = unit_from_ra_dec(ra, dec)
    cost, nu = _FiringGrid(mu, x, t, window, n_grid, r_d, i_d).best(dv * u)
    if not math.isfinite(cost):
        raise ValueError(f"at RA {math.degrees(ra):.2f} deg, Dec {math.degrees(dec):.2f} deg no firing within "
                         f"{math.degrees(window[1]):.0f} deg of periapsis captures into a closed orbit")
    t_f, x_f = state_at_anomaly(mu, x, t, nu)
    firing = _fire("fixed_attitude", mu, t_f, x_f, dv * u)
    return replace(firing, trim=trim_cost(mu, firing.x_after, r_d, i_d))


def _attitude_step(payoff: Callable, x_att: np.ndarray, delta: float, floor: float, h: float = 1e-5):
    """Appendix B (10)-(11), corrected: dx = -D J^T (J D J^T)^-1 e with D = diag(x_i^2) (floored, so
    that a zero right ascension can still move) and e = -delta the payoff error to remove."""
    jac = np.array([(payoff(x_att + h * e) - payoff(x_att - h * e)) / (2.0 * h) for e in np.eye(2)])
    if not np.all(np.isfinite(jac)) or not np.any(jac):
        return None
    d = np.maximum(x_att**2, floor**2)
    return -d * jac * (-delta) / float(jac @ (d * jac))


def optimise_retro(mu: float, x, t: float, dv: float, r_d: float, i_d: float, *,
                   window: tuple[float, float] = (-math.radians(30.0), math.radians(30.0)), n_grid: int = 41,
                   increment: float = -0.01, gain_min: float = 1e-3, tol: float = 1e-5,
                   max_iterations: int = 60, floor: float = 0.1, max_turn: float = 0.2) -> RetroFiring:
    """Appendix B: the retro attitude (RA, Dec) and firing point that minimise the post-retro trim dv.

    The payoff V_T(RA, Dec) is the least trim over firing anomalies in `window` (about periapsis;
    MAESTRO's TRUE = 20 deg range is of this kind). Starting from the anti-velocity attitude at
    closest approach, each iteration asks for a payoff `increment` x gain lower (RAE-B: -0.01,
    km/s here), steps by (11) with numerical partials (capped at max_turn rad), raises the gain
    on success and lowers it otherwise; it stops when the gain falls below gain_min (MAESTRO's
    stopping criterion) or a successful step gains less than `tol` km/s.
    """
    x = np.asarray(x, float)
    grid = _FiringGrid(mu, x, t, window, n_grid, r_d, i_d)

    def payoff(att: np.ndarray) -> float:
        return grid.best(dv * unit_from_ra_dec(*att))[0]

    _, x_p = state_at_anomaly(mu, x, t, 0.0)
    att = np.array(ra_dec(-x_p[3:]))
    y, gain, its = payoff(att), 1.0, 0
    while gain >= gain_min and its < max_iterations:
        its += 1
        step = _attitude_step(payoff, att, increment * gain, floor)
        if step is None:
            break
        turn = float(np.linalg.norm(step))
        step = step * (max_turn / turn) if turn > max_turn else step
        y_new = payoff(att + step)
        if y_new >= y:
            gain *= 0.5
            continue
        att, y, gain, gained = att + step, y_new, gain * 2.0, y - y_new
        if gained < tol:
            break
    u = unit_from_ra_dec(*att)
    _, nu = grid.best(dv * u)
    t_f, x_f = state_at_anomaly(mu, x, t, nu)
    firing = _fire("optimised", mu, t_f, x_f, dv * u, iterations=its)
    return replace(firing, trim=trim_cost(mu, firing.x_after, r_d, i_d))
