"""Lunar-orbit trims: MAESTRO's Hohmann-plus-plane-change cost, T. Sun's two-impulse 180 deg
transfer, and a targeted two-impulse trim to a circular orbit of given radius and inclination.

References: raeb-maestro.md §1.7 (post-injection trim analysis, Sun's method, steps 1-12 with the
digest's corrections), §2.7 (MAESTRO's trim model).

States are relative to the central body (the Moon), km and km/s, in any inertial frame; the
inclination is measured from `pole` (default the frame's z axis, i.e. a body-equatorial frame).

* `hohmann_dv` (§2.7): the two in-plane impulses from apsides (r_p, r_a) to a circle of radius
  r_d. Case 1, r_a > r_d: the first impulse at r_a lowers the opposite apsis to r_d; case 2,
  r_a < r_d: the first at r_p raises the opposite apsis to r_d.
* `plane_change_dv`: a rotation by di about the nodal radius R, |dv3| = 2 sin(|di|/2) |R x V-|.
* `trim_cost`: MAESTRO's trim philosophy, the two Hohmann impulses plus the plane change on the
  intermediate orbit at its node of larger radius, and the fuel by the rocket equation.
* `sun_transfer`: Sun's optimal two-impulse 180 deg transfer between non-coplanar orbits to a
  circular final orbit, with the digest's corrected equations: the plane geometry of step 3
  (the desired plane through the departure point, sigma = acos(h_i . h_d)), the total dv of
  step 5 with the restored square roots, the 2/(n+1) constant and the 1/sqrt(n) unit factor, the
  split of step 6 as dV/dV1 = 1 + (1/sqrt n) sqrt(B/A), the radial speed of step 8 as
  v_rT1 = v_r1 dV2/(dV1 + dV2), and the 3-1-3 rotation of step 9 in its standard form. The
  transfer-plane angle omega1 (with omega1 + omega2 = sigma, eq. (13)) solves the optimality
  condition eq. (12) without its minus sign (as the digest verified), by bracketed root-finding
  where MAESTRO used Newton-Raphson. `sun_transfer_best` searches the departure point over the
  whole orbit (step 11) and refines each local minimum.
* `targeted_circular_trim`: Sun's first impulse corrected by targeting (targeting.solve) so that
  a propagator passed in (any force model) arrives at radius r_d; the second impulse then
  circularises there in a plane of inclination i_d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from mis.stdlib.burns import fuel_for_dv
from mis.stdlib.conics import (
    Elements,
    cartesian_to_keplerian,
    cross3,
    eccentricity_vector,
    time_since_periapsis,
)
from mis.stdlib.kepler import kepler_step
from mis.stdlib.targeting import TargetResult, solve

Z = np.array([0.0, 0.0, 1.0])


def hohmann_dv(mu: float, r_p: float, r_a: float, r_d: float) -> tuple[float, float, int]:
    """(dv1, dv2, case) of MAESTRO's in-plane trim from apsides (r_p, r_a) to the circle r_d (§2.7)."""
    if r_a > r_d:  # case 1: first impulse at r_a
        dv1 = math.sqrt(2.0 * mu / r_a) * abs(math.sqrt(r_d / (r_a + r_d)) - math.sqrt(r_p / (r_a + r_p)))
        dv2 = math.sqrt(mu / r_d) * abs(math.sqrt(2.0 * r_a / (r_a + r_d)) - 1.0)
        return dv1, dv2, 1
    dv1 = math.sqrt(2.0 * mu / r_p) * abs(math.sqrt(r_d / (r_p + r_d)) - math.sqrt(r_a / (r_a + r_p)))
    dv2 = math.sqrt(mu / r_d) * abs(math.sqrt(2.0 * r_p / (r_p + r_d)) - 1.0)
    return dv1, dv2, 2


def plane_change_velocity(r_node, v_minus, delta_i: float) -> np.ndarray:
    """V+ = cos di V- + (1 - cos di)(R.V-) R + sin di R x V- (a rotation by di about R, §2.7)."""
    r_hat = np.asarray(r_node, float) / np.linalg.norm(r_node)
    v = np.asarray(v_minus, float)
    c, s = math.cos(delta_i), math.sin(delta_i)
    return c * v + (1.0 - c) * float(r_hat @ v) * r_hat + s * np.cross(r_hat, v)


def plane_change_dv(h: float, r_node: float, delta_i: float) -> float:
    """|dv3| = 2 sin(|di|/2) |R x V-| (§2.7), with |R x V-| = h / r_node for the unit nodal radius R
    (h the angular momentum per unit mass, r_node the radius at the node)."""
    return 2.0 * math.sin(0.5 * abs(delta_i)) * h / r_node


@dataclass(frozen=True)
class TrimCost:
    """MAESTRO's trim: in-plane dv1, dv2 (case 1 or 2), the plane change dv3 at the node of larger
    radius r_node of the intermediate orbit, the total, and the fuel from mass m0 (nan without m0)."""

    dv1: float
    dv2: float
    dv3: float
    total: float
    case: int
    delta_i: float
    r_node: float
    fuel: float = math.nan


def _unit(v: np.ndarray) -> np.ndarray:
    return v / math.sqrt(float(v @ v))


def _intermediate(mu: float, x: np.ndarray, r_d: float):
    """(r_p, r_a, p_i, e_i, periapsis direction of the intermediate orbit, h_hat) for §2.7. Case 1 has
    apsides r_d (at the old periapsis, now the lower apsis) and r_a; case 2 has r_p and r_d (at the
    old apoapsis, now the higher apsis): the periapsis stays along the old one either way."""
    h_vec = cross3(x[:3], x[3:])
    h_hat = _unit(h_vec)
    p = float(h_vec @ h_vec) / mu
    e_vec = eccentricity_vector(x, mu)
    e = float(np.linalg.norm(e_vec))
    if e >= 1.0:
        raise ValueError(f"the orbit is not closed (e = {e}): no trim")
    peri = _unit(e_vec) if e > 1e-12 else _unit(x[:3])
    r_p, r_a = p / (1.0 + e), p / (1.0 - e)
    lo, hi = (r_d, r_a) if r_a > r_d else (r_p, r_d)
    e_i = (hi - lo) / (hi + lo)
    return r_p, r_a, 2.0 * hi * lo / (hi + lo), e_i, peri, h_hat


def trim_cost(mu: float, x, r_d: float, i_d: float, *, pole=Z, m0: float | None = None,
              isp: float | None = None) -> TrimCost:
    """MAESTRO's trim cost from the state x to a circle of radius r_d and inclination i_d (to `pole`):
    Hohmann dv1 + dv2 plus the plane change at the larger-radius node of the intermediate orbit
    (§1.4, §2.7); fuel = m0 (1 - exp(-dv/c)) with the trim engine's Isp (nan without m0 or isp)."""
    x = np.asarray(x, float)
    k = _unit(np.asarray(pole, float))
    r_p, r_a, p_i, e_i, peri, h_hat = _intermediate(mu, x, r_d)
    dv1, dv2, case = hohmann_dv(mu, r_p, r_a, r_d)
    delta_i = i_d - math.acos(max(-1.0, min(1.0, float(h_hat @ k))))
    node = cross3(k, h_hat)
    q_hat = cross3(h_hat, peri)
    if math.sqrt(float(node @ node)) < 1e-12:  # equatorial: no node line; the apoapsis is the widest point
        r_node = p_i / (1.0 - e_i)
    else:
        node = _unit(node)
        anomalies = [math.atan2(float(d @ q_hat), float(d @ peri)) for d in (node, -node)]
        r_node = max(p_i / (1.0 + e_i * math.cos(f)) for f in anomalies)
    dv3 = plane_change_dv(math.sqrt(mu * p_i), r_node, delta_i)
    total = dv1 + dv2 + dv3
    fuel = fuel_for_dv(m0, total, isp) if m0 is not None and isp is not None else math.nan
    return TrimCost(dv1, dv2, dv3, total, case, delta_i, r_node, fuel)


# ---- Sun's optimal two-impulse 180 deg transfer (raeb-maestro §1.7) ----------------------------


def orbit_to_reference(raan: float, i: float, psi: float) -> np.ndarray:
    """Step 9 (eq. 11), the standard 3-1-3 form the digest restores: columns are the radial,
    transversal and normal directions of the orbit plane at argument of latitude psi = f + omega."""
    co, so, ci, si, cp, sp = (math.cos(raan), math.sin(raan), math.cos(i), math.sin(i), math.cos(psi),
                              math.sin(psi))
    return np.array([
        [cp * co - ci * so * sp, -sp * co - ci * so * cp, si * so],
        [cp * so + ci * co * sp, -sp * so + ci * co * cp, -si * co],
        [si * sp, si * cp, ci],
    ])


def desired_normals(r_hat: np.ndarray, pole: np.ndarray, i_d: float) -> list[np.ndarray]:
    """Step 3: the normals of the planes of inclination i_d through the direction r_hat (0, 1 or 2).
    h = cos b e1 + sin b e2 with e1 the pole's projection normal to r_hat: cos b = cos i_d/|k_perp|,
    solvable iff |sin(decl r_hat)| <= sin i_d, i.e. |sin i_i sin lambda| <= sin i_d."""
    k = _unit(np.asarray(pole, float))
    k_perp = k - float(k @ r_hat) * r_hat
    size = float(np.linalg.norm(k_perp))
    if size < 1e-12 or abs(math.cos(i_d)) > size * (1.0 + 1e-12):
        return []
    e1 = k_perp / size
    e2 = np.cross(r_hat, e1)
    cb = max(-1.0, min(1.0, math.cos(i_d) / size))
    sb = math.sqrt(1.0 - cb * cb)
    return [cb * e1 + sb * e2] if sb == 0.0 else [cb * e1 + sb * e2, cb * e1 - sb * e2]


def sun_dv_normalised(v_r1: float, v_t1: float, n: float, omega1: float,
                      sigma: float) -> tuple[float, float, float]:
    """Step 5, corrected: (dV, sqrt A, sqrt B) in units of sqrt(mu/r1), with omega2 = sigma - omega1,
    A = v_T1^2 - 2 sqrt(2n/(n+1)) v_T1 cos w1 + 2n/(n+1), B = 1 - 2 sqrt(2/(n+1)) cos w2 + 2/(n+1),
    dV = sqrt(v_r1^2 + (sqrt A + sqrt B / sqrt n)^2)."""
    k1, k2 = 2.0 * n / (n + 1.0), 2.0 / (n + 1.0)
    a = max(0.0, v_t1 * v_t1 - 2.0 * math.sqrt(k1) * v_t1 * math.cos(omega1) + k1)
    b = max(0.0, 1.0 - 2.0 * math.sqrt(k2) * math.cos(sigma - omega1) + k2)
    sa, sb = math.sqrt(a), math.sqrt(b)
    return math.sqrt(v_r1 * v_r1 + (sa + sb / math.sqrt(n)) ** 2), sa, sb


def optimal_omega1(v_t1: float, n: float, sigma: float) -> float:
    """Eq. (12)-(13): d(sqrt A + sqrt B/sqrt n)/d w1 = 0 on [0, sigma], i.e. sin w2/sin w1 =
    n sqrt(B)/(sqrt(A)/v_T1) (the digest's sign, with w1 + w2 = sigma); unique (Sun). A root
    bracketed between the ends, where the slope has opposite signs, kept only if it is cheaper than
    both ends: from a circle of radius r_d (n = 1, v_T1 = 1) sqrt A + sqrt B = 2 sin(w1/2) + 2 sin(w2/2)
    is concave, the root its maximum, and the optimum the one-impulse plane change at an end."""
    if sigma == 0.0:
        return 0.0
    from scipy.optimize import brentq  # lazily: mis run starts faster

    rho1, rho2 = math.sqrt(2.0 * n / (n + 1.0)), math.sqrt(2.0 / (n + 1.0))

    def slope(w1: float) -> float:
        _, sa, sb = sun_dv_normalised(0.0, v_t1, n, w1, sigma)
        sa, sb = max(sa, 1e-300), max(sb, 1e-300)
        return rho1 * v_t1 * math.sin(w1) / sa - rho2 * math.sin(sigma - w1) / (sb * math.sqrt(n))

    lo, hi = (0.0, sigma) if sigma > 0.0 else (sigma, 0.0)
    f_lo, f_hi = slope(lo), slope(hi)
    candidates = [lo, hi]
    if f_lo * f_hi <= 0.0:
        candidates.append(brentq(slope, lo, hi, xtol=1e-15, rtol=1e-15))
    return min(candidates, key=lambda w1: sun_dv_normalised(0.0, v_t1, n, w1, sigma)[0])


@dataclass(frozen=True)
class SunTransfer:
    """Sun's transfer from the departure state x1 (dt_depart after the given state): impulse 1 there,
    impulse 2 after tof at the antipodal point on the circle r_d. dv = dv1 + dv2 (km/s); rtn1 is
    impulse 1 in the initial orbit's (radial, transversal, normal) axes; omega1 + omega2 = sigma are
    the signed transfer-plane angles; v_rt1 the transfer's radial speed at departure (km/s)."""

    dv: float
    dv1: float
    dv2: float
    dv1_vec: np.ndarray
    dv2_vec: np.ndarray
    rtn1: np.ndarray
    sigma: float
    omega1: float
    omega2: float
    v_rt1: float
    n: float
    tof: float
    dt_depart: float
    x1: np.ndarray
    x2: np.ndarray
    h_desired: np.ndarray


def _sun_geometry(x: np.ndarray, h_d: np.ndarray):
    """(r1, r_hat, t_hat, h_hat, v_r1, v_T1 (dimensional), signed sigma) at the departure point."""
    r1 = float(np.linalg.norm(x[:3]))
    r_hat = x[:3] / r1
    h_hat = _unit(np.cross(x[:3], x[3:]))
    t_hat = np.cross(h_hat, r_hat)
    sigma = math.atan2(-float(h_d @ t_hat), float(h_d @ h_hat))  # h_d = cos s h - sin s t (both contain r)
    return r1, r_hat, t_hat, h_hat, float(x[3:] @ r_hat), float(x[3:] @ t_hat), sigma


def _sun_for_plane(mu: float, x: np.ndarray, r_d: float, h_d: np.ndarray) -> SunTransfer:
    """Steps 4-9 for one desired plane through the departure point."""
    r1, r_hat, t_hat, h_hat, v_r, v_t, sigma = _sun_geometry(x, h_d)
    unit1, n = math.sqrt(mu / r1), r_d / r1
    w1 = optimal_omega1(v_t / unit1, n, sigma)
    dv_n, sa, sb = sun_dv_normalised(v_r / unit1, v_t / unit1, n, w1, sigma)
    dv = unit1 * dv_n
    dv1 = dv / (1.0 + math.sqrt(sb * sb / n) / sa) if sa > 0.0 else 0.0  # step 6, corrected
    dv2 = dv - dv1
    v_rt1 = v_r * dv2 / dv if dv > 0.0 else v_r  # step 8, corrected (10)
    t_tr = math.cos(w1) * t_hat + math.sin(w1) * h_hat  # transfer plane turned by w1 about r
    v_tr1 = v_rt1 * r_hat + unit1 * math.sqrt(2.0 * n / (n + 1.0)) * t_tr
    unit2 = math.sqrt(mu / r_d)
    v_tr2 = v_rt1 * r_hat - unit2 * math.sqrt(2.0 / (n + 1.0)) * t_tr  # at -r_hat: v_r -> -v_r, t -> -t
    v_final = -unit2 * np.cross(h_d, r_hat)  # circular, in the desired plane, at -r_hat
    dv1_vec, dv2_vec = v_tr1 - x[3:], v_final - v_tr2
    el = cartesian_to_keplerian(x, mu)
    rtn1 = orbit_to_reference(el.raan, el.i, el.argp + el.nu).T @ dv1_vec  # step 9
    x1 = np.concatenate([x[:3], v_tr1])
    x2 = np.concatenate([-r_d * r_hat, v_final])
    return SunTransfer(dv, dv1, dv2, dv1_vec, dv2_vec, rtn1, sigma, w1, sigma - w1, v_rt1, n,
                       _half_revolution(mu, x1), 0.0, x1, x2, h_d)


def _half_revolution(mu: float, x1: np.ndarray) -> float:
    """Time from x1 to the antipodal point (true anomaly + pi) on its conic."""
    el = cartesian_to_keplerian(x1, mu)
    if el.e >= 1.0:
        raise ValueError("the transfer orbit is open: no 180 deg transfer")
    t_a = time_since_periapsis(el, mu)
    t_b = time_since_periapsis(Elements(el.a, el.e, el.i, el.raan, el.argp, el.nu + math.pi), mu)
    return (t_b - t_a) % el.period(mu)


def sun_transfer(mu: float, x, r_d: float, i_d: float, *, pole=Z) -> SunTransfer:
    """Sun's two-impulse 180 deg transfer departing at the state x (steps 1-9), the cheaper of the
    two desired planes through the departure point. ValueError if no plane of inclination i_d
    contains it (step 3: |sin i_i sin lambda| > sin i_d)."""
    x = np.asarray(x, float)
    normals = desired_normals(x[:3] / np.linalg.norm(x[:3]), np.asarray(pole, float), i_d)
    if not normals:
        raise ValueError("no plane of inclination i_d passes through the departure point")
    return min((_sun_for_plane(mu, x, r_d, h) for h in normals), key=lambda s: s.dv)


def _sun_after(mu: float, x: np.ndarray, r_d: float, i_d: float, pole, dt: float) -> SunTransfer | None:
    """Sun's transfer departing dt after the state x (None where step 3 has no plane)."""
    r, v = kepler_step(mu, x[:3], x[3:], dt)
    try:
        s = sun_transfer(mu, np.concatenate([r, v]), r_d, i_d, pole=pole)
    except ValueError:
        return None
    return replace(s, dt_depart=dt)


def sun_transfer_best(mu: float, x, r_d: float, i_d: float, *, pole=Z, n_grid: int = 72) -> SunTransfer:
    """Step 11: the departure point anywhere on the initial orbit. A scan of n_grid points evenly
    spaced in time over one period, then each local minimum refined by bounded Brent (MAESTRO
    used half-interval iteration); the least of the local minima. ValueError if none is feasible."""
    x = np.asarray(x, float)
    period = cartesian_to_keplerian(x, mu).period(mu)
    times = period * np.arange(n_grid) / n_grid
    costs = [(s.dv if (s := _sun_after(mu, x, r_d, i_d, pole, t)) is not None else math.inf) for t in times]
    best: SunTransfer | None = None
    for k in range(n_grid):
        if not (costs[k] <= costs[k - 1] and costs[k] <= costs[(k + 1) % n_grid]) or costs[k] == math.inf:
            continue
        step = period / n_grid

        def cost(t: float) -> float:
            s = _sun_after(mu, x, r_d, i_d, pole, t % period)
            return s.dv if s is not None else math.inf

        from scipy.optimize import minimize_scalar  # lazily: mis run starts faster

        opt = minimize_scalar(cost, bounds=(times[k] - step, times[k] + step), method="bounded",
                              options={"xatol": 1e-6 * step})
        found = _sun_after(mu, x, r_d, i_d, pole, float(opt.x) % period)
        if found is not None and (best is None or found.dv < best.dv):
            best = found
    if best is None:
        raise ValueError("no departure point on the orbit admits a plane of inclination i_d")
    return best


@dataclass(frozen=True)
class CircularTrim:
    """A targeted two-impulse trim: dv1 at t1, dv2 at t2, the state after dv2, the total dv and the
    targeting result (target: the arrival radius at t2)."""

    result: TargetResult
    t1: float
    dv1: np.ndarray
    t2: float
    dv2: np.ndarray
    x_final: np.ndarray
    total: float


def targeted_circular_trim(propagator, t0: float, x0, r_d: float, i_d: float, *, mu: float, pole=Z,
                           depart: str = "now", tol: float = 1e-3, **solve_options) -> CircularTrim:
    """A trim to the circle (r_d, i_d) about the propagator's centre, in its force model.

    The first impulse departs at t0 ('now') or at Sun's best departure point ('best', reached by
    coasting with the propagator). Sun's transfer (with the central body's mu) gives the first
    guess of dv1 and the arrival epoch t2 = t1 + tof. dv1 is then targeted (targeting.solve) so
    that the propagated arc is at radius r_d at t2 (tol, km): one target and three controls, so
    the minimum-norm correction of Sun's impulse. The arrival point is not held: for a 180 deg
    transfer its direction barely depends on the out-of-plane part of dv1 (the arc's plane turns
    about the line through both ends), so targeting it would be singular. dv2 then puts the
    velocity on the circle through the arrival point in the plane of inclination i_d nearest
    Sun's desired plane (step 3 at the arrival point). ValueError if no such plane exists.
    """
    k = _unit(np.asarray(pole, float))
    t1, x1 = t0, np.asarray(x0, float)
    if depart == "best":
        t1 = t0 + sun_transfer_best(mu, x1, r_d, i_d, pole=k).dt_depart
        x1 = propagator.propagate(t0, x1, t1).x1 if t1 != t0 else x1
    guess = sun_transfer(mu, x1, r_d, i_d, pole=k)
    t2 = t1 + guess.tof

    def arrival(dv1) -> np.ndarray:
        return propagator.propagate(t1, x1 + np.concatenate([np.zeros(3), dv1]), t2).x1

    res = solve(lambda u: [np.linalg.norm(arrival(u)[:3])], guess.dv1_vec, [r_d], tol=tol, **solve_options)
    x2 = arrival(res.u)
    r = float(np.linalg.norm(x2[:3]))
    planes = desired_normals(x2[:3] / r, k, i_d)
    if not planes:
        raise ValueError("no plane of inclination i_d passes through the arrival point")
    h_d = max(planes, key=lambda h: float(h @ guess.h_desired))
    v_circ = math.sqrt(mu / r) * cross3(h_d, x2[:3] / r)
    x_final = np.concatenate([x2[:3], v_circ])
    return CircularTrim(res, t1, res.u, t2, v_circ - x2[3:], x_final,
                        float(np.linalg.norm(res.u) + np.linalg.norm(v_circ - x2[3:])))
