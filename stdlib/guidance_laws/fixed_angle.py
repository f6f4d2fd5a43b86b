"""NASA TN D-6461's fixed-angle onboard midcourse (fixed-angle-guidance.md §3)."""

from __future__ import annotations

from mis.stdlib.catalog import Param
from mis.stdlib.guidance_laws import Request, Solution, declare

PLUGIN = declare(
    __name__, "fixed_angle",
    "NASA TN D-6461's fixed-angle onboard midcourse: preflight, an ensemble of "
    "injection-perturbed coasts gets its exact fixed-time-of-arrival ΔV toward the nominal at the aim "
    "time (eqs. (1)-(2)); one inertial direction u (their principal axis) and the gain g(Δr) along it, "
    "faired against the range deviation at the fix, are tabulated. Onboard: ΔV = g(r_m − r_n(T_pf)) u. "
    "The nominal is the coast from the initial state.", (
        Param("fix_time", "duration", "T_pf: the position fix (range measurement), from the initial "
              "state (TN: 9.5 h); at or before the midcourse.", gt=0.0),
        Param("aim", "choice", "The aim point T_S on the nominal: its closest approach to the target "
              "body (nominal perilune, the TN's usual choice), its SOI entry, or `aim_time`.",
              "closest_approach", choices=("closest_approach", "soi_entry", "time")),
        Param("aim_time", "duration", "T_S from the initial state, for `aim time`.", 0.0, ge=0.0),
        Param("samples", "int", "Calibration ensemble size.", 100, gt=3),
        Param("dispersion", "choice", "The ensemble's injection errors: spherical (sigma_position, "
              "sigma_velocity per axis) or the initial state's covariance.", "spherical",
              choices=("spherical", "covariance")),
        Param("sigma_position", "length", "1-sigma per axis of the injection position error (TN: "
              "about 3 km).", 3.0, gt=0.0),
        Param("sigma_velocity", "velocity", "1-sigma per axis of the injection velocity error (TN: "
              "about 3 m/s).", 0.003, gt=0.0),
        Param("degree", "int", "Degree of the polynomial faired through g(Δr).", 1, ge=1, le=5),
        Param("seed", "int", "Seed of the calibration ensemble: the same preflight tables in every "
              "run and sample.", 0, ge=0),
        Param("range_sigma", "length", "σ_r,mc: 1-sigma noise of the measured range (simulate mode; "
              "TN Table I: 0, 22, 44 km), and of the members' ranges of an approach calibration with "
              "`dispersion midcourse` (every mode).", 0.0, ge=0.0)),
    equivalent="fta")


def solve(request: Request) -> Solution:
    """The ΔV and its report (stdlib/fixed_angle_guidance.py fixed_angle_correction)."""
    import numpy as np

    from mis.stdlib.fixed_angle_guidance import fixed_angle_correction

    report = fixed_angle_correction(request)
    return Solution(np.array(report.pop("dv_km_s")), report=report)
