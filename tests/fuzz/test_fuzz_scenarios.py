"""Property-based fuzzing of the language core on generated and mutated scenarios (issue 20,
"fuzzing kept"): the parser, the checker, the formatter and the language server's incremental
edit path. Derandomized with a fixed budget (about 30 s in all), so CI runs the same examples
every time; a failure found here goes into test_fuzz_regressions.py as a case.

The properties, each against an independent statement of what must hold:
- nothing raises (a crash is a bug, never an answer);
- every diagnostic of a text has a position in that text (`file:line:col`), inside it;
- a formatted text parses to no errors and formats to itself;
- the incremental parse of a sequence of edits is the full parse of the final text, and the
  language server's diagnostics are `mis check`'s.
"""

from __future__ import annotations

from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mis.grammar.format import formatted
from mis.interpreter.frontend.session import check_text
from mis.grammar.syntax import parse
from mis.lsp.analysis import analyse
from mis.lsp.incremental import IncrementalParser

ROOT = Path(__file__).resolve().parents[2]
TEXTS = [
    p.read_text(encoding="utf-8")
    for p in sorted((ROOT / "scenarios").rglob("*.mis"))
    if "opm" not in p.read_text(encoding="utf-8")
]  # scenarios naming other files: not the point here


def budget(examples: int) -> settings:
    return settings(
        max_examples=examples,
        derandomize=True,
        database=None,
        deadline=None,
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# the audit's hostile pieces beside ordinary ones
HOSTILE = [
    "1e309",
    "-1e309",
    "1e-400",
    "kg^99999",
    "AU^300",
    "km^-9",
    "\ufeff",
    "\r",
    "\r\n",
    "{" * 80,
    "}" * 80,
    "[" * 80,
    "(" * 40,
    "-" * 80,
    " + 1 s" * 80,
    "#\n" * 600,
    "\n" * 600,
    ";" * 50,
    "epoch",
    "t_ca {}",
    "r_ca 100 km",
    "inclination 300 deg",
    "e 1.5",
    "radius 1 km",
    "thrust 0 N",
    "flow 0 kg/s",
    "terminate at T0 + 1 d\n",
    "covariance diag(-1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)",
    "parking_radius 10 km",
    "nosuch",
    "measure m from nosuch + 1 h to T0 + 2 h every 1 min { }\n",
]
ORDINARY = [
    "{",
    "}",
    "[",
    "]",
    "(",
    ")",
    ",",
    ";",
    "\n",
    " ",
    "+",
    "-",
    "->",
    "#",
    '"',
    "at",
    "after",
    "T0",
    "km",
    "m/s",
    "deg",
    "1",
    "2.5",
    "0",
    "mission",
    "spacecraft",
    "initial",
    "maneuver",
    "midcourse",
    "insertion",
    "terminate",
    "state",
    "keplerian",
    "cartesian",
    "Earth",
    "Moon",
    "periapsis(Moon)",
    "diag(",
    "2026-01-01T00:00:00",
    "UTC",
    "\\\n",
    "x",
    "Δv",
    "🚀",
]
PIECES = st.sampled_from(HOSTILE + ORDINARY)
EDIT = st.tuples(st.floats(0, 1), st.integers(0, 40), st.one_of(PIECES, st.text(max_size=6)))


def apply(text: str, edits) -> list[tuple[int, int, str]]:
    """The edits as (start, end, new text) into the text as it is before each."""
    out = []
    for where, length, new in edits:
        start = int(where * len(text))
        end = min(len(text), start + length)
        out.append((start, end, new))
        text = text[:start] + new + text[end:]
    return out


def edited(text: str, changes) -> str:
    for start, end, new in changes:
        text = text[:start] + new + text[end:]
    return text


@st.composite
def generated(draw) -> str:
    """A scenario written from the language's pieces: items of statements `key args {block}`."""
    keys = [
        "epoch",
        "mass",
        "a",
        "e",
        "i",
        "dv",
        "r",
        "v",
        "isp",
        "thrust",
        "flow",
        "target",
        "r_ca",
        "t_ca",
        "inclination",
        "covariance",
        "orbit",
        "radius",
        "parking_radius",
        "engine",
        "frame",
        "law",
    ]
    values = [
        "1 km",
        "1e309 km",
        "-3 deg",
        "300 deg",
        "[1, 2, 3] km/s",
        "T0 + 1 h",
        "Moon",
        "0 N",
        "2026-01-01T00:00:00 UTC",
        "diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)",
        "",
        "{}",
        "1 AU^300",
    ]

    def block(depth: int) -> str:
        n = draw(st.integers(0, 4))
        parts = []
        for _ in range(n):
            key = draw(st.sampled_from(keys))
            value = draw(st.sampled_from(values))
            inner = " " + block(depth + 1) if depth < 3 and draw(st.booleans()) else ""
            parts.append(f"{key} {value}{inner}")
        return "{ " + "; ".join(parts) + " }"

    items = ['mission "fuzz" ' + block(0)]
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(
            st.sampled_from(
                [
                    "spacecraft sc",
                    "initial i at T0",
                    "maneuver m at T0 + 1 h",
                    "terminate at T0 + 1 d",
                    "insertion loi at periapsis(Moon)",
                    "station s",
                ]
            )
        )
        items.append(f"{kind} {block(0)}")
    return "\n".join(items) + "\n"


def _positioned(text: str) -> None:
    checked = check_text(text)
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    for d in checked.diagnostics:
        assert d.span is not None, d.message
        assert 1 <= d.span.line <= len(lines) + 1, d.message
        assert d.span.start <= len(text) and d.span.end <= len(text), d.message


def _formats(text: str) -> None:
    out, diags = formatted(text)
    if not diags and out != text:
        assert parse(out).diagnostics == []
        assert formatted(out) == (out, [])


@budget(60)
@given(st.sampled_from(TEXTS), st.lists(EDIT, min_size=1, max_size=4))
def test_mutated_scenarios_never_crash_and_every_diagnostic_is_positioned(text, edits):
    text = edited(text, apply(text, edits))
    _positioned(text)
    _formats(text)


@budget(60)
@given(generated())
def test_generated_scenarios_never_crash_and_every_diagnostic_is_positioned(text):
    _positioned(text)
    _formats(text)


@budget(20)
@given(st.sampled_from(TEXTS), st.lists(EDIT, min_size=1, max_size=5))
def test_the_incremental_edit_path_is_the_full_parse_and_mis_check(text, edits):
    parser = IncrementalParser()
    analyse(text, parser=parser)
    for change in apply(text, edits):
        text = edited(text, [change])
        a = analyse(text, parser=parser)
    full = parse(text)
    assert a.document.items == full.items and a.document.diagnostics == full.diagnostics
    assert a.diagnostics == check_text(text).diagnostics
