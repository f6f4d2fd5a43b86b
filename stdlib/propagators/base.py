"""The propagator interface: from (epoch, state[, STM]) to an arc.

Every propagator (conic, nbody, ...) implements `Propagator.propagate`, returning an `Arc`
with dense output, the final state, the 6x6 STM on request and the geometric events it
located. States are 6-vectors [x, y, z, vx, vy, vz] in km and km/s, ICRF axes, relative to
the propagator's `center`; time is ET (TDB seconds past J2000).

Events are detected by `locate_events`, shared by all propagators: a sign change of the
event function between dense-output samples is bracketed and refined by Brent's method to
EVENT_TIME_TOL (1e-6 s) in time. A stopping condition (kind 'when': a quantity of
stdlib/quantities.py about a body crossing a value) is located the same way on the dense output;
an angle's difference is wrapped to (-pi, pi], and a bracket whose root is a jump of the
quantity (the wrap, an apoapsis going to infinity as the orbit opens) is no crossing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import math
from typing import Protocol

import numpy as np

from mis.stdlib import quantities
from mis.stdlib.bodies import BODIES, Body

# Events are located to this tolerance in time (s): the issue asks for < 1 ms.
EVENT_TIME_TOL = 1e-6


class PropagationError(RuntimeError):
    """A propagation that could not finish (step limit, wall-time guard, bad state)."""

    def __init__(self, message: str, et: float | None = None):
        super().__init__(message)
        self.et = et


@dataclass(frozen=True, slots=True)
class EventSpec:
    """A geometric event to locate during propagation.

    kind: 'periapsis' | 'apoapsis' | 'closest_approach' (= periapsis) | 'soi_entry' |
          'soi_exit' | 'impact' | 'node' (equatorial plane crossing, ascending or descending)
    body: the body the event refers to
    terminal: stop the arc at the first occurrence
    value: the radius for 'impact' (km; default the body radius) or of the sphere for
           'soi_entry'/'soi_exit' (km; default the body's SOI radius); for 'when', the value
           the quantity crosses (mis units)
    quantity: for 'when', the quantity's name in stdlib/quantities.py
    direction: for 'when', +1 a crossing upward, -1 downward, 0 either
    """

    kind: str
    body: str
    terminal: bool = False
    value: float | None = None
    quantity: str | None = None
    direction: int = 0


@dataclass(frozen=True, slots=True)
class EventHit:
    spec: EventSpec
    et: float
    state: np.ndarray  # (6,) relative to the propagator's center


@dataclass
class Arc:
    """The result of one propagation from t0 to t1 (t1 < t0 for backward arcs)."""

    t0: float
    t1: float
    x0: np.ndarray
    x1: np.ndarray
    center: str
    dense: Callable[[float], np.ndarray]
    stm: np.ndarray | None = None
    events: list[EventHit] = field(default_factory=list)
    stopped_by: EventHit | None = None
    steps: int = 0

    def state(self, t: float) -> np.ndarray:
        """State at any epoch within the arc, from dense output."""
        lo, hi = min(self.t0, self.t1), max(self.t0, self.t1)
        if not (lo - 1e-6 <= t <= hi + 1e-6):
            raise ValueError(f"epoch {t} outside the arc [{lo}, {hi}]")
        if t == self.t1:
            return self.x1.copy()
        if t == self.t0:
            return self.x0.copy()
        return np.asarray(self.dense(t), dtype=float)

    def sample(self, step: float) -> tuple[np.ndarray, np.ndarray]:
        """Epochs at most `step` apart, including both ends, and the states there."""
        span = self.t1 - self.t0
        n = max(1, int(np.ceil(abs(span) / step)))
        ts = self.t0 + span * np.arange(n + 1) / n
        ts[-1] = self.t1
        return ts, np.array([self.state(t) for t in ts])


class Propagator(Protocol):
    """What the runner needs of a propagator."""

    center: str

    def propagate(
        self,
        t0: float,
        x0: np.ndarray,
        t1: float,
        *,
        stm: bool = False,
        events: Sequence[EventSpec] = (),
    ) -> Arc: ...


# ---- geometric events, shared by all propagators ----------------------------------------------


def with_impacts(specs: Sequence[EventSpec], bodies: Sequence[str]) -> list[EventSpec]:
    """The requested events plus a terminal impact on every attracting body (STEAP IMPACT):
    no arc ever goes through a body, and the caller sees `stopped_by` an impact."""
    out = list(specs)
    for b in bodies:
        if not any(s.kind == "impact" and s.body == b for s in out):
            out.append(EventSpec("impact", b, terminal=True))
    return out

BodyState = Callable[[str, float], np.ndarray]  # (body, et) -> state of body relative to center
BodyOf = Callable[[str], Body]  # a body's constants in force (Environment.body)


def event_function(spec: EventSpec, body_state: BodyState, radius: float,
                   body_of: BodyOf | None = None) -> Callable[[float, np.ndarray], float]:
    """g(t, x) whose zero crossings are the event (direction filtering in `_direction`)."""

    def rel(t: float, x: np.ndarray) -> np.ndarray:
        return x - body_state(spec.body, t)

    if spec.kind == "when":
        return _crossing_function(spec, rel, (body_of or BODIES.__getitem__)(spec.body))

    if spec.kind in ("periapsis", "apoapsis", "closest_approach"):
        return lambda t, x: float(np.dot(rel(t, x)[:3], rel(t, x)[3:]))
    if spec.kind in ("soi_entry", "soi_exit", "impact"):
        return lambda t, x: float(np.linalg.norm(rel(t, x)[:3]) - radius)
    if spec.kind == "node":
        return lambda t, x: float(rel(t, x)[2])
    raise ValueError(f"unknown geometric event '{spec.kind}'")


def _crossing_function(spec: EventSpec, rel: Callable[[float, np.ndarray], np.ndarray],
                       body: Body) -> Callable[[float, np.ndarray], float]:
    """g = quantity - value for a stopping condition; for an angle, wrapped to (-pi, pi]."""
    q = quantities.QUANTITIES[str(spec.quantity)]
    value = float(spec.value if spec.value is not None else 0.0)
    if q.dimension == "angle":
        return lambda t, x: math.remainder(q.fn(rel(t, x), body, t) - value, 2.0 * math.pi)
    return lambda t, x: q.fn(rel(t, x), body, t) - value


def _direction(spec: EventSpec) -> int:
    """+1: g rises through zero; -1: g falls; 0: either."""
    if spec.kind == "when":
        return spec.direction
    return {
        "periapsis": +1,  # r.v goes from negative (approaching) to positive
        "closest_approach": +1,
        "apoapsis": -1,
        "soi_entry": -1,
        "impact": -1,
        "soi_exit": +1,
        "node": 0,
    }[spec.kind]


def locate_events(
    dense: Callable[[float], np.ndarray],
    ts: np.ndarray,
    specs: Sequence[EventSpec],
    body_state: BodyState,
    radii: Sequence[float],
    body_of: BodyOf | None = None,
) -> list[EventHit]:
    """Every crossing of the specs' event functions between consecutive epochs `ts`,
    refined to EVENT_TIME_TOL, in time order (forward or backward). `body_of`: the body
    constants in force for the stopping conditions (default stdlib/bodies.py)."""
    from scipy.optimize import brentq  # here, not at module level: scipy.optimize costs ~0.3 s to import

    hits: list[EventHit] = []
    if len(ts) < 2:
        return hits
    states = [dense(t) for t in ts]
    for spec, radius in zip(specs, radii, strict=True):
        g = event_function(spec, body_state, radius, body_of)
        want = _direction(spec)
        values = [g(t, x) for t, x in zip(ts, states, strict=True)]
        sign = 1.0 if ts[-1] >= ts[0] else -1.0  # crossing direction is in forward time
        for i in range(len(ts) - 1):
            a, b = values[i], values[i + 1]
            if a == 0.0 or a * b >= 0.0:
                continue
            rising = (b > a) if sign > 0 else (a > b)
            if want and (rising != (want > 0)):
                continue
            t = brentq(lambda s: g(s, dense(s)), ts[i], ts[i + 1], xtol=EVENT_TIME_TOL, rtol=1e-15)
            if spec.kind == "when" and not _continuous(g(t, dense(t)), a, b):
                continue  # the quantity jumps here (an angle's wrap, an orbit opening): no crossing
            hits.append(EventHit(spec, float(t), np.asarray(dense(t), dtype=float)))
    hits.sort(key=lambda h: h.et * (1.0 if ts[-1] >= ts[0] else -1.0))
    return hits


def _continuous(g_root: float, a: float, b: float) -> bool:
    """Whether a located root is a crossing: |g| there is far below its size at the bracket's
    ends (Brent converges on a jump too, where |g| stays comparable to them)."""
    ends = [abs(v) for v in (a, b) if math.isfinite(v)]
    return math.isfinite(g_root) and abs(g_root) <= 1e-3 * max(ends, default=0.0)
