"""Spherical-harmonic gravity in a body-fixed frame: the potential and acceleration from fully
normalized coefficients, and the Moon's principal-axis orientation.

Potential (body-fixed x, y, z; r = |p|; the central term and degree 1 left out, n = 2..N):

    U = (GM/R) sum_n sum_m (C_nm V~_nm + S_nm W~_nm),   V~_nm + i W~_nm = N_nm (R/r)^(n+1) P_nm(sin phi) e^(i m lambda)

with N_nm = sqrt((2 - delta_m0)(2n+1)(n-m)!/(n+m)!) the full normalization (C, S as in the PDS
SHADR files). V~, W~ follow Cunningham's recursion (Montenbruck & Gill, "Satellite Orbits" (2000),
eqs. 3.29-3.31) written for the normalized functions, which keeps every term of order one to any
degree (the unnormalized V_mm grows as (2m-1)!! and overflows past degree ~150):

    V~_00 = R/r,  V~_mm = sqrt(f (2m+1)/(2m)) (x' V~_{m-1,m-1} - y' W~_{m-1,m-1}),  f = 2 if m = 1 else 1
                  W~_mm = sqrt(f (2m+1)/(2m)) (x' W~_{m-1,m-1} + y' V~_{m-1,m-1})
    V~_nm = a_nm z' V~_{n-1,m} - b_nm rho V~_{n-2,m}   (and W~),  x' = x R/r^2, ..., rho = R^2/r^2,
    a_nm = sqrt((2n-1)(2n+1)/((n-m)(n+m))),  b_nm = sqrt((2n+1)(n+m-1)(n-m-1)/((2n-3)(n+m)(n-m))).

The acceleration (M&G eq. 3.33) with the normalization ratios folded in, per (n, m), GM/R^2 times

    x: m = 0: -C q1 V~_{n+1,1};  m > 0: [q1 (-C V~_{n+1,m+1} - S W~_{n+1,m+1}) + q2 (C V~_{n+1,m-1} + S W~_{n+1,m-1})]/2
    y: m = 0: -C q1 W~_{n+1,1};  m > 0: [q1 (-C W~_{n+1,m+1} + S V~_{n+1,m+1}) + q2 (-C W~_{n+1,m-1} + S V~_{n+1,m-1})]/2
    z: q3 (-C V~_{n+1,m} - S W~_{n+1,m})

    q1 = sqrt(k (2n+1)(n+m+1)(n+m+2)/(2n+3)), k = 1/2 if m = 0 else 1;
    q2 = sqrt(g (2n+1)(n-m+1)(n-m+2)/(2n+3)), g = 2 if m = 1 else 1;  q3 = sqrt((2n+1)(n+m+1)(n-m+1)/(2n+3)).

tests/stdlib/test_harmonics.py checks the acceleration against a finite difference of the
potential and the potential against scipy's associated Legendre functions.

The field's layout (`pack`): [GM, R, N, C_00 .. C_NN (row n: N+1 slots), S_00 .. S_NN, then the
recursion's factors (`_tables`)], the form the compiled force model (mis.stdlib.forces) keeps in
its data table.

Orientation of the Moon (`moon_pa`): the GRAIL fields are expanded in the lunar principal-axis
(PA) frame of DE421. mis has no lunar libration angles (the DE ephemerides' librations are in
binary PCKs that no package ships), so the PA frame is realised as

    R_PA(t) = M_PA<-ME  R3(W) R1(90 deg - delta0) R3(90 deg + alpha0),

the IAU 2009 Moon rotation model (Archinal et al. 2011, Table 2, mis.stdlib.frames: an
approximation of the mean-Earth/polar-axis frame, ME) followed by the constant rotation from
DE421's ME to its PA frame (Williams, Boggs & Folkner, "DE421 Lunar Orbit, Physical Librations,
and Surface Coordinates", JPL IOM 335-JW,DB,WF-20080314-001 (2008): PA -> ME is the frame
rotation R1(-0.30") R2(-78.56") R3(-67.92"), so ME -> PA = R3(67.92") R2(78.56") R1(0.30")).
Its error: the IAU series follow DE421's ME frame to about 150 m on the surface (Archinal et al.
2011; compared with DE430's ME over 1550-2000 the difference stays below 300 m), i.e. < 1.7e-4
rad; a field turned by that angle changes the non-central acceleration by about that fraction
(< 2e-4 of it, 4e-12 km/s^2 at RAE-B's 2838 km for the 8 x 8 field), far below the truncation
of the field at degree 8.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mis.stdlib import frames

ARCSEC = math.pi / (180.0 * 3600.0)
# DE421 mean-Earth -> principal-axis frame (Williams et al. 2008), a constant rotation
ME_TO_PA = frames.r3(67.92 * ARCSEC) @ frames._rot(1, 78.56 * ARCSEC) @ frames.r1(0.30 * ARCSEC)


def moon_pa(et: float) -> np.ndarray:
    """ICRF -> the Moon's principal-axis frame at `et` (x_pa = R @ x_icrf); module doc."""
    (_, _, w), _ = frames.rotation_angles("Moon", et)
    return ME_TO_PA @ frames.r3(w) @ frames.body_equatorial("Moon", et)


def pack(gm: float, radius: float, c, s, degree: int) -> np.ndarray:
    """The field's array (module doc) from coefficient rows c[n][m], s[n][m] to `degree`; the
    degree-0 and degree-1 terms are set to zero (the central term is the point mass). The
    recursion's factors follow the coefficients (`_tables`), computed once per field."""
    size = degree + 1
    cc, ss = np.zeros((size, size)), np.zeros((size, size))
    for n in range(2, size):
        for m in range(n + 1):
            cc[n, m], ss[n, m] = c[n][m], s[n][m]
    return np.concatenate([[gm, radius, float(degree)], cc.ravel(), ss.ravel(), _tables(degree)])


def _tables(degree: int) -> np.ndarray:
    """The factors of the recursion to degree + 1 (sectoral c_m, a_nm, b_nm) and of the
    acceleration to `degree` (q1, q2, q3), as in the module doc, each flattened row n."""
    big = degree + 2
    sect, a, b = np.zeros(big), np.zeros((big, big)), np.zeros((big, big))
    for m in range(1, big):
        sect[m] = math.sqrt((2.0 if m == 1 else 1.0) * (2 * m + 1) / (2.0 * m))
    for m in range(big):
        for n in range(m + 1, big):
            a[n, m] = math.sqrt((2.0 * n - 1) * (2 * n + 1) / ((n - m) * (n + m)))
            if n - m >= 2:
                b[n, m] = math.sqrt((2.0 * n + 1) * (n + m - 1) * (n - m - 1) / ((2 * n - 3) * (n + m) * (n - m)))
    size = degree + 1
    q1, q2, q3 = np.zeros((size, size)), np.zeros((size, size)), np.zeros((size, size))
    for n in range(2, size):
        k = (2.0 * n + 1) / (2 * n + 3)
        for m in range(n + 1):
            q3[n, m] = math.sqrt(k * (n + m + 1) * (n - m + 1))
            q1[n, m] = math.sqrt((0.5 if m == 0 else 1.0) * k * (n + m + 1) * (n + m + 2))
            q2[n, m] = math.sqrt((2.0 if m == 1 else 1.0) * k * (n - m + 1) * (n - m + 2)) if m > 0 else 0.0
    return np.concatenate([sect, a.ravel(), b.ravel(), q1.ravel(), q2.ravel(), q3.ravel()])


@njit(cache=True, error_model="numpy")
def _vw(field: np.ndarray, x: float, y: float, z: float, v: np.ndarray, w: np.ndarray) -> None:
    """The normalized V~, W~ to degree N + 1 (module doc) into v, w of shape (N + 2, N + 2)."""
    radius, nmax = field[1], int(field[2])
    size, big = nmax + 1, nmax + 2
    sect = 3 + 2 * size * size
    a_at = sect + big
    b_at = a_at + big * big
    r2 = x * x + y * y + z * z
    xr, yr, zr, rho = x * radius / r2, y * radius / r2, z * radius / r2, radius * radius / r2
    v[0, 0] = radius / math.sqrt(r2)
    w[0, 0] = 0.0
    for m in range(big):
        if m > 0:
            c = field[sect + m]
            v[m, m] = c * (xr * v[m - 1, m - 1] - yr * w[m - 1, m - 1])
            w[m, m] = c * (xr * w[m - 1, m - 1] + yr * v[m - 1, m - 1])
        if m + 1 < big:
            a = field[a_at + (m + 1) * big + m]
            v[m + 1, m] = a * zr * v[m, m]
            w[m + 1, m] = a * zr * w[m, m]
        for n in range(m + 2, big):
            a = field[a_at + n * big + m] * zr
            b = field[b_at + n * big + m] * rho
            v[n, m] = a * v[n - 1, m] - b * v[n - 2, m]
            w[n, m] = a * w[n - 1, m] - b * w[n - 2, m]


@njit(cache=True, error_model="numpy")
def field_acceleration(field: np.ndarray, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """(U, ax, ay, az) of the non-central field at body-fixed (x, y, z) km: potential km^2/s^2,
    acceleration km/s^2, body-fixed axes (module doc)."""
    gm, radius, nmax = field[0], field[1], int(field[2])
    size, big = nmax + 1, nmax + 2
    c_at, s_at = 3, 3 + size * size
    q1_at = 3 + 2 * size * size + big + 2 * big * big
    q2_at, q3_at = q1_at + size * size, q1_at + 2 * size * size
    v = np.empty((big, big))
    w = np.empty((big, big))
    _vw(field, x, y, z, v, w)
    u = ax = ay = az = 0.0
    for n in range(2, size):
        for m in range(n + 1):
            i = n * size + m
            cnm = field[c_at + i]
            snm = field[s_at + i]
            u += cnm * v[n, m] + snm * w[n, m]
            az -= field[q3_at + i] * (cnm * v[n + 1, m] + snm * w[n + 1, m])
            q1 = field[q1_at + i]
            if m == 0:
                ax -= cnm * q1 * v[n + 1, 1]
                ay -= cnm * q1 * w[n + 1, 1]
            else:
                q2 = field[q2_at + i]
                ax += 0.5 * (q1 * (-cnm * v[n + 1, m + 1] - snm * w[n + 1, m + 1])
                             + q2 * (cnm * v[n + 1, m - 1] + snm * w[n + 1, m - 1]))
                ay += 0.5 * (q1 * (-cnm * w[n + 1, m + 1] + snm * v[n + 1, m + 1])
                             + q2 * (-cnm * w[n + 1, m - 1] + snm * v[n + 1, m - 1]))
    scale = gm / (radius * radius)
    return gm / radius * u, scale * ax, scale * ay, scale * az


@njit(cache=True, error_model="numpy")
def field_gradient(field: np.ndarray, x: float, y: float, z: float) -> np.ndarray:
    """da/dr (3x3, body-fixed) of the non-central field by central differences of the acceleration,
    step 1e-5 r (relative error ~ (1e-5 n)^2 from the truncation, 1e-11 from rounding)."""
    h = 1e-5 * math.sqrt(x * x + y * y + z * z)
    g = np.empty((3, 3))
    for j in range(3):
        dx = h if j == 0 else 0.0
        dy = h if j == 1 else 0.0
        dz = h if j == 2 else 0.0
        _, px, py, pz = field_acceleration(field, x + dx, y + dy, z + dz)
        _, mx, my, mz = field_acceleration(field, x - dx, y - dy, z - dz)
        g[0, j] = (px - mx) / (2 * h)
        g[1, j] = (py - my) / (2 * h)
        g[2, j] = (pz - mz) / (2 * h)
    return g
