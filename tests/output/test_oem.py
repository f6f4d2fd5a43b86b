"""run.oem parsed back by a KVN reader written here from CCSDS 502.0-B-3 (not from mis's writer):
its structure is the standard's, and its states and covariances are the run's."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field

import numpy as np
import pytest
from mcap.reader import make_reader
from output_support import SCENARIOS, mis

from mis.stdlib.timescales import to_et

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

EPOCH = re.compile(r"\d{4}-(\d{2}-\d{2}|\d{3})T\d{2}:\d{2}:\d{2}(\.\d+)?Z?$")
HEADER_KEYS = {"CCSDS_OEM_VERS", "COMMENT", "CREATION_DATE", "ORIGINATOR", "MESSAGE_ID"}
META_REQUIRED = ("OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM", "START_TIME",
                 "STOP_TIME")
META_OPTIONAL = {"COMMENT", "REF_FRAME_EPOCH", "USEABLE_START_TIME", "USEABLE_STOP_TIME", "INTERPOLATION",
                 "INTERPOLATION_DEGREE"}


@dataclass
class Segment:
    meta: dict[str, str]
    epochs: list[str] = field(default_factory=list)
    states: list[list[float]] = field(default_factory=list)
    covariances: list[tuple[str, str | None, np.ndarray]] = field(default_factory=list)


def kvn(line: str) -> tuple[str, str]:
    key, sep, value = line.partition("=")
    assert sep, f"not a KVN line: {line!r}"
    return key.strip(), value.strip()


def parse_oem(text: str) -> tuple[dict[str, str], list[Segment]]:
    """Header; then segments: META_START..META_STOP, data lines, optional COVARIANCE_START..STOP."""
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    assert all(ln.isascii() for ln in lines)
    i = 0
    assert kvn(lines[0]) == ("CCSDS_OEM_VERS", "3.0")
    header: dict[str, str] = {}
    while lines[i] != "META_START":
        key, value = ("COMMENT", lines[i][7:]) if lines[i].startswith("COMMENT") else kvn(lines[i])
        assert key in HEADER_KEYS, key
        header[key] = value
        i += 1
    assert {"CREATION_DATE", "ORIGINATOR"} <= set(header)
    segments = []
    while i < len(lines):
        assert lines[i] == "META_START"
        i += 1
        meta = {}
        while lines[i] != "META_STOP":
            if not lines[i].startswith("COMMENT"):
                key, value = kvn(lines[i])
                assert key in META_REQUIRED or key in META_OPTIONAL, key
                meta[key] = value
            i += 1
        assert all(k in meta for k in META_REQUIRED), meta
        seg = Segment(meta)
        i += 1
        while i < len(lines) and lines[i] not in ("META_START", "COVARIANCE_START"):
            if not lines[i].startswith("COMMENT"):
                parts = lines[i].split()
                assert len(parts) in (7, 10), lines[i]  # epoch, position, velocity [, acceleration]
                assert EPOCH.match(parts[0]), parts[0]
                seg.epochs.append(parts[0])
                seg.states.append([float(p) for p in parts[1:7]])
            i += 1
        if i < len(lines) and lines[i] == "COVARIANCE_START":
            i += 1
            while lines[i] != "COVARIANCE_STOP":
                if lines[i].startswith("COMMENT"):
                    i += 1
                    continue
                key, epoch = kvn(lines[i])
                assert key == "EPOCH" and EPOCH.match(epoch)
                i += 1
                frame = None
                if lines[i].startswith("COV_REF_FRAME"):
                    frame = kvn(lines[i])[1]
                    i += 1
                p = np.zeros((6, 6))
                for row in range(6):  # the lower triangle, row by row
                    values = [float(v) for v in lines[i].split()]
                    assert len(values) == row + 1, lines[i]
                    p[row, : row + 1] = values
                    p[: row + 1, row] = values
                    i += 1
                seg.covariances.append((epoch, frame, p))
            i += 1
        segments.append(seg)
    return header, segments


def states(run) -> list[tuple[float, list[float]]]:
    with open(run.path / "run.mcap", "rb") as f:
        rows = [(m.log_time, m.sequence, json.loads(m.data)) for _, c, m in make_reader(f).iter_messages()
                if c.topic.startswith("/state/")]
    rows.sort(key=lambda r: (r[0], r[1]))
    return [(b["et"], b["r_km"] + b["v_km_s"]) for _, _, b in rows]


@pytest.mark.parametrize("name", ["coast", "orbit_raise", "tracked"])
def test_oem_has_the_standard_structure(request, name):
    run = request.getfixturevalue(name)
    _, segments = parse_oem((run.path / "run.oem").read_text(encoding="ascii"))
    previous_stop = -np.inf
    for seg in segments:
        m = seg.meta
        assert m["REF_FRAME"] == "ICRF" and m["TIME_SYSTEM"] == "UTC"
        assert m["CENTER_NAME"] == run.summary["final"]["center"].upper()
        assert m["OBJECT_NAME"] == run.summary["final"]["vehicle"]
        ets = [to_et(e, "UTC") for e in seg.epochs]
        assert np.all(np.diff(ets) > 0)  # increasing within a segment
        assert to_et(m["START_TIME"], "UTC") == ets[0] and to_et(m["STOP_TIME"], "UTC") == ets[-1]
        assert ets[0] >= previous_stop
        previous_stop = ets[-1]


@pytest.mark.parametrize("name", ["coast", "orbit_raise", "tracked"])
def test_oem_states_are_the_recorded_states(request, name):
    run = request.getfixturevalue(name)
    _, segments = parse_oem((run.path / "run.oem").read_text(encoding="ascii"))
    written = [(to_et(e, "UTC"), s) for seg in segments for e, s in zip(seg.epochs, seg.states, strict=True)]
    recorded = states(run)
    distinct = [recorded[0]] + [b for a, b in zip(recorded, recorded[1:], strict=False) if b != a]
    assert len(written) == len(distinct)
    for (t_w, s_w), (t_r, s_r) in zip(written, distinct, strict=True):
        assert t_w == pytest.approx(t_r, abs=2e-6)  # microsecond epochs
        assert s_w[:3] == pytest.approx(s_r[:3], abs=6e-7) and s_w[3:] == pytest.approx(s_r[3:], abs=6e-10)


def test_a_maneuver_starts_a_new_segment_with_the_dv(orbit_raise):
    _, segments = parse_oem((orbit_raise.path / "run.oem").read_text(encoding="ascii"))
    assert len(segments) == 2
    burn = orbit_raise.event("raise")
    before, after = segments
    assert before.meta["STOP_TIME"] == after.meta["START_TIME"]
    assert to_et(after.meta["START_TIME"], "UTC") == pytest.approx(burn["et"], abs=1e-6)
    assert before.states[-1][:3] == after.states[0][:3]
    dv = np.array(after.states[0][3:]) - np.array(before.states[-1][3:])
    assert dv == pytest.approx(np.array(burn["dv_km_s"]), abs=2e-9)


def test_covariance_sections_hold_the_knowledge_covariance(tracked):
    _, segments = parse_oem((tracked.path / "run.oem").read_text(encoding="ascii"))
    blocks = [c for seg in segments for c in seg.covariances]
    with open(tracked.path / "run.mcap", "rb") as f:
        records = [json.loads(m.data) for _, c, m in make_reader(f).iter_messages()
                   if c.topic == "/covariance/probe"]
    last_at = {round(r["et"], 6): np.array(r["P"]) for r in sorted(records, key=lambda r: r["et"])}
    assert len(blocks) == len(last_at) > 10
    for epoch, frame, p in blocks:
        assert frame == "ICRF"
        key = min(last_at, key=lambda k: abs(k - to_et(epoch, "UTC")))
        assert abs(key - to_et(epoch, "UTC")) < 2e-6  # epochs print to the microsecond
        assert p == pytest.approx(last_at[key], rel=1e-9, abs=1e-15)
        assert np.min(np.linalg.eigvalsh(p)) > 0
    for seg in segments:  # each covariance lies in its segment's span
        for epoch, _, _ in seg.covariances:
            assert seg.meta["START_TIME"] <= epoch <= seg.meta["STOP_TIME"]


def test_export_command_writes_tdb_on_request(orbit_raise, tmp_path):
    r = mis("export", str(orbit_raise.path), "--format", "oem", "--time-system", "TDB")
    assert r.returncode == 0, r.stderr
    _, segments = parse_oem(r.stdout)
    assert {s.meta["TIME_SYSTEM"] for s in segments} == {"TDB"}
    first = orbit_raise.summary["events"][0]
    assert to_et(segments[0].epochs[0], "TDB") == pytest.approx(first["et"], abs=1e-6)
    r = mis("export", str(SCENARIOS / "two_body.mis"), "--format", "oem")
    assert r.returncode == 2 and "run it first" in r.stderr
    r = mis("export", str(tmp_path), "--format", "oem")
    assert r.returncode == 1 and "no summary.json" in r.stderr
