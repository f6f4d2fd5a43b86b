"""Maneuver execution errors: STEAP QCOMP, sampled execution errors, MAESTRO's midcourse model.

References: steap-overview.md §6 ("Execution error model", (7.4)-(7.5), (7.18)-(7.23) and the
verified QCOMP closed form); steap-subroutines.md §13.6 (QCOMP), §13.7 (GQCOMP); raeb-maestro.md
§1.4 (the Monte Carlo execution-error model, programmed pointing form).

Units: dv in km/s, the proportional error k is a fraction, the resolution error s in km/s and the
pointing errors in rad.

STEAP's four independent sources (7.18): proportional k along dv (scaling with |dv|), resolution s
along dv (fixed size, the tail-off), and two pointing angles: d_alpha measured in a plane parallel
to the reference plane (the ecliptic in STEAP; here the plane normal to a given `pole`) and
d_beta perpendicular to both. With rho = |dv| and u = |K x dv| (7.22) the error is linear in
p = (k, s, d_alpha, d_beta):

    d_dv = G p,  G = [dv, dv/rho, g_alpha, g_beta],
    g_alpha = -(rho/u) K x dv,   g_beta = ((K . dv) dv - rho^2 K)/u,

which is (7.19)-(7.21) written for any pole (for K = z: g_alpha = (rho/u)(dv_y, -dv_x, 0) and
g_beta = (dv_x dv_z, dv_y dv_z, -u^2)/u, exactly (7.21)). Both pointing directions have length rho
and are normal to dv and to each other. The model is undefined when dv lies along the pole
(u = 0; QCOMP fails there too) and for dv = 0.

* `qcomp`: the closed-form covariance Q~ (7.23) with the digest's verified QCOMP formulas, in the
  pole frame; equal to G diag(sigma^2) G^T.
* `expected_qcomp`: E[QCOMP(dv)] over a random correction dv ~ N(mean, cov), what a statistical
  midcourse's Q~ is (STEAP's QCOMP at the single vector E[dV] understates it).
* `sample_execution_errors`: actual sources drawn from a numpy Generator, each normal or uniform
  with the given sigma (uniform on [-sqrt 3 sigma, sqrt 3 sigma]; MAESTRO's resolution error is
  uniform, 0.0001 km/s x U[-1/2, 1/2], i.e. sigma = 1e-4/sqrt 12 km/s).
* `ExecutionErrorModel.maestro`: MAESTRO's midcourse model (raeb-maestro §1.4) as the four
  sources (its programmed pointing form, applied exactly, is the truth of tests/stdlib/test_execution.py).
  GQCOMP (steap-subroutines §13.7) is G E[p p^T] G^T; the generalized mode uses zero-mean sources,
  where it is QCOMP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DISTRIBUTIONS = ("normal", "uniform")
MAESTRO_RESOLUTION = 1e-4  # km/s: MAESTRO's resolution step, eps_v = ... + 0.0001 u, u ~ U[-1/2, 1/2]
_Z = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class ExecutionErrorModel:
    """One-sigma values of STEAP's four sources and the distribution each is sampled from.

    sigma_k: proportional (fraction of |dv|); sigma_s: resolution (km/s); sigma_alpha,
    sigma_beta: pointing (rad). distributions: 'normal' or 'uniform' for (k, s, alpha, beta);
    pole: the reference-plane pole K of the pointing angles, in the frame of dv (STEAP: the
    ecliptic pole; default the frame's z axis).
    """

    sigma_k: float = 0.0
    sigma_s: float = 0.0
    sigma_alpha: float = 0.0
    sigma_beta: float = 0.0
    distributions: tuple[str, str, str, str] = ("normal", "normal", "normal", "normal")
    pole: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if min(self.sigmas) < 0.0 or not all(math.isfinite(s) for s in self.sigmas):
            raise ValueError(f"execution-error sigmas must be finite and >= 0, got {self.sigmas}")
        if len(self.distributions) != 4 or any(d not in DISTRIBUTIONS for d in self.distributions):
            raise ValueError(f"distributions must be four of {DISTRIBUTIONS}, got {self.distributions}")

    @property
    def sigmas(self) -> np.ndarray:
        return np.array([self.sigma_k, self.sigma_s, self.sigma_alpha, self.sigma_beta], dtype=float)

    @classmethod
    def maestro(cls, sigma_proportional: float, sigma_attitude: float,
                resolution: float = MAESTRO_RESOLUTION, pole=(0.0, 0.0, 1.0)) -> ExecutionErrorModel:
        """MAESTRO's midcourse model (raeb-maestro §1.4): normal proportional error, uniform
        resolution error of step `resolution` (sigma = step/sqrt 12), the same normal sigma on both
        pointing axes (Table 3.1: SIGDVM = 0.01, SIGATM = 0.5 deg)."""
        return cls(sigma_proportional, resolution / math.sqrt(12.0), sigma_attitude, sigma_attitude,
                   ("normal", "uniform", "normal", "normal"), tuple(float(c) for c in pole))


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError(f"{what} has no direction")
    return v / n


def sensitivity(dv, pole=_Z) -> np.ndarray:
    """G (3x4): d_dv = G (k, s, d_alpha, d_beta) per (7.19)-(7.21) for the pole K (module docstring)."""
    dv = np.asarray(dv, dtype=float).reshape(3)
    k = _unit(np.asarray(pole, dtype=float), "the pole")
    rho = float(np.linalg.norm(dv))
    k_cross = np.cross(k, dv)
    u = float(np.linalg.norm(k_cross))
    if rho == 0.0:
        raise ValueError("no execution-error model for a zero dv (QCOMP divides by |dv|)")
    if u <= 1e-12 * rho:
        raise ValueError("dv lies along the pole: the pointing angles of (7.19)-(7.20) are undefined")
    g_alpha = -(rho / u) * k_cross
    g_beta = (float(k @ dv) * dv - rho * rho * k) / u
    return np.column_stack([dv, dv / rho, g_alpha, g_beta])


def _pole_frame(pole) -> np.ndarray:
    """Rows of a right-handed orthonormal frame whose third axis is the unit pole."""
    k = _unit(np.asarray(pole, dtype=float), "the pole")
    seed = np.array([1.0, 0.0, 0.0]) if abs(k[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = _unit(seed - (seed @ k) * k, "the pole frame")
    return np.array([e1, np.cross(k, e1), k])


def qcomp(dv, model: ExecutionErrorModel) -> np.ndarray:
    """Q~ (7.23): STEAP QCOMP's closed form (steap-overview §6, [verified] against (7.21)), with
    mu^2 = dv_x^2 + dv_y^2 and rho^2 = mu^2 + dv_z^2 in the frame whose z axis is the model's pole,
    rotated back to the frame of dv."""
    dv = np.asarray(dv, dtype=float).reshape(3)
    rot = _pole_frame(model.pole)
    x, y, z = rot @ dv
    mu2 = x * x + y * y
    rho2 = mu2 + z * z
    if rho2 == 0.0 or mu2 <= 1e-24 * rho2:
        raise ValueError("QCOMP is undefined for a zero dv or a dv along the pole")
    sk2, ss2, sa2, sb2 = model.sigmas**2
    along = sk2 + ss2 / rho2
    q = np.empty((3, 3))
    q[0, 0] = x * x * along + y * y * rho2 * sa2 / mu2 + x * x * z * z * sb2 / mu2
    q[0, 1] = x * y * (along - rho2 * sa2 / mu2 + z * z * sb2 / mu2)
    q[0, 2] = x * z * (along - sb2)
    q[1, 1] = y * y * along + x * x * rho2 * sa2 / mu2 + y * y * z * z * sb2 / mu2
    q[1, 2] = y * z * (along - sb2)
    q[2, 2] = z * z * along + mu2 * sb2
    q[1, 0], q[2, 0], q[2, 1] = q[0, 1], q[0, 2], q[1, 2]
    return rot.T @ q @ rot


QUADRATURE_POINTS = 10  # Gauss-Hermite points per axis of expected_qcomp (10^3 nodes)


def _qcomp_nodes(d: np.ndarray, model: ExecutionErrorModel) -> tuple[np.ndarray, np.ndarray]:
    """QCOMP's closed form at many dv (rows of d, already in the pole frame): (Q (n, 3, 3), usable (n,)),
    a node being unusable where QCOMP is undefined (a zero dv or a dv along the pole)."""
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    mu2 = x * x + y * y
    rho2 = mu2 + z * z
    ok = (rho2 > 0.0) & (mu2 > 1e-24 * rho2)
    mu2 = np.where(ok, mu2, 1.0)
    rho2 = np.where(ok, rho2, 1.0)
    sk2, ss2, sa2, sb2 = model.sigmas**2
    along = sk2 + ss2 / rho2
    q = np.empty((d.shape[0], 3, 3))
    q[:, 0, 0] = x * x * along + y * y * rho2 * sa2 / mu2 + x * x * z * z * sb2 / mu2
    q[:, 0, 1] = x * y * (along - rho2 * sa2 / mu2 + z * z * sb2 / mu2)
    q[:, 0, 2] = x * z * (along - sb2)
    q[:, 1, 1] = y * y * along + x * x * rho2 * sa2 / mu2 + y * y * z * z * sb2 / mu2
    q[:, 1, 2] = y * z * (along - sb2)
    q[:, 2, 2] = z * z * along + mu2 * sb2
    q[:, 1, 0], q[:, 2, 0], q[:, 2, 1] = q[:, 0, 1], q[:, 0, 2], q[:, 1, 2]
    return q, ok


def expected_qcomp(mean, cov, model: ExecutionErrorModel, points: int = QUADRATURE_POINTS) -> np.ndarray:
    """Q~ = E[QCOMP(dv)] over the correction dv ~ N(mean, cov): the execution-error covariance of a
    correction that is itself random (ERRAN's statistical dV, covariance S (7.46), plus the
    non-statistical dV_UP as the mean), by Gauss-Hermite quadrature over N(mean, cov).

    STEAP sizes Q~ by QCOMP at the one vector "E[dV]" = rho alpha (7.47), rho = E|dV| (7.49), which
    understates every source that grows with |dV|: the proportional error's E[k^2 dv dv^T] =
    sigma_k^2 (cov + mean mean^T) has the trace sigma_k^2 E|dV|^2, not sigma_k^2 (E|dV|)^2, and the
    pointing errors (sigma_alpha = sigma_beta) give sigma^2 (E|dV|^2 I - E[dv dv^T]); both are
    polynomials of degree 2 in dv, which the quadrature integrates exactly. The resolution error's
    sigma_s^2 E[dv dv^T / |dv|^2] (and unequal pointing sigmas) are not polynomials; 10 points per
    axis take them to well under 1 % (tests/stdlib/test_execution.py against sampled errors).
    A degenerate cov (a rank-deficient S) is integrated over its support. ValueError where QCOMP is
    undefined at every node (dv = 0, or dv along the pole)."""
    m = np.asarray(mean, dtype=float).reshape(3)
    c = 0.5 * (np.asarray(cov, dtype=float).reshape(3, 3) + np.asarray(cov, dtype=float).reshape(3, 3).T)
    lam, vec = np.linalg.eigh(c)
    root = vec * np.sqrt(np.clip(lam, 0.0, None))
    if not np.any(root):
        return qcomp(m, model)
    z, w = np.polynomial.hermite_e.hermegauss(points)  # probabilists': weight exp(-z^2/2)
    w = w / w.sum()
    grid = np.stack(np.meshgrid(z, z, z, indexing="ij"), axis=-1).reshape(-1, 3)
    weight = np.prod(np.stack(np.meshgrid(w, w, w, indexing="ij"), axis=-1).reshape(-1, 3), axis=1)
    rot = _pole_frame(model.pole)
    d = (m + grid @ root.T) @ rot.T
    q, ok = _qcomp_nodes(d, model)
    if not np.any(ok):
        raise ValueError("QCOMP is undefined for a zero dv or a dv along the pole")
    weight = np.where(ok, weight, 0.0)
    q_mean = np.einsum("n,nij->ij", weight / weight.sum(), q)
    return rot.T @ q_mean @ rot


def sample_sources(model: ExecutionErrorModel, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Actual (k, s, d_alpha, d_beta), shape (4,) or (n, 4): each source normal or uniform with
    its sigma (uniform on [-sqrt 3 sigma, sqrt 3 sigma], which has that sigma)."""
    size = (1 if n is None else int(n), 4)
    normal = rng.standard_normal(size)
    uniform = rng.uniform(-math.sqrt(3.0), math.sqrt(3.0), size)
    pick = np.array([d == "uniform" for d in model.distributions])
    out = np.where(pick, uniform, normal) * model.sigmas
    return out[0] if n is None else out


def sample_execution_errors(dv, model: ExecutionErrorModel, rng: np.random.Generator,
                            n: int | None = None) -> np.ndarray:
    """Actual execution errors d_dv (3,) or (n, 3) of the commanded dv, by (7.21) with sampled sources."""
    g = sensitivity(dv, model.pole)
    p = sample_sources(model, rng, n)
    return g @ p if n is None else p @ g.T
