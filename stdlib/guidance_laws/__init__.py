"""Guidance laws as plugins: one module of this package per law.

A law module declares the law and solves it. Its declaration, `PLUGIN = declare(__name__, name,
doc, params, equivalent=..., linear=...)`, is pure Python, so the front end (validation, the JSON
Schema, completion, hover, docs/plugins.md) knows the law without numpy; its `solve(request) ->
Solution` is what the midcourse event calls (interpreter/run/handlers/guidance.py), importing the
numerics it needs inside the function. Nothing else is registered anywhere: the catalogue finds
every module here (`discover`), and modules named by the environment variable `MIS_PLUGINS` or
the `mis.plugins` entry points the same way (stdlib/catalog.py).

- `equivalent`: the linear policy ('fta', '2vbp' or '3vbp', STEAP (7.28)-(7.37)) whose Γ gives the
  law's statistics in covariance mode (S, the statistical ΔV, W before and after, Q̃).
- `linear`: the law is that policy itself: ΔV = Γ δX̂ (7.24), zero on the nominal.

`Request` is what a law may ask of the run; `Solution` what it answers. A law that cannot be
applied raises `LawFailure`, which the run reports with the event and its epoch.
"""

from __future__ import annotations

import importlib
import math
import pkgutil
from dataclasses import dataclass, field
from typing import Any, Protocol

from mis.stdlib.catalog import Param, PluginSpec

POLICIES = ("fta", "2vbp", "3vbp")

# the circular orbit reached by a solid retro after the approach (MAESTRO's VTE, MTF, VTI, VAD)
ORBIT_PARAMS = (Param("orbit_radius", "length", "Radius of the circular orbit to reach after the retro.", gt=0.0),
                Param("orbit_inclination", "angle", "Its inclination to the target body's equator (0 to 180 deg).",
                      ge=0.0, le=math.pi),
                Param("motor", "motor", "The fixed-impulse solid retro (with isp and propellant)."))


class LawFailure(RuntimeError):
    """The law cannot be applied to this event (a missing input, an impossible geometry)."""


@dataclass(frozen=True)
class Solution:
    """A law's answer: the impulse now (km/s, ICRF), or at the later epoch `t` the law chose.

    converged: None for a law with no iteration; False with `reason` when the targeting failed.
    later: further impulses (name, epoch, ΔV) the midcourse schedules as burns (a multi-impulse law).
    report: the law's own fields of the event record (summary.json, /event).
    """

    dv: Any
    converged: bool | None = None
    reason: str | None = None
    t: float | None = None
    later: tuple[tuple[str, float, Any], ...] = ()
    report: dict[str, Any] = field(default_factory=dict)


class Request(Protocol):
    """What a law may ask of the run at its midcourse event (implemented by the interpreter).

    params: the law's validated parameters (one attribute per Param, mis units: km, s, kg, rad).
    target: the event's target block (body, r_ca, inclination, b_dot_t, b_dot_r, c3, t_ca, ...).
    event, vehicle: names; et: the epoch; x: the state the law acts on (the estimate in a
    simulated sample, else the nominal), relative to `propagator.center`; x_actual: the state
    onboard sensors see (the actual one in a sample); rng: the sample's generator, None outside
    a sample; actual_propagator: the actual world's; memory: what laws of earlier events of this
    run left, by event name; max_duration: the mission's propagation limit.
    """

    params: Any
    target: Any
    event: str
    vehicle: str
    et: float
    x: Any
    x_actual: Any
    rng: Any
    propagator: Any
    actual_propagator: Any
    memory: dict[str, dict[str, Any]]
    max_duration: float
    compute_only: bool

    def gm(self, body: str) -> float: ...
    def shift(self, x: Any, et: float, src: str, dst: str) -> Any: ...
    def flyby(self) -> Any: ...  # stdlib.laws.FlybyContext of the target body at this event
    def aim(self) -> dict[str, float]: ...  # r_ca and inclination, or b_dot_t and b_dot_r
    def time(self, spec: Any) -> float: ...  # the epoch of a time known before the run
    def retro(self) -> Any: ...  # stdlib.insertion.SolidRetro of the law's `motor`
    def policy(self) -> Any: ...  # the equivalent linear policy about the nominal (Γ, η)
    def estimated_deviation(self) -> Any: ...  # δX̂ from the targeted nominal, None outside a sample
    def completed(self) -> tuple[Any, dict | None]: ...  # Γ δX̂ completed nonlinearly (SIMUL), its report
    def initial(self) -> tuple[str, float, Any, Any]: ...  # (name, epoch, state, 6x6 covariance | None)
    def changed_velocity_between(self, t0: float, t1: float) -> list[str]: ...  # impulsive events run
    def star(self, name: str) -> Any: ...  # unit vector (ICRF) of a declared star


def declare(module: str, name: str, doc: str, params: tuple[Param, ...] = (), *, equivalent: str = "3vbp",
            linear: bool = False) -> PluginSpec:
    """The catalogue entry of the law solved by `module.solve`."""
    if equivalent not in POLICIES:
        raise ValueError(f"law {name}: equivalent must be one of {POLICIES}, not {equivalent!r}")
    return PluginSpec("law", name, doc, f"{module}:solve", params, equivalent=equivalent, linear=linear)


def solve_linear(request: Request) -> Solution:
    """A linear law's solution: ΔV̂ = Γ δX̂ (STEAP (7.24)) of the estimated deviation from the
    targeted nominal, completed nonlinearly in a simulated sample (Request.completed); zero on the
    nominal. The linear laws (fta, b_plane_2, b_plane_3) differ only in their policy."""
    dv, completion = request.completed()
    return Solution(dv, report={} if completion is None else {"completion": completion})


def discover() -> tuple[PluginSpec, ...]:
    """The laws of this package, one per public module, in name order."""
    found = []
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            found.append(importlib.import_module(f"{__name__}.{info.name}").PLUGIN)
    return tuple(found)
