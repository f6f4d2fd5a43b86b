"""MAESTRO's variable-target-inclination guidance (VTI, overburn), raeb-maestro §2."""

from __future__ import annotations

from mis.stdlib.guidance_laws import ORBIT_PARAMS, Request, Solution, declare

PLUGIN = declare(
    __name__, "variable_target_inclination",
    "MAESTRO's VTI (overburn): the aim that lets an out-of-plane retro at periapsis give the circle "
    '(orbit_radius, orbit_inclination).',
    ORBIT_PARAMS, equivalent="3vbp")


def solve(request: Request) -> Solution:
    """The aim an out-of-plane retro needs (stdlib/laws.py VariableTargetInclination)."""
    from mis.stdlib import laws

    p = request.params
    law = laws.VariableTargetInclination(p.orbit_radius, p.orbit_inclination, request.retro())
    return laws.solution(law, request)
