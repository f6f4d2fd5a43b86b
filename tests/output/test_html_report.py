"""DIR/report.html: well-formed, self-contained (every image inlined, nothing fetched), and every
number it prints equal to summary.json's, to the digits printed."""

from __future__ import annotations

import base64
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}


class Checker(HTMLParser):
    """Tag balance, the attributes that could reach the network, and the cells that cite the summary."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.problems: list[str] = []
        self.images: list[dict[str, str]] = []
        self.cells: list[tuple[dict[str, str], str]] = []
        self.text: list[str] = []
        self._cell: dict[str, str] | None = None
        self._cell_text: list[str] = []
        self.doctype = False

    def handle_decl(self, decl):
        self.doctype = decl.lower() == "doctype html"

    def handle_starttag(self, tag, attrs):
        a = {k: v or "" for k, v in attrs}
        for key in ("src", "href", "action", "poster"):
            if key in a and re.match(r"\s*(https?:)?//", a[key]):
                self.problems.append(f"<{tag} {key}={a[key][:40]}> reaches the network")
        if tag in ("script", "link", "iframe", "object"):
            self.problems.append(f"<{tag}> in a self-contained report")
        if tag == "img":
            self.images.append(a)
        if "data-field" in a:
            self._cell, self._cell_text = a, []
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag not in VOID:
            self.stack.pop()

    def handle_endtag(self, tag):
        if tag in VOID:
            self.problems.append(f"</{tag}> closes a void element")
            return
        if not self.stack or self.stack[-1] != tag:
            self.problems.append(f"</{tag}> closes <{self.stack[-1] if self.stack else 'nothing'}>")
            return
        self.stack.pop()
        if self._cell is not None and tag in ("td", "span"):
            self.cells.append((self._cell, "".join(self._cell_text).strip()))
            self._cell = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell_text.append(data)


def parse(path: Path) -> Checker:
    c = Checker()
    c.feed(path.read_text(encoding="utf-8"))
    c.close()
    return c


@pytest.mark.parametrize("name", ["coast", "orbit_raise", "tracked"])
def test_report_is_well_formed_and_self_contained(request, name):
    run = request.getfixturevalue(name)
    c = parse(run.path / "report.html")
    assert c.doctype and c.problems == [] and c.stack == []
    plots = sorted(p.stem for p in (run.path / "plots").glob("*.png"))
    assert len(c.images) == len(plots) > 0
    for img in c.images:
        assert img["src"].startswith("data:image/png;base64,") and img.get("alt")
        assert base64.b64decode(img["src"].split(",", 1)[1], validate=True)[:8] == b"\x89PNG\r\n\x1a\n"
    text = " ".join(c.text)
    for e in run.summary["events"]:
        assert e["name"] in text and e["utc"] in text


def _value(summary: dict, event: str, field: str):
    if event == "final":
        source = summary["final"]
    elif event == "total":
        return sum(e.get(field) or 0.0 for e in summary["events"] if e.get("dv_m_s") is not None)
    else:
        source = next(e for e in summary["events"] if e["name"] == event)
    for part in field.split("."):
        source = source[int(part)] if isinstance(source, list) else source[part]
    return source


def _tolerance(text: str) -> float:
    """Half a unit in the last printed digit."""
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals) * (1 + 1e-9)


@pytest.mark.parametrize("name", ["coast", "orbit_raise", "tracked"])
def test_report_numbers_equal_the_summary(request, name):
    run = request.getfixturevalue(name)
    c = parse(run.path / "report.html")
    checked = set()
    for attrs, text in c.cells:
        event, field = attrs.get("data-event"), attrs["data-field"]
        if event is None:
            continue
        value = _value(run.summary, event, field)
        if isinstance(value, str):
            assert text == value, (event, field)
        else:
            assert abs(float(text) - value) <= _tolerance(text), (event, field, text, value)
        checked.add(field)
    assert "elements.rp_km" in checked and "r_km.0" in checked
    if name in ("coast", "tracked"):
        assert {"bplane.bdt_km", "bplane.bdr_km", "bplane.ltof_s", "bplane.c3_km2_s2"} <= checked
    if name == "tracked":
        assert {"bplane.sigma_bdt_km", "bplane.smaa_km", "bplane.control.smaa_km"} <= checked
    if name == "orbit_raise":
        assert {"dv_m_s", "fuel_kg"} <= checked


def test_report_budget_totals_the_maneuvers(orbit_raise):
    c = parse(orbit_raise.path / "report.html")
    cells = {(a.get("data-event"), a["data-field"]): t for a, t in c.cells}
    (burn,) = [e for e in orbit_raise.summary["events"] if e.get("dv_m_s") is not None]
    assert float(cells[("total", "dv_m_s")]) == pytest.approx(burn["dv_m_s"], abs=5e-4)
    assert float(cells[("total", "fuel_kg")]) == pytest.approx(burn["fuel_kg"], abs=5e-4)
    final = orbit_raise.summary["final"]["mass_kg"]
    assert float(cells[(None, "final_mass_kg")]) == pytest.approx(final, abs=5e-4)


def test_report_of_a_covariance_run_gives_navigation_counts(tracked):
    c = parse(tracked.path / "report.html")
    cells = {a["data-field"]: t for a, t in c.cells if "data-event" not in a}
    nav = tracked.summary["navigation"]
    assert int(cells["measurements_processed"]) == nav["measurements_processed"]
    assert int(cells["measurements_skipped"]) == nav["measurements_skipped"]
