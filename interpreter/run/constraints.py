"""MAESTRO's maneuver constraints (raeb-maestro §3.1: "the spin-axis/Sun angle must stay within an
allowed range at every maneuver ... tracking visibility must be ensured in the vicinity of every
maneuver"), evaluated at the ignition of every executed burn: the value, the limits, the margin and
whether it is violated, for the event's record (`constraints`) and a warning when violated.

The constraints of a burn are its event's `constraints` over the spacecraft's, statement by statement
(the spacecraft's hold for the burns of its own engines and motors: a `maneuver` without an engine
is an external ΔV, such as an injection error);
a burn another event scheduled (an insertion's execution, a trim's impulses, a midcourse executed
later) takes those of the event that scheduled it. The thrust axis is the ΔV's direction (the
attitude of a finite burn)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.frontend.graph import Node
from mis.interpreter.frontend.model.scenario import Constraints, Scenario, Station
from mis.interpreter.run.context import RunContext
from mis.stdlib.maneuver_geometry import station_view, sun_angle
from mis.stdlib.measurements import GeocentricStation, GeodeticStation
from mis.stdlib.timescales import et_to_iso


def station_model(st: Station) -> GeodeticStation | GeocentricStation:
    """The numeric station of a declaration (stdlib.measurements)."""
    return GeocentricStation() if st.geocentric else GeodeticStation(st.lat, st.lon, st.alt)


def source_event(s: Scenario, node: Node) -> Any:
    """The written event whose statements hold for a node: itself, or the event that scheduled it."""
    parent = getattr(node.event, "parent", None)
    return s.event(parent) if node.kind == "burn" and parent is not None else node.event


def constraints_of(s: Scenario, node: Node) -> Constraints | None:
    """The event's constraints over its spacecraft's, statement by statement (None: none declared)."""
    event = source_event(s, node)
    own = getattr(event, "constraints", None)
    sc = s.vehicle(getattr(event, "vehicle", None))
    # the spacecraft's hold for its own propulsion: a ΔV without an engine or motor is external
    propelled = getattr(event, "engine", None) is not None or getattr(event, "motor", None) is not None
    base = sc.constraints if sc is not None and propelled else None
    if own is None and base is None:
        return None
    pick = lambda key, empty: next((getattr(c, key) for c in (own, base)  # noqa: E731
                                    if c is not None and getattr(c, key) != empty), empty)
    return Constraints(sun_angle=pick("sun_angle", None), visible=pick("visible", []))


def thrust_axis(data: dict[str, Any]) -> np.ndarray | None:
    """The ICRF thrust axis of an executed burn's record (None: no burn)."""
    if data.get("executed") is False or data.get("skipped") or data.get("dv_km_s") is None:
        return None
    att = data.get("attitude")
    if isinstance(att, dict) and att.get("frame") == "ICRF" and att.get("ra_deg") is not None:
        ra, dec = math.radians(att["ra_deg"]), math.radians(att["dec_deg"])
        return np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])
    dv = np.asarray(data["dv_km_s"], float)
    n = float(np.linalg.norm(dv))
    return dv / n if n > 0.0 else None


def sun_angle_at(ctx: RunContext, et: float, x: np.ndarray, axis: np.ndarray) -> float:
    """The spin-axis/Sun angle (rad) of the vehicle at (et, x) (x relative to the propagator's centre)."""
    sun = ctx.env.state("Sun", ctx.propagator.center, et)[:3] if ctx.propagator.center != "Sun" else np.zeros(3)
    return sun_angle(axis, sun - x[:3])


def station_geometry(ctx: RunContext, st: Station, et: float, x: np.ndarray) -> dict[str, Any]:
    """Elevation, azimuth, range and range rate of the vehicle from a station, and its visibility."""
    view = station_view(ctx.shift(x, et, ctx.propagator.center, "Earth"), station_model(st), et,
                        ctx.env.earth_orientation)
    visible = view.elevation is None or view.elevation >= st.min_elevation
    deg = lambda a: None if a is None else math.degrees(a)  # noqa: E731
    return {"elevation_deg": deg(view.elevation), "azimuth_deg": deg(view.azimuth),
            "min_elevation_deg": math.degrees(st.min_elevation), "range_km": view.range,
            "range_rate_km_s": view.range_rate, "visible": visible}


def evaluate(ctx: RunContext, node: Node, data: dict[str, Any], et: float,
             x: np.ndarray | None) -> tuple[dict[str, Any] | None, list[str]]:
    """The `constraints` record of an executed burn at its ignition (et, x), and the warnings of the
    violated ones; (None, []) when the node is no burn or has no constraints."""
    c = constraints_of(ctx.scenario, node)
    axis = thrust_axis(data) if x is not None else None
    if c is None or axis is None or (c.sun_angle is None and not c.visible):
        return None, []
    out: dict[str, Any] = {}
    warnings = []
    if c.sun_angle is not None:
        value, lo, hi = sun_angle_at(ctx, et, x, axis), c.sun_angle.low, c.sun_angle.high
        margin = min(value - lo, hi - value)
        out["sun_angle"] = {"value_deg": math.degrees(value), "min_deg": math.degrees(lo),
                            "max_deg": math.degrees(hi), "margin_deg": math.degrees(margin),
                            "violated": margin < 0.0}
        if margin < 0.0:
            warnings.append(f"{node.name}: the spin-axis/Sun angle {math.degrees(value):.2f} deg is outside "
                            f"{math.degrees(lo):g} to {math.degrees(hi):g} deg")
    if c.visible:
        stations = {st.name: st for st in ctx.scenario.stations}
        views = {name: station_geometry(ctx, stations[name], et, x) for name in c.visible}
        margins = {n: (math.inf if v["elevation_deg"] is None else v["elevation_deg"] - v["min_elevation_deg"])
                   for n, v in views.items()}
        for n, v in views.items():
            v["margin_deg"] = None if math.isinf(margins[n]) else margins[n]
        best = max(margins.values())
        out["visibility"] = {"stations": views, "visible": [n for n, v in views.items() if v["visible"]],
                             "margin_deg": None if math.isinf(best) else best, "violated": best < 0.0}
        if best < 0.0:
            warnings.append(f"{node.name}: no station of {', '.join(c.visible)} sees the vehicle at ignition "
                            f"(best elevation margin {best:.2f} deg)")
    violated = any(part["violated"] for part in out.values())
    return {"et": et, "utc": et_to_iso(et), **out, "violated": violated}, warnings
