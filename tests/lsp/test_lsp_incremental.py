"""The server's incremental parse (lsp/incremental.py) and the check of the document it
parsed (`session.check_text(..., document=)`, as lsp/analysis.analyse calls it) against the
core: after any sequence of edits, the Document is exactly `syntax.parse` of the text (items,
spans, comments, diagnostics), and the diagnostics are exactly `session.check_text`'s.
`syntax.parse` is itself chunked, so both are also held to an independent reference: the LALR
parser run over the whole file at once, which a file without syntax errors must parse to the
same items, spans and comments."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lsp_support import NON_ASCII, SCENARIOS

from mis.grammar import syntax
from mis.grammar.syntax import parse
from mis.interpreter.frontend.session import check_text
from mis.lsp.incremental import IncrementalParser, boundaries

TEXTS = [p.read_text(encoding="utf-8") for p in SCENARIOS] + [NON_ASCII]
PIECES = st.sampled_from(
    [
        "{",
        "}",
        "[",
        "]",
        "(",
        ")",
        ",",
        ";",
        "\n",
        "\n\n",
        " ",
        "-",
        "#",
        '"',
        "\\\n",
        "at",
        "T0",
        "km",
        "1",
        "x",
        "Δv 🚀",
        "station s { lat 1 deg }\n",
        "terminate at T0 + 1 d\n",
        "maneuver m at T0 { dv [1, 0, 0] m/s }\n",
        "\x00",
        "\r\n",
    ]
)
EDITS = st.lists(st.tuples(st.floats(0, 1), st.integers(0, 6), PIECES), min_size=1, max_size=8)


def whole_file(text: str) -> syntax.Document:
    """The independent reference: one driver (the LALR parser with its panic-mode recovery) over
    the whole text, no chunks, no cache, no shifted spans."""
    driver = syntax._Driver(text)
    return syntax.Document(driver.run(), syntax._collect_comments(text), driver.diagnostics, text)


def same_as_the_core(parser: IncrementalParser, text: str) -> bool:
    """The incremental Document is the core's; where the whole-file parse finds no syntax error, it
    is also the whole-file parse's (and has no error either). Returns whether the text was valid."""
    doc = parser.parse(text)
    core = parse(text)
    assert doc.items == core.items
    assert doc.comments == core.comments
    assert doc.diagnostics == core.diagnostics
    assert check_text(text, "f.mis", document=doc).diagnostics == check_text(text, "f.mis").diagnostics
    whole = whole_file(text) if "\x00" not in text else None
    if whole is None or whole.diagnostics:
        return False
    assert doc.items == whole.items and doc.comments == whole.comments and doc.diagnostics == []
    return True


def test_chunks_start_at_items_outside_brackets():
    text = (
        'mission "x" {\n  epoch 2026-01-01T00:00:00 UTC\n}\n# c\nstation s { lat [1,\n2] }\nterminate at T0\n'
    )
    starts = [text[i:].split("\n")[0] for i, _ in boundaries(text)]
    assert starts == ['mission "x" {', "station s { lat [1,", "terminate at T0"]


def test_every_shipped_scenario_parses_as_the_whole_file_does():
    assert len(TEXTS) >= 10
    for text in TEXTS:
        assert same_as_the_core(IncrementalParser(), text)


def test_an_edit_reparses_only_its_chunk():
    text = next(t for t in TEXTS if "500 kg" in t or "1200 kg" in t)
    parser = IncrementalParser()
    assert same_as_the_core(parser, text)
    cached = dict(parser._cache)
    edited = text.replace("500 kg", "600 kg") if "500 kg" in text else text.replace("1200 kg", "1300 kg")
    assert edited != text
    assert same_as_the_core(parser, edited)  # and the whole-file parse of the edited text
    assert len(set(parser._cache) - set(cached)) == 1


def test_a_syntax_error_is_reported_on_its_line_and_every_item_is_kept():
    """A line of words after the header comments (the first comment line cut in two): the errors
    are on that line only, every item of the file is kept, and the Document is the whole-file
    parse's, diagnostics included (its panic-mode recovery also resumes at the next line)."""
    text = TEXTS[0]
    i = text.index("\n") // 2
    broken = text[:i] + "station s { lat 1 deg }\n" + text[i:]
    parser = IncrementalParser()
    assert same_as_the_core(parser, text)
    assert not same_as_the_core(parser, broken)
    doc, whole = parser.parse(broken), whole_file(broken)
    assert doc.diagnostics and {d.span.line for d in doc.diagnostics} == {2}
    assert [(it.keyword, it.name) for it in doc.items] == [(it.keyword, it.name) for it in parse(text).items]
    assert (doc.items, doc.comments, doc.diagnostics) == (whole.items, whole.comments, whole.diagnostics)
    assert same_as_the_core(parser, text)


@pytest.mark.slow
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(TEXTS), EDITS)
def test_incremental_parses_of_an_edited_file_are_the_cores(text, edits):
    parser = IncrementalParser()
    assert same_as_the_core(parser, text)
    for where, length, piece in edits:
        i = int(where * len(text))
        text = text[:i] + piece + text[i + length :]
        same_as_the_core(parser, text)


# ---- the check of the items an edit touched (interpreter/frontend/lower.py ItemMemo) ------------------
# Validation: after every edit of a series, the language server's analysis (an incremental parse and
# a check that takes the items that did not change from the last version's memo) has exactly the
# diagnostics, the model, the spans on the model and the event graph of a full `mis check` of the text.

MEANINGFUL = [
    "let step = 3 km\n", "let step = 4 s\n", "let mask = 95 deg\n", "step", "mask", "let d = 2 km\n", "let v = 3 m/s\n", "let d = 5 km\n", "d", "v", "2 * d", "station s { lat 1 deg; lon 2 deg }\n",
    "station s2 { lat 1 deg }\n", "terminate at T0 + 1 d\n", "predict at T0 + 1 h\n", "predict at T0 + 2 h\n",
    "maneuver m at T0 { dv [1, 0, 0] m/s }\n", "maneuver m at T0 + 1 h { dv [v, 0, 0]; engine main }\n",
    "body Moon { radius 1700 km }\n", "body Earth { radius 6000 km }\n", "spacecraft sat2 { mass 10 kg }\n",
    "after m", "m", "s", "st1", "T0", "mass 5 s\n", "r_ca altitude 100 km\n", "1", "0", "-", "km", "m/s", "deg",
    "\n", " ", "x", "{", "}", "#", "mission \"again\" { epoch 2026-01-01T00:00:00 UTC }\n",
]


def _model_spans(node, path=()):
    """Every model's spans in a tree, by path: what hover, navigation and the diagnostics read."""
    from mis.interpreter.frontend.model.base import MisModel

    out = {}
    if isinstance(node, MisModel):
        out[path] = (node.span_of(), dict(node._spans))
        for name in type(node).model_fields:
            out.update(_model_spans(getattr(node, name), path + (name,)))
    elif isinstance(node, (list, tuple)):
        for i, x in enumerate(node):
            out.update(_model_spans(x, path + (i,)))
    return out


def same_as_a_full_check(parser: IncrementalParser, text: str) -> None:
    from mis.lsp.analysis import analyse

    mine, full = analyse(text, "f.mis", parser), check_text(text, "f.mis")
    assert mine.diagnostics == full.diagnostics
    a, b = mine.scenario, full.loaded.scenario
    assert (a is None) == (b is None)
    if a is not None:
        assert a.model_dump() == b.model_dump()
        assert _model_spans(a) == _model_spans(b)
    assert (mine.graph is None) == (full.graph is None)
    if mine.graph is not None:
        assert repr(mine.graph.nodes) == repr(full.graph.nodes) and mine.graph.diagnostics == full.graph.diagnostics


def _edit(text: str, rng, pieces: list[str]) -> str:
    piece = rng.choice(pieces)
    i = rng.randrange(len(text) + 1)
    if piece.endswith("\n") and rng.random() < 0.7:
        i = text.rfind("\n", 0, i) + 1  # a new item at a line start
    return text[:i] + piece + text[i + rng.choice([0, 0, 1, 2, 5]):]


def _bench_scenario(lines: int = 150) -> str:
    """bench/lsp.py's scenario, its stations' altitudes and elevation masks given by `let`s."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("bench_lsp", Path(__file__).parents[2] / "bench" / "lsp.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    text = bench.scenario(lines).replace("alt 1 km", "alt step").replace("min_elevation 10 deg", "min_elevation mask")
    return "let step = 2 km\nlet mask = 10 deg\n" + text


@pytest.mark.parametrize("seed", range(3))
def test_the_check_of_the_edited_items_is_a_full_check(seed):
    """Series of 30 random edits (new items, lets, renames, units, braces, deletions), each followed
    by the comparison with a full check: the memo is used (most items are taken from it) and is
    never seen."""
    import random

    rng = random.Random(seed)
    text = _bench_scenario() if seed % 2 == 0 else TEXTS[seed % len(TEXTS)]
    parser = IncrementalParser()
    same_as_a_full_check(parser, text)
    for _ in range(30):
        text = _edit(text, rng, MEANINGFUL)
        same_as_a_full_check(parser, text)
    assert parser.memo.lowered.new  # the last version's items are there for the next


def test_an_unchanged_item_is_not_lowered_again():
    text = _bench_scenario()
    parser = IncrementalParser()
    same_as_a_full_check(parser, text)
    i = text.index("dv [5, 0, 0]") + 4
    edited = text[:i] + "7" + text[i + 1:]
    same_as_a_full_check(parser, edited)
    lowered = parser.memo.lowered
    reused = sum(1 for key, found in lowered.new.items() if lowered.old.get(key) is found)
    assert reused == len(lowered.new) - 1  # every item but the edited maneuver


@pytest.mark.parametrize("old, new", [("let step = 2 km", "let step = 3 km"), ("let step = 2 km", "let step = 2 s"),
                                      ("let mask = 10 deg\n", ""), ("station st2 {", "station st1 {"),
                                      ("engine main {", "engine mair {"),
                                      ("maneuver m3 at T0 + 3 min", "maneuver m3 at T0 + 3 min after m9"),
                                      ("initial leo at T0 {", "body Earth { radius 9000 km }\ninitial leo at T0 {")])
def test_an_edit_that_other_items_depend_on_rechecks_them(old, new):
    """A new `let` value, a let removed, a duplicate name, a renamed engine (which every maneuver
    names), a new ordering and a body's new radius change what unchanged items mean: the check
    is still a full check's."""
    text = _bench_scenario()
    parser = IncrementalParser()
    same_as_a_full_check(parser, text)
    assert old in text
    same_as_a_full_check(parser, text.replace(old, new, 1))
    same_as_a_full_check(parser, text)


@pytest.mark.slow
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from([*TEXTS, _bench_scenario(40)]), st.lists(st.tuples(st.integers(0, 10**6), st.sampled_from(MEANINGFUL)),
                                        min_size=1, max_size=8))
def test_the_check_of_edited_items_is_a_full_check_for_any_edits(text, edits):
    parser = IncrementalParser()
    same_as_a_full_check(parser, text)
    for where, piece in edits:
        i = where % (len(text) + 1)
        text = text[:i] + piece + text[i:]
        same_as_a_full_check(parser, text)


def test_completion_reads_its_context_from_the_item_start_as_from_the_file_start(monkeypatch):
    """The completion context is lexed from the start of the top-level chunk the cursor is in
    (lsp/context.py), not from the file start: the same completions, at every 13th offset of every
    shipped scenario and of a long file."""
    from mis.lsp import context as ctx_module
    from mis.lsp.complete import complete
    from mis.lsp.index import build

    for text in [*TEXTS, _bench_scenario(200)]:
        index = build(parse(text))
        offsets = range(0, len(text) + 1, 13)
        chunked = [complete(text, i, index) for i in offsets]
        with monkeypatch.context() as m:
            m.setattr(ctx_module, "_item_start", lambda text, offset: 0)
            whole = [complete(text, i, index) for i in offsets]
        assert chunked == whole


def test_analyses_in_worker_threads_are_full_checks():
    """The server analyses in worker threads, and a newer version may start before an older one
    ends: each analysis of one file's parser is still a full check of its own text (a regression
    test: analyses hold the parser's lock; it sees the interleavings the scheduler happens to make)."""
    import sys
    from concurrent.futures import ThreadPoolExecutor

    from mis.lsp.analysis import analyse

    base = _bench_scenario(60)
    versions = [base.replace("let step = 2 km", f"let step = {k} km").replace("dv [2,", f"dv [{k},")
                for k in range(1, 7)]
    full = {v: check_text(v, "f.mis").diagnostics for v in versions}
    parser = IncrementalParser()
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # threads switch often, so that analyses interleave
    try:
        with ThreadPoolExecutor(4) as pool:
            found = list(pool.map(lambda v: (v, analyse(v, "f.mis", parser).diagnostics), versions * 4))
    finally:
        sys.setswitchinterval(interval)
    assert all(diags == full[v] for v, diags in found)
