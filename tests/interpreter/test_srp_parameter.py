"""The radiation-pressure coefficient as an uncertain dynamic parameter (`mission { srp_cr_sigma
0.3 solve_for|consider }`, issue 19's solve-for list): positioned check-time errors, and in
covariance mode a solve-for Cr whose σ the tracking reduces and a considered one that widens the
position σ. The Θ column itself is validated in tests/stdlib/test_nbody.py (closed form)."""

from __future__ import annotations

import pytest

from mis.interpreter.frontend.session import check_text
from tests.interpreter.scenario_runs import TRACKED_COAST, checked_scenario, final_covariance

PROPAGATOR = "propagator nbody { bodies [Earth, Moon, Sun] }"
SRP = ("propagator nbody { bodies [Earth, Moon, Sun]; srp true; srp_area 30 m^2; srp_mass 50 kg }\n"
       "  srp_cr_sigma 0.3 {partition}")
COAST = TRACKED_COAST.format(world="", bias="")


def coast(partition: str | None) -> str:
    return COAST if partition is None else COAST.replace(PROPAGATOR, SRP.replace("{partition}", partition))


def test_srp_cr_sigma_needs_the_propagators_radiation_pressure():
    text = COAST.replace(PROPAGATOR, PROPAGATOR + "\n  srp_cr_sigma 0.1 solve_for")
    found = [d for d in check_text(text).diagnostics if d.severity == "error"]
    assert len(found) == 1 and "srp true" in found[0].message and found[0].span.line == 1


def test_a_solve_for_cr_is_estimated_and_a_considered_one_widens_the_position_sigma():
    solved = final_covariance(checked_scenario(coast("solve_for")))
    assert 0.0 < solved["parameters"]["srp.cr"] < 0.3  # the tracking learned something of Cr
    considered = final_covariance(checked_scenario(coast("consider")))
    assert considered["parameters"]["srp.cr"] == pytest.approx(0.3, rel=1e-12)  # considered: never updated
    ignored = final_covariance(checked_scenario(coast("ignore")))
    assert considered["sigma_rss_r_km"] > ignored["sigma_rss_r_km"]
