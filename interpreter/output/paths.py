"""Smooth paths between state records, for drawing: the records are up to `output.state_step`
apart (10 min by default, a tenth of a low orbit), so a polyline through them is jagged.

Between two records the position is the cubic Hermite interpolant of the two positions and
velocities (exact to O(dt^4) for smooth motion); a maneuver's two records at one epoch are a
break, not an interval. Each interval is cut so that the direction from the centre turns by at
most MAX_TURN_DEG per piece.
"""

from __future__ import annotations

import numpy as np

MAX_TURN_DEG = 2.0
MAX_PIECES = 64


def _hermite(r0: np.ndarray, v0: np.ndarray, r1: np.ndarray, v1: np.ndarray, dt: float | np.ndarray,
             s: np.ndarray) -> np.ndarray:
    s = s[:, None]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * r0 + h10 * dt * v0 + h01 * r1 + h11 * dt * v1


def _turn_deg(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return 0.0
    return float(np.degrees(np.arccos(np.clip(a @ b / (na * nb), -1.0, 1.0))))


def dense(et: np.ndarray, r: np.ndarray, v: np.ndarray, min_pieces: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Epochs and positions of a smooth path through the records (the records included), every
    interval at once: interval k is cut into p_k pieces at s = 1/p_k ... 1 of it, at least
    `min_pieces` (an orbit about a body other than the centre turns little as seen from the centre)."""
    et, r, v = np.asarray(et, dtype=float), np.asarray(r, dtype=float), np.asarray(v, dtype=float)
    if len(et) < 2:
        return et, r
    dt = np.diff(et)
    na, nb = np.linalg.norm(r[:-1], axis=1), np.linalg.norm(r[1:], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.clip(np.einsum("ij,ij->i", r[:-1], r[1:]) / (na * nb), -1.0, 1.0)
    turn = np.where((na == 0) | (nb == 0), 0.0, np.degrees(np.arccos(cos)))
    pieces = np.clip(np.ceil(turn / MAX_TURN_DEG), min_pieces, MAX_PIECES).astype(int)
    pieces[~(dt > 0)] = 0  # a maneuver's two records at one epoch: a break, not an interval
    k = np.repeat(np.arange(len(dt)), pieces)
    p = pieces[k]
    j = np.arange(len(k)) - np.repeat(np.cumsum(pieces) - pieces, pieces) + 1  # 1 ... p_k
    s = j / p
    seg = _hermite(r[k], v[k], r[k + 1], v[k + 1], dt[k][:, None], s)
    seg[j == p] = r[k + 1][j == p]  # each interval ends on its record
    return np.concatenate((et[:1], et[k] + s * dt[k])), np.concatenate((r[:1], seg))


def at(et: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Values (n, 3) given at epochs et, linearly interpolated to the epochs t."""
    return np.column_stack([np.interp(t, et, values[:, i]) for i in range(values.shape[1])])


def thin(et: np.ndarray, r: np.ndarray, max_turn_deg: float = 0.5, max_speed_change: float = 0.01,
         v: np.ndarray | None = None) -> np.ndarray:
    """Indices of the records a drawing needs: the first and last, both records of a maneuver, and
    a record wherever the position's direction from the centre (or the velocity's direction or
    speed, when given) has changed by more than the limits since the last record kept. A cruise
    sampled every 10 min needs a few records a day, not 144."""
    n = len(et)
    if n <= 2:
        return np.arange(n)
    breaks = np.zeros(n, dtype=bool)
    same = np.diff(et) <= 0
    breaks[1:] |= same
    breaks[:-1] |= same
    keep, last = [0], 0
    for k in range(1, n - 1):
        turned = _turn_deg(r[last], r[k]) > max_turn_deg
        if v is not None and not turned:
            s0, s1 = np.linalg.norm(v[last]), np.linalg.norm(v[k])
            turned = (_turn_deg(v[last], v[k]) > max_turn_deg
                      or abs(s1 - s0) > max_speed_change * max(s0, 1e-12))
        if breaks[k] or turned:
            if k - 1 > last and not breaks[k]:
                keep.append(k - 1)  # the record before the limit was passed, so no piece turns too far
            keep.append(k)
            last = k
    keep.append(n - 1)
    return np.array(sorted(set(keep)))
