"""Time scales: UTC, TAI, TT, TDB, and ET (TDB seconds past J2000 = 2000-01-01T12:00:00 TDB).

Pure Python (no numpy), so the language server can resolve epochs for hover.

- UTC -> TAI: the leap-second table (IERS Bulletin C) from 1972; for 1961-1971 the USNO
  "rubber second" formulas TAI-UTC = a + (MJD - m) * b.
- TT = TAI + 32.184 s.
- TDB - TT: the two leading periodic terms of Fairhead & Bretagnon (1990),
  1.657e-3 sin g + 1.385e-5 sin 2g with g = 357.53 deg + 0.98560028 deg * (JD - 2451545),
  good to about 30 microseconds.
"""

from __future__ import annotations

import functools
import math
import re
from bisect import bisect_right
from dataclasses import dataclass

SCALES = ("UTC", "TAI", "TT", "TDB")
J2000_JD = 2451545.0
DAY = 86400.0
TT_MINUS_TAI = 32.184

# (MJD of the first UTC day it applies, TAI-UTC in s) for integral leap seconds since 1972
_LEAP_SECONDS: tuple[tuple[int, float], ...] = (
    (41317, 10.0), (41499, 11.0), (41683, 12.0), (42048, 13.0), (42413, 14.0), (42778, 15.0),
    (43144, 16.0), (43509, 17.0), (43874, 18.0), (44239, 19.0), (44786, 20.0), (45151, 21.0),
    (45516, 22.0), (46247, 23.0), (47161, 24.0), (47892, 25.0), (48257, 26.0), (48804, 27.0),
    (49169, 28.0), (49534, 29.0), (50083, 30.0), (50630, 31.0), (51179, 32.0), (53736, 33.0),
    (54832, 34.0), (56109, 35.0), (57204, 36.0), (57754, 37.0),
)

# USNO tai-utc.dat before 1972: (MJD from, a, m, b): TAI-UTC = a + (MJD - m) * b
_RUBBER: tuple[tuple[int, float, float, float], ...] = (
    (37300, 1.4228180, 37300.0, 0.001296), (37512, 1.3728180, 37300.0, 0.001296),
    (37665, 1.8458580, 37665.0, 0.0011232), (38334, 1.9458580, 37665.0, 0.0011232),
    (38395, 3.2401300, 38761.0, 0.001296), (38486, 3.3401300, 38761.0, 0.001296),
    (38639, 3.4401300, 38761.0, 0.001296), (38761, 3.5401300, 38761.0, 0.001296),
    (38820, 3.6401300, 38761.0, 0.001296), (38942, 3.7401300, 38761.0, 0.001296),
    (39004, 3.8401300, 38761.0, 0.001296), (39126, 4.3131700, 39126.0, 0.002592),
    (39887, 4.2131700, 39126.0, 0.002592),
)

_ISO = re.compile(
    r"(?P<y>\d{4})-(?P<mo>\d{2})-(?P<d>\d{2})"
    r"(?:[T ](?P<h>\d{2}):(?P<mi>\d{2})(?::(?P<s>\d{2}(?:\.\d+)?))?)?$"
)


class EpochError(ValueError):
    """A calendar epoch that cannot be read or converted; the message is user-facing."""


@dataclass(frozen=True, slots=True)
class Calendar:
    year: int
    month: int
    day: int
    hour: int = 0
    minute: int = 0
    second: float = 0.0


def parse_iso(text: str) -> Calendar:
    m = _ISO.match(text.strip())
    if m is None:
        raise EpochError(f"'{text}' is not an ISO-8601 epoch like 1973-06-10T12:15:00")
    cal = Calendar(
        int(m["y"]), int(m["mo"]), int(m["d"]),
        int(m["h"] or 0), int(m["mi"] or 0), float(m["s"] or 0.0),
    )
    if not (1 <= cal.month <= 12) or not (1 <= cal.day <= _days_in_month(cal.year, cal.month)):
        raise EpochError(f"'{text}' is not a valid calendar date")
    if cal.hour > 23 or cal.minute > 59 or cal.second >= 61.0:
        raise EpochError(f"'{text}' is not a valid time of day")
    return cal


def _days_in_month(year: int, month: int) -> int:
    if month == 2:
        leap = year % 4 == 0 and (year % 100 != 0 or year % 400 == 0)
        return 29 if leap else 28
    return 30 if month in (4, 6, 9, 11) else 31


def mjd_of_date(year: int, month: int, day: int) -> int:
    """Modified Julian Day number of 0h of a Gregorian date (Fliegel & Van Flandern)."""
    a = (14 - month) // 12
    y = year + 4800 - a
    m = month + 12 * a - 3
    jdn = day + (153 * m + 2) // 5 + 365 * y + y // 4 - y // 100 + y // 400 - 32045
    return jdn - 2400001


def date_of_mjd(mjd: int) -> tuple[int, int, int]:
    jdn = mjd + 2400001
    a = jdn + 32044
    b = (4 * a + 3) // 146097
    c = a - 146097 * b // 4
    d = (4 * c + 3) // 1461
    e = c - 1461 * d // 4
    m = (5 * e + 2) // 153
    day = e - (153 * m + 2) // 5 + 1
    month = m + 3 - 12 * (m // 10)
    year = 100 * b + d - 4800 + m // 10
    return year, month, day


_LEAP_STARTS = tuple(r[0] for r in _LEAP_SECONDS)  # both tables are in time order
_RUBBER_STARTS = tuple(r[0] for r in _RUBBER)


def tai_minus_utc(mjd_utc: float) -> float:
    """TAI - UTC in seconds at a UTC epoch given as MJD."""
    if mjd_utc < _RUBBER[0][0]:
        raise EpochError("UTC is not defined before 1961-01-01; give the epoch in TT or TDB")
    if mjd_utc < _LEAP_SECONDS[0][0]:
        entry = _RUBBER[bisect_right(_RUBBER_STARTS, mjd_utc) - 1]  # the last entry in force
        return entry[1] + (mjd_utc - entry[2]) * entry[3]
    return _LEAP_SECONDS[bisect_right(_LEAP_STARTS, mjd_utc) - 1][1]


def _leap_day(mjd: int) -> bool:
    """Whether the UTC day `mjd` ends with a positive leap second."""
    return any(start == mjd + 1 for start, _ in _LEAP_SECONDS[1:])


def tdb_minus_tt(jd_tt: float) -> float:
    g = math.radians(357.53 + 0.98560028 * (jd_tt - J2000_JD))
    return 1.657e-3 * math.sin(g) + 1.385e-5 * math.sin(2.0 * g)


def _seconds_of(cal: Calendar) -> tuple[int, float]:
    return mjd_of_date(cal.year, cal.month, cal.day), cal.hour * 3600.0 + cal.minute * 60.0 + cal.second


def to_et(text: str, scale: str | None = "UTC") -> float:
    """ET (TDB seconds past J2000) of an ISO-8601 epoch in the given scale."""
    scale = scale or "UTC"
    if scale not in SCALES:
        raise EpochError(f"unknown time scale '{scale}'; use one of {', '.join(SCALES)}")
    cal = parse_iso(text)
    mjd, sec = _seconds_of(cal)
    if cal.second >= 60.0 and (scale != "UTC" or not _leap_day(mjd)):
        raise EpochError(f"'{text}': second 60 exists only in a UTC day that ends with a leap second")
    if scale == "UTC":
        # TAI-UTC of the day itself: 23:59:60 still belongs to the day before the step
        sec += tai_minus_utc(mjd + min(sec, DAY - 1e-3) / DAY) + TT_MINUS_TAI
    elif scale == "TAI":
        sec += TT_MINUS_TAI
    # now (mjd, sec) is TT (or TDB, for scale TDB)
    tt_from_j2000 = (mjd - 51544) * DAY + sec - 43200.0
    if scale == "TDB":
        return tt_from_j2000
    return tt_from_j2000 + tdb_minus_tt(J2000_JD + tt_from_j2000 / DAY)


def et_to_tt(et: float) -> float:
    """TT seconds past J2000 for an ET (one fixed-point step inverts TDB-TT to < 1 ns)."""
    tt = et - tdb_minus_tt(J2000_JD + et / DAY)
    return et - tdb_minus_tt(J2000_JD + tt / DAY)


def et_to_utc(et: float) -> Calendar:
    """The UTC calendar epoch of an ET."""
    tai = et_to_tt(et) - TT_MINUS_TAI  # TAI seconds past J2000 (12:00 TT-based day count)
    guess = tai
    for _ in range(3):  # UTC = TAI - (TAI-UTC)(UTC): converges in two steps
        mjd_utc = 51544.5 + guess / DAY
        guess = tai - tai_minus_utc(mjd_utc)
    total = guess + 43200.0  # seconds from 2000-01-01T00:00:00 UTC-day-count
    days = math.floor(total / DAY)
    sec = total - days * DAY
    year, month, day = date_of_mjd(51544 + days)
    hour = int(sec // 3600)
    minute = int((sec - hour * 3600) // 60)
    return Calendar(year, month, day, hour, minute, sec - hour * 3600 - minute * 60)


@functools.lru_cache(maxsize=16384)
def et_to_iso(et: float, digits: int = 3) -> str:
    """ISO-8601 UTC text of an ET, e.g. '1973-06-10T12:15:00.000Z' (memoised: the records of every
    Monte Carlo sample label the same measurement epochs)."""
    cal = et_to_utc(et)
    sec = round(cal.second, digits)
    if sec >= 60.0:  # rounding carried into the next minute: recompute from a nudged epoch
        return et_to_iso(et + 0.5 * 10.0 ** (-digits), digits)
    whole = int(sec)
    frac = f"{sec - whole:.{digits}f}"[1:] if digits > 0 else ""
    return f"{cal.year:04d}-{cal.month:02d}-{cal.day:02d}T{cal.hour:02d}:{cal.minute:02d}:{whole:02d}{frac}Z"


def et_to_unix_ns(et: float) -> int:
    """POSIX time (ns, leap seconds not counted) of the UTC epoch of an ET."""
    cal = et_to_utc(et)
    days = mjd_of_date(cal.year, cal.month, cal.day) - 40587
    return int(round((days * DAY + cal.hour * 3600 + cal.minute * 60 + cal.second) * 1e9))
