"""The file policy (interpreter/frontend/files.py) from `.mis` files through `mis check`, `run` and
`export`: a scenario reads only regular files of at most 16 MiB inside its own folder tree or
a folder granted with `--allow-read`; absolute paths outside, `..` escapes, symlinks leading
out, devices and FIFOs are positioned errors (exit 1), returned at once (a FIFO never blocks:
every subprocess has a timeout), and no byte of a file appears in any output, also for a
file that is read and is not an OPM. The truth: the bytes of the files, written here."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mis.interpreter.frontend.files import MAX_BYTES, FilePolicy, FileRefused, read_regular
from mis.interpreter.frontend.session import check_file

MIS = Path(sys.executable).parent / "mis"
SECRET = "SECRET-7f3a9c-root:x:0:0:hunter2"  # the content no output may show
SCENARIO = """mission "files" {{ epoch 2026-01-01T00:00:00 UTC }}
spacecraft probe {{ mass 500 kg }}
initial injection at T0 {{
  state opm "{name}"
}}
terminate at T0 + 1 h
"""


def mis(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([str(MIS), *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def tree(tmp_path):
    """proj/ holds the scenarios; private/ (outside it) a secret; proj/notes.opm the secret too
    (a file the scenario may read, which is not an OPM)."""
    proj, private = tmp_path / "proj", tmp_path / "private"
    proj.mkdir()
    private.mkdir()
    (private / "key.txt").write_text(f"{SECRET}\n{SECRET} = 1\n", encoding="utf-8")
    notes = f"{SECRET}\nCCSDS_OPM_VERS = {SECRET}\nX = {SECRET} [m]\n"
    (proj / "notes.opm").write_text(notes, encoding="utf-8")
    (proj / "link.opm").symlink_to(private / "key.txt")
    os.mkfifo(proj / "pipe.opm")
    with open(proj / "large.opm", "wb") as f:  # sparse: 16 MiB + 1 byte without writing them
        f.truncate(MAX_BYTES + 1)
    cases = {
        "absolute": (str(private / "key.txt"), "is outside the scenario's folder"),
        "passwd": ("/etc/passwd", "is outside the scenario's folder"),
        "dotdot": ("../private/key.txt", "is outside the scenario's folder"),
        "symlink": ("link.opm", "is outside the scenario's folder"),
        "zero": ("/dev/zero", "is outside the scenario's folder"),
        "fifo": ("pipe.opm", "is a FIFO (named pipe), not an OPM file"),
        "large": ("large.opm", "is too large (16777217 bytes)"),
        "notes": ("notes.opm", "is not a usable OPM"),
    }
    for case, (name, _) in cases.items():
        (proj / f"{case}.mis").write_text(SCENARIO.format(name=name), encoding="utf-8")
    return proj, private, cases


def assert_no_secret(r: subprocess.CompletedProcess) -> None:
    out = r.stdout + r.stderr
    assert "Traceback" not in out
    assert "hunter2" not in out and "7f3a9c" not in out and "root:x" not in out


@pytest.mark.parametrize("fmt", ["human", "json", "github"])
def test_check_refuses_each_file_at_its_name_and_shows_no_byte_of_it(tree, fmt):
    proj, _, cases = tree
    r = mis("check", str(proj), "--format", fmt)
    assert r.returncode == 1, r.stdout + r.stderr
    assert_no_secret(r)
    if fmt == "json":
        files = {Path(f["file"]).stem: f["diagnostics"] for f in json.loads(r.stdout)["files"]}
        for case, (_, message) in cases.items():
            (d,) = files[case]
            assert message in d["message"], (case, d)
            assert (d["line"], d["column"]) == (4, 13) and d["severity"] == "error"
    elif fmt == "human":
        for case, (_, message) in cases.items():
            assert f"{case}.mis:4:13: error: " in r.stdout and message in r.stdout


def test_run_and_export_refuse_too_and_write_nothing(tree):
    proj, _, _ = tree
    for case in ("dotdot", "fifo", "notes"):
        out = proj.parent / f"out-{case}"
        r = mis("run", str(proj / f"{case}.mis"), "--out", str(out))
        assert r.returncode == 1 and f"{case}.mis:4:13: error:" in r.stderr, r.stderr
        assert_no_secret(r)
        assert not out.exists()
    r = mis("export", str(proj / "symlink.mis"), "--format", "json")
    assert r.returncode == 1 and "is outside the scenario's folder" in r.stderr
    assert_no_secret(r)


def test_a_granted_folder_is_read_and_its_content_still_not_echoed(tree):
    proj, private, _ = tree
    r = mis("check", str(proj / "dotdot.mis"), "--allow-read", str(private), "--format", "json")
    assert r.returncode == 1
    assert_no_secret(r)
    (d,) = json.loads(r.stdout)["files"][0]["diagnostics"]
    assert d["message"] == "../private/key.txt is not a usable OPM: 17 problems"  # read: it is not an OPM
    assert d["hints"][0] == "../private/key.txt:1:1: expected 'KEYWORD = value', a COMMENT or a blank line"
    # the symlink leads into the granted folder now
    assert "is not a usable OPM" in check_file(proj / "symlink.mis", allow=[private]).diagnostics[0].message


def test_devices_are_refused_as_devices_when_their_folder_is_granted(tree):
    proj, _, _ = tree
    for device in ("/dev/zero", "/dev/urandom", "/dev/null"):
        (proj / "dev.mis").write_text(SCENARIO.format(name=device), encoding="utf-8")
        (d,) = check_file(proj / "dev.mis", allow=["/dev"]).diagnostics
        assert d.message == f"{device} is a character device, not an OPM file: mis reads regular files only"


def test_the_bounded_read_stops_at_the_limit_of_a_file_whose_size_is_not_known():
    """/proc files are regular files that stat as 0 bytes: only the bounded read limits them."""
    with pytest.raises(FileRefused, match="is too large"):
        read_regular(Path("/proc/self/maps"), "maps", max_bytes=16)
    assert len(read_regular(Path("/proc/self/maps"), "maps")) > 16


def test_a_fifo_given_as_the_scenario_file_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "s.mis")
    r = mis("check", str(tmp_path / "s.mis"), timeout=30)
    assert r.returncode == 1 and "is a FIFO (named pipe), not a scenario file" in r.stdout, r.stdout


def test_a_text_without_a_file_reads_from_the_current_directory_only(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    policy = FilePolicy.for_scenario("<input>")
    with pytest.raises(FileRefused, match="outside"):
        policy.read_text("/etc/hostname")
    (tmp_path / "a.txt").write_text("x", encoding="utf-8")
    assert policy.read_text("a.txt") == "x"


def test_a_name_with_a_nul_character_is_refused(tmp_path):
    (tmp_path / "s.mis").write_text(SCENARIO.format(name="x\\u0000y"), encoding="utf-8")
    (d,) = check_file(tmp_path / "s.mis").diagnostics
    assert d.message == "a file name cannot hold a NUL character" and (d.span.line, d.span.column) == (4, 13)
