"""JSON Schemas of the MCAP channels (the output contract, docs/output.md)."""

from __future__ import annotations

from typing import Any

_VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}

STATE: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mis.State",
    "description": "A vehicle's state: position and velocity relative to `center`, ICRF axes.",
    "type": "object",
    "properties": {
        "et": {"type": "number", "description": "TDB seconds past J2000"},
        "utc": {"type": "string", "description": "ISO-8601 UTC"},
        "frame": {"type": "string", "const": "ICRF"},
        "center": {"type": "string"},
        "r_km": _VEC3,
        "v_km_s": _VEC3,
    },
    "required": ["et", "utc", "frame", "center", "r_km", "v_km_s"],
}

EVENT: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mis.Event",
    "description": "An executed event and its results (the same fields as in summary.json).",
    "type": "object",
    "properties": {
        "name": {"type": "string"},
        "kind": {"type": "string"},
        "et": {"type": "number"},
        "utc": {"type": "string"},
        "dv_km_s": _VEC3,
        "dv_m_s": {"type": "number"},
        "fuel_kg": {"type": "number"},
        "burn_s": {"type": "number"},
        "elements": {"type": ["object", "null"]},
        "bplane": {"type": ["object", "null"]},
    },
    "required": ["name", "kind", "et", "utc"],
}

_VEC6 = {"type": "array", "items": {"type": "number"}, "minItems": 6, "maxItems": 6}
_MATRIX6 = {"type": "array", "items": {"type": "array", "items": {"type": "number"}, "minItems": 6, "maxItems": 6},
            "minItems": 6, "maxItems": 6}

COVARIANCE: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mis.Covariance",
    "description": "The knowledge covariance P (km, km/s) of a vehicle's state, its 1-sigma values, the "
                   "control covariance P_control, and the 1-sigma of the augmented parameters; with a "
                   "`world actual`, the actual second moment P_actual = E[x~ x~^T] and mean mean_actual = "
                   "E[x~] of the filter's estimation error x~ = x^ - x and their root-mean-square sigmas "
                   "(generalized covariance, STEAP ch. 8); in simulate mode the simulated estimation error "
                   "x^ - x itself (estimation_error_r_km, estimation_error_v_km_s).",
    "type": "object",
    "properties": {
        "et": {"type": "number"},
        "utc": {"type": "string"},
        "P": _MATRIX6,
        "P_control": _MATRIX6,
        "sigma_r_km": _VEC3,
        "sigma_v_km_s": _VEC3,
        "sigma_rss_r_km": {"type": "number"},
        "sigma_rss_v_km_s": {"type": "number"},
        "parameters": {"type": "object", "additionalProperties": {"type": "number"}},
        "P_actual": _MATRIX6,
        "mean_actual": _VEC6,
        "sigma_actual_r_km": _VEC3,
        "sigma_actual_v_km_s": _VEC3,
        "sigma_rss_actual_r_km": {"type": "number"},
        "sigma_rss_actual_v_km_s": {"type": "number"},
        "estimation_error_r_km": _VEC3,
        "estimation_error_v_km_s": _VEC3,
    },
    "required": ["et", "utc", "P", "sigma_r_km", "sigma_v_km_s"],
}

MEASUREMENT: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mis.Measurement",
    "description": "A processed measurement: its modelled value, noise sigma and the predicted sigma of "
                   "its innovation (sqrt of H P H^T + R) before the update.",
    "type": "object",
    "properties": {
        "et": {"type": "number"},
        "utc": {"type": "string"},
        "schedule": {"type": "string"},
        "vehicle": {"type": "string", "description": "the released probe measured (absent: the main one)"},
        "kind": {"type": "string"},
        "site": {"type": "string"},
        "value": {"type": "number"},
        "sigma": {"type": "number"},
        "sigma_predicted": {"type": "number"},
    },
    "required": ["et", "utc", "kind", "site", "value", "sigma"],
}

RESIDUAL: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mis.Residual",
    "description": "A measurement residual of simulate or od mode (STEAP (6.5)-(6.8): observed - predicted, in the "
                   "measurement's unit: km, km/s, rad), the predicted sigma of that innovation (sqrt of "
                   "H P H^T + R) and their ratio.",
    "type": "object",
    "properties": {
        "et": {"type": "number"},
        "utc": {"type": "string"},
        "vehicle": {"type": "string", "description": "the released probe measured (absent: the main one)"},
        "kind": {"type": "string"},
        "site": {"type": "string"},
        "observed": {"type": "number", "description": "the simulated measurement Y (6.3)-(6.4)"},
        "residual": {"type": ["number", "null"], "description": "od mode: the post-fit residual (null: the "
                     "observation could not be modelled)"},
        "sigma": {"type": "number"},
        "ratio": {"type": ["number", "null"]},
        "prefit": {"type": ["number", "null"], "description": "od mode: the residual about the a-priori state"},
        "edited": {"type": "boolean", "description": "od mode: left out of the batch by the k-sigma editing"},
    },
    "required": ["et", "utc", "kind", "site", "residual", "sigma"],
}

VERIFICATION: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mis.Verification",
    "description": "One sample of a burn verification (MAESTRO mode 5): the finite burn's thrust, mass and "
                   "state, and each station's view, at `t_s` seconds after ignition.",
    "type": "object",
    "properties": {
        "et": {"type": "number"},
        "utc": {"type": "string"},
        "event": {"type": "string", "description": "the burn's event"},
        "t_s": {"type": "number", "description": "time since ignition"},
        "thrust_n": {"type": "number"},
        "mass_kg": {"type": "number"},
        "center": {"type": "string"},
        "r_km": _VEC3,
        "v_km_s": _VEC3,
        "stations": {"type": "object", "description": "per station: range_km, range_rate_km_s, "
                     "elevation_deg, visible, and doppler_hz, frequency_hz when it declares a frequency"},
    },
    "required": ["et", "utc", "event", "t_s", "thrust_n", "mass_kg", "r_km", "v_km_s", "stations"],
}
