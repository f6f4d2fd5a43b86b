"""Initial states that are themselves a targeting problem: the lunar zero iterate (STEAP
PRELIM/ZERIT: LUNTAR, then MULTAR-style refinement in the mission's propagator). They are
solved before the event graph is built, because the injection epoch is part of the solution and
events may be timed from it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mis.interpreter.run.context import Failure
from mis.interpreter.frontend.model.scenario import LunarZeroIterateState, Scenario
from mis.stdlib.environment import Environment
from mis.stdlib.timescales import et_to_iso
from mis.stdlib.zero_iterate import LaunchSite, LunarTargets, lunar_zero_iterate, refine_lunar


@dataclass(frozen=True)
class SolvedInitial:
    et: float
    x: np.ndarray  # relative to the Earth, ICRF
    record: dict[str, Any]


def solve_initial_states(s: Scenario, env: Environment, propagator: Any) -> dict[str, SolvedInitial]:
    """The initial events whose state is a lunar zero iterate, solved. Failure if one does not converge."""
    out: dict[str, SolvedInitial] = {}
    for e in s.events:
        if e.kind == "initial" and isinstance(e.state, LunarZeroIterateState):
            out[e.name] = _lunar(e.name, e.state, env, propagator)
    return out


def _lunar(name: str, z: LunarZeroIterateState, env: Environment, propagator: Any) -> SolvedInitial:
    tg = z.target
    if tg.body != "Moon" or tg.t_ca is None or tg.r_ca is None or tg.inclination is None or tg.c3 is None:
        raise Failure("a lunar zero iterate needs a Moon target with t_ca, r_ca, inclination and c3", None, name)
    if tg.t_ca.base != "epoch":
        raise Failure("the zero iterate's t_ca must be an absolute epoch", None, name)
    site = LaunchSite(z.site_lat, z.site_lon, z.azimuth, z.parking_radius)
    targets = LunarTargets(tg.t_ca.epoch.et + tg.t_ca.offset, tg.r_ca, tg.inclination, c3=tg.c3)
    zero = lunar_zero_iterate(site, targets, ephemeris=env.ephemeris, mu_earth=env.gm("Earth"),
                              mu_moon=env.gm("Moon"), r_soi=env.soi("Moon"), short_coast=z.short_coast)
    if not zero.converged:
        raise Failure(f"the lunar zero iterate did not converge: {zero.reason}", None, name)
    t, x = zero.t_injection, zero.x_injection
    record: dict[str, Any] = {"zero_iterate": {
        "patched_conic_injection_utc": et_to_iso(zero.t_injection),
        "launch_utc": et_to_iso(zero.launch_time), "parking_coast_s": float(zero.coast),
        "launch_ra_deg": math.degrees(zero.launch_ra)}}
    if z.refine:
        if propagator.center != "Earth":
            raise Failure("refining a lunar zero iterate needs an Earth-centred propagator", None, name)
        refined = refine_lunar(zero, propagator)
        if not refined.result.converged:
            raise Failure(f"the refinement of the lunar zero iterate did not converge: {refined.result.reason}",
                          None, name)
        t, x = refined.t_injection, refined.x_injection
        v = refined.arrival.values
        record["zero_iterate"].update(
            refined=True, aim_iterations=int(refined.aim.iterations), multar_iterations=int(refined.result.iterations),
            arrival={"utc": et_to_iso(v["t_ca"]), "r_ca_km": float(v["r_ca"]),
                     "inclination_deg": math.degrees(v["inclination"]), "c3_km2_s2": float(v["c3"])})
    return SolvedInitial(t, np.asarray(x, dtype=float), record)
