"""The language server's pure analysis (text + offset -> plain data), against what the
model and the plugin catalogue say: completion, hover, navigation, outline, folding,
semantic tokens and code actions, without a server."""

from __future__ import annotations

import pytest
from lsp_support import NON_ASCII, SCENARIOS

from mis.interpreter.frontend import plugins
from mis.interpreter.frontend.lower import _keys
from mis.interpreter.frontend.model.scenario import Engine, InitialEvent, MidcourseEvent, Station, Target
from mis.grammar.syntax import keywords
from mis.interpreter.frontend.units import units_for
from mis.lsp.actions import code_actions
from mis.lsp.analysis import analyse
from mis.lsp.complete import complete
from mis.lsp.hover import hover
from mis.lsp.navigate import RenameError, definition, prepare_rename, references, rename
from mis.lsp.outline import folds, outline, semantic_tokens
from mis.stdlib import catalog
from mis.stdlib.bodies import BODY_NAMES

TWO_BODY = next(p for p in SCENARIOS if p.name == "two_body.mis").read_text(encoding="utf-8")
HEADER = (
    'mission "x" {\n  epoch 2026-01-01T00:00:00 UTC\n}\n'
    "spacecraft sat { mass 1 kg; engine main { isp 300 s } }\n"
)


def labels(text_with_cursor: str) -> list[str]:
    i = text_with_cursor.index("|")
    text = text_with_cursor[:i] + text_with_cursor[i + 1 :]
    return [c.label for c in complete(text, i)]


def apply(text: str, edits) -> str:
    for span, new in sorted(edits, key=lambda e: e[0].start, reverse=True):
        text = text[: span.start] + new + text[span.end :]
    return text


# ---- completion ------------------------------------------------------------------------------------


def test_item_keywords_come_from_the_parser_state():
    got = labels(HEADER + "|")
    assert set(got) == set(keywords("DECL_KIND")) | set(keywords("EVENT_KIND")) | {"measure"}
    assert labels(HEADER + "midcourse mc1 |") == ["after", "at"]


def test_statement_keys_are_the_models_keys_of_the_enclosing_block():
    assert labels(HEADER + "station gs { | }") == [k for k in _keys(Station)]
    assert set(labels(HEADER + "midcourse mc1 at T0 { | }")) == set(_keys(MidcourseEvent))
    assert set(labels(HEADER + "initial i at T0 {\n  |\n}")) == set(_keys(InitialEvent))
    assert labels(HEADER + "spacecraft s2 { engine e { | } }") == _keys(Engine)


def test_plugin_names_and_each_plugins_parameters():
    names = [s.name for s in catalog.specs("propagator")]
    assert labels('mission "x" {\n  propagator |\n}') == names
    for name in names:
        params = [p.name for p in catalog.spec("propagator", name).params]
        assert labels(f'mission "x" {{\n  propagator {name} {{ | }}\n}}') == params


def test_units_of_the_fields_dimension():
    assert labels(HEADER + "station gs { lat 5 | }") == units_for("angle")
    assert labels(HEADER + "maneuver m at T0 { dv [1, 0, 0] | }") == units_for("velocity")
    assert labels(HEADER + "maneuver m at T0 { dv [1, 0, 0] km/| }") == units_for("velocity")
    assert labels(HEADER + "midcourse m at T0 + 14 |") == units_for("duration")
    assert labels(HEADER + "initial i at T0 { covariance diag(1 km, 1 km, 1 km, 1 | }") == units_for(
        "velocity"
    )
    assert labels('mission "x" {\n  propagator nbody { max_step 1 | }\n}') == units_for("duration")


def test_names_where_a_reference_is_expected():
    text = HEADER + "station gs { lat 1 deg }\ninitial i at T0\nmaneuver m1 at T0 + 1 h\n"
    assert labels(text + "maneuver m2 at T0 { engine | }") == ["main"]
    assert labels(text + "maneuver m2 at T0 { vehicle | }") == ["sat"]
    assert labels(text + "station g2 { body | }") == list(BODY_NAMES)
    at = labels(text + "maneuver m2 after |")
    assert at[:3] == ["T0", "i", "m1"] and "periapsis" in at
    assert labels(text + "maneuver m2 at periapsis(|") == list(BODY_NAMES)


def test_choices_discriminators_and_positional_fields():
    assert labels(HEADER + "initial i at T0 { state | }") == ["cartesian", "keplerian", "injection", "lunar_zero_iterate", "opm"]
    assert labels(HEADER + "initial i at T0 { state cartesian | }") == ["ICRF", "EME2000", "ECLIPJ2000"]
    assert labels(HEADER + "initial i at T0 { state cartesian ICRF | }") == list(BODY_NAMES)
    assert labels(HEADER + "initial i at T0 { state cartesian ICRF Earth { | } }") == ["r", "v"]
    assert labels(HEADER + "maneuver m at T0 { frame | }") == ["ICRF", "VNC", "RTN"]
    assert labels("world |") == ["assumed", "actual"]


def test_keywords_a_statements_model_takes():
    assert labels(HEADER + "world actual { unmodeled_accel [1, 0, 0] km/s^2 | }") == ["from", "until"]
    assert labels(HEADER + "spacecraft s { engine e { flow 1 kg/s -> 2 kg/s | } }") == ["over"]


def test_nothing_is_completed_in_comments_and_strings():
    assert labels(HEADER + "station gs { # lat |\n}") == []
    assert labels('mission "ti|') == []


def test_completion_replaces_the_word_being_typed():
    text = HEADER + "station gs { min_el"
    (item,) = [c for c in complete(text, len(text)) if c.label == "min_elevation"]
    assert item.replace == (len(text) - len("min_el"), len(text))


# ---- hover -----------------------------------------------------------------------------------------


def hover_at(text: str, needle: str, delta: int = 0) -> str:
    h = hover(analyse(text), text.index(needle) + delta)
    return h.markdown if h is not None else ""


def test_hover_shows_field_descriptions_and_plugin_docs():
    assert Station.model_fields["min_elevation"].description in hover_at(
        HEADER + "station gs { min_elevation 10 deg }", "min_elevation"
    )
    text = 'mission "x" {\n  epoch 2026-01-01T00:00:00 UTC\n  propagator conic { center Earth }\n}\n'
    assert catalog.spec("propagator", "conic").doc in hover_at(text, "conic")
    assert plugins.params_model("propagator", "conic").model_fields["center"].description in hover_at(
        text, "center"
    )
    assert "The end of the run." in hover_at(TWO_BODY, "terminate at")


def test_hover_on_the_altitude_of_a_radius_shows_the_altitude_field():
    text = HEADER + "targeting aim at T0 + 1 h { target Moon { r_ca altitude 100 km } }\n"
    assert Target.model_fields["altitude"].description in hover_at(text, "altitude")
    assert "**100 km** = 100 km" in hover_at(text, "100 km")


def test_hover_shows_a_quantity_in_mis_units():
    assert "**45 min** = 2700 s" in hover_at(TWO_BODY, "45 min")
    assert "= [0.1, 0, 0] km/s" in hover_at(TWO_BODY, "[100, 0, 0] m/s", 1)
    assert "0.900589894029 rad" in hover_at(TWO_BODY, "51.6 deg")


def test_hover_shows_the_resolved_epoch_of_a_static_time():
    assert "2026-01-01T00:45:00.000Z" in hover_at(TWO_BODY, "T0 + 45 min", 3)
    assert "2026-01-02T00:00:00.000Z" in hover_at(TWO_BODY, "T0 + 1 d", 3)
    text = (
        HEADER + "initial i at T0 { state keplerian ICRF Earth { a 7000 km; e 0.1; i 1 deg } }\n"
        "maneuver m at T0 + 1 h { dv [1, 0, 0] m/s }\nterminate at m + 2 h\n"
    )
    assert "2026-01-01T03:00:00.000Z" in hover_at(text, "m + 2 h", 2)
    assert "found when the trajectory gets there" in hover_at(
        text + "predict p at periapsis(Moon)\n", "periapsis"
    )


def test_hover_on_a_name_shows_its_definition():
    assert "spacecraft sat {" in hover_at(TWO_BODY, "sat")
    assert "GM 4902.800076" in hover_at(HEADER + "station gs { body Moon }", "Moon")


# ---- navigation ------------------------------------------------------------------------------------

NAV = HEADER + (
    "station gs { lat 1 deg }\n"
    "initial inj at T0 { state keplerian ICRF Earth { a 7000 km; e 0.1; i 1 deg } }\n"
    "maneuver m1 at inj + 1 h { dv [1, 0, 0] m/s; engine main }\n"
    "maneuver m2 after m1 + 1 h { dv [1, 0, 0] m/s; engine main }\nterminate at m1 + 1 d\n"
)


def test_definition_and_references_of_events_and_engines():
    a = analyse(NAV)
    ref = NAV.index("m1 + 1 d")
    (d,) = definition(a.index, ref)
    assert NAV[d.start : d.end] == "m1" and d.start == NAV.index("m1")
    assert [NAV[s.start : s.end] for s in references(a.index, ref)] == ["m1"] * 3
    assert len(references(a.index, ref, include_declaration=False)) == 2
    assert len(references(a.index, NAV.index("engine main }") + 7)) == 3


def test_rename_edits_every_occurrence_and_refuses_bad_names():
    a = analyse(NAV)
    new = apply(NAV, rename(a.index, NAV.index("m1"), "burn1"))
    assert "burn1 at inj" in new and "after burn1 + 1 h" in new and "at burn1 + 1 d" in new
    assert a.diagnostics == [] and analyse(new).diagnostics == []
    for bad in ("1x", "at", "m2"):
        with pytest.raises(RenameError):
            rename(a.index, NAV.index("m1"), bad)
    with pytest.raises(RenameError):
        prepare_rename(a.index, NAV.index("terminate"))  # an unnamed event
    with pytest.raises(RenameError):
        prepare_rename(a.index, NAV.index("Earth") if "Earth" in NAV else NAV.index("lat"))


# ---- outline, folding, semantic tokens -------------------------------------------------------------


def test_outline_lists_items_and_their_statements():
    tree = outline(analyse(TWO_BODY).document)
    assert [o.name for o in tree] == [
        "mission Two-body orbit raise",
        "spacecraft sat",
        "initial leo",
        "maneuver raise",
        "terminate",
    ]
    initial = tree[2]
    assert initial.detail == "at T0" and initial.children[0].name == "state"
    assert [c.name for c in initial.children[0].children] == ["a", "e", "i", "raan", "argp", "nu"]


def test_folds_cover_multi_line_blocks_and_comment_runs():
    got = folds(TWO_BODY)
    assert got[0].kind == "comment" and got[0].start_line == 1
    lines = TWO_BODY.split("\n")
    for f in got:
        if f.kind == "region":
            assert lines[f.start_line - 1].rstrip().endswith(("{", "[", "("))


def test_semantic_tokens_classify_keys_names_units_and_comments():
    a = analyse(TWO_BODY)
    kinds = {TWO_BODY[t.span.start : t.span.end]: t.type for t in semantic_tokens(a)}
    assert kinds["maneuver"] == "keyword" and kinds["isp"] == "property" and kinds["conic"] == "function"
    assert kinds["min"] == "type" and kinds["VNC"] == "enumMember" and kinds["raise"] == "event"
    assert kinds["sat"] == "variable" and kinds["T0"] == "variable" and kinds["45"] == "number"
    assert any(t.type == "comment" for t in semantic_tokens(a))


def test_semantic_tokens_do_not_overlap_and_stay_on_one_line():
    a = analyse(NON_ASCII)
    tokens = semantic_tokens(a)
    for t, u in zip(tokens, tokens[1:], strict=False):
        assert t.span.line == t.span.end_line
        assert t.span.end <= u.span.start


# ---- code actions ----------------------------------------------------------------------------------


def test_the_did_you_mean_fix_is_a_code_action():
    text = (
        HEADER + "initial i at T0 { state keplerian ICRF Earth { a 7000 km; e 0.1; i 1 deg } }\n"
        "maneuver m at T0 { dv [1, 0, 0] m/s; frme VNC }\n"
    )
    a = analyse(text)
    (act,) = [x for x in code_actions(a, 0, len(text)) if "frame" in x.title]
    fixed = apply(text, act.edits)
    assert "frame VNC" in fixed and analyse(fixed).diagnostics == []


@pytest.mark.parametrize(
    "body, field",
    [
        ("maneuver m at T0 { frame VNC }", "dv"),
        ("maneuver m at T0\n", "dv"),
        ("maneuver m at T0 {\n  frame VNC\n}", "dv"),
        ("initial j at T0 { state keplerian ICRF Earth { e 0.1; i 1 deg } }", "a"),
        ("station gs {}", None),
    ],
)
def test_adding_a_missing_required_field_clears_its_diagnostic(body, field):
    text = (
        HEADER
        + "initial i at T0 { state keplerian ICRF Earth { a 7000 km; e 0.1; i 1 deg } }\n"
        + body
        + "\n"
    )
    a = analyse(text)
    actions = [x for x in code_actions(a, 0, len(text)) if x.title.startswith("Add missing")]
    if field is None:
        assert actions == []
        return
    (act,) = [x for x in actions if x.title == f"Add missing '{field}'"]
    fixed = apply(text, act.edits)
    assert not any(f"missing '{field}'" in d.message for d in analyse(fixed).diagnostics), fixed


def test_a_missing_mission_header_can_be_added():
    text = "# comment\nstation gs { lat 1 deg }\n"
    (act,) = code_actions(analyse(text), 0, len(text))
    fixed = apply(text, act.edits)
    assert fixed.startswith("# comment\nmission ") and not any(
        "'mission'" in d.message for d in analyse(fixed).diagnostics
    )



def _hohmann_text() -> str:
    from pathlib import Path

    return (Path(__file__).resolve().parents[2] / "scenarios/targeting/hohmann_geo.mis").read_text()


def test_targeting_blocks_complete_their_keys_words_quantities_and_names():
    text = _hohmann_text()
    i = text.index("  vary raise")
    at = lambda line: labels(text[:i] + line + "\n" + text[i:])  # noqa: E731
    assert {"vary", "achieve", "constraint", "minimize", "jacobian"} <= set(at("  |"))
    assert at("  vary |")[:3] == ["leo", "raise", "circularize"]
    assert at("  vary raise.dv.v |") == ["guess", "perturb", "max_step", "bounds"]
    assert {"apoapsis", "inclination", "b_dot_t", "flight_time"} <= set(at("  achieve |"))
    assert "total_dv" in at("  minimize |") and "total_dv" not in at("  achieve |")
    assert "Earth" in at("  achieve apoapsis(|") and "leo" in at("  achieve flight_time(|")
    assert "raise" in at("  achieve apoapsis(Earth) at |")
    assert "tol" in at("  achieve apoapsis(Earth) at raise == 1 km |")


def test_targeting_blocks_hover_their_quantities_and_events():
    text = _hohmann_text()
    a = analyse(text)
    q = hover(a, text.index("apoapsis(Earth) at raise") + 2)
    assert "osculating apoapsis radius" in q.markdown and "geometric event" not in q.markdown
    e = hover(a, text.index("raise.dv.v") + 1)
    assert "event `raise`" in e.markdown
    assert "event `circularize`" in hover(a, text.index("at circularize ==") + 4).markdown
    assert "A goal" in hover(a, text.index("achieve") + 1).markdown
    assert "finite-difference step" in hover(a, text.index("perturb 1 m/s") + 1).markdown
    assert "bounds [LO, HI]" in hover(a, text.index("bounds [1, 4]") + 1).markdown
