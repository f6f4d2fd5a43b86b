"""Burns: rocket-equation fuel accounting, engines with tabulated flow, finite burns, pulse trains.

References: raeb-maestro.md §2.1 (MAESTRO's finite-burn transformation), §4.3 (RAE-B engine);
steap-overview.md §3 (4.6: (4.59)-(4.64), (4.69)-(4.70)); steap-subroutines.md §10.2-§10.3
(PREPUL, PULSEX).

Units: km, s, kg; velocities km/s; mass flow kg/s; thrust in kg km/s^2 (= kN), so that thrust /
mass is an acceleration in km/s^2; Isp in s with g0 = 9.80665 m/s^2 (MAESTRO's value: the digest
finds that 9.81 fails to reproduce Table 3.10).

* Rocket equation (MAESTRO §3.1.1): dm = m0 (1 - exp(-dv/c)), c = g0 Isp.
* An `Engine` has two of (Isp, thrust, flow); thrust and flow are constants or piecewise-linear
  tables over burn time, constant after the last knot (RAE-B: flow 0.02404 -> 0.01202 kg/s over
  0-900 s, constant after; raeb-maestro §2.1 [inferred, verified]). With a constant Isp the burn
  time of a dv is the closed-form inverse of the integrated flow (MAESTRO t_b = f(dw)); with
  independent thrust and flow tables (variable Isp) it is found by root-finding on dv(t_b).
* `finite_burn` integrates r'' = accel(t, r) + (T/m) u, m' = -mdot along a fixed inertial
  attitude u (the spin axis), for any gravity model given as accel(t, r); `coast` is the same
  with the engine off. As thrust -> infinity at fixed fuel the burn tends to the impulse.
* `equivalent_finite_burn` finds, by targeting, the finite burn (attitude and ideal dv, centred on
  the impulse time) that meets the impulsive trajectory's conditions at a later epoch (its state,
  in the least-squares sense, or given target functions of it).
* `pulse_train` and `execute_pulse_train`: STEAP's thrusting-arc model (4.60)-(4.64), centred on
  the nominal time (4.69)-(4.70).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mis.stdlib.targeting import TargetResult, solve

G0 = 9.80665e-3  # km/s^2
Accel = Callable[[float, np.ndarray], np.ndarray]


def exhaust_velocity(isp: float) -> float:
    """c = g0 Isp (km/s)."""
    return G0 * isp


def fuel_for_dv(m0: float, dv: float, isp: float) -> float:
    """Propellant for dv (km/s) from mass m0: dm = m0 (1 - exp(-dv/c)) (MAESTRO §3.1.1)."""
    return m0 * -math.expm1(-dv / exhaust_velocity(isp))


def dv_for_fuel(m0: float, fuel: float, isp: float) -> float:
    """The inverse: dv = c ln(m0 / (m0 - fuel))."""
    if not 0.0 <= fuel < m0:
        raise ValueError(f"fuel {fuel} kg must lie in [0, m0 = {m0} kg)")
    return -exhaust_velocity(isp) * math.log1p(-fuel / m0)


@dataclass(frozen=True)
class PiecewiseLinear:
    """A function of burn time through the knots (times, values), constant after the last knot
    (and equal to the first value before the first). times start at 0 and increase."""

    times: tuple[float, ...]
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.times, float)
        if t.size == 0 or t.size != len(self.values) or t[0] != 0.0 or np.any(np.diff(t) <= 0.0):
            raise ValueError("knots need matching lengths, times[0] = 0 and increasing times")

    @staticmethod
    def of(value: float | PiecewiseLinear) -> PiecewiseLinear:
        return value if isinstance(value, PiecewiseLinear) else PiecewiseLinear((0.0,), (float(value),))

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.times, self.values))

    def scaled(self, k: float) -> PiecewiseLinear:
        return PiecewiseLinear(self.times, tuple(k * v for v in self.values))

    def segments(self):
        """(t_start, t_end, value at start, slope) per piece; the last runs to infinity."""
        t, v = self.times, self.values
        for i in range(len(t) - 1):
            yield t[i], t[i + 1], v[i], (v[i + 1] - v[i]) / (t[i + 1] - t[i])
        yield t[-1], math.inf, v[-1], 0.0

    def integral(self, t: float) -> float:
        """The integral from 0 to t (t >= 0): trapezoids, exact for a piecewise-linear function."""
        total = 0.0
        for t0, t1, v0, slope in self.segments():
            span = min(t, t1) - t0
            if span <= 0.0:
                break
            total += v0 * span + 0.5 * slope * span * span
        return total

    def inverse_integral(self, q: float) -> float:
        """The t >= 0 with integral(t) = q, in closed form: the root of v0 s + slope s^2/2 = q
        within the piece where the running integral passes q (MAESTRO's t_b(dw))."""
        if q < 0.0:
            raise ValueError("the integral of a positive rate cannot be negative")
        done = 0.0
        for t0, t1, v0, slope in self.segments():
            piece = math.inf if t1 == math.inf else v0 * (t1 - t0) + 0.5 * slope * (t1 - t0) ** 2
            if q - done <= piece:
                rest = q - done
                if slope == 0.0:
                    if v0 <= 0.0:
                        break
                    return t0 + rest / v0
                # s = (-v0 + sqrt(v0^2 + 2 slope rest)) / slope, written without cancellation
                return t0 + 2.0 * rest / (v0 + math.sqrt(v0 * v0 + 2.0 * slope * rest))
            done += piece
        raise ValueError(f"the rate never accumulates {q}: it reaches zero first")


@dataclass(frozen=True)
class Engine:
    """An engine from two of: isp (s), thrust (kN), flow (kg/s); thrust and flow are constants or
    `PiecewiseLinear` tables over burn time. thrust = c flow when Isp is given."""

    isp: float | None = None
    thrust: float | PiecewiseLinear | None = None
    flow: float | PiecewiseLinear | None = None

    def __post_init__(self) -> None:
        given = sum(x is not None for x in (self.isp, self.thrust, self.flow))
        if given != 2:
            raise ValueError("an engine needs exactly two of isp, thrust and flow")
        if self.isp is not None:
            c = exhaust_velocity(self.isp)
            if self.flow is None:
                object.__setattr__(self, "flow", PiecewiseLinear.of(self.thrust).scaled(1.0 / c))
            object.__setattr__(self, "thrust", PiecewiseLinear.of(self.flow).scaled(c))
        object.__setattr__(self, "thrust", PiecewiseLinear.of(self.thrust))
        object.__setattr__(self, "flow", PiecewiseLinear.of(self.flow))

    def scaled(self, k: float) -> Engine:
        """k times the thrust and the flow (the same Isp): the route to the impulse as k -> inf."""
        return Engine(thrust=self.thrust.scaled(k), flow=self.flow.scaled(k))

    def fuel(self, t_b: float) -> float:
        """Propellant burned in t_b seconds: the integral of the flow."""
        return self.flow.integral(t_b)

    def dv(self, m0: float, t_b: float) -> float:
        """Ideal dv of a burn of t_b from mass m0: c ln(m0/m1), or the integral of T/m (variable Isp)."""
        if self.isp is not None:
            return dv_for_fuel(m0, self.fuel(t_b), self.isp)
        from scipy.integrate import quad  # lazily: mis run starts faster

        return quad(lambda t: self.thrust(t) / (m0 - self.fuel(t)), 0.0, t_b, limit=200,
                    points=[k for k in self.thrust.times + self.flow.times if 0.0 < k < t_b] or None)[0]

    def burn_time(self, m0: float, dv: float) -> float:
        """The burn time of an ideal dv from mass m0: the inverse of the integrated flow at the
        rocket-equation fuel (constant Isp, closed form), else a root of dv(t_b) = dv."""
        if dv < 0.0:
            raise ValueError("dv must be >= 0")
        if self.isp is not None:
            return self.flow.inverse_integral(fuel_for_dv(m0, dv, self.isp))
        t_hi = 1.0
        while self.dv(m0, t_hi) < dv:
            t_hi *= 2.0
            if self.fuel(t_hi) >= m0:
                raise ValueError(f"the engine cannot give {dv} km/s before the mass runs out")
        from scipy.optimize import brentq  # lazily: mis run starts faster

        return brentq(lambda t: self.dv(m0, t) - dv, 0.0, t_hi, xtol=1e-12, rtol=1e-14) if dv > 0.0 else 0.0


@dataclass(frozen=True)
class BurnResult:
    """A finite burn from t0 to t1: the end state and mass, the fuel, the ideal dv (integral of
    T/m), and the fixed inertial thrust direction; with `samples`, the history (epochs, states 6xN,
    masses N) at them."""

    t0: float
    t1: float
    x1: np.ndarray
    m1: float
    fuel: float
    dv: float
    direction: np.ndarray
    history: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _integrate(rhs, t0: float, y0: np.ndarray, t1: float, rtol: float, atol: float,
               t_eval: np.ndarray | None = None) -> np.ndarray:
    """y(t1); with t_eval, the states at those epochs (columns), the last at t1."""
    if t1 == t0:
        return y0.copy() if t_eval is None else np.repeat(y0[:, None], len(t_eval), axis=1)
    from scipy.integrate import solve_ivp  # lazily: mis run starts faster

    sol = solve_ivp(rhs, (t0, t1), y0, method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
    if not sol.success:
        raise RuntimeError(f"burn integration failed: {sol.message}")
    return sol.y[:, -1] if t_eval is None else sol.y


def coast(accel: Accel, t0: float, x0, t1: float, *, rtol: float = 1e-12, atol: float = 1e-12) -> np.ndarray:
    """The state at t1 under accel(t, r) alone (either direction in time)."""
    return _integrate(lambda t, y: np.concatenate([y[3:], accel(t, y[:3])]), t0, np.asarray(x0, float), t1,
                      rtol, atol)


def finite_burn(accel: Accel, t0: float, x0, m0: float, engine: Engine, direction, duration: float, *,
                rtol: float = 1e-12, atol: float = 1e-12, samples: np.ndarray | None = None) -> BurnResult:
    """Integrate a burn of `duration` s from (t0, x0, m0) along the fixed inertial `direction`:
    r'' = accel(t, r) + T(tau)/m u, m' = -mdot(tau), tau = t - t0 (MAESTRO IBURN = 1). `samples`:
    times since ignition (increasing, from 0, ending at `duration`) of a history to keep.

    The integration runs in tau, not in ET: an ET near 1e9 s is resolved to 1e-7 s, which would
    put a relative error of 1e-7 s / duration on a short burn's fuel and ΔV (6e-5 for 2 ms)."""
    u = np.asarray(direction, float) / np.linalg.norm(direction)

    def rhs(tau: float, y: np.ndarray) -> np.ndarray:
        return np.concatenate([y[3:6], accel(t0 + tau, y[:3]) + engine.thrust(tau) / y[6] * u,
                               [-engine.flow(tau)]])

    fuel = engine.fuel(duration)
    if fuel >= m0:
        raise ValueError(f"a {duration} s burn needs {fuel} kg, more than the mass {m0} kg")
    y0 = np.concatenate([np.asarray(x0, float), [m0]])
    if samples is None:
        y1 = _integrate(rhs, 0.0, y0, duration, rtol, atol)
        return BurnResult(t0, t0 + duration, y1[:6], float(y1[6]), fuel, engine.dv(m0, duration), u)
    taus = np.asarray(samples, float)
    ys = _integrate(rhs, 0.0, y0, duration, rtol, atol, taus)
    return BurnResult(t0, t0 + duration, ys[:6, -1], float(ys[6, -1]), fuel, engine.dv(m0, duration), u,
                      (t0 + taus, ys[:6], ys[6]))


@dataclass(frozen=True)
class EquivalentBurn:
    """The finite burn equivalent to an impulse: attitude, ideal dv, ignition, duration, fuel, the
    targeting result, and the finite and impulsive states at the check epoch."""

    direction: np.ndarray
    dv: float
    t_ignition: float
    duration: float
    fuel: float
    result: TargetResult
    t_check: float
    x_finite: np.ndarray
    x_impulsive: np.ndarray


def _burn_for(accel, t_imp, x_imp, m0, engine, u, t_check, t_scale, tols):
    """The burn of ideal dv |u[:3]| along u[:3], centred on t_imp but for an ignition offset of
    u[3] * t_scale seconds (when given), flown from the ballistic state: its state at t_check, its
    ignition epoch and its duration."""
    dv = float(np.linalg.norm(u[:3]))
    t_b = engine.burn_time(m0, dv)
    t_ign = t_imp - 0.5 * t_b + (float(u[3]) * t_scale if len(u) > 3 else 0.0)
    x_ign = coast(accel, t_imp, x_imp, t_ign, **tols)
    burn = finite_burn(accel, t_ign, x_ign, m0, engine, u[:3], t_b, **tols)
    return coast(accel, burn.t1, burn.x1, t_check, **tols), t_ign, t_b


def equivalent_finite_burn(accel: Accel, t_imp: float, x_imp, m0: float, engine: Engine, dv_imp, *,
                           t_check: float | None = None,
                           targets: Callable[[np.ndarray], np.ndarray] | None = None,
                           free_ignition: bool | None = None, tol: float = 1e-6, rtol: float = 1e-12,
                           atol: float = 1e-12, **solve_options) -> EquivalentBurn:
    """The impulse-equivalent finite burn, found by targeting (targeting.solve).

    x_imp is the state just before the impulse dv_imp at t_imp. Controls: the ideal dv vector u of
    the burn (attitude u/|u|, duration t_b(|u|)), ignited at t_imp - t_b/2 (centred on the impulse,
    as STEAP's pulse train is) or, with free_ignition, offset from there by a fourth control (in
    units of the burn duration): mass depletion and a falling flow make the acceleration uneven, so
    the dv-weighted centre of the burn is not its midpoint. Targets: targets(x) of the state at
    t_check (default one burn duration after t_imp) must equal those of the impulsive trajectory,
    to `tol`: e.g. a position or B-plane conditions (three values, centred ignition: Newton). By
    default (free_ignition then on) all six state components, the velocity weighted by the burn
    duration so both are km: a minimum miss (GAUSLS).
    """
    x_imp, dv_imp = np.asarray(x_imp, float), np.asarray(dv_imp, float)
    tols = {"rtol": rtol, "atol": atol}
    t_b0 = engine.burn_time(m0, float(np.linalg.norm(dv_imp)))
    t_check = t_imp + t_b0 if t_check is None else t_check
    if free_ignition is None:
        free_ignition = targets is None
    if targets is None:
        targets = lambda x: np.concatenate([x[:3], t_b0 * x[3:6]])  # noqa: E731
        solve_options.setdefault("miss_test", (1.0, 1.0, 1e-6))  # (9.10): |du| + |dy| < 1e-6
    x_target = coast(accel, t_imp, x_imp + np.concatenate([np.zeros(3), dv_imp]), t_check, **tols)
    u0 = np.concatenate([dv_imp, [0.0]]) if free_ignition else dv_imp

    def fly(u):
        return _burn_for(accel, t_imp, x_imp, m0, engine, u, t_check, t_b0, tols)

    res = solve(lambda u: targets(fly(u)[0]), u0, targets(x_target), tol=tol, **solve_options)
    x_fin, t_ign, t_b = fly(res.u)
    dv = float(np.linalg.norm(res.u[:3]))
    return EquivalentBurn(res.u[:3] / dv, dv, t_ign, t_b, engine.fuel(t_b), res, t_check, x_fin, x_target)


@dataclass(frozen=True)
class PulseTrain:
    """STEAP's pulse train (PREPUL): n_pulses - 1 pulses of dv_pulse and a last one of dv_final,
    all along `direction`, spacing apart, centred on t_center; duration = (n_pulses - 1) spacing."""

    dv_pulse: float
    n_pulses: int
    dv_final: float
    spacing: float
    duration: float
    direction: np.ndarray
    t_center: float

    def times(self) -> np.ndarray:
        """Pulse epochs t_B + k spacing, k = 0 .. n_pulses - 1, t_B = t_center - duration/2 (4.69)."""
        return self.t_center - 0.5 * self.duration + self.spacing * np.arange(self.n_pulses)

    def impulses(self) -> list[np.ndarray]:
        sizes = [self.dv_pulse] * (self.n_pulses - 1) + [self.dv_final]
        return [s * self.direction for s in sizes]


def pulse_train(thrust: float, mass: float, pulse_duration: float, spacing: float, dv,
                t_center: float) -> PulseTrain:
    """(4.60)-(4.64): dv_i = T dt/m; N_p = [dv/dv_i] + 1; dv_f = dv - (N_p - 1) dv_i; all pulses
    along dv; dT = (N_p - 1) dt_i. Thrust in kN, mass in kg, dv a vector in km/s."""
    dv = np.asarray(dv, float)
    size = float(np.linalg.norm(dv))
    dv_i = thrust * pulse_duration / mass  # (4.60)
    n_p = int(math.floor(size / dv_i)) + 1  # (4.61)
    dv_f = size - (n_p - 1) * dv_i  # (4.62)
    direction = dv / size if size > 0.0 else np.zeros(3)  # (4.63)
    return PulseTrain(dv_i, n_p, dv_f, spacing, (n_p - 1) * spacing, direction, t_center)  # (4.64)


def execute_pulse_train(propagator, x_center, train: PulseTrain, *,
                        effective: bool = False) -> tuple[float, np.ndarray]:
    """PULSEX: from the nominal state at t_center propagate back to t_B = t_center - dT/2 (4.69),
    add pulse 1 (4.70), propagate spacing, and so on; the last pulse (dv_f) is at t_center + dT/2.
    Returns (t, x) there, or propagated back to t_center with `effective` (IRE = 1, the effective
    state ERRAN and SIMUL use)."""
    times, kicks = train.times(), train.impulses()
    t, x = train.t_center, np.asarray(x_center, float)
    for t_k, kick in zip(times, kicks, strict=True):
        if t_k != t:
            x = propagator.propagate(t, x, t_k).x1
        x, t = x + np.concatenate([np.zeros(3), kick]), t_k
    if effective and t != train.t_center:
        x, t = propagator.propagate(t, x, train.t_center).x1, train.t_center
    return t, x
