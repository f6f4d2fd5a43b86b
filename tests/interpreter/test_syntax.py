"""The parser: every construct of the language surface, positions, and error recovery."""

from __future__ import annotations

from mis.grammar import syntax as st
from mis.grammar.syntax import parse

EVERY_CONSTRUCT = '''\
# a comment line
mission "Every construct" {
  epoch 1973-06-10T12:15:00 UTC          # trailing comment
  ephemeris de421
  propagator nbody { bodies [Earth, Moon, Sun]; rtol 1e-12 }
}
body Moon { gm 4902.800076 km^3/s^2; radius 1737.4 km }
spacecraft rae_b {
  mass 333.39 kg
  engine midcourse { isp 226 s; flow 0.02404 kg/s -> 0.01202 kg/s over 900 s }
  engine trim { isp 226 s; thrust table([0 s, 20 N], [60 s, 18 N]) }
  motor retro { solid; delta_v 0.7 km/s }
  probe lander { mass 50 kg }
}
world actual {
  gm_scale Moon 1.0001
  unmodeled_accel [1e-12, 0, 0] km/s^2 from T0 until T0 + 50 h
}
station goldstone { lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 10 deg }
sensor camera { vehicle rae_b }
star sirius { ra 101.287 deg; dec -16.716 deg }
initial injection at T0 {
  state cartesian ICRF Earth {
    r [-4021.3, 5377.8,
       1852.0] km
    v [-7.95, -6.37, -2.61] km/s
  }
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}
measure tracking from T0 + 30 min to T0 + 100 h every 10 min {
  range goldstone { sigma 10 m; bias 5 m consider }
}
measure fixes at [T0 + 9.5 h, 1973-06-11T00:00:00 TDB] { }
maneuver tcm at T0 + 2 h { dv [1, -2, 3] m/s; frame VNC }
midcourse mc1 at T0 + 14 h {
  law minimum_fuel
  target Moon { r_ca 2838 km; inclination 116.5 deg }
  execution { proportional 1 %; pointing 0.5 deg; resolution 0.05 m/s uniform }
  skip_if dv < 1 m/s
}
targeting aim after mc1 + 2 h { target Moon { b_dot_t 1000 km } }
insertion loi at periapsis(Moon) { motor retro; strategy anti_velocity }
trim circularize after loi + 2 d { orbit circular { radius 2838 km; inclination 116.5 deg } }
probe_release drop at loi - 1 h { probe lander }
predict arrival at soi_entry(Moon) - 1 h
eigen e1 at T0 + 1 d { sigma 3 }
quasi_linear ql at T0 + 20 h
montecarlo { samples 1000; seed 42 }
output { state_step 5 min }
terminate at loi + 7 d
'''


def test_every_construct_parses_without_diagnostics():
    doc = parse(EVERY_CONSTRUCT)
    assert doc.diagnostics == []
    kinds = [(i.category, i.keyword) for i in doc.items]
    assert ("declaration", "mission") in kinds and ("schedule", "measure") in kinds
    events = {i.keyword for i in doc.items if i.category == "event"}
    assert events == {"initial", "maneuver", "midcourse", "targeting", "insertion", "trim", "probe_release",
                      "predict", "eigen", "quasi_linear", "terminate"}
    assert {i.keyword for i in doc.items if i.category == "declaration"} == {
        "mission", "body", "spacecraft", "world", "station", "sensor", "star", "montecarlo", "output"}


def _item(doc: st.Document, name: str) -> st.Item:
    return next(i for i in doc.items if i.name == name)


def test_values_have_their_syntactic_forms():
    doc = parse(EVERY_CONSTRUCT)
    sc = _item(doc, "rae_b")
    engine = sc.block.statements[1]
    flow = engine.block.statements[1]
    assert isinstance(flow.args[0], st.Ramp)
    assert isinstance(flow.args[1], st.KeywordArg) and flow.args[1].keyword == "over"
    retro = sc.block.statements[3]
    assert retro.block.statements[0].key == "solid" and retro.block.statements[0].args == ()
    inj = _item(doc, "injection")
    r = inj.block.statements[0].block.statements[0].args[0]  # spans two lines: newlines in [] are dropped
    assert isinstance(r, st.Quantity) and r.unit == "km" and len(r.magnitude.items) == 3
    assert isinstance(r.magnitude.items[0], st.Neg)
    cov = inj.block.statements[1].args[0]
    assert isinstance(cov, st.Call) and cov.name == "diag" and len(cov.args) == 6
    mc1 = _item(doc, "mc1")
    skip = mc1.block.statements[3].args[0]
    assert isinstance(skip, st.Compare) and skip.op == "<"
    predict = _item(doc, "arrival")
    t = predict.timing.expr
    assert isinstance(t, st.BinOp) and t.op == "-" and isinstance(t.left, st.Call) and t.left.name == "soi_entry"
    fixes = _item(doc, "fixes")
    epoch = fixes.timing.expr.items[1]
    assert isinstance(epoch, st.Epoch) and epoch.scale == "TDB"
    assert _item(doc, "aim").timing.keyword == "after"


def test_spans_are_one_based_code_points():
    text = 'mission "Δv für Mond" {\n  epoch 2026-01-01T00:00:00 UTC  # ünïcödé\n}\n'
    doc = parse(text)
    stmt = doc.items[0].block.statements[0]
    assert (stmt.key_span.line, stmt.key_span.column, stmt.key_span.end_column) == (2, 3, 8)
    assert doc.comments[0].text == "# ünïcödé" and doc.comments[0].span.line == 2


def test_keywords_are_only_words_where_expected():
    doc = parse('mission "m" { epoch 2026-01-01 }\nmidcourse att at T0 + 1 h { to 1; every 2 }\n'
                'station at { lat 1 deg }\n')
    assert doc.diagnostics == []  # `att` is a name, and so are `to`, `every` as keys and `at` as a name
    assert doc.items[1].name == "att" and doc.items[1].timing.keyword == "at"
    assert [s.key for s in doc.items[1].block.statements] == ["to", "every"]
    assert doc.items[2].name == "at"
    bad = parse('terminate atT0\n')
    assert bad.diagnostics == [] and bad.items[0].name == "atT0" and bad.items[0].timing is None


def test_several_errors_are_reported_with_positions():
    text = (
        'missoin "x" {\n'                     # 1: unknown item, did you mean
        '  epoch 2026-01-01T00:00:00 UTC\n'
        '}\n'
        'spacecraft sc {\n'
        '  mass 100 kg )\n'                   # 5: stray ')'
        '}\n'
        'midcourse mc1 att T0 {\n'            # 7: 'att' is not at/after
        '  law minimum_fuel\n'
        '}\n'
        'station gs { lat 35 deg; lon [1, 2 }\n'  # 10: unclosed list
        'initial inj at T0 {\n'               # 11: unclosed block
        '  mass 1 kg @\n'                     # 12: bad character
    )
    doc = parse(text)
    where = [(d.span.line, d.span.column) for d in doc.diagnostics]
    assert (1, 1) in where and "did you mean 'mission'" in doc.diagnostics[0].message
    assert (5, 15) in where
    assert (7, 15) in where
    assert any(line == 10 for line, _ in where)
    assert (12, 13) in where
    assert any("never closed" in d.message and d.span.line == 11 for d in doc.diagnostics)
    # recovery keeps the items it could read
    assert [i.name for i in doc.items] == ["sc", "mc1", "gs", "inj"]


def test_statement_keys_spelled_like_item_keywords_stay_keys():
    doc = parse('probe_release p at T0 {\n  probe lander\n  body Mars\n  station x\n}\nstation s { body Earth }\n')
    assert doc.diagnostics == []
    assert [s.key for s in doc.items[0].block.statements] == ["probe", "body", "station"]


def test_an_error_after_leading_blank_lines_does_not_hide_later_items():
    doc = parse("\nx\nstation s {}\n")
    assert [i.name for i in doc.items] == ["s"] and len(doc.diagnostics) == 1


def test_binary_and_empty_input():
    assert "binary" in parse("mission\x00").diagnostics[0].message
    assert parse("").items == [] and parse("").diagnostics == []
    assert parse("\n\n# only a comment\n").diagnostics == []
