"""No other mission's constant stands in for a value the user did not give (issue 14, finding 11):
a law that needs the midcourse engine's isp, without an engine, is a positioned check-time error
(it used to fly with RAE-B's 226 s); numbers that need an isp and have none are not made."""

from __future__ import annotations

import math

import pytest

from mis.interpreter.frontend.session import check_text
from mis.stdlib.conics import Elements, keplerian_to_cartesian
from mis.stdlib.laws import FlybyContext
from mis.stdlib.trims import trim_cost
from tests.interpreter.test_cli import mis

VTE = '''mission "VTE" {
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody { bodies [Earth, Moon, Sun] }
}
spacecraft probe {
  mass 500 kg
  engine main { isp 300 s }
  motor retro { solid; isp 280 s; propellant 150 kg }
}
initial injection at T0 {
  state cartesian ICRF Earth {
    r [6575.751741, 95.812467, -149.113609] km
    v [-0.2579063372, 9.5985733866, -5.2058632211] km/s
  }
}
midcourse mc1 at T0 + 10 h {
  law variable_target_energy { orbit_radius 2838 km; motor retro }
  target Moon { r_ca 4000 km; inclination 150 deg }%s
}
terminate arrival at closest_approach(Moon)
'''


def errors(text):
    return [(d.span.line, d.span.column, d.message) for d in check_text(text).diagnostics if d.severity == "error"]


def test_retro_law_without_an_engine_is_a_positioned_error():
    """Truth: the text; line 17, column 7 is the law's name."""
    (found,) = errors(VTE % "")
    assert found[:2] == (17, 7) and "needs the midcourse engine's isp" in found[2]
    assert errors(VTE % "\n  engine main") == []


def test_retro_motor_without_isp_or_propellant_is_a_positioned_error():
    text = (VTE % "\n  engine main").replace("motor retro { solid; isp 280 s; propellant 150 kg }",
                                              "motor retro { solid; delta_v 0.7 km/s }")
    (found,) = errors(text)
    assert found[0] == 8 and "no isp and propellant" in found[2]


def test_mis_run_refuses_it_with_exit_1(tmp_path):
    path = tmp_path / "vte.mis"
    path.write_text(VTE % "")
    done = mis("run", str(path), "--out", str(tmp_path / "out"))
    assert done.returncode == 1
    assert f"{path}:17:7: error: law variable_target_energy" in done.stdout + done.stderr
    assert "Traceback" not in done.stderr


def test_no_isp_means_no_fuel_rather_than_raeb_s():
    """Trim cost: the rocket equation needs an isp; without one the fuel is not a number (it was
    RAE-B's 226 s). With one, the rocket equation m0 (1 - exp(-dv / (g0 isp)))."""
    mu = 4902.800076
    x = keplerian_to_cartesian(Elements(3000.0, 0.1, math.radians(120.0), 0.3, 0.2, 1.0), mu)
    cost = trim_cost(mu, x, 2838.0, math.radians(116.5), m0=300.0)
    assert math.isnan(cost.fuel)
    with_isp = trim_cost(mu, x, 2838.0, math.radians(116.5), m0=300.0, isp=300.0)
    assert with_isp.fuel == pytest.approx(300.0 * (1 - math.exp(-with_isp.total / (9.80665e-3 * 300.0))), rel=1e-12)
    with pytest.raises(ValueError, match="isp"):
        FlybyContext("Moon", max_duration=86400.0, mass=500.0).midcourse_fuel(0.01)
