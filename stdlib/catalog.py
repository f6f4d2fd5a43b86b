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

import math
from dataclasses import dataclass, field
from importlib import import_module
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
    kind: str
    name: str
    doc: str
    impl: str
    params: tuple[Param, ...] = field(default_factory=tuple)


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
        "Numerical point-mass gravity of the listed bodies, positions from the DE421 ephemeris, "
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
        "propagator", "virtual_mass",
        "STEAP's varicentric method (historical): the point masses of the listed bodies (DE421 "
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


_ORBIT = (Param("orbit_radius", "length", "Radius of the circular orbit to reach after the retro.", gt=0.0),
          Param("orbit_inclination", "angle", "Its inclination to the target body's equator (0 to 180 deg).",
                ge=0.0, le=math.pi),
          Param("motor", "motor", "The fixed-impulse solid retro (with isp and propellant)."))


def _law(name: str, doc: str, params: tuple[Param, ...] = ()) -> PluginSpec:
    return PluginSpec("law", name, doc, "mis.interpreter.handlers.guidance:handle_midcourse", params)


LAWS: tuple[PluginSpec, ...] = (
    _law("fta", "Linear fixed-time-of-arrival guidance (STEAP FTA): ΔV = Γ δX̂ nulls the closest-approach "
         "position deviation at the nominal t_CA, Γ = [−φ2⁻¹φ1 | −I] (7.28)."),
    _law("b_plane_2", "Linear two-variable B-plane guidance (STEAP 2VBP): the minimum-norm ΔV nulling the B·T, "
         "B·R deviation, arrival time free (7.37)."),
    _law("b_plane_3", "Linear three-variable B-plane guidance (STEAP 3VBP): B·T, B·R and the SOI time, η by "
         "differencing (7.31)."),
    _law("minimum_fuel", "MAESTRO's minimum midcourse fuel (MFG): the least ΔV reaching the aim point (B·T, B·R "
         "or r_ca and inclination), arrival time free (critical-plane projection)."),
    _law("fixed_time_of_arrival", "MAESTRO's FTA: the aim point and the target's t_ca."),
    _law("fixed_target_energy", "MAESTRO's fixed target energy: the aim point and the target's c3."),
    _law("variable_target_energy", "MAESTRO's VTE: the aim point and the arrival energy at which the solid retro "
         "circularises at orbit_radius (the retro's ΔV follows the mass left).", _ORBIT[::2]),
    _law("minimum_total_fuel", "MAESTRO's MTF: the arrival time minimising midcourse plus trim fuel.", _ORBIT),
    _law("variable_target_inclination", "MAESTRO's VTI (overburn): the aim that lets an out-of-plane retro at "
         "periapsis give the circle (orbit_radius, orbit_inclination).", _ORBIT),
    _law("variable_approach_distance", "MAESTRO's VAD (overburn): the periapsis below orbit_radius that lets an "
         "in-plane retro at orbit_radius circularise there.", _ORBIT),
    _law("fixed_attitude", "ΔV along a fixed inertial attitude (spin axis): the ignition delay and magnitude "
         "scanned, the least B-plane miss refined.", (
             Param("ra", "angle", "Right ascension of the thrust direction (ICRF)."),
             Param("dec", "angle", "Declination of the thrust direction (ICRF)."),
             Param("max_delay", "duration", "Latest ignition after the event.", 0.0, ge=0.0),
             Param("delay_steps", "int", "Ignition delays scanned.", 1, gt=0),
             Param("max_dv", "velocity", "Largest |ΔV| scanned (both signs).", 0.05, gt=0.0),
             Param("dv_steps", "int", "Magnitudes scanned.", 41, gt=1))),
    _law("convex_multi_impulse", "Minimum total ΔV Σ|ΔV_k| over impulses at the midcourse and `impulses` - 1 "
         "later epochs `spacing` apart, subject to the STM-linearised targets (a second-order cone program in "
         "cvxpy, DPP: compiled once), re-linearised to nonlinear convergence and handed to the targeter if "
         "still out of tolerance. Never worse than one impulse at any of the epochs.", (
             Param("impulses", "int", "Number of candidate impulses, the first at the midcourse.", 3, ge=1, le=6),
             Param("spacing", "duration", "Time between candidate impulses.", 86400.0, gt=0.0),
             Param("tolerance", "length", "Largest miss of a length target (km); angles to tolerance / "
                   "1000 km rad.", 0.01, gt=0.0),
             Param("trust_radius", "velocity", "Largest change per ΔV component per convex step.", 0.05,
                   gt=0.0))),
    _law("fixed_angle", "NASA TN D-6461's fixed-angle onboard midcourse: preflight, an ensemble of "
         "injection-perturbed coasts gets its exact fixed-time-of-arrival ΔV toward the nominal at the aim "
         "time (eqs. (1)-(2)); one inertial direction u (their principal axis) and the gain g(Δr) along it, "
         "faired against the range deviation at the fix, are tabulated. Onboard: ΔV = g(r_m − r_n(T_pf)) u. "
         "The nominal is the coast from the initial state.", (
             Param("fix_time", "duration", "T_pf: the position fix (range measurement), from the initial "
                   "state (TN: 9.5 h); at or before the midcourse.", gt=0.0),
             Param("aim", "choice", "The aim point T_S on the nominal: its closest approach to the target "
                   "body (nominal perilune, the TN's usual choice), its SOI entry, or `aim_time`.",
                   "closest_approach", choices=("closest_approach", "soi_entry", "time")),
             Param("aim_time", "duration", "T_S from the initial state, for `aim time`.", 0.0, ge=0.0),
             Param("samples", "int", "Calibration ensemble size.", 100, gt=3),
             Param("dispersion", "choice", "The ensemble's injection errors: spherical (sigma_position, "
                   "sigma_velocity per axis) or the initial state's covariance.", "spherical",
                   choices=("spherical", "covariance")),
             Param("sigma_position", "length", "1-sigma per axis of the injection position error (TN: "
                   "about 3 km).", 3.0, gt=0.0),
             Param("sigma_velocity", "velocity", "1-sigma per axis of the injection velocity error (TN: "
                   "about 3 m/s).", 0.003, gt=0.0),
             Param("degree", "int", "Degree of the polynomial faired through g(Δr).", 1, ge=1, le=5),
             Param("seed", "int", "Seed of the calibration ensemble: the same preflight tables in every "
                   "run and sample.", 0, ge=0),
             Param("range_sigma", "length", "σ_r,mc: 1-sigma noise of the measured range (simulate mode; "
                   "TN Table I: 0, 22, 44 km).", 0.0, ge=0.0))),
    _law("fixed_angle_approach", "NASA TN D-6461's approach guidance: preflight, the perilune radius and "
         "speed of an ensemble of dispersed trajectories are faired against D, their deviation along the "
         "star line at the maneuver ([A1], or [A2] without a range). Onboard: D from the measured "
         "star-to-body angle, the faired r_p(D), V_p(D), and the closed-form ΔV [A3]-[A4] that puts that "
         "conic's perilune at r_p,n (the target's r_ca, else the nominal's), along the fixed direction at λ "
         "from the nominal selenocentric velocity. `correction second`: the K-ratio correction "
         "ΔV_2 = g(K D_1 − D_2) [A6]. The nominal is the coast from the initial state; r_p, V_p are flown "
         "to closest approach in the mission's propagator.", (
             Param("star", "star", "The measurement star: near the nominal orbit plane (within about 30 deg) "
                   "and about 90 deg from the nominal range vector at the sphere of influence (TN §4.1)."),
             Param("lambda", "angle", "λ: the ΔV direction's angle from the nominal selenocentric velocity "
                   "at the maneuver, in the nominal plane toward the radius vector (TN: 90 deg, near "
                   "optimum).", 1.5707963267948966, gt=0.0, le=3.141592653589793),
             Param("correction", "choice", "`first`: the approach maneuver from D; `second`: the K-ratio "
                   "second correction, with D_1 and the calibration members of the latest first correction "
                   "before it.", "first", choices=("first", "second")),
             Param("measure_range", "bool", "D by [A1] with the measured selenocentric range (needed close "
                   "to the Moon; from the subtended angle), else by [A2] from the star angle alone (near the "
                   "SOI).", False),
             Param("dispersion", "choice", "The calibration members: deviations (`spherical`: "
                   "sigma_position, sigma_velocity per axis; `covariance`: the initial state's) added to the "
                   "nominal at `disperse_at`, or `midcourse`: the ensemble of the latest `law fixed_angle` "
                   "midcourse, each member with its fixed-angle ΔV (the TN's trajectories). Not used by a "
                   "second correction.", "spherical", choices=("spherical", "covariance", "midcourse")),
             Param("disperse_at", "duration", "When the deviations are added, from the initial state.", 0.0,
                   ge=0.0),
             Param("sigma_position", "length", "1-sigma per axis of the members' position deviation.", 10.0,
                   ge=0.0),
             Param("sigma_velocity", "velocity", "1-sigma per axis of the members' velocity deviation.",
                   0.001, ge=0.0),
             Param("samples", "int", "Calibration ensemble size (spherical, covariance).", 100, gt=3),
             Param("seed", "int", "Seed of the calibration ensemble: the same preflight tables in every run "
                   "and sample.", 0, ge=0),
             Param("degree", "int", "Degree of the polynomials faired through r_p(D) and V_p(D) (second "
                   "correction: ΔV_2(δD)).", 1, ge=1, le=5),
             Param("on_course", "float", "Second correction: the fraction of calibration members nearest "
                   "r_p,n after the first maneuver taken as on course for K (TN §4.5: on or very near the "
                   "faired line).", 0.2, gt=0.0, le=1.0),
             Param("fold", "bool", "Add ΔV_add = fold_ratio (∂ΔV/∂r_p) Δr_T,pf to the magnitude [M8]-[M9] "
                   "(the omitted second midcourse), Δr_T,pf measured by the latest `law fixed_angle` "
                   "midcourse.", False),
             Param("fold_ratio", "float", "Δr_p/Δr_T,pf of the fold (TN fig. 18: -0.065).", -0.065),
             Param("angle_sigma", "angle", "1-sigma noise of the measured star-to-body angle (simulate mode; "
                   "TN: 10 arcsec).", 0.0, ge=0.0),
             Param("range_sigma", "length", "1-sigma noise of the measured selenocentric range, with "
                   "measure_range (simulate mode).", 0.0, ge=0.0))),
)


def specs(kind: str | None = None) -> list[PluginSpec]:
    return [s for s in _all() if kind is None or s.kind == kind]


def _all() -> tuple[PluginSpec, ...]:
    return BUILTIN + MEASUREMENTS + ESTIMATORS + LAWS


def spec(kind: str, name: str) -> PluginSpec:
    for s in _all():
        if s.kind == kind and s.name == name:
            return s
    raise KeyError(f"no {kind} plugin named '{name}'")


def load(plugin: PluginSpec) -> Any:
    """Import the implementation of a plugin: a callable `(params, env) -> plugin`."""
    module, _, cls = plugin.impl.partition(":")
    return getattr(import_module(module), cls)
