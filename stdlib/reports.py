"""Covariance reports: principal axes and hyperellipsoids (STEAP HYELS; eigenvector events, §5.6)
and the B-plane covariance of a prediction event (PRED, BEPS: sigma B.T, B.R, LTOF, C3, SMAA, SMIA, theta).

Units follow the covariance: km, km/s, s, km^2/s^2 (C3). Angles in the returned records are degrees where
named `_deg`, else radians.

Ellipse orientation convention: theta is the angle of the major axis measured from the first axis toward
the second (in the B-plane from T toward R, so positive toward +R, which points "south"), in (-90, 90]
degrees. STEAP's BEPS/BPLANE have no analysis section (steap-overview §14 item 23), so this convention is
ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mis.stdlib.bplane import bplane_jacobian
from mis.stdlib.estimation import check_covariance


@dataclass(frozen=True)
class Ellipse:
    """1-sigma ellipse of a 2x2 covariance: semi-major and semi-minor axes and the major-axis angle."""

    smaa: float
    smia: float
    theta_deg: float  # from the first axis toward the second, (-90, 90]


def ellipse(cov2: np.ndarray) -> Ellipse:
    """Closed form: lambda = (a + b)/2 +- sqrt(((a - b)/2)^2 + c^2), theta = atan2(2c, a - b) / 2."""
    (a, c), (_, b) = np.asarray(cov2, dtype=float)
    mid, half = 0.5 * (a + b), math.hypot(0.5 * (a - b), c)
    theta = 0.5 * math.degrees(math.atan2(2.0 * c, a - b))
    return Ellipse(math.sqrt(mid + half), math.sqrt(max(mid - half, 0.0)), 90.0 if theta == -90.0 else theta)


@dataclass(frozen=True)
class Ellipsoid:
    """Principal axes of a 3x3 covariance (HYELS): axes are unit columns, major first, right-handed;
    sigma are the 1-sigma semi-axes; projections are the 1-sigma shadows on the xy, yz, zx planes."""

    eigenvalues: np.ndarray
    axes: np.ndarray
    sigma: np.ndarray
    projections: dict[str, Ellipse]

    def semi_axes(self, k: float = 3.0) -> np.ndarray:
        """Semi-axes of the k-sigma ellipsoid x^T P^-1 x = k^2."""
        return k * self.sigma


def principal_axes(p3: np.ndarray) -> Ellipsoid:
    """Eigen-decomposition of a 3x3 position or velocity block and its hyperellipsoid (HYELS).

    STEAP diagonalises by Jacobi rotations (JACOBI); LAPACK's symmetric solver (numpy.linalg.eigh) gives
    the same eigenvalues and, for distinct ones, the same axes up to sign, which the convention below fixes:
    major axis first, each axis signed so that its largest component is positive, and the third the cross
    product of the first two. The projection of the ellipsoid on a coordinate plane is the ellipse of the
    2x2 marginal.
    """
    p3 = check_covariance(p3, what="the 3x3 block")
    lam, vec = np.linalg.eigh(p3)
    lam, vec = lam[::-1], vec[:, ::-1]  # eigh answers ascending; the report is major axis first
    for k in range(2):
        vec[:, k] *= math.copysign(1.0, vec[np.argmax(np.abs(vec[:, k])), k])
    vec[:, 2] = np.cross(vec[:, 0], vec[:, 1])
    lam = np.clip(lam, 0.0, None)
    planes = {"xy": (0, 1), "yz": (1, 2), "zx": (2, 0)}
    proj = {name: ellipse(p3[np.ix_(ij, ij)]) for name, ij in planes.items()}
    return Ellipsoid(lam, vec, np.sqrt(lam), proj)


def eigen_report(p: np.ndarray) -> tuple[Ellipsoid, Ellipsoid]:
    """Eigenvector event (§5.6): principal axes of the position and velocity 3x3 partitions of P."""
    p = np.asarray(p, dtype=float)
    return principal_axes(p[:3, :3]), principal_axes(p[3:6, 3:6])


@dataclass(frozen=True)
class BPlaneCovariance:
    """B-plane statistics of a prediction event (values, their 4x4 covariance and the 1-sigma ellipse)."""

    b_dot_t: float
    b_dot_r: float
    ltof: float
    c3: float
    covariance: np.ndarray  # of (B.T, B.R, LTOF, C3)
    sigma_b_dot_t: float
    sigma_b_dot_r: float
    rho_bt_br: float
    smaa: float
    smia: float
    theta_deg: float  # major axis from T toward R, (-90, 90]
    sigma_ltof: float
    sigma_c3: float


def bplane_covariance(x_rel: np.ndarray, mu: float, pole: np.ndarray,
                      p_state: np.ndarray) -> BPlaneCovariance:
    """Map the [r, v] covariance (the leading 6x6 of `p_state`; `x_rel` relative to the body, `pole` in
    the same axes) to the B-plane: C = J P J^T with J the analytic 4x6 Jacobian of (B.T, B.R, LTOF, C3)
    (bplane.bplane_jacobian), then SMAA = sqrt(lambda_max), SMIA = sqrt(lambda_min) of the (B.T, B.R)
    block and its orientation (§5.6; PRED, BEPS)."""
    values, jac = bplane_jacobian(x_rel, mu, pole)
    cov = check_covariance(jac @ np.asarray(p_state, dtype=float)[:6, :6] @ jac.T,
                           ("B.T", "B.R", "LTOF", "C3"), "the B-plane covariance")
    sigma = np.sqrt(np.diag(cov))
    rho = cov[0, 1] / (sigma[0] * sigma[1]) if sigma[0] * sigma[1] > 0.0 else 0.0
    ell = ellipse(cov[:2, :2])
    return BPlaneCovariance(*map(float, values), cov, float(sigma[0]), float(sigma[1]), float(rho),
                            ell.smaa, ell.smia, ell.theta_deg, float(sigma[2]), float(sigma[3]))
