"""MAESTRO's fixed-time-of-arrival guidance (FTA), raeb-maestro §2."""

from __future__ import annotations

from mis.stdlib.guidance_laws import LawFailure, Request, Solution, declare

PLUGIN = declare(
    __name__, "fixed_time_of_arrival",
    "MAESTRO's FTA: the aim point and the target's t_ca.",
    (), equivalent="fta")


def solve(request: Request) -> Solution:
    """The aim point at the target's t_ca (stdlib/laws.py FixedTimeOfArrival)."""
    from mis.stdlib import laws

    if request.target.t_ca is None:
        raise LawFailure("fixed_time_of_arrival needs the target's t_ca")
    law = laws.FixedTimeOfArrival(request.aim(), request.time(request.target.t_ca))
    return laws.solution(law, request)
