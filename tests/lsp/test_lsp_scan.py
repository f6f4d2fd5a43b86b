"""Completion in a `scan` block (interpreter/frontend/scans.py): its statement keys, and after
`output` the run's quantities, the events' `EVENT.dv`, and after `EVENT.` each event quantity."""

from __future__ import annotations

from lsp_support import ROOT

from mis.interpreter.frontend.scans import EVENT_QUANTITIES, RUN_QUANTITIES
from mis.lsp.analysis import analyse
from mis.lsp.complete import complete

PATH = ROOT / "scenarios" / "raeb" / "raeb_scans.mis"
TEXT = PATH.read_text()


def labels(text: str, offset: int) -> list[str]:
    return [c.label for c in complete(text, offset, analyse(text, str(PATH)).index)]


def test_a_scan_block_offers_its_keys():
    assert labels(TEXT, TEXT.index("  vary mc1.law") + 2) == ["vary", "output", "grid", "zip"]


def test_output_offers_the_quantities():
    got = labels(TEXT, TEXT.index("output mc1.dv") + len("output "))
    assert set(RUN_QUANTITIES) <= set(got) and {"mc1.dv", "loi.dv", "circularize.dv"} <= set(got)
    text = TEXT.replace("output mc1.dv mc1.fuel", "output mc1.", 1)
    assert labels(text, text.index("output mc1.") + len("output mc1.")) == list(EVENT_QUANTITIES)
    text = TEXT.replace("output mc1.dv mc1.fuel", "output total.", 1)
    assert labels(text, text.index("output total.") + len("output total.")) == ["fuel", "dv", "trim_dv", "trim_fuel"]
