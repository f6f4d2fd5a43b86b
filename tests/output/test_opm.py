"""OPM import (CCSDS 502.0-B-3, KVN): the state vector and covariance of a message, epochs in both
CCSDS forms, and every problem of a bad message reported at once with its line and column."""

from __future__ import annotations

import numpy as np
import pytest

from mis.stdlib.opm import COVARIANCE_KEYS, OpmError, parse_epoch, read_opm

# laid out as the standard's examples are: header, metadata, state vector, spacecraft, covariance
GOOD = """CCSDS_OPM_VERS = 3.0
COMMENT Translunar injection state of the coast scenario
CREATION_DATE = 2026-060T12:00:00
ORIGINATOR = MIS-TEST

COMMENT metadata
OBJECT_NAME = PROBE
OBJECT_ID = 2026-999A
CENTER_NAME = EARTH
REF_FRAME = ICRF
TIME_SYSTEM = UTC

COMMENT state vector
EPOCH = 2026-03-01T00:00:00.000
X = 6182.037261 [km]
Y = -2068.183615 [km]
Z = -880.406631 [km]
X_DOT = 1.889645198 [km/s]
Y_DOT = 9.446122846 [km/s]
Z_DOT = 5.170167732 [km/s]

MASS = 500.0 [kg]
SOLAR_RAD_AREA = 4.0 [m**2]
SOLAR_RAD_COEFF = 1.3

COV_REF_FRAME = ICRF
CX_X = 1.0e+00 [km**2]
CY_X = 1.0e-01 [km**2]
CY_Y = 4.0e+00 [km**2]
CZ_X = 2.0e-01 [km**2]
CZ_Y = 3.0e-01 [km**2]
CZ_Z = 2.5e-01 [km**2]
CX_DOT_X = 1.0e-04 [km**2/s]
CX_DOT_Y = 2.0e-04 [km**2/s]
CX_DOT_Z = 3.0e-05 [km**2/s]
CX_DOT_X_DOT = 1.0e-06 [km**2/s**2]
CY_DOT_X = 4.0e-05 [km**2/s]
CY_DOT_Y = 5.0e-05 [km**2/s]
CY_DOT_Z = 6.0e-05 [km**2/s]
CY_DOT_X_DOT = 1.0e-08 [km**2/s**2]
CY_DOT_Y_DOT = 2.5e-07 [km**2/s**2]
CZ_DOT_X = 7.0e-05 [km**2/s]
CZ_DOT_Y = 8.0e-05 [km**2/s]
CZ_DOT_Z = 9.0e-05 [km**2/s]
CZ_DOT_X_DOT = 2.0e-08 [km**2/s**2]
CZ_DOT_Y_DOT = 3.0e-08 [km**2/s**2]
CZ_DOT_Z_DOT = 4.0e-06 [km**2/s**2]

MAN_EPOCH_IGNITION = 2026-03-01T14:00:00
MAN_DURATION = 0.0 [s]
MAN_DELTA_MASS = -1.0 [kg]
MAN_REF_FRAME = RTN
MAN_DV_1 = 0.001 [km/s]
MAN_DV_2 = 0.0 [km/s]
MAN_DV_3 = 0.0 [km/s]
USER_DEFINED_MISSION = RAE-B
"""


def with_line(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


def problems(text: str) -> list[tuple[int, int, str]]:
    with pytest.raises(OpmError) as info:
        read_opm(text, "x.opm")
    return [(i.line, i.column, i.message) for i in info.value.issues]


def test_reads_the_state_vector_and_its_frame_and_time_system():
    opm = read_opm(GOOD)
    assert opm.epoch == "2026-03-01T00:00:00.000" and opm.time_system == "UTC"
    assert opm.frame == "ICRF" and opm.center == "Earth"
    assert opm.r_km == (6182.037261, -2068.183615, -880.406631)
    assert opm.v_km_s == (1.889645198, 9.446122846, 5.170167732)
    epoch, ts, frame, center, r, v, cov = opm  # the tuple form
    assert (epoch, ts, frame, center) == ("2026-03-01T00:00:00.000", "UTC", "ICRF", "Earth")


def test_covariance_terms_fill_the_symmetric_matrix_in_the_standard_order():
    p = np.array(read_opm(GOOD).covariance)
    assert p.shape == (6, 6) and np.array_equal(p, p.T)
    # the lower triangle row by row: C<row>_<column>
    assert p[1, 0] == 0.1 and p[2, 1] == 0.3 and p[3, 2] == 3e-5 and p[4, 3] == 1e-8 and p[5, 4] == 3e-8
    assert np.diag(p) == pytest.approx([1.0, 4.0, 0.25, 1e-6, 2.5e-7, 4e-6])
    assert len(COVARIANCE_KEYS) == 21 and COVARIANCE_KEYS[-1] == "CZ_DOT_Z_DOT"


def test_without_covariance_it_is_none_and_units_are_optional():
    covariance = (*COVARIANCE_KEYS, "COV_REF_FRAME")
    text = "\n".join(ln for ln in GOOD.splitlines() if ln.split(" ")[0] not in covariance)
    text = text.replace(" [km]", "").replace(" [km/s]", "")
    opm = read_opm(text)
    assert opm.covariance is None and opm.r_km[0] == 6182.037261


@pytest.mark.parametrize("text, iso", [
    ("2026-060T12:00:00", "2026-03-01T12:00:00"),  # day 60 of a common year is 1 March
    ("2024-060T00:00:00.5Z", "2024-02-29T00:00:00.5"),  # of a leap year, 29 February
    ("2024-366T23:59:60", "2024-12-31T23:59:60"),  # a leap second's label is accepted
    ("2026-03-01T00:00:00.000000Z", "2026-03-01T00:00:00.000000"),
])
def test_epochs_in_both_ccsds_forms(text, iso):
    assert parse_epoch(text) == iso


@pytest.mark.parametrize("text", ["2025-366T00:00:00", "2026-02-29T00:00:00", "2026-13-01T00:00:00",
                                  "2026-03-01 00:00:00", "2026-03-01T24:00:00", "26-03-01T00:00:00"])
def test_impossible_epochs_are_refused(text):
    with pytest.raises(ValueError):
        parse_epoch(text)


def test_every_problem_is_reported_with_its_line_and_column():
    text = with_line(GOOD, "X = 6182.037261 [km]", "X = 6182.03x [km]")
    text = with_line(text, "Y = -2068.183615 [km]", "Y = -2068183.615 [m]")
    text = with_line(text, "TIME_SYSTEM = UTC", "TIME_SYSTEM = LOCAL")
    text = with_line(text, "EPOCH = 2026-03-01T00:00:00.000", "EPOCH = 2026-02-30T00:00:00")
    text = with_line(text, "SOLAR_RAD_COEFF = 1.3", "SOLAR_RAD_COEF = 1.3")
    found = problems(text)
    assert [(line, col) for line, col, _ in found] == [(11, 15), (14, 9), (15, 5), (16, 19), (24, 1)]
    messages = " | ".join(m for _, _, m in found)
    for part in ("TIME_SYSTEM is not a CCSDS time system", "EPOCH: is not a date", "X is not a number",
                 "Y has a unit other than the standard's, which is [km]", "not a keyword of an OPM"):
        assert part in messages
    for text_of_the_file in ("LOCAL", "2026-02-30", "6182.03x", "[m]", "SOLAR_RAD_COEF"):
        assert text_of_the_file not in messages  # a diagnostic never echoes the file's content
    with pytest.raises(OpmError) as info:
        read_opm(text, "x.opm")
    assert str(info.value).startswith("x.opm: 5 problems:") and "line 14:9:" in str(info.value)


def test_a_missing_state_component_is_named():
    text = "\n".join(ln for ln in GOOD.splitlines() if not ln.startswith("Z_DOT"))
    ((line, _, message),) = problems(text)
    assert message == "missing Z_DOT (required in an OPM)" and line == len(text.splitlines()) + 1


def test_a_partial_covariance_is_refused_naming_the_missing_terms():
    text = "\n".join(ln for ln in GOOD.splitlines() if not ln.startswith(("CY_DOT_Z ", "CZ_DOT_Z_DOT")))
    ((line, _, message),) = problems(text)
    assert line == 27 and "missing CY_DOT_Z, CZ_DOT_Z_DOT" in message


def test_a_covariance_in_another_frame_is_refused():
    ((line, _, message),) = problems(with_line(GOOD, "COV_REF_FRAME = ICRF", "COV_REF_FRAME = RTN"))
    assert line == 26 and "COV_REF_FRAME differs from REF_FRAME" in message and "RTN" not in message


def test_a_covariance_that_is_not_positive_semidefinite_is_refused():
    ((_, _, message),) = problems(with_line(GOOD, "CY_X = 1.0e-01 [km**2]", "CY_X = 5.0e+00 [km**2]"))
    assert "not positive semi-definite" in message


@pytest.mark.parametrize("edit, expected", [
    (("CCSDS_OPM_VERS = 3.0\n", "COMMENT first\nCREATION_DATE = 2026-03-01T00:00:00\nCCSDS_OPM_VERS = 3.0\n"),
     "starts with CCSDS_OPM_VERS"),
    (("CCSDS_OPM_VERS = 3.0", "CCSDS_OPM_VERS = 4.0"), "a version this reader knows (1.0, 2.0, 3.0)"),
    (("X = 6182.037261 [km]", "X = 6182.037261 [km]\nX = 1 [km]"), "X given twice (first on line 15)"),
    (("ORIGINATOR = MIS-TEST", "originator = MIS-TEST"), "keywords are upper case (ORIGINATOR)"),
    (("ORIGINATOR = MIS-TEST", "ORIGINATOR MIS-TEST"), "expected 'KEYWORD = value'"),
    (("SOLAR_RAD_COEFF = 1.3", "ECCENTRICITY = -0.1"), "ECCENTRICITY cannot be negative"),
])
def test_structural_mistakes_are_explained(edit, expected):
    messages = " | ".join(m for _, _, m in problems(with_line(GOOD, *edit)))
    assert expected in messages


def test_the_state_and_covariance_equal_an_independent_readers():
    """Truth: ccsds-ndm-py's OPM reader (a maintained CCSDS NDM library) on the same message."""
    import ccsds_ndm

    ours = read_opm(GOOD)
    theirs = ccsds_ndm.Opm.from_str(GOOD).segment
    meta, data = theirs.metadata, theirs.data
    sv = data.state_vector
    assert ours.r_km == pytest.approx((sv.x, sv.y, sv.z), rel=1e-15)
    assert ours.v_km_s == pytest.approx((sv.x_dot, sv.y_dot, sv.z_dot), rel=1e-15)
    assert ours.epoch.startswith(str(sv.epoch)[:19])
    assert ours.frame == meta.ref_frame and ours.time_system == meta.time_system
    cov = data.covariance_matrix
    names = ("x", "y", "z", "x_dot", "y_dot", "z_dot")
    for i in range(6):
        for j in range(i + 1):
            assert ours.covariance[i][j] == pytest.approx(getattr(cov, f"c{names[i]}_{names[j]}"), rel=1e-15)
