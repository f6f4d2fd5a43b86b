"""The physical environment a run sees: the ephemeris and the body constants in force.

One `Environment` per world (assumed, actual): the scenario's `body` overrides and a world's
GM values and scale factors are applied here, and every propagator and model asks it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mis.stdlib import ephemeris_elements
from mis.stdlib.bodies import BODIES, Body, soi_radius
from mis.stdlib.ephemeris import Ephemeris


@dataclass
class Environment:
    ephemeris: Ephemeris
    gm_values: Mapping[str, float] = field(default_factory=dict)  # body -> GM override
    gm_scales: Mapping[str, float] = field(default_factory=dict)  # body -> factor
    radii: Mapping[str, float] = field(default_factory=dict)
    soi_radii: Mapping[str, float] = field(default_factory=dict)
    # (t0, t1) ET s: the span a run can reach, where `shifted` refits an ephemeris (None: all of it)
    window: tuple[float, float] | None = None
    j2_values: Mapping[str, float] = field(default_factory=dict)  # body -> J2 override
    # the Earth orientation model of the ground stations (mis.stdlib.frames.EARTH_ORIENTATION_MODELS)
    earth_orientation: str = "iau2006"
    # body -> its spherical-harmonic field (mis.stdlib.gravity_field.ShadrField), from the
    # scenario's `body NAME { gravity ... }`; the Moon's default is the shipped GL0660B 8 x 8
    gravity_fields: Mapping[str, Any] = field(default_factory=dict)
    # added to the propagator's radiation-pressure coefficient srp_cr: the dynamic parameter "srp.cr"
    srp_cr_delta: float = 0.0

    def body(self, name: str) -> Body:
        return BODIES[name]

    def gm(self, name: str) -> float:
        base = self.gm_values.get(name, BODIES[name].gm)
        return base * self.gm_scales.get(name, 1.0)

    def radius(self, name: str) -> float:
        return self.radii.get(name, BODIES[name].radius)

    def j2(self, name: str) -> float:
        """The unnormalised J2 in force (the scenario's `body` override, else the body table's)."""
        return self.j2_values.get(name, BODIES[name].j2)

    def gravity_field(self, name: str) -> np.ndarray:
        """The packed non-central field of `name` (mis.stdlib.harmonics.pack): its declared field,
        else (the Moon) the shipped GL0660B to degree 8."""
        from mis.stdlib import gravity_field, harmonics

        f = self.gravity_fields.get(name)
        if f is None:
            if name != "Moon":
                raise ValueError(f"{name} has no spherical-harmonic field (declare `gravity` in its body block)")
            f = gravity_field.shipped()
        return harmonics.pack(f.gm, f.radius, f.c, f.s, f.degree)

    def soi(self, name: str) -> float:
        return self.soi_radii.get(name, soi_radius(name, self.gm(name)))

    def state(self, body: str, center: str, et: float) -> np.ndarray:
        """State of `body` relative to `center` (ICRF, km, km/s)."""
        return self.ephemeris.state(body, center, et)

    def shifted(self, deltas: Mapping[str, float]) -> Environment:
        """This environment with dynamic parameters moved by `deltas` (parameter name -> deviation,
        the names of the run's augmented state): "gm.<Body>" makes GM(Body) = gm(Body) + delta,
        whatever override or scale gave gm(Body). Used for the Θ columns (central differences) and
        for the actual world of a simulated sample (its GMs drawn from their priors).

        "ephem.<Body>.<element>" offsets the body's osculating elements about its primary (a, e, i,
        raan, argp, mean_anomaly; STEAP PLND/MUND): the ephemeris is refit with the body at
        r(elements(t) + δ) (mis.stdlib.ephemeris_elements), the Earth–Moon barycentre kept; with
        a `window`, on the records that overlap it only (outside, the body is not moved).

        "srp.cr" adds delta to the propagator's radiation-pressure coefficient `srp_cr`."""
        gm_values, gm_scales = dict(self.gm_values), dict(self.gm_scales)
        offsets: dict[str, np.ndarray] = {}
        srp_cr_delta = self.srp_cr_delta
        for name, delta in deltas.items():
            kind, _, body = name.partition(".")
            body, _, element = body.partition(".")
            if name == "srp.cr":
                srp_cr_delta += delta
            elif kind == "gm" and body in BODIES and not element:
                gm_values[body] = self.gm(body) + delta
                gm_scales.pop(body, None)  # gm_values now holds the scaled value
            elif kind == "ephem" and body in BODIES and element in ephemeris_elements.ELEMENTS:
                offsets.setdefault(body, np.zeros(6))[ephemeris_elements.element_index(element)] += delta
            else:
                raise ValueError(f"not a dynamic parameter an environment can shift: {name!r}")
        ephemeris = self.ephemeris
        if offsets:
            ephemeris = ephemeris_elements.offset_ephemeris(ephemeris, offsets, self.window)
        return replace(self, ephemeris=ephemeris, gm_values=gm_values, gm_scales=gm_scales,
                       srp_cr_delta=srp_cr_delta)
