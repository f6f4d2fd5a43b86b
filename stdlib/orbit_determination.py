"""Orbit determination from tracking data: the batch weighted least squares over a data arc with
solve-for and consider parameters and k-sigma residual editing, the sequential (Kalman) filter on
the same data and the Rauch-Tung-Striebel smoother over its pass.

The estimated vector is z = [x0 (6, the state at the arc's epoch t0), p (solve-for parameters)];
c are the consider parameters (zero mean, covariance P_cc). An observation i at t_i has the
modelled value G(x(t_i; q)) + M_i p + C_i c and the partials H_i = [h_i Φ(t_i, t0), M_i],
h_i = dG/dx at the reference: for a measurement parameter (a bias, a station offset) M_i is the
model's partial; for a dynamic one q (a GM, an ephemeris element: `Problem.dynamic`) the reference
is flown with q's deviation and M_i = h_i Θ_i, Θ_i = d x(t_i) / d q (`chained_trajectory`).

Batch (Tapley, Schutz & Born, *Statistical Orbit Determination* §4.6, the normal equations
(4.6.1)-(4.6.3), the "batch processor" iterated about the new reference): at iteration k, with
the residuals y_i = Y_i - G_i(z_k) and W = R^-1,

    Λ = P̄^-1 + Σ H_i^T W_i H_i,    N = P̄^-1 (z̄ - z_k) + Σ H_i^T W_i y_i,    z_{k+1} = z_k + Λ^-1 N,

until the correction is below `tol` of its sigma (P = Λ^-1 the noise-only covariance). The
consider covariance (Tapley §6.3, (6.3.18)-(6.3.25)) is P_c = P + S P_cc S^T with the sensitivity
S = -P Σ H_i^T W_i C_i, whose share S P_cc S^T is reported separately.

Editing (k = `edit_sigma`): once the fit converges, the observations whose residual exceeds
k max(1, s) σ_i are edited, s = 1.4826 median |y_i / σ_i| the robust rms of the residuals (which
outliers do not move); the fit is iterated again on the observations kept, and edited again,
until the set kept does not change (at most MAX_EDIT_ROUNDS rounds). Editing is never applied to
a reference still far from the data: on a translunar arc the linearisation of a 10 km error
overshoots, and residuals that a converging fit will absorb would be edited.

Sequential: the Kalman filter of stdlib/filters.py (its Joseph-form update, STEAP (5.13)-(5.22))
on the deviations from the same reference, without process noise; the RTS smoother (Rauch, Tung
& Striebel 1965; Tapley (4.15.9)-(4.15.11)) x̂_k|N = x̂_k + C_k (x̂_k+1|N - x̄_k+1), C_k = P_k Φ^T
(P̄_k+1)^-1, back to t0. In a linear problem without process noise the smoothed x̂_0|N equals the
batch estimate; they differ here by the nonlinearity of one pass.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from mis.stdlib import estimation as es
from mis.stdlib.filters import KalmanFilter


@dataclass(frozen=True)
class Observed:
    """One observation: `value` at `et` from `station` of `kind` with noise `sigma` (km, km/s)."""

    et: float
    kind: str
    station: str
    value: float
    sigma: float
    model: int = 0  # which measurement model of the problem


@dataclass(frozen=True)
class Modelled:
    value: float
    h: np.ndarray  # (6,) d value / d x(t_i)
    partials: dict[str, float]  # d value / d parameter, by name


# (model index, et, state at et) -> the modelled measurement, or why it cannot be made
ModelFn = Callable[[int, float, np.ndarray], "Modelled | str"]


class Track(NamedTuple):
    """A trajectory at the observation epochs: states (n, 6), STMs Φ(t_i, t0) (n, 6, 6) and the
    sensitivities Θ_i = d x(t_i) / d q (n, 6, k) to the dynamic parameters q."""

    states: np.ndarray
    stms: np.ndarray
    thetas: np.ndarray


# (x0, epochs, deviations of the dynamic parameters) -> the Track at the epochs
TrajectoryFn = Callable[..., Track]


def chained_trajectory(propagator: Any, t0: float, make: Callable[[dict[str, float]], Any] | None = None,
                       dynamic: Sequence[tuple[str, float]] = ()) -> TrajectoryFn:
    """The TrajectoryFn of a propagator (stdlib/propagators/base.py): from t0 through the sorted
    epochs, one arc with its STM per interval, Φ(t_i, t0) = Φ(t_i, t_i-1) Φ(t_i-1, t0). With
    dynamic parameters `dynamic` ((name, step δ): a GM, an ephemeris element), `make(deviations)`
    is the propagator of a world whose parameters deviate by `deviations`: the trajectory is
    flown in the world of the deviations asked for, and Θ_i are central differences of two
    flights in worlds moved by ±δ (STEAP (5.34))."""

    def chain(prop: Any, x0: np.ndarray, ets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        states, stms = {}, {}
        t, x, phi = t0, np.asarray(x0, dtype=float), np.eye(6)
        for te in np.unique(ets):
            if te != t:
                arc = prop.propagate(t, x, float(te), stm=True)
                if arc.stopped_by is not None and arc.t1 != float(te):
                    raise OdError(f"the trajectory ends ({arc.stopped_by.spec.kind} {arc.stopped_by.spec.body}) "
                                  "before an observation")
                x, phi, t = arc.x1, arc.stm @ phi, float(te)
            states[te], stms[te] = x, phi
        return np.array([states[e] for e in ets]), np.array([stms[e] for e in ets])

    def flown(prop: Any, x0: np.ndarray, ets: np.ndarray) -> np.ndarray:
        arc = prop.propagate(t0, np.asarray(x0, dtype=float), float(np.max(ets)))
        return np.array([arc.state(float(t)) if t != t0 else arc.x0 for t in ets])

    def run(x0: np.ndarray, ets: np.ndarray, deviations: dict[str, float] | None = None) -> Track:
        dev = {k: v for k, v in (deviations or {}).items() if v != 0.0}
        prop = make(dev) if dev and make is not None else propagator
        states, stms = chain(prop, x0, ets)
        thetas = np.zeros((len(ets), 6, len(dynamic)))
        for j, (name, step) in enumerate(dynamic):
            plus = flown(make({**dev, name: dev.get(name, 0.0) + step}), x0, ets)
            minus = flown(make({**dev, name: dev.get(name, 0.0) - step}), x0, ets)
            thetas[:, :, j] = (plus - minus) / (2.0 * step)
        return Track(states, stms, thetas)

    return run


@dataclass(frozen=True)
class Problem:
    t0: float
    x0: np.ndarray  # the a-priori state at t0
    p0: np.ndarray  # its covariance (6x6)
    observations: Sequence[Observed]
    model: ModelFn
    trajectory: TrajectoryFn
    solve_for: tuple[tuple[str, float], ...] = ()  # (name, a-priori sigma), zero a-priori mean
    consider: tuple[tuple[str, float], ...] = ()
    edit_sigma: float | None = None
    max_iterations: int = 40
    dynamic: tuple[str, ...] = ()  # the parameters (solve-for or consider) the trajectory's Θ columns are of
    tol: float = 1e-4  # of the correction's Mahalanobis norm


@dataclass
class Residuals:
    """Per observation: residual, predicted sigma, whether used (not edited)."""

    y: np.ndarray
    sigma: np.ndarray
    used: np.ndarray
    h: np.ndarray  # (m, n) solve-for partials
    c: np.ndarray  # (m, k) consider partials


@dataclass
class BatchResult:
    z: np.ndarray
    covariance: np.ndarray  # noise-only, n x n
    consider_share: np.ndarray  # S P_cc S^T
    names: tuple[str, ...]
    converged: bool
    history: list[dict[str, float]]
    prefit: Residuals
    postfit: Residuals
    message: str = ""
    states: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))  # along the arc, at the estimate

    @property
    def total_covariance(self) -> np.ndarray:
        return self.covariance + self.consider_share


class OdError(ValueError):
    """A problem the estimators cannot solve (no observation usable, a singular normal matrix)."""


MAX_EDIT_ROUNDS = 5  # fits of a new edited set, at most


def _names(problem: Problem) -> tuple[str, ...]:
    return es.STATE_NAMES + tuple(n for n, _ in problem.solve_for)


def _prior(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    n = 6 + len(problem.solve_for)
    p = np.zeros((n, n))
    p[:6, :6] = problem.p0
    for j, (_, s) in enumerate(problem.solve_for):
        p[6 + j, 6 + j] = s * s
    return np.concatenate([problem.x0, np.zeros(len(problem.solve_for))]), p


def _deviations(problem: Problem, z: np.ndarray) -> dict[str, float]:
    """The dynamic solve-for parameters' deviations in z (the world the reference is flown in)."""
    return {name: float(z[6 + j]) for j, (name, _) in enumerate(problem.solve_for) if name in problem.dynamic}


def residuals(problem: Problem, z: np.ndarray, p: np.ndarray | None = None) -> tuple[Residuals, np.ndarray]:
    """The residuals and partials of every observation about the reference z; `p` (the
    reference's covariance) gives each residual's predicted sigma sqrt(H P H^T + σ²). A dynamic
    parameter's partial is h Θ_i, and its deviation is in the reference trajectory; a measurement
    parameter's is the model's partial, and its deviation is added to the modelled value."""
    obs = problem.observations
    ets = np.array([o.et for o in obs])
    track = problem.trajectory(z[:6], ets, _deviations(problem, z))
    theta = {name: j for j, name in enumerate(problem.dynamic)}
    solve = [n for n, _ in problem.solve_for]
    cons = [n for n, _ in problem.consider]
    linear = np.array([0.0 if n in theta else 1.0 for n in solve])
    m, n = len(obs), len(z)
    y, sig, used = np.zeros(m), np.zeros(m), np.ones(m, dtype=bool)
    h, c = np.zeros((m, n)), np.zeros((m, len(cons)))
    for i, o in enumerate(obs):
        got = problem.model(o.model, o.et, track.states[i])
        if isinstance(got, str):
            used[i], y[i], sig[i] = False, np.nan, np.inf
            continue
        h[i, :6] = got.h @ track.stms[i]
        for j, name in enumerate(solve):
            h[i, 6 + j] = got.h @ track.thetas[i][:, theta[name]] if name in theta else got.partials.get(name, 0.0)
        for j, name in enumerate(cons):
            c[i, j] = got.h @ track.thetas[i][:, theta[name]] if name in theta else got.partials.get(name, 0.0)
        y[i] = o.value - got.value - (h[i, 6:] * linear) @ z[6:]
        sig[i] = o.sigma if p is None else float(np.sqrt(h[i] @ p @ h[i] + o.sigma ** 2))
    return Residuals(y, sig, used, h, c), track.states


def _normal(problem: Problem, z: np.ndarray, zbar: np.ndarray, pbar_inv: np.ndarray,
            r: Residuals, use: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w = np.array([1.0 / o.sigma ** 2 for o in problem.observations])
    hu, yu, wu = r.h[use], r.y[use], w[use]
    lam = pbar_inv + hu.T @ (wu[:, None] * hu)
    rhs = pbar_inv @ (zbar - z) + hu.T @ (wu * yu)
    return lam, rhs


def batch(problem: Problem) -> BatchResult:
    """The batch weighted least squares (see the module docstring), iterated to convergence."""
    if not problem.observations:
        raise OdError("no observation to estimate from")
    zbar, pbar = _prior(problem)
    es.check_covariance(pbar, _names(problem), "the a-priori covariance")
    pbar_inv = np.linalg.inv(pbar)
    z, p = zbar.copy(), pbar
    history: list[dict[str, float]] = []
    converged = False
    sigma = np.array([o.sigma for o in problem.observations])
    r, _ = residuals(problem, z, None)
    prefit, kept, rounds = r, None, 0
    for k in range(problem.max_iterations):
        use = r.used if kept is None else r.used & kept
        if not use.any():
            raise OdError(f"iteration {k + 1}: every observation is edited or cannot be modelled")
        lam, rhs = _normal(problem, z, zbar, pbar_inv, r, use)
        try:
            p = es.symmetrize(np.linalg.inv(lam))
        except np.linalg.LinAlgError:
            raise OdError("the normal matrix is singular: the data do not determine the solve-for vector") from None
        dz = p @ rhs
        step = float(np.sqrt(max(dz @ lam @ dz, 0.0)))  # the correction in units of its sigma
        history.append({"iteration": k + 1, "weighted_rms": float(np.sqrt(np.mean((r.y[use] / sigma[use]) ** 2))),
                        "used": int(use.sum()), "edited": int(r.used.sum() - use.sum()),
                        "dr_km": float(np.linalg.norm(dz[:3])), "dv_km_s": float(np.linalg.norm(dz[3:6])),
                        "correction_sigma": step})
        z = z + dz
        r, _ = residuals(problem, z, None)
        if step < problem.tol:
            if problem.edit_sigma is None:
                converged = True
                break
            edit = _kept(problem, r, sigma)  # converged on this set: edit, and fit again if it changed
            if (kept is not None and np.array_equal(edit, kept)) or rounds == MAX_EDIT_ROUNDS:
                converged = True
                break
            kept, rounds = edit, rounds + 1
    post, states = residuals(problem, z, None)
    post.used = post.used if kept is None else post.used & kept
    share = _consider_share(problem, p, post, post.used)
    msg = "" if converged else f"not converged in {problem.max_iterations} iterations"
    return BatchResult(z, p, share, _names(problem), converged, history, prefit, post, msg, states)


def _kept(problem: Problem, r: Residuals, sigma: np.ndarray) -> np.ndarray:
    """The observations inside the editing threshold k max(1, s) σ_i (module docstring)."""
    s = _robust_rms(r.y[r.used] / sigma[r.used])
    return r.used & (np.abs(np.nan_to_num(r.y, nan=np.inf)) <= problem.edit_sigma * max(1.0, s) * sigma)


def _robust_rms(u: np.ndarray) -> float:
    """The rms of normalised residuals u that outliers do not move: 1.4826 median |u| (the
    median absolute deviation about zero, scaled to a Gaussian's sigma)."""
    return float(1.4826 * np.median(np.abs(u))) if u.size else 1.0


def _consider_share(problem: Problem, p: np.ndarray, r: Residuals, use: np.ndarray) -> np.ndarray:
    """S P_cc S^T, S = -P Σ H^T W C (Tapley (6.3.18)-(6.3.25))."""
    if not problem.consider:
        return np.zeros_like(p)
    w = np.array([1.0 / o.sigma ** 2 for o in problem.observations])[use]
    s = -p @ r.h[use].T @ (w[:, None] * r.c[use])
    pcc = np.diag([sig * sig for _, sig in problem.consider])
    return es.symmetrize(s @ pcc @ s.T)


# ---- the sequential filter and the smoother --------------------------------------------------------


@dataclass
class SmootherResult:
    z0: np.ndarray  # the smoothed estimate at t0
    p0: np.ndarray  # its covariance
    z_final: np.ndarray  # the filter's estimate at the last observation
    p_final: np.ndarray
    t_final: float


def filter_and_smooth(problem: Problem, reference: np.ndarray, used: np.ndarray,
                      kf: Any = None) -> SmootherResult:
    """A filter of stdlib/filters.py (`kf`, an estimator plugin: default the Kalman filter) over the
    observations `used`, as deviations from the trajectory of `reference` (z), then the RTS
    smoother back to t0 (module docstring)."""
    zbar, pbar = _prior(problem)
    r, _ = residuals(problem, reference, None)
    obs = problem.observations
    ets = np.array([o.et for o in obs])
    track = problem.trajectory(reference[:6], ets, _deviations(problem, reference))
    theta = {name: j for j, name in enumerate(problem.dynamic)}
    n = len(zbar)
    layout = es.Layout(solve_for=tuple(nm for nm, _ in problem.solve_for))
    kf = kf if kf is not None else KalmanFilter(SimpleNamespace(square_root=False))
    kf.start(pbar, layout)
    dx = zbar - reference  # the a-priori deviation from the reference, at t0
    phi_prev, t_prev = np.eye(n), problem.t0
    stages: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # Φ, x̄, P̄, x̂, P
    order = [i for i in np.argsort(ets, kind="stable") if used[i]]
    for i in order:
        phi_i = np.eye(n)  # Φ_A(t_i, t0) = [[Φ, Θ], [0, I]] (the dynamic solve-for parameters' Θ)
        phi_i[:6, :6] = track.stms[i]
        for j, (name, _) in enumerate(problem.solve_for):
            if name in theta:
                phi_i[:6, 6 + j] = track.thetas[i][:, theta[name]]
        step = phi_i @ np.linalg.inv(phi_prev)  # Φ(t_i, t_prev)
        kf.predict(step)
        dx_bar, p_bar = step @ dx, kf.matrix.copy()
        h_a = r.h[i] @ np.linalg.inv(phi_i)  # d value / d [x(t_i), p]
        k = kf.update(h_a[None, :], np.array([[obs[i].sigma ** 2]]))
        dx = dx_bar + (k @ (r.y[i] - h_a @ dx_bar)[None]).ravel()
        stages.append((step, dx_bar, p_bar, dx.copy(), kf.matrix.copy()))
        phi_prev, t_prev = phi_i, obs[i].et
    if not stages:
        raise OdError("no observation for the filter")
    xs, ps = stages[-1][3], stages[-1][4]
    for j in range(len(stages) - 1, -1, -1):  # RTS, back to t0 (before stage 0: the prior at t0)
        step, dx_bar, p_bar, _, _ = stages[j]
        x_prev, p_prev = (stages[j - 1][3], stages[j - 1][4]) if j > 0 else (zbar - reference, pbar)
        c = p_prev @ step.T @ np.linalg.inv(p_bar)
        xs = x_prev + c @ (xs - dx_bar)
        ps = es.symmetrize(p_prev + c @ (ps - p_bar) @ c.T)
    state_final = problem.trajectory(reference[:6], np.array([t_prev]), _deviations(problem, reference)).states[0]
    z_final = np.concatenate([state_final, reference[6:]]) + dx
    return SmootherResult(reference + xs, ps, z_final, stages[-1][4], t_prev)


def station_statistics(problem: Problem, r: Residuals) -> dict[str, dict[str, Any]]:
    """Per station and measurement type: count, edited, mean, rms and std of the residuals and
    their rms in units of the noise sigma."""
    out: dict[str, dict[str, Any]] = {}
    obs = problem.observations
    for key in sorted({(o.station, o.kind) for o in obs}):
        idx = [i for i, o in enumerate(obs) if (o.station, o.kind) == key]
        use = [i for i in idx if r.used[i]]
        y = r.y[use]
        sig = np.array([obs[i].sigma for i in use])
        out.setdefault(key[0], {})[key[1]] = {
            "count": len(idx), "edited": len(idx) - len(use),
            "mean": float(np.mean(y)) if use else None, "rms": float(np.sqrt(np.mean(y ** 2))) if use else None,
            "std": float(np.std(y)) if use else None,
            "rms_sigma": float(np.sqrt(np.mean((y / sig) ** 2))) if use else None,
            "sigma": float(obs[idx[0]].sigma)}
    return out
