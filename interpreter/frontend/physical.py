"""Check-time checks of a scenario's numbers against the bodies they name: what the model's field
bounds cannot say because it takes two fields, or a body constant, to say it.

- a radius inside its body: a target's `r_ca` (an altitude written as a radius: `r_ca 100 km`
  at the Moon), an insertion or trim orbit's radius or periapsis, a lunar zero iterate's
  parking orbit (an initial position inside its body is a run's reported failure, with its place);
- a radius given beside its altitude (`r_ca`, `altitude`) that is not the body's radius plus it;
- a second `terminate` event (a run has one end).

The radii are the bodies' equatorial radii (stdlib/bodies.py, a `body` declaration's `radius`
where given). Front end: pure Python, no numpy; runs in `session.finish`, so `mis check`,
`mis run` and the language server report the same.
"""

from __future__ import annotations

from mis.grammar.diagnostics import Diagnostic, Fix, Span
from mis.interpreter.frontend.model.base import MisModel
from mis.interpreter.frontend.model.scenario import Scenario
from mis.stdlib.bodies import BODIES


def check(s: Scenario) -> list[Diagnostic]:
    radii = {name: b.radius for name, b in BODIES.items()}
    radii.update({b.name: b.radius for b in s.bodies if b.radius is not None})
    out: list[Diagnostic] = []
    for e in s.events:
        target = getattr(e, "target", None)
        state = getattr(e, "state", None)
        if state is not None and getattr(state, "representation", None) == "lunar_zero_iterate":
            target = state.target
            if state.parking_radius <= radii["Earth"]:
                out.append(
                    _inside(
                        state,
                        "parking_radius",
                        state.parking_radius,
                        "Earth",
                        radii["Earth"],
                        "the parking orbit",
                    )
                )
        if target is not None and target.r_ca is not None and target.body in radii:
            if target.r_ca <= radii[target.body]:
                out.append(
                    _inside(
                        target, "r_ca", target.r_ca, target.body, radii[target.body], "the closest approach"
                    )
                )
        orbit = getattr(e, "orbit", None)
        if orbit is not None and orbit.center in radii:
            out.extend(_orbit(e.kind, orbit, radii[orbit.center]))
        for node in (target, orbit, state):
            if isinstance(node, MisModel):
                out.extend(_altitudes(node, radii))
    out.extend(_terminates(s))
    return out


def _inside(node: MisModel, field: str, radius: float, body: str, surface: float, what: str) -> Diagnostic:
    """`field` (a radius) is at or below the body's surface; the fixes read it as an altitude:
    written so (`r_ca altitude 100 km`; an orbit's own `altitude 100 km`), or as the radius."""
    span = node.span_of(field)
    meant = surface + radius
    written = f"altitude {radius:.6g} km" if field == "radius" else f"{field} altitude {radius:.6g} km"
    fixes = (
        (
            Fix(f"write {written} (a radius of {meant:.6g} km)", span, written),
            Fix(f"write {field} {meant:.6g} km ({radius:.6g} km above the surface)", span, f"{field} {meant:.6g} km"),
        )
        if _is_statement(span, node, field)
        else ()
    )
    return Diagnostic(
        f"{field} {radius:.6g} km puts {what} inside {body}: a radius is measured from the body's centre; "
        f"the surface is at {surface:.6g} km",
        span,
        code="inside-body",
        hints=(f"for {radius:.6g} km above the surface, write {written} (or {field} {meant:.6g} km)",),
        fixes=fixes,
    )


def _altitudes(node: MisModel, radii: dict[str, float]) -> list[Diagnostic]:
    """A radius given beside its altitude (the JSON form, or `r_ca 1900 km; altitude 100 km`)
    that is not the body's radius plus the altitude."""
    out = []
    for field, alt in type(node).altitudes.items():
        radius, h = getattr(node, field), getattr(node, alt.field)
        body = getattr(node, alt.body_field) if alt.body_field else alt.body
        if radius is None or h is None or body not in radii:
            continue
        if abs(radii[body] + h - radius) > 1e-9 * max(1.0, abs(radius)):
            out.append(Diagnostic(
                f"{field} {radius:.10g} km and {alt.field} {h:.10g} km disagree: {body}'s radius is "
                f"{radii[body]:.10g} km, so the altitude is a radius of {radii[body] + h:.10g} km",
                node.span_of(field),
                code="altitude-radius",
                hints=(f"give one of {field} and {alt.field}",),
            ))
    return out


def _is_statement(span: Span | None, node: MisModel, field: str) -> bool:
    """Whether the field's span is its own statement (`r_ca 100 km`), which a fix may rewrite
    whole; not when it is the node's span (JSON input, or a value given positionally)."""
    return span is not None and span != node.span_of()


def _orbit(kind: str, orbit: MisModel, surface: float) -> list[Diagnostic]:
    """An insertion or trim orbit whose radius (circular) or periapsis a (1 - e) is inside its body."""
    out = []
    radius = getattr(orbit, "radius", None)
    if radius is not None and radius <= surface:
        out.append(_inside(orbit, "radius", radius, orbit.center, surface, f"the {kind} orbit"))  # type: ignore[attr-defined]
    a, e = getattr(orbit, "a", None), getattr(orbit, "e", None)
    if a is not None and a * (1.0 - (e or 0.0)) <= surface:
        rp = a * (1.0 - (e or 0.0))
        out.append(
            Diagnostic(
                f"the {kind} orbit's periapsis a (1 - e) = {rp:.6g} km is inside {orbit.center} "  # type: ignore[attr-defined]
                f"(radius {surface:.6g} km)",
                orbit.span_of("a"),
                code="inside-body",
                hints=("a semi-major axis is measured from the body's centre, not its surface",),
            )
        )
    return out


def _terminates(s: Scenario) -> list[Diagnostic]:
    """A run ends at its one `terminate`: a second one is a mistake (the earlier would hide it)."""
    ends = [e for e in s.events if e.kind == "terminate"]
    out = []
    for extra in ends[1:]:
        first = ends[0].span_of()
        span = extra.span_of()
        out.append(
            Diagnostic(
                f"a second 'terminate' event ('{extra.name}'); a run has one end",
                extra.span_of("name") or span,
                code="second-terminate",
                hints=(f"the first is on line {first.line}",) if first else (),
                fixes=(Fix(f"remove terminate '{extra.name}'", span, ""),) if span is not None else (),
            )
        )
    return out
