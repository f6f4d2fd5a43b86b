"""Linear midcourse guidance: variation matrices, guidance matrices and their statistics (STEAP ch. 7).

References: steap-overview.md §6 ((7.1)-(7.61)), §12 (policies, PARTL), §13 (Hoffman-Young test
vectors), §14 items 12-14; steap-subroutines.md §5.3 (PARTL), §13.1-§13.3 (GUIS, GUID, VARSIM /
VARADA, GUIDM, GUISIM), §13.8 (GENGID).

States are 6-vectors [r, v] (km, km/s); deviations are taken from the targeted nominal (ERRAN) or
the most recent nominal (SIMUL, GUIS) — the caller chooses the reference by the STM it passes.

Policies (a variation matrix eta, d_tau = eta dX (7.25), and a guidance matrix Gamma, dV = Gamma dX
(7.24)):
* FTA: tau = r_CA at the nominal t_CA; eta = top three rows of Phi(t_CA, t_j) (7.26)-(7.27),
  Gamma = [-phi2^-1 phi1 | -I] (7.28)-(7.29) (GUIS prints a stray bar, steap-subroutines §18 #54).
* 3VBP: tau = (B.T, B.R, t_SI), eta by numerical differencing only (VARADA: perturb each state
  component, integrate to the SOI), Gamma = [-eta2^-1 eta1 | -I] (7.30)-(7.31).
* 2VBP: tau = (B.T, B.R), eta = M Phi(t_SI, t_j) = [A | B] with M the PARTL partials (straight-line
  asymptote; the digest's corrected dBR/dxdot, dBR/dydot, §14 item 15) or the exact analytic
  B-plane Jacobian; the minimum-norm Gamma = [-B^T (B B^T)^-1 A | -B^T (B B^T)^-1 B] (7.37).
All three are the minimum-norm dV of eta1 dr + eta2 (dv + dV) = 0 (`gamma_from_eta`).

Statistics (ERRAN): S = Gamma (P_C - P_K) Gamma^T (7.46, optimal filter (7.44)-(7.45)); the
Hoffman-Young E|dV| rho (7.49), used as printed with sqrt(5.4) (§14 item 13: ~1 % accurate), and
sigma^2 = tr S - rho^2 (7.50); the direction of "E[dV]" is the eigenvector of the largest
eigenvalue of S (7.47); W = eta P_C eta^T before and after (7.55)-(7.56); the update
P_K+ = P_K- + diag(0, Q~), P_C+ = P_K+ (7.13)-(7.16). SIMUL quantities (7.51)-(7.61). The
hat/tilde confusion of (7.6)-(7.11) (§14 item 12) is resolved as the digest does: dX is the actual
deviation, dX^ its estimate, de = dX^ - dX the estimation error.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mis.stdlib.bplane import bplane_jacobian, linear_bplane
from mis.stdlib.execution import ExecutionErrorModel, expected_qcomp
from mis.stdlib.targets import FlybyProblem

HY_CONSTANT = math.sqrt(5.4)  # (7.49) as printed (steap-overview §14 item 13)


# the target quantities each linear policy nulls, in the order of the rows of its eta (km, s)
QUANTITIES = {"fta": ("x_ca_km", "y_ca_km", "z_ca_km"), "2vbp": ("bdt_km", "bdr_km"),
              "3vbp": ("bdt_km", "bdr_km", "t_si_s")}


@dataclass(frozen=True)
class LinearPolicy:
    """A linear guidance policy: its name ('fta', '3vbp', '2vbp'), eta (m x 6) and Gamma (3 x 6)."""

    name: str
    eta: np.ndarray
    gamma: np.ndarray

    def dv(self, dx_hat) -> np.ndarray:
        """The commanded correction dV^ = Gamma dX^ (7.24)."""
        return self.gamma @ np.asarray(dx_hat, dtype=float)[:6]


def gamma_from_eta(eta) -> np.ndarray:
    """Gamma (3 x 6) for eta = [eta1 | eta2]: the minimum-norm dV with eta1 dr + eta2 (dv + dV) = 0.

    Square eta2 (FTA, 3VBP): [-eta2^-1 eta1 | -I] (7.29), (7.31). Two rows (2VBP):
    [-B^T (B B^T)^-1 A | -B^T (B B^T)^-1 B] (7.37). LinAlgError if eta2 has not full row rank.
    """
    eta = np.asarray(eta, dtype=float)
    a, b = eta[:, :3], eta[:, 3:6]
    if b.shape[0] == 3:
        return np.hstack([-np.linalg.solve(b, a), -np.eye(3)])
    if b.shape[0] != 2:
        raise ValueError(f"eta must have 2 or 3 rows, got {eta.shape}")
    gain = b.T @ np.linalg.inv(b @ b.T)  # B^T (B B^T)^-1, the right pseudo-inverse
    return np.hstack([-gain @ a, -gain @ b])


def fta_policy(phi_ca_j) -> LinearPolicy:
    """FTA from Phi(t_CA, t_j): eta = [phi1 | phi2] (7.27), Gamma = [-phi2^-1 phi1 | -I] (7.29)."""
    eta = np.asarray(phi_ca_j, dtype=float)[:3, :6]
    return LinearPolicy("fta", eta.copy(), gamma_from_eta(eta))


def two_vbp_policy(m, phi_si_j) -> LinearPolicy:
    """2VBP from the B-plane partials M (2 x 6) at the SOI and Phi(t_SI, t_j): eta = M Phi (7.34),
    the minimum-norm Gamma (7.37)."""
    eta = np.asarray(m, dtype=float)[:2, :6] @ np.asarray(phi_si_j, dtype=float)[:6, :6]
    return LinearPolicy("2vbp", eta, gamma_from_eta(eta))


def bplane_partials(x_si_rel, mu: float, pole, method: str = "partl") -> np.ndarray:
    """M (2 x 6) = d(B.T, B.R)/d(r, v) at the SOI state relative to the body: 'partl' (STEAP PARTL,
    asymptote ~ velocity, valid near the SOI) or 'exact' (the analytic Jacobian of the conic B-plane)."""
    if method == "partl":
        return linear_bplane(np.asarray(x_si_rel, dtype=float), pole)[1]
    if method == "exact":
        return bplane_jacobian(np.asarray(x_si_rel, dtype=float), mu, pole)[1][:2]
    raise ValueError(f"method must be 'partl' or 'exact', got {method!r}")


def variation_matrix(targets: Callable[[np.ndarray], np.ndarray], x, steps,
                     central: bool = True) -> np.ndarray:
    """VARADA / VARSIM: eta_j = [tau(x + dx_j e_j) - tau(x)] / dx_j for the six state components
    (steap-subroutines §13.2), or the central difference. `steps` is a scalar or six values."""
    x = np.asarray(x, dtype=float)[:6]
    h = np.broadcast_to(np.asarray(steps, dtype=float), (6,))
    base = None if central else np.asarray(targets(x), dtype=float)
    cols = []
    for j in range(6):
        e = np.zeros(6)
        e[j] = h[j]
        plus = np.asarray(targets(x + e), dtype=float)
        if central:
            cols.append((plus - np.asarray(targets(x - e), dtype=float)) / (2.0 * h[j]))
        else:
            cols.append((plus - base) / h[j])
    return np.column_stack(cols)


def soi_targets(propagator, t: float, body: str, *, max_duration: float, **problem) -> Callable:
    """tau(x) = (B.T, B.R, t_SI) of the state x at epoch t, integrated to the SOI of `body` (the
    3VBP targets of VARADA). `problem` goes to FlybyProblem (mu, soi, pole, body_state, ...)."""

    def targets(x: np.ndarray) -> np.ndarray:
        flyby = FlybyProblem(propagator, t, x, body, {"b_dot_t": 0.0, "b_dot_r": 0.0, "t_si": 0.0},
                             max_duration=max_duration, **problem)
        v = flyby.evaluate(np.zeros(3)).values
        return np.array([v["b_dot_t"], v["b_dot_r"], v["t_si"]])

    return targets


def three_vbp_policy(targets: Callable[[np.ndarray], np.ndarray], x, steps=(1.0, 1.0, 1.0, 1e-5, 1e-5, 1e-5),
                     central: bool = True) -> LinearPolicy:
    """3VBP: eta by differencing `targets` (e.g. `soi_targets`) about x (VARADA), Gamma (7.31)."""
    eta = variation_matrix(targets, x, steps, central)
    return LinearPolicy("3vbp", eta, gamma_from_eta(eta))


# ---- statistics (ERRAN) ------------------------------------------------------------------------


def dv_covariance(gamma, p_c, p_k) -> np.ndarray:
    """S = Gamma (P_C^- - P_K^-) Gamma^T (7.46), from the 6x6 state blocks (optimal filter, (7.44))."""
    g = np.asarray(gamma, dtype=float)
    d = np.asarray(p_c, dtype=float)[:6, :6] - np.asarray(p_k, dtype=float)[:6, :6]
    s = g @ d @ g.T
    return 0.5 * (s + s.T)


@dataclass(frozen=True)
class StatisticalDV:
    """ERRAN's statistical dV: rho = E|dV| by Hoffman-Young (7.49), sigma of |dV| (7.50), the unit
    direction alpha (7.47), the vector "E[dV]" = rho alpha, and the eigenvalues of S (descending)."""

    rho: float
    sigma: float
    direction: np.ndarray
    vector: np.ndarray
    eigenvalues: np.ndarray


def hoffman_young(eigenvalues) -> tuple[float, float]:
    """(rho, sigma) of (7.49)-(7.50) for the eigenvalues of S: A = sum lambda, B = sum lambda_i lambda_k,
    rho = sqrt(2A/pi) (1 + B (pi - 2)/(A^2 sqrt 5.4)), sigma^2 = A - rho^2 (floored at 0)."""
    lam = np.clip(np.asarray(eigenvalues, dtype=float), 0.0, None)
    a = float(lam.sum())
    if a == 0.0:
        return 0.0, 0.0
    b = float(lam[0] * lam[1] + lam[0] * lam[2] + lam[1] * lam[2])
    rho = math.sqrt(2.0 * a / math.pi) * (1.0 + b * (math.pi - 2.0) / (a * a * HY_CONSTANT))
    return rho, math.sqrt(max(a - rho * rho, 0.0))


def statistical_dv(s) -> StatisticalDV:
    """Hoffman-Young rho and sigma of S with the direction of its largest eigenvalue (7.47)-(7.50)."""
    lam, vec = np.linalg.eigh(0.5 * (np.asarray(s, dtype=float) + np.asarray(s, dtype=float).T))
    lam, vec = lam[::-1], vec[:, ::-1]
    rho, sigma = hoffman_young(lam)
    alpha = vec[:, 0] * (1.0 if vec[np.argmax(np.abs(vec[:, 0])), 0] >= 0.0 else -1.0)  # a fixed sign
    return StatisticalDV(rho, sigma, alpha, rho * alpha, np.clip(lam, 0.0, None))


def target_covariance(eta, p_c) -> np.ndarray:
    """W = eta P_C eta^T ((7.55) with P_C^-, (7.56) with P_C^+)."""
    e = np.asarray(eta, dtype=float)
    w = e @ np.asarray(p_c, dtype=float)[:6, :6] @ e.T
    return 0.5 * (w + w.T)


def guidance_update(p_k, q_tilde) -> tuple[np.ndarray, np.ndarray]:
    """(P_K^+, P_C^+) after an impulsive correction: P_K^+ = P_K^- + diag(0_3, Q~) (7.13) (GUIDM's
    printed "blockdiag(0, 1, Q)" has a stray 1, steap-subroutines §18 #55) and P_C^+ = P_K^+ (7.16).
    P_K may be augmented (n >= 6): Q~ enters the velocity block only."""
    p = np.array(p_k, dtype=float)
    p[3:6, 3:6] += np.asarray(q_tilde, dtype=float)
    return p, p.copy()


@dataclass(frozen=True)
class ErranGuidance:
    """The ERRAN columns of the summary table (steap-overview §6): t_j^-: W^-; t_j: Gamma, S, the
    statistical dV and Q~ (sized from the statistical plus the non-statistical dV_UP); t_j^+: P_K^+,
    P_C^+, W^+. `dv_update` is the change of the targeted nominal (7.17)."""

    policy: LinearPolicy
    s: np.ndarray
    statistical: StatisticalDV
    dv_update: np.ndarray
    q_tilde: np.ndarray
    p_k: np.ndarray
    p_c: np.ndarray
    w_minus: np.ndarray
    w_plus: np.ndarray


def erran_guidance(policy: LinearPolicy, p_k, p_c, execution: ExecutionErrorModel | None = None,
                   dv_update=None) -> ErranGuidance:
    """One ERRAN midcourse event (GUIDM): S, the statistical dV, Q~ = E[QCOMP(dV)] over the correction
    dV ~ N(dV_UP, S) (execution.expected_qcomp; zero without an execution model, as at injection), the
    P_K/P_C update and W before and after. STEAP takes QCOMP at the single vector E[dV] + dV_UP, which
    sizes the proportional and pointing errors by (E|dV|)^2 where they grow with E|dV|^2 (on RAE-B's
    mc1, E|dV| = 5.95 m/s and sigma = 4.49 m/s: 1.57x in variance)."""
    s = dv_covariance(policy.gamma, p_c, p_k)
    stat = statistical_dv(s)
    dv_up = np.zeros(3) if dv_update is None else np.asarray(dv_update, dtype=float)
    if execution is None or not (np.any(dv_up) or np.any(s)):
        q = np.zeros((3, 3))
    else:
        q = expected_qcomp(dv_up, s, execution)
    p_k_plus, p_c_plus = guidance_update(p_k, q)
    return ErranGuidance(policy, s, stat, dv_up, q, p_k_plus, p_c_plus, target_covariance(policy.eta, p_c),
                         target_covariance(policy.eta, p_c_plus))


def generalized_knowledge_update(p_k, mean_error, mean_ddv, moment_ddv) -> tuple[np.ndarray, np.ndarray]:
    """GENGID (14), (16) for the actual (generalized-mode) statistics: with A = [0 | I]^T,
    E[x~+] = E[x~-] - A E[d_dv] and P'_K^+ = P'_K^- + A Q~' A^T - A E[d_dv] E[x~-]^T - E[x~-] E[d_dv]^T A^T,
    Q~' the second moment of the execution error (execution.qcomp for zero-mean sources). Returns
    (P'_K^+, E[x~+])."""
    p = np.array(p_k, dtype=float)
    m = np.asarray(mean_error, dtype=float).copy()
    a_e = np.zeros(p.shape[0])
    a_e[3:6] = np.asarray(mean_ddv, dtype=float)
    p[3:6, 3:6] += np.asarray(moment_ddv, dtype=float)
    p -= np.outer(a_e, m) + np.outer(m, a_e)
    return p, m - a_e


# ---- SIMUL -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SimulGuidance:
    """SIMUL quantities at a guidance event (summary table): the commanded dV^ = Gamma dX^ (7.24),
    the execution error d_dV and actual dV = dV^ + d_dV (7.4), the perfect dV = Gamma dX (7.51), the
    navigation-induced error dV_e = perfect - commanded = -Gamma de (7.52)-(7.53), the actual
    deviation after the event dX^+ = -de^- + [0; d_dV] (7.11), (7.58), and the target errors
    eps_nav = -eta de^- (7.60), eps_ex = eta [0; d_dV] (7.61), eps_tot = eta dX^+ (7.57)."""

    dv_commanded: np.ndarray
    ddv: np.ndarray
    dv_actual: np.ndarray
    dv_perfect: np.ndarray
    dv_nav_error: np.ndarray
    dx_plus: np.ndarray
    eps_nav: np.ndarray
    eps_ex: np.ndarray
    eps_tot: np.ndarray


def simul_guidance(policy: LinearPolicy, dx_actual, dx_estimate, ddv) -> SimulGuidance:
    """SIMUL's linear guidance event for the actual deviation dX^-, its estimate dX^- and the actual
    execution error d_dV (e.g. execution.sample_execution_errors of the commanded dV)."""
    dx = np.asarray(dx_actual, dtype=float)[:6]
    de = np.asarray(dx_estimate, dtype=float)[:6] - dx  # (7.9)
    ddv = np.asarray(ddv, dtype=float).reshape(3)
    commanded = policy.gamma @ (dx + de)
    perfect = policy.gamma @ dx
    kick = np.concatenate([np.zeros(3), ddv])
    dx_plus = -de + kick
    return SimulGuidance(commanded, ddv, commanded + ddv, perfect, perfect - commanded, dx_plus,
                         -policy.eta @ de, policy.eta @ kick, policy.eta @ dx_plus)
