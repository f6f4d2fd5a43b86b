"""STEAP's linear three-variable B-plane guidance (3VBP), steap-overview §6."""

from __future__ import annotations

from mis.stdlib.guidance_laws import Request, Solution, declare

PLUGIN = declare(
    __name__, "b_plane_3",
    'Linear three-variable B-plane guidance (STEAP 3VBP): B·T, B·R and the SOI time, η by '
    'differencing (7.31).',
    (), equivalent="3vbp", linear=True)


def solve(request: Request) -> Solution:
    """ΔV̂ = Γ δX̂ (STEAP (7.24)) of the estimated deviation from the targeted nominal: zero on the nominal."""
    import numpy as np

    dx_hat = request.estimated_deviation()
    return Solution(np.zeros(3) if dx_hat is None else request.policy().dv(dx_hat))
