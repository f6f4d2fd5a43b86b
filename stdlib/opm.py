"""Reading a CCSDS Orbit Parameter Message (OPM, CCSDS 502.0-B-3), KVN form, for an initial state.

Pure Python (no numpy): `mis check` and the language server read the OPM a scenario names
(`state opm "x.opm"`, resolved by interpreter/frontend/opm_state.py).

`read_opm(text)` returns the state vector and, when given, its covariance:
`Opm(epoch, time_system, frame, center, r_km, v_km_s, covariance)`. Every problem of the file is
reported at once in one `OpmError`, each with its line and column.

The subset read:
- KVN lines `KEYWORD = value [unit]`, blank lines and `COMMENT` lines; keywords upper case; a
  unit in brackets, if given, must be the standard's unit of the keyword;
- header: CCSDS_OPM_VERS (first; 1.0, 2.0 or 3.0), CREATION_DATE, ORIGINATOR, MESSAGE_ID;
- metadata: OBJECT_NAME, OBJECT_ID, CENTER_NAME, REF_FRAME, REF_FRAME_EPOCH, TIME_SYSTEM;
- the state vector EPOCH, X, Y, Z (km), X_DOT, Y_DOT, Z_DOT (km/s): required;
- the covariance: the 21 terms CX_X ... CZ_DOT_Z_DOT of the lower triangle (km**2, km**2/s,
  km**2/s**2), all or none, in REF_FRAME (a COV_REF_FRAME naming another frame, such as RTN, is
  refused), symmetric positive semi-definite;
- the osculating elements, spacecraft parameters, maneuvers (MAN_*, repeatable) and
  USER_DEFINED_* keywords are checked (numbers, units, epochs) and not returned.
Keyword order within the message is not enforced beyond CCSDS_OPM_VERS first.

Returned values: `epoch` the calendar epoch as ISO-8601 (a day-of-year epoch becomes month-day;
the fraction of seconds as written, no `Z`), `time_system` as written (UTC, TAI, TT, TDB, ...),
`frame` the REF_FRAME (ICRF, EME2000, ...), `center` the mis body name where CENTER_NAME is a
body mis knows (EARTH -> Earth), as written otherwise; `r_km`, `v_km_s` tuples; `covariance`
the full symmetric 6x6 (tuple of rows) or None.

Why a reader of its own beside ccsds-ndm-py (which the tests use as the independent reader of
the same messages, tests/output/test_opm.py): a scenario's `state opm` is read when it is
checked, in the front end, and every problem of a bad message must come back at once as a
positioned diagnostic that quotes nothing of the file (issue 20's file policy); the library
stops at its first error. Positive semi-definiteness is the pure-Python stdlib/psd.py test.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import NamedTuple

from mis.stdlib.bodies import BODIES
from mis.stdlib.psd import semi_definite

TIME_SYSTEMS = ("GMST", "GPS", "MET", "MRT", "SCLK", "TAI", "TCB", "TDB", "TCG", "TT", "UT1", "UTC")
VERSIONS = ("1.0", "2.0", "3.0")

_TEXT, _EPOCH, _NUMBER = "text", "epoch", "number"
_AXES = ("X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT")
COVARIANCE_KEYS = tuple(f"C{_AXES[i]}_{_AXES[j]}" for i in range(6) for j in range(i + 1))


def _cov_unit(i: int, j: int) -> str:
    return ("km**2", "km**2/s", "km**2/s**2")[(i >= 3) + (j >= 3)]


# keyword -> (value type, unit or None)
KEYWORDS: dict[str, tuple[str, str | None]] = {
    "CCSDS_OPM_VERS": (_TEXT, None), "CREATION_DATE": (_EPOCH, None), "ORIGINATOR": (_TEXT, None),
    "MESSAGE_ID": (_TEXT, None),
    "OBJECT_NAME": (_TEXT, None), "OBJECT_ID": (_TEXT, None), "CENTER_NAME": (_TEXT, None),
    "REF_FRAME": (_TEXT, None), "REF_FRAME_EPOCH": (_EPOCH, None), "TIME_SYSTEM": (_TEXT, None),
    "EPOCH": (_EPOCH, None), "X": (_NUMBER, "km"), "Y": (_NUMBER, "km"), "Z": (_NUMBER, "km"),
    "X_DOT": (_NUMBER, "km/s"), "Y_DOT": (_NUMBER, "km/s"), "Z_DOT": (_NUMBER, "km/s"),
    "SEMI_MAJOR_AXIS": (_NUMBER, "km"), "ECCENTRICITY": (_NUMBER, None), "INCLINATION": (_NUMBER, "deg"),
    "RA_OF_ASC_NODE": (_NUMBER, "deg"), "ARG_OF_PERICENTER": (_NUMBER, "deg"),
    "TRUE_ANOMALY": (_NUMBER, "deg"), "MEAN_ANOMALY": (_NUMBER, "deg"), "GM": (_NUMBER, "km**3/s**2"),
    "MASS": (_NUMBER, "kg"), "SOLAR_RAD_AREA": (_NUMBER, "m**2"), "SOLAR_RAD_COEFF": (_NUMBER, None),
    "DRAG_AREA": (_NUMBER, "m**2"), "DRAG_COEFF": (_NUMBER, None),
    "COV_REF_FRAME": (_TEXT, None),
    **{f"C{_AXES[i]}_{_AXES[j]}": (_NUMBER, _cov_unit(i, j)) for i in range(6) for j in range(i + 1)},
    "MAN_EPOCH_IGNITION": (_EPOCH, None), "MAN_DURATION": (_NUMBER, "s"), "MAN_DELTA_MASS": (_NUMBER, "kg"),
    "MAN_REF_FRAME": (_TEXT, None), "MAN_DV_1": (_NUMBER, "km/s"), "MAN_DV_2": (_NUMBER, "km/s"),
    "MAN_DV_3": (_NUMBER, "km/s"),
}
REQUIRED = ("CCSDS_OPM_VERS", "CREATION_DATE", "ORIGINATOR", "OBJECT_NAME", "OBJECT_ID", "CENTER_NAME",
            "REF_FRAME", "TIME_SYSTEM", "EPOCH", "X", "Y", "Z", "X_DOT", "Y_DOT", "Z_DOT")

_LINE = re.compile(r"(?P<key>[A-Za-z0-9_]+)\s*=\s*(?P<value>.*?)\s*$")
_UNIT = re.compile(r"^(?P<value>.*?)\s*\[(?P<unit>[^\]]*)\]$")
_NUMBER_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][+-]?\d+)?")
_CALENDAR = re.compile(r"(\d{4})-(\d{2})-(\d{2})T(\d{2}):(\d{2}):(\d{2})(\.\d+)?Z?")
_ORDINAL = re.compile(r"(\d{4})-(\d{3})T(\d{2}):(\d{2}):(\d{2})(\.\d+)?Z?")


@dataclass(frozen=True)
class OpmIssue:
    line: int  # 1-based
    column: int  # 1-based
    message: str

    def __str__(self) -> str:
        return f"line {self.line}:{self.column}: {self.message}"


class OpmError(ValueError):
    """An OPM that cannot be read; `issues` lists every problem with its position."""

    def __init__(self, issues: list[OpmIssue], name: str = "OPM"):
        self.issues = issues
        super().__init__(f"{name}: " + "; ".join(map(str, issues)) if len(issues) == 1 else
                         f"{name}: {len(issues)} problems:\n" + "\n".join(f"  {i}" for i in issues))


class Opm(NamedTuple):
    epoch: str
    time_system: str
    frame: str
    center: str
    r_km: tuple[float, float, float]
    v_km_s: tuple[float, float, float]
    covariance: tuple[tuple[float, ...], ...] | None


def _leap(year: int) -> bool:
    return year % 4 == 0 and (year % 100 != 0 or year % 400 == 0)


def parse_epoch(text: str) -> str:
    """A CCSDS epoch (calendar or day-of-year form) as ISO-8601 calendar text; ValueError if it is not one."""
    days_in = [31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31]
    m = _CALENDAR.fullmatch(text)
    if m:
        year, month, day = int(m[1]), int(m[2]), int(m[3])
        hms, frac = m.groups()[3:6], m[7] or ""
    else:
        m = _ORDINAL.fullmatch(text)
        if not m:
            raise ValueError(f"'{text}' is not a CCSDS epoch "
                             "(YYYY-MM-DDThh:mm:ss[.d] or YYYY-DDDThh:mm:ss[.d])")
        year, doy = int(m[1]), int(m[2])
        if not 1 <= doy <= (366 if _leap(year) else 365):
            raise ValueError(f"'{text}': day of year {doy} does not exist in {year}")
        month, day = 1, doy
        while day > days_in[month - 1] + (month == 2 and _leap(year)):
            day -= days_in[month - 1] + (month == 2 and _leap(year))
            month += 1
        hms, frac = m.groups()[2:5], m[6] or ""
    if not 1 <= month <= 12 or not 1 <= day <= days_in[month - 1] + (month == 2 and _leap(year)):
        raise ValueError(f"'{text}': {year:04d}-{month:02d}-{day:02d} is not a date")
    hour, minute, second = (int(c) for c in hms)
    if hour > 23 or minute > 59 or second > 60:
        raise ValueError(f"'{text}': {hour:02d}:{minute:02d}:{second:02d} is not a time of day")
    return f"{year:04d}-{month:02d}-{day:02d}T{hour:02d}:{minute:02d}:{second:02d}{frac}"


def _issue(issues: list[OpmIssue], line: int, column: int, message: str) -> None:
    issues.append(OpmIssue(line, column, message))


def _bad(issues: list[OpmIssue], bad: set[str], key: str, line: int, column: int, message: str) -> None:
    """A keyword whose value is unusable: reported once, and not again as missing."""
    bad.add(key)
    _issue(issues, line, column, message)


def read_opm(text: str, name: str = "OPM") -> Opm:
    """The state (and covariance) of an OPM in KVN form; OpmError listing every problem otherwise."""
    issues: list[OpmIssue] = []
    bad: set[str] = set()
    values: dict[str, str | float] = {}
    where: dict[str, tuple[int, int]] = {}  # keyword -> (line, value column)
    lines = kvn_lines(text)
    first = True
    for n, raw in enumerate(lines, start=1):
        stripped = raw.strip()
        indent = len(raw) - len(raw.lstrip()) + 1
        if not stripped or re.match(r"COMMENT(\s|$)", stripped):
            continue
        m = _LINE.fullmatch(stripped)
        if m is None:
            _issue(issues, n, indent, "expected 'KEYWORD = value', a COMMENT or a blank line")
            continue
        key, value = m["key"], m["value"]
        column = indent + m.start("value")
        if key != key.upper():
            _issue(issues, n, indent, f"keywords are upper case ({key.upper()})" if key.upper() in KEYWORDS
                   else "keywords are upper case")
            key = key.upper()
        if first and key != "CCSDS_OPM_VERS":
            _issue(issues, n, indent, "an OPM starts with CCSDS_OPM_VERS"
                   + (f", not {key}" if key in KEYWORDS else ""))
        first = False
        if key.startswith("USER_DEFINED_"):
            continue
        if key not in KEYWORDS:
            _issue(issues, n, indent, "not a keyword of an OPM")
            continue
        if key in values and not key.startswith("MAN_"):
            _issue(issues, n, indent, f"{key} given twice (first on line {where[key][0]})")
            continue
        kind, unit = KEYWORDS[key]
        u = _UNIT.fullmatch(value)
        if u is not None:
            value = u["value"]
            if unit is None or u["unit"].strip().lower() != unit.lower():
                expected = f"[{unit}]" if unit else "no unit"
                _bad(issues, bad, key, n, indent + m.start("value") + u.start("unit"),
                     f"{key} has a unit other than the standard's, which is {expected}")
                continue
        if not value:
            _bad(issues, bad, key, n, column, f"{key} has no value")
            continue
        if kind == _NUMBER:
            if not _NUMBER_RE.fullmatch(value):
                _bad(issues, bad, key, n, column, f"{key} is not a number")
                continue
            values[key] = float(value.replace("d", "e").replace("D", "e"))
        elif kind == _EPOCH:
            try:
                values[key] = parse_epoch(value)
            except ValueError as e:
                _bad(issues, bad, key, n, column, f"{key}: {_without_text(str(e))}")
                continue
        else:
            values[key] = value
        where[key] = (n, column)
    end = len(lines) + 1
    for key in REQUIRED:
        if key not in values and key not in bad:
            _issue(issues, end, 1, f"missing {key} (required in an OPM)")
    _check_values(values, where, issues)
    covariance = _covariance(values, where, issues, end)
    if issues:
        raise OpmError(sorted(issues, key=lambda i: (i.line, i.column)), name)
    center = str(values["CENTER_NAME"])
    return Opm(str(values["EPOCH"]), str(values["TIME_SYSTEM"]), str(values["REF_FRAME"]),
               next((b for b in BODIES if b.upper() == center.upper()), center),
               tuple(float(values[k]) for k in ("X", "Y", "Z")),  # type: ignore[arg-type]
               tuple(float(values[k]) for k in ("X_DOT", "Y_DOT", "Z_DOT")),  # type: ignore[arg-type]
               covariance)


def _check_values(values: dict[str, str | float], where: dict[str, tuple[int, int]], issues: list[OpmIssue],
                  ) -> None:
    version = values.get("CCSDS_OPM_VERS")
    if version is not None and version not in VERSIONS:
        _issue(issues, *where["CCSDS_OPM_VERS"],
               f"CCSDS_OPM_VERS is not a version this reader knows ({', '.join(VERSIONS)})")
    ts = values.get("TIME_SYSTEM")
    if ts is not None and ts not in TIME_SYSTEMS:
        _issue(issues, *where["TIME_SYSTEM"], "TIME_SYSTEM is not a CCSDS time system "
               f"({', '.join(TIME_SYSTEMS)})")
    if "TRUE_ANOMALY" in values and "MEAN_ANOMALY" in values:
        _issue(issues, *where["MEAN_ANOMALY"], "give TRUE_ANOMALY or MEAN_ANOMALY, not both")
    e = values.get("ECCENTRICITY")
    if isinstance(e, float) and e < 0:
        _issue(issues, *where["ECCENTRICITY"], "ECCENTRICITY cannot be negative")


def _covariance(values: dict[str, str | float], where: dict[str, tuple[int, int]], issues: list[OpmIssue],
                end: int) -> tuple[tuple[float, ...], ...] | None:
    given = [k for k in COVARIANCE_KEYS if k in values]
    if not given:
        if "COV_REF_FRAME" in values:
            _issue(issues, *where["COV_REF_FRAME"],
                   "COV_REF_FRAME without the covariance terms CX_X ... CZ_DOT_Z_DOT")
        return None
    line, column = min(where[k] for k in given)
    missing = [k for k in COVARIANCE_KEYS if k not in values]
    if missing:
        _issue(issues, line, column, "the covariance needs all 21 terms of its lower triangle; missing "
               + ", ".join(missing))
        return None
    frame, cov_frame = values.get("REF_FRAME"), values.get("COV_REF_FRAME")
    if cov_frame is not None and cov_frame != frame:
        _issue(issues, *where["COV_REF_FRAME"], "COV_REF_FRAME differs from REF_FRAME: "
               "give the covariance in REF_FRAME (other frames are not supported)")
        return None
    p = [[0.0] * 6 for _ in range(6)]
    for i in range(6):
        for j in range(i + 1):
            p[i][j] = p[j][i] = float(values[f"C{_AXES[i]}_{_AXES[j]}"])
    if not semi_definite(p):
        _issue(issues, line, column, "the covariance is not positive semi-definite (no state errors have "
               "these variances and correlations)")
        return None
    return tuple(tuple(row) for row in p)


def kvn_lines(text: str) -> list[str]:
    """The lines of a KVN text, ended by LF, CR LF or CR only (str.splitlines would also end
    them at form feeds, vertical tabs, U+0085, U+2028 and others, and misnumber the lines)."""
    lines = re.split(r"\r\n|\r|\n", text)
    return lines[:-1] if lines and lines[-1] == "" else lines


def _without_text(message: str) -> str:
    """A `parse_epoch` message without the quoted text of the file (diagnostics never echo a
    file's content): "'2026-02-30T00:00:00': 2026-02-30 is not a date" -> "not a date"."""
    for tail in ("is not a date", "is not a time of day", "does not exist in"):
        if tail in message:
            return "day of year does not exist in that year" if tail == "does not exist in" else tail
    return "not a CCSDS epoch (YYYY-MM-DDThh:mm:ss[.d] or YYYY-DDDThh:mm:ss[.d])"


def locate(text: str, keyword: str) -> tuple[int, int] | None:
    """The line and column (1-based) of a keyword's value in an OPM's text (its first occurrence)."""
    for n, raw in enumerate(kvn_lines(text), start=1):
        m = _LINE.fullmatch(raw.strip())
        if m is not None and m["key"].upper() == keyword:
            return n, len(raw) - len(raw.lstrip()) + 1 + m.start("value")
    return None
