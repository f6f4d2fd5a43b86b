"""A reader of CCSDS Tracking Data Messages in KVN (CCSDS 503.0-B-2 §3-§4), written from the
standard (not from mis's writer, interpreter/output/tdm.py): the header (`CCSDS_TDM_VERS` and
keywords up to the first `META_START`), then segments of `META_START` .. `META_STOP` (`KEY =
value` metadata) followed by `DATA_START` .. `DATA_STOP` (`KEYWORD = epoch value` tracking data
lines). COMMENT lines and blank lines are skipped anywhere. Every problem is an issue at its line
and column; the issues never quote the file's values beyond the keyword at fault.

Pure Python: the interpretation of the data (participants, units, time systems) is the caller's
(interpreter/frontend/tdm_data.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

VERSIONS = ("1.0", "2.0")


@dataclass(frozen=True)
class TdmIssue:
    line: int
    column: int
    message: str


class TdmError(ValueError):
    """A text that is not a TDM in KVN, with its issues (line, column, message)."""

    def __init__(self, issues: list[TdmIssue]):
        super().__init__("; ".join(f"{i.line}:{i.column}: {i.message}" for i in issues))
        self.issues = issues


@dataclass(frozen=True)
class DataLine:
    keyword: str
    epoch: str
    value: float
    line: int


@dataclass
class Segment:
    meta: dict[str, str] = field(default_factory=dict)
    where: dict[str, int] = field(default_factory=dict)  # metadata keyword -> line
    data: list[DataLine] = field(default_factory=list)
    line: int = 0  # the META_START line


@dataclass
class Tdm:
    version: str
    header: dict[str, str]
    segments: list[Segment]


def _lines(text: str) -> list[tuple[int, str]]:
    out = []
    for n, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if s and not s.startswith("COMMENT"):
            out.append((n, s))
    return out


def _key_value(n: int, s: str, issues: list[TdmIssue]) -> tuple[str, str] | None:
    key, eq, value = s.partition("=")
    if not eq or not key.strip():
        issues.append(TdmIssue(n, 1, "expected `KEYWORD = value`"))
        return None
    return key.strip().upper(), value.strip()


def read_tdm(text: str) -> Tdm:
    """The message's header and segments; TdmError with every problem found."""
    lines, issues = _lines(text), []
    if not lines:
        raise TdmError([TdmIssue(1, 1, "empty file: a TDM starts with CCSDS_TDM_VERS")])
    kv = _key_value(*lines[0], issues)
    if kv is None or kv[0] != "CCSDS_TDM_VERS":
        raise TdmError([TdmIssue(lines[0][0], 1, "a TDM starts with `CCSDS_TDM_VERS = 2.0`")])
    version = kv[1]
    if version not in VERSIONS:
        issues.append(TdmIssue(lines[0][0], 1, f"CCSDS_TDM_VERS {version[:20]} is not {' or '.join(VERSIONS)}"))
    header: dict[str, str] = {}
    i = 1
    while i < len(lines) and lines[i][1] != "META_START":
        kv = _key_value(*lines[i], issues)
        if kv is not None:
            header[kv[0]] = kv[1]
        i += 1
    segments: list[Segment] = []
    while i < len(lines):
        i = _segment(lines, i, segments, issues)
    if not segments and not issues:
        issues.append(TdmIssue(lines[-1][0], 1, "no segment: expected META_START"))
    if issues:
        raise TdmError(issues)
    return Tdm(version, header, segments)


def _segment(lines: list[tuple[int, str]], i: int, segments: list[Segment], issues: list[TdmIssue]) -> int:
    """Read the segment starting at lines[i] (META_START); the index after its DATA_STOP."""
    n, s = lines[i]
    if s != "META_START":
        issues.append(TdmIssue(n, 1, "expected META_START"))
        return len(lines)
    seg = Segment(line=n)
    i += 1
    while i < len(lines) and lines[i][1] not in ("META_STOP", "DATA_START", "META_START"):
        kv = _key_value(*lines[i], issues)
        if kv is not None:
            seg.meta[kv[0]], seg.where[kv[0]] = kv[1], lines[i][0]
        i += 1
    if i >= len(lines) or lines[i][1] != "META_STOP":
        issues.append(TdmIssue(lines[min(i, len(lines) - 1)][0], 1, "expected META_STOP"))
        return len(lines)
    if i + 1 >= len(lines) or lines[i + 1][1] != "DATA_START":
        issues.append(TdmIssue(lines[i][0], 1, "expected DATA_START after META_STOP"))
        return len(lines)
    i += 2
    while i < len(lines) and lines[i][1] not in ("DATA_STOP", "META_START"):
        _data_line(*lines[i], seg, issues)
        i += 1
    if i >= len(lines) or lines[i][1] != "DATA_STOP":
        issues.append(TdmIssue(lines[min(i, len(lines) - 1)][0], 1, "expected DATA_STOP"))
        return len(lines)
    segments.append(seg)
    return i + 1


def _data_line(n: int, s: str, seg: Segment, issues: list[TdmIssue]) -> None:
    kv = _key_value(n, s, issues)
    if kv is None:
        return
    parts = kv[1].split()
    if len(parts) != 2:
        issues.append(TdmIssue(n, s.index("=") + 2, f"{kv[0]}: expected `epoch value`"))
        return
    try:
        value = float(parts[1])
    except ValueError:
        issues.append(TdmIssue(n, s.rindex(parts[1]) + 1, f"{kv[0]}: the value is not a number"))
        return
    seg.data.append(DataLine(kv[0], parts[0], value, n))
