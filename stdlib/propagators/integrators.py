"""Compiled Dormand-Prince 8(5,3) integration of the n-body force model, with dense output,
event location, and an ensemble driver.

The method is DOP853 (Hairer, Norsett & Wanner, "Solving ODEs I", 2nd ed., §II.5 and II.10):
12 stages per step (the 13th, f at the new state, is the next step's first), an error
estimate combining the 5th- and 3rd-order embedded solutions,

    err = |h| E5^2 / sqrt(n (E5^2 + 0.01 E3^2)),  E_q^2 = sum_i ((sum_j e_qj k_ji) / sc_i)^2,
    sc_i = atol + rtol max(|y_i|, |y_new,i|),

the step controller h <- h min(10, max(0.2, 0.9 err^(-1/8))) (no growth right after a
rejection), Hairer's starting-step estimate, and the 7th-order continuous extension (3 more
stages) for dense output:

    y(t_old + x h) = y_old + x (F0 + (1-x) (F1 + x (F2 + (1-x) (F3 + x (F4 + (1-x) (F5 + x F6)))))).

The tableau is read from scipy's DOP853 coefficients (its published coefficients), so this
integrator and scipy's take the same steps for the same problem up to rounding.

Dense output is kept for the 6 state components: each step stores what its continuous
extension needs (y_old, y_new and the 13 stages), and the 3 extra stages are evaluated, on
the state only, for a step in which an event is refined, and for all steps when the arc is
first sampled (`dense_all`). The full vector (STM, GM partials) is interpolated only at a
terminal event.

The ensemble driver `integrate_many` runs `integrate_state` (the same steps without dense
output or events) for each member in numba's parallel threads (prange); a member is a pure
function of its initial state, so the results do not depend on the thread count.

Events are the kinds of `base.EventSpec`, with the same semantics as `base.locate_events`
(a sign change of g between step ends, filtered by direction in forward time, refined by
Brent's method on the dense output to EVENT_TIME_TOL), with two additions for 'impact':
its direction is that of travel (so a backward arc stops on entering a body too), and a
graze inside one step is caught: when r.v about the body changes sign inside a step with
both ends outside, the closest approach is located and, if it is inside, the crossing before it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
from pathlib import Path
from types import ModuleType

import numpy as np
from numba import njit, prange

from mis.stdlib import forces
from mis.stdlib.forces import (
    ATTRACT_ROW,
    CENTER,
    H_ATTRACT_AT,
    H_NATTRACT,
    H_RADIUS_C,
    NONE,
    W_TIME,
    ForceModel,
    bodies_at,
    body_state,
    rhs,
    work_size,
)


def _dop853_tableau() -> ModuleType:
    """scipy's DOP853 coefficient module, loaded from its file on its own: importing it as
    `scipy.integrate...` would first run scipy.integrate's __init__, which imports scipy.optimize,
    scipy.sparse and more (about 0.5 s of `mis run`'s start-up) for a few constant arrays."""
    scipy_dir = Path(importlib.util.find_spec("scipy").origin).parent
    path = scipy_dir / "integrate" / "_ivp" / "dop853_coefficients.py"
    spec = importlib.util.spec_from_file_location("_mis_dop853_coefficients", path)
    if spec is None or spec.loader is None or not path.is_file():  # another layout: the public class
        from scipy.integrate._ivp import dop853_coefficients
        return dop853_coefficients
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_T = _dop853_tableau()
_N = _T.N_STAGES  # 12; as scipy's DOP853 class slices them
_A = np.ascontiguousarray(_T.A[:_N, :_N], dtype=np.float64)  # (12, 12)
_B = np.ascontiguousarray(_T.B, dtype=np.float64)  # (12,)
_C = np.ascontiguousarray(_T.C[:_N], dtype=np.float64)  # (12,)
_E3 = np.ascontiguousarray(_T.E3, dtype=np.float64)  # (13,)
_E5 = np.ascontiguousarray(_T.E5, dtype=np.float64)  # (13,)
_D = np.ascontiguousarray(_T.D, dtype=np.float64)  # (4, 16)
_A_EXTRA = np.ascontiguousarray(_T.A[_N + 1:], dtype=np.float64)  # (3, 16)
_C_EXTRA = np.ascontiguousarray(_T.C[_N + 1:], dtype=np.float64)  # (3,)

SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1.0 / 8.0
EVENT_TIME_TOL = 1e-6  # s, as base.EVENT_TIME_TOL

# event kinds (codes) and their crossing direction in forward time (+1 rising, -1 falling, 0 any)
KINDS = ("periapsis", "apoapsis", "closest_approach", "soi_entry", "soi_exit", "impact", "node")
_DIRECTION = np.array([1, -1, 1, -1, 1, -1, 0], dtype=np.int64)
IMPACT = 5

# status codes returned by the drivers
DONE, CONTINUE, TERMINAL, STEP_TOO_SMALL, NOT_FINITE, IMPACTED, STEP_LIMIT, HITS_FULL = 0, 1, 2, 3, 4, 5, 6, 7

# state of an arc integration between chunks: [t, |h| of the next step]
ST_T, ST_H = 0, 1


class Scratch:
    """Work arrays of one integration (allocated once per arc)."""

    def __init__(self, m: ForceModel, n: int):
        self.k = np.empty((16, n))
        self.ytmp = np.empty(n)
        self.ynew = np.empty(n)
        self.work = np.empty(work_size(m.data, m.par.shape[0]))
        self.work[W_TIME] = np.nan
        self.dense = np.empty((7, n))
        self.bstate = np.empty(6)


# ---- one step -------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def trial_step(m, t, y, h, n, k, ynew, ytmp, work, rtol, atol) -> float:
    """One DOP853 step from (t, y) with k[0] = f(t, y): fills k[1..12] and ynew; returns the
    scaled error norm (accept if < 1)."""
    for s in range(1, 12):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += _A[s, j] * k[j, i]
            ytmp[i] = y[i] + h * acc
        rhs(m.coef, m.data, m.pole, m.par, t + _C[s] * h, ytmp, n, k[s], work)
    for i in range(n):
        acc = 0.0
        for j in range(12):
            acc += _B[j] * k[j, i]
        ynew[i] = y[i] + h * acc
    rhs(m.coef, m.data, m.pole, m.par, t + h, ynew, n, k[12], work)
    err5 = 0.0
    err3 = 0.0
    for i in range(n):
        sc = atol + rtol * max(abs(y[i]), abs(ynew[i]))
        e5 = 0.0
        e3 = 0.0
        for j in range(13):
            e5 += _E5[j] * k[j, i]
            e3 += _E3[j] * k[j, i]
        err5 += (e5 / sc) ** 2
        err3 += (e3 / sc) ** 2
    if err5 == 0.0:
        return 0.0
    return abs(h) * err5 / math.sqrt(n * (err5 + 0.01 * err3))


@njit(cache=True, error_model="numpy")
def dense_coefficients(m, t, h, y, ynew, k, ncomp, out, ytmp, work) -> None:
    """The continuous extension F0..F6 (out, (7, >= ncomp)) of the step just taken (k[0..12]),
    for the first ncomp components: 3 more stages (k[13..15])."""
    for s in range(3):
        for i in range(ncomp):
            acc = 0.0
            for j in range(13 + s):
                acc += _A_EXTRA[s, j] * k[j, i]
            ytmp[i] = y[i] + h * acc
        rhs(m.coef, m.data, m.pole, m.par, t + _C_EXTRA[s] * h, ytmp, ncomp, k[13 + s], work)
    for i in range(ncomp):
        delta = ynew[i] - y[i]
        out[0, i] = delta
        out[1, i] = h * k[0, i] - delta
        out[2, i] = 2.0 * delta - h * (k[12, i] + k[0, i])
        for r in range(4):
            acc = 0.0
            for j in range(16):
                acc += _D[r, j] * k[j, i]
            out[3 + r, i] = h * acc


@njit(cache=True, error_model="numpy")
def interpolate(y0, f, x, ncomp, out) -> None:
    """The continuous extension at fraction x of the step (module doc), first ncomp components."""
    for i in range(ncomp):
        v = f[6, i]
        v = f[5, i] + x * v
        v = f[4, i] + (1.0 - x) * v
        v = f[3, i] + x * v
        v = f[2, i] + (1.0 - x) * v
        v = f[1, i] + x * v
        v = f[0, i] + (1.0 - x) * v
        out[i] = y0[i] + x * v


@njit(cache=True, error_model="numpy")
def _rms(v, sc, n) -> float:
    acc = 0.0
    for i in range(n):
        acc += (v[i] / sc[i]) ** 2
    return math.sqrt(acc / n)


@njit(cache=True, error_model="numpy")
def initial_step(m, t0, y0, f0, direction, n, rtol, atol, max_step, span, ytmp, k1, work) -> float:
    """Hairer's starting step (HNW I §II.4): h0 from |y0|/|f0|, then an explicit Euler probe."""
    sc = np.empty(n)
    for i in range(n):
        sc[i] = atol + abs(y0[i]) * rtol
    d0 = _rms(y0, sc, n)
    d1 = _rms(f0, sc, n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, span)
    for i in range(n):
        ytmp[i] = y0[i] + direction * h0 * f0[i]
    rhs(m.coef, m.data, m.pole, m.par, t0 + direction * h0, ytmp, n, k1, work)
    diff = np.empty(n)
    for i in range(n):
        diff[i] = k1[i] - f0[i]
    d2 = _rms(diff, sc, n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, max_step, span)


@njit(cache=True, error_model="numpy")
def _advance(m, t, y, h_abs, direction, t_end, n, k, ynew, ytmp, work, rtol, atol, max_step):
    """Take one accepted step (rejecting and shrinking as needed). k[0] = f(t, y) on entry.
    Returns (status, h taken, next |h|): DONE means a step was taken (ynew, k[12] = f(ynew))."""
    rejected = False
    min_step = 10.0 * abs(np.nextafter(t, direction * np.inf) - t)  # the time resolution at t
    h_abs = min(max(h_abs, min_step), max_step)
    while True:
        h = direction * h_abs
        t_new = t + h
        if direction * (t_new - t_end) > 0.0:
            t_new = t_end
        h = t_new - t
        h_abs = abs(h)
        err = trial_step(m, t, y, h, n, k, ynew, ytmp, work, rtol, atol)
        if not math.isfinite(err):
            err = 1e10  # a stage went non-finite (near a singularity): shrink
        if err < 1.0:
            factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err**ERROR_EXPONENT)
            if rejected:
                factor = min(1.0, factor)
            return DONE, h, h_abs * factor
        h_abs *= max(MIN_FACTOR, SAFETY * err**ERROR_EXPONENT)
        rejected = True
        if h_abs < min_step:
            return STEP_TOO_SMALL, 0.0, h_abs


# ---- events ---------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def event_value(m, kind, body, value, t, x, bstate) -> float:
    """g(t, x) of an event (base.event_function), x the state (6,) relative to the centre."""
    body_state(m.coef, m.coef_all, m.data, body, t, bstate)
    if kind <= 2:  # apsides: r.v about the body
        acc = 0.0
        for a in range(3):
            acc += (x[a] - bstate[a]) * (x[3 + a] - bstate[3 + a])
        return acc
    if kind <= 5:  # spheres
        acc = 0.0
        for a in range(3):
            acc += (x[a] - bstate[a]) ** 2
        return math.sqrt(acc) - value
    return x[2] - bstate[2]  # node: the ICRF equatorial plane through the body


@njit(cache=True, error_model="numpy")
def _g_at(m, kind, body, value, t_old, h, y0, f, tau, xbuf, bstate) -> float:
    x = tau / h if h != 0.0 else 0.0
    interpolate(y0, f, x, 6, xbuf)
    return event_value(m, kind, body, value, t_old + tau, xbuf, bstate)


@njit(cache=True, error_model="numpy")
def _brent(m, kind, body, value, t_old, h, y0, f, a, b, fa, fb, xbuf, bstate) -> float:
    """A zero of g(t_old + tau) for tau between a and b (fa fb < 0), to EVENT_TIME_TOL (Brent 1973):
    of the final bracket, the end on b's side of the crossing (the state there has crossed)."""
    after = fb > 0.0
    c, fc = a, fa
    d = b - a
    e = d
    for _ in range(200):
        if fb * fc > 0.0:
            c, fc = a, fa
            d = b - a
            e = d
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 2.0 * 2.220446049250313e-16 * abs(b) + 0.5 * EVENT_TIME_TOL
        mid = 0.5 * (c - b)
        if abs(mid) <= tol or fb == 0.0:
            return b if (fb > 0.0) == after or fb == 0.0 else c
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:  # secant
                p = 2.0 * mid * s
                q = 1.0 - s
            else:  # inverse quadratic interpolation
                q = fa / fc
                r = fb / fc
                p = s * (2.0 * mid * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0.0:
                q = -q
            else:
                p = -p
            if 2.0 * p < min(3.0 * mid * q - abs(tol * q), abs(e * q)):
                e = d
                d = p / q
            else:
                d = mid
                e = d
        else:
            d = mid
            e = d
        a, fa = b, fb
        if abs(d) > tol:
            b += d
        else:
            b += tol if mid > 0.0 else -tol
        fb = _g_at(m, kind, body, value, t_old, h, y0, f, b, xbuf, bstate)
    return b


@njit(cache=True, error_model="numpy")
def _step_events(m, t_old, h, y0, f, ynew, direction, ev_kind, ev_body, ev_value, ev_g, ev_p,
                 hit_spec, hit_t, hit_x, n_hits, xbuf, bstate, k, ytmp, work) -> int:
    """Locate the events of the step [t_old, t_old + h] (stages k); updates ev_g, ev_p to the
    step end and appends hits (at most one per event; the caller leaves room). The continuous
    extension (f) is computed only if a crossing needs it. Returns the new hit count."""
    t_new = t_old + h
    have_dense = False
    for e in range(ev_kind.shape[0]):
        kind, body, value = ev_kind[e], ev_body[e], ev_value[e]
        ga = ev_g[e]
        gb = event_value(m, kind, body, value, t_new, ynew, bstate)
        ev_g[e] = gb
        found = False
        tau_hit = 0.0
        if kind == IMPACT:
            pa = ev_p[e]
            pb = 0.0
            for a in range(3):
                pb += (ynew[a] - bstate[a]) * (ynew[3 + a] - bstate[3 + a])
            ev_p[e] = pb
            if not have_dense and ga > 0.0 and (gb < 0.0 or direction * pa < 0.0 < direction * pb):
                dense_coefficients(m, t_old, h, y0, ynew, k, 6, f, ytmp, work)
                have_dense = True
            if ga > 0.0 and gb < 0.0:  # entering, in the direction of travel
                tau_hit = _brent(m, kind, body, value, t_old, h, y0, f, 0.0, h, ga, gb, xbuf, bstate)
                found = True
            elif ga > 0.0 and gb > 0.0 and direction * pa < 0.0 < direction * pb:
                # closest approach inside the step (r.v rising in forward time): inside the body?
                tau_m = _brent(m, 0, body, 0.0, t_old, h, y0, f, 0.0, h, pa, pb, xbuf, bstate)
                gm = _g_at(m, kind, body, value, t_old, h, y0, f, tau_m, xbuf, bstate)
                if gm < 0.0:
                    tau_hit = _brent(m, kind, body, value, t_old, h, y0, f, 0.0, tau_m, ga, gm, xbuf, bstate)
                    found = True
        elif not (ga == 0.0 or ga * gb >= 0.0):
            want = _DIRECTION[kind]
            rising = (gb > ga) if direction > 0 else (ga > gb)
            if want == 0 or rising == (want > 0):
                if not have_dense:
                    dense_coefficients(m, t_old, h, y0, ynew, k, 6, f, ytmp, work)
                    have_dense = True
                tau_hit = _brent(m, kind, body, value, t_old, h, y0, f, 0.0, h, ga, gb, xbuf, bstate)
                found = True
        if found:
            hit_spec[n_hits] = e
            hit_t[n_hits] = t_old + tau_hit
            interpolate(y0, f, tau_hit / h, 6, xbuf)
            for a in range(6):
                hit_x[n_hits, a] = xbuf[a]
            n_hits += 1
    return n_hits


@njit(cache=True, error_model="numpy")
def start_arc(m, t0, y, f, t_end, n, rtol, atol, max_step, ev_kind, ev_body, ev_value, ev_g, ev_p,
              k, ytmp, work, bstate):
    """f = f(t0, y), the event functions at t0; returns (the starting step, the body the state
    is inside: CENTER, an attracting body's index, or NONE)."""
    rhs(m.coef, m.data, m.pole, m.par, t0, y, n, f, work)
    body = inside(m, y, work)
    for e in range(ev_kind.shape[0]):
        ev_g[e] = event_value(m, ev_kind[e], ev_body[e], ev_value[e], t0, y, bstate)
        p = 0.0
        for a in range(3):
            p += (y[a] - bstate[a]) * (y[3 + a] - bstate[3 + a])
        ev_p[e] = p
    direction = 1.0 if t_end >= t0 else -1.0
    h0 = initial_step(m, t0, y, f, direction, n, rtol, atol, max_step, abs(t_end - t0), ytmp, k[1], work)
    return h0, body


@njit(cache=True, error_model="numpy")
def inside(m, x, work) -> int:
    """The body (CENTER or an attracting body's index) whose radius contains x, else NONE; the
    body positions are those of the last `rhs` call (work)."""
    if x[0] ** 2 + x[1] ** 2 + x[2] ** 2 < m.data[H_RADIUS_C] ** 2:
        return CENTER
    body_at = bodies_at(m.data, m.par.shape[0])
    attract_at = int(m.data[H_ATTRACT_AT])
    for b in range(int(m.data[H_NATTRACT])):
        at = body_at + 3 * b
        d2 = (x[0] - work[at]) ** 2 + (x[1] - work[at + 1]) ** 2 + (x[2] - work[at + 2]) ** 2
        if d2 < m.data[attract_at + ATTRACT_ROW * b + 1] ** 2:
            return b
    return NONE


@njit(cache=True, error_model="numpy")
def integrate_arc(m, n, t_end, rtol, atol, max_step, st, y, f, max_chunk,
                  ev_kind, ev_body, ev_value, ev_terminal, ev_g, ev_p,
                  out_th, out_yk, hit_spec, hit_t, hit_x,
                  k, ynew, ytmp, work, dense, bstate):
    """Integrate from st[ST_T] (state y, f = f(t, y)) toward t_end for at most max_chunk steps,
    storing each step's [t_old, h] and what its continuous extension needs (out_yk[i]: y_old,
    y_new, k_0..k_12; state components, see `dense_all`), and the events found. Returns (status,
    steps, hits); on TERMINAL, st[ST_T] and y are the terminal event's epoch and full state."""
    t = st[ST_T]
    h_abs = st[ST_H]
    direction = 1.0 if t_end >= t else -1.0
    steps = 0
    n_hits = 0
    xbuf = np.empty(6)
    while steps < max_chunk:
        if t == t_end:
            return DONE, steps, n_hits
        if n_hits + ev_kind.shape[0] > hit_t.shape[0]:  # no room for this step's hits
            return HITS_FULL, steps, n_hits
        for i in range(n):
            k[0, i] = f[i]
        status, h, h_next = _advance(m, t, y, h_abs, direction, t_end, n, k, ynew, ytmp, work,
                                     rtol, atol, max_step)
        if status != DONE:
            st[ST_T] = t
            return status, steps, n_hits
        for i in range(n):
            if not math.isfinite(ynew[i]):
                st[ST_T] = t
                return NOT_FINITE, steps, n_hits
        out_th[steps, 0] = t
        out_th[steps, 1] = h
        for i in range(6):
            out_yk[steps, 0, i] = y[i]
            out_yk[steps, 1, i] = ynew[i]
            for r in range(13):
                out_yk[steps, 2 + r, i] = k[r, i]
        steps += 1
        first = n_hits
        n_hits = _step_events(m, t, h, y, dense, ynew, direction, ev_kind, ev_body, ev_value, ev_g, ev_p,
                              hit_spec, hit_t, hit_x, n_hits, xbuf, bstate, k, ytmp, work)
        stop = -1
        for i in range(first, n_hits):
            if ev_terminal[hit_spec[i]] and (stop < 0 or direction * (hit_t[i] - hit_t[stop]) < 0.0):
                stop = i
        if stop >= 0:  # the full state (STM, partials) at the event, from the full continuous extension
            dense_coefficients(m, t, h, y, ynew, k, n, dense, ytmp, work)
            interpolate(y, dense, (hit_t[stop] - t) / h, n, ytmp)
            for i in range(n):
                y[i] = ytmp[i]
            st[ST_T] = hit_t[stop]
            return TERMINAL, steps, n_hits
        for i in range(n):
            y[i] = ynew[i]
            f[i] = k[12, i]
        t = t + h
        h_abs = h_next
        st[ST_T] = t
        st[ST_H] = h_abs
    return (DONE if t == t_end else CONTINUE), steps, n_hits


# ---- dense output evaluation ----------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def dense_all(m, th, yk) -> np.ndarray:
    """The continuous extensions of all stored steps (th: [t_old, h]; yk: y_old, y_new, k_0..k_12 of
    the state components), as (steps, 8, 6): y_old, then F0..F6 (computed once, on first use)."""
    steps = th.shape[0]
    out = np.empty((steps, 8, 6))
    k = np.empty((16, 6))
    ytmp = np.empty(6)
    work = np.empty(work_size(m.data, m.par.shape[0]))
    work[W_TIME] = np.nan
    dense = np.empty((7, 6))
    for s in range(steps):
        for r in range(13):
            for i in range(6):
                k[r, i] = yk[s, 2 + r, i]
        dense_coefficients(m, th[s, 0], th[s, 1], yk[s, 0], yk[s, 1], k, 6, dense, ytmp, work)
        for i in range(6):
            out[s, 0, i] = yk[s, 0, i]
            for r in range(7):
                out[s, 1 + r, i] = dense[r, i]
    return out


@njit(cache=True, error_model="numpy")
def dense_state(th, coef, t, direction) -> np.ndarray:
    """The state (6,) at t from the stored steps (th: [t_old, h] per step, coef: (steps, 8, 6))."""
    lo, hi = 0, th.shape[0] - 1
    while lo < hi:  # the last step whose start is at or before t (in the direction of travel)
        mid = (lo + hi + 1) // 2
        if direction * (t - th[mid, 0]) >= 0.0:
            lo = mid
        else:
            hi = mid - 1
    out = np.empty(6)
    interpolate(coef[lo, 0], coef[lo, 1:], (t - th[lo, 0]) / th[lo, 1], 6, out)
    return out


# ---- ensembles ------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def integrate_state(m, t0, x0, t_end, rtol, atol, max_step, max_steps, out) -> int:
    """States only (no dense output, no events): x0 -> out at t_end. Stops with IMPACTED if a step
    ends inside the centre or an attracting body, STEP_LIMIT beyond max_steps."""
    n = 6
    k = np.empty((16, n))
    y = x0.copy()
    ynew = np.empty(n)
    ytmp = np.empty(n)
    work = np.empty(work_size(m.data, m.par.shape[0]))
    work[W_TIME] = np.nan
    for i in range(6):
        out[i] = np.nan
    if t_end == t0:
        for i in range(6):
            out[i] = x0[i]
        return DONE
    rhs(m.coef, m.data, m.pole, m.par, t0, y, n, k[0], work)
    direction = 1.0 if t_end >= t0 else -1.0
    h_abs = initial_step(m, t0, y, k[0], direction, n, rtol, atol, max_step, abs(t_end - t0), ytmp, k[1],
                         work)
    t = t0
    steps = 0
    while t != t_end:
        if steps >= max_steps:
            return STEP_LIMIT
        status, h, h_abs = _advance(m, t, y, h_abs, direction, t_end, n, k, ynew, ytmp, work,
                                    rtol, atol, max_step)
        if status != DONE:
            return status
        if inside(m, ynew, work) != NONE:  # the bodies are at t + h: the last stages were there
            return IMPACTED
        for i in range(n):
            if not math.isfinite(ynew[i]):
                return NOT_FINITE
            y[i] = ynew[i]
            k[0, i] = k[12, i]
        t = t + h
        steps += 1
    for i in range(6):
        out[i] = y[i]
    return DONE


@njit(cache=True, parallel=True, error_model="numpy")
def integrate_many(m, t0, x0s, t_end, rtol, atol, max_step, max_steps, out, status) -> None:
    """integrate_state for every row of x0s, in parallel (each member has its own steps)."""
    for i in prange(x0s.shape[0]):
        status[i] = integrate_state(m, t0, x0s[i], t_end, rtol, atol, max_step, max_steps, out[i])


def drop_stale_cache(directory: Path, stem: str, embedded: Path) -> None:
    """numba keys a module's cache on the hash of that file alone, but this module's kernels embed
    mis.stdlib.forces: drop the cached kernels of `stem` unless they were compiled against this
    content of `embedded` (a marker file holds its hash). Content, not mtime: a reinstall of the
    same release (new mtimes, same files) keeps its compiled kernels."""
    digest = hashlib.sha256(embedded.read_bytes()).hexdigest()[:16]
    marker = directory / f"{stem}.{embedded.stem}-{digest}.stamp"
    if marker.exists():
        return
    for cached in [*directory.glob(f"{stem}.*.nb[ic]"), *directory.glob(f"{stem}.{embedded.stem}-*.stamp")]:
        cached.unlink(missing_ok=True)
    directory.mkdir(parents=True, exist_ok=True)
    marker.touch()


def _check_cache() -> None:
    try:
        drop_stale_cache(Path(trial_step._cache._cache_path), Path(__file__).stem, Path(forces.__file__))
    except (AttributeError, OSError):  # caching off, or a read-only cache
        pass


_check_cache()
