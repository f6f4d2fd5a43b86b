"""MAESTRO's fixed-target-energy guidance, raeb-maestro §2."""

from __future__ import annotations

from mis.stdlib.guidance_laws import LawFailure, Request, Solution, declare

PLUGIN = declare(
    __name__, "fixed_target_energy",
    "MAESTRO's fixed target energy: the aim point and the target's c3.",
    (), equivalent="3vbp")


def solve(request: Request) -> Solution:
    """The aim point at the target's c3 (stdlib/laws.py FixedTargetEnergy)."""
    from mis.stdlib import laws

    if request.target.c3 is None:
        raise LawFailure("fixed_target_energy needs the target's c3")
    law = laws.FixedTargetEnergy(request.aim(), request.target.c3)
    return laws.solution(law, request)
