"""General targeting blocks (`targeting NAME { vary ...; achieve ...; minimize ... }`) from .mis
text through the run: the Hohmann transfer of scenarios/targeting/hohmann_geo.mis against its
closed form (validation), the optimizer finding the Hohmann transfer as the cheapest of the
two-impulse transfers (validation), non-convergence as a reported result, and the positioned
check-time diagnostics of the block's paths, quantities, events and units."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from mis.interpreter.frontend.session import check_text
from mis.stdlib.bodies import BODIES
from tests.interpreter.scenario_runs import checked_scenario, run_text
from mis.interpreter.run.execute import run

ROOT = Path(__file__).resolve().parents[2]
HOHMANN = (ROOT / "scenarios/targeting/hohmann_geo.mis").read_text()
MU = BODIES["Earth"].gm
R1, R2 = 6678.0, 42164.0


def _hohmann() -> tuple[float, float]:
    """The Hohmann closed form (Vallado, Fundamentals of Astrodynamics, 4th ed., algorithm 36)."""
    a = 0.5 * (R1 + R2)
    dv1 = math.sqrt(MU / R1) * (math.sqrt(2 * R2 / (R1 + R2)) - 1)
    dv2 = math.sqrt(MU / R2) * (1 - math.sqrt(2 * R1 / (R1 + R2)))
    return dv1, dv2, math.pi * math.sqrt(a**3 / MU)


def _event(result, name):
    return next(e for e in result.events if e["name"] == name)


def test_hohmann_geo_converges_to_the_closed_form():
    result = run_text(HOHMANN)
    block = _event(result, "to_geo")["targeting"]
    assert block["converged"] and block["iterations"] <= 8
    dv1, dv2, half = _hohmann()
    raise_, circ = _event(result, "raise"), _event(result, "circularize")
    assert raise_["dv_m_s"] * 1e-3 == pytest.approx(dv1, abs=2e-6)
    assert circ["dv_m_s"] * 1e-3 == pytest.approx(dv2, abs=2e-6)
    assert circ["et"] - raise_["et"] == pytest.approx(half, abs=0.5)  # the burn at the apoapsis
    final = result.final["elements"]
    assert final["a_km"] == pytest.approx(R2, abs=0.02) and final["e"] < 1e-6 and final["i_deg"] == 0.0
    first, last = block["history"][0], block["history"][-1]
    assert first["controls"] == [2.3, 1.3, 18000.0] and last["step"] is None
    assert all(abs(g["residual"]) <= g["tol"] for g in block["goals"])
    assert [c["name"] for c in block["controls"]] == ["raise.dv.v", "circularize.dv.v", "circularize.at"]


OPTIMAL = HOHMANN.replace("""  vary circularize.at perturb 1 s bounds [4 h, 7 h]
  achieve apoapsis(Earth) at raise == r_geo tol 0.01 km
  achieve radial_velocity(Earth) at circularize == 0 km/s tol 1e-6 km/s
  achieve sma(Earth) at circularize == r_geo tol 0.01 km""", """  vary raise.dv.c guess 0.05 km/s perturb 1 m/s
  vary circularize.at perturb 1 s bounds [4 h, 7 h]
  minimize total_dv
  constraint radius(Earth) at circularize == r_geo tol 0.01 km
  constraint radial_velocity(Earth) at circularize == 0 km/s tol 1e-6 km/s
  constraint sma(Earth) at circularize == r_geo tol 0.01 km
  method slsqp
  jacobian forward
  max_iterations 60""")


@pytest.mark.slow
def test_the_cheapest_two_impulse_transfer_is_hohmanns():
    """Given a radial component in the first burn, the optimizer removes it and lands on the Hohmann
    transfer: the minimum-ΔV two-impulse transfer between coplanar circles (for R2/R1 < 11.94)."""
    result = run_text(OPTIMAL)
    block = _event(result, "to_geo")["targeting"]
    assert block["converged"], block.get("reason")
    dv1, dv2, _ = _hohmann()
    assert block["cost"]["value"] == pytest.approx(dv1 + dv2, abs=1e-4)
    assert abs(block["controls"][2]["value"]) < 2e-3  # raise.dv.c: the radial part is gone (to 2 m/s)
    assert result.final["elements"]["e"] < 1e-5


def test_a_goal_out_of_reach_is_a_reported_failure_with_the_last_residuals(tmp_path):
    text = HOHMANN.replace("bounds [1, 4] km/s", "bounds [1, 2.35] km/s")  # the raise cannot reach GEO
    result = run(checked_scenario(text), "nominal", tmp_path)
    assert result.status == "failed"
    assert "did not converge" in result.failure["message"] and "last residuals" in result.failure["message"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    block = next(e for e in summary["events"] if e["name"] == "to_geo")["targeting"]
    assert not block["converged"] and block["reason"] and block["history"]
    assert block["goals"][0]["residual"] < -1000  # the apoapsis stays far below GEO
    assert block["controls"][0]["value"] == pytest.approx(2.35)  # held at its bound
    from mcap.reader import make_reader

    with open(tmp_path / "run.mcap", "rb") as f:  # the block's record is in the MCAP's /event too
        events = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/event"])]
    assert next(e for e in events if e["name"] == "to_geo")["targeting"]["history"] == block["history"]


def _errors(text: str) -> list[tuple[int, int, str]]:
    checked = check_text(text)
    return [(d.span.line, d.span.column, d.message) for d in checked.diagnostics if d.severity == "error"]


@pytest.mark.parametrize("old, new, column, message", [
    ("vary raise.dv.v guess", "vary raise.dv.q guess", 8, "'raise.dv.q' is not a control"),
    ("vary raise.dv.v guess 2.3 km/s", "vary raise.dv.v guess 2.3 km", 29, "expected a velocity"),
    ("vary raise.dv.v guess", "vary rise.dv.v guess", 8, "unknown event 'rise'; did you mean 'raise'?"),
    ("vary raise.dv.v guess", "vary leo.dv.v guess", 8, "'leo' is an initial event: only a maneuver"),
    ("vary raise.dv.v guess", "vary raise.dv.r guess", 8, "'r' is not an axis of raise's dv in its frame VNC"),
    ("vary raise.dv.v guess 2.3 km/s perturb 1 m/s bounds [1, 4] km/s", "vary raise.duration guess 60 s", 8,
     "a duration is varied on a `model finite` burn"),
    ("achieve apoapsis(Earth)", "achieve apoapsiss(Earth)", 11, "unknown quantity 'apoapsiss'; did you mean"),
    ("achieve apoapsis(Earth)", "achieve apoapsis(Eart)", 20, "unknown body 'Eart'"),
    ("at raise == r_geo", "at rise == r_geo", 30, "unknown event 'rise'"),
    ("at raise == r_geo tol 0.01 km", "at raise == 3 km/s tol 0.01 km", 41, "expected a length (e.g. km), but 'km/s'"),
    ("at raise == r_geo tol 0.01 km", "at raise == r_geo", 3, "needs `== VALUE tol TOL`"),
    ("at raise == r_geo tol 0.01 km", "at raise < r_geo tol 0.01 km", 30, "use ==, <= or >="),
])
def test_mistakes_in_a_block_are_positioned_errors(old, new, column, message):
    text = HOHMANN.replace(old, new, 1)
    assert text != HOHMANN
    errors = _errors(text)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if new in t)
    assert any(e[0] == line and e[1] == column and message in e[2] for e in errors), errors


def test_a_block_needs_goals_and_a_method_that_fits():
    no_goal = "\n".join(t for t in HOHMANN.splitlines() if not t.strip().startswith("achieve"))
    assert any("nothing to achieve" in e[2] for e in _errors(no_goal))
    assert any("needs method slsqp" in e[2] for e in _errors(HOHMANN.replace("  vary raise", "  minimize total_dv\n  vary raise", 1)))
    timed = HOHMANN.replace("targeting to_geo {", "targeting to_geo at T0 {")
    assert any("it has no time" in e[2] for e in _errors(timed))


FINITE = """mission "finite burn duration" {
  epoch 2026-03-01T00:00:00 UTC
  propagator nbody { bodies [Earth] }
}
spacecraft sat { mass 1000 kg; engine main { isp 300 s; thrust 500 N } }
initial leo at T0 {
  state keplerian ICRF Earth { a 6678 km; e 0; i 0 deg; raan 0 deg; argp 0 deg; nu 0 deg }
}
maneuver burn at T0 + 10 min { frame VNC; dv [1, 0, 0] m/s; model finite; engine main; duration 100 s }
terminate after burn + 10 min
targeting shape {
  vary burn.duration perturb 0.01 s bounds [1 s, 2000 s]
  achieve apoapsis(Earth) at burn == 7000 km tol 0.01 km
}
"""


def test_a_finite_burns_duration_is_a_control():
    """The burn that raises the apoapsis to 7000 km lasts a little longer than the rocket equation
    gives for the impulsive ΔV of the same apoapsis (its gravity loss), and its reported ΔV is the
    rocket equation's for the fuel it burnt."""
    result = run_text(FINITE)
    burn = _event(result, "burn")
    assert _event(result, "shape")["targeting"]["converged"]
    r2 = 7000.0
    dv_imp = math.sqrt(MU / R1) * (math.sqrt(2 * r2 / (R1 + r2)) - 1)  # 90.41 m/s
    ve = 300 * 9.80665e-3
    t_imp = 1000.0 / (0.5 / ve) * (1 - math.exp(-dv_imp / ve))  # 178.09 s at 500 N
    assert burn["burn_s"] > t_imp and burn["burn_s"] == pytest.approx(t_imp, rel=0.01)
    assert burn["dv_m_s"] * 1e-3 == pytest.approx(ve * math.log(1000.0 / (1000.0 - burn["fuel_kg"])), rel=1e-9)
    assert result.final["elements"]["ra_km"] == pytest.approx(r2, abs=0.05)


def test_a_geometric_time_a_repeated_control_and_a_goal_after_the_end():
    geometric = HOHMANN.replace("maneuver circularize at raise + 5 h", "maneuver circularize at apoapsis(Earth)")
    assert any("is a geometric event" in e[2] for e in _errors(geometric))
    twice = HOHMANN.replace("  vary circularize.at", "  vary raise.dv.v perturb 1 m/s\n  vary circularize.at")
    assert any("'raise.dv.v' is varied twice" in e[2] for e in _errors(twice))
    # a goal at an event the run never reaches is a reported failure of the flight, not a crash
    late = HOHMANN.replace("terminate after circularize + 1 d", "terminate after raise + 1 h")
    result = run(checked_scenario(late), "nominal", None)
    assert result.status == "failed" and "the run ended before circularize" in result.failure["message"]


def test_mis_run_exits_3_when_a_block_does_not_converge(tmp_path):
    from typer.testing import CliRunner

    from mis.interpreter.cli import app

    path = tmp_path / "unreachable.mis"
    path.write_text(HOHMANN.replace("bounds [1, 4] km/s", "bounds [1, 2.35] km/s"))
    got = CliRunner().invoke(app, ["run", str(path), "--out", str(tmp_path / "out")])
    assert got.exit_code == 3, got.output
    assert "targeting 'to_geo' did not converge" in got.output and "last residuals" in got.output
