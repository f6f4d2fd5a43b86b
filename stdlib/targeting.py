"""The general targeter: find controls u with fun(u) = target (STEAP TARGET/TARMAX/DESENT, GAUSLS).

References: steap-overview.md §3 (4.4: (4.37)-(4.54)), §8 (GAUSLS (9.3)-(9.10)), §14 items 5-6;
steap-subroutines.md §7.1-§7.6; raeb-maestro.md §2.5 (MAESTRO's generalized Newton-Raphson).

`solve` is the engine under every targeting event and guidance law:

* **Newton-Raphson** (4.40)-(4.43): dC = -phi^-1 dalpha with dalpha = achieved - desired. This is
  Newton's sign; STEAP MULTAR (4.36) and TARMAX print the update without the minus sign
  (steap-overview §14 item 5), which only works if dalpha is read as desired - achieved.
  The Jacobian phi_ij = d alpha_i / d C_j comes from one-at-a-time forward (TARMAX (1)-(2)) or
  central differences, or from a callable (an STM-based Jacobian). It is recomputed every
  iteration (TARGET MATX = 2) or only on the first `jacobian_updates` iterations and then frozen
  (MATX = 1, MAESTRO NGROPT).
* **Step limiting** (TARGET DVMAX): a longer step is scaled down to dv_max (a bound on its norm,
  or one bound per control for mixed controls).
* **Bad-step check** (4.39): the loss must fall; if it does not, the step is multiplied by
  `reduction` (REDUC = 1/4) and retried, at most `max_bad_steps` times. The loss is printed as a
  plain dot product eps = W . dalpha (4.39), which cannot serve as a loss (steap-overview §14
  item 6); here it is the weighted sum of squares eps = sum (W_i dalpha_i)^2, which is smooth, so
  that DESENT's parabolic line search (4.53) is exact on a quadratic loss. An evaluation that
  fails (the propagation raises, e.g. the SOI is missed, or returns non-finite values) counts as
  a bad step (TARGET: "otherwise a bad-step reduction is made").
* **Steepest descent / conjugate gradient** (DESENT (4.44)-(4.54)): the gradient of eps, the
  direction q = -p/|p| with p = g or the Fletcher-Reeves p = (|g|^2/|g_p|^2) p_p + g (4.47), the
  linear-null step h = eps/(-d) (4.50) and the parabola through y(0) = eps, y(h) = eps_bar,
  y'(0) = d, whose vertex is h* = d h^2 / (2 (d h + eps - eps_bar)) (4.53). It is a method of its
  own (method='descent', METHOD = cg_steps + 1) and the fallback when Newton's bad-step
  reductions are exhausted or its Jacobian is singular.
* **Controls != targets**: with fewer targets than controls the Newton step is the minimum-norm
  solution (MAESTRO MFG's critical-plane step); with more targets than controls `solve` hands
  over to `least_squares`, the GAUSLS hybrid Gauss / best-step steepest descent with the
  convergence test (9.10) C1 |du| + C2 |dy| < eps.

Non-convergence is a returned result (`TargetResult.converged` False, with the reason), never an
exception; only malformed arguments raise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

Fun = Callable[[np.ndarray], np.ndarray]
# Exceptions of a target evaluation that count as a failed (bad) step rather than a bug.
EVALUATION_ERRORS = (ValueError, ArithmeticError, RuntimeError, np.linalg.LinAlgError)


@dataclass(frozen=True)
class TargetResult:
    """The outcome of a targeting run.

    u: the final controls; achieved: fun(u); residual: achieved - target (for `least_squares`
    the miss vector itself); history: the residual of every accepted iterate, the first being
    that of u0; iterations: accepted steps; evaluations: calls of fun; reason: '' when converged,
    else why not; method: the method that produced the final iterate; jacobian: the last one.
    """

    converged: bool
    u: np.ndarray
    achieved: np.ndarray
    residual: np.ndarray
    history: tuple[np.ndarray, ...]
    iterations: int
    evaluations: int
    reason: str = ""
    method: str = "newton"
    jacobian: np.ndarray | None = None
    stages: tuple[TargetResult, ...] = field(default_factory=tuple)


class _Counter:
    """Wraps fun: counts calls and turns failed evaluations into None plus a message."""

    def __init__(self, fun: Fun, target: np.ndarray | None):
        self.fun, self.target, self.calls, self.last_error = fun, target, 0, ""

    def __call__(self, u: np.ndarray) -> np.ndarray | None:
        self.calls += 1
        try:
            value = np.asarray(self.fun(np.array(u, dtype=float)), dtype=float).reshape(-1)
        except EVALUATION_ERRORS as exc:
            self.last_error = f"{type(exc).__name__}: {exc}"
            return None
        if not np.all(np.isfinite(value)):
            self.last_error = "the target function returned non-finite values"
            return None
        return value

    def residual(self, u: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        value = self(u)
        if value is None:
            return None, None
        return value, value - self.target if self.target is not None else value


def finite_difference_jacobian(fun: Fun, u: np.ndarray, f0: np.ndarray, perturbation, central: bool = False):
    """phi_ij = d f_i / d u_j by one-at-a-time perturbation (TARMAX (1)-(2); GAUSLS JACOB (13)).

    `perturbation` is a scalar or one step per control. Returns None if an evaluation fails.
    """
    steps = np.broadcast_to(np.asarray(perturbation, dtype=float), u.shape)
    cols = []
    for j, h in enumerate(steps):
        e = np.zeros_like(u)
        e[j] = h
        plus = fun(u + e)
        if plus is None:
            return None
        if central:
            minus = fun(u - e)
            if minus is None:
                return None
            cols.append((plus - minus) / (2.0 * h))
        else:
            cols.append((plus - f0) / h)
    return np.column_stack(cols)


@dataclass
class _Setup:
    """The options of one `solve` call, resolved."""

    tol: np.ndarray
    weights: np.ndarray
    jacobian: str | Callable
    perturbation: object
    dv_max: float | np.ndarray | None
    max_iterations: int
    max_bad_steps: int
    reduction: float
    jacobian_updates: int | None
    cg_steps: int


def _loss(setup: _Setup, r: np.ndarray) -> float:
    """eps = sum (W_i dalpha_i)^2 (4.39, as a sum of squares; steap-overview §14 item 6)."""
    return float(np.sum((setup.weights * r) ** 2))


def _jacobian(setup: _Setup, ev: _Counter, u: np.ndarray, f0: np.ndarray) -> np.ndarray | None:
    if callable(setup.jacobian):
        try:
            jac = np.atleast_2d(np.asarray(setup.jacobian(np.array(u)), dtype=float))
        except EVALUATION_ERRORS as exc:
            ev.last_error = f"{type(exc).__name__}: {exc}"
            return None
        return jac if np.all(np.isfinite(jac)) else None
    return finite_difference_jacobian(ev, u, f0, setup.perturbation, central=setup.jacobian == "central")


def _limit_factor(step: np.ndarray, dv_max) -> float:
    """TARGET DVMAX: the factor (<= 1) that scales the step down proportionally to |step| <= dv_max
    (a scalar, on the step's norm) or to |step_j| <= dv_max_j (one bound per control)."""
    if dv_max is None:
        return 1.0
    bound = np.asarray(dv_max, dtype=float)
    if bound.ndim == 0:
        norm = float(np.linalg.norm(step))
        return min(1.0, float(bound) / norm) if norm > 0.0 else 1.0
    ratios = np.abs(step) / bound
    worst = float(np.max(ratios)) if ratios.size else 0.0
    return min(1.0, 1.0 / worst) if worst > 0.0 else 1.0


def _limit(step: np.ndarray, dv_max) -> np.ndarray:
    return step * _limit_factor(step, dv_max)


def _result(ok: bool, u, value, r, history, its, ev: _Counter, reason="", method="newton", jac=None):
    return TargetResult(ok, np.array(u), np.array(value), np.array(r), tuple(history), its, ev.calls,
                        "" if ok else reason, method, jac)


class _Run:
    """One targeting run: the current iterate, its history and the Jacobian policy."""

    def __init__(self, setup: _Setup, ev: _Counter, u, value, r, jac):
        self.setup, self.ev = setup, ev
        self.u, self.value, self.r = np.array(u, dtype=float), value, r
        self.loss = _loss(setup, r)
        self.history = [r]
        self.iterations, self.jac, self.jac_count, self.method = 0, jac, 0, "newton"

    def converged(self) -> bool:
        return bool(np.all(np.abs(self.r) <= self.setup.tol))

    def accept(self, u: np.ndarray, value: np.ndarray, r: np.ndarray) -> None:
        self.u, self.value, self.r, self.loss = u, value, r, _loss(self.setup, r)
        self.history.append(r)
        self.iterations += 1

    def fresh_jacobian(self) -> np.ndarray | None:
        self.jac = _jacobian(self.setup, self.ev, self.u, self.value)
        self.jac_count += 1
        return self.jac

    def newton_jacobian(self) -> np.ndarray | None:
        """Recompute every iteration (MATX = 2) or only for the first `jacobian_updates` (MATX = 1)."""
        limit = self.setup.jacobian_updates
        if self.jac is None or limit is None or self.jac_count < limit:
            return self.fresh_jacobian()
        return self.jac

    def try_step(self, step: np.ndarray) -> bool:
        """Bad-step check (4.39): accept u + step if the loss falls, else reduce by REDUC and retry."""
        for _ in range(self.setup.max_bad_steps + 1):
            value, r = self.ev.residual(self.u + step)
            if r is not None and _loss(self.setup, r) < self.loss:
                self.accept(self.u + step, value, r)
                return True
            step = step * self.setup.reduction
        return False

    def newton(self) -> str:
        """Newton-Raphson (4.42)-(4.43): dC = -phi^-1 dalpha (Newton's sign, §14 item 5), the
        weighted minimum-norm least-squares solution when phi is not square. '' on convergence."""
        s = self.setup
        for _ in range(s.max_iterations):
            if self.converged():
                return ""
            jac = self.newton_jacobian()
            if jac is None:
                return f"the Jacobian could not be evaluated ({self.ev.last_error})"
            step, _, rank, _ = np.linalg.lstsq(s.weights[:, None] * jac, -s.weights * self.r, rcond=None)
            if rank < min(jac.shape):
                return "singular Jacobian: the controls cannot move every target"
            if not self.try_step(_limit(step, s.dv_max)):
                detail = f" ({self.ev.last_error})" if self.ev.last_error else ""
                return f"bad step: the loss did not fall after {s.max_bad_steps} reductions{detail}"
        return "" if self.converged() else f"not converged in {s.max_iterations} iterations"

    def descent_direction(self, g: np.ndarray, prev: tuple | None, count: int):
        """DESENT (4.47)-(4.49): q = -p/|p| with p = g, or the conjugate-gradient p after a
        gradient step (cg_steps of them between gradient steps); d = q . g. Returns (q, d, p)."""
        p = g
        if prev is not None and self.setup.cg_steps > 0 and count % (self.setup.cg_steps + 1) != 0:
            g_prev, p_prev = prev
            p = float(g @ g) / float(g_prev @ g_prev) * p_prev + g
        q = -p / np.linalg.norm(p)
        d = float(q @ g)
        if d >= 0.0:  # not a descent direction: restart with steepest descent
            p, q, d = g, -g / np.linalg.norm(g), -float(np.linalg.norm(g))
        return q, d, p

    def parabolic_step(self, q: np.ndarray, d: float):
        """(4.50)-(4.53): h = eps/(-d); h* = d h^2 / (2 (d h + eps - eps_bar)).

        Returns (h*, h, fun(u + h q), its residual); the last two are None if that evaluation failed.
        """
        h_bar = self.loss / -d
        h_bar *= _limit_factor(h_bar * q, self.setup.dv_max)
        value_bar, r_bar = self.ev.residual(self.u + h_bar * q)
        if r_bar is None:
            return h_bar * self.setup.reduction, h_bar, None, None
        denom = 2.0 * (d * h_bar + self.loss - _loss(self.setup, r_bar))
        h_star = d * h_bar * h_bar / denom if denom < 0.0 else h_bar
        h_star *= _limit_factor(h_star * q, self.setup.dv_max)
        return h_star, h_bar, value_bar, r_bar

    def descent(self) -> str:
        """DESENT steepest descent / conjugate gradient with the parabolic line search (4.44)-(4.54)."""
        self.method, prev = "descent", None
        for count in range(self.setup.max_iterations):
            if self.converged():
                return ""
            jac = self.fresh_jacobian()
            if jac is None:
                return f"the gradient could not be evaluated ({self.ev.last_error})"
            g = 2.0 * jac.T @ (self.setup.weights**2 * self.r)  # gradient of eps (4.46)
            if not np.any(g):
                return "zero gradient: a stationary point of the loss that does not meet the targets"
            q, d, p = self.descent_direction(g, prev, count)
            h_star, h_bar, value_bar, r_bar = self.parabolic_step(q, d)
            if not self.try_step(h_star * q):  # (4.54) with the bad-step check
                if r_bar is None or _loss(self.setup, r_bar) >= self.loss:
                    return f"descent stalled: no step along the gradient lowers the loss {self.ev.last_error}"
                self.accept(self.u + h_bar * q, value_bar, r_bar)  # the linear-null step did
            prev = (g, p)
        return "" if self.converged() else f"not converged in {self.setup.max_iterations} descent iterations"


def _setup(u0, target, tol, weights, jacobian, perturbation, dv_max, max_iterations, max_bad_steps,
           reduction, jacobian_updates, cg_steps) -> _Setup:
    m = target.size
    tol_arr = np.broadcast_to(np.asarray(tol, dtype=float), (m,)).copy()
    w = np.ones(m) if weights is None else np.broadcast_to(np.asarray(weights, dtype=float), (m,)).copy()
    if jacobian is None:
        jacobian = "forward"
    if not (callable(jacobian) or jacobian in ("forward", "central")):
        raise ValueError(f"jacobian must be None, 'forward', 'central' or a callable, got {jacobian!r}")
    if not 0.0 < reduction < 1.0:
        raise ValueError(f"the bad-step reduction must lie in (0, 1), got {reduction}")
    if np.any(tol_arr < 0.0) or np.any(w <= 0.0):
        raise ValueError("tolerances must be >= 0 and weights > 0")
    return _Setup(tol_arr, w, jacobian, perturbation, dv_max, int(max_iterations), int(max_bad_steps),
                  float(reduction), jacobian_updates, int(cg_steps))


def solve(
    fun: Fun, u0, target, *, tol, jacobian=None, method: str = "newton", dv_max=None,
    max_iterations: int = 20, max_bad_steps: int = 5, reduction: float = 0.25, weights=None,
    perturbation=1e-6, fallback: bool = True, initial_jacobian: np.ndarray | None = None,
    jacobian_updates: int | None = None, cg_steps: int = 0,
    miss_test: tuple[float, float, float] = (1e4, 1.0, 1.0),
) -> TargetResult:
    """Controls u with |fun(u) - target|_i <= tol_i for every target (module docstring).

    fun: u -> achieved target values (m,); u0: first guess (n,); tol: scalar or per target.
    jacobian: None or 'forward' (forward differences, TARMAX), 'central', or a callable u -> (m, n).
    method: 'newton' (with the descent fallback unless fallback=False) or 'descent' (DESENT;
    cg_steps conjugate-gradient steps between gradient steps, METHOD - 1).
    dv_max: DVMAX, the longest step (a scalar bound on its norm, or one bound per control for
    mixed controls such as MULTAR's velocity and time); max_bad_steps, reduction: MAXBAD, REDUC;
    weights: W of (4.39).
    perturbation: the differencing step, scalar or per control (STEAP suggests dv_max ~ 100 x it).
    initial_jacobian / jacobian_updates: a Jacobian to start from, and how many iterations
    recompute it (None: every one, MATX = 2; 0 with initial_jacobian: never).
    With more targets than controls the problem is a minimum-miss one: `least_squares` (GAUSLS)
    is run on W (fun(u) - target) with the (9.10) test miss_test = (C1, C2, eps).
    """
    u0 = np.array(u0, dtype=float).reshape(-1)
    target = np.array(target, dtype=float).reshape(-1)
    if method not in ("newton", "descent"):
        raise ValueError(f"method must be 'newton' or 'descent', got {method!r}")
    setup = _setup(u0, target, tol, weights, jacobian, perturbation, dv_max, max_iterations,
                   max_bad_steps, reduction, jacobian_updates, cg_steps)
    if target.size > u0.size:
        c1, c2, eps = miss_test
        return least_squares(lambda u: setup.weights * (np.asarray(fun(u), dtype=float) - target), u0,
                             c1=c1, c2=c2, eps=eps, max_iterations=max_iterations, perturbation=perturbation,
                             s0=math.inf if dv_max is None else float(np.min(dv_max)))
    ev = _Counter(fun, target)
    value, r = ev.residual(u0)
    if r is None:
        nan = np.full(target.size, math.nan)
        return _result(False, u0, nan, nan, [], 0, ev, f"the first guess failed: {ev.last_error}")
    if r.size != target.size:
        raise ValueError(f"fun returned {r.size} values for {target.size} targets")
    run = _Run(setup, ev, u0, value, r, initial_jacobian)
    reason = run.newton() if method == "newton" else run.descent()
    if reason and method == "newton" and fallback and not reason.startswith("not converged"):
        newton_reason, reason = reason, run.descent()
        reason = reason and f"newton: {newton_reason}; then descent: {reason}"
    return _result(not reason, run.u, run.value, run.r, run.history, run.iterations, ev, reason, run.method,
                   run.jac)


def cubic_line_minimum(f0: float, df0: float, f_mid: float, f_end: float, lam: float, alpha: float = 0.5):
    """THPOSM: the minimum on [0, lam] of the cubic through f(0), f'(0), f(alpha lam), f(lam).

    a3 = f(0), a2 = f'(0), and a0, a1 from THPOSM (6)-(7); X_min = (-a1 + sqrt(a1^2 - 3 a0 a2))/(3 a0),
    or -a2/(2 a1) when a0 = 0. None when the cubic has no minimum inside [0, lam] (THPOSM's
    diagnostics: a line, a quadratic without a minimum, no extrema, or a minimum outside).
    """
    base = f0 * (1.0 + alpha)
    a0 = (lam * df0 * alpha + base + (alpha**2 * f_end - f_mid) / (1.0 - alpha)) / (lam**3 * alpha**2)
    a1 = ((f_mid - alpha**3 * f_end) / (1.0 - alpha) - lam * alpha * (1.0 + alpha) * df0
          - f0 * (1.0 + alpha + alpha**2)) / (lam**2 * alpha**2)
    a2 = df0
    if abs(a0) <= 1e-12 * (abs(a1) * lam + abs(a2)) / lam**2:
        x = -a2 / (2.0 * a1) if a1 > 0.0 else None
    else:
        disc = a1 * a1 - 3.0 * a0 * a2
        x = (-a1 + math.sqrt(disc)) / (3.0 * a0) if disc >= 0.0 else None
    return x if x is not None and 0.0 < x <= lam else None


def _descent_search(ev: _Counter, u: np.ndarray, y: float, grad: np.ndarray, a0: float, max_search: int):
    """GAUSLS best-step steepest descent (9.9): along s = -grad/|grad|, double the step until y
    rises (at a), fit THPOSM's cubic through y(0), y(a/2), y(a), y'(0) = -|grad| and take the best
    of its minimum and the samples. Returns (u, phi, y); None if no step lowers y; 'monotone' if
    y still falls after max_search doublings (GAUSLS then stops)."""
    s = -grad / np.linalg.norm(grad)

    def y_at(a: float) -> tuple[float, np.ndarray | None]:
        phi = ev(u + a * s)
        return (math.inf, None) if phi is None else (float(phi @ phi), phi)

    a, (ya, pa) = a0, y_at(a0)
    for _ in range(max_search):  # the first sample must lower y
        if ya < y:
            break
        a *= 0.25
        ya, pa = y_at(a)
    if ya >= y:
        return None
    samples = {a: (ya, pa)}
    for _ in range(max_search):
        y_next, p_next = y_at(2.0 * a)
        samples[2.0 * a] = (y_next, p_next)
        if y_next > ya:
            break
        a, ya = 2.0 * a, y_next
    else:
        return "monotone"
    lam = cubic_line_minimum(y, -float(np.linalg.norm(grad)), ya, samples[2.0 * a][0], 2.0 * a)
    if lam is not None:
        samples[lam] = y_at(lam)
    best = min(samples, key=lambda k: samples[k][0])
    return u + best * s, samples[best][1], samples[best][0]


def least_squares(
    fun: Fun, u0, *, c1: float = 1e4, c2: float = 1.0, eps: float = 1.0, s0: float = math.inf,
    max_iterations: int = 50, perturbation=1e-5, max_search: int = 30,
) -> TargetResult:
    """GAUSLS: minimise y = |phi(u)|^2 for a miss vector phi (m >= n), hybrid Gauss / steepest descent.

    Gauss step du = -(J^T J)^-1 J^T phi (9.3), J by forward differences of `perturbation`
    (JACOB (13); TPRTRG's uniform 1e-5). The best-step steepest descent (9.9) replaces it when
    |du| > s0 or the Gauss step does not lower y. Converged when C1 |du| + C2 |dy| < eps (9.10)
    (TPRTRG: C1 = 10000, C2 = 1, eps = 1 with u in rad and dam/s and y in km^2). A minimum miss
    need not be zero: `converged` means the test (9.10) was met (GAUSLS ICONV1 = 1).
    """
    ev = _Counter(fun, None)
    u = np.array(u0, dtype=float).reshape(-1)
    phi = ev(u)
    if phi is None:
        nan = np.full(1, math.nan)
        return _result(False, u, nan, nan, [], 0, ev, f"the first guess failed: {ev.last_error}", "gauss")
    history, y, jac, method = [phi], float(phi @ phi), None, "gauss"
    for k in range(max_iterations):
        jac = finite_difference_jacobian(ev, u, phi, perturbation)
        if jac is None:
            return _result(False, u, phi, phi, history, k, ev, f"Jacobian failed: {ev.last_error}", method)
        step = _gauss_or_descent(ev, u, phi, y, jac, s0, max_search, (c1, c2, eps))
        if isinstance(step, str):
            return _result(False, u, phi, phi, history, k, ev, step, method, jac)
        u_new, phi, y_new, method = step
        du, dy = float(np.linalg.norm(u_new - u)), y_new - y
        u, y = u_new, y_new
        history.append(phi)
        if c1 * du + c2 * abs(dy) < eps:  # (9.10)
            return _result(True, u, phi, phi, history, k + 1, ev, "", method, jac)
    return _result(False, u, phi, phi, history, max_iterations, ev,
                   f"(9.10) not met in {max_iterations} iterations", method, jac)


def _gauss_or_descent(ev: _Counter, u, phi, y, jac, s0, max_search, test):
    """One GAUSLS iteration: (u, phi, y, 'gauss' | 'descent'), or the reason it failed."""
    du = np.linalg.lstsq(jac, -phi, rcond=None)[0]  # (9.3)
    norm = float(np.linalg.norm(du))
    if norm <= s0:
        phi_g = ev(u + du)
        if phi_g is not None:
            y_g = float(phi_g @ phi_g)
            c1, c2, eps = test
            if y_g < y or c1 * norm + c2 * abs(y_g - y) < eps:  # a step that lowers y, or a converged one
                return u + du, phi_g, y_g, "gauss"
    grad = 2.0 * jac.T @ phi  # (9.6)
    if not np.any(grad):
        return "zero gradient: a stationary point of y"
    a0 = min(norm, s0) if norm > 0.0 else 1e-3
    found = _descent_search(ev, u, y, grad, a0, max_search)
    if found is None:
        return "no step along -grad y lowers the miss index"
    if found == "monotone":
        return "y decreases monotonically along the search direction (GAUSLS stops)"
    return (*found, "descent")
