"""The scenario model from text: unit conversions, defaults, spans, and every kind of bad input
reported as a positioned diagnostic."""

from __future__ import annotations

import math

import pytest

from mis.interpreter.frontend.load import load_text
from mis.interpreter.frontend.model.scenario import CartesianState, InjectionState, KeplerianState
from mis.interpreter.frontend.session import check_text

HEADER = 'mission "m" {\n  epoch 2026-03-01T00:00:00 UTC\n}\n'
START = 'initial start at T0 { state cartesian ICRF Earth { r [7000, 0, 0] km; v [0, 7.5, 0] km/s } }\n'

GOOD = HEADER + '''\
body Moon { gm 4902.8 km^3/s^2; soi_radius 66000 km }
spacecraft sc {
  mass 333.39 kg
  area 2 m^2
  engine main { isp 226 s; flow 0.02404 kg/s -> 0.01202 kg/s over 15 min }
  engine trim { isp 220 s; thrust table([0 s, 20 N], [60 s, 18 N]) }
  motor retro { solid; delta_v 0.7 km/s; jettison 20 kg }
  probe lander { mass 50 kg; kind mini }
}
world actual {
  gm_scale Moon 1.0001
  gm Earth 398600.5 km^3/s^2
  unmodeled_accel [1e-12, 0, 0] km/s^2 from T0 until T0 + 50 h
  dynamic_noise [1e-18, 1e-18, 1e-18] km^2/s^4
  execution { proportional 1 %; resolution 0.1 m/s uniform; pointing 0.5 deg }
}
station goldstone { lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }
star sirius { ra 101.287 deg; dec -16.716 deg }
initial inj at T0 {
  state cartesian ICRF Earth { r [7000, 0, 0] km; v [0, 7.5, 1] km/s }
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}
maneuver m1 at T0 + 90 min { dv [1, -2, 3] m/s; frame VNC; engine main }
predict p1 at soi_entry(Moon) - 1 h
eigen e1 after m1 + 1 d { sigma 3 }
montecarlo { samples 1000; seed 42 }
output { state_step 5 min }
terminate at 2026-03-08T00:00:00 TDB
'''


def load_ok(text: str):
    loaded = load_text(text)
    assert [d.message for d in loaded.diagnostics] == []
    return loaded.scenario


def test_units_are_converted_to_km_s_kg_rad():
    s = load_ok(GOOD)
    sc = s.spacecraft[0]
    assert sc.mass == pytest.approx(333.39)
    assert sc.area == pytest.approx(2e-6)  # m^2 -> km^2
    main = sc.engines[0]
    assert main.flow.times == (0.0, 900.0) and main.flow.values == (0.02404, 0.01202)
    assert sc.engines[1].thrust.values == pytest.approx((0.020, 0.018))  # N -> kg km/s^2
    assert sc.motors[0].delta_v == pytest.approx(0.7) and sc.motors[0].solid
    st = s.stations[0]
    assert st.lat == pytest.approx(math.radians(35.4267)) and st.lon == pytest.approx(math.radians(-116.89))
    assert st.min_elevation == pytest.approx(math.radians(10))
    w = s.worlds[0]
    assert w.unmodeled_accel[0].until.offset == pytest.approx(50 * 3600)
    assert w.execution.proportional.sigma == pytest.approx(0.01)
    assert w.execution.resolution.sigma == pytest.approx(1e-4) and w.execution.resolution.distribution == "uniform"
    m1 = s.event("m1")
    assert m1.dv == pytest.approx((0.001, -0.002, 0.003)) and m1.time.offset == pytest.approx(5400)
    cov = s.event("inj").covariance
    assert cov.sigma == pytest.approx((1, 1, 1, 1e-3, 1e-3, 1e-3))
    assert s.output.state_step == 300.0 and s.montecarlo.samples == 1000


def test_time_expressions_become_time_specs():
    s = load_ok(GOOD)
    p1 = s.event("p1").time
    assert (p1.base, p1.geometric, p1.body, p1.offset) == ("geometric", "soi_entry", "Moon", -3600.0)
    e1 = s.event("e1").time
    assert (e1.relation, e1.base, e1.event, e1.offset) == ("after", "event", "m1", 86400.0)
    end = s.event("terminate").time
    assert end.base == "epoch" and end.epoch.scale == "TDB"


def test_state_representations():
    text = HEADER + '''
initial a at T0 { state keplerian ICRF Earth { a 7000 km; e 0.01; i 28.5 deg; raan 10 deg; argp 20 deg; nu 30 deg } }
initial b at T0 { state injection ICRF Earth { r 6578 km; ra 10 deg; dec 5 deg; v 10.9 km/s; fpa 1 deg; azimuth 90 deg } }
initial c at T0 { state cartesian ECLIPJ2000 Moon { r [2000, 0, 0] km; v [0, 1.6, 0] km/s } }
'''
    s = load_ok(text)
    assert isinstance(s.event("a").state, KeplerianState) and s.event("a").state.i == pytest.approx(math.radians(28.5))
    assert isinstance(s.event("b").state, InjectionState) and s.event("b").state.v == pytest.approx(10.9)
    c = s.event("c").state
    assert isinstance(c, CartesianState) and c.frame == "ECLIPJ2000" and c.center == "Moon"


def test_fields_keep_their_spans():
    s = load_ok(GOOD)
    st = s.stations[0]
    assert st.span_of().line == GOOD.splitlines().index(next(l for l in GOOD.splitlines() if l.startswith("station"))) + 1
    m1 = s.event("m1")
    assert m1.span_of("dv").line == m1.span_of().line
    assert m1.span_of("time").column == len("maneuver m1 at ") + 1  # the time expression


def diag_at(text: str) -> list[tuple[int, int, str]]:
    checked = check_text(text)
    return [(d.span.line if d.span else 0, d.span.column if d.span else 0, d.message) for d in checked.diagnostics]


@pytest.mark.parametrize("body, at, message", [
    # `at` is the text the diagnostic must point at (its first occurrence in `body`)
    ("spacecraft sc { mass 100 s }", "s }", "expected a mass (e.g. kg), but 's' is a duration"),
    ("spacecraft sc { mass 100 }", "100", "missing unit: expected a mass, e.g. 100 kg"),
    ("spacecraft sc { mass -5 kg }", "mass", "'mass' must be > 0"),
    ("spacecraft sc { ms 5 kg }", "ms", "unknown key 'ms' in spacecraft; did you mean 'mass'?"),
    ("spacecraft sc { }", "spacecraft", "missing 'mass' in spacecraft 0"),
    ("station gs { lat 95 deg }", "lat", "'lat' must be <= 90 deg"),
    ("initial i at T0 { state cartesain ICRF Earth { r [1,2,3] km; v [1,2,3] km/s } }", "cartesain",
     "unknown representation 'cartesain'; did you mean 'cartesian'?"),
    ("initial i at T0 { state cartesian ICRF Earth { r [1,2] km; v [1,2,3] km/s } }", "[1,2] km",
     "expected 3 components, got 2"),
    ("initial i at T0 { state keplerian ICRF Earth { a 7000 km; e -0.1; i 1 deg } }", "e -", "'e' must be >= 0"),
    ("initial i at T0 { state keplerian ICRF Eart { a 7000 km; e 0.1; i 1 deg } }", "Eart",
     "unknown body 'Eart'; did you mean 'Earth'?"),
    ("initial i at T0 { state cartesian ICRF Earth { r [7000,0,0] km; v [0,7,0] km/s }\n"
     "  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, -1 m/s) }", "covariance", "a sigma must not be negative"),
    ("terminate at T0 + 5 kg", "kg", "expected a duration (e.g. s), but 'kg' is a mass"),
    ("terminate at periapsis(Mooon)", "Mooon", "unknown body 'Mooon'; did you mean 'Moon'?"),
    ("terminate at perapsis(Moon)", "perapsis", "unknown geometric event 'perapsis'; did you mean 'periapsis'?"),
    ("terminate at nothere + 1 h", "nothere", "unknown event 'nothere'"),
    ("terminate\n", "terminate", "terminate 'terminate' needs a time: `at TIME` or `after TIME`"),
    ("terminate after T0 - 1 h", "T0", "'after' needs a non-negative offset; use 'at' for an earlier time"),
    ("mission \"again\" { epoch 2026-01-01 }", "mission", "a second 'mission' block; there can be only one"),
    ("maneuver m at T0 - 1 h { dv [1, 0, 0] m/s }", "T0", "maneuver 'm' is scheduled 1 h before the initial state"),
    ("maneuver m at n + 1 h { dv [1, 0, 0] m/s }\nmaneuver n at m + 1 h { dv [1, 0, 0] m/s }", "m + 1 h",
     "the times of these events refer to each other in a cycle: n -> m -> n"),
])
def test_bad_input_gets_a_positioned_diagnostic(body, at, message):
    text = HEADER + START + body + "\n"
    offset = text.index(at, len(HEADER) + len(START))
    line = text.count("\n", 0, offset) + 1
    col = offset - (text.rfind("\n", 0, offset) + 1) + 1
    found = diag_at(text)
    assert (line, col, message) in found, found


def test_bad_header_values_are_positioned():
    found = diag_at('mission "m" {\n  epoch 2026-13-01T00:00:00 UTC\n  propagator nbodi\n  mode fast\n}\n')
    assert (2, 3, "'2026-13-01T00:00:00' is not a valid calendar date") in found
    assert (3, 14, "unknown plugin 'nbodi'; did you mean 'nbody'?") in found
    assert (4, 8, "unknown value 'fast'") in [f[:3] for f in found] or any(f[:2] == (4, 8) for f in found)


def test_duplicates_and_missing_mission():
    found = diag_at(HEADER + START + "station a { }\nstation a { }\n")
    assert (6, 9, "duplicate station name 'a'") in found
    found = diag_at("station a { }\n")
    assert any("no 'mission' block" in m for _, _, m in found)


def test_plugin_parameters_are_validated_through_the_registry():
    found = diag_at('mission "m" {\n  epoch 2026-01-01\n  propagator nbody { rtol -1; bodys [Earth] }\n}\n')
    assert (3, 22, "'rtol' must be > 0") in found
    assert (3, 31, "unknown key 'bodys' in propagator nbody; did you mean 'bodies'?") in found


def test_many_errors_in_one_file_are_all_reported():
    text = HEADER + START + '''\
spacecraft sc { mass 5 s }
station gs { lat 95 deg }
terminate at T0 + 5 kg
maneuver m at T0 + 1 h { dv [1, 2] m/s }
'''
    lines = sorted({line for line, _, _ in diag_at(text)})
    assert lines == [5, 6, 7, 8]


def test_an_invalid_item_is_reported_once_not_again_where_it_is_referenced():
    text = '''mission "m" { epoch 2026-03-01T00:00:00 UTC }
spacecraft sc { mass 500 kg; engine main { isp -3 s } }
initial i at T0 { state cartesian ICRF Earth { r [7000, 0, 0] km; v [0, 7.5, 0] km/s } }
maneuver m1 at T0 + 1 h { dv [1, 0, 0] km }
maneuver m2 after m1 + 1 h { dv [1, 0, 0] m/s; model finite; engine main }
terminate after m2 + 1 h
'''
    diags = [d for d in check_text(text).diagnostics if d.severity == "error"]
    # the bad isp and the bad dv unit; no "unknown event 'm1'", no "unknown engine 'main'"
    assert [d.span.line for d in diags] == [2, 4], [d.message for d in diags]
