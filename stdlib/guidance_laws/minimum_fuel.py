"""MAESTRO's minimum midcourse fuel guidance (MFG), raeb-maestro §2."""

from __future__ import annotations

from mis.stdlib.guidance_laws import Request, Solution, declare

PLUGIN = declare(
    __name__, "minimum_fuel",
    "MAESTRO's minimum midcourse fuel (MFG): the least ΔV reaching the aim point (B·T, B·R or r_ca "
    'and inclination), arrival time free (critical-plane projection).',
    (), equivalent="2vbp")


def solve(request: Request) -> Solution:
    """The least ΔV to the aim point (stdlib/laws.py MinimumMidcourseFuel)."""
    from mis.stdlib import laws


    law = laws.MinimumMidcourseFuel(request.aim())
    return laws.solution(law, request)
