"""docs/editors.md's Neovim snippets, each run as the init.lua of a headless `nvim` (skipped
when no nvim, or one too old for the snippet, is installed) that opens a .mis file with an
error: the snippet must detect the filetype, start `mis lsp`, and the buffer must receive the
server's diagnostic at the error's line. The truth is the diagnostic `mis check` prints for
the same file."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EDITORS = ROOT / "docs" / "editors.md"
MIS = Path(sys.executable).parent / "mis"
NVIM = shutil.which("nvim")

BROKEN = 'mission "m" {\n  epoch 2026-01-01T00:00:00 UTC\n}\ninitial i at T0 {\n  state cartesian ICRF Earth { r [7000, 0, 0] km; v [0, 7.5, 0] kg }\n}\nterminate at T0 + 1 d\n'

# after init.lua: wait for the server's diagnostics on the buffer, write them out, quit
PROBE = """
local ok = vim.wait(60000, function() return #vim.diagnostic.get(0) > 0 end, 100)
local out = { filetype = vim.bo.filetype, diagnostics = {} }
for _, d in ipairs(vim.diagnostic.get(0)) do
  table.insert(out.diagnostics, { lnum = d.lnum, col = d.col, message = d.message, severity = d.severity })
end
local f = io.open(vim.env.MIS_PROBE_OUT, "w")
f:write(vim.fn.json_encode(out))
f:close()
vim.cmd("qa!")
"""


def nvim_version() -> tuple[int, int]:
    if NVIM is None:
        return (0, 0)
    first = subprocess.run([NVIM, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    m = re.search(r"v(\d+)\.(\d+)", first)
    return (int(m[1]), int(m[2])) if m else (0, 0)


def snippet(marker: str) -> str:
    text = EDITORS.read_text(encoding="utf-8")
    m = re.search(rf"<!-- {re.escape(marker)} -->\n```lua\n(.*?)```", text, re.S)
    assert m, f"docs/editors.md has no snippet marked {marker}"
    return m[1]


@pytest.mark.parametrize("marker, minimum", [("neovim-0.7", (0, 7)), ("neovim-0.11", (0, 11))])
def test_neovim_snippet_receives_the_servers_diagnostics(marker, minimum, tmp_path):
    have = nvim_version()
    if NVIM is None:
        pytest.skip("nvim is not installed (apt-get install neovim)")
    if have < minimum:
        pytest.skip(f"the {marker} snippet needs Neovim {minimum[0]}.{minimum[1]}+; this nvim is {have[0]}.{have[1]}")
    init = snippet(marker).replace('{ "mis", "lsp" }', json.dumps([str(MIS), "lsp"]).replace("[", "{ ").replace("]", " }"))
    assert str(MIS) in init
    (tmp_path / "init.lua").write_text(init)
    (tmp_path / "probe.lua").write_text(PROBE)
    (tmp_path / "broken.mis").write_text(BROKEN)
    out = tmp_path / "diagnostics.json"
    env = {**os.environ, "MIS_PROBE_OUT": str(out), "XDG_STATE_HOME": str(tmp_path / "state"),
           "XDG_DATA_HOME": str(tmp_path / "data"), "XDG_CONFIG_HOME": str(tmp_path / "config")}
    r = subprocess.run([NVIM, "--headless", "-u", str(tmp_path / "init.lua"), "-i", "NONE", "broken.mis",
                        "-c", f"luafile {tmp_path / 'probe.lua'}"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.exists(), r.stdout + r.stderr
    got = json.loads(out.read_text())
    assert got["filetype"] == "mis"
    truth = subprocess.run([str(MIS), "check", "broken.mis"], cwd=tmp_path, capture_output=True, text=True)
    expected = {(int(m[1]) - 1, int(m[2]) - 1, m[3])  # LSP positions are 0-based (ASCII: columns agree)
                for m in re.finditer(r"broken\.mis:(\d+):(\d+): error: (.*)", truth.stdout + truth.stderr)}
    received = {(d["lnum"], d["col"], d["message"]) for d in got["diagnostics"] if d["severity"] == 1}
    assert expected and received == expected
    assert any("'kg' is a mass" in message for _, _, message in received)
