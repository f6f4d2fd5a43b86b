"""Numerical averaging of the orbital elements (plugin `averaged`): MAESTRO's lunar orbit
prediction (NASA CR-132924 §2.6; ../shared/reference/raeb-maestro.md §1.6; Uphoff, "Numerical
Averaging in Orbit Prediction", AIAA 72-934).

Elements. E = [a, k = e cos w, h = e sin w, i, Omega, lambda = M + w], non-singular in e (MAESTRO's
method 8 uses [p, e sin w, e cos w, u, i, Omega], Appendix A; the fast variable here is the mean
argument of latitude, as in its method 5, so that its unperturbed rate is n and the averaging is
over time). Their rates under a perturbing acceleration with radial, along-track and normal
components R, S, W (Gauss; Appendix A, with its (1 + r/p) correction), p = h^2/mu, u = w + f:

    da/dt = 2 a^2 (v . a_p)/mu
    dk/dt = sqrt(p/mu) [ sin u R + ((1 + r/p) cos u + (r/p) k) S + (r/p) h sin u cot i W ]
    dh/dt = sqrt(p/mu) [ -cos u R + ((1 + r/p) sin u + (r/p) h) S - (r/p) k sin u cot i W ]
    di/dt = r cos u W/sqrt(mu p),   dOmega/dt = r sin u W/(sqrt(mu p) sin i)
    dlambda/dt = n + [ -p (e cos f) R + (p + r)(e sin f) S ]/(sqrt(mu p)(1 + eta)) - 2 eta r R/sqrt(mu p)
                 - r sin u cot i W/sqrt(mu p),      eta = sqrt(1 - e^2)

(dlambda/dt is dM/dt + dw/dt of the Gauss equations with (1 - eta)/e = e/(1 + eta), so nothing is
singular at e = 0). The perturbing acceleration a_p is the whole force model of the propagator
(mis.stdlib.forces: the third bodies, the harmonic field, zonal terms, radiation pressure) less
the central -mu r/r^3, evaluated by the same compiled code as the `nbody` plugin.

Averaging (§2.6, eq. for the mean rate): dE/dt (mean) = (1/tau) int_{t - tau/2}^{t + tau/2} F(E, s) ds,
tau = 2 pi/n(a), the elements held constant over the revolution, split into `intervals` equal
parts each integrated by `points`-point Gauss-Legendre quadrature (MAESTRO for RAE-B: 3 x 6, 18
force evaluations per revolution). Two windows (`time_window`):

- `moving`, MAESTRO's: the point at s is on the Kepler orbit of E with lambda advanced by n (s - t),
  and the bodies and the Moon's rotation are taken at s. The window does not cancel the part
  sinc((k n - m w) tau/2) ~ m w tau/(2 pi k) of each short-period term (w the Moon's rotation or
  the Earth's motion; 0.6 % x m for RAE-B), nor the quadrature error, and both depend on lambda:
  the mean rates ripple at the orbital frequency and an adaptive integrator follows the ripple
  with steps of minutes (RAE-B, 60 days: 4.0 s of CPU against 0.38 s for the full integration).
- `fixed` (default): the forces at t, the points at fixed phases lambda_q = 2 pi q of the
  revolution: the average over the fast angle. The mean rates then depend on t only through the
  slow motion of the bodies and of the Moon's figure, and steps are hours long. Its mean differs
  from MAESTRO's running mean by the same sinc residue (a first-order, bounded difference:
  tests/stdlib/test_averaged.py bounds it at 10 % of each element's short-period amplitude).

The quadrature must resolve the harmonics of the orbit that the field excites, up to k ~ N + 1
for a field of degree N: with the phases fixed, its error is a bias, not a ripple. Measured on
RAE-B's orbit over 365 days with GL0660B 8 x 8 (bench/averaging.py; largest difference from the
running means of the full integration, full integration 2.3 s of CPU):

    quadrature        CPU      speed-up   e          i
    6 x 6, fixed      0.53 s   4.3x       1.4e-6     3.2e-4 deg
    3 x 6, fixed      0.26 s   8.7x       2.5e-4     6.5e-4 deg   (MAESTRO's 18 points: too few for degree 8)

The mean elements are integrated by Dormand-Prince 5(4), compiled with the rates (the whole
mean-element integration is one compiled call), with the cubic Hermite interpolant of each step
as dense output.

Start-up (§2.6.2): the osculating state x0 is integrated (the `nbody` propagator with the same
forces) while the running means E(t) = (1/t) int_0^t E_osc dt are formed (lambda unwrapped);
at the first t where the Kepler period of the running-mean a equals t, the running means are
the mean elements at t0 + t/2. The mean system is integrated from there, backward to t0 and
forward to t1.

States. The arcs of this propagator carry mean states: `Arc.state(t)` is the Cartesian state of
the mean elements at t, `mean_elements(t)` the elements. A propagate that starts from the final
state and epoch of the previous arc continues its mean elements (no new start-up); any other
initial state is taken as osculating. `full` is the `nbody` propagator of the same forces (the
osculating truth the averaging is checked against: tests/stdlib/test_averaged.py).

Not offered: the STM, and geometric events (a mean orbit has no periapsis passage to locate);
the arc stops with a reported failure when the mean periapsis falls inside the centre body.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
from numba import njit

from mis.stdlib.environment import Environment
from mis.stdlib.forces import W_ACC, W_TIME, acceleration, work_size
from mis.stdlib.propagators.base import Arc, EventSpec, PropagationError
from mis.stdlib.propagators.nbody import NBodyPropagator

STARTUP_SAMPLES = 400  # osculating samples per revolution in the start-up's running means
NBODY_PARAMS = ("center", "bodies", "zonal", "harmonics", "srp", "srp_area", "srp_cr", "srp_mass", "rtol",
                "atol", "max_steps", "wall_time")


# ---- elements, compiled ---------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def elements(x: np.ndarray, mu: float) -> np.ndarray:
    """[a, k, h, i, Omega, lambda] of a Cartesian state (module doc); lambda in [0, 2 pi)."""
    rx, ry, rz, vx, vy, vz = x[0], x[1], x[2], x[3], x[4], x[5]
    rn = math.sqrt(rx * rx + ry * ry + rz * rz)
    v2 = vx * vx + vy * vy + vz * vz
    a = 1.0 / (2.0 / rn - v2 / mu)
    hx, hy, hz = ry * vz - rz * vy, rz * vx - rx * vz, rx * vy - ry * vx
    hm = math.sqrt(hx * hx + hy * hy + hz * hz)
    i = math.acos(min(1.0, max(-1.0, hz / hm)))
    node = math.atan2(hx, -hy)
    nx, ny = math.cos(node), math.sin(node)
    # the in-plane axis 90 deg ahead of the node: h_hat x n_hat
    mx, my, mz = -hz * ny / hm, hz * nx / hm, (hx * ny - hy * nx) / hm
    rv = rx * vx + ry * vy + rz * vz
    ex = (v2 / mu - 1.0 / rn) * rx - rv / mu * vx
    ey = (v2 / mu - 1.0 / rn) * ry - rv / mu * vy
    ez = (v2 / mu - 1.0 / rn) * rz - rv / mu * vz
    k = ex * nx + ey * ny
    h = ex * mx + ey * my + ez * mz
    e = math.sqrt(k * k + h * h)
    u = math.atan2((rx * mx + ry * my + rz * mz), (rx * nx + ry * ny))
    w = math.atan2(h, k)
    f = u - w
    big_e = 2.0 * math.atan2(math.sqrt(1.0 - e) * math.sin(0.5 * f), math.sqrt(1.0 + e) * math.cos(0.5 * f))
    lam = (big_e - e * math.sin(big_e) + w) % (2.0 * math.pi)
    out = np.empty(6)
    out[0], out[1], out[2], out[3], out[4], out[5] = a, k, h, i, node % (2.0 * math.pi), lam
    return out


@njit(cache=True, error_model="numpy")
def cartesian(el: np.ndarray, mu: float, dt: float) -> np.ndarray:
    """The Cartesian state of elements `el` after dt s of Kepler motion (lambda + n dt)."""
    a, k, h, i, node = el[0], el[1], el[2], el[3], el[4]
    e = math.sqrt(k * k + h * h)
    w = math.atan2(h, k)
    n = math.sqrt(mu / (a * a * a))
    m = (el[5] + n * dt - w) % (2.0 * math.pi)
    big_e = m + e * math.sin(m)
    for _ in range(30):  # Newton on Kepler's equation
        d = (big_e - e * math.sin(big_e) - m) / (1.0 - e * math.cos(big_e))
        big_e -= d
        if abs(d) < 1e-15:
            break
    ce, se = math.cos(big_e), math.sin(big_e)
    eta = math.sqrt(1.0 - e * e)
    px, py = a * (ce - e), a * eta * se  # perifocal position
    rn = a * (1.0 - e * ce)
    s = math.sqrt(mu * a) / rn
    qx, qy = -s * se, s * eta * ce  # perifocal velocity
    cw, sw, ci, si, co, so = math.cos(w), math.sin(w), math.cos(i), math.sin(i), math.cos(node), math.sin(node)
    p1 = np.array([co * cw - so * sw * ci, so * cw + co * sw * ci, sw * si])  # perifocal x in ICRF
    p2 = np.array([-co * sw - so * cw * ci, -so * sw + co * cw * ci, cw * si])  # perifocal y
    out = np.empty(6)
    out[:3] = px * p1 + py * p2
    out[3:] = qx * p1 + qy * p2
    return out


@njit(cache=True, error_model="numpy")
def element_rates(x: np.ndarray, ap: np.ndarray, mu: float) -> np.ndarray:
    """dE/dt of the osculating elements at state x under the perturbing acceleration ap (module doc)."""
    el = elements(x, mu)
    a, k, h, i = el[0], el[1], el[2], el[3]
    rx, ry, rz = x[0], x[1], x[2]
    rn = math.sqrt(rx * rx + ry * ry + rz * rz)
    hx, hy, hz = ry * x[5] - rz * x[4], rz * x[3] - rx * x[5], rx * x[4] - ry * x[3]
    hm = math.sqrt(hx * hx + hy * hy + hz * hz)
    p = hm * hm / mu
    ur = np.array([rx, ry, rz]) / rn
    uh = np.array([hx, hy, hz]) / hm
    us = np.cross(uh, ur)
    big_r, big_s, big_w = ap @ ur, ap @ us, ap @ uh
    node = el[4]
    nx, ny = math.cos(node), math.sin(node)
    mx, my, mz = -uh[2] * ny, uh[2] * nx, uh[0] * ny - uh[1] * nx
    u = math.atan2(rx * mx + ry * my + rz * mz, rx * nx + ry * ny)
    su, cu = math.sin(u), math.cos(u)
    sqp = math.sqrt(p / mu)
    q = rn / p
    cot = math.cos(i) / math.sin(i)
    e2 = k * k + h * h
    eta = math.sqrt(1.0 - e2)
    ecf = p / rn - 1.0
    esf = sqp * (rx * x[3] + ry * x[4] + rz * x[5]) / rn
    out = np.empty(6)
    out[0] = 2.0 * a * a * (ap[0] * x[3] + ap[1] * x[4] + ap[2] * x[5]) / mu
    out[1] = sqp * (su * big_r + ((1.0 + q) * cu + q * k) * big_s + q * h * su * cot * big_w)
    out[2] = sqp * (-cu * big_r + ((1.0 + q) * su + q * h) * big_s - q * k * su * cot * big_w)
    out[3] = rn * cu * big_w / hm
    out[4] = rn * su * big_w / (hm * math.sin(i))
    out[5] = (math.sqrt(mu / (a * a * a)) + (-p * ecf * big_r + (p + rn) * esf * big_s) / (hm * (1.0 + eta))
              - 2.0 * eta * rn * big_r / hm - rn * su * cot * big_w / hm)
    return out


@njit(cache=True, error_model="numpy")
def mean_rates(coef: np.ndarray, data: np.ndarray, pole: np.ndarray, par: np.ndarray, t: float,
               el: np.ndarray, mu: float, intervals: int, nodes: np.ndarray, weights: np.ndarray,
               moving: bool, work: np.ndarray) -> np.ndarray:
    """The averaged rates at t: `intervals` x len(nodes) Gauss points over one period, the forces
    at t (`moving` False) or at the time of each point (MAESTRO's window; module doc)."""
    tau = 2.0 * math.pi * math.sqrt(el[0] ** 3 / mu)
    out = np.zeros(6)
    work[W_TIME] = np.nan
    fixed = el.copy()
    for j in range(intervals):
        for q in range(nodes.shape[0]):
            phase = (j + 0.5 * (nodes[q] + 1.0)) / intervals - 0.5  # in revolutions, -1/2 .. 1/2
            dt = phase * tau
            if moving:  # MAESTRO's window: the orbit from its current phase, the forces there
                x = cartesian(el, mu, dt)
            else:  # the average over the fast angle at t: the same points on the orbit at any t
                fixed[5] = 2.0 * math.pi * phase
                x = cartesian(fixed, mu, 0.0)
            acceleration(coef, data, pole, par, t + dt if moving else t, x[0], x[1], x[2], work, False)
            r3 = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) ** 1.5
            ap = np.empty(3)
            for c in range(3):
                ap[c] = work[W_ACC + c] + mu * x[c] / r3
            out += (0.5 * weights[q] / intervals) * element_rates(x, ap, mu)
    return out


# Dormand-Prince 5(4) (Dormand & Prince 1980; Hairer, Norsett & Wanner, "Solving ODEs I", Table 5.2)
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
_E = np.array([35 / 384 - 5179 / 57600, 0.0, 500 / 1113 - 7571 / 16695, 125 / 192 - 393 / 640,
               -2187 / 6784 + 92097 / 339200, 11 / 84 - 187 / 2100, -1 / 40])  # 5th - 4th order weights


@njit(cache=True, error_model="numpy")
def integrate_mean(coef: np.ndarray, data: np.ndarray, pole: np.ndarray, par: np.ndarray, t0: float,
                   y0: np.ndarray, t1: float, mu: float, intervals: int, nodes: np.ndarray, weights: np.ndarray,
                   moving: bool, rtol: float, scale: np.ndarray, max_step: float, max_steps: int, work: np.ndarray):
    """The mean elements from t0 to t1 by Dormand-Prince 5(4) with step control on the error
    scaled by rtol (|y| + scale): (epochs (k,), elements (k, 6), rates (k, 6), status 0 or 1)."""
    direction = 1.0 if t1 >= t0 else -1.0
    ts = np.empty(max_steps + 1)
    ys = np.empty((max_steps + 1, 6))
    fs = np.empty((max_steps + 1, 6))
    k = np.empty((7, 6))
    t, y = t0, y0.copy()
    f = mean_rates(coef, data, pole, par, t, y, mu, intervals, nodes, weights, moving, work)
    ts[0], ys[0], fs[0] = t, y, f
    h = min(max_step, abs(t1 - t0), 3600.0)
    n = 0
    while direction * (t1 - t) > 0.0:
        if n >= max_steps:
            return ts[:n + 1], ys[:n + 1], fs[:n + 1], 1
        h = min(h, abs(t1 - t))
        k[0] = f
        for st in range(1, 7):
            yi = y.copy()
            for j in range(st):
                yi += direction * h * _A[st, j] * k[j]
            k[st] = mean_rates(coef, data, pole, par, t + direction * h * _C[st], yi, mu, intervals, nodes,
                               weights, moving, work)
        y_new = y + direction * h * (_A[6, 0] * k[0] + _A[6, 2] * k[2] + _A[6, 3] * k[3] + _A[6, 4] * k[4]
                                     + _A[6, 5] * k[5])
        err = 0.0
        for i in range(6):
            e_i = h * (_E[0] * k[0, i] + _E[2] * k[2, i] + _E[3] * k[3, i] + _E[4] * k[4, i] + _E[5] * k[5, i]
                       + _E[6] * k[6, i])
            sc = rtol * (max(abs(y[i]), abs(y_new[i])) + scale[i])
            err += (e_i / sc) ** 2
        err = math.sqrt(err / 6.0)
        if err <= 1.0:
            t += direction * h
            y = y_new
            f = k[6].copy()
            n += 1
            ts[n], ys[n], fs[n] = t, y, f
        h *= min(5.0, max(0.2, 0.9 * (err + 1e-300) ** -0.2))
        h = min(h, max_step)
    return ts[:n + 1], ys[:n + 1], fs[:n + 1], 0


class _Hermite:
    """Dense output of the mean elements: the cubic Hermite interpolant of each step."""

    def __init__(self, ts: np.ndarray, ys: np.ndarray, fs: np.ndarray):
        order = np.argsort(ts)
        self.ts, self.ys, self.fs = ts[order], ys[order], fs[order]

    def __call__(self, t: float) -> np.ndarray:
        ts = self.ts
        if len(ts) == 1:
            return self.ys[0].copy()
        i = int(min(max(np.searchsorted(ts, t) - 1, 0), len(ts) - 2))
        h = ts[i + 1] - ts[i]
        s = (t - ts[i]) / h
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * self.ys[i] + h10 * h * self.fs[i] + h01 * self.ys[i + 1] + h11 * h * self.fs[i + 1]


# ---- the plugin -----------------------------------------------------------------------------------


@dataclass
class AveragedArc(Arc):
    """An arc of mean states; `mean_elements(t)` the mean [a, k, h, i, Omega, lambda] at t."""

    mean: Any = None  # t -> elements
    startup: dict | None = None  # the start-up's epoch and window, when this arc made one

    def mean_elements(self, t: float) -> np.ndarray:
        return np.asarray(self.mean(t), dtype=float)


class AveragedPropagator:
    """Mean elements by numerical averaging (plugin `averaged`); see the module doc."""

    def __init__(self, params: Any, env: Environment):
        self.center: str = params.center
        self.env = env
        self.full = NBodyPropagator(SimpleNamespace(**{k: getattr(params, k) for k in NBODY_PARAMS},
                                                    max_step=float(params.max_step)), env)
        self.mu = env.gm(self.center)
        self.intervals, self.points = int(params.intervals), int(params.points)
        self.mean_rtol = float(params.mean_rtol)
        self.moving = params.time_window == "moving"
        self.max_step = float(params.max_step)
        self.max_mean_steps = int(params.max_steps)
        self.nodes, self.weights = np.polynomial.legendre.leggauss(self.points)
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None  # (t1, x1, mean elements at t1)

    def is_mean(self, t: float, x: np.ndarray) -> bool:
        """Whether (t, x) is the final mean state of this propagator's last arc."""
        return self._last is not None and self._last[0] == t and np.array_equal(self._last[1], x)

    def rates(self, t: float, el: np.ndarray, m: Any) -> np.ndarray:
        work = np.empty(work_size(m.data, 0))
        return mean_rates(m.coef, m.data, m.pole, m.par, float(t), np.asarray(el, dtype=float), self.mu,
                          self.intervals, self.nodes, self.weights, self.moving, work)

    def start_up(self, t0: float, x0: np.ndarray) -> tuple[float, np.ndarray, dict]:
        """(epoch, mean elements there) from the osculating state x0 at t0 (§2.6.2, module doc)."""
        el = elements(x0, self.mu)
        e = math.hypot(el[1], el[2])
        if not (el[0] > 0.0 and e < 1.0):
            raise PropagationError(f"averaged: the orbit about {self.center} is not elliptic (a = {el[0]:.1f} km, "
                                   f"e = {e:.4f}): there is no revolution to average over", t0)
        if not 1e-6 < el[3] < math.pi - 1e-6:
            raise PropagationError(f"averaged: an equatorial orbit (i = {math.degrees(el[3]):.6f} deg) has no "
                                   "node; the elements used here are singular there", t0)
        tau = 2.0 * math.pi * math.sqrt(el[0] ** 3 / self.mu)
        arc = self.full.propagate(t0, x0, t0 + 1.3 * tau)
        if arc.stopped_by is not None:
            raise PropagationError(f"averaged start-up: the osculating orbit {arc.stopped_by.spec.kind}s "
                                   f"{arc.stopped_by.spec.body} within its first revolution", arc.stopped_by.et)
        n = int(1.3 * STARTUP_SAMPLES)
        ts = t0 + (arc.t1 - t0) * np.arange(n + 1) / n
        els = np.array([elements(arc.state(t), self.mu) for t in ts])
        els[:, 5] = np.unwrap(els[:, 5])
        els[:, 4] = np.unwrap(els[:, 4])
        dt = np.diff(ts)
        integral = np.vstack([np.zeros(6), np.cumsum(0.5 * (els[1:] + els[:-1]) * dt[:, None], axis=0)])
        elapsed = ts[1:] - t0
        means = integral[1:] / elapsed[:, None]
        gap = 2.0 * np.pi * np.sqrt(means[:, 0] ** 3 / self.mu) - elapsed  # period of the mean a - t
        cross = np.flatnonzero((gap[:-1] > 0) & (gap[1:] <= 0))
        if not cross.size:
            raise PropagationError("averaged start-up: the running mean period never equals the elapsed time",
                                   t0)
        j = int(cross[0])
        w = gap[j] / (gap[j] - gap[j + 1])
        t_star = elapsed[j] + w * (elapsed[j + 1] - elapsed[j])
        mean = means[j] + w * (means[j + 1] - means[j])
        mean[4] %= 2.0 * np.pi
        mean[5] %= 2.0 * np.pi
        return t0 + 0.5 * t_star, mean, {"et": t0 + 0.5 * t_star, "window_s": float(t_star)}

    def _integrate(self, m: Any, ta: float, el: np.ndarray, tb: float) -> _Hermite:
        work = np.empty(work_size(m.data, 0))
        scale = np.array([0.0, 1e-3, 1e-3, 1.0, 1.0, 1.0])  # a relative; k, h to 1e-3 e; angles in rad
        ts, ys, fs, status = integrate_mean(m.coef, m.data, m.pole, m.par, float(ta), np.asarray(el, dtype=float),
                                            float(tb), self.mu, self.intervals, self.nodes, self.weights,
                                            self.moving, self.mean_rtol, scale, self.max_step,
                                            self.max_mean_steps, work)
        if status:
            raise PropagationError(f"averaged: more than {self.max_mean_steps} mean-element steps", float(ts[-1]))
        return _Hermite(ts, ys, fs)

    def propagate(self, t0: float, x0: np.ndarray, t1: float, *, stm: bool = False,
                  events: Sequence[EventSpec] = ()) -> AveragedArc:
        t0, t1 = float(t0), float(t1)
        x0 = np.array(x0, dtype=float).reshape(6)
        if self.full.invalid:
            raise PropagationError(self.full.invalid.replace("nbody:", "averaged:"), t0)
        if stm:
            raise PropagationError("averaged: the averaging propagator gives no state transition matrix "
                                   "(use nbody for covariance analysis and targeting)", t0)
        wanted = [e for e in events if e.kind != "impact"]
        if wanted:
            raise PropagationError(f"averaged: a mean orbit has no {wanted[0].kind} to locate (geometric "
                                   "events need the nbody propagator)", t0)
        self.env.ephemeris.check(t0)
        self.env.ephemeris.check(t1)
        if t1 == t0:  # no motion: the state stays what it is (osculating or mean)
            return AveragedArc(t0, t1, x0, x0.copy(), self.center, lambda t: x0.copy(), None, [], None, 0,
                               mean=lambda t: elements(x0, self.mu))
        last, startup = self._last, None
        if last is not None and self.is_mean(t0, x0):
            tm, em = t0, last[2]
        else:
            tm, em, startup = self.start_up(t0, x0)
        m = self.full.force_model(min(t0, t1, tm), max(t0, t1, tm))
        if t1 >= t0:  # tm >= t0: forward from tm, and back to t0
            forward = self._integrate(m, tm, em, max(t1, tm))
            back = self._integrate(m, tm, em, t0) if tm != t0 else None
        else:  # a backward arc: tm >= t0 > t1, one integration covers it
            forward, back = self._integrate(m, tm, em, t1), None

        def mean(t: float) -> np.ndarray:
            f = back if back is not None and (t - tm) * (t0 - tm) > 0 else forward
            return np.asarray(f(t), dtype=float)

        e1 = mean(t1)
        if not np.all(np.isfinite(e1)):
            raise PropagationError("averaged: the mean elements became non-finite (an orbit through e = 1 or "
                                   "an equatorial one)", t1)
        rp = e1[0] * (1.0 - math.hypot(e1[1], e1[2]))
        if rp < self.env.radius(self.center):
            raise PropagationError(f"averaged: the mean periapsis ({rp:.1f} km) is inside {self.center}", t1)
        x1 = cartesian(e1, self.mu, 0.0)
        self._last = (t1, x1.copy(), e1.copy())
        return AveragedArc(t0, t1, cartesian(mean(t0), self.mu, 0.0), x1, self.center, lambda t: cartesian(mean(t), self.mu, 0.0),
                           None, [], None, 0, mean=mean, startup=startup)
