"""An offset from an event counts from the epoch at which that event happened (issue 14,
finding 5), also when the event sits at a geometric root that a maneuver moves: after
`insertion loi at periapsis(Moon)`, `loi + 1 d` is one day after the insertion, not one day
after the periapsis of the new orbit (which the run locates again for `periapsis(Moon)` roots)."""

from __future__ import annotations

import pytest

from mis.interpreter.frontend.graph import build
from tests.interpreter.scenario_runs import checked_scenario, run_text

LOI = '''mission "LOI offset" {
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody { bodies [Earth, Moon, Sun] }
}
spacecraft probe {
  mass 500 kg
  motor retro { solid; delta_v 0.7 km/s }
}
initial injection at T0 {
  state cartesian ICRF Earth {
    r [6575.751741, 95.812467, -149.113609] km
    v [-0.2579063372, 9.5985733866, -5.2058632211] km/s
  }
}
insertion loi at periapsis(Moon) { motor retro; strategy anti_velocity }
predict check after loi + 6 h
terminate stop after check + 18 h
'''


def test_offsets_from_an_insertion_at_periapsis_count_from_the_insertion():
    """Truth: the offsets written (6 h, then 18 h more: 1 d after loi). On the old code the
    chain's root periapsis(Moon) was located again on the captured orbit and `stop` fired
    24,251 s late (the issue's RAE-B case: 471.6 s)."""
    events = {e["name"]: e for e in run_text(LOI).events}
    assert events["loi_execute"]["et"] == events["loi"]["et"]  # the retro fires at the insertion
    assert events["check"]["et"] - events["loi"]["et"] == pytest.approx(6 * 3600.0, abs=1e-6)
    assert events["stop"]["et"] - events["loi"]["et"] == pytest.approx(86400.0, abs=1e-6)


def test_pin_gives_a_chain_the_anchor_s_epoch():
    graph = build(checked_scenario(LOI), 0.0)
    stop = graph.nodes["stop"]
    assert stop.dynamic and stop.anchors == (("check", 18 * 3600.0), ("loi", 86400.0))
    pinned = graph.pin("loi", 1000.0)
    assert {n.name for n in pinned} == {"check", "stop"}
    assert stop.root == ("epoch", 1000.0) and stop.et == 1000.0 + 86400.0 and stop.anchors == (("check", 64800.0),)
    graph.unresolve(("geometric", "periapsis", "Moon", None))  # a maneuver: geometric roots are located again
    assert stop.et == 1000.0 + 86400.0  # but an offset from an event that happened stays
