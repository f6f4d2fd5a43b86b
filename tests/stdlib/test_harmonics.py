"""The spherical-harmonic field (mis.stdlib.harmonics) against independent truths, the SHADR
reader against the published GL0660B values and malformed files, and the Moon's orientation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import lpmv

from mis.stdlib import frames, gravity_field, harmonics

POINTS = [np.array(p) for p in ([1500.0, -2100.0, 1200.0], [2838.0, 0.0, 1.0], [-300.0, 400.0, -2700.0],
                                [10.0, -20.0, 1800.0], [1740.0, 50.0, -30.0])]


def _field(degree: int = 8) -> tuple[gravity_field.ShadrField, np.ndarray]:
    f = gravity_field.shipped(degree)
    return f, harmonics.pack(f.gm, f.radius, f.c, f.s, degree)


def _potential_scipy(f: gravity_field.ShadrField, p: np.ndarray) -> float:
    """U from scipy's associated Legendre functions (Condon-Shortley phase removed) and the full
    normalization: an evaluation that shares nothing with the recursion."""
    r = float(np.linalg.norm(p))
    lat, lon = math.asin(p[2] / r), math.atan2(p[1], p[0])
    u = 0.0
    for n in range(2, f.degree + 1):
        for m in range(n + 1):
            norm = math.sqrt((2 - (m == 0)) * (2 * n + 1) * math.factorial(n - m) / math.factorial(n + m))
            pnm = (-1) ** m * lpmv(m, n, math.sin(lat))
            u += (f.radius / r) ** n * norm * pnm * (f.c[n][m] * math.cos(m * lon) + f.s[n][m] * math.sin(m * lon))
    return f.gm / r * u


@pytest.mark.parametrize("p", POINTS)
def test_potential_matches_scipy_legendre_functions(p):
    f, arr = _field()
    u = harmonics.field_acceleration(arr, *p)[0]
    assert u == pytest.approx(_potential_scipy(f, p), rel=1e-12, abs=1e-20)


@pytest.mark.parametrize("p", POINTS)
def test_acceleration_is_the_gradient_of_the_potential(p):
    _, arr = _field()
    a = np.array(harmonics.field_acceleration(arr, *p)[1:])
    h = 1e-3  # km: central differences of U, truncation ~ (h/r)^2
    fd = np.array([(harmonics.field_acceleration(arr, *(p + h * e))[0]
                    - harmonics.field_acceleration(arr, *(p - h * e))[0]) / (2 * h) for e in np.eye(3)])
    assert np.abs(a - fd).max() < 1e-8 * np.abs(a).max()


def test_acceleration_matches_the_gradient_of_the_scipy_potential_at_high_degree():
    """A field of degree 30 with made-up coefficients (the recursion at degrees no shipped field
    reaches), against a finite difference of scipy's potential."""
    rng = np.random.default_rng(4)
    n_max = 30
    c = [[rng.normal(0, 1e-6) for _ in range(n + 1)] for n in range(n_max + 1)]
    s = [[0.0 if m == 0 else rng.normal(0, 1e-6) for m in range(n + 1)] for n in range(n_max + 1)]
    f = gravity_field.ShadrField("test", 1738.0, 4902.8, n_max, n_max, tuple(map(tuple, c)), tuple(map(tuple, s)))
    arr = harmonics.pack(f.gm, f.radius, f.c, f.s, n_max)
    p = np.array([1200.0, 1300.0, -900.0])
    a = np.array(harmonics.field_acceleration(arr, *p)[1:])
    h = 1e-2
    fd = np.array([(_potential_scipy(f, p + h * e) - _potential_scipy(f, p - h * e)) / (2 * h) for e in np.eye(3)])
    assert np.abs(a - fd).max() < 1e-6 * np.abs(a).max()


def test_gradient_matches_finite_differences_of_the_acceleration():
    _, arr = _field()
    p = POINTS[0]
    g = harmonics.field_gradient(arr, *p)
    h = 1e-2
    fd = np.array([(np.array(harmonics.field_acceleration(arr, *(p + h * e))[1:])
                    - np.array(harmonics.field_acceleration(arr, *(p - h * e))[1:])) / (2 * h) for e in np.eye(3)]).T
    assert np.abs(g - fd).max() < 1e-6 * np.abs(g).max()
    assert np.abs(g - g.T).max() < 1e-7 * np.abs(g).max()  # a potential field's gradient is symmetric


def test_degree_two_zonal_term_is_the_j2_acceleration():
    """Only C20 (J2 = -sqrt(5) C20): the closed-form J2 acceleration."""
    f, _ = _field()
    c = [[0.0] * (n + 1) for n in range(3)]
    c[2][0] = f.c[2][0]
    arr = harmonics.pack(f.gm, f.radius, c, [[0.0] * (n + 1) for n in range(3)], 2)
    x, y, z = 1500.0, -2100.0, 1200.0
    r = math.sqrt(x * x + y * y + z * z)
    j2 = -math.sqrt(5.0) * f.c[2][0]
    k = -1.5 * j2 * f.gm * f.radius**2 / r**5
    want = [k * x * (1 - 5 * z * z / r**2), k * y * (1 - 5 * z * z / r**2), k * z * (3 - 5 * z * z / r**2)]
    assert np.allclose(harmonics.field_acceleration(arr, x, y, z)[1:], want, rtol=1e-12, atol=0.0)


def test_shipped_field_is_gl0660b_as_published():
    """Values of JGGRX_0660B_SHA.TAB (Konopliv et al. 2013): the header and a few coefficients, and
    the Moon's J2 from C20."""
    f = gravity_field.shipped()
    assert (f.radius, f.gm, f.degree) == (1738.0, 4902.8003055554, 8)
    assert f.c[2][0] == -0.9088083466222001e-04
    assert f.c[2][2] == 0.3467379822995000e-04
    assert f.s[4][3] == -0.1344500352828000e-04
    assert f.c[8][8] == -0.2485647209643000e-05
    assert -math.sqrt(5.0) * f.c[2][0] == pytest.approx(2.0322e-4, rel=1e-4)


def test_reader_truncates_to_the_degree_asked():
    f = gravity_field.shipped(4)
    assert f.degree == 4 and len(f.c) == 5 and f.file_degree == 8


@pytest.mark.parametrize(("text", "where", "words"), [
    ("", (1, 1), "empty file"),
    (" 1738.0, 4902.8, 0.0, 8, 8, 0, 0.0, 0.0\n", (1, 29), "normalization state 0"),
    (" 1738.0, 4902.8, 0.0, 8\n", (1, 1), "at least 6"),
    (" 1738.0, -4902.8, 0.0, 2, 2, 1\n", (1, 10), "GM must be positive"),
    (" 1738.0, 4902.8, 0.0, 2, 2, 1\n 2, 0, x1, 0.0\n", (2, 8), "'x1' is not a number"),
    (" 1738.0, 4902.8, 0.0, 2, 2, 1\n 2, 3, 1.0, 0.0\n", (2, 5), "0 <= m <= n"),
    (" 1738.0, 4902.8, 0.0, 2, 2, 1\n 2, 0, 1.0, 0.0\n 2, 1, 1.0, 0.0\n", (3, 1), "1 coefficients"),
    (" 1738.0, 4902.8, 0.0, 2, 2, 1\n 2, 0, 1.0, 0.0\n 2, 0, 1.0, 0.0\n", (3, 2), "a second record"),
])
def test_reader_reports_each_problem_at_its_line_and_column(text, where, words):
    with pytest.raises(gravity_field.ShadrError) as ex:
        gravity_field.read_shadr(text, "f.tab")
    issue = ex.value.issues[0]
    assert (issue.line, issue.column) == where and words in issue.message


def test_reader_refuses_a_degree_beyond_the_file():
    with pytest.raises(gravity_field.ShadrError, match="goes to degree 8"):
        gravity_field.read_shadr(gravity_field.shipped_text(), "f.tab", 9)


def test_principal_axis_frame_is_the_iau_frame_turned_by_the_de421_offset():
    """moon_pa = ME_TO_PA times the IAU (mean-Earth) body-fixed frame; the offset is the DE421
    PA-ME rotation, about 0.029 deg (Williams et al. 2008), and the frames are rotations."""
    et = -8.3e8
    r = harmonics.moon_pa(et)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-14) and np.linalg.det(r) == pytest.approx(1.0)
    (_, _, w), _ = frames.rotation_angles("Moon", et)
    me = frames.r3(w) @ frames.body_equatorial("Moon", et)
    angle = math.degrees(math.acos((np.trace(r @ me.T) - 1.0) / 2.0))
    assert angle == pytest.approx(math.hypot(math.hypot(67.92, 78.56), 0.30) / 3600.0, rel=0.01)  # 0.0289 deg
    # the PA x axis points near the mean sub-Earth point: the Earth's PA longitude stays within the libration
    from mis.stdlib.ephemeris import Ephemeris

    earth = r @ Ephemeris("de421").position("Earth", "Moon", et)
    assert abs(math.degrees(math.atan2(earth[1], earth[0]))) < 9.0


def _nbody(env, **kw):
    from types import SimpleNamespace

    from mis.stdlib.propagators.nbody import NBodyPropagator

    p = dict(center="Moon", bodies=("Moon", "Earth", "Sun"), zonal=(), harmonics=("Moon",), srp=False,
             srp_area=1e-6, srp_cr=1.3, srp_mass=1000.0, rtol=1e-12, atol=1e-12, max_step=86400.0,
             max_steps=1_000_000, wall_time=600.0)
    p.update(kw)
    return NBodyPropagator(SimpleNamespace(**p), env)


def test_nbody_adds_the_field_turned_into_icrf_by_the_principal_axis_frame():
    """nbody's compiled acceleration with `harmonics [Moon]` less the point masses equals
    R^T a_sh(R r) evaluated here (R = moon_pa at that epoch, not the Chebyshev fit of its axes),
    and its gradient is the finite difference of its acceleration."""
    from mis.stdlib.environment import Environment
    from mis.stdlib.ephemeris import Ephemeris

    env = Environment(Ephemeris("de421"))
    with_field, without = _nbody(env), _nbody(env, harmonics=())
    et, r = -837564918.6, np.array([-2120.2, -1473.3, 1178.2])
    rot = harmonics.moon_pa(et)
    _, *a_body = harmonics.field_acceleration(env.gravity_field("Moon"), *(rot @ r))
    got = with_field.acceleration(et, r) - without.acceleration(et, r)
    assert np.abs(got - rot.T @ np.array(a_body)).max() < 1e-8 * np.linalg.norm(a_body)
    g = with_field.gradient(et, r)
    h = 1e-2
    fd = np.array([(with_field.acceleration(et, r + h * e) - with_field.acceleration(et, r - h * e)) / (2 * h)
                   for e in np.eye(3)]).T
    assert np.abs(g - fd).max() < 1e-6 * np.abs(g).max()


@pytest.mark.parametrize(("kw", "words"), [
    ({"harmonics": ("Earth",), "center": "Earth", "bodies": ("Earth", "Moon")}, "for the Moon only"),
    ({"zonal": ("Moon",)}, "in both `zonal` and `harmonics`"),
    ({"center": "Earth", "bodies": ("Earth", "Sun")}, "needs Moon among the bodies"),
])
def test_nbody_reports_an_unusable_harmonics_choice_when_it_propagates(kw, words):
    from mis.stdlib.environment import Environment
    from mis.stdlib.ephemeris import Ephemeris
    from mis.stdlib.propagators.base import PropagationError

    prop = _nbody(Environment(Ephemeris("de421")), **kw)
    with pytest.raises(PropagationError, match=words):
        prop.propagate(-837564918.6, np.array([7000.0, 0, 0, 0, 7.5, 0]), -837564918.6 + 60.0)
