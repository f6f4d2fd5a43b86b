"""The state of a run that event handlers read and write: the vehicle, the environment, the
propagator, the covariance layer, the event graph (to schedule events), and the helpers that
express states as the output contract wants them (elements, B-plane)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mis.interpreter.frontend.graph import EventGraph, Node
from mis.interpreter.frontend.model.scenario import Scenario
from mis.stdlib import bplane, conics, frames, reports
from mis.stdlib.environment import Environment
from mis.interpreter.run.modes import NominalMode
from mis.stdlib.propagators.base import Propagator

if TYPE_CHECKING:
    from mis.interpreter.navigation.covariance import CovarianceLayer
    from mis.interpreter.navigation.simulation import SampleLayer


class Failure(RuntimeError):
    """A handler that cannot complete: reported as the run's result, with event and epoch."""

    def __init__(self, message: str, et: float | None, event: str | None = None,
                 record: dict[str, Any] | None = None):
        super().__init__(message)
        self.et = et
        self.event = event
        self.record = record  # the failed event's report, kept in the run's events and the MCAP


@dataclass
class Vehicle:
    name: str
    et: float
    x: np.ndarray | None  # state relative to the propagator's centre, ICRF
    mass: float | None


@dataclass
class RunContext:
    scenario: Scenario
    mode: str
    env: Environment
    propagator: Propagator
    vehicle: Vehicle
    t_start: float
    output_center: str
    strategy: NominalMode = field(default_factory=NominalMode)  # the mode's layers (run/modes.py)
    seed: int = 0
    sample_index: int = 0
    graph: EventGraph | None = None  # handlers that create events add nodes to it
    done: set[str] = field(default_factory=set)  # the events executed so far
    # the geometric events the vehicle has passed, by (kind, body, parameter): their epochs (the runner)
    occurrences: dict[tuple, list[float]] = field(default_factory=dict)
    make_propagator: Callable[[Environment, str], Propagator] | None = None  # a propagator of the mission's plugin
    solved: dict[str, Any] = field(default_factory=dict)  # initial states solved before the run
    emit: Callable[[str, float, np.ndarray], None] | None = None  # (vehicle, et, x): set by the runner
    aim_bias: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)  # (vehicle, body) -> dμ imparted
    # what a guidance law leaves, by event name, for a later event of the run (TN D-6461: the fixed-angle
    # midcourse's calibration and Δr, the first approach maneuver's D_1 and calibration members)
    law_state: dict[str, dict[str, Any]] = field(default_factory=dict)
    recorders: list[Any] = field(default_factory=list)  # the runner's, for the records of released probes
    probe_nav: dict[str, dict[str, Any]] = field(default_factory=dict)  # released probe -> its measurement counts
    targeted: dict[str, dict[str, Any]] = field(default_factory=dict)  # general targeting block -> its record

    @property
    def nav(self) -> CovarianceLayer | None:
        """The covariance layer, for navigation code (handlers ask `strategy`)."""
        return self.strategy.nav

    @property
    def sample(self) -> SampleLayer | None:
        """The sample layer, for navigation code (handlers ask `strategy`)."""
        return self.strategy.sample

    def emit_covariance(self, vehicle: str, record: dict[str, Any]) -> None:
        """Record the covariance of another vehicle (a released probe: /covariance/<probe>)."""
        for r in self.recorders:
            r.covariance(vehicle, record)

    def emit_measurement(self, site: str, record: dict[str, Any]) -> None:
        for r in self.recorders:
            r.measurement(site, record)

    def emit_residual(self, site: str, record: dict[str, Any]) -> None:
        for r in self.recorders:
            r.residual(site, record)

    def emit_state(self, vehicle: str, et: float, x: np.ndarray) -> None:
        """Record the state of another vehicle (a released probe)."""
        if self.emit is not None:
            self.emit(vehicle, et, x)

    def schedule(self, node: Node) -> None:
        """Add an event created by a handler (an insertion's execution, a trim's burns)."""
        self.graph.add(node)

    def propagator_about(self, center: str) -> Propagator:
        """The mission's propagator centred on another body (e.g. the Moon for lunar orbit)."""
        return self.propagator if center == self.propagator.center else self.make_propagator(self.env, center)

    def shift(self, x: np.ndarray, et: float, src: str, dst: str) -> np.ndarray:
        """A state relative to `src` re-expressed relative to `dst` (ICRF axes)."""
        return x if src == dst else x + self.env.state(src, dst, et)

    def body_state(self, body: str, et: float) -> np.ndarray:
        """A body's state relative to the propagator's centre (zero for the centre itself)."""
        return np.zeros(6) if body == self.propagator.center else self.env.state(body, self.propagator.center, et)

    def to_output(self, x: np.ndarray, et: float) -> np.ndarray:
        return self.shift(x, et, self.propagator.center, self.output_center)

    def central_body(self, x: np.ndarray, et: float) -> str:
        """The body whose sphere of influence the vehicle is in (the smallest that contains it)."""
        candidates = [self.propagator.center, *getattr(self.propagator, "bodies", [])]
        inside = []
        for b in candidates:
            rel = self.shift(x, et, self.propagator.center, b)
            if np.linalg.norm(rel[:3]) <= self.env.soi(b) * (1 + 1e-9):  # on the sphere counts as inside
                inside.append((self.env.soi(b), b))
        return min(inside)[1] if inside else self.propagator.center


def body_frame_state(ctx: RunContext, body: str, et: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle's state relative to `body` in the body's equatorial frame, and that rotation."""
    rel = ctx.shift(x, et, ctx.propagator.center, body)
    rot = frames.body_equatorial(body, et) if body in frames.IAU_ROTATION else np.eye(3)
    return np.concatenate([rot @ rel[:3], rot @ rel[3:]]), rot


def element_frame(body: str, et: float) -> tuple[str, np.ndarray]:
    """The reference frame of elements about a body: ICRF (the Earth's mean equator of J2000)
    for the Earth, the ecliptic of J2000 for the Sun, the body's IAU equatorial frame for the
    Moon and Mars (so a lunar orbit's inclination is to the lunar equator, as in MAESTRO)."""
    if body == "Earth":
        return "ICRF", np.eye(3)
    if body == "Sun":
        return "ECLIPJ2000", frames.ecliptic_j2000()
    if body in frames.IAU_ROTATION:
        return f"{body.upper()}_EQUATORIAL", frames.body_equatorial(body, et)
    return "ICRF", np.eye(3)


def vehicle_elements(ctx: RunContext, v: Vehicle, center: str | None = None) -> dict[str, Any]:
    """Osculating elements about the vehicle's central body, in the output contract's units."""
    if v.x is None:
        return {}
    body = center or ctx.central_body(v.x, v.et)
    rel = ctx.shift(v.x, v.et, ctx.propagator.center, body)
    name, rot = element_frame(body, v.et)
    try:
        el = conics.cartesian_to_keplerian(np.concatenate([rot @ rel[:3], rot @ rel[3:]]), ctx.env.gm(body))
    except ValueError as e:  # a rectilinear state has no orbital plane
        return {"center": body, "frame": name, "r_km": float(np.linalg.norm(rel[:3])), "undefined": str(e)}
    return {
        "center": body,
        "frame": name,
        "a_km": float(el.a),
        "e": float(el.e),
        "i_deg": float(np.degrees(el.i)),
        "raan_deg": float(np.degrees(el.raan)),
        "argp_deg": float(np.degrees(el.argp)),
        "rp_km": float(el.rp),
        "ra_km": float(el.ra) if np.isfinite(el.ra) else None,
        "r_km": float(np.linalg.norm(rel[:3])),
    }


def bplane_record(ctx: RunContext, body: str, et: float, x: np.ndarray, pole: str) -> dict[str, Any] | None:
    """The B-plane of the vehicle's approach to `body` in the output contract's units, or None
    when the motion relative to the body is not hyperbolic."""
    rel = ctx.shift(x, et, ctx.propagator.center, body)
    mu = ctx.env.gm(body)
    if 0.5 * rel[3:] @ rel[3:] - mu / np.linalg.norm(rel[:3]) <= 0:
        return None
    k = bplane.ecliptic_pole_icrf() if pole == "ecliptic" else frames.pole(body, et)
    b = bplane.bplane(rel, mu, k)
    return {
        "center": body, "pole": pole,
        "bdt_km": float(b.b_dot_t), "bdr_km": float(b.b_dot_r), "b_km": float(b.b_mag),
        "b_theta_deg": float(np.degrees(b.theta)), "ltof_s": float(b.ltof), "t_periapsis_s": float(b.t_periapsis),
        "c3_km2_s2": float(b.c3), "v_inf_km_s": float(b.v_inf), "rp_km": float(b.rp),
        "inclination_deg": float(np.degrees(b.inclination)),
    }


def bplane_sigmas(ctx: RunContext, body: str, et: float, x: np.ndarray, pole: str, p: np.ndarray) -> dict[str, Any]:
    """B-plane 1-sigma values and the 1-sigma ellipse from a 6x6 state covariance (BEPS/BPLANE)."""
    rel = ctx.shift(x, et, ctx.propagator.center, body)
    k = bplane.ecliptic_pole_icrf() if pole == "ecliptic" else frames.pole(body, et)
    c = reports.bplane_covariance(rel, ctx.env.gm(body), k, p)
    return {"sigma_bdt_km": float(c.sigma_b_dot_t), "sigma_bdr_km": float(c.sigma_b_dot_r), "rho": float(c.rho_bt_br),
            "smaa_km": float(c.smaa), "smia_km": float(c.smia), "theta_deg": float(c.theta_deg),
            "sigma_ltof_s": float(c.sigma_ltof), "sigma_c3_km2_s2": float(c.sigma_c3)}




CROSSING_STEP = 30.0  # s: the central difference of the state along the trajectory at a sphere crossing


def crossing_projection(ctx: RunContext, body: str, et: float, x: np.ndarray) -> np.ndarray:
    """Π of stdlib.bplane.sphere_crossing_projection for the vehicle's state x (relative to the
    propagator's centre) crossing `body`'s sphere at et: the relative state's rate by a central
    difference of CROSSING_STEP along the mission's propagator."""
    prop, h = ctx.propagator, CROSSING_STEP
    ahead, behind = (prop.propagate(et, x, et + s * h).x1 for s in (1.0, -1.0))
    rel = lambda t, y: ctx.shift(y, t, prop.center, body)  # noqa: E731
    rate = (rel(et + h, ahead) - rel(et - h, behind)) / (2.0 * h)
    try:
        return bplane.sphere_crossing_projection(rel(et, x), rate)
    except ValueError as exc:
        raise Failure(f"at the sphere of {body}: {exc}", et) from None
