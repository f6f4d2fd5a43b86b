"""Minimum total ΔV over several impulses by second-order cone programming (stdlib/convex.py)."""

from __future__ import annotations

from mis.stdlib.catalog import Param
from mis.stdlib.guidance_laws import LawFailure, Request, Solution, declare

PLUGIN = declare(
    __name__, "convex_multi_impulse",
    "Minimum total ΔV Σ|ΔV_k| over impulses at the midcourse and `impulses` - 1 later epochs `spacing` "
    "apart, subject to the STM-linearised targets (a second-order cone program in cvxpy, DPP: compiled "
    "once), re-linearised to nonlinear convergence and handed to the targeter if still out of tolerance. "
    "Never worse than one impulse at any of the epochs.", (
        Param("impulses", "int", "Number of candidate impulses, the first at the midcourse.", 3, ge=1, le=6),
        Param("spacing", "duration", "Time between candidate impulses.", 86400.0, gt=0.0),
        Param("tolerance", "length", "Largest miss of a length target (km); angles to tolerance / "
              "1000 km rad.", 0.01, gt=0.0),
        Param("trust_radius", "velocity", "Largest change per ΔV component per convex step.", 0.05,
              gt=0.0)))

NEGLIGIBLE_DV = 1e-6  # km/s: a convex impulse below 1 mm/s is the solver's round-off, not a burn


def solve(request: Request) -> Solution:
    """The first impulse now, the others (above NEGLIGIBLE_DV) as later burns; every impulse reported."""
    import numpy as np

    from mis.stdlib import convex
    from mis.stdlib.propagators.base import PropagationError
    from mis.stdlib.timescales import et_to_iso

    p = request.params
    aim = request.aim()
    flyby = request.flyby()
    names = list(aim)
    tol = np.array([p.tolerance / 1000.0 if n == "inclination" else p.tolerance for n in names])
    times = [request.et + k * p.spacing for k in range(p.impulses)]

    def final(t_k: float, x_k: np.ndarray) -> np.ndarray:
        return flyby.problem(request.propagator, t_k, x_k, aim).residual(np.zeros(3))

    seq = convex.ImpulseSequence(request.propagator, request.et, request.x, times, final)
    try:
        res = convex.correct_multi_impulse(seq, tol, trust_radius=p.trust_radius)
    except (PropagationError, ValueError, np.linalg.LinAlgError) as exc:
        raise LawFailure(f"midcourse '{request.event}' (convex_multi_impulse): {exc}") from None
    if not res.converged:
        reason = res.reason or "the nonlinear miss is out of tolerance"
        return Solution(np.zeros(3), converged=False, reason=reason)
    report = {"impulses": [{"utc": et_to_iso(t), "dv_m_s": float(np.linalg.norm(d) * 1e3)}
                           for t, d in zip(res.times, res.dvs, strict=True)],
              "total_dv_m_s": float(res.total * 1e3), "iterations": int(res.iterations)}
    later = tuple((f"impulse_{k}", float(t), np.asarray(d, dtype=float))
                  for k, (t, d) in enumerate(zip(res.times[1:], res.dvs[1:], strict=True), start=2)
                  if np.linalg.norm(d) >= NEGLIGIBLE_DV)
    return Solution(np.asarray(res.dvs[0], dtype=float), converged=True, later=later, report=report)
