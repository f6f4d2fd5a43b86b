"""STEAP's linear two-variable B-plane guidance (2VBP), steap-overview §6."""

from __future__ import annotations

from mis.stdlib.guidance_laws import Request, Solution, declare

PLUGIN = declare(
    __name__, "b_plane_2",
    'Linear two-variable B-plane guidance (STEAP 2VBP): the minimum-norm ΔV nulling the B·T, B·R '
    'deviation, arrival time free (7.37).',
    (), equivalent="2vbp", linear=True)


def solve(request: Request) -> Solution:
    """ΔV̂ = Γ δX̂ (STEAP (7.24)) of the estimated deviation from the targeted nominal, completed
    nonlinearly in a simulated sample (Request.completed); zero on the nominal."""
    dv, completion = request.completed()
    return Solution(dv, report={} if completion is None else {"completion": completion})
