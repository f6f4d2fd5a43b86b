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


LEO = '''mission "J2 override" {{
  epoch 2026-03-01T00:00:00 UTC
  propagator nbody {{ bodies [Earth]; zonal [Earth] }}
}}
{body}
spacecraft sc {{ mass 100 kg }}
initial start at T0 {{
  state cartesian ICRF Earth {{ r [6678, 0, 0] km; v [0, {vy}, {vz}] km/s }}
}}
terminate at T0 + 1 d
'''


def test_nbody_flies_the_overridden_j2():
    """`body Earth { j2 ... }` used to be ignored (the body table's J2 flew). Truth: the secular
    nodal regression dΩ/dt = -3/2 n J2 (R/p)² cos i of a circular 300 km, 28.5 deg orbit; doubling
    J2 adds one more such day's regression (-7.46 deg; J3, J4 and the short-period terms are the
    same in both runs)."""
    from mis.stdlib.bodies import BODIES

    earth = BODIES["Earth"]
    r, inc = 6678.0, math.radians(28.5)
    vc = math.sqrt(earth.gm / r)
    text = LEO.replace("{vy}", repr(vc * math.cos(inc))).replace("{vz}", repr(vc * math.sin(inc)))

    def regression(body: str) -> float:
        events = run_text(text.replace("{{", "{").replace("}}", "}").replace("{body}", body)).events
        d = events[-1]["elements"]["raan_deg"] - events[0]["elements"]["raan_deg"]
        return (d + 180.0) % 360.0 - 180.0

    once, twice = regression(""), regression(f"body Earth {{ j2 {2 * earth.j2!r} }}")
    analytic = math.degrees(-1.5 * math.sqrt(earth.gm / r**3) * earth.j2 * (earth.radius / r) ** 2
                            * math.cos(inc) * 86400.0)
    assert twice - once == pytest.approx(analytic, rel=0.02)
    assert twice / once == pytest.approx(2.0, rel=0.01)
