"""Differential correction and constrained optimization of a mission's controls, over any
function that flies the mission: u (the controls, mis units) -> the goal values.

`differential_correction` is damped Newton: the Jacobian by finite differences (central,
J_i = (g(u + h_i e_i) - g(u - h_i e_i)) / 2h_i, or forward), each control's perturbation h_i
from the file; the step solves J Δu = -(g - g*) in the least-squares, minimum-norm sense on the
controls scaled by h (so that a ΔV in km/s and an epoch in s are comparable), shortened along its
direction so that no control moves more than its largest step (GMAT's MaxStep), and a backtracking
line search halves it until the scaled residual's norm decreases (Armijo, c = 1e-4) inside the
bounds. This is the classic differential corrector of trajectory design (Betts, "Practical
Methods for Optimal Control", 2nd ed., §1.11 and §1.5 on line searches; STEAP NOMNAL's Newton
with step reduction, stdlib/targeting.py, for one impulse). Converged when every goal is within
its tolerance.

`optimize` minimizes a cost with equality and inequality constraints through scipy.optimize
(SLSQP or trust-constr), with the same finite-difference Jacobians, variables scaled by
1000 h_i, the cost by its value at the guess and each constraint by max(1000 tol, 1e-3 |value|);
converged when the optimizer succeeds (or SLSQP finds no descent left) with every constraint
within its tolerance.

A flight that fails (an impact, a geometric event never reached) raises EvaluationError: a
line search treats it as no decrease, at the guess it is the reported reason. Nothing here
raises for a numerical failure: the result says `converged` False and why, with the history.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

ARMIJO = 1e-4
MAX_HALVINGS = 10


class EvaluationError(RuntimeError):
    """The mission could not be flown with these controls (its message says why)."""


@dataclass
class Iteration:
    """One accepted iterate: the controls, the goal values and residuals there, and the step taken
    from it (None at the last), with the line search's factor."""

    controls: list[float]
    values: list[float]
    residuals: list[float]
    step: list[float] | None = None
    alpha: float | None = None
    cost: float | None = None

    def record(self) -> dict[str, Any]:
        out: dict[str, Any] = {"controls": self.controls, "values": self.values, "residuals": self.residuals,
                               "step": self.step, "alpha": self.alpha}
        if self.cost is not None:
            out["cost"] = self.cost
        return out


@dataclass
class CorrectionResult:
    converged: bool
    u: np.ndarray
    values: np.ndarray | None
    iterations: int
    evaluations: int
    history: list[Iteration] = field(default_factory=list)
    reason: str = ""
    cost: float | None = None


class _Counted:
    """f with an evaluation count and a cache (a line search or an optimizer asks twice)."""

    def __init__(self, f: Callable[[np.ndarray], np.ndarray]):
        self.f, self.count, self.cache = f, 0, {}

    def __call__(self, u: np.ndarray) -> np.ndarray:
        key = tuple(float(c) for c in u)
        if key not in self.cache:
            self.count += 1
            try:
                got = np.asarray(self.f(np.array(key)), dtype=float)
                if not np.all(np.isfinite(got)):
                    raise EvaluationError("a goal is not finite there (an open orbit's apoapsis, say)")
                self.cache[key] = got
            except EvaluationError as e:
                self.cache[key] = e
        got = self.cache[key]
        if isinstance(got, EvaluationError):
            raise got
        return got


def jacobian(f: Callable[[np.ndarray], np.ndarray], u: np.ndarray, h: np.ndarray, lower: np.ndarray,
             upper: np.ndarray, *, central: bool = True, f0: np.ndarray | None = None) -> np.ndarray:
    """Finite-difference Jacobian of f at u; a difference that would leave the bounds is taken on
    the other side (one-sided)."""
    f0 = f(u) if f0 is None else f0
    cols = []
    for i in range(u.size):
        e = np.zeros_like(u)
        e[i] = h[i]
        up_ok, down_ok = u[i] + h[i] <= upper[i], u[i] - h[i] >= lower[i]
        if central and up_ok and down_ok:
            cols.append((f(u + e) - f(u - e)) / (2.0 * h[i]))
        elif up_ok:
            cols.append((f(u + e) - f0) / h[i])
        else:
            cols.append((f0 - f(u - e)) / h[i])
    return np.column_stack(cols)


def _bounds(n: int, lower: Any, upper: Any) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([-np.inf if v is None else v for v in (lower or [None] * n)], dtype=float)
    hi = np.array([np.inf if v is None else v for v in (upper or [None] * n)], dtype=float)
    return lo, hi


def differential_correction(f: Callable[[np.ndarray], np.ndarray], u0: Any, target: Any, tol: Any, perturb: Any,
                            lower: Any = None, upper: Any = None, *, central: bool = True,
                            max_iterations: int = 20, max_step: Any = None) -> CorrectionResult:
    """Damped Newton on g(u) = target within tol (module docstring); `max_step`: each control's largest
    change in one step (None: unlimited), a longer step shortened along its direction."""
    g = _Counted(f)
    u = np.asarray(u0, dtype=float)
    want, tol, h = (np.asarray(a, dtype=float) for a in (target, tol, perturb))
    lo, hi = _bounds(u.size, lower, upper)
    u = np.clip(u, lo, hi)
    history: list[Iteration] = []
    try:
        values = g(u)
    except EvaluationError as e:
        return CorrectionResult(False, u, None, 0, g.count, history, f"the first guess cannot be flown: {e}")
    for k in range(max_iterations + 1):
        r = (values - want) / tol
        it = Iteration([float(c) for c in u], [float(c) for c in values], [float(c) for c in values - want])
        history.append(it)
        if np.all(np.abs(r) <= 1.0):
            return CorrectionResult(True, u, values, k, g.count, history)
        if k == max_iterations:
            break
        try:
            jac = jacobian(g, u, h, lo, hi, central=central, f0=values) / tol[:, None]
        except EvaluationError as e:
            return CorrectionResult(False, u, values, k, g.count, history, f"a perturbed flight failed: {e}")
        scaled = jac * h[None, :]
        step = h * np.linalg.lstsq(scaled, -r, rcond=None)[0]
        if max_step is not None:
            limit = np.array([np.inf if m is None else m for m in max_step], dtype=float)
            step = step / max(1.0, float(np.max(np.abs(step) / limit)))
        accepted = _line_search(g, u, step, r, want, tol, lo, hi)
        if accepted is None:
            return CorrectionResult(False, u, values, k, g.count, history,
                                    "the line search found no step that reduces the residuals (a local minimum "
                                    "of the miss, or goals the controls cannot reach)")
        alpha, u_new, values = accepted
        it.step, it.alpha = [float(c) for c in u_new - u], alpha
        u = u_new
    return CorrectionResult(False, u, values, max_iterations, g.count, history,
                            f"not converged in {max_iterations} iterations")


def _line_search(g: _Counted, u: np.ndarray, step: np.ndarray, r: np.ndarray, want: np.ndarray, tol: np.ndarray,
                 lo: np.ndarray, hi: np.ndarray) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Backtracking on the scaled residual's squared norm, each trial clipped into the bounds."""
    phi0 = float(r @ r)
    alpha = 1.0
    for _ in range(MAX_HALVINGS + 1):
        trial = np.clip(u + alpha * step, lo, hi)
        if np.any(trial != u):
            try:
                values = g(trial)
                r_new = (values - want) / tol
                if float(r_new @ r_new) <= (1.0 - 2.0 * ARMIJO * alpha) * phi0:
                    return alpha, trial, values
            except EvaluationError:
                pass
        alpha *= 0.5
    return None


@dataclass
class Problem:
    """What `optimize` minimizes: f(u) -> (cost, constraint values); constraint i is
    values[i] - bound[i] == 0 (within tol[i]), <= 0 or >= 0 as ops[i] says."""

    f: Callable[[np.ndarray], tuple[float, np.ndarray]]
    bound: np.ndarray
    ops: tuple[str, ...]
    tol: np.ndarray


def optimize(problem: Problem, u0: Any, perturb: Any, lower: Any = None, upper: Any = None, *,
             method: str = "slsqp", central: bool = True, max_iterations: int = 50) -> CorrectionResult:
    """Minimize the cost subject to the constraints by scipy.optimize.minimize (module docstring)."""
    from scipy import optimize as so

    u0 = np.asarray(u0, dtype=float)
    h = np.asarray(perturb, dtype=float)
    scale = 1000.0 * h
    lo, hi = _bounds(u0.size, lower, upper)
    u0 = np.clip(u0, lo, hi)
    def _packed(u: np.ndarray) -> np.ndarray:
        cost, values = problem.f(u)
        return np.concatenate(([cost], np.asarray(values, dtype=float)))

    flat = _Counted(_packed)
    try:
        first = flat(u0)
    except EvaluationError as e:
        return CorrectionResult(False, u0, None, 0, flat.count, [], f"the first guess cannot be flown: {e}")
    c_scale = max(abs(first[0]), 1e-12)
    sign = np.array([1.0 if op in ("==", ">=") else -1.0 for op in problem.ops])
    g_scale = np.maximum(np.maximum(1e3 * problem.tol, 1e-3 * np.abs(problem.bound)), 1e-12)

    def _vals(x: np.ndarray) -> np.ndarray:
        u = x * scale
        try:
            v = flat(u)
        except EvaluationError:
            return np.full(1 + len(problem.ops), np.nan)
        return np.concatenate(([v[0] / c_scale], sign * (v[1:] - problem.bound) / g_scale))

    def _jac(x: np.ndarray) -> np.ndarray:
        return jacobian(_vals, x, h / scale, lo / scale, hi / scale, central=central)

    history: list[Iteration] = []

    def _note(x: np.ndarray, *_: Any) -> None:
        u = x * scale
        v = flat(u)
        history.append(Iteration([float(c) for c in u], [float(c) for c in v[1:]],
                                 [float(c) for c in v[1:] - problem.bound], cost=float(v[0])))

    eq = [i for i, op in enumerate(problem.ops) if op == "=="]
    ineq = [i for i, op in enumerate(problem.ops) if op != "=="]
    cons = []
    if eq:
        cons.append({"type": "eq", "fun": lambda x: _vals(x)[1:][eq], "jac": lambda x: _jac(x)[1:][eq]})
    if ineq:
        cons.append({"type": "ineq", "fun": lambda x: _vals(x)[1:][ineq], "jac": lambda x: _jac(x)[1:][ineq]})
    bounds = so.Bounds(lo / scale, hi / scale)
    _note(u0 / scale)
    options: dict[str, Any] = {"maxiter": max_iterations}
    if method == "slsqp":
        options["ftol"] = 1e-9
    else:
        options.update(xtol=1e-10, gtol=1e-10)
    with warnings.catch_warnings():  # trust-constr's quasi-Newton update at a converged step (delta_grad 0)
        warnings.filterwarnings("ignore", message="delta_grad == 0.0", category=UserWarning)
        res = so.minimize(lambda x: _vals(x)[0], u0 / scale, jac=lambda x: _jac(x)[0], bounds=bounds,
                          constraints=cons, method="SLSQP" if method == "slsqp" else "trust-constr",
                          callback=_note, options=options)
    u = np.clip(res.x * scale, lo, hi)
    try:
        v = flat(u)
    except EvaluationError as e:
        return CorrectionResult(False, u, None, int(res.nit), flat.count, history, f"the optimum cannot be flown: {e}")
    if not history or history[-1].controls != [float(c) for c in u]:
        _note(u / scale)
    viol = sign * (v[1:] - problem.bound) / problem.tol
    feasible = all((abs(viol[i]) <= 1.0) if op == "==" else viol[i] >= -1.0 for i, op in enumerate(problem.ops))
    # SLSQP's "positive directional derivative" (status 8) at a feasible point: no descent is left to
    # the precision of the finite differences, which is the optimum this problem can be solved to
    stalled = method == "slsqp" and res.status == 8
    converged = bool(res.success or stalled) and feasible
    reason = "" if converged else (f"the optimizer stopped: {res.message}" if not feasible and not res.success
                                   else "the optimizer stopped outside the constraints' tolerances" if not feasible
                                   else f"the optimizer stopped: {res.message}")
    return CorrectionResult(converged, u, v[1:], int(res.nit), flat.count, history, reason, cost=float(v[0]))
