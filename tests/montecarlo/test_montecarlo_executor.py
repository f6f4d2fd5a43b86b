"""The Monte Carlo executor (interpreter/montecarlo/executor.py) against its promises: results depend only on
(seed, index), whatever runs them (this process, a process pool, a Dask cluster); finished samples survive
interruptions, dead workers and a killed run, and a resume ends where an uninterrupted run ends; a failed or
raising sample is a recorded result; bad input fails early and writes nothing.

The toy samples below are module-level so that spawned pool processes can import them by name."""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import duckdb
import numpy as np
import pytest

from mis.interpreter.montecarlo import executor
from mis.interpreter.montecarlo.executor import (
    STORE_NAME,
    Job,
    MonteCarloError,
    MonteCarloInterrupted,
    read_store,
    run_samples,
    sample_rng,
)

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

N = 120
JOB = Job(seed=20260310, scenario={"mission": "toy"}, mode="simulate", options={"p_fail": 0.1})


def toy_sample(job: Job, index: int) -> dict:
    """Draws only from its (seed, index) stream; fails deliberately with probability p_fail, raises for
    every 17th index, and returns numpy values (the executor makes them JSON)."""
    rng = sample_rng(job, index)
    dv = rng.normal(0.0, [2.0, 1.0, 0.5])
    b = rng.multivariate_normal([4000.0, -1500.0], [[100.0, 30.0], [30.0, 25.0]])
    if index % 17 == 5:
        raise ArithmeticError(f"toy: singular guidance matrix in sample {index}")
    if rng.uniform() < job.options["p_fail"]:
        return {"index": index, "status": "failed", "reason": "toy: impact before mc2"}
    return {"index": index, "status": "ok", "reason": None,
            "events": {"mc1": {"kind": "midcourse", "dv_m_s": np.linalg.norm(dv),
                               "fuel_kg": 0.1 * np.linalg.norm(dv),
                               "bplane": {"bdt_km": b[0], "bdr_km": b[1]}}},
            "draws": dv, "nan_is_null": float("nan")}


def interrupting_sample(job: Job, index: int) -> dict:
    """Ctrl-C while sample `stop_at` runs (KeyboardInterrupt raised inside the sample)."""
    if index == int(os.environ.get("MIS_TEST_STOP_AT", "-1")):
        raise KeyboardInterrupt
    return toy_sample(job, index)


def dying_sample(job: Job, index: int) -> dict:
    """A worker process killed while it runs sample `stop_at` (out of memory, a crash in compiled code)."""
    if index == int(os.environ.get("MIS_TEST_STOP_AT", "-1")):
        os._exit(9)
    return toy_sample(job, index)


def record_initialisation(job: Job) -> None:
    with open(Path(job.options["log_dir"]) / f"{os.getpid()}-{time.perf_counter_ns()}", "w"):
        pass


def initialised_here(job: Job, index: int) -> dict:
    pids = {p.name.split("-")[0] for p in Path(job.options["log_dir"]).iterdir()}
    return {"index": index, "status": "ok", "reason": None, "initialised": str(os.getpid()) in pids,
            "pid": os.getpid()}


PREPARED: dict[str, int] = {}  # what prepare_state made, in the process that ran it first


def prepare_state(job: Job) -> None:
    PREPARED.setdefault(job.options["marker"], os.getpid())


def inherited_state(job: Job, index: int) -> dict:
    return {"index": index, "status": "ok", "reason": None, "pid": os.getpid(),
            "prepared_in": PREPARED[job.options["marker"]]}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> list[dict]:
    """The uninterrupted run in this process: what every other way of running must reproduce."""
    run = run_samples(toy_sample, JOB, N, tmp_path_factory.mktemp("reference"), workers=1)
    assert run.ran == N and run.reused == 0
    return run.results


@pytest.fixture(scope="module")
def dask_cluster():
    """A LocalCluster of two in-process workers (processes=False: it starts in a fraction of a second).
    Its INFO logs are silenced (silence_logs) and the dashboard is off (dashboard_address=None), so nothing
    but errors reaches the output; distributed emits no warnings in this configuration."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster:
        yield cluster


def test_results_depend_only_on_seed_and_index(reference, tmp_path):
    for i in (0, 3, 77):
        text = json.dumps(toy_sample(JOB, i), default=np.ndarray.tolist)
        assert reference[i] == json.loads(text.replace("NaN", "null"))
    assert [r["index"] for r in reference] == list(range(N))
    other = run_samples(toy_sample, Job(seed=JOB.seed + 1, scenario=JOB.scenario, options=JOB.options), 3,
                        tmp_path, workers=1)
    assert other.results[0]["draws"] != reference[0]["draws"]


def test_two_pool_workers_give_the_results_of_one(reference, tmp_path):
    run = run_samples(toy_sample, JOB, N, tmp_path, workers=2)
    assert run.results == reference


def test_dask_cluster_gives_the_results_of_one_worker(reference, dask_cluster, tmp_path):
    run = run_samples(toy_sample, JOB, N, tmp_path, scheduler=dask_cluster.scheduler_address)
    assert run.results == reference
    _, stored = read_store(tmp_path)
    assert stored == reference


def test_failed_and_raising_samples_are_recorded_and_the_others_go_on(reference):
    failed = {r["index"]: r["reason"] for r in reference if r["status"] == "failed"}
    raising = {i for i in range(N) if i % 17 == 5}
    assert raising <= failed.keys()
    for i in raising:
        assert failed[i] == f"ArithmeticError: toy: singular guidance matrix in sample {i}"
    assert "toy: impact before mc2" in failed.values()
    assert sum(r["status"] == "ok" for r in reference) > N // 2
    assert all(r["reason"] is None for r in reference if r["status"] == "ok")


def test_numpy_values_are_stored_as_json_and_nan_as_null(reference):
    ok = next(r for r in reference if r["status"] == "ok")
    assert isinstance(ok["draws"], list) and len(ok["draws"]) == 3
    assert isinstance(ok["events"]["mc1"]["dv_m_s"], float)
    assert ok["nan_is_null"] is None


def test_store_is_a_duckdb_file_with_one_row_per_sample(reference, tmp_path):
    run_samples(toy_sample, JOB, N, tmp_path, workers=1)
    con = duckdb.connect(str(tmp_path / STORE_NAME), read_only=True)
    try:
        counts = dict(con.execute("SELECT status, count(*) FROM samples GROUP BY status").fetchall())
        assert counts == {"ok": sum(r["status"] == "ok" for r in reference),
                          "failed": sum(r["status"] == "failed" for r in reference)}
        tb = con.execute("SELECT traceback FROM samples WHERE sample_index = 5").fetchone()[0]
        assert "ArithmeticError" in tb and "toy_sample" in tb
        dv = con.execute("SELECT json_extract(result, '$.events.mc1.dv_m_s')::DOUBLE FROM samples "
                         "WHERE status = 'ok' ORDER BY sample_index LIMIT 1").fetchone()[0]
        assert dv == next(r for r in reference if r["status"] == "ok")["events"]["mc1"]["dv_m_s"]
        meta = dict(con.execute("SELECT key, value FROM meta").fetchall())
        assert meta["fingerprint"] == JOB.fingerprint and meta["seed"] == str(JOB.seed)
        assert Job.from_json(json.loads(meta["job"])) == JOB
    finally:
        con.close()


def test_interrupted_run_saves_what_finished_and_resume_equals_the_uninterrupted_run(reference, tmp_path,
                                                                                      monkeypatch):
    monkeypatch.setenv("MIS_TEST_STOP_AT", "40")
    with pytest.raises(MonteCarloInterrupted, match="40 of 120 samples are saved.*resume") as info:
        run_samples(interrupting_sample, JOB, N, tmp_path, workers=1)
    assert info.value.saved == 40
    _, saved = read_store(tmp_path)
    assert [r["index"] for r in saved] == list(range(40)) and saved == reference[:40]
    resumed = run_samples(toy_sample, JOB, N, tmp_path, workers=1, resume=True)
    assert (resumed.ran, resumed.reused) == (N - 40, 40)
    assert resumed.results == reference


def test_interrupt_in_a_pool_worker_keeps_the_finished_samples(reference, tmp_path, monkeypatch):
    monkeypatch.setenv("MIS_TEST_STOP_AT", "60")
    with pytest.raises(MonteCarloInterrupted) as info:
        run_samples(interrupting_sample, JOB, N, tmp_path, workers=2)
    _, saved = read_store(tmp_path)
    assert info.value.saved == len(saved) >= 4 and 60 not in {r["index"] for r in saved}
    assert saved == [reference[r["index"]] for r in saved]
    assert run_samples(toy_sample, JOB, N, tmp_path, workers=2, resume=True).results == reference


def test_killed_worker_keeps_the_finished_samples_and_resume_completes(reference, tmp_path, monkeypatch):
    monkeypatch.setenv("MIS_TEST_STOP_AT", "50")
    with pytest.raises(MonteCarloError, match="worker process died.*saved.*resume"):
        run_samples(dying_sample, JOB, N, tmp_path, workers=2)
    _, saved = read_store(tmp_path)
    assert len(saved) >= 4 and saved == [reference[r["index"]] for r in saved]
    assert run_samples(toy_sample, JOB, N, tmp_path, workers=2, resume=True).results == reference


KILLED_RUN = """
import os, sys, time
sys.path.insert(0, {here!r})
import test_montecarlo_executor as t
from mis.interpreter.montecarlo.executor import run_samples

def hanging_sample(job, index):
    if index == 300:
        open({marker!r}, "w").close()
        time.sleep(600)
    return t.toy_sample(job, index)

run_samples(hanging_sample, t.JOB, 400, {out!r}, workers=1)
"""


def test_killed_run_keeps_the_saved_samples_and_resume_completes(tmp_path):
    """The whole run killed (SIGKILL, no clean-up) while sample 300 runs: every committed chunk survives."""
    marker, out = tmp_path / "at-300", tmp_path / "out"
    script = KILLED_RUN.format(here=str(Path(__file__).parent), marker=str(marker), out=str(out))
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 60
        while not marker.exists():
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    _, saved = read_store(out)
    indices = [r["index"] for r in saved]
    assert 0 < len(saved) <= 300 and indices == list(range(len(saved)))
    resumed = run_samples(toy_sample, JOB, 400, out, workers=1, resume=True)
    assert resumed.reused == len(saved)
    assert resumed.results == run_samples(toy_sample, JOB, 400, tmp_path / "uninterrupted", workers=1).results


def test_resume_extends_a_run_to_more_samples(reference, tmp_path):
    run_samples(toy_sample, JOB, 50, tmp_path, workers=1)
    more = run_samples(toy_sample, JOB, N, tmp_path, workers=1, resume=True)
    assert (more.reused, more.ran) == (50, N - 50) and more.results == reference


def test_resume_of_another_job_is_refused(tmp_path):
    run_samples(toy_sample, JOB, 5, tmp_path, workers=1)
    other = Job(seed=JOB.seed + 1, scenario=JOB.scenario, options=JOB.options)
    with pytest.raises(MonteCarloError, match="another job"):
        run_samples(toy_sample, other, 5, tmp_path, workers=1, resume=True)
    assert run_samples(toy_sample, other, 5, tmp_path, workers=1).reused == 0  # a fresh run replaces it


@pytest.mark.parametrize("count", [0, -3, 2.5, True])
def test_non_positive_sample_count_is_an_error_and_writes_nothing(count, tmp_path):
    with pytest.raises(MonteCarloError, match="number of samples must be a positive integer"):
        run_samples(toy_sample, JOB, count, tmp_path / "out", workers=1)
    assert not (tmp_path / "out").exists()


def test_unreachable_scheduler_fails_fast_with_a_clear_message_and_writes_nothing(tmp_path):
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    t0 = time.monotonic()
    with pytest.raises(MonteCarloError, match=f"cannot reach the Dask scheduler at {address}"):
        run_samples(toy_sample, JOB, N, tmp_path / "out", scheduler=address)
    assert time.monotonic() - t0 < 6
    assert not (tmp_path / "out").exists()


def test_malformed_scheduler_address_is_a_clear_error(tmp_path):
    with pytest.raises(MonteCarloError, match="cannot reach the Dask scheduler at nowhere"):
        run_samples(toy_sample, JOB, N, tmp_path / "out", scheduler="nowhere")
    assert not (tmp_path / "out").exists()


def test_initializer_runs_once_in_each_pool_process_before_its_samples(tmp_path):
    log = tmp_path / "log"
    log.mkdir()
    job = Job(seed=1, options={"log_dir": str(log)})
    run = run_samples(initialised_here, job, 200, tmp_path / "out", workers=2,
                      initializer=record_initialisation)
    assert all(r["initialised"] for r in run.results)
    pids = [p.name.split("-")[0] for p in log.iterdir() if p.name.split("-")[0] != str(os.getpid())]
    assert len(pids) == len(set(pids)) == 2  # once in each worker (and, for a forked pool, once here)
    assert len({r["pid"] for r in run.results}) == 2


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_a_pool_started_either_way_gives_the_results_of_one_worker(reference, tmp_path, monkeypatch, method):
    if method == "fork" and not sys.platform.startswith("linux"):
        pytest.skip("fork pools are used on Linux only")
    monkeypatch.setattr(executor, "start_method", lambda: method)
    assert run_samples(toy_sample, JOB, N, tmp_path, workers=2).results == reference


def test_a_forked_pool_inherits_what_the_initializer_prepared_here(tmp_path, monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("fork pools are used on Linux only")
    monkeypatch.setattr(executor, "start_method", lambda: "fork")  # this test process may run Dask's threads
    job = Job(seed=1, options={"marker": "warm"})
    run = run_samples(inherited_state, job, 8, tmp_path, workers=2, initializer=prepare_state)
    assert {r["prepared_in"] for r in run.results} == {os.getpid()}
    assert len({r["pid"] for r in run.results} - {os.getpid()}) >= 1


def test_initializer_runs_once_on_each_dask_worker(dask_cluster, tmp_path):
    log = tmp_path / "log"
    log.mkdir()
    job = Job(seed=1, options={"log_dir": str(log)})
    run = run_samples(initialised_here, job, 20, tmp_path / "out", scheduler=dask_cluster.scheduler_address,
                      initializer=record_initialisation)
    assert all(r["initialised"] for r in run.results)
    assert len(list(log.iterdir())) == len(dask_cluster.workers) == 2


def test_pools_are_spawned_while_another_thread_runs():
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert executor.start_method() == "spawn"
    finally:
        stop.set()
        other.join()


def failing_initializer(job: Job) -> None:
    raise OSError("toy: the compiled propagator cannot be loaded")


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_initializer_is_a_clear_error(tmp_path, monkeypatch, workers):
    if sys.platform.startswith("linux"):
        monkeypatch.setattr(executor, "start_method", lambda: "fork")
    with pytest.raises(MonteCarloError, match="initializer failed: OSError: toy: the compiled propagator"):
        run_samples(toy_sample, JOB, 10, tmp_path, workers=workers, initializer=failing_initializer)


def test_job_must_be_json_serialisable_with_a_non_negative_seed():
    with pytest.raises(MonteCarloError, match="JSON-serialisable"):
        Job(seed=1, scenario={"x": object()})
    with pytest.raises(MonteCarloError, match="non-negative integer"):
        Job(seed=-1)
    assert Job(seed=3, scenario={"a": 1}) == Job(seed=3, scenario={"a": 1})
    assert len({Job(seed=3, scenario={"a": 1}), Job(seed=3, scenario={"a": 1}), Job(seed=4)}) == 2


def test_progress_bar_runs_when_forced_on(reference, tmp_path, capfd):
    assert run_samples(toy_sample, JOB, N, tmp_path, workers=1, progress=True).results == reference


def malformed_sample(job: Job, index: int) -> object:
    return [None, {"index": index, "status": "maybe"}, {"index": index + 1}, {"index": index, "x": object()},
            {"index": index, "status": "failed"}, {"index": index, "x": np.float32(0.5)}][index]


def test_malformed_sample_results_become_failed_results_with_reasons(tmp_path):
    reasons = [r["reason"] for r in run_samples(malformed_sample, JOB, 6, tmp_path, workers=1).results]
    assert reasons[0] == "the sample returned NoneType, not a dict"
    assert reasons[1] == "the sample returned status 'maybe', not 'ok' or 'failed'"
    assert reasons[2] == "sample 2 returned index 3"
    assert reasons[3].startswith("the sample's result is not JSON-serialisable")
    assert reasons[4] == "no reason given"
    assert reasons[5] is None


def test_short_samples_go_out_in_chunks_of_about_a_quarter_second_of_work():
    from mis.interpreter.montecarlo.executor import CHUNK_SECONDS, _Chunker

    chunker = _Chunker(list(range(100_000)), slots=4)
    assert chunker.take() == [0]  # no sample time known yet: one by one
    chunker.observe([(0, "ok", None, "{}", 1e-3, None)])  # 1 ms a sample
    assert len(chunker.take()) == round(CHUNK_SECONDS / 1e-3)
    tail = _Chunker(list(range(20)), slots=4)
    tail.observe([(0, "ok", None, "{}", 1e-6, None)])
    assert len(tail.take()) == 3  # never more than a share of what is left: ceil(20 / 8)
