"""Language-server latency on a 2000-line scenario: didChange -> publishDiagnostics, and a
completion round trip, against the goals of issue 17 (goal 4): diagnostics under 30 ms median,
completion under 10 ms median (issue 8's goal was 100 ms for both).

    python bench/lsp.py [--lines 2000] [--repeats 15] [--server "mis lsp"]

It generates a valid scenario of about `--lines` lines (a mission, a spacecraft, stations,
maneuvers with non-ASCII comments, a termination), starts the server over stdio, opens the
file, then repeatedly edits one number in the middle of the file (after a pause longer than
the server's debounce, as a user pausing after an edit) and times the diagnostics; and
times completion requests at several places. It prints medians, the ratio to each goal and
met/missed. It also times an edit that makes a syntax error (the error is recovered from within
its top-level chunk and every unchanged chunk is reused, as `mis check` parses chunk by chunk),
and a burst of edits 30 ms apart, timed from the last one, which includes the debounce by design.

Talks plain JSON-RPC over the pipes, so the timings include only the server's own work and
the transport.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import shlex
import statistics
import sys
import time
from pathlib import Path

GOALS_MS = {"change": 30.0, "completion": 10.0}  # issue 17, goal 4: medians


def scenario(lines: int) -> str:
    out = [
        "# A generated scenario for the language-server benchmark.",
        'mission "Benchmark" {',
        "  epoch 2026-01-01T00:00:00 UTC",
        "  propagator conic { center Earth }",
        "}",
        "",
        "spacecraft sat {",
        "  mass 1200 kg",
        "  engine main { isp 320 s }",
        "}",
        "",
        "initial leo at T0 {",
        "  state keplerian ICRF Earth {",
        "    a 6778 km",
        "    e 0.001",
        "    i 51.6 deg",
        "  }",
        "  covariance diag(1 km, 1 km, 1 km, 1 m/s, 1 m/s, 1 m/s)",
        "}",
        "",
    ]
    k = 0
    while len(out) < lines - 2:
        k += 1
        out += [
            f"station st{k} {{",
            f"  lat {k % 80} deg",
            f"  lon {k % 170} deg",
            "  alt 1 km",
            "  min_elevation 10 deg",
            "}",
            "",
            f"maneuver m{k} at T0 + {k} min {{  # Δv für Mond 🚀",
            f"  dv [{k}, 0, 0] mm/s",
            "  frame VNC",
            "  engine main",
            "}",
            "",
        ]
    out += ["terminate at T0 + 30 d", ""]
    return "\n".join(out)


class Client:
    """A minimal LSP client over a subprocess's stdio."""

    def __init__(self, proc: asyncio.subprocess.Process):
        self.proc = proc
        self.next_id = 0
        self.waiting: dict[int, asyncio.Future] = {}
        self.diagnostics: dict[int, float] = {}  # version -> arrival time
        self.diagnostic_events: dict[int, asyncio.Event] = {}
        self.reader = asyncio.ensure_future(self._read())

    def _send(self, message: dict) -> None:
        body = json.dumps(message).encode("utf-8")
        assert self.proc.stdin is not None
        self.proc.stdin.write(b"Content-Length: %d\r\n\r\n" % len(body) + body)

    async def request(self, method: str, params: dict) -> object:
        self.next_id += 1
        future = asyncio.get_running_loop().create_future()
        self.waiting[self.next_id] = future
        self._send({"jsonrpc": "2.0", "id": self.next_id, "method": method, "params": params})
        return await future

    def notify(self, method: str, params: dict | None) -> None:
        self._send({"jsonrpc": "2.0", "method": method, "params": params})

    def change(self, uri: str, version: int, pos: dict, end_character: int, text: str) -> None:
        """didChange: `text` replaces line pos["line"] from pos["character"] to `end_character`."""
        end = {"line": pos["line"], "character": end_character}
        self.notify("textDocument/didChange", {"textDocument": {"uri": uri, "version": version},
                                               "contentChanges": [{"range": {"start": pos, "end": end},
                                                                   "text": text}]})

    def event(self, version: int) -> asyncio.Event:
        return self.diagnostic_events.setdefault(version, asyncio.Event())

    async def _read(self) -> None:
        out = self.proc.stdout
        assert out is not None
        while True:
            header = await out.readuntil(b"\r\n\r\n")
            length = next(
                int(line.split(b":")[1])
                for line in header.split(b"\r\n")
                if line.lower().startswith(b"content-length")
            )
            message = json.loads(await out.readexactly(length))
            now = time.perf_counter()
            if "id" in message and message["id"] in self.waiting and "method" not in message:
                self.waiting.pop(message["id"]).set_result(message.get("result"))
            elif message.get("method") == "textDocument/publishDiagnostics":
                version = message["params"].get("version")
                self.diagnostics[version] = now
                self.event(version).set()
            elif "id" in message and "method" in message:  # a request from the server
                self._send({"jsonrpc": "2.0", "id": message["id"], "result": None})


def _position(text: str, needle: str, delta: int = 0) -> dict:
    i = text.index(needle) + delta
    line = text.count("\n", 0, i)
    col_text = text[text.rfind("\n", 0, i) + 1 : i]
    return {"line": line, "character": len(col_text.encode("utf-16-le")) // 2}


async def bench(lines: int, repeats: int, server: list[str]) -> dict[str, float]:
    text = scenario(lines)
    n_lines = text.count("\n")
    proc = await asyncio.create_subprocess_exec(
        *server, stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE, limit=2**24
    )
    client = Client(proc)
    t = time.perf_counter()
    await client.request("initialize", {"processId": None, "rootUri": None, "capabilities": {}})
    client.notify("initialized", {})
    uri = Path("bench.mis").resolve().as_uri()
    client.notify(
        "textDocument/didOpen",
        {"textDocument": {"uri": uri, "languageId": "mis", "version": 1, "text": text}},
    )
    await client.event(1).wait()
    first = (time.perf_counter() - t) * 1000

    # an edit after a pause: change the number of one maneuver's dv in the middle of the file
    middle = f"dv [{(lines // 13) // 2}, 0, 0] mm/s"
    pos = _position(text, middle, len("dv ["))
    change_ms = []
    version = 1
    for r in range(repeats):
        await asyncio.sleep(0.3)  # longer than the debounce: a user pausing
        version += 1
        digit = str(r % 10)
        start = time.perf_counter()
        client.change(uri, version, pos, pos["character"] + 1, digit)
        await client.event(version).wait()
        change_ms.append((client.diagnostics[version] - start) * 1000)

    # an edit that breaks the syntax (a stray '@'), then the edit that repairs it: only the
    # chunk with the error is parsed again (lsp/incremental.py)
    broken_ms = []
    for _ in range(max(3, repeats // 3)):
        for text_in, end_char in (("@", pos["character"]), ("", pos["character"] + 1)):
            await asyncio.sleep(0.3)
            version += 1
            start = time.perf_counter()
            client.change(uri, version, pos, end_char, text_in)
            await client.event(version).wait()
            if text_in:
                broken_ms.append((client.diagnostics[version] - start) * 1000)

    # completion round trips: units after a number, keys at a statement start, a time
    places = [
        _position(text, "mass 1200 kg", len("mass 1200 ")),
        _position(text, middle, 0),
        _position(text, f"maneuver m{lines // 26} at T0", len(f"maneuver m{lines // 26} at ")),
    ]
    completion_ms = []
    for _ in range(repeats):
        for p in places:
            start = time.perf_counter()
            await client.request("textDocument/completion", {"textDocument": {"uri": uri}, "position": p})
            completion_ms.append((time.perf_counter() - start) * 1000)

    # a burst of edits 30 ms apart: the diagnostics come `debounce` after the last one
    burst_ms = []
    for _ in range(3):
        await asyncio.sleep(0.3)
        for j in range(5):
            version += 1
            client.change(uri, version, pos, pos["character"] + 1, str(j))
            last = time.perf_counter()
            if j < 4:
                await asyncio.sleep(0.03)
        await client.event(version).wait()
        burst_ms.append((client.diagnostics[version] - last) * 1000)

    await client.request("shutdown", None)
    client.notify("exit", None)
    await proc.wait()
    client.reader.cancel()
    return {
        "lines": n_lines,
        "open_ms": first,
        "change_ms": statistics.median(change_ms),
        "change_max_ms": max(change_ms),
        "completion_ms": statistics.median(completion_ms),
        "completion_max_ms": max(completion_ms),
        "burst_ms": statistics.median(burst_ms),
        "broken_ms": statistics.median(broken_ms),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--lines", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument(
        "--server",
        default=f"{shlex.quote(sys.executable)} -m mis.interpreter.cli lsp",
        help="the server command (default: this Python's `mis lsp`)",
    )
    args = parser.parse_args()
    r = asyncio.run(bench(args.lines, args.repeats, shlex.split(args.server)))
    print(
        f"scenario: {r['lines']} lines; first diagnostics after didOpen: {r['open_ms']:.0f} ms "
        "(includes start-up)"
    )
    for key, label in (
        ("change", "didChange -> publishDiagnostics"),
        ("completion", "completion round trip"),
    ):
        ms, goal = r[f"{key}_ms"], GOALS_MS[key]
        print(
            f"{label:34s} median {ms:7.1f} ms  max {r[f'{key}_max_ms']:7.1f} ms  "
            f"= {ms / goal:.2f} x the {goal:.0f} ms goal: {'met' if ms < goal else 'missed'}"
        )
    print(
        f"{'an edit making a syntax error':34s} median {r['broken_ms']:7.1f} ms  "
        f"= {r['broken_ms'] / GOALS_MS['change']:.2f} x the diagnostics goal "
        "(only the edited chunk is parsed again)"
    )
    print(
        f"{'burst (5 edits 30 ms apart)':34s} median {r['burst_ms']:7.1f} ms after the last edit "
        "(debounce included)"
    )


if __name__ == "__main__":
    main()
