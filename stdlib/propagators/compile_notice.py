"""Saying so while numba compiles mis's kernels.

The compiled propagator (integrators.py, forces.py, kepler.py) is compiled once per install and
kept in numba's on-disk cache: next to the sources when that folder is writable, else in the user
cache folder (numba's fallback, ~/.cache/numba or $XDG_CACHE_HOME/numba; NUMBA_CACHE_DIR overrides
both). That first compile takes half a minute or more on 2 cores and, unannounced, looks like
a hang.
numba raises a "numba:compile" event only when a kernel is not found in the cache, so listening
to it says at once what is happening, and nothing at all on the later runs.

`mis run` sets ENV; the propagators package then announces in every process that imports it, so
the spawned Monte Carlo workers (which inherit the environment) say so too when they compile.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from numba.core import event

# `mis run scenarios/translunar_coast.mis` with an empty cache on a shared 2-core machine compiled
# for 19 s (load 1.6), 27-33 s (load 2.5) and 46 s (load 6); the progress lines say the rest
ESTIMATE_S = 30
ENV = "MIS_COMPILE_NOTICE"
MESSAGE = f"mis: compiling the propagator once (about {ESTIMATE_S} s); later runs start at once"


def _stderr(text: str) -> None:
    """stderr, each line marked with the worker it comes from in a spawned (Monte Carlo) worker."""
    worker = f"[worker {os.getpid()}] " if multiprocessing.parent_process() is not None else ""
    print(worker + text, file=sys.stderr, flush=True)


class CompileNotice(event.Listener):
    """Writes MESSAGE at the first compile of a mis kernel, then a progress line when a kernel
    called from Python is compiled, or a helper compiled on its way at least EVERY_S after the
    last line."""

    EVERY_S = 5.0

    def __init__(self, write: Callable[[str], None]):
        self.write = write
        self.started: float | None = None
        self.last_line = 0.0
        self.depth = 0
        self.compiled = 0

    @staticmethod
    def _ours(ev: event.Event) -> bool:
        func = getattr(ev.data.get("dispatcher"), "py_func", None)
        return getattr(func, "__module__", "").startswith("mis.")

    def on_start(self, ev: event.Event) -> None:
        if not self._ours(ev):
            return
        if self.started is None:
            self.started = time.perf_counter()
            self.write(MESSAGE)
        self.depth += 1

    def on_end(self, ev: event.Event) -> None:
        if not self._ours(ev):
            return
        self.depth -= 1
        self.compiled += 1
        now = time.perf_counter()
        if self.depth > 0 and now - self.last_line < self.EVERY_S:
            return
        self.last_line = now
        name = ev.data["dispatcher"].py_func.__qualname__
        elapsed = now - (self.started or now)
        self.write(f"  {self.compiled} kernels compiled (last {name}), {elapsed:.0f} s so far")


def announce(write: Callable[[str], None] = _stderr) -> CompileNotice:
    """Announce numba compilation of mis kernels from now on, for the rest of the process."""
    listener = CompileNotice(write)
    event.register("numba:compile", listener)
    return listener


@contextmanager
def compile_notice(write: Callable[[str], None] = _stderr) -> Iterator[CompileNotice]:
    """Announce numba compilation of mis kernels inside the block (on stderr by default)."""
    listener = announce(write)
    try:
        yield listener
    finally:
        event.unregister("numba:compile", listener)
