"""Value types shared by the scenario model: quantities by dimension, times, profiles."""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from mis.stdlib import quantities
from mis.stdlib.psd import semi_definite
from mis.interpreter.frontend.model.base import Dim, MisModel, Ref
from mis.stdlib.timescales import EpochError, to_et

Length = Annotated[float, Dim("length")]
Area = Annotated[float, Dim("area")]
Duration = Annotated[float, Dim("duration")]
Mass = Annotated[float, Dim("mass")]
Velocity = Annotated[float, Dim("velocity")]
Acceleration = Annotated[float, Dim("acceleration")]
GM = Annotated[float, Dim("gm")]
Angle = Annotated[float, Dim("angle")]
AngularRate = Annotated[float, Dim("angular_rate")]
Frequency = Annotated[float, Dim("frequency")]
MassFlow = Annotated[float, Dim("mass_flow")]
Force = Annotated[float, Dim("force")]
Ratio = Annotated[float, Dim("ratio")]
C3 = Annotated[float, Dim("c3")]

Vec3Length = Annotated[tuple[float, float, float], Dim("length")]
Vec3Velocity = Annotated[tuple[float, float, float], Dim("velocity")]
Vec3Acceleration = Annotated[tuple[float, float, float], Dim("acceleration")]
Vec3AccelPSD = Annotated[tuple[float, float, float], Dim("acceleration_psd")]

BodyName = Annotated[str, Ref("body")]
EventName = Annotated[str, Ref("event")]

Frame = Literal["ICRF", "EME2000", "ECLIPJ2000"]

GEOMETRIC_EVENTS = ("periapsis", "apoapsis", "closest_approach", "soi_entry", "soi_exit", "impact", "node",
                    "ascending_node", "descending_node")
GeometricKind = Literal["periapsis", "apoapsis", "closest_approach", "soi_entry", "soi_exit", "impact", "node",
                        "ascending_node", "descending_node"]
QuantityName = Literal[quantities.names()]  # type: ignore[valid-type]
CROSSING_OPS = ("<", "<=", ">", ">=", "==")


class Crossing(MisModel):
    """A stopping condition: the epoch at which a quantity of the state about a body
    (stdlib/quantities.py) crosses a value, `when altitude(Moon) < 120 km`: `<` and `<=` a
    crossing downward, `>` and `>=` upward, `==` either way."""

    quantity: QuantityName = Field(description="The quantity (stdlib/quantities.py), e.g. altitude.")
    body: BodyName = Field(description="The body the quantity is about.")
    op: Literal["<", "<=", ">", ">=", "=="] = Field(description="The crossing's direction.")
    value: float = Field(description="The value crossed, in mis units of the quantity (km, km/s, rad, ...).")

    def describe(self) -> str:
        factor, unit = _SHOWN.get(quantities.QUANTITIES[self.quantity].dimension, (1.0, ""))
        return f"when {self.quantity}({self.body}) {self.op} {self.value * factor:.10g}{unit}"


_SHOWN = {"length": (1.0, " km"), "velocity": (1.0, " km/s"), "c3": (1.0, " km^2/s^2"),
          "angle": (180.0 / math.pi, " deg")}  # how a condition's value is written back


class Epoch(MisModel):
    """A calendar epoch with its time scale, e.g. `1973-06-10T12:15:00 UTC`."""

    iso: str = Field(description="ISO-8601 calendar date and time.")
    scale: Literal["UTC", "TAI", "TT", "TDB"] = Field("UTC", description="The time scale of `iso`.")

    @model_validator(mode="after")
    def _readable(self) -> Epoch:
        try:
            to_et(self.iso, self.scale)
        except EpochError as e:
            raise ValueError(str(e)) from None
        return self

    @property
    def et(self) -> float:
        """TDB seconds past J2000."""
        return to_et(self.iso, self.scale)


class TimeSpec(MisModel):
    """When an event happens: a base plus an offset.

    Written `T0 + 14 h`, `1973-06-10T12:15:00 UTC`, `mc1 + 2 h` (relative to an event),
    `periapsis(Moon)` or `soi_entry(Moon) - 1 h` (geometric, resolved during the run).
    `after X` means at X (plus the offset), ordered after X when both fall at one epoch.
    """

    relation: Literal["at", "after"] = Field("at", description="`at` or `after` (ordering at equal epochs).")
    base: Literal["T0", "epoch", "event", "geometric", "condition"] = Field(
        description="What the offset is counted from.")
    epoch: Epoch | None = Field(None, description="The epoch, for base `epoch`.")
    event: EventName | None = Field(None, description="The event name, for base `event`.")
    geometric: GeometricKind | None = Field(None, description="The geometric event, for base `geometric`.")
    body: BodyName | None = Field(None, description="The body of a geometric event.")
    offset: Duration = Field(0.0, description="Offset from the base (s).")
    altitude: Length | None = Field(None, description="For impact(B, h): the altitude above B's radius.")
    count: int = Field(1, ge=1, description="The n-th occurrence of the geometric event, counted along the "
                       "trajectory as flown from the initial state: apoapsis(Earth, 3).")
    condition: Crossing | None = Field(None, description="For base `condition`: the crossing, "
                                       "`when altitude(Moon) < 120 km`.")

    @model_validator(mode="after")
    def _consistent(self) -> TimeSpec:
        need = {"T0": (), "epoch": ("epoch",), "event": ("event",), "geometric": ("geometric", "body"),
                "condition": ("condition",)}[self.base]
        for name in ("epoch", "event", "geometric", "body", "condition"):
            present = getattr(self, name) is not None
            if present != (name in need):
                raise ValueError(f"a time with base '{self.base}' {'needs' if name in need else 'cannot have'} '{name}'")
        if self.altitude is not None and self.geometric != "impact":
            raise ValueError("only impact(B, altitude) takes an altitude")
        if self.count != 1 and (self.base != "geometric" or self.geometric == "impact"):
            raise ValueError("only a geometric event other than impact takes a count: apoapsis(Earth, 3)")
        if self.relation == "after" and self.offset < 0:
            raise ValueError("'after' needs a non-negative offset; use 'at' for an earlier time")
        return self

    def describe(self) -> str:
        head = {
            "T0": "T0",
            "epoch": f"{self.epoch.iso} {self.epoch.scale}" if self.epoch else "",
            "event": self.event or "",
            "geometric": f"{self.geometric}({self.body}" + (f", {self.altitude:g} km)" if self.altitude else
                                                            f", {self.count})" if self.count != 1 else ")"),
            "condition": self.condition.describe() if self.condition else "",
        }[self.base]
        if self.offset:
            sign = "+" if self.offset > 0 else "-"
            head += f" {sign} {_duration_text(abs(self.offset))}"
        return ("after " if self.relation == "after" else "") + head


def _duration_text(seconds: float) -> str:
    for unit, size in (("d", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= size and (seconds / size).is_integer():
            return f"{seconds / size:g} {unit}"
    return f"{seconds:g} s"


class Profile(MisModel):
    """A quantity over burn time: a constant, a linear ramp `a -> b over T`, or a
    piecewise-linear `table([t, value], ...)`; held at its last value beyond the table."""

    times: tuple[float, ...] = Field(description="Breakpoint times from ignition (s), increasing.")
    values: tuple[float, ...] = Field(description="Values at the breakpoints (mis units).")

    @model_validator(mode="after")
    def _shape(self) -> Profile:
        if len(self.times) != len(self.values) or not self.times:
            raise ValueError("a profile needs as many values as times, and at least one")
        if any(b <= a for a, b in zip(self.times, self.times[1:], strict=False)):
            raise ValueError("profile times must increase")
        if any(v < 0 for v in self.values):
            raise ValueError("profile values must not be negative")
        return self


class ForceProfile(Profile):
    """Thrust over burn time."""

    values: Annotated[tuple[float, ...], Dim("force")] = Field(description="Thrust at the breakpoints.")


class FlowProfile(Profile):
    """Propellant mass flow over burn time."""

    values: Annotated[tuple[float, ...], Dim("mass_flow")] = Field(description="Mass flow at the breakpoints.")


class Covariance(MisModel):
    """A 6x6 state covariance as 1-sigma values and an optional correlation matrix:
    P = diag(sigma) C diag(sigma). Written `diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)`
    (standard deviations), or as a block with `sigma_r`, `sigma_v` and `correlation`."""

    sigma: tuple[float, float, float, float, float, float] = Field(
        description="1-sigma of x, y, z (km) and vx, vy, vz (km/s).")
    correlation: tuple[tuple[float, ...], ...] | None = Field(None, description="6x6 correlation matrix.")

    @field_validator("sigma")
    @classmethod
    def _non_negative(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(s < 0 for s in v):
            raise ValueError("a sigma must not be negative")
        return v

    @field_validator("correlation")
    @classmethod
    def _correlation(cls, c: tuple[tuple[float, ...], ...] | None) -> tuple[tuple[float, ...], ...] | None:
        if c is None:
            return c
        if len(c) != 6 or any(len(row) != 6 for row in c):
            raise ValueError("the correlation matrix must be 6x6")
        for i in range(6):
            if abs(c[i][i] - 1.0) > 1e-12:
                raise ValueError("the correlation matrix must have ones on its diagonal")
            for j in range(6):
                if abs(c[i][j] - c[j][i]) > 1e-12 or abs(c[i][j]) > 1.0:
                    raise ValueError("the correlation matrix must be symmetric with entries in [-1, 1]")
        if not semi_definite(c):
            raise ValueError("the correlation matrix is not positive semi-definite: no state errors have "
                             "these correlations (check the signs of the off-diagonal entries)")
        return c

    def matrix(self) -> list[list[float]]:
        corr = self.correlation or tuple(tuple(1.0 if i == j else 0.0 for j in range(6)) for i in range(6))
        return [[self.sigma[i] * corr[i][j] * self.sigma[j] for j in range(6)] for i in range(6)]


Partition = Literal["solve_for", "consider", "ignore"]


class Uncertain(MisModel):
    """An a-priori 1-sigma of a parameter and how the filter treats it (STEAP (5.1), (8.4)):
    `solve_for` (estimated), `consider` (its uncertainty counted, never estimated) or
    `ignore` (present in the actual world only). Written `5 m consider`."""

    positional: ClassVar = ("sigma", "partition")
    sigma: float = Field(gt=0, description="A-priori 1-sigma (a parameter with no prior cannot be estimated "
                         "or considered).")
    partition: Partition = Field("consider", description="solve_for, consider or ignore.")


class UncertainLength(Uncertain):
    sigma: Length = Field(gt=0, description="A-priori 1-sigma.")


class UncertainVelocity(Uncertain):
    sigma: Velocity = Field(gt=0, description="A-priori 1-sigma.")


class UncertainAngle(Uncertain):
    sigma: Angle = Field(gt=0, description="A-priori 1-sigma.")


class UncertainGM(Uncertain):
    sigma: GM = Field(gt=0, description="A-priori 1-sigma.")


EPHEMERIS_ELEMENTS = ("a", "e", "i", "raan", "argp", "mean_anomaly")


class EphemerisElements(MisModel):
    """Osculating Keplerian elements of a body about its primary (the Moon about the Earth, a planet
    about the Sun), mean ecliptic and equinox of J2000, mu = GM_primary + GM_body: the target-body
    ephemeris elements of STEAP (PLND/MUND; §5.2). Any subset; the body moves at every time t to
    r(elements(t) + δ) (mis.stdlib.ephemeris_elements)."""

    a: Length | None = Field(None, description="Semi-major axis.")
    e: float | None = Field(None, description="Eccentricity.")
    i: Angle | None = Field(None, description="Inclination to the ecliptic.")
    raan: Angle | None = Field(None, description="Longitude of the ascending node.")
    argp: Angle | None = Field(None, description="Argument of periapsis.")
    mean_anomaly: Angle | None = Field(None, description="Mean anomaly.")

    def values(self) -> dict[str, float]:
        """The elements given, by name, in EPHEMERIS_ELEMENTS order."""
        return {k: getattr(self, k) for k in EPHEMERIS_ELEMENTS if getattr(self, k) is not None}

    @model_validator(mode="after")
    def _some(self) -> EphemerisElements:
        if not self.values():
            raise ValueError(f"give at least one element: {', '.join(EPHEMERIS_ELEMENTS)}")
        return self


class EphemerisSigma(EphemerisElements):
    """A-priori 1-sigma of a body's ephemeris elements and their partition (STEAP (5.1), (8.4)):
    `ephemeris_sigma consider { a 1 km; e 1e-7; i 1 arcsec }`; each element given is one parameter
    `ephem.<Body>.<element>` of the augmented state."""

    positional: ClassVar = ("partition",)
    partition: Partition = Field("consider", description="solve_for, consider or ignore.")
    a: Length | None = Field(None, gt=0, description="1-sigma of the semi-major axis.")
    e: float | None = Field(None, gt=0, description="1-sigma of the eccentricity.")
    i: Angle | None = Field(None, gt=0, description="1-sigma of the inclination.")
    raan: Angle | None = Field(None, gt=0, description="1-sigma of the longitude of the ascending node.")
    argp: Angle | None = Field(None, gt=0, description="1-sigma of the argument of periapsis.")
    mean_anomaly: Angle | None = Field(None, gt=0, description="1-sigma of the mean anomaly.")


UNCERTAIN: dict[str, type[Uncertain]] = {
    "length": UncertainLength, "velocity": UncertainVelocity, "angle": UncertainAngle, "gm": UncertainGM,
}
