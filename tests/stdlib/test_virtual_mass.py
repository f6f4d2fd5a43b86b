"""STEAP's virtual-mass propagator (mis.stdlib.propagators.virtual_mass) against exact two-body
motion, the `nbody` integrator on the translunar coast of scenarios/translunar_coast.mis,
finite differences of itself, and `mis run` end to end.

Measured when written (the bounds below leave a margin over these):
- one body: the arc is the Kepler conic to 1e-10 km (rounding of ~1000 chained steps);
- translunar coast, 3 days, Earth + Moon + Sun: 1.94 km from nbody at the default 3.6 mrad
  (2727 steps), 7.43 km at 7.2 mrad, 0.498 km at 1.8 mrad: second order (1.94, 1.96);
- the cascaded virtual-mass STM holds the virtual mass fixed, so it misses the Sun's share of
  the gravity gradient: after 1 day it differs from central differences of the propagator
  (and from the nbody STM, with which those differences agree to 2e-6) by 1.6-2.2e-2 per
  3x3 block; with one body it is the Kepler STM to 5e-15;
- steps: median 11 s within 10,000 km of the Moon, 245 s in cruise.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mis.interpreter.frontend import plugins
from mis.stdlib import catalog
from mis.stdlib.bodies import BODIES
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.kepler import kepler_stm
from mis.stdlib.propagators.base import EventSpec
from mis.stdlib.propagators.conic import ConicPropagator
from mis.stdlib.propagators.virtual_mass import VirtualMassPropagator

ROOT = Path(__file__).resolve().parents[2]
MIS = Path(sys.executable).parent / "mis"
MU = BODIES["Earth"].gm
DAY = 86400.0
# scenarios/translunar_coast.mis: injection at 2026-03-01T00:00:00 UTC (ET below)
ET_TLI = 825595269.1853775
X_TLI = np.array([6182.037261, -2068.183615, -880.406631, 1.889645198, 9.446122846, 5.170167732])
COAST = 3.0 * DAY
ET0 = 8.0e8
X_HEO = np.array([7000.0, -1200.0, 900.0, 1.1, 8.9, 2.4])  # a = 15,800 km, period 5.5 h
X_HYP = np.array([7000.0, 0.0, 0.0, 0.0, 11.5, 1.0])  # an Earth departure hyperbola


def build(name: str, **params):
    model = plugins.params_model("propagator", name)(plugin=name, **params)
    return catalog.load(catalog.spec("propagator", name))(model, Environment(Ephemeris()))


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def block_errors(phi: np.ndarray, truth: np.ndarray) -> list[float]:
    """Relative (Frobenius) difference of each 3x3 block: dr/dr, dr/dv, dv/dr, dv/dv."""
    return [rel(phi[i:i + 3, j:j + 3], truth[i:i + 3, j:j + 3]) for i in (0, 3) for j in (0, 3)]


def central_differences(prop, t0: float, x0: np.ndarray, t1: float) -> np.ndarray:
    h = np.array([1e-3, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6])  # km, km/s
    cols = []
    for j in range(6):
        dx = np.zeros(6)
        dx[j] = h[j]
        cols.append((prop.propagate(t0, x0 + dx, t1).x1 - prop.propagate(t0, x0 - dx, t1).x1) / (2.0 * h[j]))
    return np.array(cols).T


@pytest.fixture(scope="module")
def nbody_coast():
    return build("nbody", rtol=1e-13, atol=1e-13).propagate(ET_TLI, X_TLI, ET_TLI + COAST)


@pytest.fixture(scope="module")
def coast_errors(nbody_coast):
    """Final-position difference from nbody after the 3-day coast, per true-anomaly step."""
    out = {}
    for step in (7.2e-3, 3.6e-3, 1.8e-3):
        arc = build("virtual_mass", true_anomaly_step=step).propagate(ET_TLI, X_TLI, ET_TLI + COAST)
        out[step] = float(np.linalg.norm(arc.x1[:3] - nbody_coast.x1[:3]))
    return out


@pytest.fixture(scope="module")
def flyby():
    """The coast on through lunar closest approach, with the event located."""
    prop = build("virtual_mass")
    return prop.propagate(ET_TLI, X_TLI, ET_TLI + 3.5 * DAY, events=[EventSpec("closest_approach", "Moon")])


# ---- one body: the virtual mass is the body ---------------------------------------------------


@pytest.mark.parametrize(("x0", "step", "span"), [
    (X_HEO, 3.6e-3, 3600.0),  # 687 steps
    (X_HYP, 3.6e-3, 3 * 3600.0),  # 955 steps
    (X_HEO, 0.1, 20000.0),  # 71 steps, about one revolution
])
def test_one_body_arc_is_two_body_kepler_to_a_nanometre_per_kilometre(x0, step, span):
    arc = build("virtual_mass", bodies=("Earth",), true_anomaly_step=step).propagate(ET0, x0, ET0 + span)
    conic = ConicPropagator("Earth").propagate(ET0, x0, ET0 + span)
    for interval in arc.intervals:  # the virtual mass is the Earth itself, (3.5)-(3.6)
        assert not interval.r_v.any() and not interval.v_v.any()
        assert interval.mu == pytest.approx(MU, rel=1e-14)
    assert np.linalg.norm(arc.x1[:3] - conic.x1[:3]) < 1e-9  # km
    for t in np.linspace(ET0, ET0 + span, 41):  # dense output too
        assert np.linalg.norm(arc.state(t)[:3] - conic.state(t)[:3]) < 1e-9


def test_one_body_energy_is_conserved_to_rounding():
    arc = build("virtual_mass", bodies=("Earth",)).propagate(ET0, X_HEO, ET0 + DAY)  # 8488 steps

    def energy(x):
        return 0.5 * x[3:] @ x[3:] - MU / np.linalg.norm(x[:3])

    e0 = energy(X_HEO)
    drift = max(abs(energy(arc.state(t)) - e0) for t in np.linspace(ET0, ET0 + DAY, 97))
    assert drift / abs(e0) < 1e-12  # measured 7e-14 over 5 days


def test_one_body_cascaded_stm_is_the_kepler_stm_and_matches_finite_differences():
    prop = build("virtual_mass", bodies=("Earth",))
    arc = prop.propagate(ET0, X_HEO, ET0 + 3600.0, stm=True)
    assert max(block_errors(arc.stm, kepler_stm(MU, X_HEO[:3], X_HEO[3:], 3600.0)[2])) < 1e-12
    assert max(block_errors(arc.stm, central_differences(prop, ET0, X_HEO, ET0 + 3600.0))) < 1e-6


# ---- the translunar coast against nbody ---------------------------------------------------------


@pytest.mark.slow
def test_translunar_coast_matches_nbody_within_three_km_at_the_default_step(nbody_coast):
    arc = build("virtual_mass").propagate(ET_TLI, X_TLI, ET_TLI + COAST)
    assert 2000 < arc.steps < 3500
    assert np.linalg.norm(arc.x1[:3] - nbody_coast.x1[:3]) < 3.0  # km; measured 1.94
    assert np.linalg.norm(arc.x1[3:] - nbody_coast.x1[3:]) < 3e-5  # km/s; measured 1.8e-5
    for t in np.linspace(ET_TLI, ET_TLI + COAST, 61):  # dense output, within the steps
        assert np.linalg.norm(arc.state(t)[:3] - nbody_coast.state(t)[:3]) < 3.0


@pytest.mark.slow
def test_difference_from_nbody_shrinks_as_the_square_of_the_true_anomaly_step(coast_errors):
    e = coast_errors
    orders = [np.log2(e[7.2e-3] / e[3.6e-3]), np.log2(e[3.6e-3] / e[1.8e-3])]
    assert all(1.8 < p < 2.2 for p in orders), (e, orders)  # measured 1.94, 1.96
    assert e[1.8e-3] < 0.75  # km; measured 0.498


def test_virtual_mass_iteration_has_converged_after_two_passes():
    def final(iterations):
        env = Environment(Ephemeris())
        prop = VirtualMassPropagator(env, true_anomaly_step=16.57e-3, iterations=iterations)
        return prop.propagate(ET_TLI, X_TLI, ET_TLI + COAST).x1

    x2, x3, x8 = final(2), final(3), final(8)
    assert np.linalg.norm(x3[:3] - x8[:3]) < 1e-4  # km; measured 4e-6
    assert np.linalg.norm(x2[:3] - x8[:3]) < 0.05  # measured 0.0098, at STEAP's coarse 16.57 mrad


@pytest.mark.slow
def test_steps_are_shorter_near_the_moon_than_in_cruise(flyby):
    eph = Ephemeris()
    dts, to_moon, to_earth = [], [], []
    for interval in flyby.intervals:
        x = interval.state(0.0)
        dts.append(interval.dt)
        to_moon.append(np.linalg.norm(x[:3] - eph.position("Moon", "Earth", interval.t0)))
        to_earth.append(np.linalg.norm(x[:3]))
    dts, to_moon, to_earth = map(np.array, (dts, to_moon, to_earth))
    near = dts[to_moon < 10000.0]
    cruise = dts[(to_moon > 100000.0) & (to_earth > 100000.0)]
    assert len(near) > 100 and len(cruise) > 100
    assert np.median(cruise) > 10.0 * np.median(near)  # measured 245 s and 11 s
    assert near.max() < cruise.min()


@pytest.mark.slow
def test_lunar_closest_approach_matches_nbody(flyby):
    nb = build("nbody", rtol=1e-13, atol=1e-13).propagate(
        ET_TLI, X_TLI, ET_TLI + 3.5 * DAY, events=[EventSpec("closest_approach", "Moon")])
    (a,), (b,) = flyby.events, nb.events
    moon_a, moon_b = (Ephemeris().state("Moon", "Earth", h.et) for h in (a, b))
    rp_a, rp_b = np.linalg.norm(a.state[:3] - moon_a[:3]), np.linalg.norm(b.state[:3] - moon_b[:3])
    assert abs(rp_a - rp_b) < 5.0  # km; measured 1.6
    assert abs(a.et - b.et) < 2.0  # s; measured 0.42


# ---- the STM ------------------------------------------------------------------------------------


@pytest.mark.slow
def test_cascaded_stm_matches_finite_differences_to_the_virtual_mass_approximation():
    vm = build("virtual_mass")
    t1 = ET_TLI + DAY
    phi = vm.propagate(ET_TLI, X_TLI, t1, stm=True).stm
    fd = central_differences(vm, ET_TLI, X_TLI, t1)
    nb = build("nbody", rtol=1e-13, atol=1e-13).propagate(ET_TLI, X_TLI, t1, stm=True).stm
    assert max(block_errors(fd, nb)) < 1e-4  # the propagator's own sensitivity: measured 2.2e-6
    assert max(block_errors(phi, fd)) < 5e-2  # the fixed-virtual-mass STM: measured 2.2e-2
    assert max(block_errors(phi, nb)) < 5e-2


@pytest.mark.slow
def test_earth_moon_cascaded_stm_matches_finite_differences_over_an_hour():
    vm = build("virtual_mass", bodies=("Earth", "Moon"))
    phi = vm.propagate(ET_TLI, X_TLI, ET_TLI + 3600.0, stm=True).stm
    assert max(block_errors(phi, central_differences(vm, ET_TLI, X_TLI, ET_TLI + 3600.0))) < 1e-4  # 1.4e-5


# ---- arcs ---------------------------------------------------------------------------------------


def test_stops_at_impact_with_the_stm_to_that_epoch():
    x0 = np.array([7000.0, 0.0, 0.0, -7.0, 1.0, 0.0])  # falling into the Earth
    arc = build("virtual_mass").propagate(ET0, x0, ET0 + DAY, stm=True)
    assert arc.stopped_by is not None and arc.stopped_by.spec.kind == "impact"
    assert np.linalg.norm(arc.x1[:3]) == pytest.approx(6378.1363, abs=1e-3)
    assert arc.boundaries()[-1] == arc.t1 and arc.stm is not None and np.isfinite(arc.stm).all()


def test_backward_arc_retraces_the_forward_arc():
    prop = build("virtual_mass")
    fwd = prop.propagate(ET_TLI, X_TLI, ET_TLI + DAY)
    back = prop.propagate(ET_TLI + DAY, fwd.x1, ET_TLI)
    assert back.t1 == ET_TLI
    assert np.linalg.norm(back.x1[:3] - X_TLI[:3]) < 5e-3  # km; measured 7.5e-4
    for t in np.linspace(ET_TLI, ET_TLI + DAY, 9):
        assert np.linalg.norm(back.state(t)[:3] - fwd.state(t)[:3]) < 5e-3


def test_dense_output_is_continuous_across_steps():
    arc = build("virtual_mass").propagate(ET_TLI, X_TLI, ET_TLI + 6 * 3600.0)
    jumps = [np.linalg.norm(a.state(a.dt) - b.state(0.0)) for a, b in zip(arc.intervals, arc.intervals[1:])]
    assert max(jumps) < 1e-9


# ---- end to end ---------------------------------------------------------------------------------


def _closest_approach(out: Path) -> dict:
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok", summary.get("failure")
    return next(e for e in summary["events"] if e["kind"] == "terminate")


@pytest.mark.slow
def test_mis_run_with_virtual_mass_reaches_the_moon_within_a_few_km_of_nbody(tmp_path):
    text = (ROOT / "scenarios" / "translunar_coast.mis").read_text()
    vm_text, n = re.subn(r"propagator\s+nbody\s*(\{[^}]*\})?", "propagator virtual_mass", text)
    assert n == 1
    (tmp_path / "vm.mis").write_text(vm_text)
    for name, path in (("nbody", ROOT / "scenarios" / "translunar_coast.mis"), ("vm", tmp_path / "vm.mis")):
        r = subprocess.run([str(MIS), "run", str(path), "--out", str(tmp_path / name)],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
    nb, vm = _closest_approach(tmp_path / "nbody"), _closest_approach(tmp_path / "vm")
    assert abs(vm["elements"]["rp_km"] - nb["elements"]["rp_km"]) < 5.0  # measured 1.6 km
    assert abs(vm["et"] - nb["et"]) < 2.0  # s; measured 0.42
