"""Target-body ephemeris elements as parameters (STEAP PLND/MUND, §5.2 (5.34), TARPRL).

A body's ephemeris elements are its osculating Keplerian elements (a, e, i, raan, argp,
mean_anomaly) about its primary (the Moon about the Earth, a planet about the Sun), referred to
the mean ecliptic and equinox of J2000 as STEAP's are, with mu = GM_primary + GM_body (DE421
constants). An offset δ of them moves the body at every time t to r'(t) = r(elements(t) + δ).

- `offset_ephemeris`: an Ephemeris with the offsets applied. The displacement r(el + δ) − r(el)
  is evaluated at the Chebyshev nodes of every record of the segments that carry the body and
  fitted at the segments' degree, and added to their coefficients; every propagator (they read
  packed segments) and every model then sees the moved body, and nothing else changes. With a
  `window` (t0, t1), only the records that overlap it are refit (each record's fit depends on
  its own nodes alone, so inside the window the result is the full refit's); outside it the
  body is where `eph` has it, so a run must stay inside its window (interpreter/run/execute.py).
- The Earth–Moon pair moves about its barycentre: the Earth–Moon vector takes the displacement,
  split between the segments (3, 301) and (3, 399) in the mass ratio, so the barycentre (0, 3)
  stays. A body about the Sun moves with its system barycentre (its first segment from the
  solar-system barycentre); the Sun stays.
- `state_partials`: d(state of one body relative to another)/d(elements of a body), 6x6, the
  position columns by TARPRL (STEAP; measurements.element_position_jacobian), the velocity
  columns their time derivative. Measurement partials and the target-relative B-plane use it.

Pure numpy; positions km, ICRF unless said; time ET s.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from mis.stdlib.bodies import BODIES
from mis.stdlib.conics import Elements, mean_to_true
from mis.stdlib.ephemeris import Ephemeris, Segment
from mis.stdlib.frames import ecliptic_j2000
from mis.stdlib.measurements import element_position_jacobian

ELEMENTS = ("a", "e", "i", "raan", "argp", "mean_anomaly")
RATE_STEP = 60.0  # s, central difference in time of the position partials (velocity columns)


def primary(body: str) -> str:
    """The body `body` orbits (its elements' centre); a ValueError for one that orbits nothing."""
    parent = BODIES[body].parent
    if parent is None:
        raise ValueError(f"{body} has no primary: its ephemeris has no orbital elements")
    return parent


def _mu(body: str) -> float:
    return BODIES[primary(body)].gm + BODIES[body].gm


def _split(eph: Ephemeris, body: str) -> tuple[list, list]:
    up, down = eph.chain(body), eph.chain(primary(body))
    common = 0
    while common < min(len(up), len(down)) and up[common] == down[common]:
        common += 1
    return list(up[common:]), list(down[common:])


def shift_weights(eph: Ephemeris, body: str) -> dict[tuple[int, int], float]:
    """The segments a displacement Δ of `body` relative to its primary is added to, with weights:
    a pair about a common barycentre other than the solar system's (Earth–Moon) shares it in the
    mass ratio (the barycentre stays); otherwise the body's first own segment takes all of Δ."""
    up, down = _split(eph, body)
    if len(up) == 1 and len(down) == 1 and up[0][0] == down[0][0] != 0:
        mb, mp = BODIES[body].gm, BODIES[primary(body)].gm
        return {up[0]: mp / (mb + mp), down[0]: -mb / (mb + mp)}
    return {up[0]: 1.0}


def relative_weight(eph: Ephemeris, moved: str, target: str, center: str) -> float:
    """How much of a displacement of `moved` (about its primary) the state of `target` relative to
    `center` takes (1 for the Moon relative to the Earth when the Moon moves; 0 when both move)."""
    w = shift_weights(eph, moved)

    def total(b: str) -> float:
        return sum(w.get(k, 0.0) for k in eph.chain(b))

    return total(target) - total(center)


# ---- osculating elements, vectorised ---------------------------------------------------------------


def _segment_states(seg: Segment, ets: np.ndarray) -> np.ndarray:
    """(n, 6) states of a segment at the times `ets` (as Segment.state, vectorised)."""
    n_rec, _, k = seg.coefficients.shape
    index = np.clip(np.floor((ets - seg.init) / seg.intlen).astype(np.int64), 0, n_rec - 1)
    s = 2.0 * (ets - seg.init - index * seg.intlen) / seg.intlen - 1.0
    t, dt = np.empty((ets.size, k)), np.empty((ets.size, k))
    t[:, 0], dt[:, 0] = 1.0, 0.0
    if k > 1:
        t[:, 1], dt[:, 1] = s, 1.0
    for j in range(2, k):
        t[:, j] = 2.0 * s * t[:, j - 1] - t[:, j - 2]
        dt[:, j] = 2.0 * t[:, j - 1] + 2.0 * s * dt[:, j - 1] - dt[:, j - 2]
    c = seg.coefficients[index]
    return np.concatenate((np.einsum("nak,nk->na", c, t),
                           np.einsum("nak,nk->na", c, dt) * (2.0 / seg.intlen)), axis=1)


def relative_states(eph: Ephemeris, body: str, center: str, ets: np.ndarray) -> np.ndarray:
    """(n, 6) states of `body` relative to `center` at `ets` (ICRF)."""
    out = np.zeros((ets.size, 6))
    for key, sign in eph.relative_chain(body, center):
        out += sign * _segment_states(eph.segments[key], ets)
    return out


def osculating(x_ecl: np.ndarray, mu: float) -> np.ndarray:
    """(n, 6) elliptic elements (a, e, i, raan, argp, M) of (n, 6) states in ecliptic axes."""
    r, v = x_ecl[:, :3], x_ecl[:, 3:]
    rn = np.linalg.norm(r, axis=1)
    h = np.cross(r, v)
    w = h / np.linalg.norm(h, axis=1)[:, None]
    ev = np.cross(v, h) / mu - r / rn[:, None]
    e = np.linalg.norm(ev, axis=1)
    a = 1.0 / (2.0 / rn - np.sum(v * v, axis=1) / mu)
    i = np.arctan2(np.hypot(h[:, 0], h[:, 1]), h[:, 2])
    raan = np.arctan2(h[:, 0], -h[:, 1])
    node = np.stack((np.cos(raan), np.sin(raan), np.zeros_like(raan)), axis=1)
    argp = np.arctan2(np.sum(ev * np.cross(w, node), axis=1), np.sum(ev * node, axis=1))
    p_hat = ev / e[:, None]
    nu = np.arctan2(np.sum(r * np.cross(w, p_hat), axis=1), np.sum(r * p_hat, axis=1))
    big_e = np.arctan2(np.sqrt(1.0 - e * e) * np.sin(nu), e + np.cos(nu))
    return np.stack((a, e, i, raan, argp, big_e - e * np.sin(big_e)), axis=1)


def positions(el: np.ndarray) -> np.ndarray:
    """(n, 3) positions (ecliptic axes) of (n, 6) elliptic elements (a, e, i, raan, argp, M)."""
    a, e, i, raan, argp, m = el.T
    big_e = m + e * np.sin(m)
    for _ in range(50):  # Newton on Kepler's equation, e < 1
        step = (big_e - e * np.sin(big_e) - m) / (1.0 - e * np.cos(big_e))
        big_e = big_e - step
        if np.max(np.abs(step)) < 1e-15:
            break
    xp, yp = a * (np.cos(big_e) - e), a * np.sqrt(1.0 - e * e) * np.sin(big_e)
    co, so, ci, si = np.cos(raan), np.sin(raan), np.cos(i), np.sin(i)
    cw, sw = np.cos(argp), np.sin(argp)
    p = np.stack((co * cw - so * sw * ci, so * cw + co * sw * ci, sw * si), axis=1)
    q = np.stack((-co * sw - so * cw * ci, -so * sw + co * cw * ci, cw * si), axis=1)
    return xp[:, None] * p + yp[:, None] * q


def elements(eph: Ephemeris, body: str, ets: np.ndarray) -> np.ndarray:
    """(n, 6) osculating ecliptic elements of `body` about its primary at `ets`."""
    x = relative_states(eph, body, primary(body), np.asarray(ets, dtype=float).ravel())
    rot = ecliptic_j2000()
    return osculating(np.concatenate((x[:, :3] @ rot.T, x[:, 3:] @ rot.T), axis=1), _mu(body))


# ---- the offset ephemeris --------------------------------------------------------------------------


def _fit_matrix(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev nodes u_q (k,) and the matrix (k, k) of the coefficients from values there."""
    q = np.arange(k)
    u = np.cos(np.pi * (q + 0.5) / k)
    fit = (2.0 / k) * np.cos(np.pi * np.outer(q, q + 0.5) / k)
    fit[0] *= 0.5
    return u, fit


def records_in(seg: Segment, window: tuple[float, float] | None) -> slice:
    """The records of `seg` that overlap `window` (t0, t1) (ET s; all of them without one)."""
    n_rec = seg.coefficients.shape[0]
    if window is None:
        return slice(0, n_rec)
    lo = int(np.clip(np.floor((window[0] - seg.init) / seg.intlen), 0, n_rec - 1))
    hi = int(np.clip(np.floor((window[1] - seg.init) / seg.intlen) + 1, lo + 1, n_rec))
    return slice(lo, hi)


def _nodes(eph: Ephemeris, body: str, seg: Segment, records: slice) -> tuple[np.ndarray, np.ndarray]:
    """The osculating elements of `body` at the Chebyshev nodes of the `records` of `seg`, and the
    positions (ecliptic) they give: cached on `eph`, since every offset of it starts from them."""
    n_rec, _, k = seg.coefficients.shape
    key = (body, seg.init, seg.intlen, n_rec, k, records.start, records.stop)
    store = eph.__dict__.setdefault("_element_nodes", {})
    if key not in store:
        u, _ = _fit_matrix(k)
        index = np.arange(records.start, records.stop)
        ets = seg.init + (index[:, None] + 0.5 * (u[None, :] + 1.0)) * seg.intlen
        el = elements(eph, body, np.clip(ets, eph.et_min, eph.et_max).ravel())
        store[key] = (el, positions(el))
    return store[key]


def _refit(eph: Ephemeris, seg: Segment, body: str, delta: np.ndarray, records: slice) -> np.ndarray:
    """The coefficients (len(records), 3, k) of the displacement on the `records` of `seg`."""
    k = seg.coefficients.shape[2]
    el, r0 = _nodes(eph, body, seg, records)
    d = ((positions(el + delta) - r0) @ ecliptic_j2000()).reshape(records.stop - records.start, k, 3)
    return np.einsum("jq,rqa->raj", _fit_matrix(k)[1], d)


def offset_ephemeris(eph: Ephemeris, offsets: Mapping[str, np.ndarray],
                     window: tuple[float, float] | None = None) -> Ephemeris:
    """`eph` with the elements of each body moved by its δ (6,), in ELEMENTS order: every offset
    is evaluated on `eph` (so they add), on the records that overlap `window` (t0, t1) (ET s),
    else over the whole span of the ephemeris; every other record is left as it is."""
    extra: dict[tuple[int, int], tuple[slice, np.ndarray]] = {}
    for body, delta in offsets.items():
        delta = np.asarray(delta, dtype=float)
        if delta.shape != (6,):
            raise ValueError(f"the element offset of {body} needs 6 components, got {delta.shape}")
        if not np.any(delta):
            continue
        fitted: dict[tuple, np.ndarray] = {}  # by record grid: the Earth-Moon pair shares one
        for key, weight in shift_weights(eph, body).items():
            seg = eph.segments[key]
            records = records_in(seg, window)
            grid = (seg.init, seg.intlen, seg.coefficients.shape)
            if grid not in fitted:
                fitted[grid] = _refit(eph, seg, body, delta, records)
            add = weight * fitted[grid]
            extra[key] = (records, extra[key][1] + add if key in extra else add)  # one window: one slice
    if not extra:
        return eph
    segments = dict(eph.segments)
    for key, (records, add) in extra.items():
        seg = segments[key]
        coefficients = seg.coefficients.copy()
        coefficients[records] += add
        segments[key] = Segment(seg.init, seg.intlen, coefficients)
    return Ephemeris.from_segments(segments, eph.et_min, eph.et_max, eph.name)


# ---- partials --------------------------------------------------------------------------------------


def position_partials(eph: Ephemeris, body: str, et: float) -> np.ndarray:
    """d r / d(a, e, i, raan, argp, mean_anomaly) (3x6, ICRF) of `body` about its primary at `et`:
    STEAP TARPRL (measurements.element_position_jacobian) at the osculating ecliptic elements."""
    a, e, i, raan, argp, m = elements(eph, body, np.array([et]))[0]
    jac = element_position_jacobian(Elements(a, e, i, raan, argp, mean_to_true(m, e)))[1]
    return ecliptic_j2000().T @ jac


def state_partials(eph: Ephemeris, moved: str, target: str, center: str, et: float) -> np.ndarray:
    """d(state of `target` relative to `center`)/d(elements of `moved`) (6x6): the position rows by
    TARPRL, times the share of the displacement that relative state takes (relative_weight); the
    velocity rows their time derivative (the offset ephemeris moves the body by J(t) δ at each t)."""
    w = relative_weight(eph, moved, target, center)
    out = np.zeros((6, 6))
    if w == 0.0:
        return out
    out[:3] = w * position_partials(eph, moved, et)
    h = RATE_STEP
    lo, hi = max(et - h, eph.et_min), min(et + h, eph.et_max)
    out[3:] = w * (position_partials(eph, moved, hi) - position_partials(eph, moved, lo)) / (hi - lo)
    return out


def element_index(name: str) -> int:
    if name not in ELEMENTS:
        raise ValueError(f"unknown ephemeris element '{name}' (one of {', '.join(ELEMENTS)})")
    return ELEMENTS.index(name)

