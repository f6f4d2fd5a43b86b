"""The propagator plugins, built through the catalogue as a run builds them, against each other
and against conservation laws."""

from __future__ import annotations

import numpy as np
import pytest

from mis.interpreter.frontend import plugins
from mis.stdlib import catalog
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris

ET0 = 8.0e8
# a high eccentric Earth orbit, well clear of the surface
X0 = np.array([7000.0, -1200.0, 900.0, 1.1, 8.9, 2.4])


def build(name: str, **params):
    model = plugins.params_model("propagator", name)(plugin=name, **params)
    return catalog.load(catalog.spec("propagator", name))(model, Environment(Ephemeris()))


def test_nbody_with_one_body_matches_two_body_kepler_to_a_millimetre_over_a_day():
    conic = build("conic", center="Earth")
    nbody = build("nbody", center="Earth", bodies=("Earth",), rtol=1e-13, atol=1e-13)
    a = conic.propagate(ET0, X0, ET0 + 86400.0)
    b = nbody.propagate(ET0, X0, ET0 + 86400.0)
    assert np.linalg.norm(a.x1[:3] - b.x1[:3]) < 1e-6  # km
    for t in np.linspace(ET0, ET0 + 86400.0, 9):  # dense output too
        assert np.linalg.norm(a.state(t)[:3] - b.state(t)[:3]) < 1e-6


def test_two_body_energy_is_conserved_by_the_nbody_integrator():
    nbody = build("nbody", center="Earth", bodies=("Earth",), rtol=1e-12, atol=1e-12)
    mu = 398600.436233
    arc = nbody.propagate(ET0, X0, ET0 + 5 * 86400.0)

    def energy(x):
        return 0.5 * x[3:] @ x[3:] - mu / np.linalg.norm(x[:3])

    e0 = energy(X0)
    drift = max(abs(energy(arc.state(t)) - e0) for t in np.linspace(ET0, ET0 + 5 * 86400.0, 50))
    assert drift / abs(e0) < 1e-10


@pytest.mark.slow
@pytest.mark.parametrize("name", ["conic", "nbody", "patched_conic"])
def test_every_propagator_stops_at_impact(name):
    prop = build(name)
    x0 = np.array([7000.0, 0.0, 0.0, -7.0, 1.0, 0.0])  # falling into the Earth
    arc = prop.propagate(ET0, x0, ET0 + 86400.0)
    assert arc.stopped_by is not None and arc.stopped_by.spec.kind == "impact"
    assert np.linalg.norm(arc.x1[:3]) == pytest.approx(6378.1363, abs=1e-3)
