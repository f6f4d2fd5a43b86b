"""The file policy: which files a scenario may read, and how they are read.

A scenario names files (`state opm "x.opm"`); a scenario is also text from anyone (a shared
repository, a pull request checked in CI, a file opened in an editor). So a name a scenario
gives is read only if

- it resolves (after `..` and every symlink, `os.path.realpath`) inside one of the policy's
  roots: the scenario's own folder tree, and the folders the user grants (`--allow-read DIR`
  on `mis check`, `run` and `export`; the workspace folders in the language server, where a
  document outside every workspace folder reads no files at all);
- it is a regular file (never a directory, device, FIFO or socket: checked with `stat` before
  it is opened, opened with O_NONBLOCK so that a FIFO swapped in cannot block, and checked
  again with `fstat` on the open descriptor, which must be the file first checked);
- it holds at most `MAX_BYTES` (16 MiB), read with a bounded read (a file that grows while
  it is read is refused, never read without end).

A name outside the roots is refused before anything is looked up, so that a scenario cannot
even learn whether a file outside exists. The messages name the file and the rule, never the
file's content (`read_named`: the one way a scenario's OPM, TDM or gravity file is read and its
errors reported). Pure Python, no state: a `FilePolicy` is a value the caller passes down.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mis.grammar.diagnostics import Diagnostic, Span

MAX_BYTES = 16 * 1024 * 1024  # the largest file a scenario reads (and the largest scenario file)
CLI_GRANT = "grant a folder with `--allow-read DIR` (mis check, run, export)"
LSP_GRANT = "the language server reads files inside the workspace folders only; open the folder " \
            "that holds the scenario and its files as a workspace"

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


class FileRefused(Exception):
    """A file a scenario names that is not read: `message` and `hints`, without its content."""

    def __init__(self, message: str, hints: tuple[str, ...] = (), reason: str = "refused"):
        super().__init__(message)
        self.message, self.hints, self.reason = message, hints, reason


@dataclass(frozen=True)
class FilePolicy:
    """Where relative names start (`folder`) and the real folders files may be read from."""

    folder: Path
    roots: tuple[Path, ...]
    grant: str = CLI_GRANT  # how the user grants a folder, for the hint of a refusal
    max_bytes: int = MAX_BYTES

    @classmethod
    def for_scenario(cls, path: str, allow: Iterable[str | Path] = ()) -> FilePolicy:
        """The policy of a scenario file at `path` (for a text without a file, `<input>`: the
        current directory) and the folders `allow` the user grants."""
        folder = Path.cwd() if path.startswith("<") else Path(path).parent
        return cls(folder, tuple(_real(p) for p in (folder, *allow)))

    @classmethod
    def for_workspace(cls, path: str | None, folders: Iterable[str | Path]) -> FilePolicy:
        """The language server's policy for a document at `path` (None: not a file): its folder
        if it lies inside one of the workspace `folders`, which are then the roots; else none."""
        roots = tuple(_real(f) for f in folders if "\0" not in str(f))
        if path is None or path.startswith("<") or "\0" in path:
            return cls(Path("/nonexistent"), (), LSP_GRANT)
        folder = Path(path).parent
        inside = any(_inside(_real(folder), r) for r in roots)
        return cls(folder, roots if inside else (), LSP_GRANT)

    def read_text(self, name: str, what: str = "file") -> str:
        """The UTF-8 text of the file a scenario names, or FileRefused saying why not."""
        if "\0" in name:  # no file has one; os.path would raise ValueError
            raise FileRefused("a file name cannot hold a NUL character", reason="name")
        path = Path(name) if os.path.isabs(name) else self.folder / name
        real = Path(os.path.realpath(path))
        if not any(_inside(real, r) for r in self.roots):
            where = "the scenario's folder" if self.roots else "any folder the language server may read"
            raise FileRefused(f"{name} is outside {where}: mis reads only files inside the scenario's "
                              "folder tree and the folders granted to it", (self.grant,), "outside")
        data = read_regular(real, name, what, self.max_bytes)
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError as ex:
            raise FileRefused(f"{name} is not {_a(what)}: not UTF-8 text (byte {ex.start})",
                              reason="encoding") from None


def read_named(policy: FilePolicy, name: str, what: str, span: Span | None, code: str,
               parse: Callable[[str], Any], errors: type[Exception], diags: list[Diagnostic],
               file_what: str | None = None) -> tuple[Any, str] | None:
    """The file a scenario names, read under `policy` and parsed by `parse(text)`: (parsed, text),
    or None with a diagnostic at `span` (code `code`) for a refusal or for the parse errors
    (`errors`, whose `issues` carry line, column and message), naming the file, lines and
    columns, never its content. `what` names the format ("OPM", "TDM"); `file_what` the file
    in a refusal (default "WHAT file")."""
    try:
        text = policy.read_text(name, file_what or f"{what} file")
    except FileRefused as ex:
        hints = ex.hints
        if ex.reason == "missing":
            hints = (f"looked for {(policy.folder / name).resolve()} (relative to the scenario's folder)",)
        diags.append(Diagnostic(ex.message, span, code=code, hints=hints))
        return None
    try:
        return parse(text), text
    except errors as ex:
        issues = ex.issues  # type: ignore[attr-defined]
        n = len(issues)
        diags.append(Diagnostic(f"{name} is not a usable {what}: {n} problem{'s' if n > 1 else ''}", span,
                                code=code, hints=tuple(f"{name}:{i.line}:{i.column}: {i.message}" for i in issues)))
        return None


def read_regular(path: Path, name: str, what: str = "file", max_bytes: int = MAX_BYTES) -> bytes:
    """The bytes of a regular file of at most `max_bytes`, read without blocking on a FIFO or
    a device and without reading more than `max_bytes + 1` bytes; FileRefused otherwise."""
    try:
        before = os.stat(path)
    except FileNotFoundError:
        raise FileRefused(f"no such {what}: {name}", (f"looked for {path}",), "missing") from None
    except OSError as ex:
        raise FileRefused(f"cannot read the {what} {name}: {ex.strerror}", reason="os") from None
    _regular(before, name, what)
    if before.st_size > max_bytes:
        raise FileRefused(f"{name} is too large ({before.st_size} bytes): a {what} read by mis holds at "
                          f"most {max_bytes // (1024 * 1024)} MiB", reason="large")
    flags = os.O_RDONLY
    for flag in ("O_NONBLOCK", "O_NOFOLLOW", "O_CLOEXEC"):  # not all on every system
        flags |= getattr(os, flag, 0)
    try:
        fd = os.open(path, flags)
    except OSError as ex:
        raise FileRefused(f"cannot read the {what} {name}: {ex.strerror}", reason="os") from None
    try:
        now = os.fstat(fd)
        _regular(now, name, what)
        if (now.st_dev, now.st_ino) != (before.st_dev, before.st_ino):
            raise FileRefused(f"{name} changed while it was opened; not read", reason="changed")
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > max_bytes:
            raise FileRefused(f"{name} is too large (more than {max_bytes} bytes): a {what} read by mis "
                              f"holds at most {max_bytes // (1024 * 1024)} MiB", reason="large")
        return b"".join(chunks)
    except OSError as ex:
        raise FileRefused(f"cannot read the {what} {name}: {ex.strerror}", reason="os") from None
    finally:
        os.close(fd)


def _regular(st: os.stat_result, name: str, what: str) -> None:
    if stat.S_ISREG(st.st_mode):
        return
    kind = next((k for test, k in _KINDS if test(st.st_mode)), "not a regular file")
    raise FileRefused(f"{name} is {kind}, not {_a(what)}: mis reads regular files only",
                      reason="directory" if stat.S_ISDIR(st.st_mode) else "special")


def _a(what: str) -> str:
    return f"{'an' if what[:1] in 'AEIOUaeiou' else 'a'} {what}"


def _real(p: str | Path) -> Path:
    return Path(os.path.realpath(p))


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents
