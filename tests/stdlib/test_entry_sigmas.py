"""Entry-condition sigmas (mis.stdlib.entry): the Jacobian of (γ, V, t, lat, lon) at the entry
sphere against central finite differences of conic propagations to the sphere, the sigmas and the
site ellipse against the sample statistics of perturbed conic trajectories, and `mis run` of the
Mars probe scenario writing the lander's `covariance.entry`."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mis.stdlib.entry import entry_jacobian, entry_sigmas
from mis.stdlib.frames import body_equatorial, r3
from mis.stdlib.kepler import kepler_step

MU_MARS = 42828.37
R_ENTRY = 3522.0
SPIN = math.radians(350.89198226) / 86400.0  # rad/s: the site frame turns with Mars in these tests
M0 = body_equatorial("Mars", 0.0)
DR3 = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # dR3/dθ at θ = 0
MDOT = SPIN * DR3 @ M0
REPO = Path(__file__).resolve().parents[2]
MIS = Path(sys.executable).parent / "mis"


def site_frame(t: float) -> np.ndarray:
    return r3(SPIN * t) @ M0


def entry_state(gamma_deg: float = -12.0, v_inf: float = 3.0) -> np.ndarray:
    """A hyperbolic approach on the entry sphere at flight-path angle gamma, away from the poles."""
    r_hat = M0.T @ np.array([math.cos(0.3) * math.cos(1.1), math.cos(0.3) * math.sin(1.1), math.sin(0.3)])
    east = np.cross([0.0, 0.0, 1.0], M0 @ r_hat)
    t_hat = M0.T @ (east / np.linalg.norm(east))
    t_hat = math.cos(0.4) * t_hat + math.sin(0.4) * np.cross(r_hat, t_hat)
    speed = math.sqrt(v_inf**2 + 2.0 * MU_MARS / R_ENTRY)
    g = math.radians(gamma_deg)
    return np.concatenate([R_ENTRY * r_hat, speed * (math.sin(g) * r_hat + math.cos(g) * t_hat)])


def conditions(x: np.ndarray) -> np.ndarray:
    """(γ, V, t, lat, lon) where the conic through x (at t = 0) crosses |r| = R_ENTRY: Newton on
    the crossing time with kepler_step, the site in the rotating frame at that time."""
    dt = 0.0
    for _ in range(50):
        r, v = kepler_step(MU_MARS, x[:3], x[3:], dt) if dt else (x[:3], x[3:])
        f = np.linalg.norm(r) - R_ENTRY
        if abs(f) < 1e-11:
            break
        dt -= f / (r @ v / np.linalg.norm(r))
    else:
        raise AssertionError("no crossing found")
    rho = site_frame(dt) @ r
    return np.array([math.asin(r @ v / (np.linalg.norm(r) * np.linalg.norm(v))), np.linalg.norm(v), dt,
                     math.asin(rho[2] / np.linalg.norm(rho)), math.atan2(rho[1], rho[0])])


def test_jacobian_matches_finite_differences_of_the_conic_crossing():
    x = entry_state()
    jac = entry_jacobian(x, MU_MARS, site_frame(0.0), MDOT)
    steps = np.array([1e-2] * 3 + [1e-5] * 3)
    fd = np.column_stack([(conditions(x + h * e) - conditions(x - h * e)) / (2 * h)
                          for h, e in zip(steps, np.eye(6), strict=True)])
    scale = np.abs(fd).max(axis=1, keepdims=True)
    for row in range(5):
        np.testing.assert_allclose(jac[row], fd[row], rtol=0, atol=1e-7 * scale[row, 0])


def test_the_site_frame_rotation_enters_the_longitude_through_the_entry_time():
    x = entry_state()
    still = entry_jacobian(x, MU_MARS, site_frame(0.0))
    turning = entry_jacobian(x, MU_MARS, site_frame(0.0), MDOT)
    np.testing.assert_allclose(turning[:4], still[:4], atol=1e-15)
    np.testing.assert_allclose(turning[4], still[4] - SPIN * turning[2], rtol=1e-9, atol=1e-15)


def test_sigmas_match_monte_carlo_of_conic_trajectories_to_the_sphere():
    rng = np.random.default_rng(20261212)
    a = rng.normal(size=(6, 6))
    corr = a @ a.T + 6 * np.eye(6)
    d = np.diag(1.0 / np.sqrt(np.diag(corr)))
    sig = np.array([2.0, 1.0, 3.0, 1e-3, 2e-3, 1e-3])  # km, km/s
    p = np.diag(sig) @ d @ corr @ d @ np.diag(sig)
    x = entry_state()
    s = entry_sigmas(x, p, MU_MARS, site_frame(0.0), MDOT)
    draws = rng.multivariate_normal(np.zeros(6), p, size=5000)
    y = np.array([conditions(x + dx) for dx in draws])
    std = y.std(axis=0, ddof=1)
    linear = np.array([s.sigma_gamma, s.sigma_speed, s.sigma_time, s.sigma_lat, s.sigma_lon])
    np.testing.assert_allclose(std, linear, rtol=0.04)
    lat0 = conditions(x)[3]
    surface = np.column_stack([R_ENTRY * math.cos(lat0) * y[:, 4], R_ENTRY * y[:, 3]])
    values, vectors = np.linalg.eigh(np.cov(surface.T))
    assert math.sqrt(values[1]) == pytest.approx(s.smaa_km, rel=0.04)
    assert math.sqrt(values[0]) == pytest.approx(s.smia_km, rel=0.04)
    azimuth = math.degrees(math.atan2(vectors[0, 1], vectors[1, 1])) % 180.0
    assert abs((azimuth - s.azimuth_deg + 90.0) % 180.0 - 90.0) < 3.0
    assert s.rho_lat_lon == pytest.approx(np.corrcoef(y[:, 3], y[:, 4])[0, 1], abs=0.03)


def test_a_grazing_state_has_no_entry_sigmas():
    x = entry_state()
    x[3:] -= (x[3:] @ x[:3]) / R_ENTRY**2 * x[:3]
    with pytest.raises(ValueError, match="grazes"):
        entry_jacobian(x, MU_MARS)


@pytest.mark.slow
def test_run_of_the_mars_probes_writes_the_lander_entry_sigmas(tmp_path):
    done = subprocess.run([str(MIS), "run", str(REPO / "scenarios/mars/probes.mis"), "--mode", "covariance",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, cwd=tmp_path,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    stop = next(e for e in summary["events"] if e.get("probe") == "lander")["probe_stop"]
    assert stop["stop"] == "impact"
    for part in ("knowledge", "control"):
        block = stop["covariance"]["entry"][part]
        for key in ("sigma_flight_path_deg", "sigma_v_m_s", "sigma_t_s", "sigma_dec_deg", "sigma_ra_deg",
                    "smaa_km", "smia_km"):
            assert math.isfinite(block[key]) and block[key] > 0, (part, key)
        assert block["smaa_km"] >= block["smia_km"] and 0 <= block["azimuth_deg"] < 180
