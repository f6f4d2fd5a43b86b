"""Monte Carlo executor: N independent samples of a pure function, in parallel, streamed to disk.

The contract
------------
``sample(job, index) -> dict`` is a module-level (so picklable) function of a :class:`Job` (what every sample
of the run shares: the scenario's JSON form, the seed, the mode, options) and the sample's index
0 … N-1. It returns a JSON-serialisable dict with at least ``index``, ``status`` (``"ok"`` or ``"failed"``)
and ``reason`` (None, or why the sample failed: "targeting did not converge at mc1"), plus the sample's
per-event numbers (see statistics.py for the shape it reads). An exception inside ``sample`` becomes a
failed result with the exception's message; it never stops the run.

Reproducibility: every random number of sample ``index`` comes from ``sample_rng(job, index)``, that is
``numpy.random.default_rng([job.seed, index])``: a SeedSequence made from both integers, so each sample
has its own stream, independent of the others and of which worker ran it, when, and in which order. A run
with 1 worker, K workers, a Dask cluster, or interrupted and resumed, gives the same results, bit for
bit. (This holds only if ``sample`` draws from nothing else: no global numpy state, no time, no pid.)

Where it runs
-------------
- ``workers=1``: in this process, no pool (the baseline of the benchmarks, and easy to debug).
- ``workers=K`` (default: the CPUs this process may use): a pool of K processes, started once per run
  (``start_method``: forked on Linux after ``initializer`` has run in this process, so each worker
  starts warm; spawned elsewhere). Indices go out in
  chunks sized to about ``CHUNK_SECONDS`` of work (measured as samples finish), so samples of a few
  microseconds are not dominated by inter-process traffic while long samples still go one by one.
- ``scheduler=ADDRESS``: a Dask distributed cluster, in chunks sized the same way. The job is scattered
  to the workers once. An unreachable scheduler, or one without workers, is an error after
  ``connect_timeout_s``, raised before anything is written.

``initializer(job)``, when given, runs once in each worker before its first sample (the pool's
initializer; a Dask worker plugin; in this process for ``workers=1``; for a forked pool also once in
this process before the workers start, so that they inherit its result): it is where compiled
propagators are loaded or JIT-warmed. What it prepares must live in the caller's own per-process
cache (for example a ``functools.lru_cache`` on a function of the job: a Job hashes by its
fingerprint).

On disk: ``OUT/samples.duckdb``
-------------------------------
One embedded DuckDB file, with tables

- ``samples(sample_index BIGINT PRIMARY KEY, status VARCHAR, reason VARCHAR, result VARCHAR,
  elapsed_s DOUBLE, traceback VARCHAR)``: one row per finished sample; ``result`` is the sample's dict as
  strict JSON (non-finite floats are written as null), ``elapsed_s`` its wall time on its worker,
  ``traceback`` where a sample that raised did so;
- ``meta(key VARCHAR PRIMARY KEY, value VARCHAR)``: ``format``, ``fingerprint`` (SHA-256 of the job's
  canonical JSON), ``seed``, ``job`` (the job's JSON), ``created_utc``.

Why DuckDB rather than Parquet parts: a single file per run; every chunk is a committed transaction, so a
sample counts as saved only once its commit returns and a crash part-way through a write rolls back on
reopening (the write-ahead log); the primary key makes a resumed write idempotent; the nested per-event
results, whose shape varies between samples and events, sit in a JSON column that SQL can still query
(``duckdb OUT/samples.duckdb "select status, count(*) from samples group by 1"``, ``json_extract``); one
``COPY samples TO 'x.parquet'`` exports Parquet if a tool wants it. Parquet parts would need one file per
chunk (hundreds of small files), a write-then-rename for atomicity, a fixed schema, and pyarrow.

What survives what: a sample is saved when the chunk it belongs to comes back to this process, at most
``CHUNK_SECONDS`` of work after it finished. On Ctrl-C (or a sample raising KeyboardInterrupt) the
samples in flight are allowed to finish and are saved, then :class:`MonteCarloInterrupted` is raised. A
killed worker process or a lost Dask worker stops the run with :class:`MonteCarloError`; a killed or
crashed parent loses at most the chunks in flight. In all cases ``resume=True`` runs only the missing
indices and ends with the same results as an uninterrupted run. A fresh run (``resume=False``) replaces
an existing store.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import signal
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np

STORE_NAME = "samples.duckdb"
STORE_FORMAT = "mis-montecarlo-samples/1"
CHUNK_SECONDS = 0.25  # the work a chunk carries, once the sample time is known
MAX_CHUNK = 1000

SampleFn = Callable[["Job", int], Mapping[str, Any]]
Initializer = Callable[["Job"], None]
# (sample_index, status, reason, result JSON, elapsed_s, traceback): one row of the samples table
Row = tuple[int, str, str | None, str, float, str | None]


class MonteCarloError(Exception):
    """A Monte Carlo run that cannot start or go on; the message says why and what was kept."""


class MonteCarloInterrupted(MonteCarloError):
    """Ctrl-C (or a sample raising KeyboardInterrupt): the finished samples are saved."""

    def __init__(self, message: str, saved: int, samples: int):
        super().__init__(message)
        self.saved, self.samples = saved, samples


@dataclass(frozen=True, eq=False)
class Job:
    """What every sample of a run shares: picklable, and JSON-serialisable so that it has a fingerprint
    (stored with the samples; a resume checks it). Treat it as immutable."""

    seed: int
    scenario: Any = None  # the scenario's JSON form (mis export --format json)
    mode: str = "simulate"
    options: Mapping[str, Any] = field(default_factory=dict)
    fingerprint: str = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or self.seed < 0:
            raise MonteCarloError(f"the seed must be a non-negative integer, not {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        try:
            text = json.dumps(self.to_json(), sort_keys=True, separators=(",", ":"), allow_nan=False)
        except (TypeError, ValueError) as e:
            raise MonteCarloError(f"the Monte Carlo job must be JSON-serialisable: {e}") from None
        object.__setattr__(self, "fingerprint", hashlib.sha256(text.encode()).hexdigest())

    def to_json(self) -> dict[str, Any]:
        return {"seed": self.seed, "mode": self.mode, "scenario": self.scenario,
                "options": dict(self.options)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Job:
        return cls(data["seed"], data.get("scenario"), data.get("mode", "simulate"),
                   data.get("options") or {})

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Job) and other.fingerprint == self.fingerprint

    def __hash__(self) -> int:
        return hash(self.fingerprint)


def sample_rng(job: Job | int, index: int) -> np.random.Generator:
    """The one source of randomness of sample `index`: numpy.random.default_rng([seed, index])."""
    seed = job.seed if isinstance(job, Job) else int(job)
    return np.random.default_rng([seed, int(index)])


@dataclass(frozen=True)
class MonteCarloRun:
    """The outcome of run_samples: all N results by index (read back from the store), and counts."""

    results: list[dict[str, Any]]
    store: Path
    seed: int
    ran: int  # samples computed by this call
    reused: int  # samples found in the store (resume)
    elapsed_s: float

    @property
    def samples(self) -> int:
        return len(self.results)

    @property
    def failures(self) -> int:
        return sum(1 for r in self.results if r.get("status") != "ok")

    @property
    def rate(self) -> float:
        """Samples computed per second of wall time in this call."""
        return self.ran / self.elapsed_s if self.elapsed_s > 0 else 0.0


def default_workers() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def run_samples(sample: SampleFn, job: Job, samples: int, out: Path | str, *, workers: int | None = None,
                scheduler: str | None = None, resume: bool = False, initializer: Initializer | None = None,
                progress: bool | None = None, connect_timeout_s: float = 3.0,
                on_start: Callable[[], None] | None = None) -> MonteCarloRun:
    """Run samples 0 … samples-1 of `sample` on `job`, saving each to OUT/samples.duckdb as it finishes.

    `workers` is ignored when `scheduler` names a Dask scheduler. `progress` None shows the bar only when
    stderr is a terminal. With `resume`, only the indices missing from the store are run (the store must
    hold samples of the same job; without a store it is a fresh run); without, an existing store is
    replaced. `on_start` is called once the store is open, before any sample runs (a refused job
    calls nothing). Raises MonteCarloError (MonteCarloInterrupted on Ctrl-C)."""
    t_start = time.perf_counter()
    n = _check_count(samples)
    if not isinstance(job, Job):
        raise MonteCarloError(f"the job must be a montecarlo.Job, not {type(job).__name__}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise MonteCarloError(f"the number of workers must be a positive integer, not {workers!r}")
    # connect before touching the disk, so that an unreachable cluster leaves nothing behind
    backend: _Backend | None = None
    if scheduler:
        backend = _DaskBackend(scheduler, job, initializer, connect_timeout_s)
    try:
        store = SampleStore.open(Path(out) / STORE_NAME, job, resume=resume)
        try:
            if on_start is not None:
                on_start()
            done = store.indices()
            todo = [i for i in range(n) if i not in done]
            ran = 0
            if todo:
                if backend is None:
                    k = min(workers or default_workers(), len(todo))
                    if k <= 1:
                        backend = _SerialBackend(initializer, job)
                    else:
                        with store.released():  # forked workers must not inherit DuckDB's threads
                            backend = _PoolBackend(k, initializer, job)
                enabled = sys.stderr.isatty() if progress is None else progress
                with _Bar(enabled, n, n - len(todo)) as bar:
                    ran = _drive(backend, store, sample, job, todo, bar, n)
            results = store.results(n)
        finally:
            store.close()
    finally:
        if backend is not None:
            backend.close()
    return MonteCarloRun(results, store.path, job.seed, ran, n - len(todo), time.perf_counter() - t_start)


def _check_count(samples: object) -> int:
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples <= 0:
        raise MonteCarloError(f"the number of samples must be a positive integer, not {samples!r}")
    return int(samples)


# --- one chunk of samples, on a worker ------------------------------------------------------------------


def _run_chunk(sample: SampleFn, job: Job, indices: list[int]) -> tuple[list[Row], bool]:
    """Run the samples of a chunk; (rows, interrupted). KeyboardInterrupt stops the chunk but keeps the
    samples finished before it."""
    rows: list[Row] = []
    try:
        for i in indices:
            rows.append(_one_sample(sample, job, i))
    except KeyboardInterrupt:
        return rows, True
    return rows, False


def _one_sample(sample: SampleFn, job: Job, index: int) -> Row:
    t = time.perf_counter()
    try:
        out = sample(job, index)
    except Exception as e:  # a failed sample, never a failed run
        return _failed_row(index, f"{type(e).__name__}: {e}", time.perf_counter() - t, traceback.format_exc())
    return _result_row(index, out, time.perf_counter() - t)


def _result_row(index: int, out: object, elapsed: float) -> Row:
    if not isinstance(out, Mapping):
        return _failed_row(index, f"the sample returned {type(out).__name__}, not a dict", elapsed)
    result = dict(out)
    if result.setdefault("index", index) != index:
        return _failed_row(index, f"sample {index} returned index {result['index']!r}", elapsed)
    status = result.setdefault("status", "ok")
    if status not in ("ok", "failed"):
        return _failed_row(index, f"the sample returned status {status!r}, not 'ok' or 'failed'", elapsed)
    reason = result.get("reason")
    if status == "failed" and not reason:
        reason = "no reason given"
    result["reason"] = None if reason is None else str(reason)
    try:
        text = _json(result)
    except (TypeError, ValueError) as e:
        return _failed_row(index, f"the sample's result is not JSON-serialisable: {e}", elapsed)
    return (index, status, result["reason"], text, elapsed, None)


def _failed_row(index: int, reason: str, elapsed: float, tb: str | None = None) -> Row:
    text = json.dumps({"index": index, "status": "failed", "reason": reason})
    return (index, "failed", reason, text, elapsed, tb)


def _json(result: dict[str, Any]) -> str:
    """Strict JSON text of a result. The fast path lets json encode numpy values through `default`;
    only a result holding a non-finite float takes the walk through _plain that turns it into null."""
    try:
        return json.dumps(result, allow_nan=False, default=_numpy_value)
    except ValueError:
        return json.dumps(_plain(result), allow_nan=False)


def _numpy_value(x: Any) -> Any:
    if isinstance(x, np.ndarray | np.generic):
        return x.tolist()
    raise TypeError(f"{type(x).__name__} value {x!r:.60}")


def _plain(x: Any) -> Any:
    """JSON-ready: numpy scalars and arrays as Python numbers and lists, non-finite floats as None."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if x is None or isinstance(x, str | int):
        return x
    raise TypeError(f"{type(x).__name__} value {x!r:.60}")


# --- the store ------------------------------------------------------------------------------------------


class SampleStore:
    """OUT/samples.duckdb (see the module docstring): opened by this process only, written per chunk."""

    def __init__(self, con: Any, path: Path):
        self.con, self.path = con, path

    @classmethod
    def open(cls, path: Path, job: Job, resume: bool) -> SampleStore:
        duckdb = _duckdb()
        for own in (path, path.with_name(path.name + ".wal")):
            if own.is_symlink():  # never write through a link planted in the output folder
                if resume:
                    raise MonteCarloError(f"{own} is a symbolic link; mis does not write through links")
                own.unlink()
        if path.exists() and resume:
            store = cls(_connect_store(duckdb, path), path)
            meta = store.meta()
            if meta.get("format") != STORE_FORMAT:
                store.close()
                raise MonteCarloError(f"{path} is not a mis Monte Carlo store; "
                                      "run without resume to replace it")
            if meta.get("fingerprint") != job.fingerprint:
                store.close()
                raise MonteCarloError(f"{path} holds samples of another job (scenario, seed "
                                      f"{meta.get('seed')}, mode or options differ); "
                                      "run without resume to start again")
            return store
        try:
            if path.exists():  # a fresh run replaces the old store, unless another run holds it
                _connect_store(duckdb, path).close()
                path.unlink()
                path.with_name(path.name + ".wal").unlink(missing_ok=True)
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise MonteCarloError(f"cannot create the Monte Carlo store {path}: {e}") from None
        con = _connect_store(duckdb, path)
        meta = {"format": STORE_FORMAT, "fingerprint": job.fingerprint, "seed": str(job.seed),
                "job": json.dumps(job.to_json()),
                "created_utc": datetime.now(UTC).isoformat(timespec="seconds")}
        con.execute("BEGIN TRANSACTION")
        con.execute("CREATE TABLE meta (key VARCHAR PRIMARY KEY, value VARCHAR NOT NULL)")
        con.execute("CREATE TABLE samples (sample_index BIGINT PRIMARY KEY, status VARCHAR NOT NULL, "
                    "reason VARCHAR, result VARCHAR NOT NULL, elapsed_s DOUBLE NOT NULL, traceback VARCHAR)")
        con.executemany("INSERT INTO meta VALUES (?, ?)", list(meta.items()))
        con.execute("COMMIT")
        return cls(con, path)

    def meta(self) -> dict[str, str]:
        try:
            return dict(self.con.execute("SELECT key, value FROM meta").fetchall())
        except _duckdb().Error:
            return {}

    @contextlib.contextmanager
    def released(self) -> Iterator[None]:
        """The connection closed inside the block (DuckDB's threads end with it) and opened again."""
        self.con.close()
        try:
            yield
        finally:
            self.con = _connect_store(_duckdb(), self.path)

    def indices(self) -> set[int]:
        return {i for (i,) in self.con.execute("SELECT sample_index FROM samples").fetchall()}

    def write(self, rows: list[Row]) -> None:
        """Save a chunk's rows in one transaction (idempotent: a row replaces one of the same index)."""
        if not rows:
            return
        columns = [list(c) for c in zip(*rows, strict=True)]
        try:
            self.con.execute(
                "INSERT OR REPLACE INTO samples SELECT * FROM (SELECT unnest(?::BIGINT[]), "
                "unnest(?::VARCHAR[]), unnest(?::VARCHAR[]), unnest(?::VARCHAR[]), unnest(?::DOUBLE[]), "
                "unnest(?::VARCHAR[]))", columns)
        except _duckdb().Error as e:
            raise MonteCarloError(f"cannot save samples to {self.path}: {e}; the samples saved before are "
                                  "kept, run again with resume once the cause is fixed") from None

    def results(self, n: int | None = None) -> list[dict[str, Any]]:
        """The stored results by index (those below `n` when given)."""
        sql = "SELECT result FROM samples" + (" WHERE sample_index < ?" if n is not None else "")
        rows = self.con.execute(sql + " ORDER BY sample_index", [n] if n is not None else []).fetchall()
        return [json.loads(text) for (text,) in rows]

    def close(self) -> None:
        self.con.close()


def read_store(path: Path | str) -> tuple[dict[str, str], list[dict[str, Any]]]:
    """(meta, results by index) of a store, e.g. to recompute statistics without running anything."""
    path = Path(path)
    if path.is_dir():
        path = path / STORE_NAME
    if not path.exists():
        raise MonteCarloError(f"no Monte Carlo store at {path}")
    store = SampleStore(_connect_store(_duckdb(), path), path)
    try:
        return store.meta(), store.results()
    finally:
        store.close()


def _duckdb() -> Any:
    import duckdb  # imported on use: the language server and `mis check` never need it

    return duckdb


def _connect_store(duckdb: Any, path: Path) -> Any:
    try:
        return duckdb.connect(str(path))
    except duckdb.Error as e:
        raise MonteCarloError(f"cannot open the Monte Carlo store {path}: {e}") from None


# --- the driver -----------------------------------------------------------------------------------------


class _WorkerLost(Exception):
    """A chunk lost to the machinery (a dead process, a lost Dask worker), not to the sample."""


class _Backend(Protocol):
    slots: int  # chunks kept in flight

    def submit(self, sample: SampleFn, job: Job, indices: list[int]) -> None: ...

    def next_done(self) -> tuple[list[Row], bool]: ...

    def drain(self) -> list[tuple[list[Row], bool]]: ...

    def close(self) -> None: ...


class _Chunker:
    """Indices still to submit, in order, cut into chunks of about CHUNK_SECONDS of work: one sample per
    chunk until a sample time is known, and never so large that the last chunks leave workers idle."""

    def __init__(self, todo: list[int], slots: int):
        self.todo, self.slots = deque(todo), slots
        self.seconds, self.count = 0.0, 0

    def __bool__(self) -> bool:
        return bool(self.todo)

    def take(self) -> list[int]:
        size = 1
        if self.count:
            size = int(CHUNK_SECONDS * self.count / max(self.seconds, 1e-9))
        size = max(1, min(size, MAX_CHUNK, math.ceil(len(self.todo) / (2 * self.slots))))
        return [self.todo.popleft() for _ in range(min(size, len(self.todo)))]

    def observe(self, rows: list[Row]) -> None:
        self.seconds += sum(r[4] for r in rows)
        self.count += len(rows)


def _drive(backend: _Backend, store: SampleStore, sample: SampleFn, job: Job, todo: list[int], bar: _Bar,
           n: int) -> int:
    """Keep `backend.slots` chunks in flight, save each chunk as it comes back; the samples run."""
    chunks = _Chunker(todo, backend.slots)
    in_flight, ran = 0, 0
    unsaved: list[Row] | None = None
    try:
        while True:
            while in_flight < backend.slots and chunks:
                backend.submit(sample, job, chunks.take())
                in_flight += 1
            if not in_flight:
                return ran
            unsaved, interrupted = backend.next_done()
            in_flight -= 1
            store.write(unsaved)
            rows, unsaved = unsaved, None
            ran += len(rows)
            chunks.observe(rows)
            bar.advance(rows)
            if interrupted:
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        if unsaved:
            store.write(unsaved)
        for rows, _ in backend.drain():
            store.write(rows)
            bar.advance(rows)
        saved = len(store.indices() & set(range(n)))
        raise MonteCarloInterrupted(f"interrupted: {saved} of {n} samples are saved in {store.path}; "
                                    "run again with resume to complete the rest", saved, n) from None
    except _WorkerLost as e:
        for rows, _ in backend.drain():
            store.write(rows)
        saved = len(store.indices() & set(range(n)))
        raise MonteCarloError(f"{e}; {saved} of {n} samples are saved in {store.path}; run again with resume "
                              "to complete the rest") from None


class _SerialBackend:
    """Samples in this process, one chunk at a time."""

    slots = 1

    def __init__(self, initializer: Initializer | None, job: Job):
        self.initializer, self.job = initializer, job
        self.pending: deque[tuple[SampleFn, Job, list[int]]] = deque()

    def submit(self, sample: SampleFn, job: Job, indices: list[int]) -> None:
        self.pending.append((sample, job, indices))

    def next_done(self) -> tuple[list[Row], bool]:
        if self.initializer is not None:
            initializer, self.initializer = self.initializer, None
            try:
                initializer(self.job)
            except Exception as e:
                raise _WorkerLost(f"the worker initializer failed: {type(e).__name__}: {e}") from None
        return _run_chunk(*self.pending.popleft())

    def drain(self) -> list[tuple[list[Row], bool]]:
        self.pending.clear()
        return []

    def close(self) -> None:
        self.pending.clear()


def _pool_init(initializer: Initializer | None, job: Job) -> None:
    """Once per pool process: Ctrl-C is the parent's to handle (it lets running chunks finish), then the
    caller's initializer."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()
    if initializer is not None:
        initializer(job)


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _exit_with_parent() -> None:
    """A pool process ends when the process that started it dies (even by SIGKILL, which runs no
    clean-up): on Linux the kernel sends it SIGKILL (prctl PR_SET_PDEATHSIG, prctl(2)); elsewhere a
    watchdog thread polls the parent's pid. It also lets go of the parent's stdin and stdout, so a
    pipe reading the parent's output ends when the parent does."""
    import threading

    parent = os.getppid()
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent or parent == 1:  # the parent died before the signal was armed
        os._exit(1)
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1):
        os.dup2(null, fd)
    os.close(null)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="mis-parent-watchdog", daemon=True).start()


def start_method() -> str:
    """How pool processes start: "fork" on Linux when this process runs no other Python thread (the
    store's connection is closed while the pool starts, so no DuckDB thread either; OpenBLAS's
    threads re-arm themselves across fork), else "spawn" (fork of a process with threads can
    deadlock, and macOS does not support it well)."""
    import threading

    if sys.platform.startswith("linux") and threading.active_count() == 1:
        return "fork"
    return "spawn"


def _ready() -> None:
    """A no-op task: submitting it makes a fork pool start all of its processes at once."""


class _PoolBackend:
    """A pool of processes started once per run. Forked (start_method) after the initializer has run
    here, each worker starts with the state it prepared (imports, compiled propagators, the solved
    initial states, caches) and does not pay for them again; spawned, each worker imports and runs
    the initializer itself."""

    DIED = ("a worker process died (killed, out of memory, crashed in compiled code, "
            "or its initializer failed)")

    def __init__(self, workers: int, initializer: Initializer | None, job: Job):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        method = start_method()
        if method == "fork" and initializer is not None:
            try:  # here, once: the workers inherit what it prepared (its per-process caches)
                initializer(job)
            except Exception as e:
                raise MonteCarloError(f"the worker initializer failed: {type(e).__name__}: {e}") from None
        self.pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context(method),
                                        initializer=_pool_init, initargs=(initializer, job))
        if method == "fork":
            self.pool.submit(_ready)  # fork every worker now, while this process has no other thread
        self.slots = 2 * workers
        self.futures: set[Any] = set()

    def submit(self, sample: SampleFn, job: Job, indices: list[int]) -> None:
        from concurrent.futures.process import BrokenProcessPool

        try:
            self.futures.add(self.pool.submit(_run_chunk, sample, job, indices))
        except BrokenProcessPool:
            raise _WorkerLost(self.DIED) from None

    def next_done(self) -> tuple[list[Row], bool]:
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(self.futures, return_when=FIRST_COMPLETED)
        future = min(done, key=id)
        self.futures.discard(future)
        return self._result(future)

    @staticmethod
    def _result(future: Any) -> tuple[list[Row], bool]:
        from concurrent.futures.process import BrokenProcessPool

        try:
            return future.result()
        except BrokenProcessPool:
            raise _WorkerLost(_PoolBackend.DIED) from None
        except Exception as e:  # e.g. a sample function that cannot be pickled
            raise _WorkerLost(f"a chunk of samples could not run: {type(e).__name__}: {e}") from None

    def drain(self) -> list[tuple[list[Row], bool]]:
        """Cancel the chunks not started, wait for the running ones (a second Ctrl-C stops waiting)."""
        for f in self.futures:
            f.cancel()
        finished = []
        try:
            for f in list(self.futures):
                if not f.cancelled():
                    try:
                        finished.append(f.result())
                    except Exception:  # lost with the pool
                        pass
        except KeyboardInterrupt:
            pass
        self.futures.clear()
        return finished

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class _DaskBackend:
    """Chunks as tasks on a Dask distributed cluster; the job is scattered to every worker once."""

    def __init__(self, address: str, job: Job, initializer: Initializer | None, timeout_s: float):
        try:
            from distributed import Client, as_completed
        except ImportError:
            raise MonteCarloError("a Dask scheduler needs the dask[distributed] package") from None
        self.address = address
        try:
            self.client = Client(address, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as e:
            raise MonteCarloError(f"cannot reach the Dask scheduler at {address}: {e}") from None
        try:
            try:
                self.client.wait_for_workers(1, timeout=timeout_s)
            except TimeoutError:
                raise MonteCarloError(f"the Dask scheduler at {address} has no workers "
                                      f"(waited {timeout_s:g} s)") from None
            self.plugin = None
            if initializer is not None:
                self.plugin = f"mis-montecarlo-init-{job.fingerprint[:16]}"
                try:
                    self.client.register_plugin(_dask_initializer(initializer, job), name=self.plugin)
                except Exception as e:
                    raise MonteCarloError(f"the worker initializer failed on the cluster at {address}: "
                                          f"{type(e).__name__}: {e}") from None
            self.job = self.client.scatter(job, broadcast=True, hash=False)
            self.slots = max(2, 2 * sum(self.client.nthreads().values()))
        except BaseException:
            self.client.close()
            raise
        self.futures: set[Any] = set()
        self.completed = as_completed(loop=self.client.loop)

    def submit(self, sample: SampleFn, job: Job, indices: list[int]) -> None:
        future = self.client.submit(_run_chunk, sample, self.job, indices, pure=False)
        self.futures.add(future)
        self.completed.add(future)

    def next_done(self) -> tuple[list[Row], bool]:
        future = next(self.completed)
        self.futures.discard(future)
        try:
            return future.result()
        except Exception as e:  # a lost worker (KilledWorker), a sample function the workers cannot import
            raise _WorkerLost(f"a chunk of samples failed on the cluster at {self.address}: "
                              f"{type(e).__name__}: {e}") from None

    def drain(self) -> list[tuple[list[Row], bool]]:
        finished = [f.result() for f in self.futures if f.status == "finished"]
        self.client.cancel([f for f in self.futures if f.status != "finished"])
        self.futures.clear()
        return finished

    def close(self) -> None:
        try:
            if self.futures:
                self.client.cancel(list(self.futures))
            if self.plugin is not None:
                self.client.unregister_worker_plugin(self.plugin)
        finally:
            self.client.close()


def _dask_initializer(initializer: Initializer, job: Job) -> Any:
    """A worker plugin that runs `initializer(job)` once on every worker, also on workers that join later."""
    from distributed import WorkerPlugin

    class MonteCarloInitializer(WorkerPlugin):
        def __init__(self, initializer: Initializer, job: Job):
            self.initializer, self.job = initializer, job

        def setup(self, worker: Any) -> None:
            self.initializer(self.job)

    return MonteCarloInitializer(initializer, job)


# --- progress -------------------------------------------------------------------------------------------


class _Bar:
    """A rich progress bar (samples done of N, rate, failures, elapsed, ETA) when enabled."""

    def __init__(self, enabled: bool, total: int, done: int):
        self.progress: Any = None
        self.t0, self.ran, self.failed = time.perf_counter(), 0, 0
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(
            TextColumn("Monte Carlo"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[rate]}"),
            TextColumn("{task.fields[failed]}"), TimeElapsedColumn(), TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True), transient=True)
        self.task = self.progress.add_task("", total=total, completed=done, rate="", failed="")

    def __enter__(self) -> _Bar:
        if self.progress is not None:
            self.progress.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.progress is not None:
            self.progress.stop()

    def advance(self, rows: Iterable[Row]) -> None:
        rows = list(rows)
        self.ran += len(rows)
        self.failed += sum(1 for r in rows if r[1] != "ok")
        if self.progress is not None:
            rate = self.ran / max(time.perf_counter() - self.t0, 1e-9)
            self.progress.update(self.task, advance=len(rows), rate=f"{rate:.1f} samples/s",
                                 failed=f"{self.failed} failed" if self.failed else "")
