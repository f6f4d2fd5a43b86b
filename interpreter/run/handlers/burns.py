"""Impulses scheduled by other events (an insertion's execution, the burns of a trim) and their
fuel accounting. A scheduled burn is a node of the event graph like any other: the graph
stays the one record of what happens (docs/architecture.md)."""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field

from mis.interpreter.run.context import Failure, RunContext, body_frame_state, vehicle_elements
from mis.interpreter.frontend.graph import Node
from mis.interpreter.frontend.model.kinds import event_kind
from mis.interpreter.frontend.model.scenario import EventBase, Spacecraft
from mis.interpreter.frontend.model.types import TimeSpec
from mis.stdlib import trims
from mis.stdlib.burns import Engine, PiecewiseLinear, fuel_for_dv

G0 = 9.80665e-3  # km/s^2, standard gravity (rocket equation)


@event_kind("mis.interpreter.run.handlers.burns:handle_burn", written=False)
class ScheduledBurn(EventBase):
    """An impulse that a handler scheduled (not written in a .mis file)."""

    kind: Literal["burn"] = "burn"
    dv: tuple[float, float, float] = Field(description="The impulse, ICRF (km/s).")
    parent: str = Field(description="The event that scheduled it.")
    isp: float | None = Field(None, description="Isp for the rocket equation (s); none: no fuel accounting.")
    propellant: float | None = Field(None, description="A solid motor's whole propellant (kg).")
    jettison: float = Field(0.0, description="Mass dropped after the burn (kg).")
    attitude: str = Field("", description="How the direction was chosen.")
    recipe: Literal["fixed", "apsis", "plane", "circularize", "circular_in_plane", "sun"] = Field(
        "fixed", description="fixed: `dv` as planned; else computed from the state the burn meets.")
    body: str | None = Field(None, description="The body of a closed-loop burn.")
    radius: float | None = Field(None, description="The desired radius of a closed-loop burn (km).")
    inclination: float | None = Field(None, description="The desired inclination (rad, body equator).")


def schedule_burn(ctx: RunContext, parent: Node, label: str, et: float, dv: np.ndarray, **fields: Any) -> Node:
    """Add a burn node at `et` to the graph, ordered after its parent at equal epochs."""
    name = f"{parent.name}_{label}"
    # a burn at a geometric event not yet located (et nan) is timed by its node's root, not by T0
    offset = et - ctx.scenario.mission.epoch.et if math.isfinite(et) else 0.0
    event = ScheduledBurn(name=name, time=TimeSpec(base="T0", offset=offset),
                          dv=tuple(float(c) for c in dv), parent=parent.name, **fields)
    node = Node(name, "burn", event, order=0, et=et, after={parent.name})
    ctx.schedule(node)
    return node


def apply_impulse(ctx: RunContext, dv: np.ndarray, *, isp: float | None = None, propellant: float | None = None,
                  jettison: float = 0.0, engine: Engine | None = None) -> dict[str, Any]:
    """v+ = v- + ΔV (STEAP (4.59)) and the mass after it; the record fields of the burn (with the
    burn time the engine's flow would need for it)."""
    v = ctx.vehicle
    out: dict[str, Any] = {"dv_km_s": [float(c) for c in dv], "dv_m_s": float(np.linalg.norm(dv) * 1e3)}
    if engine is not None and v.mass is not None:
        out["burn_s"] = float(engine.burn_time(v.mass, float(np.linalg.norm(dv))))
    out.update(ctx.strategy.impulse(dv))  # the actual impulse with execution errors, or their statistics
    v.x = v.x.copy()
    v.x[3:] += dv
    if v.mass is not None:
        if propellant is not None:
            fuel = propellant
        elif isp is not None:
            fuel = fuel_for_dv(v.mass, float(np.linalg.norm(dv)), isp)
        else:
            fuel = None
        if fuel is not None:
            if fuel >= v.mass:
                raise Failure(f"the burn needs {fuel:.2f} kg of propellant but the vehicle has {v.mass:.2f} kg",
                              v.et)
            out["fuel_kg"] = float(fuel)
            v.mass = float(v.mass - fuel - jettison)
    out["mass_kg"] = v.mass
    return out


def handle_burn(ctx: RunContext, node: Node) -> dict[str, Any]:
    e: ScheduledBurn = node.event  # type: ignore[assignment]
    dv = np.array(e.dv) if e.recipe == "fixed" else closed_loop_dv(ctx, e)
    out = apply_impulse(ctx, dv, isp=e.isp, propellant=e.propellant, jettison=e.jettison)
    out.update(parent=e.parent, attitude=e.attitude, elements=vehicle_elements(ctx, ctx.vehicle))
    return out


def engine_isp(sc: Spacecraft | None, engine: str | None) -> float | None:
    if sc is None or engine is None:
        return None
    found = next((en for en in sc.engines if en.name == engine), None)
    return found.isp if found is not None else None


def engine_model(sc: Spacecraft | None, engine: str | None) -> Engine | None:
    """The engine's thrust and flow over burn time (stdlib.burns.Engine), if its profiles say them."""
    found = next((en for en in sc.engines if en.name == engine), None) if sc is not None and engine else None
    if found is None or (found.flow is None and found.thrust is None):
        return None
    if found.flow is not None:
        return Engine(isp=found.isp, flow=PiecewiseLinear(found.flow.times, found.flow.values))
    return Engine(isp=found.isp, thrust=PiecewiseLinear(found.thrust.times, found.thrust.values))


def solid_dv(sc: Spacecraft | None, motor: str, mass: float | None) -> tuple[float, dict[str, Any]]:
    """A solid motor's ΔV (fixed `delta_v`, or from Isp and propellant by the rocket equation at
    the mass at ignition) and the burn fields for its fuel accounting."""
    m = next(mo for mo in sc.motors if mo.name == motor) if sc is not None else None
    if m is None:
        raise Failure(f"no motor '{motor}' on the vehicle", None)
    extra = {"propellant": m.propellant, "jettison": m.jettison or 0.0}
    if m.delta_v is not None:
        return m.delta_v, extra
    if m.isp is not None and m.propellant is not None and mass is not None:
        return m.isp * G0 * math.log(mass / (mass - m.propellant)), extra
    raise Failure(f"motor '{motor}' needs `delta_v`, or `isp` and `propellant` with a known vehicle mass", None)


def closed_loop_dv(ctx: RunContext, e: ScheduledBurn) -> np.ndarray:
    """The impulse of a trim burn from the state it meets (ICRF)."""
    v, body = ctx.vehicle, e.body
    mu = ctx.env.gm(body)
    x, rot = body_frame_state(ctx, body, v.et, v.x)
    r, vel = x[:3], x[3:]
    rn = float(np.linalg.norm(r))
    if e.recipe == "apsis":  # the opposite apsis to the desired radius
        v_new = math.sqrt(2.0 * mu * (1.0 / rn - 1.0 / (rn + e.radius)))
        dv = (v_new / float(np.linalg.norm(vel)) - 1.0) * vel
    elif e.recipe == "plane":
        options = []
        for sign in (1.0, -1.0):
            cur = math.acos(np.clip(np.cross(r, vel)[2] / np.linalg.norm(np.cross(r, vel)), -1, 1))
            v_plus = trims.plane_change_velocity(r, vel, sign * abs(e.inclination - cur))
            h = np.cross(r, v_plus)
            options.append((abs(math.acos(np.clip(h[2] / np.linalg.norm(h), -1, 1)) - e.inclination), v_plus - vel))
        dv = min(options, key=lambda o: o[0])[1]
    elif e.recipe == "sun":  # Sun's first impulse from the state met (raeb-maestro §1.7 steps 1-9)
        try:
            dv = trims.sun_transfer(mu, x, e.radius, e.inclination).dv1_vec
        except ValueError as err:
            raise Failure(f"burn '{e.name}': {err}", v.et, e.name) from None
    elif e.recipe == "circularize":
        h = np.cross(r, vel)
        dv = math.sqrt(mu / rn) * np.cross(h / np.linalg.norm(h), r / rn) - vel
    else:  # circular_in_plane: circular, in the plane of the desired inclination nearest the current one
        h = np.cross(r, vel)
        planes = trims.desired_normals(r / rn, np.array([0.0, 0.0, 1.0]), e.inclination)
        if not planes:
            raise Failure(f"no orbit of inclination {math.degrees(e.inclination):.3f} deg passes through the "
                          "vehicle's position", v.et, e.name)
        h_d = max(planes, key=lambda n: float(n @ h))
        dv = math.sqrt(mu / rn) * np.cross(h_d, r / rn) - vel
    return rot.T @ dv

