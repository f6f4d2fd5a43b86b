"""How a run writes its output folder, so that the folder never lies about the run.

- Every file is written under a temporary name in the folder (`.NAME.PID.tmp`, created new,
  never opened through an existing path) and renamed over NAME when complete: a reader sees
  the old file or the new one, never half of one. A rename replaces a symbolic link at NAME
  itself; it never writes into the file the link points to.
- `begin(folder)` marks the folder as holding a run in progress before anything else is
  written: summary.json becomes `{"status": "running", "pid": ..., "started_utc": ...}` and the
  previous run's run.mcap, run.oem and report.html go. The summary recorder replaces that
  summary when the run ends (status "ok" or "failed"). A run killed midway leaves the
  "running" summary, so `mis inspect`, `mis plot`, the report and the OEM export say the run
  did not finish (`incomplete`) instead of showing an earlier run's results.
"""

from __future__ import annotations

import contextlib
import json
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

RUNNING = "running"
SUMMARY = "summary.json"
# the files a run writes that a new run replaces (samples.duckdb is kept: --resume reads it)
PRODUCTS = ("run.mcap", "run.oem", "report.html", "scan.csv")


class AtomicFile:
    """A new file at `path`, written under a temporary name in the same folder and renamed into
    place by `commit()`; `abort()` (or garbage) leaves `path` as it was."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        # O_EXCL | O_NOFOLLOW: a fresh file, never one reached through a link planted at the name
        flags = (
            os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
        )
        with contextlib.suppress(FileNotFoundError):
            self.tmp.unlink()  # this process's own leftover (a name carries its pid)
        self.file: IO[bytes] = os.fdopen(os.open(self.tmp, flags, 0o644), "wb")

    def commit(self) -> None:
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        self.file.close()
        with contextlib.suppress(FileNotFoundError):
            self.tmp.unlink()


def write_bytes(path: Path, data: bytes) -> Path:
    """`path` replaced atomically by `data`."""
    f = AtomicFile(path)
    try:
        f.file.write(data)
    except BaseException:
        f.abort()
        raise
    f.commit()
    return path


def write_text(path: Path, text: str, encoding: str = "utf-8") -> Path:
    return write_bytes(path, text.encode(encoding))


def safe_folder(folder: Path) -> Path:
    """`folder` made, as a real folder: a symbolic link planted at a subfolder's name (DIR/plots)
    is removed, not followed."""
    folder = Path(folder)
    if folder.is_symlink():
        folder.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def begin(folder: Path, scenario: str, mode: str) -> None:
    """Mark `folder` as holding a run in progress (see the module's docstring)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(folder)
    for name in PRODUCTS:
        with contextlib.suppress(FileNotFoundError):
            (folder / name).unlink()  # a link is removed, not its target
    marker = {
        "scenario": scenario,
        "mode": mode,
        "status": RUNNING,
        "pid": os.getpid(),
        "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    write_text(folder / SUMMARY, json.dumps(marker, indent=2) + "\n")


def _remove_stale_temporaries(folder: Path) -> None:
    """The temporaries of runs that were killed (their pid no longer runs)."""
    for tmp in folder.glob(".*.tmp"):
        pid = tmp.name.rsplit(".", 2)[-2]
        if pid.isdigit() and not _alive(int(pid)):
            with contextlib.suppress(OSError):
                tmp.unlink()


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # PermissionError: it exists, as someone else's
        return True
    return True


def incomplete(folder: Path) -> str | None:
    """Why the run in `folder` is not a finished run (None if it is, or if there is no summary):
    its summary.json still says "running"."""
    path = Path(folder) / SUMMARY
    try:
        summary: Any = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or summary.get("status") != RUNNING:
        return None
    pid = summary.get("pid")
    how = (
        f"it is still running (pid {pid})"
        if isinstance(pid, int) and _alive(pid)
        else "it was killed or crashed before it ended"
    )
    return (
        f'the run in {folder} did not finish: {path} says status "running" '
        f"(started {summary.get('started_utc', '?')}); {how}"
    )
