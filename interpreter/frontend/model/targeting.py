"""The model of a general targeting block: its controls (`vary`), goals (`achieve`), constraints
(`constraint`) and cost (`minimize`), written inside a `targeting` event.

A control is a path into the scenario, as statement keys are written in the file (the `--set`
vocabulary): `tli.dv.x` (a maneuver's ΔV component in the maneuver's frame), `tli.at` (the
offset of its time), `tli.duration` (a finite burn's duration), `injection.state.a` or
`injection.state.r.x` (an element of an initial state). A goal is a quantity of
stdlib/quantities.py about a body at an event (`apoapsis(Earth) at tli == 42164 km tol 1 km`),
or `flight_time(EVENT) at EVENT2`. Values are in mis units (km, s, kg, rad); the lowering
checks the units against each path's and quantity's dimension (CONTROL_DIMENSIONS,
goal_dimension), and interpreter/frontend/physical.py checks each path against the event it names.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from mis.interpreter.frontend.model.base import MisModel
from mis.interpreter.frontend.model.types import BodyName, EventName
from mis.stdlib import quantities

# the components of a maneuver's dv: x, y, z in any frame, or the frame's own axis letters
DV_COMPONENTS = {"x": 0, "y": 1, "z": 2}
FRAME_COMPONENTS = {"ICRF": ("x", "y", "z"), "VNC": ("v", "n", "c"), "RTN": ("r", "t", "n")}
# an initial state's elements by representation, with their dimensions
STATE_ELEMENTS = {
    "keplerian": {"a": "length", "e": "ratio", "i": "angle", "raan": "angle", "argp": "angle", "nu": "angle"},
    "injection": {"r": "length", "ra": "angle", "dec": "angle", "v": "velocity", "fpa": "angle",
                  "azimuth": "angle"},
    "cartesian": {f"{vec}.{c}": dim for vec, dim in (("r", "length"), ("v", "velocity")) for c in "xyz"},
}
TIME_QUANTITIES = {"flight_time": "the time from the event named in the call to the goal's event"}
COSTS = {"total_dv": ("velocity", "the sum of |ΔV| of the events flown up to the last event the block names"),
         "fuel": ("mass", "the propellant burnt up to the last event the block names (engines with an isp)")}


def control_dimension(path: tuple[str, ...]) -> str | None:
    """The dimension of a control path after its event (`("dv", "x")` -> velocity), or None."""
    if path == ("at",) or path == ("duration",):
        return "duration"
    if len(path) == 2 and path[0] == "dv":
        known = set(DV_COMPONENTS) | {c for cs in FRAME_COMPONENTS.values() for c in cs}
        return "velocity" if path[1] in known else None
    if len(path) >= 2 and path[0] == "state":
        element = ".".join(path[1:])
        return next((els[element] for els in STATE_ELEMENTS.values() if element in els), None)
    return None


CONTROL_PATHS = "EVENT.dv.x|y|z (or the frame's v, n, c / r, t, n), EVENT.at, EVENT.duration, EVENT.state.ELEMENT"


def goal_dimension(quantity: str) -> str | None:
    if quantity in TIME_QUANTITIES:
        return "duration"
    if quantity in COSTS:
        return COSTS[quantity][0]
    q = quantities.QUANTITIES.get(quantity)
    return q.dimension if q is not None else None


class Control(MisModel):
    """`vary EVENT.PATH guess V perturb P max_step S bounds [LO, HI]`: a value the targeter changes.
    The guess defaults to the value written in the file, the perturbation (the finite-difference
    step) to 1e-6 of the guess's scale, the largest step and the bounds to none."""

    event: EventName = Field(description="The event whose value is varied.")
    path: tuple[str, ...] = Field(min_length=1, description="The statement keys after the event: "
                                  "`[\"dv\", \"x\"]`, `[\"at\"]`, `[\"duration\"]`, `[\"state\", \"a\"]`.")
    guess: float | None = Field(None, description="The initial guess (default: the value in the file).")
    perturb: float | None = Field(None, gt=0, description="The finite-difference step of the Jacobian.")
    max_step: float | None = Field(None, gt=0, description="The largest change of one Newton step (GMAT's "
                                   "MaxStep); a longer step is shortened, keeping its direction.")
    lower: float | None = Field(None, description="The lower bound: `bounds [LO, HI]` (mis units).")
    upper: float | None = Field(None, description="The upper bound: `bounds [LO, HI]` (mis units).")

    @model_validator(mode="after")
    def _consistent(self) -> Control:
        if control_dimension(self.path) is None:
            raise ValueError(f"'{self.label}' is not a control: vary {CONTROL_PATHS}")
        if self.lower is not None and self.upper is not None and self.lower >= self.upper:
            raise ValueError(f"the bounds of '{self.label}' are empty: the lower bound must be below the upper")
        g, lo, hi = self.guess, self.lower, self.upper
        if g is not None and ((lo is not None and g < lo) or (hi is not None and g > hi)):
            raise ValueError(f"the guess of '{self.label}' lies outside its bounds")
        return self

    @property
    def label(self) -> str:
        return ".".join((self.event, *self.path))


class Goal(MisModel):
    """`achieve QUANTITY(BODY) at EVENT == VALUE tol TOL`, or a constraint `... <= VALUE` / `>= VALUE`:
    a quantity of the state just after EVENT (stdlib/quantities.py), or `flight_time(EVENT0)`."""

    quantity: str = Field(description="A quantity of stdlib/quantities.py, or flight_time.")
    body: BodyName | None = Field(None, description="The body the quantity is measured about.")
    since: EventName | None = Field(None, description="flight_time's start event.")
    event: EventName = Field(description="The event just after which the state is read.")
    op: Literal["==", "<=", ">="] = Field("==", description="== for a goal, <= or >= for a constraint.")
    value: float = Field(description="The value wanted (mis units).")
    tol: float | None = Field(None, gt=0, description="The tolerance of an equality (mis units).")

    @model_validator(mode="after")
    def _known(self) -> Goal:
        if goal_dimension(self.quantity) is None or self.quantity in COSTS:
            raise ValueError(f"unknown quantity '{self.quantity}'")
        if self.quantity in TIME_QUANTITIES:
            if self.since is None:
                raise ValueError(f"{self.quantity} names the event it counts from: {self.quantity}(EVENT)")
        elif self.body is None:
            raise ValueError(f"{self.quantity} is measured about a body: {self.quantity}(BODY)")
        return self

    @property
    def label(self) -> str:
        arg = self.since if self.quantity in TIME_QUANTITIES else self.body
        return f"{self.quantity}({arg}) at {self.event}"


class Achieve(Goal):
    """`achieve QUANTITY(BODY) at EVENT == VALUE tol TOL`: a goal of differential correction."""

    @model_validator(mode="after")
    def _equality(self) -> Achieve:
        if self.op != "==" or self.tol is None:
            raise ValueError(f"`achieve {self.label}` needs `== VALUE tol TOL` (a constraint of `minimize` may "
                             "be an inequality)")
        return self


class Cost(MisModel):
    """`minimize total_dv`, `minimize fuel`, or `minimize QUANTITY(BODY) at EVENT`."""

    quantity: str = Field(description="total_dv, fuel, or a quantity of stdlib/quantities.py.")
    body: BodyName | None = Field(None, description="The body of a state quantity.")
    since: EventName | None = Field(None, description="flight_time's start event.")
    event: EventName | None = Field(None, description="The event of a state quantity.")

    @model_validator(mode="after")
    def _known(self) -> Cost:
        if goal_dimension(self.quantity) is None:
            raise ValueError(f"unknown cost '{self.quantity}' (total_dv, fuel, or a quantity at an event)")
        if self.quantity not in COSTS and self.event is None:
            raise ValueError(f"minimize {self.quantity}(...) at EVENT: the event to read it at")
        return self

    @property
    def label(self) -> str:
        if self.quantity in COSTS:
            return self.quantity
        arg = self.since if self.quantity in TIME_QUANTITIES else self.body
        return f"{self.quantity}({arg}) at {self.event}"
