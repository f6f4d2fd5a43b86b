"""Units of the .mis language and their dimensions.

Inside mis every quantity is a float in the units km, s, kg, rad (and their products);
a unit written in a scenario is converted to those at load, after its dimension is checked
against the dimension the field expects. The grammar's UNIT terminal lists the same atoms.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

# A dimension is a vector of exponents over (length, time, mass, angle). Angle is kept as a
# base dimension, although it is dimensionless in SI, so that "expected an angle" can be told
# apart from "expected a plain ratio".
Dimension = tuple[int, int, int, int]

_ATOMS: dict[str, tuple[float, Dimension]] = {
    # length (km)
    "km": (1.0, (1, 0, 0, 0)),
    "m": (1e-3, (1, 0, 0, 0)),
    "cm": (1e-5, (1, 0, 0, 0)),
    "mm": (1e-6, (1, 0, 0, 0)),
    "AU": (149597870.7, (1, 0, 0, 0)),
    "au": (149597870.7, (1, 0, 0, 0)),
    # time (s)
    "s": (1.0, (0, 1, 0, 0)),
    "ms": (1e-3, (0, 1, 0, 0)),
    "min": (60.0, (0, 1, 0, 0)),
    "h": (3600.0, (0, 1, 0, 0)),
    "d": (86400.0, (0, 1, 0, 0)),
    "day": (86400.0, (0, 1, 0, 0)),
    "days": (86400.0, (0, 1, 0, 0)),
    "yr": (365.25 * 86400.0, (0, 1, 0, 0)),
    "Hz": (1.0, (0, -1, 0, 0)),
    "kHz": (1e3, (0, -1, 0, 0)),
    "MHz": (1e6, (0, -1, 0, 0)),
    "GHz": (1e9, (0, -1, 0, 0)),
    # mass (kg)
    "kg": (1.0, (0, 0, 1, 0)),
    "g": (1e-3, (0, 0, 1, 0)),
    # force (kg km / s^2): 1 N = 1 kg m/s^2 = 1e-3 kg km/s^2
    "N": (1e-3, (1, -2, 1, 0)),
    "kN": (1.0, (1, -2, 1, 0)),
    "mN": (1e-6, (1, -2, 1, 0)),
    "lbf": (4.4482216152605e-3, (1, -2, 1, 0)),
    # power (kg km^2 / s^3)
    "W": (1e-6, (2, -3, 1, 0)),
    # angle (rad)
    "rad": (1.0, (0, 0, 0, 1)),
    "deg": (math.pi / 180.0, (0, 0, 0, 1)),
    "mrad": (1e-3, (0, 0, 0, 1)),
    "urad": (1e-6, (0, 0, 0, 1)),
    "arcmin": (math.pi / (180.0 * 60.0), (0, 0, 0, 1)),
    "arcsec": (math.pi / (180.0 * 3600.0), (0, 0, 0, 1)),
    # ratios
    "%": (1e-2, (0, 0, 0, 0)),
    "ppm": (1e-6, (0, 0, 0, 0)),
}

# Named dimensions that fields of the scenario model declare, with an example unit each.
DIMENSIONS: dict[str, tuple[Dimension, str]] = {
    "length": ((1, 0, 0, 0), "km"),
    "area": ((2, 0, 0, 0), "m^2"),
    "duration": ((0, 1, 0, 0), "s"),
    "mass": ((0, 0, 1, 0), "kg"),
    "velocity": ((1, -1, 0, 0), "km/s"),
    "acceleration": ((1, -2, 0, 0), "km/s^2"),
    "acceleration_psd": ((2, -4, 0, 0), "km^2/s^4"),
    "gm": ((3, -2, 0, 0), "km^3/s^2"),
    "c3": ((2, -2, 0, 0), "km^2/s^2"),
    "angle": ((0, 0, 0, 1), "deg"),
    "angular_rate": ((0, -1, 0, 1), "deg/s"),
    "frequency": ((0, -1, 0, 0), "MHz"),
    "mass_flow": ((0, -1, 1, 0), "kg/s"),
    "force": ((1, -2, 1, 0), "N"),
    "ratio": ((0, 0, 0, 0), "%"),
    "area_to_mass": ((2, 0, -1, 0), "m^2/kg"),
}

# The largest power a unit atom may carry (km^3/s^2 needs 3): larger ones are typing mistakes,
# and would overflow the conversion factor (AU^300) or the integer parser (a 4301-digit power).
MAX_POWER = 9

_UNIT_RE = re.compile(r"([A-Za-z%]+)(?:\^(-?\d+))?")


class UnitError(ValueError):
    """An unknown unit or one of the wrong dimension; the message is user-facing."""


@dataclass(frozen=True, slots=True)
class Unit:
    text: str
    factor: float  # multiply a value in this unit to get km/s/kg/rad
    dimension: Dimension


def parse_unit(text: str) -> Unit:
    """'km/s^2' -> Unit(factor=1.0, dimension=(1,-2,0,0)). Each '/' divides by the next atom."""
    factor = 1.0
    dim = [0, 0, 0, 0]
    sign = 1
    for part in re.split(r"([*/])", text):
        if part in ("*", "/"):
            sign = -1 if part == "/" else 1
            continue
        m = _UNIT_RE.fullmatch(part)
        if m is None or m.group(1) not in _ATOMS:
            raise UnitError(f"unknown unit '{part}'")
        f, d = _ATOMS[m.group(1)]
        exponent = m.group(2) or "1"
        if len(exponent.lstrip("-")) > 2 or abs(int(exponent)) > MAX_POWER:
            raise UnitError(f"the power of '{m.group(1)}' is too large: a unit's power is at most {MAX_POWER}")
        power = sign * int(exponent)
        factor *= f**power
        for i in range(4):
            dim[i] += d[i] * power
    if not (math.isfinite(factor) and factor > 0.0):
        raise UnitError(f"'{text}' is too large or too small to convert to km, s, kg, rad")
    return Unit(text, factor, (dim[0], dim[1], dim[2], dim[3]))


def dimension_name(dim: Dimension) -> str:
    for name, (d, _) in DIMENSIONS.items():
        if d == dim:
            return name
    parts = [f"{sym}^{p}" if p != 1 else sym for sym, p in zip(("km", "s", "kg", "rad"), dim, strict=True) if p]
    return "·".join(parts) if parts else "ratio"


def convert(value: float, unit_text: str, expected: str) -> float:
    """A value in `unit_text` converted to mis units, checking it has dimension `expected`."""
    unit = parse_unit(unit_text)
    want, example = DIMENSIONS[expected]
    if unit.dimension != want:
        raise UnitError(
            f"expected {_article(expected)} {expected.replace('_', ' ')} (e.g. {example}), "
            f"but '{unit_text}' is {_article(dimension_name(unit.dimension))} {dimension_name(unit.dimension).replace('_', ' ')}"
        )
    return value * unit.factor


def mis_unit(expected: str) -> str:
    """The unit a quantity of this dimension has inside mis and in the JSON form: 'km/s^2'."""
    return dimension_unit(DIMENSIONS[expected][0])


def dimension_unit(dim: Dimension) -> str:
    """The mis unit of a dimension: (1, -2, 0, 0) -> 'km/s^2', (0, 0, 0, 0) -> '1'."""
    num = [(sym, p) for sym, p in zip(("km", "s", "kg", "rad"), dim, strict=True) if p > 0]
    den = [(sym, -p) for sym, p in zip(("km", "s", "kg", "rad"), dim, strict=True) if p < 0]

    def part(items: list[tuple[str, int]]) -> str:
        return "*".join(sym if p == 1 else f"{sym}^{p}" for sym, p in items)

    if not num and not den:
        return "1"
    return (part(num) or "1") + ("/" + part(den) if den else "")


def units_for(expected: str) -> list[str]:
    """Atoms and common compounds with the given dimension, for completion."""
    want = DIMENSIONS[expected][0]
    simple = [a for a, (_, d) in _ATOMS.items() if d == want and a not in ("au", "days")]
    compounds = {
        "velocity": ["km/s", "m/s", "mm/s", "cm/s"],
        "acceleration": ["km/s^2", "m/s^2", "mm/s^2"],
        "acceleration_psd": ["km^2/s^4", "m^2/s^4"],
        "gm": ["km^3/s^2", "m^3/s^2"],
        "c3": ["km^2/s^2"],
        "angular_rate": ["deg/s", "rad/s", "deg/h"],
        "mass_flow": ["kg/s", "g/s"],
        "area": ["m^2", "km^2", "cm^2"],
        "area_to_mass": ["m^2/kg"],
    }.get(expected, [])
    return simple + compounds


def _article(word: str) -> str:
    return "an" if word[:1] in "aeiou" else "a"
