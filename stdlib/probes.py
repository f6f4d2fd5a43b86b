"""Miniprobe release and entry-site targeting: STEAP MINIQ, DIMPCP, IMPCT, TPRTRG and GAUSLS.

References: steap-overview.md §8 (ch. 9: (9.1)-(9.10), MINIQ, TPRTRG), §13 (C1 = 10,000, C2 = 1,
eps = 1, perturbation 1e-5); steap-subroutines.md §5.4 (DIMPCP), §5.5 (IMPCT), §14.2-§14.4 (MINIQ,
TPRTRG, TPPROP).

Frames: states are relative to the propagator's centre in its inertial axes; the spin axis
(RA alpha_H, Dec delta_H) is measured in those axes (STEAP: ecliptic), so u = H x z/|H x z| =
(sin a, -cos a, 0) and v = H x u = (sin d cos a, sin d sin a, -cos d) (MINIQ (13)-(14)). The entry
sites (dec, ra) are in a planetocentric frame given by the rotation `site_frame` (inertial ->
site frame; STEAP IPCS: the planet's equator or the subsolar frame), DIMPCP's L and IMPCT's C.

* `miniprobe_dv` (MINIQ (2)): dV^i = l w {cos[phi + (i-1) 2pi/3] u + sin[...] v}, i = 1, 2, 3: the
  three release velocities, 120 deg apart about the spin axis (TPPROP's printed roll recursion
  (5)-(6) is not a rotation; MINIQ's spacing is used).
* `desired_b_from_site` (DIMPCP): the (B.T, B.R) whose conic hits the site direction at the
  entry radius before periapsis, B = [r sin f + sqrt(r^2 sin^2 f - 4 a r (1 + cos f))]/2 (24) from
  the corrected (22), direction (rho - S cos f)/sin f (32); an untargetable direction (closer to
  S than theta_S, cos theta_S = 1/e) is moved to the nearest targetable one (4)-(13), with e that
  of the current approach (DIMPCP does not say where its e comes from).
* `impact_site` (IMPCT (4)-(9), with cos th_I = (p/r_I - 1)/e, steap-overview §14 item 18).
* `MiniprobeProblem` / `target_miniprobes` (TPRTRG): controls u = (phi, v_T, delta_H, alpha_H)
  in rad and decametres per second (or (phi, v_T) with the spin axis fixed), each probe
  propagated with the propagator passed in to the entry sphere (conic mode: STIMP of the
  equivalent conic), the miss vector (9.1) of B-plane misses weighted C_i, minimised by GAUSLS
  (`targeting.least_squares`) with C1 = 10,000, C2 = 1, eps = 1 (9.10) and perturbation 1e-5.
  The first estimate is TPRTRG's: the spin axis along the bus velocity, one Newton step on
  (dv_U, dv_V) taking probe 1 to the site nearest the bus, then v_T = |dv|, phi = atan2(dv_V, dv_U);
  probe 2 takes the remaining site nearer its own pierce point, probe 3 the last (TPPROP).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from mis.stdlib.bodies import BODIES
from mis.stdlib.bplane import BPlane, bplane, ecliptic_pole_icrf
from mis.stdlib.conics import Elements, cartesian_to_keplerian, keplerian_to_cartesian, time_since_periapsis
from mis.stdlib.propagators.base import EventSpec, PropagationError
from mis.stdlib.targeting import TargetResult, least_squares

DAM_S = 0.01  # km/s in a decametre per second (TPRTRG's unit of v_T)
C1, C2, EPS = 1.0e4, 1.0, 1.0  # (9.10): fixed C1, C2; eps input, suggested 1
PERTURBATION = 1e-5  # TPRTRG's uniform control perturbation
SPACING = 2.0 * math.pi / 3.0  # MINIQ: the probes are 120 deg apart in roll


def release_axes(ra: float, dec: float) -> tuple[np.ndarray, np.ndarray]:
    """MINIQ (13)-(14): u = (sin a, -cos a, 0), v = (sin d cos a, sin d sin a, -cos d)."""
    sa, ca, sd, cd = math.sin(ra), math.cos(ra), math.sin(dec), math.cos(dec)
    return np.array([sa, -ca, 0.0]), np.array([sd * ca, sd * sa, -cd])


def spin_axis(ra: float, dec: float) -> np.ndarray:
    """H = (cos d cos a, cos d sin a, sin d)."""
    return np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])


def miniprobe_dv(omega: float, ell: float, ra: float, dec: float, phi: float) -> np.ndarray:
    """MINIQ (2): rows dV^i = l w {cos[phi + (i-1) 2pi/3] u + sin[phi + (i-1) 2pi/3] v} (w rad/s, l km)."""
    u, v = release_axes(ra, dec)
    return np.array([ell * omega * (math.cos(phi + k * SPACING) * u + math.sin(phi + k * SPACING) * v)
                     for k in range(3)])


def site_direction(dec: float, ra: float, site_frame: np.ndarray) -> np.ndarray:
    """DIMPCP (1): rho = L^T (cos a cos d, sin a cos d, sin d), in inertial axes."""
    return np.asarray(site_frame, float).T @ spin_axis(ra, dec)


@dataclass(frozen=True)
class DesiredB:
    """DIMPCP's result: the desired (B.T, B.R), whether the site was targetable, and the site
    direction used (moved to the nearest targetable one if it was not)."""

    b_dot_t: float
    b_dot_r: float
    targetable: bool
    rho: np.ndarray


def _nearest_targetable(rho: np.ndarray, s_hat: np.ndarray, t_hat: np.ndarray, theta_s: float,
                        cos_phi: float) -> np.ndarray:
    """DIMPCP (4)-(13): rho' = d1 rho + d2 S with rho . rho' = cos(theta_S - phi), |rho'| = 1."""
    if cos_phi >= 1.0 - 1e-15:
        return s_hat * math.cos(theta_s) + t_hat * math.sin(theta_s)  # (13)
    phi = math.acos(max(-1.0, min(1.0, cos_phi)))
    k = math.sqrt((1.0 - math.cos(theta_s - phi) ** 2) / (1.0 - cos_phi**2))  # (11)
    return (math.cos(theta_s - phi) + cos_phi * k) * rho - k * s_hat  # (12), (11)


def desired_b_from_site(bp: BPlane, r_entry: float, rho) -> DesiredB:
    """DIMPCP: (B.T, B.R) of the hyperbola with the approach's asymptote S and semi-major axis a that
    reaches radius r_entry in the direction rho before periapsis (module docstring)."""
    rho = np.asarray(rho, float) / np.linalg.norm(rho)
    s_hat, a = bp.s_hat, bp.a
    cos_phi = float(rho @ s_hat)
    theta_s = math.acos(1.0 / bp.e)  # (16): the current approach's e
    targetable = math.acos(max(-1.0, min(1.0, cos_phi))) >= theta_s  # (3)
    if not targetable:
        rho = _nearest_targetable(rho, s_hat, bp.t_hat, theta_s, cos_phi)
        cos_phi = float(rho @ s_hat)
    sin_phi = math.sqrt(max(0.0, 1.0 - cos_phi * cos_phi))
    if sin_phi < 1e-14:
        return DesiredB(0.0, 0.0, targetable, rho)  # (32): sin phi = 0 => B = 0
    r = r_entry
    b = 0.5 * (r * sin_phi + math.sqrt(r * r * sin_phi**2 - 4.0 * a * r * (1.0 + cos_phi)))  # (24)
    b_vec = b * (rho - s_hat * cos_phi) / sin_phi  # (32)
    return DesiredB(float(b_vec @ bp.t_hat), float(b_vec @ bp.r_hat), targetable, rho)


def impact_site(x_rel, mu: float, r_entry: float, site_frame: np.ndarray) -> tuple[float, float] | None:
    """IMPCT (4)-(9): (dec, ra) in the site frame where the conic through x_rel first reaches r_entry
    (before periapsis, sin th_I < 0, cos th_I = (p/r_I - 1)/e as corrected); None if it misses."""
    el = cartesian_to_keplerian(np.asarray(x_rel, float), mu)
    cos_th = (el.p / r_entry - 1.0) / el.e
    if el.rp > r_entry or abs(cos_th) > 1.0:
        return None
    th = -math.acos(cos_th)
    r_i = keplerian_to_cartesian(Elements(el.a, el.e, el.i, el.raan, el.argp, th, el.p), mu)[:3]
    rho = np.asarray(site_frame, float) @ r_i  # (4)
    return math.asin(rho[2] / np.linalg.norm(rho)), math.atan2(rho[1], rho[0])  # (6), (5)


@dataclass
class MiniprobeProblem:
    """TPRTRG's problem: release from the bus state x_bus at t_release (relative to the propagator's
    centre), three entry sites (dec, ra) in `site_frame`, the entry-sphere radius r_entry.

    free_spin_axis: controls (phi, v_T, delta_H, alpha_H), else (phi, v_T) with the spin axis
    fixed at `spin` = (ra, dec). weights: C_i of (9.1). t_max: the propagation limit (default 1.1 x
    the bus's conic time to entry). body_state: the body's state relative to the propagator's
    centre (default zero: the propagator flies about the body, STEAP's conic mode).
    """

    propagator: object
    t_release: float
    x_bus: np.ndarray
    body: str
    sites: Sequence[tuple[float, float]]
    r_entry: float
    site_frame: np.ndarray = field(default_factory=lambda: np.eye(3))
    mu: float | None = None
    pole: np.ndarray | None = None
    free_spin_axis: bool = True
    spin: tuple[float, float] | None = None
    weights: Sequence[float] = (1.0, 1.0, 1.0)
    t_max: float | None = None
    body_state: Callable[[str, float], np.ndarray] | None = None
    pairing: tuple[int, int, int] = (0, 1, 2)

    def __post_init__(self) -> None:
        self.x_bus = np.array(self.x_bus, dtype=float).reshape(6)
        self.mu = BODIES[self.body].gm if self.mu is None else float(self.mu)
        self.pole = ecliptic_pole_icrf() if self.pole is None else np.asarray(self.pole, float)
        if self.body_state is None:
            self.body_state = lambda body, et: np.zeros(6)
        if len(self.sites) != 3:
            raise ValueError("TPRTRG targets three miniprobe sites")
        if not self.free_spin_axis and self.spin is None:
            raise ValueError("a fixed spin axis needs spin = (ra, dec)")
        if self.t_max is None:
            self.t_max = self.t_release + 1.1 * self._conic_time_to_entry(self.x_bus)

    def _conic_time_to_entry(self, x: np.ndarray) -> float:
        el = cartesian_to_keplerian(self.relative(self.t_release, x), self.mu)
        return max(-time_since_periapsis(el, self.mu), 3600.0)

    def relative(self, t: float, x: np.ndarray) -> np.ndarray:
        return x - self.body_state(self.body, t)

    def entry(self, dv) -> tuple[float, np.ndarray]:
        """Propagate a probe released with dv to the entry sphere (or t_max); (t, state rel. body)."""
        x0 = self.x_bus + np.concatenate([np.zeros(3), np.asarray(dv, float)])
        events = [EventSpec("impact", self.body, terminal=True, value=self.r_entry)]
        arc = self.propagator.propagate(self.t_release, x0, self.t_max, events=events)
        if arc.stopped_by is not None and arc.stopped_by.spec.body != self.body:
            raise PropagationError(f"the probe arc stopped at {arc.stopped_by.spec.kind} of "
                                   f"{arc.stopped_by.spec.body}", et=arc.t1)
        return arc.t1, self.relative(arc.t1, arc.x1)

    def controls(self, u) -> tuple[float, float, float, float]:
        """(phi, v_T in km/s, ra_H, dec_H) from the scaled controls u."""
        u = np.asarray(u, float)
        ra, dec = (u[3], u[2]) if self.free_spin_axis else self.spin
        return float(u[0]), float(u[1]) * DAM_S, float(ra), float(dec)

    def release_dv(self, u) -> np.ndarray:
        """The three release dv (rows), TPPROP (1)-(3): v_T (cos phi_i U + sin phi_i V)."""
        phi, v_t, ra, dec = self.controls(u)
        return miniprobe_dv(1.0, v_t, ra, dec, phi)

    def b_planes(self, u) -> list[BPlane]:
        return [bplane(self.entry(dv)[1], self.mu, self.pole) for dv in self.release_dv(u)]

    def miss(self, u) -> np.ndarray:
        """(9.1): [C_i (B.T_A - B.T_D)_i, i = 1..3, C_i (B.R_A - B.R_D)_i], desired from each probe's
        own asymptote (TPRTRG (14)-(15))."""
        bt, br = [], []
        for k, bp in enumerate(self.b_planes(u)):
            dec, ra = self.sites[self.pairing[k]]
            want = desired_b_from_site(bp, self.r_entry, site_direction(dec, ra, self.site_frame))
            bt.append(self.weights[k] * (bp.b_dot_t - want.b_dot_t))
            br.append(self.weights[k] * (bp.b_dot_r - want.b_dot_r))
        return np.array(bt + br)


def _b(bp: BPlane) -> np.ndarray:
    return np.array([bp.b_dot_t, bp.b_dot_r])


def _desired(problem: MiniprobeProblem, bp: BPlane, site: int) -> np.ndarray:
    dec, ra = problem.sites[site]
    want = desired_b_from_site(bp, problem.r_entry, site_direction(dec, ra, problem.site_frame))
    return np.array([want.b_dot_t, want.b_dot_r])


def first_estimate(problem: MiniprobeProblem, dv: float = 1e-5) -> tuple[np.ndarray, tuple[int, int, int]]:
    """TPRTRG's initial controls and TPPROP's site pairing (module docstring). dv (km/s) is the
    velocity perturbation of the one Newton step (TPRTRG (7)-(8))."""
    bus = bplane(problem.entry(np.zeros(3))[1], problem.mu, problem.pole)
    first = min(range(3), key=lambda k: float(np.linalg.norm(_desired(problem, bus, k) - _b(bus))))
    if problem.free_spin_axis:
        v_rel = problem.relative(problem.t_release, problem.x_bus)[3:]
        ra, dec = math.atan2(v_rel[1], v_rel[0]), math.asin(v_rel[2] / np.linalg.norm(v_rel))
    else:
        ra, dec = problem.spin
    axes = release_axes(ra, dec)
    jac = np.column_stack([(_b(bplane(problem.entry(dv * e)[1], problem.mu, problem.pole)) - _b(bus)) / dv
                           for e in axes])
    x = np.linalg.solve(jac, _desired(problem, bus, first) - _b(bus))  # (6), with psi = desired - bus
    v_t, phi = float(np.hypot(x[0], x[1])), math.atan2(x[1], x[0])  # (11), (12)
    u0 = np.array([phi, v_t / DAM_S, dec, ra]) if problem.free_spin_axis else np.array([phi, v_t / DAM_S])
    second_dv = miniprobe_dv(1.0, v_t, ra, dec, phi)[1]
    bp2 = bplane(problem.entry(second_dv)[1], problem.mu, problem.pole)
    rest = [k for k in range(3) if k != first]
    second = min(rest, key=lambda k: float(np.linalg.norm(_desired(problem, bp2, k) - _b(bp2))))
    return u0, (first, second, next(k for k in rest if k != second))


@dataclass(frozen=True)
class MiniprobeTargeting:
    """The minimum-miss release: the GAUSLS result (u scaled: rad, dam/s), the release controls
    (phi, v_T km/s, ra_H, dec_H), the three release dv, the pairing probe -> site, each probe's
    B-plane miss (km) and entry site (dec, ra; None if it misses the entry sphere), the miss
    index y (km^2), and TPRTRG's first estimate."""

    result: TargetResult
    controls: tuple[float, float, float, float]
    dv: np.ndarray
    pairing: tuple[int, int, int]
    b_miss: np.ndarray
    sites: list[tuple[float, float] | None]
    miss_index: float
    first_estimate: np.ndarray


def mirrored_start(problem: MiniprobeProblem, u) -> np.ndarray:
    """The release whose dv triangle is the mirror image of u's in the plane normal to the bus's
    relative velocity n. To first order a dv along n moves the entry time, not B, so the mirror
    image reaches the same pierce points: a second minimum-miss solution exists near it. The axis
    is -(H - 2 (H.n) n), so that the probes keep their order of roll about it."""
    n = problem.relative(problem.t_release, problem.x_bus)[3:]
    n = n / np.linalg.norm(n)
    phi, v_t, ra, dec = problem.controls(u)
    first = miniprobe_dv(1.0, v_t, ra, dec, phi)[0]
    first = first - 2.0 * float(first @ n) * n
    h = spin_axis(ra, dec)
    h = -(h - 2.0 * float(h @ n) * n)
    ra_m, dec_m = math.atan2(h[1], h[0]), math.asin(max(-1.0, min(1.0, float(h[2]))))
    u_m, v_m = release_axes(ra_m, dec_m)
    return np.array([math.atan2(float(first @ v_m), float(first @ u_m)), v_t / DAM_S, dec_m, ra_m])


def target_miniprobes(problem: MiniprobeProblem, *, eps: float = EPS, s0: float = math.inf,
                      max_iterations: int = 150, mirror: bool = True) -> MiniprobeTargeting:
    """TPRTRG: the first estimate, then GAUSLS minimum-miss targeting (C1 = 10,000, C2 = 1, eps,
    perturbation 1e-5). With a free spin axis and `mirror` (not in STEAP), GAUSLS is also run
    from `mirrored_start` of its solution and the smaller miss index kept: the spin axis along
    the bus velocity (TPRTRG's guess) lies between the two solutions, and GAUSLS may settle in
    either. Non-convergence is reported in `result` (STEAP KWIT = 1)."""
    u0, pairing = first_estimate(problem)
    problem = replace(problem, pairing=pairing)
    options = {"c1": C1, "c2": C2, "eps": eps, "s0": s0, "max_iterations": max_iterations,
               "perturbation": PERTURBATION}
    res = least_squares(problem.miss, u0, **options)
    if mirror and problem.free_spin_axis:
        other = least_squares(problem.miss, mirrored_start(problem, res.u), **options)
        if other.converged and float(other.residual @ other.residual) < float(res.residual @ res.residual):
            res = replace(other, evaluations=other.evaluations + res.evaluations, stages=(res,))
    dvs = problem.release_dv(res.u)
    misses = res.residual.reshape(2, 3).T / np.asarray(problem.weights, float)[:, None]
    sites = [impact_site(problem.entry(dv)[1], problem.mu, problem.r_entry, problem.site_frame) for dv in dvs]
    return MiniprobeTargeting(res, problem.controls(res.u), dvs, pairing, np.linalg.norm(misses, axis=1),
                              sites, float(res.residual @ res.residual), u0)
