"""Convex minimum-fuel multi-impulse correction (SOCP, cvxpy with DPP parameters).

Not in the references as such: it generalises STEAP's single-impulse linear guidance (7.24)-(7.37)
to impulses dv_k at candidate epochs t_k, with the same STM linearisation of the targets:

    minimise sum_k |dv_k|   subject to   r + sum_k J_k (dv_k - dv_k^0) = 0,
    J_k = G Phi(t_K, t_k)[:, 3:6],

r the target miss (achieved - desired) of the trajectory flown with the current impulses dv^0,
G = d(targets)/d(state at t_K) after the last impulse (VARADA differencing, guidance.variation_matrix)
and Phi the propagator's STM along that trajectory. It is a second-order cone program.
`ConvexImpulses` builds it once with cvxpy Parameters (J, the right-hand side J dv^0 - r, a
trust-region centre and radius, and a per-impulse bound): the problem is DPP, so cvxpy compiles it
on the first solve and every later solve (a new linearisation) only refills the parameters.

`correct_multi_impulse` is the nonlinear correction: sequential convex programming, re-linearised
about the corrected trajectory after every solve, until the nonlinear miss is within tolerance and
the impulses stop moving; if the miss is still out of tolerance it hands the impulses to
targeting.solve (minimum-norm Newton on the active impulses).

The single impulse at any candidate epoch is a feasible point of the same program, so the convex
optimum is no worse than any single-impulse minimum-norm law on the same targets (the test
checks it against laws.MinimumMidcourseFuel at each candidate epoch).

cvxpy's warnings are caught and returned with the result (pytest runs with warnings as errors).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from mis.stdlib.guidance import variation_matrix
from mis.stdlib.targeting import EVALUATION_ERRORS, solve

FinalResidual = Callable[[float, np.ndarray], np.ndarray]  # (t_K, x after the last impulse) -> miss
OK_STATUSES = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


@dataclass(frozen=True)
class SocpSolution:
    """One solve of the compiled program: the impulses (K x 3), sum |dv_k|, cvxpy's status and warnings."""

    dvs: np.ndarray
    total: float
    status: str
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status in OK_STATUSES


class ConvexImpulses:
    """The SOCP for K impulses and m linearised targets, compiled once (module docstring).

    dv_max: an optional bound on each |dv_k| (km/s); solver: a cvxpy SOCP solver name.
    """

    def __init__(self, n_impulses: int, n_targets: int, *, dv_max: float | None = None,
                 solver: str = "CLARABEL"):
        k, m = int(n_impulses), int(n_targets)
        self.n_impulses, self.n_targets, self.solver = k, m, solver
        self.jacobian = cp.Parameter((m, 3 * k), name="J")
        self.rhs = cp.Parameter(m, name="b")
        self.center = cp.Parameter(3 * k, name="dv0")
        self.radius = cp.Parameter(nonneg=True, name="trust_radius")
        self.w = cp.Variable(3 * k, name="dv")
        norms = [cp.norm(self.w[3 * i:3 * i + 3]) for i in range(k)]
        constraints = [self.jacobian @ self.w == self.rhs,
                       cp.norm(self.w - self.center, "inf") <= self.radius]
        self.dv_max = None
        self.dv_max_km_s = None if dv_max is None else float(dv_max)
        if dv_max is not None:
            self.dv_max = cp.Parameter(nonneg=True, name="dv_max")
            constraints += [n <= self.dv_max for n in norms]
        self.problem = cp.Problem(cp.Minimize(cp.sum(cp.hstack(norms))), constraints)

    def solve(self, jacobian, rhs, center=None, radius: float = 1e3) -> SocpSolution:
        """min sum |w_k| s.t. J w = rhs, |w - center|_inf <= radius, |w_k| <= dv_max.

        The parameters are refilled scaled (the solution is unchanged): each constraint row divided by
        its norm, and the impulses in units of c = |rhs'|/|J'|, a typical correction, so that the
        interior-point solver sees O(1) numbers whatever the units of the targets (km, s)."""
        jac = np.asarray(jacobian, dtype=float)
        b = np.asarray(rhs, dtype=float).reshape(self.n_targets)
        rows = np.linalg.norm(jac, axis=1)
        rows[rows == 0.0] = 1.0
        jac_s, b_s = jac / rows[:, None], b / rows
        c = float(np.linalg.norm(b_s)) / float(np.linalg.norm(jac_s)) or 1.0 / float(np.linalg.norm(jac_s))
        center = np.zeros(3 * self.n_impulses) if center is None else np.asarray(center, float).ravel()
        self.jacobian.value, self.rhs.value = jac_s * c, b_s
        self.center.value, self.radius.value = center / c, float(radius) / c
        if self.dv_max is not None:
            self.dv_max.value = self.dv_max_km_s / c
        return self._solve(c)

    def _solve(self, scale: float) -> SocpSolution:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                self.problem.solve(solver=self.solver)
            except cp.SolverError as exc:
                return SocpSolution(np.full((self.n_impulses, 3), math.nan), math.inf, f"solver error: {exc}",
                                    tuple(str(w.message) for w in caught))
        messages = tuple(str(c.message) for c in caught)
        status, w = str(self.problem.status), self.w.value
        if status not in OK_STATUSES or w is None:
            return SocpSolution(np.full((self.n_impulses, 3), math.nan), math.inf, status, messages)
        dvs = scale * np.asarray(w, dtype=float).reshape(self.n_impulses, 3)
        return SocpSolution(dvs, float(np.linalg.norm(dvs, axis=1).sum()), status, messages)


@dataclass(frozen=True)
class ImpulseSequence:
    """Impulses dv_k at epochs times[k] (ascending, >= t0) from the state x0 at t0, and the target
    miss `final(t_K, x)` evaluated from the state just after the last impulse."""

    propagator: object
    t0: float
    x0: np.ndarray
    times: Sequence[float]
    final: FinalResidual
    state_steps: Sequence[float] = (1e-2, 1e-2, 1e-2, 1e-7, 1e-7, 1e-7)

    def flown(self, dvs, stm: bool = False) -> tuple[np.ndarray, list[np.ndarray]]:
        """The state after the last impulse and the STMs Phi(t_{k+1}, t_k) between impulses."""
        dvs = np.asarray(dvs, dtype=float).reshape(len(self.times), 3)
        t, x, phis = self.t0, np.asarray(self.x0, float).copy(), []
        for k, t_k in enumerate(self.times):
            if t_k != t:
                arc = self.propagator.propagate(t, x, t_k, stm=stm)
                x, t = arc.x1.copy(), t_k
                if k > 0:
                    phis.append(arc.stm if stm else None)
            elif k > 0:
                phis.append(np.eye(6))
            x[3:] += dvs[k]
        return x, phis

    def residual(self, dvs) -> np.ndarray:
        x, _ = self.flown(dvs)
        return np.asarray(self.final(float(self.times[-1]), x), dtype=float)

    def linearize(self, dvs) -> tuple[np.ndarray, np.ndarray]:
        """(r, J): the miss and J = [J_1 ... J_K], J_k = G Phi(t_K, t_k)[:, 3:6]."""
        x, phis = self.flown(dvs, stm=True)
        t_k = float(self.times[-1])
        r = np.asarray(self.final(t_k, x), dtype=float)
        g = variation_matrix(lambda y: self.final(t_k, y), x, self.state_steps)
        blocks, phi = [], np.eye(6)
        for k in range(len(self.times) - 1, -1, -1):
            blocks.append(g @ phi[:, 3:6])
            if k > 0:
                phi = phi @ phis[k - 1]
        return r, np.hstack(blocks[::-1])


@dataclass(frozen=True)
class MultiImpulseResult:
    """The correction: impulses (K x 3) at `times`, their total sum |dv_k|, whether the nonlinear miss
    is within tolerance, the miss, the SCP iterations, whether targeting.solve polished the result,
    the total after each convex solve, and the solver's warnings."""

    times: np.ndarray
    dvs: np.ndarray
    total: float
    converged: bool
    residual: np.ndarray
    iterations: int
    polished: bool
    reason: str = ""
    history: tuple[float, ...] = ()
    warnings: tuple[str, ...] = field(default_factory=tuple)


def correct_multi_impulse(sequence: ImpulseSequence, tol, *, program: ConvexImpulses | None = None,
                          max_iterations: int = 10, step_tol: float = 1e-9, trust_radius: float = 0.05,
                          polish: bool = True) -> MultiImpulseResult:
    """Sequential convex programming to nonlinear convergence (module docstring). tol: scalar or per
    target (the miss); step_tol: km/s on the impulses; trust_radius: km/s per component per step."""
    k = len(sequence.times)
    dvs = np.zeros((k, 3))
    r, jac = sequence.linearize(dvs)
    program = program or ConvexImpulses(k, r.size)
    tol = np.broadcast_to(np.asarray(tol, dtype=float), r.shape)
    history, caught = [], []
    for it in range(1, max_iterations + 1):
        sol = program.solve(jac, jac @ dvs.ravel() - r, dvs.ravel(), trust_radius)
        caught += sol.warnings
        if not sol.ok:
            return _result(sequence, dvs, r, tol, it, False, f"SOCP {sol.status}", history, caught)
        step = float(np.max(np.abs(sol.dvs - dvs)))
        dvs = sol.dvs
        history.append(sol.total)
        try:
            r, jac = sequence.linearize(dvs)
        except EVALUATION_ERRORS as exc:
            nan = np.full(r.shape, math.nan)
            return _result(sequence, dvs, nan, tol, it, False, str(exc), history, caught)
        if np.all(np.abs(r) <= tol) and step <= step_tol:
            return _result(sequence, dvs, r, tol, it, False, "", history, caught)
    if polish and not np.all(np.abs(r) <= tol):
        return _polish(sequence, dvs, tol, max_iterations, history, caught)
    return _result(sequence, dvs, r, tol, max_iterations, False, "", history, caught)


def _result(sequence, dvs, r, tol, its, polished, reason, history, caught) -> MultiImpulseResult:
    ok = bool(np.all(np.abs(r) <= tol)) and not reason
    why = reason if reason or ok else "the miss is out of tolerance"
    total = float(np.linalg.norm(dvs, axis=1).sum())
    return MultiImpulseResult(np.asarray(sequence.times, float), dvs, total, ok, r, its, polished, why,
                              tuple(history), tuple(caught))


def _polish(sequence: ImpulseSequence, dvs: np.ndarray, tol, its: int, history, caught) -> MultiImpulseResult:
    """targeting.solve on the active impulses (|dv_k| > 1e-6 of the total), minimum-norm steps."""
    norms = np.linalg.norm(dvs, axis=1)
    active = np.flatnonzero(norms > 1e-6 * max(norms.sum(), 1e-300))
    if active.size == 0:
        active = np.arange(len(dvs))

    def fun(u: np.ndarray) -> np.ndarray:
        full = dvs.copy()
        full[active] = u.reshape(-1, 3)
        return sequence.residual(full)

    res = solve(fun, dvs[active].ravel(), np.zeros(len(tol)), tol=tol, perturbation=1e-7)
    out = dvs.copy()
    out[active] = res.u.reshape(-1, 3)
    return _result(sequence, out, res.residual, tol, its, True, res.reason, history, caught)


