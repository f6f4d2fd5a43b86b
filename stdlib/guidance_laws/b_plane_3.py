"""STEAP's linear three-variable B-plane guidance (3VBP), steap-overview §6."""

from __future__ import annotations

from mis.stdlib.guidance_laws import declare, solve_linear

PLUGIN = declare(
    __name__, "b_plane_3",
    'Linear three-variable B-plane guidance (STEAP 3VBP): B·T, B·R and the SOI time, η by '
    'differencing (7.31).',
    (), equivalent="3vbp", linear=True)

solve = solve_linear
