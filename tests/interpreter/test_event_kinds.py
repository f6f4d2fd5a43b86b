"""The event-kind registry (interpreter/frontend/model/kinds.py) is the one list of event kinds:
checked against the grammar's EVENT_KIND keywords, the model's union, the handler table and the
mode refusals derived from it."""

from __future__ import annotations

import typing

from mis.grammar import syntax
from mis.interpreter.frontend.model import kinds
from mis.interpreter.frontend.model.scenario import EVENT_CLASSES, Event
from mis.interpreter.frontend.session import check_text
from mis.interpreter.run.handlers import HANDLERS
from mis.interpreter.run.runner import skipped_events


def test_the_written_kinds_are_the_grammar_event_keywords():
    assert sorted(k.name for k in kinds.written()) == sorted(syntax.keywords("EVENT_KIND"))


def test_the_model_union_and_the_keyword_table_are_the_written_kinds():
    members = typing.get_args(typing.get_args(Event)[0])
    assert [m.model_fields["kind"].default for m in members] == [k.name for k in kinds.written()]
    assert EVENT_CLASSES == {k.name: k.model for k in kinds.written()}


def test_every_kind_has_its_handler_and_handler_created_kinds_are_not_written():
    assert set(HANDLERS) == set(kinds.EVENT_KINDS)
    assert [k.name for k in kinds.EVENT_KINDS.values() if not k.written] == ["burn"]
    for k in kinds.EVENT_KINDS.values():
        assert HANDLERS[k.name] is k.load()


TEXT = """mission "m" { epoch 2026-01-01T00:00:00 UTC }
spacecraft sat { mass 1000 kg }
initial leo at T0 {
  state keplerian ICRF Earth { a 7000 km; e 0.001; i 28 deg }
  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)
}
eigen ell at T0 + 1 h
quasi_linear ql at T0 + 2 h
terminate at T0 + 3 h
"""


def test_each_kind_is_skipped_outside_its_declared_modes():
    scenario = check_text(TEXT, "k.mis").loaded.scenario
    for mode in kinds.MODES:
        expected = {e.name for e in scenario.events if mode not in kinds.EVENT_KINDS[e.kind].modes}
        assert set(skipped_events(scenario, mode)) == expected, mode
    assert set(skipped_events(scenario, "nominal")) == {"ell", "ql"}
    assert set(skipped_events(scenario, "montecarlo")) == {"ell"}
    assert set(skipped_events(scenario, "covariance")) == {"ql"}
    assert skipped_events(scenario, "simulate") == {}
