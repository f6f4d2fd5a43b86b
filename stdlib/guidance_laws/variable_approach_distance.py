"""MAESTRO's variable-approach-distance guidance (VAD, overburn), raeb-maestro §2."""

from __future__ import annotations

from mis.stdlib.guidance_laws import ORBIT_PARAMS, Request, Solution, declare

PLUGIN = declare(
    __name__, "variable_approach_distance",
    "MAESTRO's VAD (overburn): the periapsis below orbit_radius that lets an in-plane retro at "
    'orbit_radius circularise there.',
    ORBIT_PARAMS, equivalent="3vbp")


def solve(request: Request) -> Solution:
    """The periapsis an in-plane retro needs (stdlib/laws.py VariableApproachDistance)."""
    from mis.stdlib import laws

    p = request.params
    law = laws.VariableApproachDistance(p.orbit_radius, p.orbit_inclination, request.retro())
    return laws.solution(law, request)
