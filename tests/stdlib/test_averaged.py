"""The averaging propagator (mis.stdlib.propagators.averaged) against full integration of the same
forces, against two-body motion, and its refusals.

Validation (60 days, RAE-B's 2838 km circular orbit at 116.5 deg, GL0660B 8 x 8 + Earth + Sun):
the mean elements of the averaging agree with the one-revolution running means of the osculating
elements of the full integration (`nbody`, the same compiled forces) to the method's known error.
That error is first order in the short-period terms: with the forces held at the epoch over the
averaging revolution (`time_window fixed`), the running mean of the osculating elements keeps the
part of each short-period term (frequency k n - m w_moon, w_moon the Moon's rotation, or the
Earth's motion) that a window of one revolution does not cancel, |sinc((k n - m w) tau/2)| ~
m w tau/(2 pi k) = 0.6 % x m for RAE-B; for the degree-8 field (m <= 8) that is at most ~5 % of
each element's short-period amplitude, plus the second-order drift ~ eps^2 n t (eps ~ 1e-4). The
test measures each element's short-period amplitude from the full integration and requires the
difference to stay within 10 % of it (the measured ratios are 0.3 % to 4 %).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.propagators.averaged import AveragedPropagator, cartesian, elements
from mis.stdlib.propagators.base import EventSpec, PropagationError

ET = -837564918.631895  # 1973-06-17T11:03:57 TDB, RAE-B's last trim (scenarios/raeb/raeb_evolution.mis)
X0 = np.array([-2120.2426783150, -1473.2853552342, 1178.1831072233,
               -0.87307630541602, 0.73579473750642, -0.65108558104348])


def _params(**kw):
    p = dict(center="Moon", bodies=("Moon", "Earth", "Sun"), zonal=(), harmonics=("Moon",), srp=False,
             srp_area=1e-6, srp_cr=1.3, srp_mass=1000.0, rtol=1e-12, atol=1e-12, max_step=86400.0,
             max_steps=1_000_000, wall_time=600.0, intervals=6, points=6, mean_rtol=1e-9, time_window="fixed")
    p.update(kw)
    return SimpleNamespace(**p)


@pytest.fixture(scope="module")
def env():
    return Environment(Ephemeris("de421"))


def _wrap(d: np.ndarray) -> np.ndarray:
    d = d.copy()
    d[3:] = (d[3:] + math.pi) % (2 * math.pi) - math.pi
    return d


def _compare(prop: AveragedPropagator, days: float, checks: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The largest |mean - running mean| of each element at the `checks` (days) and each element's
    largest short-period excursion from its running mean there."""
    mu = prop.mu
    arc = prop.propagate(ET, X0, ET + days * 86400.0)
    tau = 2 * math.pi * math.sqrt(elements(X0, mu)[0] ** 3 / mu)
    full = prop.full.propagate(ET, X0, ET + days * 86400.0 + tau)
    errors, amplitudes = [], []
    for day in checks:
        tc = ET + day * 86400.0
        ts = tc + np.linspace(-0.5 * tau, 0.5 * tau, 401)
        osc = np.array([elements(full.state(t), mu) for t in ts])
        osc[:, 4:] = np.unwrap(osc[:, 4:], axis=0)
        running = np.trapezoid(osc, ts, axis=0) / tau
        errors.append(np.abs(_wrap(arc.mean_elements(tc) - running)))
        amplitudes.append(np.abs(_wrap(osc - running).T).max(axis=1))
    return np.max(errors, axis=0), np.max(amplitudes, axis=0)


def test_mean_elements_agree_with_running_means_of_full_integration_over_60_days(env):
    err, amp = _compare(AveragedPropagator(_params(), env), 60.0, (10.0, 20.0, 30.0, 40.0, 50.0, 60.0))
    # a, k, h, i, node: within 10 % of the short-period amplitude (module doc)
    assert np.all(err[:5] < 0.1 * amp[:5]), (err, amp)
    # the eccentricity vector: |d(k, h)| against the growth of e over the 60 days (~7e-4)
    assert math.hypot(err[1], err[2]) < 2e-6
    # lambda: the mean argument of latitude stays within 0.1 deg (the satellite's place on its orbit)
    assert math.degrees(err[5]) < 0.1


def test_maestro_moving_window_with_its_3_x_6_points_agrees_too(env):
    """MAESTRO's own scheme (the forces at each point's time, 3 intervals of 6 points): its
    quadrature error ripples with the orbit's phase and averages out along the integration, so
    18 points per revolution suffice here (10 days: its steps are short, module doc)."""
    err, amp = _compare(AveragedPropagator(_params(intervals=3, points=6, time_window="moving"), env), 10.0,
                        (5.0, 10.0))
    assert np.all(err[:5] < 0.1 * amp[:5]), (err, amp)
    assert math.hypot(err[1], err[2]) < 2e-6 and math.degrees(err[5]) < 0.1


def test_without_perturbations_the_mean_elements_stay_the_kepler_ones(env):
    """Two-body motion: the start-up's running means are the osculating elements (a, e, i, node,
    argp constant), lambda advances by n t, and the mean state is the Kepler state."""
    prop = AveragedPropagator(_params(bodies=("Moon",), harmonics=()), env)
    mu = prop.mu
    x0 = np.array([2838.0, 0.0, 0.0, 0.0, 0.6 * math.sqrt(mu / 2838.0), 0.82 * math.sqrt(mu / 2838.0)])
    el0 = elements(x0, mu)
    arc = prop.propagate(ET, x0, ET + 5 * 86400.0)
    el1 = arc.mean_elements(arc.t1)
    n = math.sqrt(mu / el0[0] ** 3)
    el0[5] += n * 5 * 86400.0
    d = _wrap(el1 - el0)
    assert abs(d[0]) < 1e-8 * el0[0] and np.abs(d[1:]).max() < 1e-8
    assert np.allclose(arc.x1, cartesian(el0, mu, 0.0), atol=1e-5)


def test_a_state_it_returned_is_continued_as_a_mean_state(env):
    prop = AveragedPropagator(_params(), env)
    first = prop.propagate(ET, X0, ET + 5 * 86400.0)
    assert first.startup is not None
    second = prop.propagate(first.t1, first.x1, ET + 10 * 86400.0)
    assert second.startup is None  # no new start-up
    whole = AveragedPropagator(_params(), env).propagate(ET, X0, ET + 10 * 86400.0)
    assert np.allclose(second.mean_elements(second.t1), whole.mean_elements(whole.t1), rtol=1e-7, atol=1e-9)


def test_stm_and_geometric_events_are_refused_with_a_reason(env):
    prop = AveragedPropagator(_params(), env)
    with pytest.raises(PropagationError, match="no state transition matrix"):
        prop.propagate(ET, X0, ET + 86400.0, stm=True)
    with pytest.raises(PropagationError, match="no periapsis to locate"):
        prop.propagate(ET, X0, ET + 86400.0, events=[EventSpec("periapsis", "Moon")])


@pytest.mark.parametrize(("x", "words"), [
    (np.array([2838.0, 0.0, 0.0, 0.0, 2.0, 0.5]), "not elliptic"),
    (np.array([2838.0, 0.0, 0.0, 0.0, 1.3, 0.0]), "equatorial orbit"),
])
def test_an_orbit_it_cannot_average_is_a_reported_failure(env, x, words):
    with pytest.raises(PropagationError, match=words):
        AveragedPropagator(_params(), env).propagate(ET, x, ET + 86400.0)
