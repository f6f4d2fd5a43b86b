"""A scenario's `body` overrides hold whatever the propagator (issue 14, finding 12): the conic
and patched-conic propagators take the SOI radius, impact radius, GM and dominant-body spheres
from the run's environment, as the n-body propagator does."""

from __future__ import annotations

import math

import pytest

from mis.stdlib.bodies import soi_radius
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.propagators.conic import PatchedConicPropagator
from tests.interpreter.scenario_runs import run_text

COAST = '''mission "SOI override" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator {propagator}
}}
body Moon {{ soi_radius 66000 km }}
spacecraft probe {{ mass 500 kg }}
initial injection at T0 {{
  state cartesian ICRF Earth {{
    r [6575.751741, 95.812467, -149.113609] km
    v [-0.2579063372, 9.5985733866, -5.2058632211] km/s
  }}
}}
predict soi at soi_entry(Moon)
terminate at soi_entry(Moon) + 1 h
'''


@pytest.mark.parametrize("propagator", [
    "conic { center Earth }",
    "patched_conic { bodies [Earth, Moon] }",
    "nbody { bodies [Earth, Moon, Sun] }",
])
def test_soi_entry_at_the_overridden_radius(propagator):
    """Truth: the radius the user wrote (66,000 km; the built-in Laplace SOI is 66,182.9 km).
    The predicted state at soi_entry(Moon) is the Moon-relative state, so its r_km is the
    sphere the propagator located the entry on."""
    assert abs(soi_radius("Moon") - 66000.0) > 100.0
    result = run_text(COAST.format(propagator=propagator))
    soi = next(e for e in result.events if e["name"] == "soi")
    assert soi["elements"]["center"] == "Moon"
    assert soi["elements"]["r_km"] == pytest.approx(66000.0, abs=1e-3)


def test_patched_conic_switch_sphere_follows_the_environment():
    """STEAP PCTM: the dominant-body sphere is 1.1 x the SOI radius in force (here overridden)."""
    env = Environment(Ephemeris(), soi_radii={"Moon": 66000.0}, gm_values={"Moon": 4900.0})
    patched = PatchedConicPropagator("Earth", ("Earth", "Moon"), env=env)
    assert patched.sphere("Moon") == pytest.approx(1.1 * 66000.0)
    assert patched._conics["Moon"].mu == 4900.0
    assert math.isinf(patched.sphere("Earth"))
