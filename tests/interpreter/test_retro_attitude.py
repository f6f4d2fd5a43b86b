"""The solid retro held at a trial attitude (insertion strategy `fixed_attitude`, MAESTRO's retro
fire analysis, raeb-maestro §1.2 and §3.5): positioned check-time errors, and the shipped retro
attitude map of RAE-B run end to end. The numerics are validated in tests/stdlib/test_insertion.py
(analytic periapsis circle, dense independent search); here the physics of the map: the
anti-velocity attitude captures into a rounder orbit than attitudes 2 deg off it."""

from __future__ import annotations

from pathlib import Path

import pytest

from mis.interpreter.frontend.session import check_text
from tests.interpreter.scenario_runs import run_text

RETRO_SCAN = Path(__file__).resolve().parents[2] / "scenarios" / "raeb" / "raeb_retro_scan.mis"

HEADER = '''mission "m" { epoch 1973-06-10T12:15:00 UTC }
spacecraft sc { mass 333.39 kg; motor retro { solid; delta_v 0.7 km/s } }
initial i at T0 { state cartesian ICRF Moon { r [60000, 0, 0] km; v [-0.9, 0.1, 0] km/s } }
'''


def errors(insertion: str):
    text = HEADER + insertion + "\nterminate at T0 + 3 d\n"
    return [d for d in check_text(text).diagnostics if d.severity == "error"]


@pytest.mark.parametrize("body", [
    "motor retro; strategy fixed_attitude; orbit circular { radius 2838 km; inclination 116.5 deg }",
    "motor retro; attitude [10, 20] deg; orbit circular { radius 2838 km; inclination 116.5 deg }",
    "strategy fixed_attitude; attitude [10, 20] deg; orbit circular { radius 2838 km; inclination 116.5 deg }",
])
def test_fixed_attitude_and_its_attitude_go_together_on_a_solid_retro(body):
    found = errors(f"insertion loi at periapsis(Moon) {{ {body} }}")
    assert len(found) == 1, [d.message for d in found]
    assert "fixed_attitude" in found[0].message and found[0].span.line == 4


def test_the_shipped_retro_map_fires_at_the_trial_attitude_and_the_anti_velocity_one_is_roundest():
    text = RETRO_SCAN.read_text(encoding="utf-8")
    ecc = {}
    for d_ra in (0.0, 2.0):
        shifted = text.replace("let retro_ra = -30.44 deg", f"let retro_ra = {-30.44 + d_ra} deg")
        events = {e["name"]: e for e in run_text(shifted).events}
        loi = events["loi"]
        assert loi["strategy"] == "fixed_attitude"
        assert loi["attitude"]["ra_deg"] == pytest.approx(-30.44 + d_ra, abs=1e-9)
        assert loi["attitude"]["dec_deg"] == pytest.approx(44.25, abs=1e-9)
        assert 0.0 < loi["delay_s"] < 3600.0  # decided before perilune, fired near it
        ecc[d_ra] = loi["predicted_orbit"]["e"]
    assert ecc[0.0] < ecc[2.0]
