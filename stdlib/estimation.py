"""Augmented-state covariance analysis: STEAP ERRAN (ch. 5) and generalized covariance (ch. 8), in block form.

The augmented vector (5.1), (8.4) is [x (6), x_s (solve-for), u (dynamic consider), v (measurement consider),
w (ignore)], in that order (``Layout``). Every partitioned equation of STEAP is one matrix equation here:

- time update (5.6)-(5.12), (8.35)-(8.43): P^- = Phi_A P^+ Phi_A^T + Q_A with
  Phi_A = [[Phi, Theta_s, Theta_u, 0, Theta_w], [0, I, 0, 0, 0], ..., [0, 0, 0, 0, I]] (NAVM, PSIM);
- observation (5.3), (8.6): y = H_A x_A + eta, H_A = [H, M, G, L, N];
- the blocks of P H_A^T are A, B, D, E, F of (5.13), (8.46)-(8.52), and J = H_A P H_A^T + R;
- gains K_A = [K; S; 0; 0; 0]: Kalman-Schmidt (5.14)-(5.15), GAIN1, or GAIN2's WLS-consider gains;
- measurement update for any gain, P^+ = (I - K_A H_A) P^- (I - K_A H_A)^T + K_A R K_A^T, whose blocks are
  (8.53)-(8.61) (GNAVM (19)-(27)); with the Schmidt gain it reduces to (5.16)-(5.22).

The assumed (filter) world uses the same layout with W = 0: its w rows stay zero, so one Phi_A and one H_A
serve the assumed covariance and the actual second moments (8.32)-(8.34), which differ in their priors,
Q and R. The estimation-error means (8.22)-(8.31) follow the same matrices (``predict_mean``,
``update_mean``).

Covariances are either matrices (numpy arrays) or ``SqrtCovariance`` factors P = S S^T; the functions
below accept both and return the same kind. The factor form stays positive semi-definite by construction
when the data are far more precise than the prior (a triangularisation, never a subtraction), which the
matrix form cannot guarantee once the spread of variances exceeds ~1e16. Units follow the inputs (km,
km/s, s in mis).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz")


class CovarianceError(ValueError):
    """A covariance that is not finite, not symmetric or not positive semi-definite."""


class SingularInnovationError(ValueError):
    """J = H P H^T + R is singular: the measurement cannot be processed."""


@dataclass(frozen=True)
class Layout:
    """Names and positions of the augmented vector [x, x_s, u, v, w] (STEAP (5.1), (8.4))."""

    solve_for: tuple[str, ...] = ()
    dynamic_consider: tuple[str, ...] = ()
    measurement_consider: tuple[str, ...] = ()
    ignore: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for part in ("solve_for", "dynamic_consider", "measurement_consider", "ignore"):
            object.__setattr__(self, part, tuple(getattr(self, part)))
        seen: set[str] = set()
        for name in self.names:
            if name in seen:
                raise ValueError(f"parameter '{name}' appears twice in the augmented state")
            seen.add(name)

    @property
    def names(self) -> tuple[str, ...]:
        return STATE_NAMES + self.solve_for + self.dynamic_consider + self.measurement_consider + self.ignore

    @property
    def n(self) -> int:
        return len(self.names)

    def _span(self, start: int, count: int) -> slice:
        return slice(start, start + count)

    @property
    def x(self) -> slice:
        return slice(0, 6)

    @property
    def s(self) -> slice:
        return self._span(6, len(self.solve_for))

    @property
    def u(self) -> slice:
        return self._span(self.s.stop, len(self.dynamic_consider))

    @property
    def v(self) -> slice:
        return self._span(self.u.stop, len(self.measurement_consider))

    @property
    def w(self) -> slice:
        return self._span(self.v.stop, len(self.ignore))

    @property
    def estimated(self) -> slice:
        """[x, x_s]: the rows the filter estimates (the rest have zero gain)."""
        return slice(0, self.s.stop)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"'{name}' is not in the augmented state ({', '.join(self.names)})") from None

    def transition(self, phi: np.ndarray, theta_s: np.ndarray | None = None,
                   theta_u: np.ndarray | None = None, theta_w: np.ndarray | None = None) -> np.ndarray:
        """Phi_A (n x n) of NAVM/PSIM: [[Phi, Theta_s, Theta_u, 0, Theta_w], [0, I, ...]]; Theta_* are
        6 x n_*, d x(t_k+1)/d(parameter); measurement-consider parameters have no dynamics."""
        out = np.eye(self.n)
        out[:6, :6] = phi
        for block, theta in ((self.s, theta_s), (self.u, theta_u), (self.w, theta_w)):
            if theta is not None:
                out[:6, block] = np.asarray(theta, dtype=float).reshape(6, block.stop - block.start)
        return out

    def noise(self, q: np.ndarray) -> np.ndarray:
        """Q_A: the 6x6 dynamic noise Q in the x block, zero elsewhere."""
        out = np.zeros((self.n, self.n))
        out[:6, :6] = q
        return out

    def observation(self, h: np.ndarray, partials: Mapping[str, float] | None = None) -> np.ndarray:
        """One row of H_A = [H, M, G, L, N] from the state row `h` and partials by parameter name."""
        row = np.zeros((1, self.n))
        row[0, :6] = np.ravel(h)
        for name, value in (partials or {}).items():
            row[0, self.index(name)] = value
        return row

    def without_consider(self) -> Layout:
        """The [x, x_s] layout of GAIN2's separate covariance."""
        return Layout(solve_for=self.solve_for)


# ---- covariance representations and the guard --------------------------------------------------------


def symmetrize(p: np.ndarray) -> np.ndarray:
    """(P + P^T) / 2 (NAVM symmetrises P and P_s after every step)."""
    p = np.asarray(p, dtype=float)
    return 0.5 * (p + p.T)


def _name(names: Sequence[str] | None, i: int) -> str:
    return names[i] if names is not None and i < len(names) else f"component {i}"


def check_covariance(p: np.ndarray, names: Sequence[str] | None = None, what: str = "covariance",
                     tol: float = 1e-10, positive: Sequence[int] = ()) -> np.ndarray:
    """The symmetrised `p` if it is a covariance to working precision, else CovarianceError saying why.

    Positive semi-definiteness is judged on the correlation matrix (scale-free): its eigenvalues must be
    >= -tol, and a zero variance must have zero covariances. The components listed in `positive` must
    have a variance > 0 (e.g. every solve-for and consider parameter of a prior: one with no prior is
    bad input).
    """
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[0] != p.shape[1]:
        raise CovarianceError(f"{what} must be square, got shape {p.shape}")
    if p.shape == (1, 1) and math.isfinite(p[0, 0]) and (p[0, 0] > 0.0 or (p[0, 0] == 0.0 and not positive)):
        return p  # a scalar variance (a measurement's noise, the common case)
    fast = _positive_definite(p, tol)
    if fast is not None:  # the common case (every variance > 0, Cholesky of the correlation succeeds)
        return fast
    bad = np.argwhere(~np.isfinite(p))
    if len(bad):
        i, j = bad[0]
        raise CovarianceError(f"{what} is not finite at ({_name(names, i)}, {_name(names, j)})")
    scale = float(np.max(np.abs(p))) if p.size else 0.0
    if np.max(np.abs(p - p.T), initial=0.0) > 1e-8 * scale:
        raise CovarianceError(f"{what} is not symmetric")
    p = symmetrize(p)
    d = np.diag(p)
    if np.any(d < 0.0):
        i = int(np.argmin(d))
        raise CovarianceError(f"{what}: the variance of {_name(names, i)} is negative ({d[i]:.3e})")
    live = d > 0.0
    unknown = [i for i in positive if not live[i]]
    if unknown:
        raise CovarianceError(f"{what}: {_name(names, unknown[0])} has no prior variance (sigma 0)")
    dead = np.flatnonzero(~live)
    if len(dead) and np.any(p[dead] != 0.0):
        i = int(dead[np.argmax(np.any(p[dead] != 0.0, axis=1))])
        raise CovarianceError(f"{what}: {_name(names, i)} has zero variance but non-zero covariances")
    sd = np.sqrt(d[live])
    corr = p[np.ix_(live, live)] / np.outer(sd, sd)
    if corr.size:
        try:  # corr + tol I positive definite <=> every eigenvalue of corr > -tol (Cholesky is cheaper)
            np.linalg.cholesky(corr + tol * np.eye(len(corr)))
        except np.linalg.LinAlgError:
            lam = np.linalg.eigvalsh(corr)
            raise CovarianceError(
                f"{what} is not positive semi-definite: correlation-matrix eigenvalue {lam[0]:.3e}") from None
    return p


def _positive_definite(p: np.ndarray, tol: float) -> np.ndarray | None:
    """The symmetrised p when it is finite, symmetric, every variance is > 0 and its correlation
    matrix + tol I has a Cholesky factor; None when any of that fails (check_covariance says why)."""
    d = p.diagonal()  # the guard runs at every step of a covariance: ndarray methods, not np.* wrappers
    if not p.size or not (d > 0.0).all() or not np.isfinite(p).all():
        return None
    if np.abs(p - p.T).max() > 1e-8 * float(np.abs(p).max()):
        return None
    sd = np.sqrt(d)
    p = 0.5 * (p + p.T)
    corr = p / (sd[:, None] * sd[None, :])  # np.outer's product
    corr.flat[::len(d) + 1] += tol  # + tol I
    try:
        np.linalg.cholesky(corr)
    except np.linalg.LinAlgError:
        return None
    return p


@dataclass(frozen=True)
class SqrtCovariance:
    """A covariance (or second moment) held as a lower-triangular factor: P = S S^T."""

    s: np.ndarray

    @classmethod
    def from_matrix(cls, p: np.ndarray, names: Sequence[str] | None = None) -> SqrtCovariance:
        """Cholesky factor of `p` over its non-zero variances (zero rows stay zero); a singular but
        positive semi-definite `p` falls back to its eigen-decomposition."""
        p = check_covariance(p, names)
        if p.shape == (1, 1):  # one scalar measurement's noise, the common case
            return cls(np.sqrt(p))
        live = np.diag(p) > 0.0
        s = np.zeros_like(p)
        sub = p[np.ix_(live, live)]
        try:
            s[np.ix_(live, live)] = np.linalg.cholesky(sub)
        except np.linalg.LinAlgError:
            lam, vec = np.linalg.eigh(sub)
            s[np.ix_(live, live)] = _triangular(vec * np.sqrt(np.clip(lam, 0.0, None)))
        return cls(s)

    @property
    def matrix(self) -> np.ndarray:
        return symmetrize(self.s @ self.s.T)

    @property
    def variances(self) -> np.ndarray:
        return np.einsum("ij,ij->i", self.s, self.s)


def _triangular(g: np.ndarray) -> np.ndarray:
    """Lower-triangular S with S S^T = G G^T (QR of G^T; positive diagonal)."""
    r = np.linalg.qr(g.T, mode="r")
    if r.shape[0] < g.shape[0]:
        r = np.vstack((r, np.zeros((g.shape[0] - r.shape[0], r.shape[1]))))
    sign = np.where(np.diag(r) < 0.0, -1.0, 1.0)
    return (sign[:, None] * r).T


def _check_factor(s: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(s)):
        raise CovarianceError(f"{what} factor is not finite")


Covariance = np.ndarray | SqrtCovariance


def dynamic_noise(k: Sequence[float], dt: float) -> np.ndarray:
    """STEAP (5.23), DYNO: Q = diag(K1 dt^4/4, K2 dt^4/4, K3 dt^4/4, K1 dt^2, K2 dt^2, K3 dt^2), K_i the
    variances of an unmodelled acceleration (km^2/s^4), dt = t_k+1 - t_k (s). The position-velocity terms
    K_i dt^3/2 of a constant random acceleration are left out, as STEAP does."""
    k = np.asarray(k, dtype=float).reshape(3)
    if np.any(k < 0.0) or not np.all(np.isfinite(k)):
        raise ValueError(f"dynamic-noise variances must be finite and >= 0, got {k}")
    return np.diag(np.concatenate((0.25 * k * dt**4, k * dt**2)))


# ---- time update (5.6)-(5.12), (8.35)-(8.43); GAIN2 (1)-(3) ------------------------------------------


def predict(p: Covariance, phi_a: np.ndarray, q_a: np.ndarray | None = None) -> Covariance:
    """P^- = Phi_A P^+ Phi_A^T + Q_A. Its blocks are STEAP (5.6)-(5.12) (assumed), (8.35)-(8.43) (actual
    second moments, with Theta_w), and, on the [x, x_s] layout, GAIN2 (1)-(3). Also a prediction event
    (PRED): propagation with no data."""
    phi_a = np.asarray(phi_a, dtype=float)
    if isinstance(p, SqrtCovariance):
        g = phi_a @ p.s
        if q_a is not None:
            g = np.hstack((g, SqrtCovariance.from_matrix(q_a).s))
        out = SqrtCovariance(_triangular(g))
        _check_factor(out.s, "the predicted covariance")
        return out
    out = phi_a @ np.asarray(p, dtype=float) @ phi_a.T
    out = out if q_a is None else out + check_covariance(q_a, what="the dynamic noise Q")
    return check_covariance(symmetrize(out), what="the predicted covariance")


def predict_mean(m: np.ndarray, phi_a: np.ndarray) -> np.ndarray:
    """E[x_A]^- = Phi_A E[x_A]^+: the error means (8.23)-(8.24) (MEAN (6)-(7)) for the error vector with
    u, v, w entries -u_0, -v_0, -w_0, and the actual deviation means (8.63) for [x', x_s', u', v', w']."""
    return np.asarray(phi_a, dtype=float) @ np.asarray(m, dtype=float)


# ---- measurement: A..F, J, gains, update -------------------------------------------------------------


def _projections(p: Covariance, h_a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P H_A^T, H_A P H_A^T). The blocks of P H_A^T are A, B, D, E, F of (5.13), (8.46)-(8.52)."""
    if isinstance(p, SqrtCovariance):
        hs = h_a @ p.s
        return p.s @ hs.T, hs @ hs.T
    pht = np.asarray(p, dtype=float) @ h_a.T
    return pht, h_a @ pht


def _solve_innovation(j: np.ndarray, pht: np.ndarray) -> np.ndarray:
    """P H^T J^-1, or SingularInnovationError if J is singular to working precision."""
    if j.shape == (1, 1) and math.isfinite(j[0, 0]) and j[0, 0] > 0.0:  # one scalar measurement:
        inv = 1.0 / math.sqrt(float(j[0, 0]))  # J = L L^T, L = sqrt(J); the two triangular solves of
        return (pht * inv) * inv  # cho_solve, as LAPACK/OpenBLAS do them (times 1/L), bit for bit
    j = symmetrize(j)
    if not np.all(np.isfinite(j)):
        raise SingularInnovationError("the innovation covariance J = H P H^T + R is not finite")
    lam = np.linalg.eigvalsh(j)
    if not lam[0] > 100.0 * len(j) * np.finfo(float).eps * max(lam[-1], 0.0):
        raise SingularInnovationError(
            f"the innovation covariance J = H P H^T + R is singular (eigenvalues {lam[0]:.3e} to "
            f"{lam[-1]:.3e}): a noise-free measurement of a direction with no uncertainty, or repeated "
            "noise-free measurements")
    import scipy.linalg  # lazily: mis run of a nominal scenario never needs it

    return scipy.linalg.cho_solve(scipy.linalg.cho_factor(j, lower=True), pht.T).T


def _noise(r: np.ndarray) -> np.ndarray:
    """R, checked: a measurement sigma < 0 (or a non-covariance R) is reported, sigma = 0 is allowed."""
    return check_covariance(np.atleast_2d(np.asarray(r, dtype=float)), what="the measurement noise R")


def innovation_covariance(p: Covariance, h_a: np.ndarray, r: np.ndarray) -> np.ndarray:
    """J = H A + M B + G D + L E + N F + R = H_A P H_A^T + R, (5.13), (8.45)."""
    h_a = np.atleast_2d(np.asarray(h_a, dtype=float))
    return symmetrize(_projections(p, h_a)[1] + _noise(r))


def kalman_gain(p: Covariance, h_a: np.ndarray, r: np.ndarray, layout: Layout) -> np.ndarray:
    """K_A = [K; S; 0; 0; 0] with K = A J^-1, S = B J^-1 (5.14)-(5.15), GAIN1: the Kalman gain of [x, x_s];
    with consider parameters in `layout` it is the Schmidt-Kalman gain (J includes their G D + L E)."""
    h_a = np.atleast_2d(np.asarray(h_a, dtype=float))
    pht, hph = _projections(p, h_a)
    gain = _solve_innovation(hph + _noise(r), pht)
    gain[layout.estimated.stop:] = 0.0
    return gain


def wls_consider_gain(p_gain: Covariance, h_a: np.ndarray, r: np.ndarray,
                      layout: Layout) -> tuple[np.ndarray, Covariance]:
    """STEAP GAIN2, the "equivalent recursive WLS consider filter": gains from a separate covariance of
    [x, x_s] only, `p_gain`, which the caller propagates as ``predict(p_gain, phi_a[e, e], q_a[e, e])``
    with e = ``layout.estimated`` (GAIN2 (1)-(3)): A = P H^T + C M^T, B = P_s M^T + C^T H^T,
    J = H A + M B + R, K = A J^-1, S = B J^-1 (4)-(8). Returns K_A padded with zero consider rows and
    `p_gain` updated ((9)-(11), here in Joseph form). The consider covariance itself is carried by
    ``joseph_update`` of the full augmented covariance with this gain (§8)."""
    h_a = np.atleast_2d(np.asarray(h_a, dtype=float))
    est = layout.estimated
    h_e = h_a[:, est]
    k_e = kalman_gain(p_gain, h_e, r, layout.without_consider())
    k_a = np.zeros((layout.n, h_a.shape[0]))
    k_a[est] = k_e
    return k_a, joseph_update(p_gain, h_e, r, k_e)


def joseph_update(p: Covariance, h_a: np.ndarray, r: np.ndarray, k_a: np.ndarray) -> Covariance:
    """P^+ = (I - K_A H_A) P^- (I - K_A H_A)^T + K_A R K_A^T for an arbitrary gain K_A.

    Expanded it is P^- - K_A (P H_A^T)^T - (P H_A^T) K_A^T + K_A J K_A^T, whose blocks are (8.53)-(8.61)
    (GNAVM (19)-(27), NAVM's update): the error covariance of any linear filter. With the filter's gain
    and the actual R it is the update of the actual second moments; with the Schmidt gain it is (5.16)-(5.22).
    """
    h_a = np.atleast_2d(np.asarray(h_a, dtype=float))
    k_a = np.atleast_2d(np.asarray(k_a, dtype=float))
    r = _noise(r)
    if isinstance(p, SqrtCovariance):
        g = np.hstack((p.s - k_a @ (h_a @ p.s), k_a @ SqrtCovariance.from_matrix(r).s))
        out = SqrtCovariance(_triangular(g))
        _check_factor(out.s, "the updated covariance")
        return out
    m = np.eye(len(k_a)) - k_a @ h_a
    out = m @ np.asarray(p, dtype=float) @ m.T + k_a @ r @ k_a.T
    return check_covariance(symmetrize(out), what="the updated covariance")


def update_mean(m: np.ndarray, h_a: np.ndarray, k_a: np.ndarray) -> np.ndarray:
    """E[e]^+ = E[e]^- + K_A E[eps] with E[eps] = -H_A E[e]^- (8.29)-(8.31), MEAN (8)-(10)."""
    m = np.asarray(m, dtype=float)
    return m - np.atleast_2d(k_a) @ (np.atleast_2d(h_a) @ m)


def second_moment(cov: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """E[e e^T] = cov + mean mean^T (8.32): ch. 8 carries second moments, not covariances."""
    mean = np.asarray(mean, dtype=float)
    return np.asarray(cov, dtype=float) + np.outer(mean, mean)


