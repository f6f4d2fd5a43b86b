"""MAESTRO's variable-target-energy guidance (VTE), raeb-maestro §2."""

from __future__ import annotations

from mis.stdlib.guidance_laws import ORBIT_PARAMS, Request, Solution, declare

PLUGIN = declare(
    __name__, "variable_target_energy",
    "MAESTRO's VTE: the aim point and the arrival energy at which the solid retro circularises at "
    "orbit_radius (the retro's ΔV follows the mass left).",
    ORBIT_PARAMS[::2], equivalent="3vbp")


def solve(request: Request) -> Solution:
    """The aim point and the energy the retro circularises (stdlib/laws.py VariableTargetEnergy)."""
    from mis.stdlib import laws

    p = request.params
    law = laws.VariableTargetEnergy(request.aim(), p.orbit_radius, request.retro())
    return laws.solution(law, request)
