"""The TDM writer (interpreter/output/tdm.py) read back by mis's KVN reader (stdlib/tdm.py, written
from CCSDS 503.0-B-2, not from the writer) and by ccsds-ndm-py's reader with its validation: on records
given here, and end to end on the OUT/tracking.tdm of a simulate run, whose values must be the
observations the run's /residual records carry (residual = observed - predicted)."""

from __future__ import annotations

import ccsds_ndm
import pytest

from mis.interpreter.output.tdm import tdm_message
from mis.stdlib.tdm import read_tdm
from mis.stdlib.timescales import to_et

T0 = to_et("2026-02-28T17:00:00")
RECORDS = [
    {"et": T0 + 600.0 * i, "kind": kind, "site": site, "observed": value + 0.5 * i}
    for i in range(4)
    for kind, site, value in (("range", "goldstone", 41234.56789012), ("range_rate", "goldstone", 3.2101234567),
                              ("range_rate", "madrid", -1.5), ("star_planet_angle", "camera", 0.3))
] + [{"et": T0, "kind": "range", "site": "goldstone", "observed": 900.0, "vehicle": "probe_1"}]


def parse_tdm(text: str) -> tuple[dict[str, str], list[tuple[dict[str, str], list[tuple[str, str, float]]]]]:
    """Header; segments of metadata and data lines (`KEYWORD = epoch value`), by the product's
    reader (stdlib/tdm.py, written from CCSDS 503.0-B-2)."""
    message = read_tdm(text)
    assert message.version in ("1.0", "2.0")
    return message.header, [(seg.meta, [(d.keyword, d.epoch, d.value) for d in seg.data])
                            for seg in message.segments]


def test_tdm_round_trips_per_station_with_range_and_doppler():
    text = tdm_message(RECORDS, "probe", scenario="tracked coast").to_str("kvn")
    header, segments = parse_tdm(text)
    assert header["ORIGINATOR"] == "MIS" and "CREATION_DATE" in header
    by_participants = {(m["PARTICIPANT_1"], m["PARTICIPANT_2"]): (m, d) for m, d in segments}
    assert set(by_participants) == {("goldstone", "probe"), ("madrid", "probe"), ("goldstone", "probe_1")}
    meta, data = by_participants[("goldstone", "probe")]
    assert meta["DATA_TYPES"] == "RANGE,DOPPLER_INSTANTANEOUS" and meta["RANGE_UNITS"] == "km"
    assert meta["TIME_SYSTEM"] == "UTC" and meta["MODE"] == "SEQUENTIAL" and meta["PATH"] == "1,2,1"
    expected = [("RANGE" if r["kind"] == "range" else "DOPPLER_INSTANTANEOUS", r["et"], r["observed"])
                for r in RECORDS if r["site"] == "goldstone" and "vehicle" not in r]
    assert [(k, to_et(e, "UTC"), v) for k, e, v in data] == [
        (k, pytest.approx(t, abs=1e-6), v) for k, t, v in expected]  # values at full precision
    assert to_et(meta["START_TIME"], "UTC") == pytest.approx(T0, abs=1e-6)
    assert all(m["DATA_TYPES"] != "" for m, _ in segments)  # the camera's angle has no TDM keyword


def test_ccsds_ndm_reads_and_validates_the_tdm():
    text = tdm_message(RECORDS, "probe").to_str("kvn")
    message = ccsds_ndm.Tdm.from_str(text)
    assert message.validate() is None
    ours = parse_tdm(text)[1]
    for seg, (meta, data) in zip(message.body.segments, ours, strict=True):
        assert seg.metadata.participant_1 == meta["PARTICIPANT_1"]
        assert [(o.keyword, o.value) for o in seg.data.observations] == [(k, v) for k, _, v in data]


def test_a_simulate_run_writes_its_tracking_data_as_a_tdm(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    from mis.interpreter.output.run_data import load

    scenario = Path(__file__).resolve().parents[2] / "scenarios" / "tutorial" / "06_simulate.mis"
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "mis.interpreter.cli", "run", str(scenario), "--mode", "simulate",
                        "--seed", "2", "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"
    text = (out / "tracking.tdm").read_text(encoding="ascii")
    _, segments = parse_tdm(text)
    written = sorted(value for _, data in segments for _, _, value in data)
    residuals = [rec for recs in load(out).residuals.values() for rec in recs]
    assert residuals and all("observed" in rec for rec in residuals)
    expected = sorted(rec["observed"] for rec in residuals if rec["kind"] in ("range", "range_rate"))
    assert len(written) == len(expected) > 10
    assert written == pytest.approx(expected, rel=1e-12)
    ccsds_ndm.Tdm.from_str(text).validate()
