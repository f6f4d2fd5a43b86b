"""Entry-condition dispersions: a state covariance mapped linearly onto an entry sphere.

Units km, s, rad; x_rel = [r, v] relative to the body at the nominal entry (|r| = the sphere's
radius R), P its 6×6 covariance, in the same inertial axes. The entry site is given in a site frame
ρ = M(t) r (inertial -> site frame, e.g. the body's equatorial frame of date), with dM/dt at the
nominal entry.

A deviation δx = (δr, δv) at the nominal entry time moves the crossing of the sphere by
    δt = −(r̂·δr)/(r̂·v)                                  (the first-order root of |r + δr + v δt| = R)
so the entry state deviates by
    δr_e = δr + v δt,   δv_e = δv + a δt,   a = −μ r/|r|³  (point-mass acceleration of the body).
The entry conditions and their first-order deviations (V = |v|, sin γ = r·v/(R V)):
    speed          δV = v̂·δv_e
    flight path    δγ = [(v·δr_e + r·δv_e)/(R V) − sin γ (r̂·δr_e/R + δV/V)] / cos γ
    time           δt
    site           δρ = M δr_e + (dM/dt) r δt  (the site frame's rotation over δt)
                   δlat = (ẑ − sin(lat) ρ̂)·δρ / (R cos lat),
                   δlon = (ρ_x δρ_y − ρ_y δρ_x)/(ρ_x² + ρ_y²)
with lat = asin(ρ_z/R), lon = atan2(ρ_y, ρ_x). The Jacobian J = ∂(γ, V, t, lat, lon)/∂x gives the
5×5 covariance J P Jᵀ. The site ellipse is that of the 2×2 covariance of the surface displacement
(east, north) = (R cos(lat) δlon, R δlat) at radius R: semi-axes the square roots of its
eigenvalues, the major axis's azimuth measured from north toward east, in [0°, 180°).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EntrySigmas:
    """1-sigma entry conditions (rad, km/s, s, rad, rad), the site ellipse (km, deg), the Jacobian
    ∂(γ, V, t, lat, lon)/∂(r, v) (5×6) and the 5×5 covariance of the entry conditions."""

    sigma_gamma: float
    sigma_speed: float
    sigma_time: float
    sigma_lat: float
    sigma_lon: float
    rho_lat_lon: float
    smaa_km: float
    smia_km: float
    azimuth_deg: float
    jacobian: np.ndarray
    covariance: np.ndarray


def entry_jacobian(x_rel, mu: float, rmat=None, rdot=None) -> np.ndarray:
    """∂(γ, V, t, lat, lon)/∂(r, v) at the entry sphere through x_rel (module docstring).
    rmat: inertial -> site frame (default identity); rdot: its time derivative (default zero)."""
    x = np.asarray(x_rel, float)
    r, v = x[:3], x[3:]
    m = np.eye(3) if rmat is None else np.asarray(rmat, float)
    mdot = np.zeros((3, 3)) if rdot is None else np.asarray(rdot, float)
    big_r, speed = float(np.linalg.norm(r)), float(np.linalg.norm(v))
    r_hat, v_hat = r / big_r, v / speed
    radial = float(r_hat @ v)
    if abs(radial) < 1e-12 * speed:
        raise ValueError("the state grazes the entry sphere (r̂·v = 0): the crossing time is undefined")
    a = -mu * r / big_r**3
    d_t = np.concatenate([-r_hat / radial, np.zeros(3)])  # δt
    d_r = np.hstack([np.eye(3), np.zeros((3, 3))]) + np.outer(v, d_t)  # δr_e
    d_v = np.hstack([np.zeros((3, 3)), np.eye(3)]) + np.outer(a, d_t)  # δv_e
    d_speed = v_hat @ d_v
    sin_g = float(r @ v) / (big_r * speed)
    cos_g = math.sqrt(max(0.0, 1.0 - sin_g * sin_g))
    d_sin_g = (v @ d_r + r @ d_v) / (big_r * speed) - sin_g * (r_hat @ d_r / big_r + d_speed / speed)
    if cos_g < 1e-12:
        raise ValueError("a vertical entry (|γ| = 90°): the flight-path angle is not differentiable")
    d_gamma = d_sin_g / cos_g
    rho = m @ r
    d_rho = m @ d_r + np.outer(mdot @ r, d_t)
    rho_hat = rho / big_r
    if rho[0] ** 2 + rho[1] ** 2 < (1e-12 * big_r) ** 2:
        raise ValueError("an entry at the site frame's pole: the longitude is undefined")
    lat = math.asin(max(-1.0, min(1.0, rho_hat[2])))
    d_lat = (np.array([0.0, 0.0, 1.0]) - math.sin(lat) * rho_hat) @ d_rho / (big_r * math.cos(lat))
    d_lon = (rho[0] * d_rho[1] - rho[1] * d_rho[0]) / (rho[0] ** 2 + rho[1] ** 2)
    return np.vstack([d_gamma, d_speed, d_t, d_lat, d_lon])


def entry_sigmas(x_rel, p, mu: float, rmat=None, rdot=None) -> EntrySigmas:
    """The 1-sigma entry conditions of the 6×6 covariance `p` of x_rel and the site ellipse
    (module docstring)."""
    x = np.asarray(x_rel, float)
    jac = entry_jacobian(x, mu, rmat, rdot)
    cov = jac @ np.asarray(p, float)[:6, :6] @ jac.T
    sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
    big_r = float(np.linalg.norm(x[:3]))
    m = np.eye(3) if rmat is None else np.asarray(rmat, float)
    lat = math.asin(max(-1.0, min(1.0, float((m @ x[:3])[2]) / big_r)))
    scale = np.diag([big_r * math.cos(lat), big_r])  # (lon, lat) -> (east, north) km
    surface = scale @ cov[[4, 3]][:, [4, 3]] @ scale
    values, vectors = np.linalg.eigh(surface)
    major = vectors[:, 1]
    azimuth = math.degrees(math.atan2(major[0], major[1])) % 180.0
    rho = float(cov[3, 4] / (sig[3] * sig[4])) if sig[3] > 0 and sig[4] > 0 else 0.0
    return EntrySigmas(float(sig[0]), float(sig[1]), float(sig[2]), float(sig[3]), float(sig[4]), rho,
                       math.sqrt(max(values[1], 0.0)), math.sqrt(max(values[0], 0.0)), azimuth, jac, cov)
