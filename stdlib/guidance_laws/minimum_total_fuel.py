"""MAESTRO's minimum-total-fuel guidance (MTF), raeb-maestro §2."""

from __future__ import annotations

from mis.stdlib.guidance_laws import ORBIT_PARAMS, Request, Solution, declare

PLUGIN = declare(
    __name__, "minimum_total_fuel",
    "MAESTRO's MTF: the arrival time minimising midcourse plus trim fuel.",
    ORBIT_PARAMS, equivalent="3vbp")


def solve(request: Request) -> Solution:
    """The arrival time of least midcourse plus trim fuel (stdlib/laws.py MinimumTotalFuel)."""
    from mis.stdlib import laws

    p = request.params
    law = laws.MinimumTotalFuel(request.aim(), p.orbit_radius, p.orbit_inclination, request.retro())
    return laws.solution(law, request)
