"""STEAP's linear three-variable B-plane guidance (3VBP), steap-overview §6."""

from __future__ import annotations

from mis.stdlib.guidance_laws import Request, Solution, declare

PLUGIN = declare(
    __name__, "b_plane_3",
    'Linear three-variable B-plane guidance (STEAP 3VBP): B·T, B·R and the SOI time, η by '
    'differencing (7.31).',
    (), equivalent="3vbp", linear=True)


def solve(request: Request) -> Solution:
    """ΔV̂ = Γ δX̂ (STEAP (7.24)) of the estimated deviation from the targeted nominal, completed
    nonlinearly in a simulated sample (Request.completed); zero on the nominal."""
    dv, completion = request.completed()
    return Solution(dv, report={} if completion is None else {"completion": completion})
