"""STEAP's linear fixed-time-of-arrival guidance (FTA), steap-overview §6."""

from __future__ import annotations

from mis.stdlib.guidance_laws import declare, solve_linear

PLUGIN = declare(
    __name__, "fta",
    'Linear fixed-time-of-arrival guidance (STEAP FTA): ΔV = Γ δX̂ nulls the closest-approach '
    'position deviation at the nominal t_CA, Γ = [−φ2⁻¹φ1 | −I] (7.28).',
    (), equivalent="fta", linear=True)

solve = solve_linear
