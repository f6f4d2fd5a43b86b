"""Conic propagators: exact two-body motion about one body, and patched conics.

`ConicPropagator` flies the Kepler conic of STEAP BATCON about a fixed `center` (mis.stdlib.kepler):
its dense output is exact, its STM is the analytic universal-variable one, and its events are
located by `locate_events` on samples spaced at most `max_anomaly_step` (2 degrees) apart in
both eccentric (or hyperbolic) and true anomaly: every apsis is bracketed (r.v changes sign
only at E = 0 and pi), and a node or sphere crossing is missed only if it comes in a pair
closer than that (a graze). For an event about another body the samples are also at most
max_anomaly_step * |r_rel|/|v_rel| apart in time (STEAP ESTMT's step rule about that body),
with the body's state from the DE421 ephemeris.

`PatchedConicPropagator` follows STEAP PCTM's dominant-body rule (steap-subroutines.md §11.3,
steap-overview.md §4 "STMs"): body i dominates inside 1.1 R_SOI,i, otherwise its parent (the Moon
inside 1.1 of its SOI, else the Earth; a planet inside 1.1 of its SOI, else the Sun). It flies
a conic about the dominant body and switches at the 1.1 R_SOI crossings, which are located as
events, and cascades the segment STMs (CASCAD (1)): Phi = Psi_{k+1,k} S_k Phi_{k,0}.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mis.stdlib.bodies import BODIES, soi_radius
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.kepler import kepler_step, kepler_stm, kepler_time, universal_anomaly
from mis.stdlib.propagators.base import (
    Arc,
    EventHit,
    EventSpec,
    PropagationError,
    locate_events,
    with_impacts,
)

MAX_ANOMALY_STEP = math.radians(2.0)
MAX_SAMPLES = 2_000_000  # a guard for near-rectilinear conics, whose anomaly steps vanish
SOI_FACTOR = 1.1  # STEAP PCTM: the dominant-body sphere is 1.1 x the Laplace SOI radius


def event_radius(spec: EventSpec, env: Environment | None = None) -> float:
    """The sphere of an 'impact' (default the body radius) or 'soi_*' event (default its SOI),
    from the run's environment (its `body` overrides) when given, else the body table."""
    if spec.value is not None:
        return float(spec.value)
    if spec.kind == "impact":
        return BODIES[spec.body].radius if env is None else env.radius(spec.body)
    if spec.kind in ("soi_entry", "soi_exit"):
        return soi_radius(spec.body) if env is None else env.soi(spec.body)
    return 0.0


def anomaly_samples(mu: float, x0: np.ndarray, dt: float, max_step: float = MAX_ANOMALY_STEP) -> np.ndarray:
    """Times from x0 (0 to dt) spaced evenly in universal anomaly chi, at most `max_step` apart
    in eccentric/hyperbolic anomaly (dE = sqrt|alpha| dchi) and in true anomaly (df = h dchi /
    (sqrt(mu) r) <= (1 + e) dchi / sqrt(p), the bound reached at periapsis)."""
    r0, v0 = x0[:3], x0[3:]
    h = np.cross(r0, v0)
    p = float(h @ h) / mu
    alpha = 2.0 / np.linalg.norm(r0) - float(v0 @ v0) / mu
    e = float(np.linalg.norm(np.cross(v0, h) / mu - r0 / np.linalg.norm(r0)))
    dchi = max_step * math.sqrt(p) / (1.0 + e)
    if alpha != 0.0:
        dchi = min(dchi, max_step / math.sqrt(abs(alpha)))
    chi = universal_anomaly(mu, r0, v0, dt)
    n = math.ceil(abs(chi) / dchi) if dchi > 0.0 else MAX_SAMPLES + 1
    if n > MAX_SAMPLES:
        raise PropagationError(f"conic too close to rectilinear to sample ({n} samples)")
    ts = kepler_time(mu, r0, v0, chi * np.arange(n + 1) / max(n, 1))
    ts[0], ts[-1] = 0.0, dt
    return ts


class ConicPropagator:
    """Exact two-body motion about `center` (mu from the environment, else BODIES, unless given);
    event spheres (impact radius, SOI) come from `env` when given; see the module doc."""

    def __init__(
        self,
        center: str = "Earth",
        mu: float | None = None,
        *,
        ephemeris: Ephemeris | None = None,
        max_anomaly_step: float = MAX_ANOMALY_STEP,
        env: Environment | None = None,
    ):
        self.center = center
        self.env = env
        if mu is None:
            mu = BODIES[center].gm if env is None else env.gm(center)
        self.mu = float(mu)
        self.max_anomaly_step = max_anomaly_step
        self._ephemeris = ephemeris if ephemeris is not None or env is None else env.ephemeris

    @property
    def ephemeris(self) -> Ephemeris:
        if self._ephemeris is None:
            self._ephemeris = Ephemeris()
        return self._ephemeris

    def body_state(self, body: str, et: float) -> np.ndarray:
        """State of `body` relative to this propagator's center (DE421)."""
        return np.zeros(6) if body == self.center else self.ephemeris.state(body, self.center, et)

    def dense(self, t0: float, x0: np.ndarray):
        """The exact Kepler solution from (t0, x0), as a function of the epoch."""
        mu, r0, v0 = self.mu, x0[:3].copy(), x0[3:].copy()
        return lambda t: np.concatenate(kepler_step(mu, r0, v0, t - t0))

    def propagate(
        self, t0: float, x0: np.ndarray, t1: float, *, stm: bool = False, events: Sequence[EventSpec] = ()
    ) -> Arc:
        x0 = np.array(x0, dtype=float).reshape(6)
        try:
            kepler_step(self.mu, x0[:3], x0[3:], 0.0)  # validates the state
        except ValueError as exc:
            raise PropagationError(f"no conic about {self.center}: {exc}", et=t0) from exc
        dense = self.dense(t0, x0)
        hits: list[EventHit] = []
        steps = 1
        events = with_impacts(events, [self.center])
        if t1 != t0:
            ts = self._event_samples(t0, x0, t1, dense, events)
            radii = [event_radius(s, self.env) for s in events]
            hits = locate_events(dense, ts, events, self.body_state, radii,
                                 BODIES.__getitem__ if self.env is None else self.env.body)
            steps = len(ts) - 1
        stopped = next((hit for hit in hits if hit.spec.terminal), None)
        if stopped is not None:  # a terminal event ends the arc there
            t1, hits = stopped.et, hits[: hits.index(stopped) + 1]
        x1 = stopped.state.copy() if stopped is not None else dense(t1)
        phi = kepler_stm(self.mu, x0[:3], x0[3:], t1 - t0)[2] if stm else None
        return Arc(t0, t1, x0.copy(), x1, self.center, dense, phi, hits, stopped, steps)

    def _event_samples(self, t0, x0, t1, dense, events: Sequence[EventSpec]) -> np.ndarray:
        ts = t0 + anomaly_samples(self.mu, x0, t1 - t0, self.max_anomaly_step)
        ts[0], ts[-1] = t0, t1
        others = sorted({spec.body for spec in events} - {self.center})
        if not others:
            return ts
        out, sign = [ts[0]], math.copysign(1.0, t1 - t0)
        for a, b in zip(ts[:-1], ts[1:], strict=True):
            t = a
            while True:  # STEAP ESTMT: dt = c r/v about each other event body
                rel = [dense(t) - self.body_state(body, t) for body in others]
                step = self.max_anomaly_step * min(_r_over_v(x) for x in rel)
                if abs(b - t) <= step:
                    break
                t += sign * step
                out.append(t)
            out.append(b)
        return np.array(out)


def _r_over_v(x: np.ndarray) -> float:
    return float(np.linalg.norm(x[:3]) / max(float(np.linalg.norm(x[3:])), 1e-300))


def _segment_index(segments: Sequence[Arc], t: float) -> int:
    """Index of the segment that contains epoch t (segments in propagation order)."""
    sign = 1.0 if segments[-1].t1 >= segments[0].t0 else -1.0
    return max(0, bisect.bisect_right([sign * s.t0 for s in segments], sign * t) - 1)


@dataclass
class PatchedArc(Arc):
    """An Arc made of conic segments; each segment's states are relative to its own body."""

    segments: list[Arc] = field(default_factory=list)

    def segment_at(self, t: float) -> Arc:
        return self.segments[_segment_index(self.segments, t)]


class PatchedConicPropagator:
    """Patched conics about the dominant body of `bodies` (STEAP PCTM), states relative to `center`.

    `bodies` are the candidates; the one whose parent is not among them is the root, dominant
    wherever no other is (Earth for ("Earth", "Moon"), the Sun for interplanetary sets).
    The STM cascades the segments' analytic STMs (CASCAD (1)). Each Psi is d x_b(t_k+1)/d x_b(t_k)
    about that segment's body b; the origin shift x = x_b + e_b(t) adds a known function of
    time only, so Psi is also exactly d x(t_k+1)/d x(t_k) at fixed epochs. The switch epochs
    move with the state, and the patched model's acceleration jumps there; with `saltation`
    the factor S_k = I + (f+ - f-) dg/dx / (dg/dt) for the sphere g = 0 is included, so Phi is
    the exact Jacobian of this propagator's final state; without it Phi = prod Psi at fixed
    switch epochs, as STEAP CASCAD does. A terminal user event ends the arc at fixed epoch.
    With `env`, every body constant (GM, radius, SOI radius, hence the switch spheres) is the
    environment's, so a scenario's `body` overrides hold here as in the n-body propagators.
    """

    def __init__(
        self,
        center: str = "Earth",
        bodies: Sequence[str] = ("Earth", "Moon"),
        *,
        ephemeris: Ephemeris | None = None,
        soi_factor: float = SOI_FACTOR,
        saltation: bool = True,
        max_anomaly_step: float = MAX_ANOMALY_STEP,
        max_segments: int = 1000,
        env: Environment | None = None,
    ):
        self.center = center
        if env is None:
            env = Environment(ephemeris if ephemeris is not None else Ephemeris())
        self.env = env
        self.bodies = tuple(bodies)
        roots = [b for b in self.bodies if BODIES[b].parent not in self.bodies]
        if len(roots) != 1:
            raise ValueError(f"bodies {self.bodies} must have exactly one root (found {roots})")
        self.root = roots[0]
        self.ephemeris = ephemeris if ephemeris is not None else env.ephemeris
        self.soi_factor, self.saltation = soi_factor, saltation
        self.max_anomaly_step, self.max_segments = max_anomaly_step, max_segments
        self._conics = {b: ConicPropagator(b, ephemeris=self.ephemeris, max_anomaly_step=max_anomaly_step,
                                           env=env)
                        for b in self.bodies}

    def sphere(self, body: str) -> float:
        """Radius of the dominant-body sphere, soi_factor x R_SOI (infinite for the root)."""
        return math.inf if body == self.root else self.soi_factor * self.env.soi(body)

    def parent(self, body: str) -> str:
        return self.root if body == self.root else str(BODIES[body].parent)

    def children(self, body: str) -> list[str]:
        return [b for b in self.bodies if b != self.root and self.parent(b) == body]

    def offset(self, body: str, et: float) -> np.ndarray:
        """State of `body` relative to the center (zero for the center itself)."""
        return np.zeros(6) if body == self.center else self.ephemeris.state(body, self.center, et)

    def dominant(self, et: float, x: np.ndarray) -> str:
        """PCTM: the innermost candidate whose 1.1 R_SOI sphere contains x (relative to center)."""
        inner = sorted((b for b in self.bodies if b != self.root), key=self.env.soi)
        for body in inner:
            if np.linalg.norm(x[:3] - self.offset(body, et)[:3]) <= self.sphere(body):
                return body
        return self.root

    def propagate(
        self, t0: float, x0: np.ndarray, t1: float, *, stm: bool = False, events: Sequence[EventSpec] = ()
    ) -> PatchedArc:
        x0 = np.array(x0, dtype=float).reshape(6)
        t, x, body = t0, x0.copy(), self.dominant(t0, x0)
        segments: list[Arc] = []
        hits: list[EventHit] = []
        phi, stopped = np.eye(6), None
        while True:
            if len(segments) >= self.max_segments:
                raise PropagationError(f"more than {self.max_segments} patched-conic segments", et=t)
            boundaries = self._boundaries(body, forward=t1 >= t0)
            seg = self._conics[body].propagate(
                t, x - self.offset(body, t), t1, stm=stm, events=[*events, *(b[0] for b in boundaries)]
            )
            segments.append(seg)
            own = [h for h in seg.events if all(h.spec is not b[0] for b in boundaries)]
            shift = [self._shifted(h, body) for h in own]
            hits += shift
            t, x = seg.t1, seg.x1 + self.offset(body, seg.t1)
            phi = seg.stm @ phi if stm else phi
            if seg.stopped_by is None:
                break
            crossing = next((b for b in boundaries if seg.stopped_by.spec is b[0]), None)
            if crossing is None:  # a terminal user event
                stopped = shift[-1]
                break
            _, after, sphere_body = crossing
            if stm and self.saltation:
                phi = self._saltation(t, x, body, after, sphere_body) @ phi
            body = after
        dense = self._dense(segments)
        steps = sum(s.steps for s in segments)
        phi_out = phi if stm else None
        return PatchedArc(t0, t, x0, x, self.center, dense, phi_out, hits, stopped, steps, segments)

    def _boundaries(self, body: str, forward: bool) -> list[tuple[EventSpec, str, str]]:
        """(terminal sphere-crossing event, next dominant body, body of the sphere) about `body`.
        Forward in time the spacecraft leaves body's sphere and enters its children's; backward
        the crossings are the same surfaces in reverse, i.e. entries and exits swap."""
        leave, enter = ("soi_exit", "soi_entry") if forward else ("soi_entry", "soi_exit")
        out = [(EventSpec(enter, c, True, self.sphere(c)), c, c) for c in self.children(body)]
        if body != self.root:
            out.append((EventSpec(leave, body, True, self.sphere(body)), self.parent(body), body))
        return out

    def _shifted(self, hit: EventHit, body: str) -> EventHit:
        return EventHit(hit.spec, hit.et, hit.state + self.offset(body, hit.et))

    def _dense(self, segments: list[Arc]):
        def dense(t: float) -> np.ndarray:
            seg = segments[_segment_index(segments, t)]
            return seg.dense(t) + self.offset(seg.center, t)

        return dense

    def acceleration(self, body: str, et: float, x: np.ndarray) -> np.ndarray:
        """The patched model's acceleration about `body`, in the center's frame: the conic's
        plus the acceleration of the body's origin (central difference of DE421 velocities)."""
        rho = x[:3] - self.offset(body, et)[:3]
        accel = -self.env.gm(body) * rho / np.linalg.norm(rho) ** 3
        if body != self.center:
            h = 10.0
            accel += (self.offset(body, et + h)[3:] - self.offset(body, et - h)[3:]) / (2.0 * h)
        return accel

    def _saltation(self, et: float, x: np.ndarray, before: str, after: str, sphere_body: str) -> np.ndarray:
        """S = I + (f+ - f-) (dg/dx)^T / (dg/dt), g = |r - r_sphere_body| - R: a perturbation dx
        moves the crossing by dt = -(dg/dx . dx)/(dg/dt), over which the other model applies."""
        rel = x - self.offset(sphere_body, et)
        u = rel[:3] / np.linalg.norm(rel[:3])
        jump = self.acceleration(after, et, x) - self.acceleration(before, et, x)
        s = np.eye(6)
        s[3:, :3] += np.outer(jump, u) / float(u @ rel[3:])
        return s


def conic_plugin(params: Any, env: Environment) -> ConicPropagator:
    """The `conic` plugin (stdlib/catalog.py): two-body motion about `params.center`."""
    return ConicPropagator(params.center, env.gm(params.center), ephemeris=env.ephemeris, env=env)


def patched_conic_plugin(params: Any, env: Environment) -> PatchedConicPropagator:
    """The `patched_conic` plugin: STEAP PCTM dominant-body conics with cascaded STMs."""
    return PatchedConicPropagator(params.center, params.bodies, ephemeris=env.ephemeris,
                                  soi_factor=params.soi_factor, saltation=params.saltation, env=env)
