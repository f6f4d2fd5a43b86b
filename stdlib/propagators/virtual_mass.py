"""STEAP's varicentric (virtual-mass) propagator (steap-overview.md §2, Chapter 3; Novak).

At any instant the point-mass attraction of n bodies (3.1) equals that of one virtual mass
(3.2): with weights w_i = mu_i/|r_i - r_s|^3, M = sum w_i r_i (3.3), M_s = sum w_i (3.4), the
virtual mass sits at r_v = M/M_s (3.5) with mu_v = |r_v - r_s|^3 M_s (3.6) (subroutine VMASS).
Over a step the virtual mass is taken to move uniformly from r_vB to r_vE with a constant mu_v,
and the spacecraft flies the conic about it. One step (VMP), with STEAP's iteration:

1. the previous interval's second-derivative terms of r_v and mu_v (3.7), zero on the first;
2. a predicted end point of the virtual mass, r_vE and mu_vE (3.8);
3. the averages over the step: velocity (r_vE - r_vB)/dt, mu_v,av = C1 mu_vE + (1 - C1) mu_vB
   (3.9), and the spacecraft's velocity relative to the moving virtual mass (3.10);
4. the conic about the averaged virtual mass over dt, by an exact universal-variable Kepler
   solve (kepler_step, STEAP BATCON) instead of the pseudo-time kappa machinery of
   (3.11)-(3.26), whose update is under-specified and partly garbled (digest §14 item 2);
   the inertial end state then follows (3.18);
5. the bodies at the step's end from DE421 (once per step: the end time is fixed), and the
   virtual mass recomputed at the spacecraft's end point with its rates (3.27), corrected
   as in §14 item 3 (r_vE, not r_vsE, and M_s-dot with its dot and minus sign);
6. if it differs from the assumed one beyond tolerance, back to 3 with it; STEAP stores the
   data "after two iterations", so at most `iterations` (2) conics are flown per step.

The step is ESTMT's dt = c2 r_vs/v_vs (c2 the true-anomaly increment about the virtual mass,
`true_anomaly_step`), clipped to land on the final time, so steps are short near a body and
long in cruise. STEAP's accuracy level 1e-6 is c2 = 3.6 mrad, 2.5e-5 is 16.57 mrad.

(3.1) holds in an inertial frame; mis states are relative to `center`, whose acceleration
a_c(t) = sum_j mu_j r_j/|r_j|^3 over the other listed bodies is the indirect term of `nbody`.
Each step is flown in the inertial frame that coincides with the centre (position and
velocity) at the step's start; its offset q(t) (q'' = a_c, q = q' = 0 at the start) comes
from the cubic Hermite interpolant of a_c and its rate at the step's two ends. The force model
is therefore `nbody`'s, and the differences between the two are the method's.

Dense output is the method's own assumption: within a step, the conic about that step's
averaged virtual mass. The STM is STEAP's virtual-mass STM (digest §4; CASCAD): the two-body
STM about each step's stored mu_v,av and uniformly moving r_v (kepler_stm, the Goodyear form
used instead of Danby's elliptic matrizant), cascaded Phi = Psi_k ... Psi_1. It holds the
virtual mass fixed, i.e. it omits the dependence of r_v and mu_v on the spacecraft's state.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mis.stdlib.environment import Environment
from mis.stdlib.kepler import kepler_step, kepler_stm
from mis.stdlib.propagators.base import (
    Arc,
    EventHit,
    EventSpec,
    PropagationError,
    locate_events,
    with_impacts,
)

TRUE_ANOMALY_STEP = 3.6e-3  # rad: STEAP's accuracy level 1e-6 (digest §2)
# (3.9): weight of the end point in mu_v,av; the manual only asks 0 <= C1 <= 1. The mean (0.5)
# makes the method second order; 0 or 1 leave 1,550 km after the 3-day translunar coast.
C1 = 0.5
ITERATIONS = 2  # "after two iterations store the data" (Chapter 3, step 11)
TOLERANCE = 1e-12  # relative agreement of the assumed and recomputed end virtual mass
EVENT_BLOCK = 32  # steps between event searches (an impact is also checked every step)

BodyCache = dict[tuple[str, float], np.ndarray]  # (body, epoch) -> state, filled while stepping


@dataclass(frozen=True, slots=True)
class VirtualMass:
    """The virtual mass at one instant, relative to the centre: VMASS (3.3)-(3.6), (3.27)."""

    r: np.ndarray  # r_v (3.5)
    v: np.ndarray  # r_v-dot (3.27)
    mu: float  # mu_v (3.6)
    mu_dot: float  # mu_v-dot (3.27)


def virtual_mass(x_s: np.ndarray, mus: np.ndarray, bodies: np.ndarray) -> VirtualMass:
    """VMASS: the virtual mass of point masses `mus` at states `bodies` (n, 6) seen from the
    spacecraft state x_s, (3.3)-(3.6), and its rates (3.27) as corrected in digest §14 item 3:
    r_v-dot = (M-dot - r_v M_s-dot)/M_s, mu_v-dot = mu_v (V_vs/r_vs + M_s-dot/M_s), with
    M-dot = sum w_i (r_i-dot - r_i V_is/r_is), M_s-dot = -sum w_i V_is/r_is and
    V_is/r_is = 3 r_is . r_is-dot / r_is^2."""
    rel = bodies - x_s
    dist = np.sqrt(np.einsum("ij,ij->i", rel[:, :3], rel[:, :3]))
    w = mus / dist**3
    rate = 3.0 * np.einsum("ij,ij->i", rel[:, :3], rel[:, 3:]) / dist**2
    m_s = float(w.sum())  # (3.4)
    r_v = (w @ bodies[:, :3]) / m_s  # (3.3), (3.5)
    m_dot = w @ (bodies[:, 3:] - bodies[:, :3] * rate[:, None])
    m_s_dot = -float(w @ rate)
    v_v = (m_dot - r_v * m_s_dot) / m_s
    r_vs, v_vs = r_v - x_s[:3], v_v - x_s[3:]
    rho2 = float(r_vs @ r_vs)
    mu_v = rho2**1.5 * m_s  # (3.6)
    return VirtualMass(r_v, v_v, mu_v, mu_v * (3.0 * float(r_vs @ v_vs) / rho2 + m_s_dot / m_s))


def centre_acceleration(mus: np.ndarray, bodies: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """a_c = sum mu_j r_j/r_j^3 and its rate, for bodies (n, 6) relative to the centre: the
    centre's acceleration due to them (minus nbody's indirect term)."""
    r, v = bodies[:, :3], bodies[:, 3:]
    d2 = np.einsum("ij,ij->i", r, r)
    w = mus / d2**1.5
    rdot = np.einsum("ij,ij->i", r, v) / d2
    return w @ r, w @ (v - 3.0 * r * rdot[:, None])


def hermite(a0: np.ndarray, a0_dot: np.ndarray, a1: np.ndarray, a1_dot: np.ndarray, h: float) -> np.ndarray:
    """Coefficients c (4, 3) of the cubic a(s) = c0 + c1 s + c2 s^2 + c3 s^3 on [0, h] with the
    given values and rates at both ends."""
    slope = (a1 - a0) / h
    c2 = (3.0 * slope - 2.0 * a0_dot - a1_dot) / h
    return np.array([a0, a0_dot, c2, (a0_dot + a1_dot - 2.0 * slope) / (h * h)])


def frame_offset(c: np.ndarray, s: float) -> np.ndarray:
    """q(s), twice the integral of the cubic c (`hermite`) with q(0) = q'(0) = 0: the offset of
    a step's inertial frame from the centre."""
    return s * s * (c[0] / 2.0 + s * (c[1] / 6.0 + s * (c[2] / 12.0 + s * c[3] / 20.0)))


def origin_polynomial(r_v: np.ndarray, v_v: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Coefficients (6, 3) of the conic's origin in centre coordinates, a quintic in s:
    o(s) = r_v + v_v s - q(s), the uniformly moving virtual mass less the frame offset."""
    return np.vstack((r_v, v_v, -c / np.array([2.0, 6.0, 12.0, 20.0])[:, None]))


@dataclass(frozen=True, slots=True)
class VirtualMassInterval:
    """One step: the conic about the averaged virtual mass, which moves uniformly (3.9)-(3.10).

    States relative to the centre are x(t0 + s) = kepler(mu, x_rel, s) + (o(s), o'(s)), with
    o = `origin_polynomial` (the virtual mass's uniform motion less the step's frame offset)."""

    t0: float
    dt: float
    mu: float  # mu_v,av (3.9)
    r_v: np.ndarray  # r_vB: the virtual mass at the step's start
    v_v: np.ndarray  # r_v,av-dot = (r_vE - r_vB)/dt (3.9)
    x_rel: np.ndarray  # (r_vsB, r_vsB-dot) (3.10): the spacecraft about the virtual mass
    origin: np.ndarray  # (6, 3) `origin_polynomial`

    def state(self, s: float) -> np.ndarray:
        """The state relative to the centre at t0 + s; (3.18) at s = dt."""
        r, v = kepler_step(self.mu, self.x_rel[:3], self.x_rel[3:], s)
        s2, s3 = s * s, s * s * s
        powers = np.array([1.0, s, s2, s3, s2 * s2, s2 * s3])
        rates = np.array([1.0, 2.0 * s, 3.0 * s2, 4.0 * s3, 5.0 * s2 * s2])  # d/ds of the powers
        return np.concatenate((r + powers @ self.origin, v + rates @ self.origin[1:]))

    def stm(self, s: float) -> np.ndarray:
        """Psi = dx(t0 + s)/dx(t0) with the virtual mass held fixed: the two-body STM about it
        (the origin's motion is a function of time only)."""
        return kepler_stm(self.mu, self.x_rel[:3], self.x_rel[3:], s)[2]


@dataclass(frozen=True, slots=True)
class _Carry:
    """What one step hands the next: the state, the virtual mass and its (3.7) terms, the
    centre's acceleration and the bodies (rows: centre, then `bodies`) at epoch t."""

    t: float
    x: np.ndarray
    vm: VirtualMass
    r_v2: np.ndarray  # (3.7) averaged second-derivative term of r_v (no 1/2, as (3.8))
    mu_v2: float
    a_c: np.ndarray
    a_c_dot: np.ndarray
    bodies: np.ndarray


@dataclass
class VirtualMassArc(Arc):
    """An Arc with the method's steps (their boundaries, stored mu_v and r_v)."""

    intervals: list[VirtualMassInterval] = field(default_factory=list)

    def boundaries(self) -> np.ndarray:
        """The step epochs, t0 to t1."""
        return np.array([i.t0 for i in self.intervals] + [self.t1])


class VirtualMassPropagator:
    """STEAP's iterative virtual-mass method (VMP) over the point masses of `center` and
    `bodies`, with DE421 positions; plugin `virtual_mass`. See the module doc."""

    def __init__(
        self,
        env: Environment,
        center: str = "Earth",
        bodies: Sequence[str] = ("Earth", "Moon", "Sun"),
        *,
        true_anomaly_step: float = TRUE_ANOMALY_STEP,
        max_steps: int = 1_000_000,
        iterations: int = ITERATIONS,
        tolerance: float = TOLERANCE,
        c1: float = C1,
    ):
        if not true_anomaly_step > 0.0:
            raise ValueError("the true-anomaly step must be positive")
        if iterations < 1 or not 0.0 <= c1 <= 1.0:
            raise ValueError("at least one iteration, and 0 <= C1 <= 1 (3.9)")
        self.env, self.center = env, center
        self.bodies = [b for b in bodies if b != center]  # the centre always attracts, as in nbody
        self.mus = np.array([env.gm(b) for b in (center, *self.bodies)])
        self.radii = np.array([env.radius(b) for b in (center, *self.bodies)])
        self.true_anomaly_step, self.max_steps = float(true_anomaly_step), int(max_steps)
        self.iterations, self.tolerance, self.c1 = int(iterations), float(tolerance), float(c1)

    # -- the method
    def body_states(self, t: float, cache: BodyCache | None = None) -> np.ndarray:
        """States (n, 6) of the centre (zeros) and `bodies` relative to the centre, DE421."""
        out = np.zeros((1 + len(self.bodies), 6))
        for k, body in enumerate(self.bodies, start=1):
            out[k] = self.env.state(body, self.center, t)
            if cache is not None:
                cache[(body, t)] = out[k]
        return out

    def start(self, t: float, x: np.ndarray, cache: BodyCache | None = None) -> _Carry:
        """The carry at the start of the first interval: (3.7) terms zero."""
        bodies = self.body_states(t, cache)
        a_c, a_c_dot = centre_acceleration(self.mus[1:], bodies[1:])
        return _Carry(t, x, virtual_mass(x, self.mus, bodies), np.zeros(3), 0.0, a_c, a_c_dot, bodies)

    def step_size(self, c: _Carry) -> float:
        """ESTMT: dt = c2 r_vs/v_vs about the virtual mass at the step's start (> 0)."""
        return self.true_anomaly_step * _norm(c.x[:3] - c.vm.r) / max(_norm(c.x[3:] - c.vm.v), 1e-300)

    def step(self, c: _Carry, t_end: float,
             cache: BodyCache | None = None) -> tuple[VirtualMassInterval, _Carry]:
        """One interval (VMP) from the carry toward t_end, clipped to land on it."""
        remaining = t_end - c.t
        dt = math.copysign(min(self.step_size(c), abs(remaining)), remaining)
        t_e = t_end if abs(dt) == abs(remaining) else c.t + dt
        dt = t_e - c.t  # the step actually taken: epochs near 1e9 s round to 1e-7 s
        bodies = self.body_states(t_e, cache)  # step 8: the end positions, once per step
        a_c, a_c_dot = centre_acceleration(self.mus[1:], bodies[1:])
        frame = hermite(c.a_c, c.a_c_dot, a_c, a_c_dot, dt)
        q = frame_offset(frame, dt)
        r_ve = c.vm.r + c.vm.v * dt + c.r_v2 * dt * dt  # (3.8), no 1/2 (consistent with (3.7))
        mu_ve = c.vm.mu + c.vm.mu_dot * dt + c.mu_v2 * dt * dt
        for _ in range(self.iterations):
            v_av = (r_ve - c.vm.r) / dt  # (3.9)
            mu_av = self.c1 * mu_ve + (1.0 - self.c1) * c.vm.mu
            x_rel = np.concatenate((c.x[:3] - c.vm.r, c.x[3:] - v_av))  # (3.10)
            origin = origin_polynomial(c.vm.r, v_av, frame)
            interval = VirtualMassInterval(c.t, dt, mu_av, c.vm.r, v_av, x_rel, origin)
            x_e = interval.state(dt)  # the conic by BATCON, then (3.18)
            vm_e = virtual_mass(x_e, self.mus, bodies)  # step 9: VMASS at the end point
            r_new = vm_e.r + q  # in the step's inertial frame, as r_ve
            done = (_norm(r_new - r_ve) <= self.tolerance * _norm(vm_e.r - x_e[:3])
                    and abs(vm_e.mu - mu_ve) <= self.tolerance * vm_e.mu)  # step 10
            r_ve, mu_ve = r_new, vm_e.mu
            if done:
                break
        r_v2 = (r_ve - c.vm.r - c.vm.v * dt) / (dt * dt)  # (3.7) for the next interval
        mu_v2 = (mu_ve - c.vm.mu - c.vm.mu_dot * dt) / (dt * dt)
        return interval, _Carry(t_e, x_e, vm_e, r_v2, mu_v2, a_c, a_c_dot, bodies)

    def inside(self, c: _Carry) -> bool:
        """Whether the spacecraft is below the surface of an attracting body."""
        d = np.linalg.norm(c.bodies[:, :3] - c.x[:3], axis=1)
        return bool(np.any(d < self.radii))

    # -- propagation
    def propagate(self, t0: float, x0: np.ndarray, t1: float, *, stm: bool = False,
                  events: Sequence[EventSpec] = ()) -> VirtualMassArc:
        x0 = np.array(x0, dtype=float).reshape(6)
        if np.linalg.norm(x0[:3]) < self.radii[0]:
            raise PropagationError(f"the initial state is inside {self.center} "
                                   f"(r = {np.linalg.norm(x0[:3]):.1f} km)", t0)
        self.env.ephemeris.check(t0)
        self.env.ephemeris.check(t1)
        if t1 == t0:
            return VirtualMassArc(t0, t1, x0, x0.copy(), self.center, lambda t: x0.copy(),
                                  np.eye(6) if stm else None)
        specs = with_impacts(events, [self.center, *self.bodies])
        intervals, x1, hits = self._fly(t0, x0, t1, specs)
        stopped = next((h for h in hits if h.spec.terminal), None)
        t_end = t1
        if stopped is not None:  # a terminal event ends the arc there, at a fixed epoch
            t_end, x1, hits = stopped.et, stopped.state.copy(), hits[: hits.index(stopped) + 1]
            sign = np.sign(t1 - t0)
            intervals = [i for i in intervals if sign * i.t0 < sign * t_end] or intervals[:1]
        phi = cascade(intervals, t_end) if stm else None
        return VirtualMassArc(t0, t_end, x0, x1, self.center, arc_dense(intervals), phi, hits, stopped,
                              len(intervals), intervals)

    def _fly(self, t0: float, x0: np.ndarray, t1: float, specs: Sequence[EventSpec]):
        """Step from t0 to t1, searching for events every EVENT_BLOCK steps (and at once when
        the spacecraft is found inside a body); stop after a block with a terminal hit."""
        cache: BodyCache = {}

        def body_state(body: str, t: float) -> np.ndarray:
            known = cache.get((body, t))
            if known is not None:
                return known
            return np.zeros(6) if body == self.center else self.env.state(body, self.center, t)

        radii = [self._event_radius(s) for s in specs]
        carry = self.start(t0, x0, cache)
        intervals: list[VirtualMassInterval] = []
        hits: list[EventHit] = []
        block = 0
        while carry.t != t1:
            if len(intervals) >= self.max_steps:
                raise PropagationError(f"step-count guard: more than {self.max_steps} steps", carry.t)
            interval, carry = self.step(carry, t1, cache)
            intervals.append(interval)
            if len(intervals) - block < EVENT_BLOCK and carry.t != t1 and not self.inside(carry):
                continue
            ts = np.array([i.t0 for i in intervals[block:]] + [carry.t])
            hits += locate_events(arc_dense(intervals[block:]), ts, specs, body_state, radii, self.env.body)
            block = len(intervals)
            if any(h.spec.terminal for h in hits):
                break
        return intervals, carry.x, hits

    def _event_radius(self, spec: EventSpec) -> float:
        if spec.value is not None:
            return float(spec.value)
        return self.env.soi(spec.body) if spec.kind.startswith("soi") else self.env.radius(spec.body)


def _norm(v: np.ndarray) -> float:
    return math.sqrt(float(v @ v))


def arc_dense(intervals: Sequence[VirtualMassInterval]):
    """Dense output: within each step, the conic about its averaged virtual mass."""
    sign = 1.0 if intervals[-1].dt > 0.0 else -1.0
    starts = [sign * i.t0 for i in intervals]

    def dense(t: float) -> np.ndarray:
        k = max(0, bisect.bisect_right(starts, sign * t) - 1)
        return intervals[k].state(t - intervals[k].t0)

    return dense


def cascade(intervals: Sequence[VirtualMassInterval], t_end: float) -> np.ndarray:
    """The virtual-mass STM (CASCAD): Phi = Psi_k ... Psi_1, the last Psi to t_end."""
    phi = np.eye(6)
    for k, interval in enumerate(intervals):
        s = interval.dt if k < len(intervals) - 1 else t_end - interval.t0
        phi = interval.stm(s) @ phi
    return phi


def virtual_mass_plugin(params: Any, env: Environment) -> VirtualMassPropagator:
    """The `virtual_mass` plugin (stdlib/catalog.py): STEAP's varicentric method."""
    return VirtualMassPropagator(env, params.center, params.bodies,
                                 true_anomaly_step=params.true_anomaly_step, max_steps=params.max_steps)
