"""A radius written as an altitude above its body (`r_ca altitude 100 km`, an orbit's `altitude
100 km`, `parking_radius altitude 185 km`): lowered to the body's radius plus the altitude, with
the JSON form keeping the altitude beside the radius. Truth: the bodies' radii of stdlib/bodies.py
(Moon 1737.4 km, Earth 6378.1363 km) or a `body` declaration's override, added by hand."""

from __future__ import annotations

import json

import pytest

from mis.interpreter.frontend.session import check_text

HEADER = 'mission "m" { epoch 2026-02-28T16:27:47.799 UTC }\n'
INITIAL = ("initial i at T0 { state cartesian ICRF Earth { r [6575.751741, 95.812467, -149.113609] km; "
           "v [-0.2579063372, 9.5985733866, -5.2058632211] km/s } }\n")
MOON = 1737.4  # km, stdlib/bodies.py


def scenario(text: str, json_form: bool = False):
    checked = check_text(text, json_form=json_form)
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    return checked.loaded.scenario


def errors(text: str):
    return [d for d in check_text(text).diagnostics if d.severity == "error"]


def targeting(target: str, extra: str = "") -> str:
    return HEADER + extra + INITIAL + f"targeting aim at T0 + 10 h {{ target Moon {{ {target} }} }}\n"


def test_r_ca_altitude_is_the_moons_radius_plus_the_altitude_and_the_json_form_keeps_both():
    s = scenario(targeting("r_ca altitude 100 km; inclination 116.5 deg"))
    target = s.events[1].target
    assert target.r_ca == pytest.approx(MOON + 100.0, abs=1e-9) and target.altitude == 100.0
    dumped = json.loads(s.model_dump_json())["events"][1]["target"]
    assert dumped["r_ca"] == pytest.approx(1837.4, abs=1e-9) and dumped["altitude"] == 100.0
    again = scenario(s.model_dump_json(), json_form=True)  # the JSON form reads back the same
    assert again.model_dump() == s.model_dump()


def test_a_body_declarations_radius_is_the_one_the_altitude_is_above():
    s = scenario(targeting("r_ca altitude 100 km", extra="body Moon { radius 1740 km }\n"))
    assert s.events[1].target.r_ca == pytest.approx(1840.0, abs=1e-9)


def test_an_orbits_altitude_and_a_parking_altitude_are_above_their_bodies():
    s = scenario(HEADER + INITIAL + "trim t at T0 + 1 h { orbit circular { altitude 100 km; center Mars } }\n"
                 + "trim u at T0 + 2 h { orbit circular { radius altitude 100 km } }\n")
    assert s.events[1].orbit.radius == pytest.approx(3396.19 + 100.0, abs=1e-9)  # Mars, bodies.py
    assert s.events[2].orbit.radius == pytest.approx(MOON + 100.0, abs=1e-9)  # the default centre, Moon
    zero = scenario(HEADER + """initial injection { state lunar_zero_iterate {
  site_lat 28.5 deg; site_lon -80.6 deg; azimuth 90 deg; parking_radius altitude 185 km
  target Moon { t_ca 1973-06-15T05:15:00 UTC; r_ca altitude 1100.6 km; inclination 116.5 deg; c3 0.62 km^2/s^2 }
} }
""")
    state = zero.events[0].state
    assert state.parking_radius == pytest.approx(6378.1363 + 185.0, abs=1e-9)
    assert state.target.r_ca == pytest.approx(2838.0, abs=1e-9)


def test_a_json_form_with_only_the_altitude_gets_its_radius():
    text = targeting("r_ca 5000 km; inclination 116.5 deg")
    data = json.loads(scenario(text).model_dump_json())
    data["events"][1]["target"].update(r_ca=None, altitude=250.0)
    assert scenario(json.dumps(data), json_form=True).events[1].target.r_ca == pytest.approx(MOON + 250.0, abs=1e-9)


def test_a_radius_that_disagrees_with_its_altitude_is_an_error_where_the_radius_is():
    (d,) = errors(targeting("r_ca 1900 km; altitude 100 km"))
    assert d.code == "altitude-radius" and "Moon's radius is 1737.4 km" in d.message
    assert "a radius of 1837.4 km" in d.message and (d.span.line, d.span.column) == (3, 44)  # at `r_ca`


@pytest.mark.parametrize(("target", "message", "where"), [
    ("r_ca altitude 100", "missing unit", "100"),
    ("r_ca altitude", "'r_ca altitude' takes one length", "r_ca"),
    ("r_ca altitude 100 km 5 km", "'r_ca altitude' takes one length", "5 km"),
    ("r_ca altitude -100 km", "'altitude' must be > 0", "r_ca"),
    ("r_ca altitude 1 km; altitude 3 km", "'altitude' is given twice", "altitude 3"),
    ("altitude 3 km; r_ca altitude 1 km", "the altitude is given twice", "r_ca"),
])
def test_a_malformed_altitude_is_a_positioned_error(target, message, where):
    text = targeting(target)
    found = [d for d in errors(text) if message in d.message]
    line = text.splitlines()[2]
    assert found and (found[0].span.line, found[0].span.column) == (3, line.index(where, line.index("Moon {")) + 1)


def test_an_orbit_radius_below_the_surface_offers_its_altitude_as_the_fix():
    text = HEADER + INITIAL + "trim t at T0 + 1 h { orbit circular { radius 100 km } }\n"
    (d,) = errors(text)
    assert d.code == "inside-body"
    assert [f.replacement for f in d.fixes] == ["altitude 100 km", "radius 1837.4 km"]
    fixed = text[: d.span.start] + d.fixes[0].replacement + text[d.span.end:]
    assert scenario(fixed).events[1].orbit.radius == pytest.approx(MOON + 100.0, abs=1e-9)


@pytest.mark.slow
def test_a_run_to_r_ca_altitude_100_km_targets_the_periapsis_of_r_ca_1837_4_km():
    """Two nominal runs, the target written both ways: one periapsis (the terminate at
    periapsis(Moon)), 100 km above the Moon's 1737.4 km within the targeting tolerance (0.1 km)."""
    from mis.interpreter.run.execute import run

    def periapsis(r_ca: str) -> float:
        text = (HEADER + INITIAL + f"targeting aim at T0 + 10 h {{ target Moon {{ {r_ca}; inclination 116.5 deg }}; "
                "pole equator }\nterminate at periapsis(Moon)\n")
        result = run(scenario(text), "nominal", None, [])
        assert result.status == "ok", result.failure
        end = result.events[-1]["elements"]
        assert end["center"] == "Moon"
        return end["rp_km"]

    as_altitude, as_radius = periapsis("r_ca altitude 100 km"), periapsis("r_ca 1837.4 km")
    assert as_altitude == pytest.approx(as_radius, abs=1e-9)
    assert as_altitude == pytest.approx(MOON + 100.0, abs=0.1)
