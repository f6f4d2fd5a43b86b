"""The scenario model: declarations (what exists) and events (what happens).

Each class documents its fields; the docs become hover text, completion details, the JSON
Schema descriptions and the language reference. Values are in mis units (km, s, kg, rad).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from mis.interpreter.frontend import plugins
from mis.stdlib import catalog
from mis.interpreter.frontend.model.base import Altitude, Dim, Flag, MisModel, Ref
from mis.interpreter.frontend.model.kinds import event_kind, written
from mis.interpreter.frontend.model.targeting import Achieve, Control, Cost, Goal
from mis.interpreter.frontend.model.types import (
    C3,
    GM,
    Acceleration,
    Angle,
    AngularRate,
    Area,
    BodyName,
    Covariance,
    Duration,
    EphemerisElements,
    EphemerisSigma,
    Epoch,
    FlowProfile,
    Force,
    ForceProfile,
    Frame,
    Frequency,
    Length,
    Mass,
    Ratio,
    TimeSpec,
    Uncertain,
    UncertainGM,
    UncertainLength,
    Vec3Acceleration,
    Vec3AccelPSD,
    Vec3Length,
    Vec3Velocity,
    Velocity,
)
from mis.stdlib.bodies import BODIES

Name = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]
VehicleRef = Annotated[str, Ref("spacecraft")]
StationRef = Annotated[str, Ref("station")]
# a spacecraft or a vehicle a `probe_release` creates: a main probe by its name, the miniprobes of
# a `mini` declaration by that name (all three) or as NAME_1, NAME_2, NAME_3
FlyingRef = Annotated[str, Ref("vehicle")]


def _plugin(kind: str) -> Any:
    """The field type for a plugin of `kind`: the union of its parameter models."""
    found = plugins.union(kind)
    return found if found is not None else NoPlugin


class NoPlugin(MisModel):
    """Stands for a plugin kind that has no implementations in this version."""

    positional: ClassVar = ("plugin",)
    plugin: str

    @model_validator(mode="after")
    def _refuse(self) -> NoPlugin:
        raise ValueError(f"'{self.plugin}' is not available: this version of mis has no plugins of this kind yet")


# ---- declarations --------------------------------------------------------------------------------

PropagatorSpec = _plugin("propagator")
EstimatorSpec = _plugin("estimator")


class Mission(MisModel):
    """The mission header: title, reference epoch T0, ephemeris and dynamics."""

    positional: ClassVar = ("title",)
    title: str = Field(description="The mission's title.")
    epoch: Epoch = Field(description="T0, the reference epoch that `T0 + ...` times count from.")
    ephemeris: Literal["de421", "de440"] = Field(
        "de421", description="Planetary ephemeris: `de421` (1899-07-29 to 2053-10-09, shipped with mis) or "
        "`de440` (1549-12-31 to 2650-01-25, the current JPL standard; `pip install '.[de440]'`).")
    earth_orientation: Literal["iau2006", "iau1976"] = Field(
        "iau2006", description="Earth orientation of the ground stations: `iau2006` (IAU 2006/2000A with "
        "UT1-UTC and polar motion from the NAIF EOP kernels) or `iau1976`, the STEAP-era model (IAU 1976 "
        "precession, IAU 1980 nutation, UT1 = UTC, no polar motion), for reproducing old numbers.")
    propagator: PropagatorSpec = Field(  # type: ignore[valid-type]
        default_factory=lambda: plugins.params_model("propagator", "nbody")(plugin="nbody"),
        description="The propagator plugin and its parameters, e.g. `propagator nbody { bodies [Earth, Moon, Sun] }`.",
    )
    center: BodyName = Field("Earth", description="The central body of the output states.")
    estimator: EstimatorSpec = Field(  # type: ignore[valid-type]
        default_factory=lambda: plugins.params_model("estimator", "kalman")(plugin="kalman"),
        description="The estimator of covariance and simulation modes, e.g. `estimator kalman`.")
    mode: Literal["nominal", "covariance", "simulate", "montecarlo", "od"] = Field(
        "nominal", description="The default run mode (`mis run --mode` overrides it).")
    max_duration: Duration = Field(
        1000 * 86400.0, gt=0, description="The longest a run may go looking for a geometric event.")
    srp_cr_sigma: Uncertain | None = Field(
        None, description="A-priori 1-sigma of the propagator's radiation-pressure coefficient `srp_cr` and "
        "its partition, e.g. `srp_cr_sigma 0.1 solve_for`: the dynamic parameter `srp.cr` (its Θ column by "
        "central differences), estimated by the filter or od mode's batch, considered, or drawn in the actual "
        "world only (`ignore`). Needs `srp true` on the propagator.")

    @model_validator(mode="after")
    def _srp_cr_sigma_needs_srp(self) -> Mission:
        if self.srp_cr_sigma is not None and not getattr(self.propagator, "srp", False):
            raise ValueError("srp_cr_sigma needs the propagator's radiation pressure: `srp true` (with "
                             "srp_area and srp_mass)")
        return self


class GravityDecl(MisModel):
    """A spherical-harmonic gravity field for the body (the Moon), fully normalized, in its
    principal-axis frame: `gravity "jggrx_0660b_sha.tab" degree 20` reads a PDS SHADR file (read
    under the scenario's file policy when the scenario is checked); `gravity degree 6` takes the
    shipped GL0660B (Konopliv et al. 2013) to that degree (at most 8). It acts where a propagator
    lists the body in `harmonics`."""

    positional: ClassVar = ("file",)
    file: str | None = Field(None, description="The SHADR `.tab` file (relative to the scenario's folder); "
                             "none: the shipped GL0660B 8 x 8.")
    degree: int = Field(8, ge=2, le=360, description="The degree and order the field is read to.")
    _field: Any = PrivateAttr(None)  # the resolved mis.stdlib.gravity_field.ShadrField


class BodyDecl(MisModel):
    """Overrides of a body's constants (the defaults are DE421-consistent)."""

    positional: ClassVar = ("name",)
    name: BodyName = Field(description="The body.")
    gm: GM | None = Field(None, gt=0, description="Gravitational parameter.")
    radius: Length | None = Field(None, gt=0, description="Equatorial radius.")
    soi_radius: Length | None = Field(None, gt=0, description="Sphere-of-influence radius.")
    j2: float | None = Field(None, description="Unnormalised J2 zonal coefficient.")
    gm_sigma: UncertainGM | None = Field(None, description="A-priori 1-sigma of the GM and its partition, "
                                         "e.g. `gm_sigma 1e-3 km^3/s^2 consider`.")
    ephemeris_sigma: EphemerisSigma | None = Field(
        None, description="A-priori 1-sigma of the body's ephemeris elements about its primary and their "
        "partition, e.g. `ephemeris_sigma consider { a 1 km; i 1 arcsec }` (STEAP target-body ephemeris).")
    gravity: GravityDecl | None = Field(None, description="A spherical-harmonic field: `gravity \"field.tab\" "
                                        "degree 8` (a PDS SHADR file) or `gravity degree 8` (the shipped "
                                        "GL0660B); the Moon only.")

    @field_validator("gravity")
    @classmethod
    def _moon_only(cls, v: GravityDecl | None, info: ValidationInfo) -> GravityDecl | None:
        if v is not None and info.data.get("name") not in (None, "Moon"):
            raise ValueError("a spherical-harmonic field is read for the Moon only (its principal-axis "
                             "orientation is the one mis models)")
        return v

    @field_validator("ephemeris_sigma")
    @classmethod
    def _has_primary(cls, v: EphemerisSigma | None, info: ValidationInfo) -> EphemerisSigma | None:
        name = info.data.get("name")
        if v is not None and name in BODIES and BODIES[name].parent is None:
            raise ValueError(f"{name} orbits no primary: it has no ephemeris elements")
        return v


class Engine(MisModel):
    """A liquid engine: specific impulse, and thrust and/or propellant flow profiles."""

    positional: ClassVar = ("name",)
    name: Name = Field(description="The engine's name.")
    isp: Duration = Field(gt=0, description="Specific impulse.")
    thrust: ForceProfile | None = Field(None, description="Thrust over burn time.")
    flow: FlowProfile | None = Field(None, description="Propellant mass flow over burn time.")

    @field_validator("thrust", "flow")
    @classmethod
    def _ends_above_zero(cls, v: ForceProfile | FlowProfile | None, info: ValidationInfo) -> Any:
        if v is not None and v.values[-1] <= 0.0:
            raise ValueError(f"the {info.field_name} ends at 0: a burn is held at the profile's last value, "
                             "so it would never end; give a last value above 0")
        return v


class Motor(MisModel):
    """A solid motor: a fixed impulse, burnt whole."""

    positional: ClassVar = ("name",)
    name: Name = Field(description="The motor's name.")
    solid: Annotated[bool, Flag()] = Field(True, description="A solid motor (burns all its propellant).")
    delta_v: Velocity | None = Field(None, gt=0, description="The fixed velocity increment it gives.")
    isp: Duration | None = Field(None, gt=0, description="Specific impulse.")
    propellant: Mass | None = Field(None, gt=0, description="Propellant mass.")
    burn_time: Duration | None = Field(None, gt=0, description="Burn duration.")
    jettison: Mass | None = Field(None, ge=0, description="Mass dropped after the burn (the spent case).")


class Probe(MisModel):
    """A probe carried by the spacecraft and released by a `probe_release` event."""

    positional: ClassVar = ("name",)
    name: Name = Field(description="The probe's name; it becomes a vehicle when released.")
    mass: Mass = Field(gt=0, description="The probe's mass.")
    kind: Literal["main", "mini"] = Field("main", description="Main probe, or a spin-released miniprobe.")


class AngleWindow(MisModel):
    """An allowed range of an angle: `45 deg to 135 deg`."""

    positional: ClassVar = ("low",)
    low: Angle = Field(ge=0, le=math.pi, description="The smallest angle allowed.")
    high: Angle = Field(alias="to", ge=0, le=math.pi, description="The largest angle allowed (`to ...`).")

    @model_validator(mode="after")
    def _ordered(self) -> AngleWindow:
        if self.high < self.low:
            raise ValueError("the window's lower end is above its upper end: write `LOW to HIGH`")
        return self


class Constraints(MisModel):
    """MAESTRO's constraints at every maneuver (raeb-maestro §3.1, §3.2 steps 2-3): the spin-axis/Sun
    angle within a window, and tracking coverage at ignition. Each is reported per maneuver with its
    value, limits and margin, and a warning when violated."""

    sun_angle: AngleWindow | None = Field(
        None, description="The allowed angle between the thrust (spin) axis and the direction from the "
        "vehicle to the Sun at ignition, e.g. `sun_angle 45 deg to 135 deg`.")
    visible: list[StationRef] = Field(
        default_factory=list, description="Stations of which at least one must see the vehicle above its "
        "elevation mask at ignition, e.g. `visible [goldstone, madrid]`.")


class Spacecraft(MisModel):
    """A vehicle: its mass, propulsion and probes."""

    positional: ClassVar = ("name",)
    statement_keys: ClassVar = {"engine": "engines", "motor": "motors", "probe": "probes"}
    name: Name = Field(description="The vehicle's name (used in `/state/<vehicle>`).")
    mass: Mass = Field(gt=0, description="Initial wet mass.")
    area: Area | None = Field(None, gt=0, description="Cross-section for solar radiation pressure.")
    cr: float = Field(1.3, ge=0, le=2, description="Radiation-pressure coefficient.")
    engines: list[Engine] = Field(default_factory=list, description="`engine NAME { ... }` statements.")
    motors: list[Motor] = Field(default_factory=list, description="`motor NAME { ... }` statements.")
    probes: list[Probe] = Field(default_factory=list, description="`probe NAME { ... }` statements.")
    constraints: Constraints | None = Field(
        None, description="Constraints checked at every maneuver of this vehicle (an event's own "
        "`constraints` override them statement by statement).")


class GmScale(MisModel):
    positional: ClassVar = ("body", "factor")
    body: BodyName
    factor: float = Field(gt=0, description="Multiplier of the body's GM in this world.")


class GmValue(MisModel):
    positional: ClassVar = ("body", "value")
    body: BodyName
    value: GM = Field(gt=0, description="The body's GM in this world.")


class EphemerisOffset(EphemerisElements):
    """A body's ephemeris elements offset in the actual world (STEAP SIMUL "different ephemerides")."""

    positional: ClassVar = ("body",)
    body: BodyName

    @field_validator("body")
    @classmethod
    def _has_primary(cls, v: str) -> str:
        if v in BODIES and BODIES[v].parent is None:
            raise ValueError(f"{v} orbits no primary: it has no ephemeris elements")
        return v


class UnmodeledAccel(MisModel):
    """A constant acceleration over an interval (STEAP DYNOS: piecewise-constant)."""

    positional: ClassVar = ("accel",)
    accel: Vec3Acceleration = Field(description="Acceleration vector, ICRF.")
    from_: TimeSpec | None = Field(None, alias="from", description="Start of the interval (default T0).")
    until: TimeSpec | None = Field(None, description="End of the interval (default: the end of the run).")


class ErrorSource(MisModel):
    """One execution-error source: a 1-sigma (normal) or a half-width (uniform)."""

    positional: ClassVar = ("sigma", "distribution")
    sigma: float = Field(ge=0, description="1-sigma, or the half-width of a uniform error.")
    distribution: Literal["normal", "uniform"] = Field("normal", description="The error's distribution.")


class RatioError(ErrorSource):
    sigma: Ratio = Field(ge=0, description="1-sigma (or half-width) as a fraction of |ΔV|, e.g. `1 %`.")


class VelocityError(ErrorSource):
    sigma: Velocity = Field(ge=0, description="1-sigma (or half-width), e.g. `0.05 m/s`.")


class AngleError(ErrorSource):
    sigma: Angle = Field(ge=0, description="1-sigma (or half-width), e.g. `0.5 deg`.")


class ExecutionErrors(MisModel):
    """Maneuver execution errors (STEAP QCOMP (7.18)-(7.23); MAESTRO's uniform resolution)."""

    proportional: RatioError | None = Field(None, description="Along ΔV, proportional to |ΔV|.")
    resolution: VelocityError | None = Field(None, description="Along ΔV, of fixed magnitude.")
    pointing: AngleError | None = Field(None, description="Both pointing errors δα and δβ.")
    pointing_alpha: AngleError | None = Field(None, description="Pointing error δα, in a plane parallel to the ecliptic.")
    pointing_beta: AngleError | None = Field(None, description="Pointing error δβ, perpendicular to δα and ΔV.")


class World(MisModel):
    """The assumed (modelled) or actual (real) world: where they differ (STEAP ch. 6, 8)."""

    positional: ClassVar = ("name",)
    name: Literal["assumed", "actual"] = Field(description="`assumed` (the filter's) or `actual` (the truth).")
    gm_scale: list[GmScale] = Field(default_factory=list, description="`gm_scale BODY FACTOR`.")
    gm: list[GmValue] = Field(default_factory=list, description="`gm BODY VALUE`.")
    unmodeled_accel: list[UnmodeledAccel] = Field(
        default_factory=list, description="`unmodeled_accel [ax, ay, az] km/s^2 from T until T`.")
    dynamic_noise: Vec3AccelPSD | None = Field(None, description="K1, K2, K3 of STEAP (5.23).")
    initial_covariance: Covariance | None = Field(None, description="Injection error statistics of this world.")
    execution: ExecutionErrors | None = Field(None, description="Execution errors of this world.")
    noise_scale: float = Field(1.0, gt=0, description="Every measurement's 1-sigma noise in this world: the "
                               "assumed one times this factor (actual world only).")
    ephemeris_offset: list[EphemerisOffset] = Field(
        default_factory=list, description="`ephemeris_offset BODY { a 0.5 km; i 2 arcsec }`: the body's "
        "ephemeris elements in this world (actual only) offset from the assumed ones.")

    @model_validator(mode="after")
    def _offsets_are_actual(self) -> World:
        if self.ephemeris_offset and self.name != "actual":
            raise ValueError("ephemeris_offset belongs to `world actual` (the assumed ephemeris is the mission's)")
        if self.noise_scale != 1.0 and self.name != "actual":
            raise ValueError("noise_scale belongs to `world actual` (the assumed noise is each measurement's "
                             "sigma)")
        return self


class Station(MisModel):
    """A ground station (geodetic, WGS-84), or the idealised station at the body's centre."""

    positional: ClassVar = ("name",)
    name: Name = Field(description="The station's name.")
    lat: Angle = Field(0.0, ge=-math.pi / 2, le=math.pi / 2, description="Geodetic latitude.")
    lon: Angle = Field(0.0, description="East longitude.")
    alt: Length = Field(0.0, description="Altitude above the ellipsoid.")
    min_elevation: Angle = Field(0.0, ge=-math.pi / 2, le=math.pi / 2, description="Elevation mask.")
    geocentric: Annotated[bool, Flag()] = Field(False, description="An idealised station at the body's centre.")
    location_sigma: UncertainLength | None = Field(
        None, description="A-priori 1-sigma of the station's position (each of north, east, up) and its "
        "partition, e.g. `location_sigma 10 m consider`.")
    body: BodyName = Field("Earth", description="The body the station is on.")
    frequency: Frequency | None = Field(
        None, gt=0, description="The carrier the station receives from the vehicle, e.g. `2.2 GHz`: a burn "
        "verification reports the doppler shift of the range rate at this frequency.")
    doppler: Literal["two_way", "one_way"] = Field(
        "two_way", description="The doppler of `frequency`: two_way (coherent turnaround, -2 f ρ̇/c) or "
        "one_way (-f ρ̇/c).")


class Sensor(MisModel):
    """An onboard sensor (optical measurements of TN D-6461 and STEAP)."""

    positional: ClassVar = ("name",)
    name: Name = Field(description="The sensor's name.")
    vehicle: VehicleRef | None = Field(None, description="The vehicle carrying it (default: the only one).")


class Star(MisModel):
    """A reference star for angle measurements."""

    positional: ClassVar = ("name",)
    name: Name = Field(description="The star's name.")
    ra: Angle = Field(description="Right ascension, ICRF.")
    dec: Angle = Field(ge=-math.pi / 2, le=math.pi / 2, description="Declination, ICRF.")


class Window(MisModel):
    """When a schedule measures: from `start` to `stop` every `step`, or at listed times."""

    start: TimeSpec | None = None
    stop: TimeSpec | None = None
    step: Duration | None = Field(None, gt=0)
    times: list[TimeSpec] | None = None

    @model_validator(mode="after")
    def _one_form(self) -> Window:
        cadence = self.start is not None and self.stop is not None and self.step is not None
        if cadence == (self.times is not None):
            raise ValueError("a window is either `from T to T every DT` or `at [T, ...]`")
        return self


MeasurementSpec = _plugin("measurement")


class Schedule(MisModel):
    """A measurement schedule: `measure NAME from T to T every DT { TYPE STATION {..} ... }`, or
    `measure NAME { file "pass1.tdm"; TYPE STATION {..} ... }`: the observations of a CCSDS TDM
    (interpreter/frontend/tdm_data.py), at the epochs the file gives."""

    positional: ClassVar = ("name",)
    plugin_lists: ClassVar = {"measurements": "measurement"}
    name: Name
    window: Window | None = Field(None, description="When it measures (none with `file`: the TDM's epochs).")
    file: str | None = Field(None, min_length=1, description="A CCSDS TDM (KVN) whose observations this "
                             "schedule holds, relative to the scenario's folder; its participants are the "
                             "declared stations its measurements name.")
    vehicle: FlyingRef | None = Field(
        None, description="The vehicle measured (default: the only spacecraft): a spacecraft, or a released "
        "probe (a main probe's name; a `mini` probe's name for all three miniprobes, or NAME_1..NAME_3), "
        "measured along the probe's flight from its release to its stop (covariance mode).")
    measurements: list[MeasurementSpec] = Field(  # type: ignore[valid-type]
        default_factory=list, description="The measurement types, each with its station or sensor.")
    edit_sigma: float | None = Field(None, gt=0, description="Orbit determination (`--mode od`): a "
                                     "residual beyond this many sigma is edited out of the batch.")

    # the observations of `file` (interpreter/frontend/tdm_data.py): Tracked(et, kind, station, value, line)
    _tracking: tuple = PrivateAttr(default=())

    @property
    def tracking(self) -> tuple:
        """The observations read from `file`, in time order (empty for a window schedule)."""
        return self._tracking

    @model_validator(mode="after")
    def _one_source(self) -> Schedule:
        if (self.window is None) == (self.file is None):
            raise ValueError(f"schedule '{self.name}': give either a window (`from T to T every DT`, `at [..]`) "
                             "or a `file \"x.tdm\"` statement, not both or neither")
        return self


class Criterion(MisModel):
    """A success criterion of a Monte Carlo run: a quantity of each sample's results (a dotted path in
    summary.json's form, e.g. `final.elements.rp_km` or `events.loi_execute.dv_m_s`) within bounds,
    in the units its name carries."""

    positional: ClassVar = ("name",)
    name: Name = Field(description="The criterion's name.")
    path: str = Field(description="The quantity: a dotted path into a sample's results.")
    min: float | None = Field(None, description="Lower bound (the path's units).")
    max: float | None = Field(None, description="Upper bound (the path's units).")


class MonteCarlo(MisModel):
    """Monte Carlo settings."""

    statement_keys: ClassVar = {"criterion": "criteria"}
    samples: int = Field(100, gt=0, description="Number of samples.")
    seed: int = Field(0, ge=0, description="Seed; sample k is reproducible from (seed, k).")
    workers: int | None = Field(None, gt=0, description="Local worker processes (default: all cores).")
    criteria: list[Criterion] = Field(default_factory=list, description="`criterion NAME { path ...; min; max }`.")


class OemOutput(MisModel):
    """`oem { ... }` in the output block: write OUT/run.oem (CCSDS OEM) after the run, as `--oem` does."""

    center: BodyName | None = Field(None, description="CENTER_NAME of the OEM: the body its states are "
                                    "relative to (default: the mission's `center`).")
    interpolation_degree: int = Field(7, ge=1, le=15, description="INTERPOLATION_DEGREE of the OEM's "
                                      "Hermite interpolation (odd: 2 x records - 1).")

    @field_validator("interpolation_degree")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError("a Hermite interpolation on positions and velocities has an odd degree (3, 5, 7, ...)")
        return v


class Output(MisModel):
    """Output settings."""

    state_step: Duration = Field(600.0, gt=0, description="Largest interval between state records.")
    oem: OemOutput | None = Field(None, description="`oem { center Moon }`: also write OUT/run.oem, "
                                  "with its CENTER_NAME and interpolation degree.")


# ---- events --------------------------------------------------------------------------------------

CONSTRAINTS_DOC = ("Constraints at this maneuver's burns (`constraints { sun_angle 45 deg to 135 deg; visible "
                   "[goldstone] }`), over the spacecraft's statement by statement.")
VERIFY_DOC = ("Burn verification (MAESTRO mode 5): `verify { stations [goldstone]; step 10 s; stop "
              "closest_approach }` flies each burn finitely with the event's engine beside the run.")


class EventBase(MisModel):
    name: Name = Field(description="The event's name (default: its kind).")
    time: TimeSpec | None = Field(None, description="When it happens (`at ...` or `after ...`).")
    vehicle: VehicleRef | None = Field(None, description="The vehicle it acts on (default: the only one).")

    @model_validator(mode="after")
    def _timed(self) -> EventBase:
        if self.time is None and getattr(self, "kind", None) != "initial":
            raise ValueError(f"{getattr(self, 'kind', 'an event')} '{self.name}' needs a time: `at TIME` or `after TIME`")
        return self


class Verification(MisModel):
    """MAESTRO's midcourse and trim verification (mode 5, raeb-maestro §1.5): the burn flown as a
    finite burn along its attitude with the engine's thrust and flow from ignition, beside the run;
    the thrust, mass and each station's range rate (and doppler) against time since ignition, the
    station coverage at ignition, and the target summary at the stop."""

    stations: list[StationRef] | None = Field(
        None, description="The stations of the doppler histories and coverage (default: every station).")
    step: Duration = Field(10.0, gt=0, description="The spacing of the histories (time since ignition).")
    stop: Literal["closest_approach", "burnout"] | None = Field(
        None, description="Where the verification ends: at closest approach to `body` (the default for a "
        "midcourse or maneuver) or at burnout (the default for a trim: MAESTRO's recommendation).")
    body: BodyName | None = Field(
        None, description="The target body (default: the event's target body, or the orbit's centre of a "
        "trim, or the Moon).")


class Target(MisModel):
    """Target conditions at a body (STEAP TAROPT codes, MAESTRO constraints)."""

    positional: ClassVar = ("body",)
    altitudes: ClassVar = {"r_ca": Altitude("altitude", body_field="body")}
    body: BodyName
    r_ca: Length | None = Field(None, gt=0, description="Radius of closest approach, from the body's centre; "
                                "`r_ca altitude 100 km` gives it as an altitude above the body's radius.")
    altitude: Length | None = Field(None, gt=0, description="The closest approach's altitude above the body's "
                                    "radius, as written (`r_ca altitude 100 km`); r_ca is the body's radius plus it.")
    inclination: Angle | None = Field(None, ge=0, le=math.pi, description="Inclination to the body's "
                                      "equator at arrival (0 to 180 deg).")
    b_dot_t: Length | None = Field(None, description="B·T.")
    b_dot_r: Length | None = Field(None, description="B·R.")
    t_ca: TimeSpec | None = Field(None, description="Time of closest approach.")
    c3: C3 | None = Field(None, description="Arrival C3 (twice the orbital energy).")
    evaluate_at: Literal["closest_approach", "soi"] = Field(
        "closest_approach", description="Where the targets are evaluated: at the integrated closest "
        "approach, or at SOI entry by conic formulae (STEAP TAROPT's rule without a t_CA target).")


class CartesianState(MisModel):
    positional: ClassVar = ("representation", "frame", "center")
    representation: Literal["cartesian"]
    frame: Frame = Field("ICRF", description="Axes of r and v.")
    center: BodyName = Field("Earth", description="Origin of r and v.")
    r: Vec3Length = Field(description="Position.")
    v: Vec3Velocity = Field(description="Velocity.")


class KeplerianState(MisModel):
    positional: ClassVar = ("representation", "frame", "center")
    representation: Literal["keplerian"]
    frame: Frame = "ICRF"
    center: BodyName = "Earth"
    a: Length = Field(description="Semi-major axis (negative for a hyperbola).")
    e: float = Field(ge=0, description="Eccentricity.")
    i: Angle = Field(ge=0, le=math.pi, description="Inclination.")
    raan: Angle = Field(0.0, description="Right ascension of the ascending node.")
    argp: Angle = Field(0.0, description="Argument of periapsis.")
    nu: Angle = Field(0.0, description="True anomaly.")

    @model_validator(mode="after")
    def _conic(self) -> KeplerianState:
        if self.e == 1.0:
            raise ValueError("a parabola has no semi-major axis; give a slightly different e")
        if (self.e < 1) != (self.a > 0):
            raise ValueError("a must be positive for e < 1 and negative for e > 1")
        return self


class InjectionState(MisModel):
    """Injection conditions (STEAP CONVRT): radius, direction, speed, flight-path angle, azimuth."""

    positional: ClassVar = ("representation", "frame", "center")
    representation: Literal["injection"]
    frame: Frame = "ICRF"
    center: BodyName = "Earth"
    r: Length = Field(gt=0, description="Radius.")
    ra: Angle = Field(description="Right ascension of the position.")
    dec: Angle = Field(ge=-math.pi / 2, le=math.pi / 2, description="Declination of the position.")
    v: Velocity = Field(gt=0, description="Speed.")
    fpa: Angle = Field(0.0, ge=-math.pi / 2, le=math.pi / 2, description="Flight-path angle from the local horizontal.")
    azimuth: Angle = Field(description="Velocity azimuth from north toward east.")


class LunarZeroIterateState(MisModel):
    """The injection state found from a launch site and parking orbit (STEAP LUNTAR, patched conics),
    refined in the mission's propagator to meet the lunar targets at closest approach (MULTAR).
    The injection epoch is part of the solution: the initial event happens then, not at its `at`."""

    positional: ClassVar = ("representation",)
    altitudes: ClassVar = {"parking_radius": Altitude("parking_altitude", body="Earth")}
    representation: Literal["lunar_zero_iterate"]
    site_lat: Angle = Field(ge=-math.pi / 2, le=math.pi / 2, description="Launch-site geocentric latitude.")
    site_lon: Angle = Field(description="Launch-site east longitude.")
    azimuth: Angle = Field(description="Launch azimuth from north toward east.")
    parking_radius: Length = Field(gt=0, description="Radius of the circular parking orbit (the perigee of the "
                                   "transfer); `parking_radius altitude 185 km` gives it above the Earth's radius.")
    parking_altitude: Length | None = Field(None, gt=0, description="The parking orbit's altitude above the "
                                            "Earth's radius, as written; parking_radius is that radius plus it.")
    target: Target = Field(description="The lunar targets: `t_ca`, `r_ca`, `inclination` (to the lunar "
                           "equator) and `c3` (Moon-relative).")
    short_coast: Annotated[bool, Flag()] = Field(True, description="STEAP's short-coast branch (LUNCON).")
    refine: Annotated[bool, Flag()] = Field(True, description="Refine the patched-conic state in the "
                                            "mission's propagator.")


class OpmState(MisModel):
    """The state vector of a CCSDS Orbit Parameter Message (OPM, CCSDS 502.0-B-3, KVN), and its
    covariance when the event gives none. The file is read when the scenario is checked or loaded
    (interpreter/frontend/opm_state.py): the model that is run holds it as a `cartesian` state."""

    positional: ClassVar = ("representation", "file")
    representation: Literal["opm"]
    file: str = Field(min_length=1, description="The OPM file, relative to the scenario's folder.")


StateSpec = Annotated[Union[CartesianState, KeplerianState, InjectionState, LunarZeroIterateState, OpmState],
                      Field(discriminator="representation")]


@event_kind("mis.interpreter.run.handlers.basic:handle_initial")
class InitialEvent(EventBase):
    """The initial state of a vehicle (injection), with its covariance."""

    kind: Literal["initial"] = "initial"
    state: StateSpec = Field(description="`state cartesian|keplerian|injection FRAME CENTER { ... }`, "
                             "`state lunar_zero_iterate { ... }` or `state opm \"FILE\"`.")
    covariance: Covariance | None = Field(None, description="Initial (assumed) state covariance.")
    mass: Mass | None = Field(None, gt=0, description="Mass at this event (default: the spacecraft's).")


class Pulse(MisModel):
    """STEAP's pulsing engine (PREPUL): thrust, pulse duration and spacing."""

    thrust: Force = Field(gt=0, description="Thrust of one pulse.")
    duration: Duration = Field(gt=0, description="Duration of one pulse.")
    spacing: Duration = Field(gt=0, description="Time between pulse starts.")


@event_kind("mis.interpreter.run.handlers.basic:handle_maneuver")
class ManeuverEvent(EventBase):
    """An executed maneuver with a given ΔV (STEAP 'execute only / external ΔV')."""

    kind: Literal["maneuver"] = "maneuver"
    dv: Vec3Velocity = Field(description="The velocity increment.")
    frame: Literal["ICRF", "VNC", "RTN"] = Field(
        "ICRF", description="Axes of dv: ICRF; VNC (velocity, normal, co-normal) or RTN (radial, "
        "transverse, normal) about the vehicle's current central body.")
    model: Literal["impulsive", "finite", "finite_equivalent", "pulse_train"] = Field(
        "impulsive", description="impulsive (STEAP (4.59)); finite: a burn from this epoch along the fixed "
        "inertial direction of dv with the engine's thrust and flow, as long as the ideal |dv| needs (mass "
        "depletion integrated); finite_equivalent: the finite burn that reaches the impulsive trajectory's "
        "state, found by targeting; pulse_train: STEAP's pulses centred on this epoch (4.60)-(4.70).")
    engine: Annotated[str, Ref("engine")] | None = Field(None, description="The engine (fuel accounting).")
    duration: Duration | None = Field(None, gt=0, description="model finite: the burn's duration (dv then "
                                      "gives only its direction); default: as long as the ideal |dv| needs.")
    pulse: Pulse | None = Field(None, description="The pulses of model pulse_train.")
    constraints: Constraints | None = Field(None, description=CONSTRAINTS_DOC)
    verify: Verification | None = Field(None, description=VERIFY_DOC)

    @model_validator(mode="after")
    def _duration_is_finite(self) -> ManeuverEvent:
        if self.duration is not None and self.model != "finite":
            raise ValueError("a maneuver's duration belongs to model finite")
        return self


class Condition(MisModel):
    """A policy condition such as `skip_if dv < 1 m/s`."""

    quantity: Literal["dv", "miss"]
    op: Literal["<", "<=", ">", ">="]
    value: float


class Aimpoint(MisModel):
    """Biased-aimpoint guidance (planetary quarantine; STEAP (7.62)-(7.78), BIAIM): `biased` moves
    the aim point in the impact plane until the probability of impact is at most
    `impact_probability`; `unbiased` removes a bias imparted earlier (the last midcourse)."""

    positional: ClassVar = ("kind",)
    kind: Literal["biased", "unbiased"]
    impact_probability: float | None = Field(None, gt=0, lt=1, description="P_I, the largest "
                                             "probability of impact (biased).")


@event_kind("mis.interpreter.run.handlers.guidance:handle_midcourse")
class MidcourseEvent(EventBase):
    """A midcourse correction: a guidance law toward targets, with execution errors and a policy."""

    kind: Literal["midcourse"] = "midcourse"
    law: _plugin("law") = Field(description="The guidance law and its parameters.")  # type: ignore[valid-type]
    target: Target = Field(description="The target conditions.")
    execution: ExecutionErrors | None = Field(None, description="Execution errors (assumed).")
    skip_if: Condition | None = Field(None, description="Skip the correction when this holds.")
    cap: Velocity | None = Field(None, gt=0, description="Largest ΔV executed.")
    compute_only: Annotated[bool, Flag()] = Field(False, description="Compute and report, do not execute.")
    engine: Annotated[str, Ref("engine")] | None = Field(None, description="The engine (fuel, burn time).")
    pole: Literal["ecliptic", "equator"] = Field("ecliptic", description="B-plane reference pole.")
    execute: TimeSpec | None = Field(None, description="Compute now, execute then: a later time or a "
                                     "geometric event (STEAP KMXQ 4).")
    aimpoint: Aimpoint | None = Field(None, description="Biased-aimpoint guidance (linear laws, "
                                      "covariance and simulate modes).")
    constraints: Constraints | None = Field(None, description=CONSTRAINTS_DOC)
    verify: Verification | None = Field(None, description=VERIFY_DOC)

    @model_validator(mode="after")
    def _aimpoint_needs_a_linear_law(self) -> MidcourseEvent:
        if self.aimpoint is not None and not catalog.spec("law", self.law.plugin).linear:
            linear = ", ".join(s.name for s in catalog.specs("law") if s.linear)
            raise ValueError(f"an aimpoint needs a linear law ({linear}), not {self.law.plugin}")
        return self


@event_kind("mis.interpreter.run.handlers.targeting:handle_targeting")
class TargetingEvent(EventBase):
    """Nonlinear targeting. With `target`: the ΔV at this point that meets the targets at a body
    (NOMNAL). With `vary` and `achieve` (or `minimize`): a general targeting block, solved on the
    whole mission before the run by differential correction or an optimizer, which changes the
    varied values of other events; it has no time of its own."""

    kind: Literal["targeting"] = "targeting"
    target: Target | None = Field(None, description="The target conditions (STEAP target codes).")
    controls: Literal["cartesian", "spherical", "injection_time"] = Field(
        "cartesian", description="Cartesian ΔV, spherical ΔV (speed, in-plane and out-of-plane turns; "
        "STEAP (4.41)), or Cartesian ΔV plus the injection time (MULTAR; only right after the initial state).")
    vary: list[Control] = Field(default_factory=list, description="A control of a general targeting block: "
                                "`vary tli.dv.x guess 3.1 km/s perturb 1 m/s bounds [2.5, 3.5] km/s` (a ΔV "
                                "component, `EVENT.at`, `EVENT.duration`, `EVENT.state.ELEMENT`).")
    achieve: list[Achieve] = Field(default_factory=list, description="A goal: `achieve apoapsis(Earth) at tli == "
                                "42164 km tol 1 km` (a quantity about a body just after an event, or "
                                "`flight_time(EVENT)`).")
    constraint: list[Goal] = Field(default_factory=list, description="A constraint of `minimize`: "
                                   "`constraint periapsis(Moon) at loi >= 1800 km`, or `==` with a tol.")
    minimize: Cost | None = Field(None, description="The cost an optimizer minimizes: `minimize total_dv`, "
                                  "`minimize fuel`, or `minimize QUANTITY(BODY) at EVENT`.")
    method: Literal["newton", "descent", "slsqp", "trust_constr"] = Field(
        "newton", description="Newton-Raphson (damped, with a line search for `vary`), steepest descent (the "
        "flyby form, DESENT), or for `minimize` scipy's SLSQP or trust-constr.")
    jacobian: Literal["central", "forward"] = Field("central", description="Finite differences of the "
                                                    "general form's Jacobian, with each control's perturb.")
    max_iterations: int = Field(20, gt=0, description="Iteration limit (STEAP NITS).")
    dv_max: Velocity | None = Field(None, gt=0, description="Largest step (STEAP DVMAX).")
    pole: Literal["ecliptic", "equator"] = Field("ecliptic", description="B-plane reference pole.")
    compute_only: Annotated[bool, Flag()] = Field(False, description="Compute and report, do not execute.")
    engine: Annotated[str, Ref("engine")] | None = Field(None, description="The engine (fuel accounting).")
    constraints: Constraints | None = Field(None, description=CONSTRAINTS_DOC)

    @model_validator(mode="after")
    def _one_form(self) -> TargetingEvent:
        general = bool(self.vary or self.achieve or self.constraint or self.minimize)
        if not general:
            if self.target is None:
                raise ValueError(f"targeting '{self.name}' needs `target BODY {{ ... }}`, or `vary` and `achieve`")
            return self
        if self.target is not None:
            raise ValueError("`target` is the flyby form of targeting; a block with `vary` states its goals "
                             "with `achieve`")
        if not self.vary:
            raise ValueError(f"targeting '{self.name}' varies nothing: add `vary EVENT.PATH ...`")
        optimizer = self.method in ("slsqp", "trust_constr")
        if optimizer != (self.minimize is not None):
            raise ValueError("`minimize` is solved by method slsqp or trust_constr, and those need a `minimize`"
                             if optimizer else "`minimize` needs method slsqp or trust_constr")
        if self.method == "descent":
            raise ValueError("method descent is the flyby form's; a `vary` block uses newton")
        if not optimizer and not self.achieve:
            raise ValueError(f"targeting '{self.name}' has nothing to achieve: add `achieve QUANTITY(BODY) at "
                             "EVENT == VALUE tol TOL`")
        if optimizer and self.achieve:
            raise ValueError("with `minimize`, goals are constraints: write `constraint ... == VALUE tol TOL`")
        for g in self.constraint:
            if g.op == "==" and g.tol is None:
                raise ValueError(f"the equality constraint {g.label} needs a tol")
        if self.time is not None:
            raise ValueError("a targeting block with `vary` is solved before the run on the whole mission: "
                             "it has no time (remove the `at ...`)")
        return self

    @property
    def general(self) -> bool:
        return bool(self.vary)

    @model_validator(mode="after")
    def _timed(self) -> TargetingEvent:  # replaces EventBase._timed: the general form has no time
        if self.time is None and self.target is not None:
            raise ValueError(f"targeting '{self.name}' needs a time: `at TIME` or `after TIME`")
        return self


class OrbitTarget(MisModel):
    """A desired orbit about a body."""

    positional: ClassVar = ("shape",)
    altitudes: ClassVar = {"radius": Altitude("altitude", body_field="center")}
    shape: Literal["circular", "elliptic"] = "elliptic"
    center: BodyName = "Moon"
    radius: Length | None = Field(None, gt=0, description="Radius of the circular orbit, from the centre of "
                                  "`center`; `altitude 100 km` gives it above the body's radius.")
    altitude: Length | None = Field(None, gt=0, description="The circular orbit's altitude above the radius of "
                                    "`center`, as written (`altitude 100 km`); radius is that radius plus it.")
    a: Length | None = Field(None, gt=0)
    e: float | None = Field(None, ge=0, lt=1, description="Eccentricity (an orbit: below 1).")
    inclination: Angle | None = Field(None, ge=0, le=math.pi, description="Inclination (0 to 180 deg).")
    raan: Angle | None = None
    argp: Angle | None = None


@event_kind("mis.interpreter.run.handlers.orbits:handle_insertion")
class InsertionEvent(EventBase):
    """Orbit insertion: a decision that schedules its execution (STEAP INSERS, MAESTRO retro)."""

    kind: Literal["insertion"] = "insertion"
    motor: Annotated[str, Ref("motor")] | None = None
    engine: Annotated[str, Ref("engine")] | None = None
    strategy: Literal["anti_velocity", "out_of_plane", "in_plane", "optimized", "fixed_attitude", "coplanar",
                      "nonplanar"] = "anti_velocity"
    attitude: Annotated[tuple[float, float], Dim("angle")] | None = Field(
        None, description="Strategy `fixed_attitude`: the solid retro's thrust direction, right ascension and "
        "declination in the body's equatorial frame (the frame of the record's `attitude`), `attitude [236, "
        "-32] deg`; fired where the post-retro trim is least within 30 deg of periapsis (MAESTRO's retro fire "
        "analysis, for scans of the retro attitude).")
    orbit: OrbitTarget | None = None
    constraints: Constraints | None = Field(None, description=CONSTRAINTS_DOC)

    @model_validator(mode="after")
    def _attitude_is_fixed_attitude(self) -> InsertionEvent:
        if (self.attitude is None) != (self.strategy != "fixed_attitude"):
            raise ValueError("strategy fixed_attitude takes an `attitude [RA, Dec] deg`, and only it does")
        if self.strategy == "fixed_attitude" and self.motor is None:
            raise ValueError("strategy fixed_attitude is a solid retro's: give the insertion a `motor`")
        return self


@event_kind("mis.interpreter.run.handlers.orbits:handle_trim")
class TrimEvent(EventBase):
    """Orbit trim maneuvers toward a desired orbit."""

    kind: Literal["trim"] = "trim"
    orbit: OrbitTarget
    method: Literal["hohmann_plane_change", "sun", "targeted"] = "hohmann_plane_change"
    engine: Annotated[str, Ref("engine")] | None = None
    constraints: Constraints | None = Field(None, description=CONSTRAINTS_DOC)
    verify: Verification | None = Field(None, description=VERIFY_DOC)


@event_kind("mis.interpreter.run.handlers.probes:handle_probe_release")
class ProbeReleaseEvent(EventBase):
    """Release of a probe (STEAP PROBE, MPPROP, TPRTRG): a main probe propagated to its stop with its
    own states, or three spin-released miniprobes targeted to their entry sites (MINIQ, GAUSLS)."""

    kind: Literal["probe_release"] = "probe_release"
    probe: Annotated[str, Ref("probe")] = Field(description="The probe released (declared on the spacecraft).")
    dv: Vec3Velocity | None = Field(None, description="Separation ΔV of a main probe, ICRF.")
    stop: TimeSpec | None = Field(None, description="Where a main probe's propagation stops (default "
                                  "impact on `body`, or the entry sphere).")
    body: BodyName | None = Field(None, description="The target body (default: the central body at release).")
    entry_radius: Length | None = Field(None, gt=0, description="Radius of the entry sphere (default the body's "
                                        "radius).")
    spin_rate: AngularRate | None = Field(None, gt=0, description="Miniprobes: the bus spin rate ω.")
    boom: Length | None = Field(None, gt=0, description="Miniprobes: the release arm ℓ (ΔV = ω ℓ).")
    sites: tuple[Annotated[tuple[float, float], Dim("angle")], ...] | None = Field(
        None, description="Miniprobes: three entry sites [declination, right ascension] in the body's "
        "equatorial frame: `sites [[10, 30] deg, [-5, 60] deg, [0, 90] deg]`.")
    separation_sigma: Velocity | None = Field(
        None, ge=0, description="1-sigma error of the separation velocity, each ICRF axis (covariance mode: "
        "added to the velocity block of the probe's knowledge and control covariance at release).")


@event_kind("mis.interpreter.run.handlers.basic:handle_predict")
class PredictEvent(EventBase):
    """A prediction: propagate without data to `to` (default: this event) and report there."""

    kind: Literal["predict"] = "predict"
    to: TimeSpec | None = Field(None, description="The prediction epoch: a time or a geometric event "
                                "(default: this event's epoch).")
    body: BodyName | None = Field(None, description="The body of the B-plane and elements (default: the "
                                  "central body at the prediction epoch).")
    pole: Literal["ecliptic", "equator"] = Field(
        "ecliptic", description="B-plane reference pole: the J2000 ecliptic (STEAP) or the body's equator.")


@event_kind("mis.interpreter.run.handlers.evolution:handle_evolution", modes=("nominal",),
            skipped="predicts the mean orbit of the nominal over months, which a {mode} run does not need "
                    "(run it in {modes} mode)")
class EvolutionEvent(EventBase):
    """Orbit evolution (MAESTRO mode 6, NASA CR-132924 §2.6): the vehicle's orbit predicted over
    `span` by the mission's `averaged` propagator (mean elements, from the osculating state here
    by the automatic start-up) and, with `osculating`, by full integration of the same forces;
    the histories of the elements about `body` every `step`. The vehicle does not move."""

    kind: Literal["evolution"] = "evolution"
    span: Duration = Field(gt=0, description="How long to predict, e.g. `span 365 d`.")
    step: Duration = Field(86400.0, gt=0, description="The interval of the histories.")
    body: BodyName = Field("Moon", description="The body the elements are about (inclination to its equator).")
    osculating: bool = Field(True, description="Also integrate the full (osculating) motion with the same "
                             "forces and report its history beside the mean one.")
    osculating_step: Duration = Field(1800.0, gt=0, description="The interval of the osculating history "
                                      "(shorter than an orbit, so that its short-period envelope shows).")


@event_kind("mis.interpreter.run.handlers.basic:handle_eigen", modes=("covariance", "simulate"),
            skipped="reports a covariance's principal axes, which the trajectory a {mode} run reports does "
                    "not carry (run it in {modes} mode)")
class EigenEvent(EventBase):
    """Principal axes of the position and velocity covariance."""

    kind: Literal["eigen"] = "eigen"
    sigma: Literal[1, 3] = 1


@event_kind("mis.interpreter.run.handlers.basic:handle_quasi_linear", modes=("simulate", "montecarlo"),
            skipped="re-centres a simulated filter's nominal, which a {mode} run does not have (run it in "
                    "{modes} mode)")
class QuasiLinearEvent(EventBase):
    """Re-centre the most recent nominal on the estimate (SIMUL Q-L event, (6.14))."""

    kind: Literal["quasi_linear"] = "quasi_linear"


@event_kind("mis.interpreter.run.handlers.basic:handle_terminate")
class TerminateEvent(EventBase):
    """The end of the run."""

    kind: Literal["terminate"] = "terminate"


Event = Annotated[Union[tuple(k.model for k in written())], Field(discriminator="kind")]  # noqa: UP007

EVENT_CLASSES: dict[str, type[EventBase]] = {k.name: k.model for k in written()}


class Let(MisModel):
    """A named value, `let NAME = EXPR`, as written and as evaluated at check time."""

    name: str = Field(description="The name.")
    expression: str = Field(description="The expression as written in the .mis text.")
    value: float = Field(description="Its value in mis units (km, s, kg, rad and their products).")
    unit: str = Field(description="The mis unit of `value` ('km', 'km^3/s^2'; '1' for a plain number).")


class Scenario(MisModel):
    """A whole .mis scenario."""

    mission: Mission
    bodies: list[BodyDecl] = Field(default_factory=list)
    spacecraft: list[Spacecraft] = Field(default_factory=list)
    worlds: list[World] = Field(default_factory=list)
    stations: list[Station] = Field(default_factory=list)
    sensors: list[Sensor] = Field(default_factory=list)
    stars: list[Star] = Field(default_factory=list)
    schedules: list[Schedule] = Field(default_factory=list)
    events: list[Event] = Field(default_factory=list)
    montecarlo: MonteCarlo | None = None
    output: Output = Field(default_factory=Output)
    lets: list[Let] = Field(default_factory=list, description="The file's `let` values, as written and "
                            "evaluated (for readers: the fields hold the values).")
    expressions: dict[str, str] = Field(
        default_factory=dict, description="Where a field's value was written with a let name or an expression: "
        "the field's path in this JSON form ('/events/0/state/r') -> its value as written ('[r_lo, 0 km, 0 km]').")

    def event(self, name: str) -> EventBase | None:
        return next((e for e in self.events if e.name == name), None)

    def vehicle(self, name: str | None = None) -> Spacecraft | None:
        if name is None:
            return self.spacecraft[0] if len(self.spacecraft) == 1 else None
        return next((s for s in self.spacecraft if s.name == name), None)

    def probe_vehicles(self) -> dict[str, tuple[str, tuple[str, ...]]]:
        """The names a schedule may give to the vehicles `probe_release` creates: name -> (the probe
        declared, the released vehicles it stands for). A main probe is its own name; a `mini`
        declaration's name stands for its three miniprobes NAME_1..NAME_3, each also by its own name."""
        out: dict[str, tuple[str, tuple[str, ...]]] = {}
        for p in (p for sc in self.spacecraft for p in sc.probes):
            if p.kind == "main":
                out[p.name] = (p.name, (p.name,))
            else:
                labels = tuple(f"{p.name}_{k}" for k in (1, 2, 3))
                out[p.name] = (p.name, labels)
                out.update({label: (p.name, (label,)) for label in labels})
        return out


# declaration keyword -> (Scenario field, model class, many?)
DECLARATIONS: dict[str, tuple[str, type[MisModel], bool]] = {
    "mission": ("mission", Mission, False),
    "body": ("bodies", BodyDecl, True),
    "spacecraft": ("spacecraft", Spacecraft, True),
    "world": ("worlds", World, True),
    "station": ("stations", Station, True),
    "sensor": ("sensors", Sensor, True),
    "star": ("stars", Star, True),
    "montecarlo": ("montecarlo", MonteCarlo, False),
    "output": ("output", Output, False),
}
