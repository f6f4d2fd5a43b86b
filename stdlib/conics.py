"""Two-body conics: Cartesian state <-> classical elements, and the anomaly conversions.

Units km, s, rad; states are numpy arrays [x, y, z, vx, vy, vz] (km, km/s); mu in km^3/s^2.
The formulas are those of STEAP CAREL (Cartesian -> elements) and ELCAR (elements -> Cartesian)
(steap-subroutines §4.2, §4.3), written with the eccentricity vector so that one code path
serves every conic type (ellipse, circle, parabola, hyperbola).

Conventions (the angles that are undefined for special orbits):

* inclination i in [0, pi], from the angular momentum h: cos i = h_z / |h| (CAREL (6));
* equatorial orbits (sin i < ANGLE_TOL = 1e-13): i = 0 or pi, raan = 0, and argp is measured from
  the x axis in the direction of motion (for i = pi that is clockwise seen from +z);
* circular orbits (e < ECC_TOL = 1e-13): argp = 0 and nu is measured from the ascending node (from
  the x axis if the orbit is also equatorial), i.e. nu is the argument of latitude (or the true
  longitude);
* raan, argp in [0, 2 pi); nu in [0, 2 pi) for closed orbits and in (-pi, pi) for open orbits
  (nu < 0 before periapsis);
* mean anomaly M: elliptic M = E - e sin E = n (t - tp), n = sqrt(mu/a^3); hyperbolic
  M = e sinh F - F = sqrt(mu/(-a)^3) (t - tp); parabolic (Barker) M = D + D^3/3 with
  D = tan(nu/2), M = 2 sqrt(mu/p^3) (t - tp).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Below these the orbit is treated as circular (argp = 0) or equatorial (raan = 0, i = 0 or pi).
# They are tight on purpose: the round trip through such a snap is exact only to ~ the tolerance,
# while above it argp (raan) is ill-conditioned but argp + nu (raan + argp + nu) stays exact.
ECC_TOL = 1e-13
ANGLE_TOL = 1e-13
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class Elements:
    """Classical elements (km, rad). a < 0 for hyperbolas and a = inf for a parabola.

    `p` (semi-latus rectum) is derived from a and e unless given; a parabola (e == 1) must give
    it, since a is infinite there. cartesian_to_keplerian always fills it from |h|^2/mu.
    """

    a: float
    e: float
    i: float
    raan: float
    argp: float
    nu: float
    p: float = math.nan

    def __post_init__(self) -> None:
        if self.e < 0.0:
            raise ValueError(f"eccentricity must be >= 0, got {self.e}")
        if math.isnan(self.p):
            if self.e == 1.0:
                raise ValueError("a parabola (e = 1) needs p: its semi-major axis is infinite")
            object.__setattr__(self, "p", self.a * (1.0 - self.e * self.e))
        elif self.e != 1.0 and not math.isclose(self.p, self.a * (1.0 - self.e**2), rel_tol=1e-9):
            raise ValueError(f"p = {self.p} is inconsistent with a = {self.a}, e = {self.e}")
        if not self.p > 0.0:
            raise ValueError(f"semi-latus rectum must be > 0, got {self.p} (check the sign of a)")

    @property
    def rp(self) -> float:
        """Periapsis radius p / (1 + e)."""
        return self.p / (1.0 + self.e)

    @property
    def ra(self) -> float:
        """Apoapsis radius p / (1 - e); inf for open orbits."""
        return self.p / (1.0 - self.e) if self.e < 1.0 else math.inf

    def period(self, mu: float) -> float:
        """Orbital period 2 pi sqrt(a^3/mu) (s); inf for open orbits."""
        return TWO_PI * math.sqrt(self.a**3 / mu) if self.e < 1.0 else math.inf


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of 3-vectors, the products and differences of np.cross in its order (so the same bits),
    without its ~50 us of axis handling a call (B-planes, elements and trims sit in loops)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _wrap(angle: float) -> float:
    """Angle in [0, 2 pi)."""
    w = math.fmod(angle, TWO_PI)
    w = w + TWO_PI if w < 0.0 else w
    return 0.0 if w >= TWO_PI else w


def _wrap_pm(angle: float) -> float:
    """Angle in (-pi, pi]."""
    w = _wrap(angle + math.pi) - math.pi
    return math.pi if w == -math.pi else w


def _rot3(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot1(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def perifocal_to_inertial(i: float, raan: float, argp: float) -> np.ndarray:
    """Columns P, Q, W (periapsis, 90 deg ahead, pole) in the inertial frame: R3(raan) R1(i) R3(argp)."""
    return _rot3(raan) @ _rot1(i) @ _rot3(argp)


def eccentricity_vector(x: np.ndarray, mu: float) -> np.ndarray:
    """e = ((v^2 - mu/r) r - (r.v) v) / mu, pointing to periapsis (STEAP VECTOR (2))."""
    r, v = np.asarray(x[:3], float), np.asarray(x[3:6], float)
    rn = float(np.linalg.norm(r))
    return ((v @ v - mu / rn) * r - (r @ v) * v) / mu


def _plane_angles(h: np.ndarray) -> tuple[float, float, np.ndarray, np.ndarray]:
    """(i, raan, n_hat, m_hat): n_hat the node (x axis if equatorial), m_hat = h_hat x n_hat."""
    hn = float(np.linalg.norm(h))
    h_xy = math.hypot(h[0], h[1])
    i = math.atan2(h_xy, h[2])
    if h_xy < ANGLE_TOL * hn:
        i, raan = (0.0 if h[2] > 0.0 else math.pi), 0.0
        n_hat = np.array([1.0, 0.0, 0.0])
    else:
        raan = _wrap(math.atan2(h[0], -h[1]))  # CAREL (7): tan raan = W_x / (-W_y)
        n_hat = np.array([-h[1], h[0], 0.0]) / h_xy
    m_hat = cross3(h / hn, n_hat)
    return i, raan, n_hat, m_hat


def cartesian_to_keplerian(x: np.ndarray, mu: float) -> Elements:
    """Classical elements of a state (STEAP CAREL (1)-(12)), all conic types.

    Special cases follow the module conventions (circular: argp = 0; equatorial: raan = 0).
    Raises ValueError for a rectilinear state (r x v = 0).
    """
    x = np.asarray(x, dtype=float)
    r, v = x[:3], x[3:6]
    h = cross3(r, v)
    hn = float(np.linalg.norm(h))
    if hn == 0.0 or hn < 1e-14 * float(np.linalg.norm(r) * np.linalg.norm(v)):
        raise ValueError("rectilinear state (r x v = 0): the elements are undefined")
    p = hn * hn / mu  # CAREL (3)
    e_vec = eccentricity_vector(x, mu)
    e = float(np.linalg.norm(e_vec))
    i, raan, n_hat, m_hat = _plane_angles(h)
    u = math.atan2(float(r @ m_hat), float(r @ n_hat))  # argument of latitude
    if e < ECC_TOL:
        argp, nu = 0.0, u
    else:
        argp = _wrap(math.atan2(float(e_vec @ m_hat), float(e_vec @ n_hat)))
        nu = u - argp  # the difference keeps argp + nu exact when argp is ill-conditioned
    nu = _wrap(nu) if e < 1.0 else _wrap_pm(nu)
    a = math.inf if e == 1.0 else p / (1.0 - e * e)
    return Elements(a, e, i, raan, argp, nu, p)


def keplerian_to_cartesian(el: Elements, mu: float) -> np.ndarray:
    """State [r, v] from elements (STEAP ELCAR (1)-(5)), all conic types (uses p, not a)."""
    cn, sn = math.cos(el.nu), math.sin(el.nu)
    denom = 1.0 + el.e * cn
    if denom <= 0.0:
        raise ValueError(f"true anomaly {el.nu} is beyond the asymptote of an e = {el.e} conic")
    rad = el.p / denom  # ELCAR (2)
    vk = math.sqrt(mu / el.p)
    rot = perifocal_to_inertial(el.i, el.raan, el.argp)
    r = rot @ np.array([rad * cn, rad * sn, 0.0])
    v = rot @ np.array([-vk * sn, vk * (el.e + cn), 0.0])
    return np.concatenate([r, v])


# ---- anomalies -------------------------------------------------------------------------------


def true_to_eccentric(nu: float, e: float) -> float:
    """Eccentric anomaly E, same revolution as nu: tan(E/2) = sqrt((1-e)/(1+e)) tan(nu/2)."""
    base = _wrap_pm(nu)
    half = math.atan2(math.sqrt(1.0 - e) * math.sin(base / 2.0), math.sqrt(1.0 + e) * math.cos(base / 2.0))
    return 2.0 * half + (nu - base)


def eccentric_to_true(E: float, e: float) -> float:
    """True anomaly, same revolution as E: tan(nu/2) = sqrt((1+e)/(1-e)) tan(E/2)."""
    base = _wrap_pm(E)
    half = math.atan2(math.sqrt(1.0 + e) * math.sin(base / 2.0), math.sqrt(1.0 - e) * math.cos(base / 2.0))
    return 2.0 * half + (E - base)


def true_to_hyperbolic(nu: float, e: float) -> float:
    """Hyperbolic anomaly F: sinh F = sqrt(e^2-1) sin nu / (1 + e cos nu) (CAREL (14), IMPACT (28))."""
    denom = 1.0 + e * math.cos(nu)
    if denom <= 0.0:
        raise ValueError(f"true anomaly {nu} is beyond the asymptote of an e = {e} hyperbola")
    return math.asinh(math.sqrt(e * e - 1.0) * math.sin(nu) / denom)


def hyperbolic_to_true(F: float, e: float) -> float:
    """True anomaly from F: tan(nu/2) = sqrt((e+1)/(e-1)) tanh(F/2)."""
    return 2.0 * math.atan(math.sqrt((e + 1.0) / (e - 1.0)) * math.tanh(F / 2.0))


def eccentric_to_mean(E: float, e: float) -> float:
    """Kepler's equation M = E - e sin E (CAREL (13))."""
    return E - e * math.sin(E)


def hyperbolic_to_mean(F: float, e: float) -> float:
    """Hyperbolic Kepler equation M = e sinh F - F (CAREL (14))."""
    return e * math.sinh(F) - F


def _safeguarded_newton(f, fprime, x0: float, lo: float, hi: float) -> float:
    """Root of the increasing function f in [lo, hi]: Newton steps, bisection when they leave the bracket."""
    x = min(max(x0, lo), hi)
    for _ in range(300):
        fx = f(x)
        if fx == 0.0:
            return x
        if fx < 0.0:
            lo = x
        else:
            hi = x
        x_new = x - fx / fprime(x)
        if abs(x_new - x) <= 4.0 * math.ulp(x) or hi - lo <= 4.0 * math.ulp(hi):
            return x_new if lo <= x_new <= hi else x
        if not lo < x_new < hi:
            x_new = 0.5 * (lo + hi)
        x = x_new
    raise RuntimeError("Kepler solver did not converge")  # not reached: the bracket halves at worst


def _x_minus_sin(x: float) -> float:
    """x - sin x without cancellation for small x (series)."""
    if abs(x) > 0.8:
        return x - math.sin(x)
    x2, term, total, k = x * x, x**3 / 6.0, 0.0, 0
    while abs(term) > 1e-17 * abs(total) and term != 0.0:
        total += term
        term *= -x2 / ((2 * k + 4) * (2 * k + 5))
        k += 1
    return total


def _sinh_minus_x(x: float) -> float:
    """sinh x - x without cancellation for small x (series)."""
    if abs(x) > 0.8:
        return math.sinh(x) - x
    x2, term, total, k = x * x, x**3 / 6.0, 0.0, 0
    while abs(term) > 1e-17 * abs(total) and term != 0.0:
        total += term
        term *= x2 / ((2 * k + 4) * (2 * k + 5))
        k += 1
    return total


def mean_to_eccentric(M: float, e: float) -> float:
    """Solve Kepler's equation E - e sin E = M for 0 <= e < 1 (safeguarded Newton).

    The root is bracketed in [0, pi] after reducing M to [0, pi] by periodicity and symmetry, so
    it converges for every e < 1; the residual is evaluated as (1 - e) E + e (E - sin E) so that
    the e -> 1, M -> 0 corner keeps full relative precision. The revolution count of M is kept.
    """
    if not 0.0 <= e < 1.0:
        raise ValueError(f"mean_to_eccentric needs 0 <= e < 1, got {e}")
    revs = math.floor((M + math.pi) / TWO_PI)
    m = M - revs * TWO_PI  # in [-pi, pi)
    sign, m = (1.0, m) if m >= 0.0 else (-1.0, -m)
    # cube-root start for the e -> 1, small-M corner, else E0 = M + e sin M (both in [0, pi])
    x0 = min((6.0 * m) ** (1.0 / 3.0), m / (1.0 - e)) if e > 0.9 and m < 0.1 else m + e * math.sin(m)
    E = _safeguarded_newton(
        lambda E: (1.0 - e) * E + e * _x_minus_sin(E) - m, lambda E: 1.0 - e * math.cos(E), x0, 0.0, math.pi
    )
    return sign * E + revs * TWO_PI


def mean_to_hyperbolic(M: float, e: float) -> float:
    """Solve e sinh F - F = M for e > 1; the root lies in [asinh(M/e), asinh(M/(e-1))] for M >= 0.
    The residual is (e - 1) F + e (sinh F - F), exact in relative terms as e -> 1, M -> 0."""
    if not e > 1.0:
        raise ValueError(f"mean_to_hyperbolic needs e > 1, got {e}")
    sign, m = (1.0, M) if M >= 0.0 else (-1.0, -M)
    lo, hi = math.asinh(m / e), math.asinh(m / (e - 1.0))
    F = _safeguarded_newton(
        lambda F: (e - 1.0) * F + e * _sinh_minus_x(F) - m, lambda F: e * math.cosh(F) - 1.0, lo, lo, hi
    )
    return sign * F


def mean_to_parabolic(M: float) -> float:
    """Barker's equation D + D^3/3 = M in closed form: D = 2 sinh(asinh(3M/2)/3), D = tan(nu/2)."""
    return 2.0 * math.sinh(math.asinh(1.5 * M) / 3.0)


def true_to_mean(nu: float, e: float) -> float:
    """Mean anomaly (elliptic, parabolic or hyperbolic, per the module conventions)."""
    if e < 1.0:
        return eccentric_to_mean(true_to_eccentric(nu, e), e)
    if e == 1.0:
        d = math.tan(nu / 2.0)
        return d + d**3 / 3.0
    return hyperbolic_to_mean(true_to_hyperbolic(nu, e), e)


def mean_to_true(M: float, e: float) -> float:
    """True anomaly from the mean anomaly, any conic (robust Kepler, hyperbolic Kepler or Barker)."""
    if e < 1.0:
        return eccentric_to_true(mean_to_eccentric(M, e), e)
    if e == 1.0:
        return 2.0 * math.atan(mean_to_parabolic(M))
    return hyperbolic_to_true(mean_to_hyperbolic(M, e), e)


def _stumpff_c3(y: float) -> float:
    """Stumpff c3(y) = (sqrt(y) - sin sqrt(y)) / sqrt(y)^3; the sinh form for y < 0, the SERIE
    series near 0 (steap-subroutines §4.6 (2)-(3))."""
    if abs(y) < 0.1:
        total, term, k = 0.0, 1.0 / 6.0, 0
        while abs(term) > 1e-18:
            total += term
            term *= -y / ((2 * k + 4) * (2 * k + 5))
            k += 1
        return total
    if y > 0.0:
        s = math.sqrt(y)
        return (s - math.sin(s)) / s**3
    s = math.sqrt(-y)
    return (math.sinh(s) - s) / s**3


def _atan_ratio(z: float) -> float:
    """atan(sqrt(z)) / sqrt(z), continued through z = 0 (series) to atanh(sqrt(-z)) / sqrt(-z)."""
    if abs(z) < 0.1:
        total, power, k = 0.0, 1.0, 0
        while abs(power) > 1e-18:
            total += power / (2 * k + 1)
            power *= -z
            k += 1
        return total
    if z > 0.0:
        return math.atan(math.sqrt(z)) / math.sqrt(z)
    return math.atanh(math.sqrt(-z)) / math.sqrt(-z)


def time_since_periapsis(el: Elements, mu: float) -> float:
    """t - tp (s), negative before periapsis; within (-period/2, period/2] for ellipses.

    Away from e = 1: CAREL (13)-(14) (with sqrt(-a^3/mu) for a < 0). For |e - 1| < 0.1 the
    universal-variable form from periapsis, sqrt(mu) t = rp U1 + chi^3 c3(alpha chi^2) with
    chi = 2 sqrt(p) D/(1+e) atan(sqrt(z))/sqrt(z), z = (1-e)/(1+e) D^2, D = tan(nu/2), which is
    Barker's equation at e = 1 and has no cancellation near it.
    """
    nu = _wrap_pm(el.nu) if el.e < 1.0 else el.nu
    if el.e < 0.9:
        return math.sqrt(el.a**3 / mu) * true_to_mean(nu, el.e)
    if el.e > 1.1:
        return math.sqrt(-(el.a**3) / mu) * true_to_mean(nu, el.e)
    d = math.tan(nu / 2.0)
    chi = 2.0 * math.sqrt(el.p) * d / (1.0 + el.e) * _atan_ratio((1.0 - el.e) / (1.0 + el.e) * d * d)
    u1 = math.sqrt(el.p) * math.sin(nu) / (1.0 + el.e * math.cos(nu))
    alpha_chi2 = (1.0 - el.e * el.e) / el.p * chi * chi
    return (el.rp * u1 + chi**3 * _stumpff_c3(alpha_chi2)) / math.sqrt(mu)
