"""N-body propagation about a centre (plugin `nbody`), compiled with numba.

Force model (mis.stdlib.forces): point masses of any set of DE421 bodies about the centre c,
direct and indirect terms (STEAP (3.1) written about a body rather than the barycentre),

    a = -mu_c r/|r|^3 + sum_j mu_j [ (r_j - r)/|r_j - r|^3 - r_j/|r_j|^3 ],

optional zonal harmonics (`zonal`: Earth J2..J4, Moon J2, Mars J2, about each body's IAU pole,
which is fitted by Chebyshev records of 2 days over the arc rather than held constant), an
optional spherical-harmonic field of the Moon (`harmonics [Moon]`: the field of its `gravity`
declaration, else the shipped GL0660B 8 x 8; mis.stdlib.harmonics, in the principal-axis frame
whose three axes are fitted as the poles are), and
optional cannonball solar radiation pressure (`srp`: P (1 AU/d)^2 cr A/m away from the Sun,
P = 4.56e-6 N/m^2, no shadow). The body positions are evaluated inside the compiled right-hand
side from the ephemeris' Chebyshev records, each body's chain of segments merged into one
series (Ephemeris.relative_segment). Variational equations give the 6x6 STM and the 6xk
partials of the state with respect to body GMs (STEAP (5.24)-(5.26)):
`propagate(t0, x0, t1, stm=True, gm_partials=("Moon", "Sun"))` returns an `NBodyArc` with
`.stm` and `.theta` (d x(t1)/d GM, km and km/s per km^3/s^2, columns in `.theta_names`).

Integration (mis.stdlib.propagators.integrators): DOP853 with the tableau of scipy's
implementation (it takes the same steps as scipy's), a 7th-order interpolant per step (dense
output; its three extra stages are evaluated on the arc's first sample), events located in
the compiled loop with the semantics of base.locate_events (to 1e-6 s; stopping conditions on
any quantity, kind 'when', by base.locate_events itself on the arc's dense output), a terminal impact on
every attracting body (base.with_impacts), and a step-count and a wall-time guard that raise
PropagationError with the epoch reached. The loop runs in chunks of steps (256, doubling to
8192), the wall-time guard being checked between chunks. `propagate_many(t0, x0s, t1)`
integrates an ensemble of states (no dense output, no events; an impact check at each step)
in parallel threads, member by member with the steps `propagate` would take.

Why numba, not heyoka. Measured with bench/propagation.py --heyoka on this machine (2 shared
cores, load ~1.5; 3-day translunar coast, Earth + Moon + Sun, tolerance 1e-12; best of repeats):

    case                          plain scipy    mis nbody (numba)    heyoka 7.13 (Taylor)
    (a) state                     366 ms         0.52 ms              0.26 ms
    (b) state + STM               398 ms         0.71 ms              1.09 ms compact mode,
                                                                      0.62 ms not compact
    (c) 1000 copies of (a)        397 s          0.28 s (2 threads)   0.10 s (SIMD batch x4, 1 thread)
    final-position error (a)      2.4 mm         2.4 mm               1.1 mm
    compilation, first process    -              18 s, all kernels    0.7 s (a), 1.2 s (b), 7.8 s (b)
                                                                      not compact, 0.3 s (c): each
                                                                      configuration, then cached

heyoka is faster on the state alone and on batches (its Taylor steps are long and its batch
mode is vectorised), slower on the STM in compact mode. numba is chosen because (1) heyoka's
expressions cannot read the ephemeris: the Moon and Sun enter as Chebyshev series in runtime
parameters that must be reset by restarting the integrator at every record boundary (4 days
for the Moon and the Earth, 8 to 32 for other bodies), and dense output and events must be
stitched across the restarts, where the numba code evaluates the records inside the
right-hand side; (2) one compiled code serves every configuration (bodies, zonal, SRP, STM,
partials are data), where heyoka compiles (and caches) each expression system; (3) it is the
method of the scipy reference, step for step, which makes it easy to check; (4) numba is
already mis's compiler (mis.stdlib.kepler), while heyoka would add 240 MB of bundled LLVM;
(5) the issue's goals, (b) >= 150x and (c) >= 500x, are met with margin (560x and 1440x).

Compilation cache. Every kernel is `@njit(cache=True)`. A fresh install compiles them on
first use (about 18 s for propagate, STM and ensemble; 11 s for propagate alone; the first
`mis run` of scenarios/translunar_coast.mis takes 18 s, later ones 2 s) and writes
the machine code next to the modules, in their __pycache__; later processes load it (the
first propagate of a process then costs about 0.25 s of loading). Where the package directory
is not writable (a read-only site-packages), numba uses the user-wide cache directory
~/.cache/numba instead; the environment variable NUMBA_CACHE_DIR names another and takes
precedence. If no cache directory is writable, numba compiles in every process without an
error, so set NUMBA_CACHE_DIR there. numba does not track changes across modules, so the
integrators module drops its cached kernels when forces.py is newer than them (an edit).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mis.stdlib import frames
from mis.stdlib.bodies import BODIES
from mis.stdlib.environment import Environment
from mis.stdlib.forces import (
    AU_KM,
    CENTER,
    CHAIN_ROW,
    NONE,
    SEG_ROW,
    SRP_1AU,
    ZONAL_ROW,
    ForceModel,
    body_state,
    evaluate,
    pack_data,
    pack_pole,
    rhs_positions,
)
from mis.stdlib.harmonics import moon_pa
from mis.stdlib.propagators import integrators as ig
from mis.stdlib.propagators.base import Arc, EventHit, EventSpec, PropagationError, locate_events, with_impacts

POLE_RECORD = 2.0 * 86400.0  # s: the IAU pole is fitted by Chebyshev records of this length
POLE_COEFFICIENTS = 6  # per record and axis (the Moon's monthly pole terms: < 1e-12 rad error)
FIRST_CHUNK, LAST_CHUNK = 256, 8192  # steps per call of the compiled loop (doubling)
HIT_BUFFER = 64
CONDITION_SAMPLES = 4  # samples of a stopping condition's quantity per integration step
ENSEMBLE_BATCH = 256  # members per call of the parallel ensemble loop (wall-time checks between)
P_SRP = SRP_1AU * 1e3  # kg/(km s^2): N/m^2 = kg/(m s^2) = 1e3 kg/(km s^2)

_FAILURES = {
    ig.STEP_TOO_SMALL: "integration failed: the step size fell below the time resolution",
    ig.NOT_FINITE: "integration failed: the state became non-finite",
    ig.IMPACTED: "impact: a step ended inside a body",
    ig.STEP_LIMIT: "step-count guard",
}


@dataclass
class NBodyArc(Arc):
    """An arc with the GM partials: theta[:, p] = d x(t1) / d GM of theta_names[p] (6 x k)."""

    theta: np.ndarray | None = None
    theta_names: tuple[str, ...] = ()


class _Dense:
    """Dense output of an arc: the 7th-order interpolant of each step, whose three extra stages
    are evaluated for all steps on the first call (an arc that is never sampled skips them)."""

    def __init__(self, m: ForceModel, th: np.ndarray, yk: np.ndarray, direction: float):
        self.m, self.th, self.yk, self.direction = m, th, yk, direction
        self.coef: np.ndarray | None = None

    def __call__(self, t: float) -> np.ndarray:
        if self.coef is None:
            self.coef = ig.dense_all(self.m, self.th, self.yk)
        return ig.dense_state(self.th, self.coef, float(t), self.direction)


def _chebyshev_fit(values: np.ndarray) -> np.ndarray:
    """Chebyshev coefficients (axis, degree) from samples at the nodes cos(pi (i + 1/2) / N)."""
    n = values.shape[0]
    j = np.arange(n)
    basis = np.cos(np.pi * np.outer(j, j + 0.5) / n)  # T_j at node i
    coef = (2.0 / n) * basis @ values  # (degree, axis)
    coef[0] *= 0.5
    return coef.T


class NBodyPropagator:
    """Point-mass gravity of `bodies` about `center` (plugin `nbody`); see the module doc."""

    def __init__(self, params: Any, env: Environment):
        self.center: str = params.center
        self.env = env
        self.bodies = [b for b in dict.fromkeys(params.bodies) if b != self.center]
        self.mu_c = env.gm(self.center)
        self.mus = np.array([env.gm(b) for b in self.bodies])
        self.rtol, self.atol = float(params.rtol), float(params.atol)
        self.max_step, self.max_steps = float(params.max_step), int(params.max_steps)
        self.wall_time = float(params.wall_time)
        if not (self.rtol > 0.0 and self.atol > 0.0 and self.max_step > 0.0 and self.max_steps > 0
                and self.wall_time > 0.0):
            raise ValueError("nbody: rtol, atol, max_step, max_steps and wall_time must be positive")
        # a scenario's inconsistent options are reported when the run propagates (a failed run,
        # not a crash of the interpreter): self.invalid
        problems = []
        self.zonal = []
        for b in dict.fromkeys(getattr(params, "zonal", ())):
            if b != self.center and b not in self.bodies:
                problems.append(f"zonal harmonics of {b} need {b} among the bodies or as the centre")
            elif not env.j2(b):
                problems.append(f"{b} has no zonal coefficients (Earth, Moon and Mars have)")
            else:
                self.zonal.append(b)
        self.harmonic: str | None = None
        for b in dict.fromkeys(getattr(params, "harmonics", ())):
            if b != "Moon":
                problems.append(f"a spherical-harmonic field acts for the Moon only ({b} has no "
                                "body-fixed orientation model here)")
            elif b != self.center and b not in self.bodies:
                problems.append(f"the harmonic field of {b} needs {b} among the bodies or as the centre")
            elif b in self.zonal:
                problems.append(f"{b} is in both `zonal` and `harmonics`: its field already holds J2")
            else:
                self.harmonic = b
        self.invalid = "nbody: " + "; ".join(problems) if problems else None
        self.srp = bool(getattr(params, "srp", False))
        self.srp_k = 0.0
        if self.srp:
            area, cr, mass = params.srp_area, params.srp_cr + env.srp_cr_delta, params.srp_mass
            self.srp_k = P_SRP * cr * area / mass * AU_KM**2  # km^3/s^2 (module doc of forces)
        eph = env.ephemeris
        rhs_bodies = list(self.bodies)
        if self.srp and self.center != "Sun" and "Sun" not in rhs_bodies:
            rhs_bodies.append("Sun")
        others = [b for b in BODIES if b != self.center and b not in rhs_bodies
                  and all(key in eph.segments for key, _ in eph.relative_chain(b, self.center))]
        self.n_rhs = len(rhs_bodies)
        self.table = {b: i for i, b in enumerate(rhs_bodies + others)}  # index in the compiled model
        self._models: dict[bool, ForceModel] = {}
        self._pole_cache: dict[tuple[str, int], np.ndarray] = {}
        self._event_cache: dict[tuple[EventSpec, ...], tuple] = {}

    # -- the compiled force model
    def _static_model(self, everything: bool) -> ForceModel:
        """The force model's tables (forces module doc). The body table (self.table) lists the
        attracting bodies first, then the Sun if only radiation pressure needs it (the bodies of
        the right-hand side, each one merged segment), then, if `everything`, every other body
        by its chain of ephemeris segments (for events about it)."""
        if everything in self._models:
            return self._models[everything]
        eph = self.env.ephemeris
        table = list(self.table)[:len(self.table) if everything else self.n_rhs]
        n_rhs = self.n_rhs
        merged = eph.packed_relative(self.center, tuple(table[:n_rhs]))
        packed = eph.packed() if everything else None
        rows = [[merged.offset[i], merged.records[i], merged.ncoef[i], merged.init[i], merged.intlen[i], 0.0]
                for i in range(n_rhs)]
        chains = [[(i, 1.0)] for i in range(n_rhs)]
        keys: list[tuple[int, int]] = []
        for b in table[n_rhs:]:
            chain = eph.relative_chain(b, self.center)
            for key, _ in chain:
                if key not in keys:
                    keys.append(key)
                    i = packed.index(key)
                    rows.append([packed.offset[i], packed.records[i], packed.ncoef[i], packed.init[i],
                                 packed.intlen[i], 1.0])
            chains.append([(n_rhs + keys.index(key), sign) for key, sign in chain])
        chain_rows = np.zeros((len(table), CHAIN_ROW))
        for b, chain in enumerate(chains):
            chain_rows[b, 0] = len(chain)
            for i, (k, sign) in enumerate(chain):
                chain_rows[b, 1 + 2 * i], chain_rows[b, 2 + 2 * i] = k, sign
        attract = np.array([[self.env.gm(b), self.env.radius(b)] for b in self.bodies],
                           dtype=float).reshape(-1, 2)
        zonal = np.array([[CENTER if b == self.center else table.index(b), self.env.gm(b), BODIES[b].radius,
                           0.0, 0.0, self.env.j2(b), BODIES[b].j3, BODIES[b].j4] for b in self.zonal],
                         dtype=float).reshape(-1, ZONAL_ROW)
        sun = CENTER if self.center == "Sun" else (table.index("Sun") if "Sun" in table[:n_rhs] else NONE)
        field, field_body = None, NONE
        if self.harmonic is not None:
            field = self.env.gravity_field(self.harmonic)
            field_body = CENTER if self.harmonic == self.center else table.index(self.harmonic)
        data = pack_data(np.array(rows, dtype=float).reshape(-1, SEG_ROW), chain_rows, n_rhs, attract,
                         float(self.mu_c), float(self.env.radius(self.center)), zonal, float(self.srp_k), sun,
                         field, field_body)
        pole = pack_pole(0.0, POLE_RECORD, np.zeros((self._pole_entries(), 1, 3, POLE_COEFFICIENTS)))
        coef = merged.coef if merged.coef.size else np.zeros(1)
        coef_all = packed.coef if packed else np.zeros(1)
        self._models[everything] = ForceModel(coef, coef_all, data, pole, np.zeros(0))
        return self._models[everything]

    def _pole_entries(self) -> int:
        """Entries of the pole records: one per zonal body, then the harmonic body's three axes."""
        return len(self.zonal) + (3 if self.harmonic is not None else 0)

    def _pole_record(self, body: str, index: int, axis: int = -1) -> np.ndarray:
        """Chebyshev coefficients (3, POLE_COEFFICIENTS) of the IAU pole over record `index`, or
        with `axis` 0..2 of that axis of the body-fixed (principal-axis) frame of the harmonic field."""
        key = (body, index, axis)
        if key not in self._pole_cache:
            n = POLE_COEFFICIENTS
            nodes = np.cos(np.pi * (np.arange(n) + 0.5) / n)
            ets = (index + 0.5 * (nodes + 1.0)) * POLE_RECORD
            rows = [frames.pole(body, et) if axis < 0 else moon_pa(et)[axis] for et in ets]
            self._pole_cache[key] = _chebyshev_fit(np.array(rows))
        return self._pole_cache[key]

    def force_model(self, t0: float, t1: float, gm_partials: Sequence[str] = (), everything: bool = False
                    ) -> ForceModel:
        """The compiled model for an arc between t0 and t1, with the GM partials of these bodies
        (and with every ephemeris body, for events about those that do not attract)."""
        par = []
        for b in gm_partials:
            if b != self.center and b not in self.bodies:
                raise ValueError(f"GM partial of {b}: {b} is not an attracting body of this propagator")
            par.append(CENTER if b == self.center else self.table[b])
        m = self._static_model(everything)._replace(par=np.array(par, dtype=float))
        if not self._pole_entries():
            return m
        first = math.floor(min(t0, t1) / POLE_RECORD)
        last = math.floor(max(t0, t1) / POLE_RECORD)
        entries = [(b, -1) for b in self.zonal] + ([(self.harmonic, k) for k in range(3)] if self.harmonic else [])
        records = np.array([[self._pole_record(b, i, k) for i in range(first, last + 1)] for b, k in entries])
        return m._replace(pole=pack_pole(first * POLE_RECORD, POLE_RECORD, records))

    # -- dynamics, for checks and tools
    def acceleration(self, t: float, r: np.ndarray) -> np.ndarray:
        m = self.force_model(t, t)
        return evaluate(m.coef, m.data, m.pole, m.par, float(t), np.asarray(r, dtype=float))[0]

    def gradient(self, t: float, r: np.ndarray) -> np.ndarray:
        """G = da/dr (3x3)."""
        m = self.force_model(t, t)
        return evaluate(m.coef, m.data, m.pole, m.par, float(t), np.asarray(r, dtype=float))[1]

    def body_positions(self, t: float) -> np.ndarray:
        """Positions (len(bodies), 3) of the attracting bodies relative to the centre at t, as the
        compiled right-hand side evaluates them."""
        m = self._static_model(False)
        return rhs_positions(m.coef, m.data, float(t))[:len(self.bodies)]

    def body_state(self, body: str, t: float) -> np.ndarray:
        """State (6,) of `body` relative to the centre at t, as the compiled model sees it."""
        m = self._static_model(self.table[body] >= self.n_rhs if body != self.center else False)
        out = np.zeros(6)
        if body != self.center:
            body_state(m.coef, m.coef_all, m.data, self.table[body], float(t), out)
        return out

    def _radius(self, spec: EventSpec) -> float:
        if spec.value is not None:
            return spec.value
        return self.env.soi(spec.body) if spec.kind.startswith("soi") else self.env.radius(spec.body)

    def _events(self, events: Sequence[EventSpec]) -> tuple:
        key = tuple(events)
        if key not in self._event_cache:
            specs = [s for s in with_impacts(events, [self.center, *self.bodies]) if s.kind != "when"]
            conditions = tuple(s for s in events if s.kind == "when")
            for s in [*specs, *conditions]:
                if s.body != self.center and s.body not in self.table:
                    raise ValueError(f"no ephemeris of {s.body} relative to {self.center} "
                                     f"for the event {s.kind}")
            self._event_cache[key] = (
                any(s.body != self.center and self.table[s.body] >= self.n_rhs for s in specs),
                specs,
                np.array([ig.KINDS.index(s.kind) for s in specs], dtype=np.int64),
                np.array([CENTER if s.body == self.center else self.table[s.body] for s in specs],
                         dtype=np.int64),
                np.array([self._radius(s) for s in specs], dtype=float),
                np.array([s.terminal for s in specs], dtype=np.bool_),
                conditions,
            )
        return self._event_cache[key]

    def _conditions(self, conditions: Sequence[EventSpec], dense: _Dense, th: np.ndarray, t_end: float,
                    direction: float) -> list[EventHit]:
        """The stopping conditions (kind 'when', any quantity of stdlib/quantities.py), located on the
        arc's dense output by base.locate_events: CONDITION_SAMPLES samples per integration step."""
        if not conditions or th.shape[0] == 0:
            return []
        starts = th[:, 0]
        ends = np.append(starts[1:], t_end)
        frac = np.arange(CONDITION_SAMPLES) / CONDITION_SAMPLES
        ts = np.append((starts[:, None] + (ends - starts)[:, None] * frac[None, :]).ravel(), t_end)
        ts = ts[direction * (ts - ts[0]) >= 0.0]
        return locate_events(dense, ts, conditions, self.body_state, [0.0] * len(conditions), self.env.body)

    def _check_start(self, t0: float, x0: np.ndarray) -> None:
        r = float(np.linalg.norm(x0[:3]))
        if not r >= self.env.radius(self.center):
            raise PropagationError(f"the initial state is inside {self.center} (r = {r:.1f} km)", t0)
        for b in self.bodies:
            d = float(np.linalg.norm(x0[:3] - self.env.ephemeris.position(b, self.center, t0)))
            if d < self.env.radius(b):
                raise PropagationError(f"the initial state is inside {b} (r = {d:.1f} km from its centre)",
                                       t0)

    # -- propagation
    def propagate(self, t0: float, x0: np.ndarray, t1: float, *, stm: bool = False,
                  events: Sequence[EventSpec] = (), gm_partials: Sequence[str] = ()) -> NBodyArc:
        t0, t1 = float(t0), float(t1)
        if self.invalid:
            raise PropagationError(self.invalid, t0)
        x0 = np.array(x0, dtype=float).reshape(6)
        self.env.ephemeris.check(t0)
        self.env.ephemeris.check(t1)
        k = len(gm_partials)
        names = tuple(gm_partials)
        if t1 == t0:
            self._check_start(t0, x0)
            return NBodyArc(t0, t1, x0, x0.copy(), self.center, lambda t: x0.copy(),
                            np.eye(6) if stm else None, theta=np.zeros((6, k)) if k else None,
                            theta_names=names)
        everything, specs, kinds, ev_body, ev_value, ev_terminal, conditions = self._events(events)
        m = self.force_model(t0, t1, gm_partials, everything)
        n = 42 + 6 * k if (stm or k) else 6
        y = np.zeros(n)
        y[:6] = x0
        if n > 6:
            y[6:42] = np.eye(6).ravel()
        ne = len(specs)
        ev_g, ev_p = np.empty(ne), np.empty(ne)
        sc = ig.Scratch(m, n)
        f = np.empty(n)
        h0, inside = ig.start_arc(m, t0, y, f, t1, n, self.rtol, self.atol, self.max_step, kinds, ev_body,
                                  ev_value, ev_g, ev_p, sc.k, sc.ytmp, sc.work, sc.bstate)
        if inside != NONE:
            self._check_start(t0, x0)
        st = np.array([t0, h0])
        direction = 1.0 if t1 > t0 else -1.0
        ths, yks, hits = [], [], []
        steps, chunk, hit_cap = 0, FIRST_CHUNK, max(HIT_BUFFER, 2 * ne)
        clock = time.monotonic()
        while True:
            limit = min(chunk, self.max_steps + 1 - steps)
            out_th, out_yk = np.empty((limit, 2)), np.empty((limit, 15, 6))
            hit_spec = np.empty(hit_cap, dtype=np.int64)
            hit_t, hit_x = np.empty(hit_cap), np.empty((hit_cap, 6))
            status, done, nh = ig.integrate_arc(
                m, n, t1, self.rtol, self.atol, self.max_step, st, y, f, limit, kinds, ev_body, ev_value,
                ev_terminal, ev_g, ev_p, out_th, out_yk, hit_spec, hit_t, hit_x,
                sc.k, sc.ynew, sc.ytmp, sc.work, sc.dense, sc.bstate)
            ths.append(out_th[:done])
            yks.append(out_yk[:done])
            hits += [EventHit(specs[hit_spec[i]], float(hit_t[i]), hit_x[i].copy()) for i in range(nh)]
            steps += done
            if status in (ig.DONE, ig.TERMINAL):
                break
            if status not in (ig.CONTINUE, ig.HITS_FULL):  # HITS_FULL: this call's hits are collected
                raise PropagationError(_FAILURES[status], float(st[0]))
            if steps > self.max_steps:
                raise PropagationError(f"step-count guard: more than {self.max_steps} steps", float(st[0]))
            if time.monotonic() - clock > self.wall_time:
                raise PropagationError(f"wall-time guard: more than {self.wall_time:g} s", float(st[0]))
            chunk = min(2 * chunk, LAST_CHUNK)
        t_end = float(st[0])
        stopped = None
        if status == ig.TERMINAL:
            stopped = next(h for h in hits if h.spec.terminal and h.et == t_end)
            hits = [h for h in hits if direction * h.et <= direction * t_end]
        hits.sort(key=lambda h: direction * h.et)
        th = np.concatenate(ths) if len(ths) > 1 else ths[0]
        yk = np.concatenate(yks) if len(yks) > 1 else yks[0]
        dense = _Dense(m, th, yk, direction)
        if conditions:
            hits = sorted(hits + self._conditions(conditions, dense, th, t_end, direction), key=lambda h: direction * h.et)
        return NBodyArc(
            t0, t_end, x0, y[:6].copy(), self.center, dense,
            y[6:42].reshape(6, 6).copy() if stm else None, hits, stopped, steps,
            theta=y[42:].reshape(6, k).copy() if k else None, theta_names=names,
        )

    def propagate_many(self, t0: float, x0s: np.ndarray, t1: float, *, status: bool = False) -> Any:
        """Final states (n, 6) at t1 of the states x0s (n, 6) at t0: no dense output, no events
        (a step ending inside the centre or an attracting body stops that member), in parallel.

        A member that does not reach t1 raises PropagationError, or with status=True leaves a NaN
        row and the call returns (states, codes), codes[i] one of integrators.DONE, IMPACTED,
        STEP_LIMIT, STEP_TOO_SMALL, NOT_FINITE."""
        t0, t1 = float(t0), float(t1)
        if self.invalid:
            raise PropagationError(self.invalid, t0)
        x0s = np.ascontiguousarray(x0s, dtype=float)
        if x0s.ndim != 2 or x0s.shape[1] != 6:
            raise ValueError(f"propagate_many needs states of shape (n, 6), not {x0s.shape}")
        self.env.ephemeris.check(t0)
        self.env.ephemeris.check(t1)
        m = self.force_model(t0, t1)
        out = np.full_like(x0s, np.nan)
        codes = np.full(x0s.shape[0], ig.CONTINUE, dtype=np.int64)
        clock = time.monotonic()
        for lo in range(0, x0s.shape[0], ENSEMBLE_BATCH):
            hi = min(lo + ENSEMBLE_BATCH, x0s.shape[0])
            ig.integrate_many(m, t0, x0s[lo:hi], t1, self.rtol, self.atol, self.max_step, self.max_steps,
                              out[lo:hi], codes[lo:hi])
            if hi < x0s.shape[0] and time.monotonic() - clock > self.wall_time:
                raise PropagationError(f"wall-time guard: more than {self.wall_time:g} s "
                                       f"({hi} of {x0s.shape[0]} members done)", t0)
        if status:
            return out, codes
        bad = np.flatnonzero(codes != ig.DONE)
        if bad.size:
            i = int(bad[0])
            raise PropagationError(f"{bad.size} of {x0s.shape[0]} members did not reach the final epoch; "
                                   f"member {i}: {_FAILURES.get(int(codes[i]), 'failed')}", t0)
        return out

