"""Measurement-type plugins: what a schedule's `range goldstone { sigma 10 m }` does at an epoch.

Each plugin wraps a model of `stdlib/measurements.py` with its site (a ground station or an
onboard sensor), its noise and its parameters, and answers `observe(et, x)`: either an
`Observation` (modelled value, noise sigma, state partials h and partials by parameter name) or
the reason the measurement cannot be made (below the elevation mask, occulted, undefined).

Parameter names (the augmented state's names, shared with the run's layout):
`station.<name>.lat|lon|alt` for station locations, `bias.<id>` for a measurement's bias,
`ephem.<body>.<element>` for the ephemeris elements of the body an optical measurement sees.
States `x` are ICRF, km, km/s, relative to the Earth's centre.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mis.stdlib import ephemeris_elements
from mis.stdlib import measurements as mm
from mis.stdlib.bodies import BODIES
from mis.stdlib.environment import Environment


@dataclass(frozen=True)
class Observation:
    kind: str
    site: str
    value: float
    sigma: float
    h: np.ndarray  # (6,)
    partials: dict[str, float]


@dataclass(frozen=True)
class GroundSite:
    name: str
    station: mm.Station
    min_elevation: float


def _bias_name(ident: str) -> str:
    return f"bias.{ident}"


class _Base:
    kind = ""

    def __init__(self, params: Any, env: Environment, refs: Mapping[str, Any], ident: str):
        self.params, self.env, self.refs, self.ident = params, env, refs, ident
        self.sigma = params.sigma

    @property
    def bias_parameter(self) -> str | None:
        return _bias_name(self.ident) if self.params.bias is not None else None

    def shifted(self, deltas: Mapping[str, float], env: Environment | None = None) -> _Base:
        """This measurement in a world whose parameters deviate by `deltas` (parameter name ->
        deviation); self when none of them is this measurement's (a bias is added by the caller).
        `env`: that world's environment, the deltas applied (what an optical measurement sees)."""
        return self

    def _observation(self, m: mm.Measurement, sigma: float, site: str, prefix: str | None) -> Observation:
        partials: dict[str, float] = {}
        for name, value in m.flat().items():
            if name == "bias":
                if self.bias_parameter is not None:
                    partials[self.bias_parameter] = value
            elif name.startswith("station.") and prefix is not None:
                partials[f"station.{prefix}.{name.split('.', 1)[1]}"] = value
        return Observation(self.kind, site, m.value, sigma, m.h.ravel(), partials)


class _Ground(_Base):
    def shifted(self, deltas: Mapping[str, float], env: Environment | None = None) -> _Base:
        """At the station displaced by the deltas of its `station.<name>.<component>` parameters."""
        site: GroundSite = self.refs["station"]
        offsets = {c: deltas[f"station.{site.name}.{c}"] for c in site.station.names
                   if f"station.{site.name}.{c}" in deltas}
        if not offsets:
            return self
        out = copy.copy(self)
        out.refs = {**self.refs, "station": replace(site, station=mm.displaced(site.station, offsets))}
        return out

    def observe(self, et: float, x: np.ndarray, earth: tuple[np.ndarray, np.ndarray] | None = None) -> Observation | str:
        """The station's geometry at `et` comes from measurements.station_geometry, memoised per
        station, epoch and the Earth orientation model of this measurement's environment (`earth`,
        the rotation a caller may have at hand, is not needed)."""
        site: GroundSite = self.refs["station"]
        model = self.env.earth_orientation if self.env is not None else "iau2006"
        geometry = mm.station_geometry(site.station, et, 0.0, model)  # memoised: the same in every sample
        vis = mm.visibility(x, site.station, et, site.min_elevation, geometry=geometry)
        if not vis.visible:
            return vis.reason
        try:
            m = self.model(x, site.station, et, light_time=self.params.light_time, geometry=geometry)
        except mm.MeasurementGeometryError as e:
            return str(e)
        prefix = site.name if site.station.names else None
        return self._observation(m, self.sigma, site.name, prefix)


class RangePlugin(_Ground):
    kind = "range"
    model = staticmethod(mm.station_range)


class RangeRatePlugin(_Ground):
    kind = "range_rate"
    model = staticmethod(mm.station_range_rate)


class _Optical(_Base):
    """Onboard optical measurements of a body (its position from the ephemeris)."""

    def _target(self, et: float) -> tuple[np.ndarray, float]:
        body = self.params.body
        return self.env.state(body, "Earth", et)[:3], self.env.radius(body)

    def _occulted(self, x: np.ndarray, et: float, target: np.ndarray, radius: float) -> str | None:
        others = {b: (self.env.state(b, "Earth", et)[:3], self.env.radius(b))
                  for b in ("Earth", "Moon") if b != self.params.body}
        occ = mm.occultation(x[:3], target, radius, others, self.params.body)
        return occ.reason if occ.occulted else None

    def observe(self, et: float, x: np.ndarray, earth: tuple[np.ndarray, np.ndarray] | None = None) -> Observation | str:
        target, radius = self._target(et)
        reason = self._occulted(x, et, target, radius)
        if reason is not None:
            return reason
        try:
            m, sigma = self.model(x, target, radius)
        except mm.MeasurementGeometryError as e:
            return str(e)
        obs = self._observation(m, sigma, self.params.sensor, None)
        return replace(obs, partials={**obs.partials, **self._ephemeris_partials(m, et)})

    def _ephemeris_partials(self, m: mm.Measurement, et: float) -> dict[str, float]:
        """d value / d ephem.<B>.<element> = d value / d X_p · d X_p / d element (STEAP (5.35)-(5.37),
        TARPRL): X_p the target relative to the Earth, moved by the elements of the target, the Earth
        or the Moon (the Earth–Moon pair moves about its barycentre, ephemeris_elements)."""
        flat = m.flat()
        grad = np.array([flat.get(f"target_position.{c}", 0.0) for c in "xyz"])
        eph, out = self.env.ephemeris, {}
        for moved in dict.fromkeys((self.params.body, "Earth", "Moon")):
            if BODIES[moved].parent is None:
                continue
            w = ephemeris_elements.relative_weight(eph, moved, self.params.body, "Earth")
            if w != 0.0:
                row = w * grad @ ephemeris_elements.position_partials(eph, moved, et)
                out.update({f"ephem.{moved}.{el}": float(v)
                            for el, v in zip(ephemeris_elements.ELEMENTS, row, strict=True)})
        return out

    def shifted(self, deltas: Mapping[str, float], env: Environment | None = None) -> _Base:
        """In the world `env` (the deltas already applied to it), else with the `ephem.*` deltas
        applied to this one's environment: the target where that world has it."""
        if env is None:
            ephem = {k: v for k, v in deltas.items() if k.startswith("ephem.")}
            env = self.env.shifted(ephem) if ephem else self.env
        if env is self.env:
            return self
        out = copy.copy(self)
        out.env = env
        return out


class StarPlanetAnglePlugin(_Optical):
    kind = "star_planet_angle"

    def model(self, x, target, radius):
        return mm.star_planet_angle(x, target, self.refs["star"]), self.sigma


class PlanetDiameterPlugin(_Optical):
    kind = "planet_diameter"

    def model(self, x, target, radius):
        return mm.apparent_diameter(x, target, radius), self.sigma


class OpticalRangePlugin(_Optical):
    kind = "optical_range"

    def model(self, x, target, radius):
        m = mm.optical_range(x, target, radius)
        return m, mm.optical_range_sigma(m.value, radius, self.sigma)

