"""RAE-B Monte Carlo samples (scenarios/raeb/raeb_montecarlo.mis) through the executor: the same
samples bit for bit whatever runs them (this process, a forked pool, a spawned pool), and a
regression test of the samples against those of the code before the throughput work of issue 17
(tests/data/raeb_montecarlo_reference.json, written by `python tests/montecarlo/test_raeb_samples.py`
with the code of that time: every number of samples 0-3, within a relative 1e-8)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

from mis.interpreter.frontend.session import check_file
from mis.interpreter.montecarlo import executor
from mis.interpreter.montecarlo.executor import run_samples
from mis.interpreter.montecarlo.sample import initialize, job_of, sample
from mis.interpreter.montecarlo.statistics import montecarlo_summary

pytestmark = pytest.mark.slow  # a zero iterate and a few dozen samples: not in the quick set

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "raeb" / "raeb_montecarlo.mis"
REFERENCE = ROOT / "tests" / "data" / "raeb_montecarlo_reference.json"
N = 6


def _job():
    s = check_file(SCENARIO).loaded.scenario
    return job_of(s, s.montecarlo.seed)


def numbers(x, path: str = "") -> dict[str, float]:
    """Every number of a sample's result by its path (events by name)."""
    if isinstance(x, dict):
        out: dict[str, float] = {}
        for k, v in x.items():
            out.update(numbers(v, f"{path}.{k}"))
        return out
    if isinstance(x, list):
        out = {}
        for i, v in enumerate(x):
            key = v.get("name", i) if isinstance(v, dict) else i
            out.update(numbers(v, f"{path}[{key}]"))
        return out
    if isinstance(x, bool) or not isinstance(x, int | float):
        return {}
    return {path: float(x)}


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return run_samples(sample, _job(), N, out, workers=1, initializer=initialize)


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_two_workers_give_the_samples_and_statistics_of_one_bit_for_bit(serial, tmp_path, monkeypatch,
                                                                       method):
    if method == "fork" and not sys.platform.startswith("linux"):
        pytest.skip("fork pools are used on Linux only")
    monkeypatch.setattr(executor, "start_method", lambda: method)
    pooled = run_samples(sample, _job(), N, tmp_path, workers=2, initializer=initialize)
    assert all(r["status"] == "ok" for r in serial.results)
    assert json.dumps(pooled.results, sort_keys=True) == json.dumps(serial.results, sort_keys=True)
    a, b = (json.dumps(montecarlo_summary(r.results, r.seed, []), sort_keys=True) for r in (serial, pooled))
    assert a == b


def test_samples_match_the_reference_of_the_code_before_the_throughput_work(serial):
    """Regression: every number of samples 0-3 within a relative 1e-8 (or 1e-9 absolute) of the
    stored ones; the same set of numbers."""
    reference = json.loads(REFERENCE.read_text())
    for result in serial.results[:len(reference)]:
        want, got = reference[str(result["index"])], numbers(result)
        assert set(got) == set(want), set(got) ^ set(want)
        bad = {k: (got[k], v) for k, v in want.items()
               if not math.isclose(got[k], v, rel_tol=1e-8, abs_tol=1e-9)}
        assert not bad, f"sample {result['index']}: {len(bad)} numbers moved, e.g. {list(bad.items())[:5]}"


if __name__ == "__main__":  # writes the reference with the code checked out now
    job = _job()
    initialize(job)
    REFERENCE.write_text(json.dumps({str(i): numbers(sample(job, i)) for i in range(4)}, indent=0) + "\n")
