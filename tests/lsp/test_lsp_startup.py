"""`mis lsp` starts as editors start it: it imports no numeric library (numpy, scipy,
cvxpy, numba) even after analysing, completing, hovering and formatting every shipped
scenario, and `--tcp PORT` serves LSP on a socket."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

from lsp_support import SCENARIOS


def test_the_server_imports_nothing_numeric():
    probe = (
        "import sys, pathlib\n"
        "from mis.lsp import server\n"
        "from mis.lsp.analysis import analyse\n"
        "from mis.lsp.complete import complete\n"
        "from mis.lsp.hover import hover\n"
        "from mis.lsp.outline import semantic_tokens\n"
        "from mis.grammar.format import format_text\n"
        "for p in sys.argv[1:]:\n"
        "    text = pathlib.Path(p).read_text()\n"
        "    a = analyse(text); complete(text, len(text) // 2, a.index); hover(a, len(text) // 3)\n"
        "    semantic_tokens(a); format_text(text)\n"
        "server.make_server()\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy', 'cvxpy', 'numba')))\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", probe, *map(str, SCENARIOS)], capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_tcp_mode_answers_initialize():
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mis.interpreter.cli", "lsp", "--tcp", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                conn = socket.create_connection(("127.0.0.1", port), timeout=5)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        with conn:
            body = json.dumps(
                {
                    "jsonrpc": "2.0",
                    "id": 1,
                    "method": "initialize",
                    "params": {"processId": None, "rootUri": None, "capabilities": {}},
                }
            ).encode()
            conn.sendall(b"Content-Length: %d\r\n\r\n" % len(body) + body)
            data = b""
            while b"\r\n\r\n" not in data:
                data += conn.recv(65536)
            head, _, rest = data.partition(b"\r\n\r\n")
            length = next(
                int(h.split(b":")[1]) for h in head.split(b"\r\n") if h.lower().startswith(b"content-length")
            )
            while len(rest) < length:
                rest += conn.recv(65536)
            reply = json.loads(rest[:length])
        caps = reply["result"]["capabilities"]
        assert caps["completionProvider"] and caps["hoverProvider"] and caps["documentFormattingProvider"]
        assert reply["result"]["serverInfo"]["name"] == "mis"
    finally:
        proc.terminate()
        proc.wait(timeout=30)
