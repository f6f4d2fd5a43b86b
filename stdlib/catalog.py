"""The catalogue of built-in plugins: each plugin's kind, name, documentation and parameters.

This module is pure Python and imports nothing numeric, so that validation, completion,
hover, the JSON Schema and the generated docs (all driven by these declarations) work in
the language server without numpy. The implementation of a plugin is named by `impl`
("module:Class") and imported only when a run needs it (`load`).

A plugin is built by calling `impl(params, env)`, a class or a factory function, where
`params` is the validated parameter model of the scenario (attribute access by parameter
name, values in mis units) and `env` the `stdlib.environment.Environment` of the world.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import cache
from importlib import import_module
from importlib.metadata import entry_points
from typing import Any

REQUIRED = object()

KINDS = ("propagator", "law", "measurement", "estimator")


@dataclass(frozen=True, slots=True)
class Param:
    """One parameter of a plugin.

    kind: 'float', 'int', 'bool', 'str', 'body', 'bodies' (a list of body names), 'choice'
          (one of `choices`), 'station' / 'sensor' / 'star' (the name of a declared one), a
          dimension name ('length', 'duration', 'velocity', ...) for a quantity with a unit, or
          'uncertain:<dimension>' for an a-priori 1-sigma with its partition, written
          `5 m consider` (solve_for | consider | ignore; default consider).
    positional: written right after the plugin's name (`range goldstone { ... }`), in order.
    """

    name: str
    kind: str
    doc: str
    default: Any = REQUIRED
    choices: tuple[str, ...] = ()
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    positional: bool = False


@dataclass(frozen=True, slots=True)
class PluginSpec:
    """kind, name, doc (hover text and docs), impl ("module:callable", imported when a run needs
    it), params. For a law (stdlib/guidance_laws/): `equivalent`, the linear policy of its
    covariance statistics, and `linear`, whether the law is that policy itself."""

    kind: str
    name: str
    doc: str
    impl: str
    params: tuple[Param, ...] = field(default_factory=tuple)
    equivalent: str | None = None
    linear: bool = False


BUILTIN: tuple[PluginSpec, ...] = (
    PluginSpec(
        "propagator", "conic",
        "Two-body Kepler motion about one central body, by universal variables (STEAP BATCON), "
        "with the analytic two-body STM. Exact for a point-mass central body alone.",
        "mis.stdlib.propagators.conic:conic_plugin",
        (
            Param("center", "body", "The central body; states are relative to it.", "Earth"),
        ),
    ),
    PluginSpec(
        "propagator", "patched_conic",
        "Patched conics (STEAP PCTM): two-body motion about the dominant body, the innermost whose "
        "sphere of `soi_factor` x its SOI radius contains the vehicle, else the root body; switches "
        "at the sphere crossings and cascades the STM across them (CASCAD).",
        "mis.stdlib.propagators.conic:patched_conic_plugin",
        (
            Param("center", "body", "The centre the states are relative to.", "Earth"),
            Param("bodies", "bodies", "The candidate dominant bodies (one root, e.g. Earth with the Moon).",
                  ("Earth", "Moon")),
            Param("soi_factor", "float", "Dominant-body sphere as a multiple of the SOI radius (PCTM: 1.1).",
                  1.1, gt=0.0),
            Param("saltation", "bool", "Add the saltation matrix at each switch, so the STM is the exact "
                  "Jacobian of the patched model (STEAP's CASCAD product omits it).", True),
        ),
    ),
    PluginSpec(
        "propagator", "nbody",
        "Numerical point-mass gravity of the listed bodies, positions from the mission's ephemeris "
        "(DE421 or DE440), "
        "integrated by an adaptive Dormand-Prince 8(5,3) method (DOP853, compiled), with optional "
        "zonal harmonics and cannonball solar radiation pressure. The state is relative to "
        "`center`; the other bodies act directly and through the indirect term.",
        "mis.stdlib.propagators.nbody:NBodyPropagator",
        (
            Param("center", "body", "The integration centre; states are relative to it.", "Earth"),
            Param("bodies", "bodies", "The bodies whose point-mass gravity acts (the centre is always "
                  "included).", ("Earth", "Moon", "Sun")),
            Param("zonal", "bodies", "Bodies whose zonal harmonics act, about their IAU pole: Earth "
                  "J2, J3, J4; Moon J2; Mars J2. Each must be the centre or one of `bodies`.", ()),
            Param("harmonics", "bodies", "Bodies whose spherical-harmonic field acts, in their principal-axis "
                  "frame: the Moon only, its `gravity` declaration (a PDS SHADR file) or else the shipped "
                  "GL0660B 8 x 8. The Moon must be the centre or one of `bodies`, and not in `zonal`.", ()),
            Param("srp", "bool", "Cannonball solar radiation pressure (4.56e-6 N/m^2 at 1 AU, no "
                  "shadow) on `srp_area`, `srp_cr`, `srp_mass`.", False),
            Param("srp_area", "area", "Cross-section for solar radiation pressure.", 1e-6, gt=0.0),
            Param("srp_cr", "float", "Radiation-pressure coefficient (1 absorbing, 2 mirror).", 1.3,
                  ge=0.0, le=2.0),
            Param("srp_mass", "mass", "Spacecraft mass for solar radiation pressure.", 1000.0, gt=0.0),
            Param("rtol", "float", "Relative error tolerance per step.", 1e-12, gt=0.0, le=1e-3),
            Param("atol", "float", "Absolute error tolerance per step (km, km/s).", 1e-12, gt=0.0),
            Param("max_step", "duration", "Largest integration step.", 86400.0, gt=0.0),
            Param("max_steps", "int", "Step-count guard: the arc stops with a reported failure "
                  "beyond it.", 1_000_000, gt=0),
            Param("wall_time", "duration", "Wall-clock guard for one arc.", 600.0, gt=0.0),
        ),
    ),
    PluginSpec(
        "propagator", "averaged",
        "Numerical averaging of the orbital elements (MAESTRO's lunar orbit prediction, mode 6): mean "
        "elements [a, e cos w, e sin w, i, node, mean argument of latitude] integrated with their rates "
        "averaged over one revolution by Gauss quadrature (`intervals` x `points`), the forces those of "
        "`nbody` with the same parameters; an osculating initial state is turned into mean elements by "
        "MAESTRO's automatic start-up (running means over one revolution). Its states are mean states; "
        "it gives no STM and locates no geometric events.",
        "mis.stdlib.propagators.averaged:AveragedPropagator",
        (
            Param("center", "body", "The centre the elements are about.", "Moon"),
            Param("bodies", "bodies", "The bodies whose point-mass gravity acts.", ("Moon", "Earth", "Sun")),
            Param("zonal", "bodies", "Bodies whose zonal harmonics act (as in `nbody`).", ()),
            Param("harmonics", "bodies", "Bodies whose spherical-harmonic field acts (as in `nbody`: the Moon).",
                  ()),
            Param("intervals", "int", "Equal parts of the revolution in the averaging quadrature (MAESTRO for "
                  "RAE-B: 3).", 3, gt=0, le=100),
            Param("points", "int", "Gauss-Legendre points per part (MAESTRO: 6). A field of degree N needs "
                  "about 2 (N + 2) points per revolution in all.", 6, gt=0, le=40),
            Param("time_window", "choice", "`fixed`: the forces held at the epoch over the averaging revolution (the "
                  "average over the fast angle: smooth mean rates, long steps); `moving`: MAESTRO's window, the "
                  "forces at each point's time (mean rates that ripple at the orbital frequency, short steps).",
                  "fixed", choices=("fixed", "moving")),
            Param("mean_rtol", "float", "Relative error tolerance per step of the mean elements.", 1e-9,
                  gt=0.0, le=1e-3),
            Param("srp", "bool", "Cannonball solar radiation pressure (as in `nbody`).", False),
            Param("srp_area", "area", "Cross-section for solar radiation pressure.", 1e-6, gt=0.0),
            Param("srp_cr", "float", "Radiation-pressure coefficient.", 1.3, ge=0.0, le=2.0),
            Param("srp_mass", "mass", "Spacecraft mass for solar radiation pressure.", 1000.0, gt=0.0),
            Param("rtol", "float", "Relative tolerance of the osculating integration (start-up).", 1e-12,
                  gt=0.0, le=1e-3),
            Param("atol", "float", "Absolute tolerance of the osculating integration (km, km/s).", 1e-12, gt=0.0),
            Param("max_step", "duration", "Largest step, osculating and mean.", 86400.0, gt=0.0),
            Param("max_steps", "int", "Step-count guard of each integration.", 1_000_000, gt=0),
            Param("wall_time", "duration", "Wall-clock guard of the osculating integration.", 600.0, gt=0.0),
        ),
    ),
    PluginSpec(
        "propagator", "virtual_mass",
        "STEAP's varicentric method (historical): the point masses of the listed bodies (ephemeris "
        "positions) act as one virtual mass, about which the vehicle flies a conic over each step, "
        "with the virtual mass predicted, averaged and corrected twice per step (VMP, VMASS). Steps "
        "are a fixed true-anomaly increment about the virtual mass (ESTMT); the STM cascades the "
        "two-body STMs about the stored virtual masses.",
        "mis.stdlib.propagators.virtual_mass:virtual_mass_plugin",
        (
            Param("center", "body", "The centre the states are relative to.", "Earth"),
            Param("bodies", "bodies", "The bodies whose point masses make the virtual mass (the centre "
                  "is always included).", ("Earth", "Moon", "Sun")),
            Param("true_anomaly_step", "float", "True-anomaly increment about the virtual mass per step, "
                  "rad (ESTMT's c2; STEAP's accuracy level 1e-6 is 3.6 mrad, 2.5e-5 is 16.57 mrad).",
                  3.6e-3, gt=0.0, le=0.5),
            Param("max_steps", "int", "Step-count guard: the arc stops with a reported failure "
                  "beyond it.", 1_000_000, gt=0),
        ),
    ),
)


def _measurement(name: str, doc: str, impl: str, site: str, sigma: str, extra: tuple[Param, ...] = ()) -> PluginSpec:
    """A measurement type: its site (station or sensor), noise sigma and optional bias."""
    return PluginSpec("measurement", name, doc, impl, (
        Param(site, site, f"The {site} that measures.", positional=True),
        Param("sigma", sigma, "1-sigma of the measurement noise (assumed world).", gt=0.0),
        Param("bias", f"uncertain:{sigma}", "A-priori 1-sigma of a constant measurement bias and how the "
              "filter treats it: `5 m consider` (STEAP BIAS).", None),
        *extra,
    ))


MEASUREMENTS: tuple[PluginSpec, ...] = (
    _measurement(
        "range", "Range from a ground station to the vehicle (STEAP TRAKS A), with the station on the "
        "rotating Earth (WGS-84) and the elevation mask of the station.",
        "mis.stdlib.observations:RangePlugin", "station", "length",
        (Param("light_time", "bool", "Model the down-leg light time.", False),)),
    _measurement(
        "range_rate", "Range-rate seen by a ground station (STEAP TRAKS B), with the Earth's rotation.",
        "mis.stdlib.observations:RangeRatePlugin", "station", "velocity",
        (Param("light_time", "bool", "Model the down-leg light time.", False),)),
    _measurement(
        "star_planet_angle", "Angle between a star and a body's centre seen from the vehicle (STEAP "
        "TRAKS C; TN D-6461's star-to-body angle).",
        "mis.stdlib.observations:StarPlanetAnglePlugin", "sensor", "angle",
        (Param("star", "star", "The reference star."), Param("body", "body", "The body observed."))),
    _measurement(
        "planet_diameter", "Apparent diameter of a body seen from the vehicle (STEAP TRAKS D).",
        "mis.stdlib.observations:PlanetDiameterPlugin", "sensor", "angle",
        (Param("body", "body", "The body observed."),)),
    _measurement(
        "optical_range", "Range to a body's centre from its subtended angle (TN D-6461): `sigma` is the "
        "1-sigma of the semi-subtended angle; the range noise follows r^2 sigma / R.",
        "mis.stdlib.observations:OpticalRangePlugin", "sensor", "angle",
        (Param("body", "body", "The body observed."),)),
)

ESTIMATORS: tuple[PluginSpec, ...] = (
    PluginSpec(
        "estimator", "kalman",
        "Sequential Kalman filter on the state and the solve-for parameters, with consider parameters "
        "(Schmidt-Kalman, STEAP GAIN1 (5.13)-(5.22)); the covariance update is the Joseph form.",
        "mis.stdlib.filters:KalmanFilter",
        (Param("square_root", "bool", "Carry the covariance as a factor P = S S^T, which stays positive "
               "definite when the data are far sharper than the prior.", True),
         Param("extended", "bool", "Simulation: re-centre the nominal on the estimate after every "
               "measurement (an extended Kalman filter), rather than only at quasi_linear events (STEAP "
               "SIMUL's linearised filter).", False)),
    ),
    PluginSpec(
        "estimator", "wls_consider",
        "STEAP's equivalent recursive weighted-least-squares consider filter (GAIN2): gains from a "
        "covariance that ignores the consider parameters; the true covariance carried through the "
        "general-gain (Joseph) update.",
        "mis.stdlib.filters:WlsConsiderFilter",
        (Param("square_root", "bool", "Carry covariances as factors P = S S^T.", True),
         Param("extended", "bool", "Simulation: re-centre the nominal on the estimate after every "
               "measurement.", False)),
    ),
)


def specs(kind: str | None = None) -> list[PluginSpec]:
    return [s for s in _all() if kind is None or s.kind == kind]


@cache
def _all() -> tuple[PluginSpec, ...]:
    from mis.stdlib import guidance_laws

    return BUILTIN + MEASUREMENTS + ESTIMATORS + guidance_laws.discover() + external()


def external() -> tuple[PluginSpec, ...]:
    """Plugins of other packages: each module named in the environment variable MIS_PLUGINS
    (comma-separated) or by an entry point of the group `mis.plugins` defines `PLUGIN` (one
    PluginSpec) or `PLUGINS` (several), declared as the built-in ones are."""
    names = [m.strip() for m in os.environ.get("MIS_PLUGINS", "").split(",") if m.strip()]
    names += [ep.value for ep in entry_points(group="mis.plugins")]
    found: list[PluginSpec] = []
    for name in dict.fromkeys(names):
        module = import_module(name)
        found.extend(getattr(module, "PLUGINS", ()) or (module.PLUGIN,))
    return tuple(found)


def spec(kind: str, name: str) -> PluginSpec:
    for s in _all():
        if s.kind == kind and s.name == name:
            return s
    raise KeyError(f"no {kind} plugin named '{name}'")


def load(plugin: PluginSpec) -> Any:
    """Import the implementation of a plugin: a callable `(params, env) -> plugin`."""
    module, _, cls = plugin.impl.partition(":")
    return getattr(import_module(module), cls)
