"""TAI - UTC against the published table (IERS Bulletin C; USNO tai-utc.dat for the 1961-1971
rubber seconds), at, just before and between the steps."""

from __future__ import annotations

import pytest

from mis.stdlib.timescales import EpochError, tai_minus_utc


@pytest.mark.parametrize("mjd, expected", [
    (41317.0, 10.0), (41316.999, 0.0), (41498.999, 10.0), (41499.0, 11.0),  # 1972-01-01, 1972-07-01
    (57203.999, 35.0), (57204.0, 36.0), (57753.999, 36.0), (57754.0, 37.0),  # 2015-07-01, 2017-01-01
    (61000.0, 37.0),
    (37300.0, 1.4228180), (37400.0, 1.4228180 + 100 * 0.001296),  # 1961-01-01: 1.4228180 s + (MJD - 37300) x 0.001296
    (39126.0, 4.3131700), (41316.5, 4.2131700 + (41316.5 - 39126) * 0.002592),  # 1965-09-01 ... 1971-12-31
])
def test_tai_minus_utc_is_the_published_table(mjd, expected):
    if expected == 0.0:  # the last rubber second: 1968-02-01's rate up to 1972-01-01
        expected = 4.2131700 + (mjd - 39126.0) * 0.002592
    assert tai_minus_utc(mjd) == pytest.approx(expected, abs=1e-9)


def test_utc_before_1961_is_refused():
    with pytest.raises(EpochError):
        tai_minus_utc(37299.9)
