"""The n-body force model, compiled: accelerations, their gradient and their GM partials.

Pure numba kernels. States are relative to the integration centre c, ICRF, km, km/s, s. The
acceleration is

    a = -mu_c r/|r|^3 + sum_j mu_j [ (r_j - r)/|r_j - r|^3 - r_j/|r_j|^3 ]      (point masses)
      + sum_z a_zonal,z(r - r_z)                                                  (J2..J4)
      + k_srp (r - r_sun)/|r - r_sun|^3,  k_srp = P_1AU cr A/m AU^2               (cannonball SRP)
      + R^T a_sh(R (r - r_h))                                                     (a harmonic field)

(STEAP (3.1) about a body: direct and indirect terms). The body positions r_j come from the
ephemeris' Chebyshev records (SPK type 2), evaluated here: each segment that a body chain
needs is evaluated once per call (Clenshaw's recurrence) and the chains are summed.

Zonal harmonics of body z with pole k (unit vector, ICRF) and p = r - r_z, u = p/|p|,
s = u.k: the potential -mu J_n R^n P_n(s)/|p|^(n+1) gives

    a_n = mu J_n R^n/|p|^(n+2) [ ((n+1) P_n + s P_n') u - P_n' k ]

and the gradient, with F = (n+1) P_n + s P_n' and F' = (n+2) P_n' + s P_n'',

    da_n/dr = mu J_n R^n/|p|^(n+3) [ F I - ((n+3) F + s F') u u^T + F' (k u^T + u k^T) - P_n'' k k^T ].

Only the direct zonal acceleration on the spacecraft is modelled: the reactions of the
bodies' figures on the centre (Moon J2 on the Earth, Earth J2 on the Moon) are left out; they
are below 2e-14 km/s^2 for the Earth-Moon pair (< 1 m over 3 days). The pole of each zonal
body is a Chebyshev fit of its IAU pole over the arc (built per arc), not held constant.

A spherical-harmonic field (at most one body, h; mis.stdlib.harmonics): the non-central
acceleration of its fully normalized coefficients, evaluated in the body-fixed frame whose axes
are the rows of R (ICRF -> body-fixed) and rotated back; its gradient R^T G_sh R, G_sh by
central differences of a_sh (harmonics.field_gradient). The three axes are Chebyshev fits over
the arc, kept as three more entries of the pole records after the zonal ones.

Variational equations (STEAP (5.24)-(5.26)): with G = da/dr,

    d/dt Phi = [[0, I], [G, 0]] Phi,   d/dt Theta = [[0, I], [G, 0]] Theta + [[0], [da/dmu]],

Theta the 6 x k partials of the state with respect to the GMs of k bodies (the ephemeris is
held fixed: a GM change moves the spacecraft, not the bodies). da/dmu_j is the body's direct
and indirect unit term plus its zonal term over mu_j.

Layout. The kernels take a few flat float64 arrays rather than a structure of many arrays:
numba passes every array of a tuple as separate machine arguments to each call, which made
the right-hand side 9x slower. `ForceModel` holds them:

- ``coef``: the Chebyshev coefficients of the bodies the right-hand side needs, each body's
  chain merged into one segment (Ephemeris.packed_relative), and ``coef_all`` those of every
  ephemeris segment (Ephemeris.packed, shared), for the other bodies (events about them);
- ``data``: a header (the H_* slots) and tables: segments (SEG_ROW each: offset, records,
  coefficients, ET of the first record, record length, 0 for ``coef`` or 1 for ``coef_all``),
  body chains (CHAIN_ROW each: number of terms, then (segment, sign) pairs), attracting bodies
  (mu, radius), zonal entries (ZONAL_ROW: body, mu, radius, J0..J4), the harmonic field
  (harmonics.pack; its body at H_SH_BODY, its first axis entry of the pole records at
  H_SH_POLE; H_SH_AT 0 when there is none). Body index CENTER (-1) is
  the integration centre. The bodies of the right-hand side (b < H_NRHS_BODY: the attracting
  ones, then the Sun if only radiation pressure needs it) come first, body b being segment b,
  its whole chain merged into one series;
- ``pole``: per arc: [ET of the first record, record length, records, coefficients] and the
  Chebyshev records (zonal entry, record, axis, coefficient) of each zonal body's pole;
- ``par``: per arc: the body index of each GM partial.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mis.stdlib.harmonics import field_acceleration, field_gradient

AU_KM = 149597870.7
SRP_1AU = 4.56e-6  # N/m^2, solar radiation pressure at 1 AU
MAX_CHAIN = 4  # segments in a body's chain relative to the centre (DE421: at most 2 + 2)
CENTER = -1  # body index of the integration centre
NONE = -2  # no body

# header slots of ForceModel.data
H_NSEG, H_NBODY, H_NRHS_BODY, H_NATTRACT, H_NZONAL, H_SH_AT = 0, 1, 2, 3, 4, 5
H_MU_C, H_RADIUS_C, H_SRP_K, H_SUN = 6, 7, 8, 9
H_SEG_AT, H_CHAIN_AT, H_ATTRACT_AT, H_ZONAL_AT, H_SH_POLE, H_SH_BODY = 10, 11, 12, 13, 14, 15
HEADER = 16
SEG_ROW = 6
CHAIN_ROW = 1 + 2 * MAX_CHAIN
ATTRACT_ROW = 2
ZONAL_ROW = 8
POLE_HEADER = 4

# scratch of `rhs` (work): the acceleration (3), its gradient (9), the epoch of the body positions
# held, then from W_FIXED: the k GM partials (3 k), each attracting body's acceleration per unit GM
# and the centre's (3 (n_attract + 1)), the body positions (3 per body, at `bodies_at`)
W_ACC, W_GRAD, W_TIME, W_FIXED = 0, 3, 12, 16


class ForceModel(NamedTuple):
    """The compiled model's arrays (module doc, "Layout")."""

    coef: np.ndarray
    coef_all: np.ndarray
    data: np.ndarray
    pole: np.ndarray
    par: np.ndarray


def pack_data(segments: np.ndarray, chains: np.ndarray, n_rhs_body: int, attract: np.ndarray, mu_c: float,
              radius_c: float, zonal: np.ndarray, srp_k: float, sun: int,
              harmonic: np.ndarray | None = None, harmonic_body: int = NONE) -> np.ndarray:
    """ForceModel.data from its tables (rows as in the module doc); `harmonic` the packed field
    (harmonics.pack) of body `harmonic_body`, whose axes follow the zonal entries' poles."""
    seg_at = HEADER
    chain_at = seg_at + segments.size
    attract_at = chain_at + chains.size
    zonal_at = attract_at + attract.size
    header = np.zeros(HEADER)
    header[[H_NSEG, H_NBODY, H_NRHS_BODY, H_NATTRACT, H_NZONAL]] = (
        segments.shape[0], chains.shape[0], n_rhs_body, attract.shape[0], zonal.shape[0])
    header[[H_MU_C, H_RADIUS_C, H_SRP_K, H_SUN]] = mu_c, radius_c, srp_k, sun
    header[[H_SEG_AT, H_CHAIN_AT, H_ATTRACT_AT, H_ZONAL_AT]] = seg_at, chain_at, attract_at, zonal_at
    tail = np.zeros(0) if harmonic is None else harmonic
    if harmonic is not None:
        header[[H_SH_AT, H_SH_POLE, H_SH_BODY]] = zonal_at + zonal.size, zonal.shape[0], harmonic_body
    return np.concatenate([header, segments.ravel(), chains.ravel(), attract.ravel(), zonal.ravel(), tail])


def pack_pole(init: float, intlen: float, records: np.ndarray) -> np.ndarray:
    """ForceModel.pole from the records (zonal entries, records, 3, coefficients)."""
    _, nrec, _, ncoef = records.shape
    return np.concatenate([[init, intlen, nrec, ncoef], records.ravel()])


@njit(cache=True, error_model="numpy")
def work_size(data: np.ndarray, k: int) -> int:
    """Scratch size of `rhs` for k GM partials."""
    na, nbody = int(data[H_NATTRACT]), int(data[H_NBODY])
    return W_FIXED + 3 * k + 3 * (na + 1) + 3 * nbody


@njit(cache=True, error_model="numpy")
def bodies_at(data: np.ndarray, k: int) -> int:
    """Where `rhs` keeps the body positions in its scratch (body b at + 3 b), for k GM partials."""
    return W_FIXED + 3 * k + 3 * (int(data[H_NATTRACT]) + 1)


# ---- ephemeris ------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def segment_state(coef: np.ndarray, data: np.ndarray, k: int, t: float, sign: float, out: np.ndarray) -> None:
    """Add sign * (position, velocity) of segment k's target relative to its centre to out (6,);
    coef is the array the segment's offset refers to."""
    row = int(data[H_SEG_AT]) + SEG_ROW * k
    offset, records, n = int(data[row]), int(data[row + 1]), int(data[row + 2])
    init, intlen = data[row + 3], data[row + 4]
    index = min(max(int(math.floor((t - init) / intlen)), 0), records - 1)
    s = 2.0 * (t - init - index * intlen) / intlen - 1.0
    base = offset + index * 3 * n
    rate = 2.0 / intlen
    for axis in range(3):
        p = base + axis * n
        t_prev, t_cur = 1.0, s  # T_0, T_1
        d_prev, d_cur = 0.0, 1.0  # T_0', T_1'
        pos = coef[p] + coef[p + 1] * s
        vel = coef[p + 1]
        for j in range(2, n):
            t_next = 2.0 * s * t_cur - t_prev
            d_next = 2.0 * t_cur + 2.0 * s * d_cur - d_prev
            pos += coef[p + j] * t_next
            vel += coef[p + j] * d_next
            t_prev, t_cur = t_cur, t_next
            d_prev, d_cur = d_cur, d_next
        out[axis] += sign * pos
        out[3 + axis] += sign * vel * rate


@njit(cache=True, error_model="numpy")
def _clenshaw(coef: np.ndarray, base: int, n: int, s: float) -> tuple[float, float, float]:
    """sum_j c_j T_j(s) for the three axes of the record at coef[base:] (Clenshaw, interleaved)."""
    two_s = 2.0 * s
    x1 = 0.0
    x2 = 0.0
    y1 = 0.0
    y2 = 0.0
    z1 = 0.0
    z2 = 0.0
    for j in range(n - 1, 0, -1):
        x0 = coef[base + j] + two_s * x1 - x2
        y0 = coef[base + n + j] + two_s * y1 - y2
        z0 = coef[base + 2 * n + j] + two_s * z1 - z2
        x2, x1 = x1, x0
        y2, y1 = y1, y0
        z2, z1 = z1, z0
    return coef[base] + s * x1 - x2, coef[base + n] + s * y1 - y2, coef[base + 2 * n] + s * z1 - z2


@njit(cache=True, error_model="numpy")
def body_positions(coef: np.ndarray, data: np.ndarray, t: float, work: np.ndarray, body_at: int) -> None:
    """Positions relative to the centre of the bodies the right-hand side needs, into
    work[body_at + 3 b]. Body b < H_NRHS_BODY is segment b (its chain merged into one)."""
    seg_at = int(data[H_SEG_AT])
    for b in range(int(data[H_NRHS_BODY])):
        row = seg_at + SEG_ROW * b
        offset, records, n = int(data[row]), int(data[row + 1]), int(data[row + 2])
        init, intlen = data[row + 3], data[row + 4]
        index = min(max(int(math.floor((t - init) / intlen)), 0), records - 1)
        s = 2.0 * (t - init - index * intlen) / intlen - 1.0
        x, y, z = _clenshaw(coef, offset + index * 3 * n, n, s)
        at = body_at + 3 * b
        work[at] = x
        work[at + 1] = y
        work[at + 2] = z


@njit(cache=True, error_model="numpy")
def body_state(coef: np.ndarray, coef_all: np.ndarray, data: np.ndarray, b: int, t: float,
               out: np.ndarray) -> None:
    """State (6,) of body b relative to the centre (zero for the centre itself), into out."""
    for i in range(6):
        out[i] = 0.0
    if b < 0:
        return
    row = int(data[H_CHAIN_AT]) + CHAIN_ROW * b
    for i in range(int(data[row])):
        k = int(data[row + 1 + 2 * i])
        source = coef if data[int(data[H_SEG_AT]) + SEG_ROW * k + 5] == 0.0 else coef_all
        segment_state(source, data, k, t, data[row + 2 + 2 * i], out)


@njit(cache=True, error_model="numpy")
def pole_at(pole: np.ndarray, z: int, t: float) -> tuple[float, float, float]:
    """The unit pole of zonal entry z at t, from its Chebyshev records."""
    init, intlen, nrec, ncoef = pole[0], pole[1], int(pole[2]), int(pole[3])
    index = min(max(int(math.floor((t - init) / intlen)), 0), nrec - 1)
    s = 2.0 * (t - init - index * intlen) / intlen - 1.0
    base = POLE_HEADER + ((z * nrec + index) * 3) * ncoef
    x1 = 0.0
    x2 = 0.0
    y1 = 0.0
    y2 = 0.0
    z1 = 0.0
    z2 = 0.0
    for j in range(ncoef - 1, 0, -1):
        x0 = pole[base + j] + 2.0 * s * x1 - x2
        y0 = pole[base + ncoef + j] + 2.0 * s * y1 - y2
        z0 = pole[base + 2 * ncoef + j] + 2.0 * s * z1 - z2
        x2, x1 = x1, x0
        y2, y1 = y1, y0
        z2, z1 = z1, z0
    kx = pole[base] + s * x1 - x2
    ky = pole[base + ncoef] + s * y1 - y2
    kz = pole[base + 2 * ncoef] + s * z1 - z2
    norm = math.sqrt(kx * kx + ky * ky + kz * kz)
    return kx / norm, ky / norm, kz / norm


# ---- accelerations --------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def point_mass(mu: float, dx: float, dy: float, dz: float, want_grad: bool):
    """mu d/|d|^3 with d = r_body - r, and its gradient -mu (I/|d|^3 - 3 d d^T/|d|^5) as
    (xx, yy, zz, xy, xz, yz) when want_grad (else zeros)."""
    d2 = dx * dx + dy * dy + dz * dz
    inv3 = 1.0 / (d2 * math.sqrt(d2))
    ax, ay, az = mu * dx * inv3, mu * dy * inv3, mu * dz * inv3
    if not want_grad:
        return ax, ay, az, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    f = 3.0 * mu * inv3 / d2
    g = mu * inv3
    return (ax, ay, az, f * dx * dx - g, f * dy * dy - g, f * dz * dz - g,
            f * dx * dy, f * dx * dz, f * dy * dz)


@njit(cache=True, error_model="numpy")
def zonal(mu: float, radius: float, j2: float, j3: float, j4: float, kx: float, ky: float, kz: float,
          px: float, py: float, pz: float, want_grad: bool):
    """The J2..J4 acceleration at p = r - r_body and its gradient (xx, yy, zz, xy, xz, yz) when
    want_grad (module doc)."""
    rho2 = px * px + py * py + pz * pz
    rho = math.sqrt(rho2)
    ux, uy, uz = px / rho, py / rho, pz / rho
    s = ux * kx + uy * ky + uz * kz
    p_prev, p_cur = 1.0, s  # P_0, P_1
    d_cur = 1.0  # P_1'
    dd_cur = 0.0  # P_1''
    ratio = radius / rho
    scale = ratio  # (R/rho)^n
    ax = ay = az = 0.0
    gxx = gyy = gzz = gxy = gxz = gyz = 0.0
    for n in range(2, 5):
        p_next = ((2 * n - 1) * s * p_cur - (n - 1) * p_prev) / n
        dd_cur = (n + 1) * d_cur + s * dd_cur  # P_n'' from P_{n-1}', P_{n-1}''
        d_cur = n * p_cur + s * d_cur  # P_n'
        p_prev, p_cur = p_cur, p_next
        scale *= ratio
        jn = j2 if n == 2 else (j3 if n == 3 else j4)
        if jn == 0.0:
            continue
        c = mu * jn * scale / rho2  # mu J_n R^n / rho^(n+2)
        f = (n + 1) * p_cur + s * d_cur
        ax += c * (f * ux - d_cur * kx)
        ay += c * (f * uy - d_cur * ky)
        az += c * (f * uz - d_cur * kz)
        if want_grad:
            fp = (n + 2) * d_cur + s * dd_cur
            q = c / rho
            uu = -((n + 3) * f + s * fp)
            gxx += q * (f + uu * ux * ux + 2.0 * fp * kx * ux - dd_cur * kx * kx)
            gyy += q * (f + uu * uy * uy + 2.0 * fp * ky * uy - dd_cur * ky * ky)
            gzz += q * (f + uu * uz * uz + 2.0 * fp * kz * uz - dd_cur * kz * kz)
            gxy += q * (uu * ux * uy + fp * (kx * uy + ux * ky) - dd_cur * kx * ky)
            gxz += q * (uu * ux * uz + fp * (kx * uz + ux * kz) - dd_cur * kx * kz)
            gyz += q * (uu * uy * uz + fp * (ky * uz + uy * kz) - dd_cur * ky * kz)
    return ax, ay, az, gxx, gyy, gzz, gxy, gxz, gyz


@njit(cache=True, error_model="numpy")
def acceleration(coef: np.ndarray, data: np.ndarray, pole: np.ndarray, par: np.ndarray, t: float,
                 rx: float, ry: float, rz: float, work: np.ndarray, want_grad: bool) -> None:
    """The acceleration at (t, r) into work[W_ACC:+3]; with want_grad its gradient (3x3 row-major)
    into work[W_GRAD:+9] and the GM partials da/dmu of `par` into work[W_FIXED:+3k]."""
    k = par.shape[0]
    na = int(data[H_NATTRACT])
    unit_at = W_FIXED + 3 * k  # each body's acceleration per unit GM (the centre last)
    body_at = bodies_at(data, k)
    if work[W_TIME] != t:  # the last two stages of a step are at the same epoch
        body_positions(coef, data, t, work, body_at)
        work[W_TIME] = t
    mu_c = data[H_MU_C]
    # the centre: -mu_c r/|r|^3
    ax, ay, az, gxx, gyy, gzz, gxy, gxz, gyz = point_mass(mu_c, -rx, -ry, -rz, want_grad)
    if want_grad:
        work[unit_at + 3 * na] = ax / mu_c
        work[unit_at + 3 * na + 1] = ay / mu_c
        work[unit_at + 3 * na + 2] = az / mu_c
    attract_at = int(data[H_ATTRACT_AT])
    for b in range(na):  # the other bodies, direct and indirect
        at = body_at + 3 * b
        bx, by, bz = work[at], work[at + 1], work[at + 2]
        b2 = bx * bx + by * by + bz * bz
        bi3 = 1.0 / (b2 * math.sqrt(b2))
        mu = data[attract_at + ATTRACT_ROW * b]
        dax, day, daz, dxx, dyy, dzz, dxy, dxz, dyz = point_mass(mu, bx - rx, by - ry, bz - rz, want_grad)
        dax -= mu * bx * bi3
        day -= mu * by * bi3
        daz -= mu * bz * bi3
        ax += dax
        ay += day
        az += daz
        if want_grad:
            gxx += dxx
            gyy += dyy
            gzz += dzz
            gxy += dxy
            gxz += dxz
            gyz += dyz
            work[unit_at + 3 * b] = dax / mu
            work[unit_at + 3 * b + 1] = day / mu
            work[unit_at + 3 * b + 2] = daz / mu
    zonal_at = int(data[H_ZONAL_AT])
    for z in range(int(data[H_NZONAL])):
        row = zonal_at + ZONAL_ROW * z
        b = int(data[row])
        mu = data[row + 1]
        kx, ky, kz = pole_at(pole, z, t)
        px, py, pz = rx, ry, rz
        if b >= 0:
            at = body_at + 3 * b
            px, py, pz = rx - work[at], ry - work[at + 1], rz - work[at + 2]
        dax, day, daz, dxx, dyy, dzz, dxy, dxz, dyz = zonal(
            mu, data[row + 2], data[row + 5], data[row + 6], data[row + 7], kx, ky, kz, px, py, pz, want_grad)
        ax += dax
        ay += day
        az += daz
        if want_grad:
            gxx += dxx
            gyy += dyy
            gzz += dzz
            gxy += dxy
            gxz += dxz
            gyz += dyz
            unit = unit_at + 3 * (na if b < 0 else b)
            work[unit] += dax / mu
            work[unit + 1] += day / mu
            work[unit + 2] += daz / mu
    sh_at = int(data[H_SH_AT])
    if sh_at > 0:  # the harmonic field, in its body-fixed frame (module doc)
        b = int(data[H_SH_BODY])
        px, py, pz = rx, ry, rz
        if b >= 0:
            at = body_at + 3 * b
            px, py, pz = rx - work[at], ry - work[at + 1], rz - work[at + 2]
        e0 = int(data[H_SH_POLE])
        xx, xy, xz = pole_at(pole, e0, t)
        yx, yy, yz = pole_at(pole, e0 + 1, t)
        zx, zy, zz = pole_at(pole, e0 + 2, t)
        field = data[sh_at:]
        bx, by, bz = xx * px + xy * py + xz * pz, yx * px + yy * py + yz * pz, zx * px + zy * py + zz * pz
        _, abx, aby, abz = field_acceleration(field, bx, by, bz)
        dax = xx * abx + yx * aby + zx * abz
        day = xy * abx + yy * aby + zy * abz
        daz = xz * abx + yz * aby + zz * abz
        ax += dax
        ay += day
        az += daz
        if want_grad:
            rot = np.array([[xx, xy, xz], [yx, yy, yz], [zx, zy, zz]])
            g = rot.T @ field_gradient(field, bx, by, bz) @ rot
            gxx += g[0, 0]
            gyy += g[1, 1]
            gzz += g[2, 2]
            gxy += g[0, 1]
            gxz += g[0, 2]
            gyz += g[1, 2]
            mu = field[0]
            unit = unit_at + 3 * (na if b < 0 else b)
            work[unit] += dax / mu
            work[unit + 1] += day / mu
            work[unit + 2] += daz / mu
    srp_k = data[H_SRP_K]
    if srp_k != 0.0:  # cannonball solar radiation pressure, away from the Sun
        sun = int(data[H_SUN])
        sx, sy, sz = 0.0, 0.0, 0.0
        if sun >= 0:
            at = body_at + 3 * sun
            sx, sy, sz = work[at], work[at + 1], work[at + 2]
        dax, day, daz, dxx, dyy, dzz, dxy, dxz, dyz = point_mass(-srp_k, sx - rx, sy - ry, sz - rz, want_grad)
        ax += dax
        ay += day
        az += daz
        gxx += dxx
        gyy += dyy
        gzz += dzz
        gxy += dxy
        gxz += dxz
        gyz += dyz
    work[W_ACC] = ax
    work[W_ACC + 1] = ay
    work[W_ACC + 2] = az
    if want_grad:
        work[W_GRAD] = gxx
        work[W_GRAD + 1] = gxy
        work[W_GRAD + 2] = gxz
        work[W_GRAD + 3] = gxy
        work[W_GRAD + 4] = gyy
        work[W_GRAD + 5] = gyz
        work[W_GRAD + 6] = gxz
        work[W_GRAD + 7] = gyz
        work[W_GRAD + 8] = gzz
        for p in range(k):
            b = int(par[p])
            unit = unit_at + 3 * (na if b < 0 else b)
            for a in range(3):
                work[W_FIXED + 3 * p + a] = work[unit + a]


@njit(cache=True, error_model="numpy")
def rhs(coef: np.ndarray, data: np.ndarray, pole: np.ndarray, par: np.ndarray, t: float, y: np.ndarray,
        n: int, dy: np.ndarray, work: np.ndarray) -> None:
    """dy/dt of the first n components of y: the state (n = 6), with the STM row-major from y[6]
    (n = 42), and the GM partials, 6 x k row-major from y[42] (n = 42 + 6 k, k = len(par)).
    work: scratch of `work_size(data, k)`, with work[W_TIME] = nan before the first call."""
    acceleration(coef, data, pole, par, t, y[0], y[1], y[2], work, n > 6)
    for a in range(3):
        dy[a] = y[3 + a]
        dy[3 + a] = work[W_ACC + a]
    if n <= 6:
        return
    for i in range(3):  # dPhi[0:3] = Phi[3:6]; dPhi[3:6] = G Phi[0:3]
        g0, g1, g2 = work[W_GRAD + 3 * i], work[W_GRAD + 3 * i + 1], work[W_GRAD + 3 * i + 2]
        for c in range(6):
            dy[6 + 6 * i + c] = y[24 + 6 * i + c]
            dy[24 + 6 * i + c] = g0 * y[6 + c] + g1 * y[12 + c] + g2 * y[18 + c]
    k = (n - 42) // 6
    for i in range(3):  # dTheta[0:3] = Theta[3:6]; dTheta[3:6] = G Theta[0:3] + da/dmu
        g0, g1, g2 = work[W_GRAD + 3 * i], work[W_GRAD + 3 * i + 1], work[W_GRAD + 3 * i + 2]
        for p in range(k):
            dy[42 + k * i + p] = y[42 + k * (3 + i) + p]
            dy[42 + k * (3 + i) + p] = (work[W_FIXED + 3 * p + i] + g0 * y[42 + p] + g1 * y[42 + k + p]
                                        + g2 * y[42 + 2 * k + p])


@njit(cache=True, error_model="numpy")
def rhs_positions(coef: np.ndarray, data: np.ndarray, t: float) -> np.ndarray:
    """(n, 3) positions of the right-hand side's bodies at t, as `acceleration` evaluates them."""
    n = int(data[H_NRHS_BODY])
    work = np.empty(W_FIXED + 3 * n)
    body_positions(coef, data, t, work, W_FIXED)
    return work[W_FIXED:].copy().reshape((n, 3))


@njit(cache=True, error_model="numpy")
def evaluate(coef: np.ndarray, data: np.ndarray, pole: np.ndarray, par: np.ndarray, t: float,
             r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(acceleration (3,), gradient (3, 3), GM partials (k, 3)) at (t, r): for checks and tools."""
    k = par.shape[0]
    work = np.empty(work_size(data, k))
    work[W_TIME] = np.nan
    acceleration(coef, data, pole, par, t, r[0], r[1], r[2], work, True)
    return (work[W_ACC:W_ACC + 3].copy(), work[W_GRAD:W_GRAD + 9].copy().reshape((3, 3)),
            work[W_FIXED:W_FIXED + 3 * k].copy().reshape((k, 3)))
