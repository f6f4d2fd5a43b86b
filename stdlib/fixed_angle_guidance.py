"""The laws `fixed_angle` and `fixed_angle_approach` flown: NASA TN D-6461's
fixed-angle onboard translunar midcourse and its approach guidance (fixed-angle-guidance.md §3, §4;
the numerics are stdlib/fixed_angle.py).

The midcourse (`fixed_angle_correction`):

- The calibration nominal is the coast from the vehicle's initial state (the injection) in the
  mission's propagator, through no later event: a `maneuver` before the midcourse disperses the
  vehicle from it.
- Preflight (§3.3 steps 1-5): `samples` injection deviations, spherical (sigma_position,
  sigma_velocity per axis; the TN's ~3 km, 3 m/s) or drawn from the initial covariance, from a
  generator seeded by the law's `seed` alone, so every run and every sample flies the same tables.
  Each member gets its exact FTA impulse at T_F toward the nominal at T_S (eqs. (1)-(2)) and its
  range deviation at T_pf; the fixed direction u and the faired gain g(Δr) follow.
- Onboard [M7]: Δr = r_m − r_n(T_pf), ΔV = g(Δr) u. In simulate mode r_m is the actual range plus
  N(0, range_sigma) from the sample's generator (σ_r,mc); otherwise the vehicle's own range. The
  range at T_pf is the state at the midcourse propagated back to T_pf, exact when nothing has
  changed the velocity in between (else a reported failure).
- Reported beside ΔV: the exact FTA impulse of the vehicle's own deviation (the law's upper bound
  of accuracy); to first order (Φ2 of the nominal) the aim-point miss it leaves uncorrected and
  after the fixed-angle ΔV, and that ΔV's perilune-radius error; and the calibration ensemble
  flown to the target body uncorrected, fixed-angle corrected and exactly corrected (the
  perilune-radius errors of the TN's fig. 3, before approach guidance). Its calibration and Δr
  stay in the request's memory for a later approach maneuver.

The approach (`fixed_angle_approach_correction`):
- The nominal is again the coast from the initial state; r_p,n is the target's r_ca, else the
  nominal's first closest approach, which the maneuver must precede.
- Preflight (§4.2-4.3): members at the maneuver epoch, dispersed at `disperse_at` (spherical or
  the initial covariance, seeded by the law's `seed`) or, with `dispersion midcourse`, the latest
  fixed-angle midcourse's ensemble, each with its own fixed-angle ΔV from its range plus
  N(0, range_sigma) of that midcourse (the TN's trajectories, §6.2: "random perturbations after
  first midcourse ... caused by onboard measurement error").
  Their perilune radius and speed, flown to closest approach in the mission's propagator, are
  faired against D ([A1], or [A2] without `measure_range`).
- Onboard: D from the star-to-body angle of the vehicle (the actual state plus N(0, angle_sigma),
  and the range plus N(0, range_sigma), in simulate mode), the faired r_p(D), V_p(D), and [A3]-[A4]
  along the fixed direction at λ from the nominal selenocentric velocity; with `fold`, plus
  ΔV_add [M8]-[M9] from the fixed-angle midcourse's Δr.
- `correction second` (§4.5): the first correction's members, each with its own first maneuver,
  flown on; K = mean D_2/D_1 of the `on_course` fraction nearest r_p,n; their exact ΔV_2 (along
  the direction at λ from the nominal velocity here, found by secant on the flown perilune)
  faired against δD = K D_1 − D_2 [A6]; onboard ΔV_2 = g(K D_1 − D_2), D_1 as measured before.
- Reported beside ΔV: the vehicle's (actual) flown perilune uncorrected and after the ΔV, the
  faired prediction, and the first-order error left (r_p − r_p(D)); the exact ΔV along the same
  direction; and the members flown with their own maneuvers (the TN's fig. 11(a) scatter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mis.stdlib import fixed_angle
from mis.stdlib.guidance import fta_policy
from mis.stdlib.guidance_laws import LawFailure, Request
from mis.stdlib.propagators.base import EventSpec

HOUR = 3600.0


def fixed_angle_correction(req: Request) -> dict[str, Any]:
    """The fixed-angle ΔV (km/s, ICRF, under "dv_km_s") at the midcourse and what to report."""
    p, prop = req.params, req.propagator
    initial = req.initial()
    _, t_inj, x_inj, _ = initial
    t_fix, t_burn = t_inj + p.fix_time, req.et
    if t_fix > t_burn + 1e-6:
        raise LawFailure(f"law fixed_angle: the position fix (fix_time T + {p.fix_time / HOUR:.6g} h) is after "
                      f"the midcourse at T + {(t_burn - t_inj) / HOUR:.6g} h; the range must be measured "
                      "before it")
    if p.samples <= p.degree + 1:
        raise LawFailure(f"law fixed_angle: {p.samples} samples cannot fair a degree-{p.degree} gain")
    t_fix = min(t_fix, t_burn)
    t_aim = _aim_time(req, t_inj, x_inj)
    if t_aim <= t_burn:
        raise LawFailure(f"law fixed_angle: the aim point (T + {(t_aim - t_inj) / HOUR:.6g} h) is not after the "
                      f"midcourse (T + {(t_burn - t_inj) / HOUR:.6g} h)")
    deviations = _deviations(req, initial)
    cal = fixed_angle.calibrate_midcourse(prop, t_inj, x_inj, deviations, t_fix, t_burn, t_aim, p.degree)
    x_now = req.x_actual
    r_fix = float(np.linalg.norm(_state_at_fix(req, t_fix, x_now)[:3]))
    noise = 0.0
    if req.rng is not None and p.range_sigma > 0.0:
        noise = float(req.rng.normal(0.0, p.range_sigma))
    r_m = r_fix + noise
    dv = fixed_angle.fixed_angle_midcourse(cal, r_m)  # [M7]
    dr = r_m - cal.r_fix_nominal
    out: dict[str, Any] = {
        "dv_km_s": [float(c) for c in dv], "gain_m_s": cal.gain.lookup(dr) * 1e3, "dr_km": dr,
        "range_measured_km": r_m, "range_nominal_km": cal.r_fix_nominal,
        "extrapolated": not (cal.gain.x[0] <= dr <= cal.gain.x[-1]),
        "beta_deg": math.degrees(cal.beta), "delta_deg": math.degrees(cal.delta),
        "direction_icrf": [float(c) for c in cal.direction],
        "t_fix_h": (t_fix - t_inj) / HOUR, "t_aim_h": (t_aim - t_inj) / HOUR,
        "calibration": _calibration_record(p, cal),
    }
    if req.rng is not None:
        out["range_noise_km"] = noise
    out.update(_vehicle(req, cal, x_inj, t_inj, x_now, dv))
    out["ensemble"] = _ensemble(req, cal, x_inj, t_inj, deviations)
    req.memory[req.event] = {"law": "fixed_angle", "vehicle": req.vehicle, "t": t_burn, "calibration": cal,
                             "deviations": deviations, "t_inj": t_inj, "x_inj": x_inj, "dr_km": dr,
                             "range_sigma": p.range_sigma, "seed": p.seed}
    return out


def _aim_time(req: Request, t_inj: float, x_inj: np.ndarray) -> float:
    """T_S: `aim_time`, or the nominal's closest approach to (SOI entry of) the target body."""
    p = req.params
    if p.aim == "time":
        if p.aim_time <= 0.0:
            raise LawFailure("law fixed_angle: `aim time` needs `aim_time` (T_S from the initial state)")
        return t_inj + p.aim_time
    body = req.target.body
    arc = req.propagator.propagate(t_inj, x_inj, t_inj + req.max_duration,
                                   events=[EventSpec(p.aim, body, terminal=True)])
    if arc.stopped_by is None or arc.stopped_by.spec.kind != p.aim:
        raise LawFailure(f"law fixed_angle: the nominal from the initial state does not reach {p.aim}({body})")
    return arc.t1


def _deviations(req: Request, initial: tuple) -> np.ndarray:
    """The calibration ensemble's injection deviations (n x 6), from the law's own seed."""
    p = req.params
    rng = np.random.default_rng(np.random.SeedSequence(p.seed, spawn_key=(6461,)))  # apart from the samples'
    if p.dispersion == "covariance":
        name, _, _, covariance = initial
        if covariance is None:
            raise LawFailure(f"law fixed_angle: `dispersion covariance` needs the covariance of '{name}'")
        return rng.multivariate_normal(np.zeros(6), np.asarray(covariance)[:6, :6], p.samples)
    return np.hstack([rng.normal(size=(p.samples, 3)) * p.sigma_position,
                      rng.normal(size=(p.samples, 3)) * p.sigma_velocity])


def _state_at_fix(req: Request, t_fix: float, x_now: np.ndarray) -> np.ndarray:
    """The (actual) state at T_pf, by propagating the state at the midcourse back to it."""
    if t_fix >= req.et:
        return x_now
    between = req.changed_velocity_between(t_fix, req.et)
    if between:
        raise LawFailure(f"law fixed_angle: {', '.join(between)} changed the velocity between the position "
                         "fix and the midcourse; put the fix after it")
    prop = req.actual_propagator
    return prop.propagate(req.et, x_now, t_fix).x1


def _calibration_record(p: Any, cal: fixed_angle.MidcourseCalibration) -> dict[str, Any]:
    g = cal.gain
    return {"samples": p.samples, "seed": p.seed, "dispersion": p.dispersion, "degree": p.degree,
            "correlation": cal.correlation, "rms_scatter_m_s": g.rms_scatter * 1e3,
            "coefficients_m_s": [float(c) * 1e3 for c in g.coefficients],  # per km^k, low order first
            "dr_km": [float(g.x[0]), float(g.x[-1])],
            "gain_m_s": [float(g.y[0]) * 1e3, float(g.y[-1]) * 1e3],
            "gain_at_zero_m_s": g.lookup(0.0) * 1e3, "table_points": len(g.x)}


def _coast(prop: Any, t0: float, x0: np.ndarray, times: tuple[float, ...]) -> np.ndarray:
    """The state at the last of `times`, coasting through each in turn (as the calibration does)."""
    t, x = t0, x0
    for t_k in times:
        x, t = (prop.propagate(t, x, t_k).x1 if t_k != t else x), t_k
    return x


def _exact(req: Request, cal: fixed_angle.MidcourseCalibration, x_inj: np.ndarray,
           t_inj: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The nominal at T_F, FTA's Γ (guidance.fta_policy) and Φ2 of T_F -> T_S, the nominal at T_S."""
    prop = req.propagator
    burn_n = _coast(prop, t_inj, x_inj, (cal.t_fix, cal.t_burn))
    arc = prop.propagate(cal.t_burn, burn_n, cal.t_aim, stm=True)
    gamma = fta_policy(arc.stm).gamma
    return burn_n, gamma, arc.stm[:3, 3:], arc.x1


def _vehicle(req: Request, cal: fixed_angle.MidcourseCalibration, x_inj: np.ndarray,
             t_inj: float, x_now: np.ndarray, dv: np.ndarray) -> dict[str, Any]:
    """The exact FTA impulse of the vehicle's deviation (the law's upper bound of accuracy) and, to
    first order (Φ2), the aim-point miss left uncorrected and by the fixed-angle ΔV, and the
    perilune-radius error the fixed-angle ΔV leaves (aim at closest approach: δr_p ≈ r̂_p · δr,
    as ∂r_p/∂v = 0 at periapsis)."""
    burn_n, gamma, phi2, aim_n = _exact(req, cal, x_inj, t_inj)
    dv_exact = gamma @ (x_now - burn_n)
    left = phi2 @ (dv - dv_exact)  # the aim-point deviation after the fixed-angle impulse
    predicted: dict[str, Any] = {"aim_miss_km": {"uncorrected": float(np.linalg.norm(phi2 @ dv_exact)),
                                                 "fixed_angle": float(np.linalg.norm(left))}}
    if req.params.aim == "closest_approach":
        rel = req.shift(aim_n, cal.t_aim, req.propagator.center, req.target.body)
        predicted["perilune_error_km"] = float(rel[:3] @ left / np.linalg.norm(rel[:3]))
    return {"dv_exact_km_s": [float(c) for c in dv_exact],
            "dv_exact_m_s": float(np.linalg.norm(dv_exact) * 1e3),
            "approximation_error_m_s": float(np.linalg.norm(dv - dv_exact) * 1e3), "predicted": predicted}


def _ensemble(req: Request, cal: fixed_angle.MidcourseCalibration, x_inj: np.ndarray,
              t_inj: float, deviations: np.ndarray) -> dict[str, Any]:
    """The preflight Monte Carlo flown (TN fig. 3, before approach guidance): every calibration member
    from T_F to its closest approach to the target body uncorrected, with the fixed-angle ΔV g(Δr) u
    and with its exact FTA impulse; the rms and largest perilune-radius error from the nominal's."""
    prop, body = req.propagator, req.target.body
    limit = t_inj + req.max_duration
    mu = req.gm(body)

    def perilune(x: np.ndarray) -> tuple[float, bool]:
        arc = prop.propagate(cal.t_burn, x, limit, events=[EventSpec("closest_approach", body,
                                                                       terminal=True)])
        rel = req.shift(arc.x1, arc.t1, prop.center, body)
        if arc.stopped_by is not None and arc.stopped_by.spec.kind == "closest_approach":
            return float(np.linalg.norm(rel[:3])), False
        return fixed_angle.perilune(rel, mu)[0], True  # an impact: the periapsis of its conic there

    def kicked(x: np.ndarray, w: np.ndarray) -> np.ndarray:
        return np.concatenate([x[:3], x[3:] + w])

    rp_n = perilune(_coast(prop, t_inj, x_inj, (cal.t_fix, cal.t_burn)))[0]
    errors: dict[str, list[float]] = {"uncorrected": [], "fixed_angle": [], "exact_fta": []}
    short = dict.fromkeys(errors, 0)  # members that hit something before closest approach
    for d, dr, dv in zip(deviations, cal.dr, cal.dv, strict=True):
        x = _coast(prop, t_inj, x_inj + d, (cal.t_fix, cal.t_burn))
        for key, w in (("uncorrected", np.zeros(3)), ("fixed_angle", cal.gain.lookup(dr) * cal.direction),
                       ("exact_fta", dv)):
            rp, hit = perilune(kicked(x, w))
            errors[key].append(rp - rp_n)
            short[key] += hit
    return {"perilune_radius_nominal_km": rp_n,
            "perilune_error_rms_km": {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errors.items()},
            "perilune_error_max_km": {k: float(np.max(np.abs(v))) for k, v in errors.items()},
            "no_closest_approach": short}


# ---- approach guidance (fixed-angle-guidance.md §4) ---------------------------------------------


@dataclass(frozen=True)
class _Nominal:
    """The approach nominal (the coast from the initial state) at the maneuver and at its perilune."""

    t_inj: float
    x_inj: np.ndarray
    t: float  # the maneuver epoch
    x: np.ndarray  # relative to the propagator's centre
    rel: np.ndarray  # relative to the target body
    t_p: float
    r_p: float
    v_p: float
    r_pn: float  # the desired perilune radius: the target's r_ca, else the nominal's
    limit: float  # the end of a search for a member's closest approach


def fixed_angle_approach_correction(req: Request) -> dict[str, Any]:
    """TN D-6461's approach maneuver (km/s, ICRF, under "dv_km_s") at the midcourse and what to report."""
    initial = req.initial()
    nom = _approach_nominal(req, initial[1], initial[2])
    star = req.star(req.params.star)
    if req.params.correction == "second":
        return _second_correction(req, nom, star)
    return _first_correction(req, nom, star, initial)


def _approach_nominal(req: Request, t_inj: float, x_inj: np.ndarray) -> _Nominal:
    """The nominal's (first) closest approach to the target body, which the maneuver must precede."""
    body, t = req.target.body, req.et
    limit = t_inj + req.max_duration
    t_p, r_p, v_p, reached = _flown_perilune(req, body, t_inj, x_inj, limit)
    if not reached:
        raise LawFailure(f"law {req.params.plugin}: the nominal from the initial state does not reach "
                      f"closest_approach({body})")
    x = _coast(req.propagator, t_inj, x_inj, (t,))
    if t_p <= t + 1.0:
        raise LawFailure(f"law {req.params.plugin}: the maneuver at T + {(t - t_inj) / HOUR:.6g} h is not before the "
                      f"nominal perilune (T + {(t_p - t_inj) / HOUR:.6g} h)")
    r_pn = req.target.r_ca if req.target.r_ca is not None else r_p
    return _Nominal(t_inj, x_inj, t, x, req.shift(x, t, req.propagator.center, body), t_p, r_p, v_p, r_pn,
                    t_p + max(t_p - t, 86400.0))


def _flown_perilune(req: Request, body: str, t: float, x: np.ndarray,
                    limit: float) -> tuple[float, float, float, bool]:
    """(epoch, radius, speed) at the closest approach to `body` in the mission's propagator, and whether
    it was reached (else the periapsis of the conic where the arc stopped: an impact)."""
    prop = req.propagator
    arc = prop.propagate(t, x, limit, events=[EventSpec("closest_approach", body, terminal=True)])
    rel = req.shift(arc.x1, arc.t1, prop.center, body)
    if arc.stopped_by is not None and arc.stopped_by.spec.kind == "closest_approach":
        return arc.t1, float(np.linalg.norm(rel[:3])), float(np.linalg.norm(rel[3:])), True
    r_p, v_p, _ = fixed_angle.perilune(rel, req.gm(body))
    return arc.t1, r_p, v_p, False


def _kicked(x: np.ndarray, dv: np.ndarray) -> np.ndarray:
    return np.concatenate([x[:3], x[3:] + dv])


def _latest(req: Request, law: str, correction: str | None = None,
            ) -> tuple[str, dict[str, Any]] | None:
    """The latest record a `law` midcourse of this vehicle left before this event (req.memory)."""
    found = [(k, r) for k, r in req.memory.items()
             if r["law"] == law and r["vehicle"] == req.vehicle and k != req.event and r["t"] <= req.et
             and (correction is None or r.get("correction") == correction)]
    return found[-1] if found else None


def _approach_members(req: Request, nom: _Nominal,
                      initial: tuple) -> tuple[np.ndarray, dict[str, Any]]:
    """The calibration members' states at the maneuver (relative to the propagator's centre)."""
    p, prop = req.params, req.propagator
    if p.dispersion == "midcourse":
        found = _latest(req, "fixed_angle")
        if found is None:
            raise LawFailure(f"law {p.plugin}: `dispersion midcourse` needs a `law fixed_angle` midcourse "
                          "before it")
        name, mc = found
        cal = mc["calibration"]
        # TN D-6461 §6.2: the perturbations after the midcourse are its onboard range error, so each
        # member measures its range with N(0, sigma_r,mc) (seeded by the midcourse law's seed alone)
        rng = np.random.default_rng(np.random.SeedSequence(mc["seed"], spawn_key=(6461, 7)))
        n_members, sigma = len(cal.dr), mc["range_sigma"]
        errors = rng.normal(0.0, sigma, n_members) if sigma > 0.0 else np.zeros(n_members)
        members = []
        for d, dr, n in zip(mc["deviations"], cal.dr, errors, strict=True):  # the midcourse's ensemble
            at_burn = _coast(prop, mc["t_inj"], mc["x_inj"] + d, (cal.t_fix, cal.t_burn))
            members.append(_coast(prop, cal.t_burn, _kicked(at_burn, cal.gain.lookup(dr + n) * cal.direction),
                                  (nom.t,)))
        return np.array(members), {"dispersion": "midcourse", "midcourse": name, "samples": len(members),
                                   "range_sigma_km": mc["range_sigma"]}
    t_d = nom.t_inj + p.disperse_at
    if t_d > nom.t + 1e-6:
        raise LawFailure(f"law {p.plugin}: the members are dispersed (disperse_at T + "
                      f"{p.disperse_at / HOUR:.6g} h) after the maneuver")
    # apart from the samples' generators and the fixed-angle midcourse's
    rng = np.random.default_rng(np.random.SeedSequence(p.seed, spawn_key=(6461, 4)))
    if p.dispersion == "covariance":
        name, _, _, covariance = initial
        if covariance is None:
            raise LawFailure(f"law {p.plugin}: `dispersion covariance` needs the covariance of '{name}'")
        dev = rng.multivariate_normal(np.zeros(6), np.asarray(covariance)[:6, :6], p.samples)
    else:
        dev = np.hstack([rng.normal(size=(p.samples, 3)) * p.sigma_position,
                         rng.normal(size=(p.samples, 3)) * p.sigma_velocity])
    x_d = _coast(prop, nom.t_inj, nom.x_inj, (t_d,))
    members = [_coast(prop, t_d, x_d + d, (nom.t,)) for d in dev]
    return np.array(members), {"dispersion": p.dispersion, "samples": p.samples, "seed": p.seed,
                               "disperse_at_h": p.disperse_at / HOUR}


def _measure(req: Request, rel: np.ndarray, star: np.ndarray,
             ) -> tuple[float, float | None, dict[str, Any]]:
    """The star-to-body angle (and, with measure_range, the range) of the vehicle: its actual state plus
    noise from the sample's generator in simulate mode, else its own state."""
    p = req.params
    theta, r_l = fixed_angle.star_angle(rel, star), float(np.linalg.norm(rel[:3]))
    noise: dict[str, Any] = {}
    if req.rng is not None and p.angle_sigma > 0.0:
        n = float(req.rng.normal(0.0, p.angle_sigma))
        theta, noise["angle_noise_arcsec"] = theta + n, math.degrees(n) * 3600.0
    if req.rng is not None and p.measure_range and p.range_sigma > 0.0:
        n = float(req.rng.normal(0.0, p.range_sigma))
        r_l, noise["range_noise_km"] = r_l + n, n
    return theta, (r_l if p.measure_range else None), noise


def _deviation(nom_rel: np.ndarray, rel: np.ndarray, star: np.ndarray, far: bool) -> float:
    """D of a (noise-free) state: [A1], or [A2] when the onboard rule measures no range."""
    th_n, th = fixed_angle.star_angle(nom_rel, star), fixed_angle.star_angle(rel, star)
    r_ln = float(np.linalg.norm(nom_rel[:3]))
    if far:
        return fixed_angle.star_deviation_far(r_ln, th, th_n)
    return fixed_angle.star_deviation(float(np.linalg.norm(rel[:3])), th, r_ln, th_n)


def _vehicle_state(req: Request, body: str) -> tuple[np.ndarray, np.ndarray]:
    """The state the onboard rule measures (the actual one in simulate mode) and it relative to `body`."""
    x = req.x_actual
    return x, req.shift(x, req.et, req.propagator.center, body)


def _first_correction(req: Request, nom: _Nominal, star: np.ndarray,
                      initial: tuple) -> dict[str, Any]:
    """§4.2-4.3: calibrate r_p(D), V_p(D) on the members, then [A3]-[A4] from the vehicle's D."""
    p, body = req.params, req.target.body
    mu, center = req.gm(body), req.propagator.center
    members, source = _approach_members(req, nom, initial)
    flown = [_flown_perilune(req, body, nom.t, x, nom.limit) for x in members]
    rel = np.array([req.shift(x, nom.t, center, body) for x in members])
    cal = fixed_angle.calibrate_approach(nom.rel, rel, star, mu, nom.r_pn, getattr(p, "lambda"), p.degree,
                                         far=not p.measure_range, perilunes=[f[1:3] for f in flown])
    x_now, rel_now = _vehicle_state(req, body)
    theta, r_l, noise = _measure(req, rel_now, star)
    fold = _fold(req, cal) if p.fold else {"dv_add_m_s": 0.0}
    man = _onboard(req, cal, theta, r_l, fold["dv_add_m_s"] * 1e-3)
    member_dv = np.array([_member_dv(cal, x, star, p.measure_range) for x in rel])
    req.memory[req.event] = {"law": p.plugin, "correction": "first", "vehicle": req.vehicle, "t": nom.t,
                             "d": man.d, "calibration": cal, "members": members, "member_dv": member_dv}
    out: dict[str, Any] = {"dv_km_s": [float(c) for c in man.dv], "correction": "first", "d_km": man.d,
                           **_geometry(cal, man, theta, r_l, nom), **noise,
                           "calibration": {**source, **_fit_record(cal, p, flown)}}
    if p.fold:
        out["fold"] = fold
    out.update(_outcome(req, nom, x_now, cal.direction, man.magnitude, man.r_p))
    out["ensemble"] = _approach_ensemble(req, body, nom, members, flown, member_dv)
    return out


def _onboard(req: Request, cal: fixed_angle.ApproachCalibration, theta: float,
             r_l: float | None, dv_add: float) -> fixed_angle.ApproachManeuver:
    try:
        return fixed_angle.approach_maneuver(cal, theta, r_l, dv_add)
    except ValueError as exc:
        raise LawFailure(f"law {req.params.plugin}: {exc}") from None


def _member_dv(cal: fixed_angle.ApproachCalibration, rel: np.ndarray, star: np.ndarray,
               measure_range: bool) -> np.ndarray:
    """A member's own (noise-free) onboard maneuver; none where the faired conic has no solution."""
    r_l = float(np.linalg.norm(rel[:3])) if measure_range else None
    try:
        return fixed_angle.approach_maneuver(cal, fixed_angle.star_angle(rel, star), r_l).dv
    except ValueError:
        return np.zeros(3)


def _geometry(cal: fixed_angle.ApproachCalibration, man: fixed_angle.ApproachManeuver, theta: float,
              r_l: float | None, nom: _Nominal) -> dict[str, Any]:
    """The measurement, the predicted conic ([A4]) and the fixed direction, for the report."""
    r = cal.r_l_nominal if r_l is None else r_l
    v_l = math.sqrt(man.v_p**2 + 2.0 * cal.mu / r - 2.0 * cal.mu / man.r_p)
    return {"theta_deg": math.degrees(theta), "theta_nominal_deg": math.degrees(cal.theta_nominal),
            "r_l_km": r, "r_l_nominal_km": cal.r_l_nominal, "range_measured": r_l is not None,
            "t_to_perilune_h": (nom.t_p - nom.t) / HOUR,
            "gamma_deg": -math.degrees(math.acos(max(-1.0, min(1.0, man.r_p * man.v_p / (r * v_l))))),
            "lambda_deg": math.degrees(cal.lam), "direction_icrf": [float(c) for c in cal.direction],
            "magnitude_m_s": man.magnitude * 1e3, "roots_m_s": [c * 1e3 for c in man.roots],
            "extrapolated": not (cal.rp_of_d.x[0] <= man.d <= cal.rp_of_d.x[-1])}


def _fit_record(cal: fixed_angle.ApproachCalibration, p: Any, flown: list) -> dict[str, Any]:
    """The faired r_p(D), V_p(D): fit and scatter (the report's σ_r,p), sensitivities, star geometry."""
    xn = cal.x_nominal
    r_p, v_p, ecc = fixed_angle.perilune(xn, cal.mu)
    r_l = float(np.linalg.norm(xn[:3]))
    w = np.cross(xn[:3], xn[3:])
    gamma = fixed_angle.flight_path_angle(xn)
    return {"degree": p.degree, "correlation": float(np.corrcoef(cal.d, cal.r_p)[0, 1]),
            "rms_scatter_km": cal.rp_of_d.rms_scatter, "v_p_rms_scatter_m_s": cal.vp_of_d.rms_scatter * 1e3,
            "coefficients_km": [float(c) for c in cal.rp_of_d.coefficients],  # per km^k, low order first
            "d_km": [float(cal.rp_of_d.x[0]), float(cal.rp_of_d.x[-1])],
            "r_p_km": [float(cal.rp_of_d.y[0]), float(cal.rp_of_d.y[-1])],
            "perilune_target_km": cal.r_pn, "no_closest_approach": sum(not f[3] for f in flown),
            "sensitivity_km_per_m_s": {  # of the nominal's conic: eq. (3) and the exact first order (λ = 90°)
                "eq3": fixed_angle.perilune_sensitivity(r_l, r_p, v_p, ecc) / 1e3,
                "exact": fixed_angle.perilune_sensitivity_exact(r_l, gamma, v_p, ecc) / 1e3},
            "star_out_of_plane_deg": math.degrees(math.asin(float(cal.star @ w) / float(np.linalg.norm(w))))}


def _fold(req: Request, cal: fixed_angle.ApproachCalibration) -> dict[str, Any]:
    """[M8]-[M9]: ΔV_add = (Δr_p/Δr_T,pf)(∂ΔV/∂r_p) Δr_T,pf, ∂ΔV/∂r_p along the fixed direction on the
    nominal's conic (signed; eq. (3) approximates its magnitude), Δr_T,pf the fixed-angle midcourse's."""
    found = _latest(req, "fixed_angle")
    if found is None:
        raise LawFailure(f"law {req.params.plugin}: `fold` needs a `law fixed_angle` midcourse before it (its "
                      "Δr_T,pf)")
    h = 1e-6  # km/s
    rp = [fixed_angle.perilune(_kicked(cal.x_nominal, m * cal.direction), cal.mu)[0] for m in (h, -h)]
    ddv_drp = 2.0 * h / (rp[0] - rp[1])
    dr = found[1]["dr_km"]
    return {"midcourse": found[0], "dr_fix_km": dr, "fold_ratio": req.params.fold_ratio,
            "ddv_drp_m_s_per_km": ddv_drp * 1e3,
            "dv_add_m_s": fixed_angle.folded_dv_add(dr, req.params.fold_ratio, ddv_drp) * 1e3}


def _dv_to_perilune(req: Request, body: str, nom: _Nominal, x: np.ndarray, u: np.ndarray,
                    ) -> tuple[float, float]:
    """The signed ΔV along u that puts the flown perilune at r_p,n (secant, from the conic's [A3]
    value), and the flown perilune radius without it."""
    mu = req.gm(body)
    rel = req.shift(x, nom.t, req.propagator.center, body)

    def miss(m: float) -> float:
        return _flown_perilune(req, body, nom.t, _kicked(x, m * u), nom.limit)[1] - nom.r_pn

    f0 = miss(0.0)
    conic = fixed_angle.perilune(rel, mu)[0]  # the conic's own perilune, offset by the flown bias
    m1 = fixed_angle.required_dv_along(rel, u, mu, conic - f0)
    m0, m1 = 0.0, (m1 if math.isfinite(m1) else 0.0)
    f_prev, f1 = f0, miss(m1)
    for _ in range(12):
        if abs(f1) <= 1e-4 or f1 == f_prev:
            break
        m0, m1, f_prev = m1, m1 - f1 * (m1 - m0) / (f1 - f_prev), f1
        f1 = miss(m1)
    return m1, f0 + nom.r_pn


def _outcome(req: Request, nom: _Nominal, x_now: np.ndarray, u: np.ndarray,
             magnitude: float, predicted: float | None) -> dict[str, Any]:
    """The vehicle's (actual) perilune uncorrected and after the maneuver (perfectly executed), and the
    exact ΔV along the same direction (the law's upper bound of accuracy)."""
    body = req.target.body
    exact, r_unc = _dv_to_perilune(req, body, nom, x_now, u)
    r_after = _flown_perilune(req, body, nom.t, _kicked(x_now, magnitude * u), nom.limit)[1]
    perilune = {"target_km": nom.r_pn, "nominal_km": nom.r_p, "uncorrected_km": r_unc, "after_km": r_after,
                "error_uncorrected_km": r_unc - nom.r_pn, "error_after_km": r_after - nom.r_pn}
    if predicted is not None:  # the faired r_p(D): to first order the maneuver leaves r_p - r_p(D)
        perilune.update(predicted_km=predicted, error_predicted_km=predicted - nom.r_pn,
                        error_expected_km=r_unc - predicted)
    return {"perilune": perilune, "dv_exact_km_s": [float(c) for c in exact * u],
            "dv_exact_m_s": abs(exact) * 1e3, "approximation_error_m_s": abs(magnitude - exact) * 1e3}


def _approach_ensemble(req: Request, body: str, nom: _Nominal, members: np.ndarray, flown: list,
                       member_dv: np.ndarray) -> dict[str, Any]:
    """The calibration members flown with their own maneuvers (TN fig. 11(a)): the rms and largest
    perilune-radius error from r_p,n, uncorrected and corrected."""
    before = np.array([f[1] for f in flown]) - nom.r_pn
    after = np.array([_flown_perilune(req, body, nom.t, _kicked(x, dv), nom.limit)[1]
                      for x, dv in zip(members, member_dv, strict=True)]) - nom.r_pn
    return _errors({"uncorrected": before, "approach": after})


def _errors(errors: dict[str, np.ndarray]) -> dict[str, Any]:
    return {"perilune_error_rms_km": {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errors.items()},
            "perilune_error_max_km": {k: float(np.max(np.abs(v))) for k, v in errors.items()}}


def _second_correction(req: Request, nom: _Nominal, star: np.ndarray) -> dict[str, Any]:
    """§4.5, onboard: ΔV_2 = g(K D_1 - D_2) [A6] along the direction normal to the nominal velocity here,
    D_1 as the first correction measured it, D_2 from this epoch's star angle (and range)."""
    p, body = req.params, req.target.body
    found = _latest(req, p.plugin, "first")
    if found is None:
        raise LawFailure(f"law {p.plugin}: `correction second` needs a first approach correction (a "
                      f"`law {p.plugin}` midcourse) before it")
    name, first = found
    direction = fixed_angle.approach_direction(nom.rel, getattr(p, "lambda"))
    second, calibration, ensemble = _calibrate_second(req, nom, star, first, direction)
    x_now, rel_now = _vehicle_state(req, body)
    theta, r_l, noise = _measure(req, rel_now, star)
    r_ln, th_n = float(np.linalg.norm(nom.rel[:3])), fixed_angle.star_angle(nom.rel, star)
    d_now = (fixed_angle.star_deviation_far(r_ln, theta, th_n) if r_l is None
             else fixed_angle.star_deviation(r_l, theta, r_ln, th_n))
    delta = second.k * first["d"] - d_now
    magnitude = second.table.lookup(delta)
    out: dict[str, Any] = {
        "dv_km_s": [float(c) for c in magnitude * direction], "correction": "second", "first": name,
        "k": second.k, "d1_km": first["d"], "d_km": d_now, "delta_d_km": delta,
        "theta_deg": math.degrees(theta), "theta_nominal_deg": math.degrees(th_n),
        "r_l_km": r_ln if r_l is None else r_l, "r_l_nominal_km": r_ln, "range_measured": r_l is not None,
        "t_to_perilune_h": (nom.t_p - nom.t) / HOUR, "lambda_deg": math.degrees(getattr(p, "lambda")),
        "direction_icrf": [float(c) for c in direction], "magnitude_m_s": magnitude * 1e3, **noise,
        "extrapolated": not (second.table.x[0] <= delta <= second.table.x[-1]), "calibration": calibration}
    out.update(_outcome(req, nom, x_now, direction, magnitude, None))
    out["ensemble"] = ensemble
    return out


def _calibrate_second(req: Request, nom: _Nominal, star: np.ndarray,
                      first: dict[str, Any], direction: np.ndarray,
                      ) -> tuple[fixed_angle.SecondCorrection, dict[str, Any], dict[str, Any]]:
    """§4.5, preflight: the first correction's members, each with its own first maneuver, flown on to this
    epoch; K from those on course (nearest r_p,n); their exact ΔV_2 along `direction` faired against δD."""
    p, body, center = req.params, req.target.body, req.propagator.center
    cal1 = first["calibration"]
    members = np.array([_coast(req.propagator, first["t"], _kicked(x, dv), (nom.t,))
                        for x, dv in zip(first["members"], first["member_dv"], strict=True)])
    d2 = np.array([_deviation(nom.rel, req.shift(x, nom.t, center, body), star, not p.measure_range)
                   for x in members])
    exact = np.array([_dv_to_perilune(req, body, nom, x, direction) for x in members])
    miss = np.abs(exact[:, 1] - nom.r_pn)
    on_course = miss <= np.quantile(miss, p.on_course)
    second = fixed_angle.calibrate_second_correction(cal1.d, d2, exact[:, 0], on_course, direction, p.degree)
    after = [_flown_perilune(req, body, nom.t, _kicked(x, second.dv(d1, d)), nom.limit)[1]
             for x, d1, d in zip(members, cal1.d, d2, strict=True)]
    table = second.table
    calibration = {"samples": len(members), "on_course": int(on_course.sum()), "degree": p.degree,
                   "rms_scatter_m_s": table.rms_scatter * 1e3,
                   "coefficients_m_s": [float(c) * 1e3 for c in table.coefficients],  # per km^k
                   "delta_d_km": [float(table.x[0]), float(table.x[-1])]}
    ensemble = _errors({"first": exact[:, 1] - nom.r_pn, "second": np.array(after) - nom.r_pn})
    return second, calibration, ensemble
