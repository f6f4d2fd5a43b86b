"""NASA TN D-6461's approach guidance from the star-to-body angle (fixed-angle-guidance.md §4)."""

from __future__ import annotations

from mis.stdlib.catalog import Param
from mis.stdlib.guidance_laws import Request, Solution, declare

PLUGIN = declare(
    __name__, "fixed_angle_approach",
    "NASA TN D-6461's approach guidance: preflight, the perilune radius and "
    "speed of an ensemble of dispersed trajectories are faired against D, their deviation along the "
    "star line at the maneuver ([A1], or [A2] without a range). Onboard: D from the measured "
    "star-to-body angle, the faired r_p(D), V_p(D), and the closed-form ΔV [A3]-[A4] that puts that "
    "conic's perilune at r_p,n (the target's r_ca, else the nominal's), along the fixed direction at λ "
    "from the nominal selenocentric velocity. `correction second`: the K-ratio correction "
    "ΔV_2 = g(K D_1 − D_2) [A6]. The nominal is the coast from the initial state; r_p, V_p are flown "
    "to closest approach in the mission's propagator.", (
        Param("star", "star", "The measurement star: near the nominal orbit plane (within about 30 deg) "
              "and about 90 deg from the nominal range vector at the sphere of influence (TN §4.1)."),
        Param("lambda", "angle", "λ: the ΔV direction's angle from the nominal selenocentric velocity "
              "at the maneuver, in the nominal plane toward the radius vector (TN: 90 deg, near "
              "optimum).", 1.5707963267948966, gt=0.0, le=3.141592653589793),
        Param("correction", "choice", "`first`: the approach maneuver from D; `second`: the K-ratio "
              "second correction, with D_1 and the calibration members of the latest first correction "
              "before it.", "first", choices=("first", "second")),
        Param("measure_range", "bool", "D by [A1] with the measured selenocentric range (needed close "
              "to the Moon; from the subtended angle), else by [A2] from the star angle alone (near the "
              "SOI).", False),
        Param("dispersion", "choice", "The calibration members: deviations (`spherical`: "
              "sigma_position, sigma_velocity per axis; `covariance`: the initial state's) added to the "
              "nominal at `disperse_at`, or `midcourse`: the ensemble of the latest `law fixed_angle` "
              "midcourse, each member with its fixed-angle ΔV (the TN's trajectories). Not used by a "
              "second correction.", "spherical", choices=("spherical", "covariance", "midcourse")),
        Param("disperse_at", "duration", "When the deviations are added, from the initial state.", 0.0,
              ge=0.0),
        Param("sigma_position", "length", "1-sigma per axis of the members' position deviation.", 10.0,
              ge=0.0),
        Param("sigma_velocity", "velocity", "1-sigma per axis of the members' velocity deviation.",
              0.001, ge=0.0),
        Param("samples", "int", "Calibration ensemble size (spherical, covariance).", 100, gt=3),
        Param("seed", "int", "Seed of the calibration ensemble: the same preflight tables in every run "
              "and sample.", 0, ge=0),
        Param("degree", "int", "Degree of the polynomials faired through r_p(D) and V_p(D) (second "
              "correction: ΔV_2(δD)).", 1, ge=1, le=5),
        Param("on_course", "float", "Second correction: the fraction of calibration members nearest "
              "r_p,n after the first maneuver taken as on course for K (TN §4.5: on or very near the "
              "faired line).", 0.2, gt=0.0, le=1.0),
        Param("fold", "bool", "Add ΔV_add = fold_ratio (∂ΔV/∂r_p) Δr_T,pf to the magnitude [M8]-[M9] "
              "(the omitted second midcourse), Δr_T,pf measured by the latest `law fixed_angle` "
              "midcourse.", False),
        Param("fold_ratio", "float", "Δr_p/Δr_T,pf of the fold (TN fig. 18: -0.065).", -0.065),
        Param("angle_sigma", "angle", "1-sigma noise of the measured star-to-body angle (simulate mode; "
              "TN: 10 arcsec).", 0.0, ge=0.0),
        Param("range_sigma", "length", "1-sigma noise of the measured selenocentric range, with "
              "measure_range (simulate mode).", 0.0, ge=0.0)),
    equivalent="fta")


def solve(request: Request) -> Solution:
    """The ΔV and its report (stdlib/fixed_angle_guidance.py fixed_angle_approach_correction)."""
    import numpy as np

    from mis.stdlib.fixed_angle_guidance import fixed_angle_approach_correction

    report = fixed_angle_approach_correction(request)
    return Solution(np.array(report.pop("dv_km_s")), report=report)
