"""STEAP's linear two-variable B-plane guidance (2VBP), steap-overview §6."""

from __future__ import annotations

from mis.stdlib.guidance_laws import declare, solve_linear

PLUGIN = declare(
    __name__, "b_plane_2",
    'Linear two-variable B-plane guidance (STEAP 2VBP): the minimum-norm ΔV nulling the B·T, B·R '
    'deviation, arrival time free (7.37).',
    (), equivalent="2vbp", linear=True)

solve = solve_linear
