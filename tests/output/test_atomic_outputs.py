"""Runs that cannot lie (issue 20, finding 7): a run killed with SIGKILL leaves its folder marked
incomplete, whatever an earlier run left there; outputs never go through links planted in the
folder; Monte Carlo workers die with their parent and let go of its stdout. Real `mis` processes,
really killed: the truth is what the test did to them."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from output_support import MIS, SCENARIOS

TWO_BODY = (SCENARIOS / "two_body.mis").read_text(encoding="utf-8")
# the same orbit for four months in an n-body model: many seconds of run after the marker appears
LONG = TWO_BODY.replace("terminate at T0 + 1 d", "terminate at T0 + 120 d").replace(
    "propagator conic { center Earth }", "propagator nbody { bodies [Earth, Moon, Sun] }"
)


def mis(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *map(str, args)], capture_output=True, text=True, timeout=600)


def summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))


def wait_for(condition, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.2)


def running(folder: Path) -> bool:
    try:
        return summary(folder).get("status") == "running"
    except (OSError, ValueError):
        return False


def children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry))
    return out


def test_a_killed_run_leaves_its_folder_marked_incomplete(tmp_path):
    out = tmp_path / "out"
    assert mis("run", SCENARIOS / "two_body.mis", "--out", out).returncode == 0
    assert summary(out)["status"] == "ok" and (out / "run.mcap").is_file()  # an earlier, finished run
    scenario = tmp_path / "long.mis"
    scenario.write_text(LONG, encoding="utf-8")
    p = subprocess.Popen(
        [str(MIS), "run", str(scenario), "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        wait_for(lambda: running(out), 120, "the run marker")
        time.sleep(1.0)
        assert p.poll() is None, "the run ended before it could be killed"
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(30)
    marker = summary(out)
    assert marker["status"] == "running" and marker["pid"] == p.pid and "events" not in marker
    assert not (out / "run.mcap").exists()  # neither the earlier run's nor half of this one's
    for args in (("plot", out), ("inspect", out / "run.mcap"), ("export", out, "--format", "oem")):
        r = mis(*args)
        assert r.returncode == 1 and "did not finish" in r.stderr and "killed" in r.stderr, (args, r.stderr)
    # the next run in the folder finishes it and leaves no temporaries
    assert mis("run", SCENARIOS / "two_body.mis", "--out", out).returncode == 0
    assert summary(out)["status"] == "ok"
    assert sorted(p.name for p in out.iterdir()) == ["run.mcap", "summary.json"]


def test_outputs_replace_planted_links_and_never_write_through_them(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "plots").mkdir()
    out = tmp_path / "out"
    out.mkdir()
    names = ("summary.json", "run.mcap", "run.oem", "report.html")
    for name in names:
        (outside / name).write_text("not yours\n", encoding="utf-8")
        (out / name).symlink_to(outside / name)
    (out / "plots").symlink_to(outside / "plots", target_is_directory=True)
    r = mis("run", SCENARIOS / "two_body.mis", "--out", out, "--plots", "--oem")
    assert r.returncode == 0, r.stderr
    for name in names:
        assert (outside / name).read_text(encoding="utf-8") == "not yours\n", name
        assert (out / name).is_file() and not (out / name).is_symlink(), name
    assert list((outside / "plots").iterdir()) == []
    assert (out / "plots").is_dir() and not (out / "plots").is_symlink() and any((out / "plots").iterdir())
    assert summary(out)["status"] == "ok"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table from /proc")
def test_montecarlo_workers_die_with_their_parent_and_release_its_stdout(tmp_path):
    p = subprocess.Popen(
        [
            str(MIS),
            "run",
            str(SCENARIOS / "translunar_coast.mis"),
            "--mode",
            "montecarlo",
            "--samples",
            "400",
            "--workers",
            "2",
            "--out",
            str(tmp_path / "mc"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    kids: list[int] = []
    try:
        # the two workers (forked on Linux, so without spawn's resource tracker; executor.start_method)
        wait_for(lambda: len(children(p.pid)) >= 2, 120, "the pool's two workers")
        kids = children(p.pid)
        p.send_signal(signal.SIGKILL)
        p.wait(30)
        reader = threading.Thread(target=p.stdout.read, daemon=True)  # EOF once no process holds the pipe
        reader.start()
        reader.join(20)
        assert not reader.is_alive(), "the parent's stdout is still held open"
        wait_for(lambda: not [k for k in kids if Path(f"/proc/{k}").exists()], 20, "the workers to exit")
    finally:
        if p.poll() is None:
            p.kill()
        for k in kids:  # on failure, leave nothing running
            try:
                os.kill(k, signal.SIGKILL)
            except ProcessLookupError:
                pass
        p.stdout.close()
    assert summary(tmp_path / "mc")["status"] == "running"


def test_a_refused_montecarlo_resume_leaves_the_last_run_as_it_was(tmp_path):
    out = tmp_path / "mc"
    coast = SCENARIOS / "translunar_coast.mis"
    args = ("run", coast, "--mode", "montecarlo", "--samples", "3", "--workers", "1", "--out", out)
    assert mis(*args).returncode == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = mis(*args, "--seed", "7", "--resume")  # another job than the store's: refused before it starts
    assert r.returncode == 1 and "holds samples of another job" in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert summary(out)["status"] == "ok"


def test_a_fresh_montecarlo_run_replaces_a_planted_store_link_and_resume_refuses_one(tmp_path):
    outside = tmp_path / "victim.duckdb"
    outside.write_text("not yours\n", encoding="utf-8")
    out = tmp_path / "mc"
    out.mkdir()
    (out / "samples.duckdb").symlink_to(outside)
    coast = SCENARIOS / "translunar_coast.mis"
    args = ("run", coast, "--mode", "montecarlo", "--samples", "2", "--workers", "1", "--out", out)
    r = mis(*args, "--resume")
    assert r.returncode == 1 and "is a symbolic link" in r.stderr
    assert mis(*args).returncode == 0
    assert outside.read_text(encoding="utf-8") == "not yours\n"
    assert (out / "samples.duckdb").is_file() and not (out / "samples.duckdb").is_symlink()
