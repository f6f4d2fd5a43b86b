"""Reference frames: ICRF, ecliptic J2000, IAU body equatorial frames, Earth-fixed.

Conventions (hold for every function here):

- The inertial frame is the ICRF. The Earth-fixed frame is the ITRF by IAU 2006/2000A with the
  IERS EOP (mis.stdlib.earth_orientation, the default, frame bias included); the STEAP-era
  model ``iau1976`` here takes the ICRF equal to EME2000 (mean equator and equinox of J2000),
  ignoring the frame bias between them (~20 mas, < 1 m on the Earth's surface).
- A frame is given by the rotation matrix R from ICRF components to its own: ``x_frame = R @ x_icrf``.
  A time-varying frame also has dR/dt (per second), so ``v_frame = R @ v + dR/dt @ x``.
- ``r1``, ``r3`` are frame (passive) rotations about x, z, as R1, R3 in the IERS Conventions and
  Vallado's ROT1, ROT3: ``r3(a) = [[cos a, sin a, 0], [-sin a, cos a, 0], [0, 0, 1]]``.
- Time is ET (TDB seconds past J2000), lengths km, angles radians, rates per second.
- A body-centred inertial frame has the ICRF axes and another origin.

Sources: Archinal et al., "Report of the IAU Working Group on Cartographic Coordinates and Rotational
Elements: 2009", Celest. Mech. Dyn. Astr. 109 (2011) 101-135, for the Sun, Earth, Moon and Mars (the
2015 report, CMDA 130:22 (2018), adds periodic terms to Mars that are not used here); Lieske et al.
(1977) for IAU 1976 precession; Seidelmann (1982) for the IAU 1980 nutation; Aoki et al. (1982) for
GMST (IAU 1982); NIMA TR8350.2 for WGS-84.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from mis.stdlib.timescales import DAY, J2000_JD, TT_MINUS_TAI, tai_minus_utc, tdb_minus_tt

ARCSEC = math.pi / (180.0 * 3600.0)
DEG = math.pi / 180.0
CENTURY = 36525.0 * DAY  # Julian century, s
OBLIQUITY_J2000 = 84381.448 * ARCSEC  # IAU 1976 mean obliquity of the ecliptic at J2000, rad
WGS84_A = 6378.137  # km, WGS-84 semi-major axis (NIMA TR8350.2)
WGS84_F = 1.0 / 298.257223563  # WGS-84 flattening


# --- elementary rotations -----------------------------------------------------------------------


def _rot(axis: int, angle: float) -> np.ndarray:
    """Frame rotation by `angle` about coordinate axis 0, 1 or 2 (IERS R1, R2, R3)."""
    c, s = math.cos(angle), math.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, s, -s, c
    return m


def _rot_derivative(axis: int, angle: float) -> np.ndarray:
    """d/d(angle) of ``_rot(axis, angle)``."""
    c, s = math.cos(angle), math.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    m = np.zeros((3, 3))
    m[i, i], m[i, j], m[j, i], m[j, j] = -s, c, -c, -s
    return m


def r1(angle: float) -> np.ndarray:
    return _rot(0, angle)


def r3(angle: float) -> np.ndarray:
    return _rot(2, angle)


def _chain(factors: list[tuple[int, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """R = M1 M2 ... Mn of frame rotations (axis, angle, angle rate) and its exact time derivative."""
    mats = [_rot(axis, angle) for axis, angle, _ in factors]
    rmat = np.eye(3)
    for m in mats:
        rmat = rmat @ m
    rdot = np.zeros((3, 3))
    for k, (axis, angle, rate) in enumerate(factors):
        term = np.eye(3)
        for i, m in enumerate(mats):
            term = term @ (rate * _rot_derivative(axis, angle) if i == k else m)
        rdot += term
    return rmat, rdot


# --- inertial frames ----------------------------------------------------------------------------


def ecliptic_j2000() -> np.ndarray:
    """ICRF -> mean ecliptic and equinox of J2000: R1(eps), eps = 84381.448" (IAU 1976).

    The ecliptic pole in ICRF is the third row, [0, -sin eps, cos eps].
    """
    return r1(OBLIQUITY_J2000)


# --- IAU/IAG WGCCRE rotation models ---------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class IauRotation:
    """A WGCCRE rotation model (Archinal et al. 2011, Tables 1 and 2), angles in degrees:

    alpha0 = ra[0] + ra[1] T + sum ra_sin_i sin E_i
    delta0 = dec[0] + dec[1] T + sum dec_cos_i cos E_i
    W      = w[0] + w[1] d + w[2] d^2 + sum w_sin_i sin E_i,   E_i = e0_i + e1_i d,

    with d days and T Julian centuries of TDB past J2000.
    """

    ra: tuple[float, float]
    dec: tuple[float, float]
    w: tuple[float, float, float]
    e0: tuple[float, ...] = ()
    e1: tuple[float, ...] = ()  # deg/day
    ra_sin: tuple[float, ...] = ()
    dec_cos: tuple[float, ...] = ()
    w_sin: tuple[float, ...] = ()


IAU_ROTATION: MappingProxyType[str, IauRotation] = MappingProxyType({
    # Archinal et al. (2011) Table 1
    "Sun": IauRotation((286.13, 0.0), (63.87, 0.0), (84.176, 14.1844000, 0.0)),
    # the IAU Earth model: good to ~0.1 deg; ground stations use earth_fixed_and_rate()
    "Earth": IauRotation((0.00, -0.641), (90.00, -0.557), (190.147, 360.9856235, 0.0)),
    # IAU 2009 Mars (the 2015 report adds periodic terms of < 0.01 deg in the pole)
    "Mars": IauRotation((317.68143, -0.1061), (52.88650, -0.0609), (176.630, 350.89198226, 0.0)),
    # Archinal et al. (2011) Table 2, the full Moon model with E1..E13 (mean Earth / polar axis)
    "Moon": IauRotation(
        (269.9949, 0.0031), (66.5392, 0.0130), (38.3213, 13.17635815, -1.4e-12),
        e0=(125.045, 250.089, 260.008, 176.625, 357.529, 311.589, 134.963,
            276.617, 34.226, 15.134, 119.743, 239.961, 25.053),
        e1=(-0.0529921, -0.1059842, 13.0120009, 13.3407154, 0.9856003, 26.4057084, 13.0649930,
            0.3287146, 1.7484877, -0.1589763, 0.0036096, 0.1643573, 12.9590088),
        ra_sin=(-3.8787, -0.1204, 0.0700, -0.0172, 0.0, 0.0072, 0.0,
                0.0, 0.0, -0.0052, 0.0, 0.0, 0.0043),
        dec_cos=(1.5419, 0.0239, -0.0278, 0.0068, 0.0, -0.0029, 0.0009,
                 0.0, 0.0, 0.0008, 0.0, 0.0, -0.0009),
        w_sin=(3.5610, 0.1208, -0.0642, 0.0158, 0.0252, -0.0066, -0.0047,
               -0.0046, 0.0028, 0.0052, 0.0040, 0.0019, -0.0044),
    ),
})


def _iau_model(body: str) -> IauRotation:
    try:
        return IAU_ROTATION[body]
    except KeyError:
        names = ", ".join(IAU_ROTATION)
        raise ValueError(f"no IAU rotation model for '{body}'; there is one for {names}") from None


def rotation_angles(body: str, et: float) -> tuple[np.ndarray, np.ndarray]:
    """(alpha0, delta0, W) of `body` at `et`, rad, and their time derivatives, rad/s (WGCCRE model)."""
    m = _iau_model(body)
    d = et / DAY
    t = d / 36525.0
    e = np.radians(np.add(m.e0, np.multiply(m.e1, d))) if m.e0 else np.zeros(0)
    e_rate = np.radians(m.e1) if m.e0 else np.zeros(0)  # rad/day
    sin_e, cos_e = np.sin(e), np.cos(e)
    ra_sin, dec_cos, w_sin = np.asarray(m.ra_sin), np.asarray(m.dec_cos), np.asarray(m.w_sin)
    angles = np.array([
        m.ra[0] + m.ra[1] * t + ra_sin @ sin_e,
        m.dec[0] + m.dec[1] * t + dec_cos @ cos_e,
        m.w[0] + m.w[1] * d + m.w[2] * d * d + w_sin @ sin_e,
    ])
    per_day = np.array([  # the periodic terms' degree amplitudes times rad/day rates give deg/day
        m.ra[1] / 36525.0 + ra_sin @ (cos_e * e_rate),
        m.dec[1] / 36525.0 - dec_cos @ (sin_e * e_rate),
        m.w[1] + 2.0 * m.w[2] * d + w_sin @ (cos_e * e_rate),
    ])
    return np.radians(angles % 360.0), np.radians(per_day) / DAY


def pole(body: str, et: float) -> np.ndarray:
    """Unit vector of the body's north pole (alpha0, delta0) in ICRF."""
    (ra, dec, _), _ = rotation_angles(body, et)
    return np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])


def body_equatorial(body: str, et: float) -> np.ndarray:
    """ICRF -> the body's inertial equatorial frame of date: z along the IAU pole, x toward the
    ascending node Q of the body equator on the ICRF equator (the origin of W), y = z cross x.

    The frame's axes in ICRF are the columns of Q = Rz(90 deg + alpha0) Rx(90 deg - delta0) (active
    rotations), so R = Q^T = R1(90 deg - delta0) R3(90 deg + alpha0). The lunar equatorial frame is
    ``body_equatorial("Moon", et)``.
    """
    (ra, dec, _), _ = rotation_angles(body, et)
    return r1(0.5 * math.pi - dec) @ r3(0.5 * math.pi + ra)


def body_equatorial_and_rate(body: str, et: float) -> tuple[np.ndarray, np.ndarray]:
    """``body_equatorial`` and its time derivative (1/s): the frame of date turns only with the
    pole's drift (alpha0, delta0 rates), not with the body's spin."""
    (ra, dec, _), (ra_dot, dec_dot, _) = rotation_angles(body, et)
    return _chain([(0, 0.5 * math.pi - dec, -dec_dot), (2, 0.5 * math.pi + ra, ra_dot)])


# --- Earth orientation: IAU 1976 precession, IAU 1980 nutation, GMST 1982 -------------------------

# IAU 1980 nutation (Seidelmann 1982), the 35 terms with |dpsi| >= 1 mas of the 106. Multipliers of
# the Delaunay arguments (D, M, M', F, Omega); dpsi = (a + b T) sin(arg), deps = (c + d T) cos(arg),
# in units of 0.1 mas. Against the full series (ERFA nut80) the truncation error over 1975-2033
# is at most 8.5 mas in dpsi and 2.4 mas in deps.
_NUTATION_1980: tuple[tuple[int, int, int, int, int, float, float, float, float], ...] = (
    (0, 0, 0, 0, 1, -171996.0, -174.2, 92025.0, 8.9),
    (-2, 0, 0, 2, 2, -13187.0, -1.6, 5736.0, -3.1),
    (0, 0, 0, 2, 2, -2274.0, -0.2, 977.0, -0.5),
    (0, 0, 0, 0, 2, 2062.0, 0.2, -895.0, 0.5),
    (0, 1, 0, 0, 0, 1426.0, -3.4, 54.0, -0.1),
    (0, 0, 1, 0, 0, 712.0, 0.1, -7.0, 0.0),
    (-2, 1, 0, 2, 2, -517.0, 1.2, 224.0, -0.6),
    (0, 0, 0, 2, 1, -386.0, -0.4, 200.0, 0.0),
    (0, 0, 1, 2, 2, -301.0, 0.0, 129.0, -0.1),
    (-2, -1, 0, 2, 2, 217.0, -0.5, -95.0, 0.3),
    (-2, 0, 1, 0, 0, -158.0, 0.0, 0.0, 0.0),
    (-2, 0, 0, 2, 1, 129.0, 0.1, -70.0, 0.0),
    (0, 0, -1, 2, 2, 123.0, 0.0, -53.0, 0.0),
    (2, 0, 0, 0, 0, 63.0, 0.0, 0.0, 0.0),
    (0, 0, 1, 0, 1, 63.0, 0.1, -33.0, 0.0),
    (2, 0, -1, 2, 2, -59.0, 0.0, 26.0, 0.0),
    (0, 0, -1, 0, 1, -58.0, -0.1, 32.0, 0.0),
    (0, 0, 1, 2, 1, -51.0, 0.0, 27.0, 0.0),
    (-2, 0, 2, 0, 0, 48.0, 0.0, 0.0, 0.0),
    (0, 0, -2, 2, 1, 46.0, 0.0, -24.0, 0.0),
    (2, 0, 0, 2, 2, -38.0, 0.0, 16.0, 0.0),
    (0, 0, 2, 2, 2, -31.0, 0.0, 13.0, 0.0),
    (0, 0, 2, 0, 0, 29.0, 0.0, 0.0, 0.0),
    (-2, 0, 1, 2, 2, 29.0, 0.0, -12.0, 0.0),
    (0, 0, 0, 2, 0, 26.0, 0.0, 0.0, 0.0),
    (-2, 0, 0, 2, 0, -22.0, 0.0, 0.0, 0.0),
    (0, 0, -1, 2, 1, 21.0, 0.0, -10.0, 0.0),
    (0, 2, 0, 0, 0, 17.0, -0.1, 0.0, 0.0),
    (2, 0, -1, 0, 1, 16.0, 0.0, -8.0, 0.0),
    (-2, 2, 0, 2, 2, -16.0, 0.1, 7.0, 0.0),
    (0, 1, 0, 0, 1, -15.0, 0.0, 9.0, 0.0),
    (-2, 0, 1, 0, 1, -13.0, 0.0, 7.0, 0.0),
    (0, -1, 0, 0, 1, -12.0, 0.0, 6.0, 0.0),
    (0, 0, 2, -2, 0, 11.0, 0.0, 0.0, 0.0),
    (2, 0, -1, 2, 1, -10.0, 0.0, 5.0, 0.0),
)

# Delaunay arguments D, M, M', F, Omega of the IAU 1980 theory (Seidelmann 1982), degrees:
# c0 + c1 T + c2 T^2 + c3 T^3, T in Julian centuries of TT past J2000.
_DELAUNAY_1980: tuple[tuple[float, float, float, float], ...] = (
    (297.85036, 445267.111480, -0.0019142, 1.0 / 189474.0),
    (357.52772, 35999.050340, -0.0001603, -1.0 / 300000.0),
    (134.96298, 477198.867398, 0.0086972, 1.0 / 56250.0),
    (93.27191, 483202.017538, -0.0036825, 1.0 / 327270.0),
    (125.04452, -1934.136261, 0.0020708, 1.0 / 450000.0),
)


def _poly(coeffs: tuple[float, ...], t: float) -> tuple[float, float]:
    """Value and derivative d/dt of sum c_k t^k."""
    value = sum(c * t**k for k, c in enumerate(coeffs))
    rate = sum(k * c * t ** (k - 1) for k, c in enumerate(coeffs) if k > 0)
    return value, rate


def precession_1976(t: float) -> tuple[np.ndarray, np.ndarray]:
    """IAU 1976 precession angles zeta_A, z_A, theta_A (Lieske et al. 1977) at T centuries TT past
    J2000, rad, and their rates, rad/century."""
    polys = ((0.0, 2306.2181, 0.30188, 0.017998),
             (0.0, 2306.2181, 1.09468, 0.018203),
             (0.0, 2004.3109, -0.42665, -0.041833))
    values = np.array([_poly(p, t) for p in polys]) * ARCSEC
    return values[:, 0], values[:, 1]


def nutation_1980(t: float) -> tuple[np.ndarray, np.ndarray]:
    """(dpsi, deps, eps_A, Omega), rad, and their rates, rad/century, at T centuries TT past J2000.

    Nutation in longitude and obliquity from the leading 35 terms of the IAU 1980 series; mean
    obliquity eps_A = 84381.448" - 46.8150" T - 0.00059" T^2 + 0.001813" T^3 (Lieske et al. 1977).
    """
    fund = np.array([_poly(p, t) for p in _DELAUNAY_1980]) * DEG  # (5, 2): value, rate
    terms = np.asarray(_NUTATION_1980)
    mult = terms[:, :5]
    arg, arg_rate = mult @ fund[:, 0], mult @ fund[:, 1]
    a, b, c, d = (terms[:, k] * 1e-4 * ARCSEC for k in range(5, 9))
    sin_arg, cos_arg = np.sin(arg), np.cos(arg)
    dpsi = (a + b * t) @ sin_arg
    deps = (c + d * t) @ cos_arg
    dpsi_rate = b @ sin_arg + (a + b * t) @ (cos_arg * arg_rate)
    deps_rate = d @ cos_arg - (c + d * t) @ (sin_arg * arg_rate)
    eps_a, eps_rate = _poly((84381.448, -46.8150, -0.00059, 0.001813), t)
    values = np.array([dpsi, deps, eps_a * ARCSEC, fund[4, 0]])
    rates = np.array([dpsi_rate, deps_rate, eps_rate * ARCSEC, fund[4, 1]])
    return values, rates


def et_minus_utc(et: float) -> float:
    """ET - UTC in seconds at `et`: (TDB - TT) + 32.184 s + (TAI - UTC), with UTC as a continuous
    count of SI seconds past 2000-01-01T12:00:00 UTC (the convention of ``timescales.et_to_utc``)."""
    tai = et - tdb_minus_tt(J2000_JD + et / DAY) - TT_MINUS_TAI
    dat = tai_minus_utc(51544.5 + tai / DAY)
    dat = tai_minus_utc(51544.5 + (tai - dat) / DAY)  # near a leap second the first look-up can be off
    return et - tai + dat


def gmst_1982(et: float, dut1: float = 0.0) -> tuple[float, float]:
    """Greenwich mean sidereal time (IAU 1982, Aoki et al. 1982), rad in [0, 2 pi), and its rate, rad/s.

    GMST = 67310.54841 s + (876600 h + 8640184.812866 s) Tu + 0.093104 s Tu^2 - 6.2e-6 s Tu^3, Tu the
    Julian centuries of UT1 past JD 2451545.0 UT1. UT1 = UTC + dut1 (dut1 = UT1 - UTC, s, from IERS
    Bulletin A; the default 0 means UT1 ~ UTC, off by up to 0.9 s = 14" of Earth rotation).
    """
    # 876600 h Tu is UT1 seconds past J2000, whole days of which drop out of GMST mod 1 day; the
    # seconds are split off ET first so that GMST keeps ~1e-11 s precision at any epoch
    days = math.floor(et / DAY)
    seconds = et - days * DAY + dut1 - et_minus_utc(et)
    tu = (days + seconds / DAY) / 36525.0
    gmst_s = 67310.54841 + seconds + (8640184.812866 + (0.093104 - 6.2e-6 * tu) * tu) * tu
    rate = 1.0 + (8640184.812866 + (2.0 * 0.093104 - 3.0 * 6.2e-6 * tu) * tu) / CENTURY
    return (gmst_s % DAY) * (2.0 * math.pi / DAY), rate * (2.0 * math.pi / DAY)


def _earth_fixed_and_rate(et: float, dut1: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """ICRF -> ITRF-like Earth-fixed frame, R = R3(GAST) N P, and its exact time derivative, 1/s.

    P = R3(-z_A) R2(theta_A) R3(-zeta_A) is IAU 1976 precession, N = R1(-eps_A - deps) R3(-dpsi)
    R1(eps_A) the IAU 1980 nutation (leading 35 terms), GAST = GMST (IAU 1982) + the equation of the
    equinoxes dpsi cos eps_A + 0.00264" sin Omega + 0.000063" sin 2 Omega (IAU 1994). Polar motion
    (~0.3", ~10 m on the ground), the frame bias and the IERS celestial-pole offsets are left out.
    Accuracy (measured against ERFA over 1975-2033): within 0.009" of the full IAU 1976/1980 model
    (series truncation) and 0.06" (2 m on the ground) of IAU 2006/2000A with frame bias; add 15" per
    second of UT1 - UTC (up to 0.9 s, 0.4 km on the ground) when dut1 is not given.
    T is taken in TDB rather than TT (< 2 ms, immaterial for precession and nutation).
    """
    t = et / CENTURY
    (zeta, z, theta), (zeta_r, z_r, theta_r) = precession_1976(t)
    (dpsi, deps, eps_a, om), (dpsi_r, deps_r, eps_r, om_r) = nutation_1980(t)
    eqeq = dpsi * math.cos(eps_a) + (0.00264 * math.sin(om) + 0.000063 * math.sin(2.0 * om)) * ARCSEC
    eqeq_r = (dpsi_r * math.cos(eps_a) - dpsi * math.sin(eps_a) * eps_r
              + (0.00264 * math.cos(om) + 0.000126 * math.cos(2.0 * om)) * ARCSEC * om_r)
    gmst, gmst_rate = gmst_1982(et, dut1)
    per_s = 1.0 / CENTURY
    return _chain([
        (2, gmst + eqeq, gmst_rate + eqeq_r * per_s),
        (0, -(eps_a + deps), -(eps_r + deps_r) * per_s),
        (2, -dpsi, -dpsi_r * per_s),
        (0, eps_a, eps_r * per_s),
        (2, -z, -z_r * per_s),
        (1, theta, theta_r * per_s),
        (2, -zeta, -zeta_r * per_s),
    ])


EARTH_ORIENTATION_MODELS = ("iau2006", "iau1976")


@functools.lru_cache(maxsize=4096)
def _earth_fixed_cached(et: float, dut1: float, model: str) -> tuple[np.ndarray, np.ndarray]:
    if model == "iau2006":
        from mis.stdlib import earth_orientation

        r, rdot = earth_orientation.earth_fixed_and_rate(et)
    elif model == "iau1976":
        r, rdot = _earth_fixed_and_rate(et, dut1)
    else:
        raise ValueError(f"unknown Earth orientation model {model!r}: use one of {EARTH_ORIENTATION_MODELS}")
    r.setflags(write=False)
    rdot.setflags(write=False)
    return r, rdot


def earth_fixed_and_rate(et: float, dut1: float = 0.0, model: str = "iau2006") -> tuple[np.ndarray, np.ndarray]:
    """The ICRF -> ITRF rotation and its rate, memoised and read-only (a Monte Carlo measures at
    the same epochs in every sample). `model`: "iau2006", IAU 2006/2000A with the IERS EOP of the
    NAIF kernels (mis.stdlib.earth_orientation; `dut1` is not used: UT1 - UTC is the kernels'),
    or "iau1976", the STEAP-era model of _earth_fixed_and_rate (UT1 = UTC + dut1)."""
    return _earth_fixed_cached(float(et), float(dut1), model)


# --- ground stations ------------------------------------------------------------------------------


def geodetic_to_ecef(lat: float, lon: float, alt: float) -> np.ndarray:
    """Earth-fixed position (3,), km, of geodetic latitude, east longitude (rad) and height above the
    WGS-84 ellipsoid (km): N = a / sqrt(1 - e^2 sin^2 lat), x = (N + h) cos lat cos lon, ...,
    z = (N (1 - e^2) + h) sin lat."""
    e2 = WGS84_F * (2.0 - WGS84_F)
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    n = WGS84_A / math.sqrt(1.0 - e2 * sin_lat * sin_lat)
    return np.array([
        (n + alt) * cos_lat * math.cos(lon),
        (n + alt) * cos_lat * math.sin(lon),
        (n * (1.0 - e2) + alt) * sin_lat,
    ])


def local_vertical(station: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """The unit normal of the station's horizon: `up` normalised, by default the station's radius."""
    vertical = station[:3] if up is None else np.asarray(up, dtype=float)
    return vertical / np.linalg.norm(vertical)


def elevation(station: np.ndarray, sc_state_rel_earth: np.ndarray, up: np.ndarray | None = None) -> float:
    """Elevation (rad) of the spacecraft above the station's horizon, both ICRF relative to Earth.

    The horizon is normal to `up` (e.g. the ellipsoid normal in ICRF); by default to the station's
    geocentric radius vector, which differs from the ellipsoid normal by up to 0.19 deg (at 45 deg
    latitude).
    """
    station = np.asarray(station, dtype=float)
    return elevation_above(station, sc_state_rel_earth, local_vertical(station, up))


def elevation_above(station: np.ndarray, sc_state_rel_earth: np.ndarray, vertical: np.ndarray) -> float:
    """`elevation` with the horizon's unit normal given (local_vertical, e.g. computed once)."""
    rho = np.asarray(sc_state_rel_earth, dtype=float)[:3] - station[:3]
    sin_el = float(rho @ vertical) / math.sqrt(float(rho.dot(rho)))  # np.linalg.norm's sqrt(rho.rho)
    return math.asin(min(1.0, max(-1.0, sin_el)))


