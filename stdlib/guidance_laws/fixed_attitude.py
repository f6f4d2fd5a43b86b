"""ΔV along a fixed inertial attitude (the spin axis): MAESTRO's fixed-attitude midcourse, raeb-maestro §2."""

from __future__ import annotations

from mis.stdlib.catalog import Param
from mis.stdlib.guidance_laws import Request, Solution, declare

PLUGIN = declare(
    __name__, "fixed_attitude",
    "ΔV along a fixed inertial attitude (spin axis): the ignition delay and magnitude scanned, the least "
    "B-plane miss refined.", (
        Param("ra", "angle", "Right ascension of the thrust direction (ICRF)."),
        Param("dec", "angle", "Declination of the thrust direction (ICRF)."),
        Param("max_delay", "duration", "Latest ignition after the event.", 0.0, ge=0.0),
        Param("delay_steps", "int", "Ignition delays scanned.", 1, gt=0),
        Param("max_dv", "velocity", "Largest |ΔV| scanned (both signs).", 0.05, gt=0.0),
        Param("dv_steps", "int", "Magnitudes scanned.", 41, gt=1)))


def solve(request: Request) -> Solution:
    """The scanned and refined delay and magnitude along (ra, dec) (stdlib/laws.py FixedAttitude)."""
    import math

    import numpy as np

    from mis.stdlib import laws


    p = request.params
    direction = np.array([math.cos(p.dec) * math.cos(p.ra), math.cos(p.dec) * math.sin(p.ra),
                          math.sin(p.dec)])
    law = laws.FixedAttitude(request.aim(), direction, np.linspace(0.0, p.max_delay, p.delay_steps),
                             np.linspace(-p.max_dv, p.max_dv, p.dv_steps))
    return laws.solution(law, request)
