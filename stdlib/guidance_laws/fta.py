"""STEAP's linear fixed-time-of-arrival guidance (FTA), steap-overview §6."""

from __future__ import annotations

from mis.stdlib.guidance_laws import Request, Solution, declare

PLUGIN = declare(
    __name__, "fta",
    'Linear fixed-time-of-arrival guidance (STEAP FTA): ΔV = Γ δX̂ nulls the closest-approach '
    'position deviation at the nominal t_CA, Γ = [−φ2⁻¹φ1 | −I] (7.28).',
    (), equivalent="fta", linear=True)


def solve(request: Request) -> Solution:
    """ΔV̂ = Γ δX̂ (STEAP (7.24)) of the estimated deviation from the targeted nominal, completed
    nonlinearly in a simulated sample (Request.completed); zero on the nominal."""
    dv, completion = request.completed()
    return Solution(dv, report={} if completion is None else {"completion": completion})
