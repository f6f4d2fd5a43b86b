"""run.oem read back by two independent readers: the `oem` package (MIT, with its own Hermite
interpolation driven by the file's INTERPOLATION keywords) and ccsds-ndm-py's reader. The
truths: the run's own MCAP state records, moved to the Moon with CSPICE (spiceypy) reading
the DE421 kernel, and a run of the same orbit recorded four times as densely (for the
interpolation the OEM recommends)."""

from __future__ import annotations

import json
from importlib.resources import as_file, files
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from output_support import mis

oem = pytest.importorskip("oem", reason="the `oem` package is the independent OEM reader (test extra)")
spice = pytest.importorskip("spiceypy", reason="CSPICE (spiceypy) gives the Moon's state (test extra)")
import ccsds_ndm  # noqa: E402
from astropy.time import Time  # noqa: E402

from mis.stdlib.timescales import to_et  # noqa: E402

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

LUNAR = '''mission "Lunar orbit OEM" {{
  epoch 2026-03-01T00:00:00 UTC
  propagator nbody {{ center Moon; bodies [Moon, Earth, Sun]; rtol 1e-12; atol 1e-12 }}
}}
spacecraft orbiter {{ mass 500 kg }}
initial lo at T0 {{
  state keplerian ICRF Moon {{ a 2000 km; e 0.05; i 80 deg; raan 30 deg; argp 10 deg; nu 0 deg }}
}}
output {{ state_step {step}; oem {{ center Moon }} }}
terminate at T0 + 6 h
'''


def run_lunar(folder: Path, step: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "s.mis").write_text(LUNAR.format(step=step))
    r = mis("run", str(folder / "s.mis"), "--out", str(folder))  # no --oem: the output block asks for it
    assert r.returncode == 0, r.stderr
    return folder


@pytest.fixture(scope="module")
def lunar(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("lunar_oem")
    return run_lunar(root / "coarse", "10 min"), run_lunar(root / "fine", "2.5 min")


@pytest.fixture(scope="module")
def de421():
    with as_file(files("skyfield_data").joinpath("data/de421.bsp")) as path:
        spice.furnsh(str(path))
        yield
        spice.unload(str(path))


def mcap_states(folder: Path) -> list[dict]:
    with open(folder / "run.mcap", "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/state/orbiter"])]


def test_oem_package_reads_the_moon_centred_oem(lunar, de421):
    coarse, _ = lunar
    ephemeris = oem.OrbitEphemerisMessage.open(str(coarse / "run.oem"))
    (segment,) = list(ephemeris)
    meta = segment.metadata
    assert meta["CENTER_NAME"] == "MOON" and meta["REF_FRAME"] == "ICRF" and meta["TIME_SYSTEM"] == "UTC"
    assert meta["INTERPOLATION"] == "HERMITE" and int(meta["INTERPOLATION_DEGREE"]) == 7
    records = mcap_states(coarse)
    assert len(list(segment.states)) == len(records) and records[0]["center"] == "Earth"
    for state, rec in zip(segment.states, records, strict=True):
        assert to_et(state.epoch.utc.isot, "UTC") == pytest.approx(rec["et"], abs=2e-6)
        moon, _ = spice.spkez(301, rec["et"], "J2000", "NONE", 399)  # the Moon from the Earth
        truth = np.array(rec["r_km"] + rec["v_km_s"]) - np.asarray(moon)
        assert np.asarray(state.position) == pytest.approx(truth[:3], abs=1e-6)
        assert np.asarray(state.velocity) == pytest.approx(truth[3:], abs=1e-9)


def test_the_recommended_interpolation_meets_the_dense_run(lunar):
    coarse, fine = lunar
    ephemeris = oem.OrbitEphemerisMessage.open(str(coarse / "run.oem"))  # Hermite, degree 7, from the file
    dense = oem.OrbitEphemerisMessage.open(str(fine / "run.oem"))
    worst = 0.0
    for state in list(dense.states)[1:-1]:
        if state.epoch in ephemeris:
            worst = max(worst, float(np.linalg.norm(ephemeris(state.epoch).position - state.position)))
    assert 0.0 < worst < 2e-3  # km: 10-min records of a 2.2 h lunar orbit interpolate to 1.3 m (measured)


def test_ccsds_ndm_reads_and_validates_the_oem(lunar):
    coarse, _ = lunar
    message = ccsds_ndm.Oem.from_file(str(coarse / "run.oem"))
    assert message.validate() is None
    (segment,) = message.segments
    assert segment.metadata.center_name == "MOON" and segment.metadata.interpolation_degree == 7
    ours = oem.OrbitEphemerisMessage.open(str(coarse / "run.oem"))
    states = np.array([list(s.position) + list(s.velocity) for s in ours.states])
    assert segment.data.state_vector_numpy[:, :6] == pytest.approx(states, rel=0, abs=1e-12)
    assert Time(segment.metadata.start_time, scale="utc") == list(ours.states)[0].epoch
