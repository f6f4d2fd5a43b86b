"""Stopping conditions as event times (issue 16, item 4): the n-th occurrence of a geometric
event (`apoapsis(Earth, 3)`, `ascending_node(Earth)`) and the crossing of a quantity of
stdlib/quantities.py (`when altitude(Earth) < 2000 km`), run from .mis text.

Validations: on a two-body orbit (the `conic` propagator and `nbody` with the Earth alone) the
n-th apoapsis is at t_p + (n - 1/2) T and a crossing of a radius, a true anomaly or a node at the
time Kepler's equation gives (closed forms, to 1 ms); on the Earth-Moon-Sun n-body path the
crossing epochs equal those of an independent integration (scipy's solve_ivp, DOP853, with its own
right-hand side over the ephemeris) bisected on its dense output. The error paths: a condition
never met is a reported result, and the check-time mistakes are positioned diagnostics."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from mis.interpreter.frontend.session import check_text
from mis.stdlib.bodies import BODIES
from tests.interpreter.scenario_runs import run_text

MU = BODIES["Earth"].gm
R_E = BODIES["Earth"].radius
A, E, NU0 = 12000.0, 0.3, math.radians(40.0)
T = 2.0 * math.pi * math.sqrt(A**3 / MU)
N = 2.0 * math.pi / T


def _ellipse(events: str, propagator: str = "conic { center Earth }", extra: str = "") -> str:
    return f'''mission "stopping conditions" {{
  epoch 2026-01-01T00:00:00 TDB
  propagator {propagator}
  max_duration 3 d
}}
{extra}
initial i at T0 {{
  state keplerian ICRF Earth {{ a {A} km; e {E}; i 28.5 deg; raan 10 deg; argp 30 deg; nu 40 deg }}
}}
{events}
'''


def _mean_anomaly(nu: float, e: float = E) -> float:
    ecc = 2.0 * math.atan(math.sqrt((1 - e) / (1 + e)) * math.tan(nu / 2.0))
    return (ecc - e * math.sin(ecc)) % (2.0 * math.pi)


T_P = -_mean_anomaly(NU0) / N  # the periapsis before T0, from T0 (s)


def _first_after(m: float, after: float = 0.0) -> float:
    """The first epoch after `after` (from T0) at which the mean anomaly is m."""
    t = T_P + m / N
    while t <= after:
        t += T
    return t


def _times(source: str) -> dict[str, float]:
    result = run_text(source)
    t0 = next(e["et"] for e in result.events if e["name"] == "i")
    return {e["name"]: e["et"] - t0 for e in result.events}


PROPAGATORS = ["conic { center Earth }", "nbody { bodies [Earth] }"]


@pytest.mark.parametrize("propagator", PROPAGATORS)
def test_the_nth_apoapsis_is_at_tp_plus_n_minus_a_half_periods(propagator):
    """Truth: t_p + (n - 1/2) T of the two-body orbit (1 ms)."""
    t = _times(_ellipse("predict a2 at apoapsis(Earth, 2)\nterminate at apoapsis(Earth, 3)", propagator))
    assert t["a2"] == pytest.approx(T_P + 1.5 * T, abs=1e-3)
    assert t["terminate"] == pytest.approx(T_P + 2.5 * T, abs=1e-3)


@pytest.mark.parametrize("propagator", PROPAGATORS)
def test_a_radius_crossing_is_where_keplers_equation_puts_it(propagator):
    """Truth: r = a (1 - e cos E) solved for E, then M = E - e sin E (1 ms): the first time below
    2500 km altitude (on the way down, E in (pi, 2 pi)) and the second time above it."""
    r = R_E + 2500.0
    ecc = math.acos((1.0 - r / A) / E)
    down = _first_after(2.0 * math.pi - ecc - E * math.sin(2.0 * math.pi - ecc))
    up = _first_after(ecc - E * math.sin(ecc))
    t = _times(_ellipse("predict low at when altitude(Earth) < 2500 km\n"
                        "predict high after low\nterminate at when radius(Earth) > 8878.1363 km", propagator))
    assert t["low"] == pytest.approx(down, abs=1e-3)
    assert t["terminate"] == pytest.approx(up, abs=1e-3)
    assert up > down


def test_an_angle_crossing_skips_the_wrap_of_the_anomaly():
    """Truth: nu = 20 deg is crossed at M(20 deg) of the next orbit; the anomaly's wrap from 360 to 0
    deg (where nu - 20 deg jumps from 340 to -20 deg) on the way is no crossing."""
    t = _times(_ellipse("terminate at when true_anomaly(Earth) == 20 deg"))
    assert t["terminate"] == pytest.approx(_first_after(_mean_anomaly(math.radians(20.0))), abs=1e-3)
    assert t["terminate"] > T_P + T  # after the periapsis, past the wrap


def test_nodes_by_direction():
    """Truth: the ascending node is at argument of latitude 0 (nu = -argp), the descending one at
    180 deg (nu = 180 deg - argp), counted from T0 (argp 30 deg, nu0 40 deg)."""
    t = _times(_ellipse("predict up at ascending_node(Earth)\nterminate at descending_node(Earth, 2)"))
    assert t["up"] == pytest.approx(_first_after(_mean_anomaly(math.radians(-30.0))), abs=1e-3)
    first_down = _first_after(_mean_anomaly(math.radians(150.0)))
    assert t["terminate"] == pytest.approx(first_down + T, abs=1e-3)


def test_the_count_runs_along_the_trajectory_as_flown_through_a_maneuver():
    """A prograde burn at the first apoapsis keeps it the apoapsis of the new orbit, of period T':
    the third apoapsis is at t_a1 + 2 T' (closed form). The burn point itself, where r.v = 0 on the
    new arc, is not counted twice."""
    dv = 0.2  # km/s, below circular speed at apoapsis
    ra = A * (1 + E)
    v_a = math.sqrt(MU * (2 / ra - 1 / A)) + dv
    a_new = 1.0 / (2.0 / ra - v_a**2 / MU)
    t_new = 2.0 * math.pi * math.sqrt(a_new**3 / MU)
    t = _times(_ellipse("maneuver burn at apoapsis(Earth) { dv [0.2, 0, 0] km/s; frame VNC }\n"
                        "terminate at apoapsis(Earth, 3)"))
    assert t["burn"] == pytest.approx(T_P + 0.5 * T, abs=1e-3)
    assert t["terminate"] == pytest.approx(t["burn"] + 2.0 * t_new, abs=1e-3)


# ---- the n-body path against an independent integration ----------------------------------------

COAST = '''mission "coast" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
  max_duration 6 d
}}
initial injection at T0 {{
  state cartesian ICRF Earth {{
    r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s
  }}
}}
{events}
'''
X0 = np.array([6575.751741, 95.812467, -149.113609, -0.2579063372, 9.5985733866, -5.2058632211])


def _reference_crossings(t0: float, span: float, conditions) -> list[float]:
    """solve_ivp (DOP853, rtol 1e-12) of the Earth-centred point-mass problem with the Moon and
    the Sun (direct and indirect terms) over the ephemeris (sampled every 10 min and splined: 1e-8
    km), then bisection of each condition g(t, y, moon) on its dense output to the epoch's float resolution."""
    from scipy.integrate import solve_ivp
    from scipy.interpolate import CubicSpline

    from mis.stdlib.ephemeris import Ephemeris

    eph = Ephemeris()
    grid = np.linspace(t0 - 3600.0, t0 + span + 3600.0, int((span + 7200.0) / 600.0) + 1)
    third = [(CubicSpline(grid, [eph.position(b, "Earth", t) for t in grid]), BODIES[b].gm) for b in ("Moon", "Sun")]
    moon = third[0][0]

    def rhs(t, y):
        r = y[:3]
        a = -MU * r / np.linalg.norm(r) ** 3
        for spline, gm in third:
            rb = spline(t)
            d = rb - r
            a += gm * (d / np.linalg.norm(d) ** 3 - rb / np.linalg.norm(rb) ** 3)
        return np.concatenate((y[3:], a))

    sol = solve_ivp(rhs, (t0, t0 + span), X0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    out = []
    ts = np.linspace(t0, sol.t[-1], 4000)
    ys = sol.sol(ts).T
    for g in conditions:
        vals = [g(t, y, moon(t)) for t, y in zip(ts, ys, strict=True)]
        k = next(i for i in range(len(ts) - 1) if vals[i] * vals[i + 1] < 0)
        lo, hi = ts[k], ts[k + 1]
        for _ in range(50):  # to the float resolution of the epoch (1.2e-7 s near 8e8 s)
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if g(mid, sol.sol(mid), moon(mid)) * vals[k] > 0 else (lo, mid)
        out.append(0.5 * (lo + hi) - t0)
    return out


def test_nbody_crossings_match_a_bisection_of_solve_ivp():
    """A lunar-distance crossing and the arrival below 10000 km from the Moon's centre: the compiled
    n-body run against an independent solve_ivp integration (1 ms)."""
    result = run_text(COAST.format(events="predict far at when distance(Earth) > 300000 km\n"
                                          "terminate at when distance(Moon) < 10000 km"))
    t0 = result.events[0]["et"]
    got = {e["name"]: e["et"] - t0 for e in result.events}
    ref = _reference_crossings(t0, 3.8 * 86400.0, [
        lambda t, y, moon: np.linalg.norm(y[:3]) - 300000.0,
        lambda t, y, moon: np.linalg.norm(y[:3] - moon) - 10000.0,
    ])
    assert got["far"] == pytest.approx(ref[0], abs=1e-3)
    assert got["terminate"] == pytest.approx(ref[1], abs=1e-3)


# ---- results and diagnostics --------------------------------------------------------------------


def test_a_condition_never_met_is_a_reported_result():
    result = run_text(_ellipse("terminate at when distance(Earth) > 1000000 km"), ok=False)
    assert result.status == "failed"
    assert "when distance(Earth) > 1000000 km not met by 2026-01-03T23:58:50" in result.failure["message"]
    result = run_text(_ellipse("predict never at when altitude(Earth) < 100 km\nterminate at T0 + 1 d"))
    warning = next(w for w in result.warnings if w["code"] == "not-met")
    assert "predict 'never' did not happen: when altitude(Earth) < 100 km was not met by" in warning["message"]


@pytest.mark.parametrize("timing, where, message", [
    ("when altitud(Earth) < 1 km", "altitud", "unknown quantity 'altitud'; did you mean 'altitude'?"),
    ("when altitude(Eart) < 1 km", "Eart", "unknown body 'Eart'"),
    ("when altitude(Earth) < 1 s", "s", "expected a length (e.g. km), but 's' is a duration"),
    ("when eccentricity(Earth) > 1 km", "km", "expected a ratio"),
    ("apoapsis(Earth, 0)", "0", "is a whole number from 1"),
    ("periapsis(Earth, 2.5)", "2.5", "is a whole number from 1"),
    ("when altitude(Earth) != 1 km", "altitude(Earth) != 1 km", "not !="),
    ("altitude(Earth) < 1 km", "altitude(Earth) < 1 km", "expected a time"),
])
def test_check_time_mistakes_are_positioned(timing, where, message):
    source = _ellipse(f"terminate at {timing}")
    d = next(d for d in check_text(source).diagnostics if d.severity == "error")
    assert message in d.message
    line = source.splitlines()[d.span.line - 1]
    assert line[d.span.column - 1:].startswith(where)


def test_a_count_or_condition_is_an_event_time_only():
    source = _ellipse("predict p at T0 + 1 h { to apoapsis(Earth, 2) }\nterminate at T0 + 2 h")
    d = next(d for d in check_text(source).diagnostics if d.severity == "error")
    assert "taken as an event's time" in d.message and d.span.line == source.splitlines().index(
        "predict p at T0 + 1 h { to apoapsis(Earth, 2) }") + 1


def test_mis_check_exits_1_on_a_bad_condition(tmp_path):
    path = tmp_path / "bad.mis"
    path.write_text(_ellipse("terminate at when altitude(Earth) < 1 deg"))
    run = subprocess.run([sys.executable, "-m", "mis.interpreter.cli", "check", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1
    assert "bad.mis:10:39: error: expected a length" in run.stdout + run.stderr


def test_the_json_form_keeps_the_count_and_the_condition():
    loaded = check_text(_ellipse("predict a at apoapsis(Earth, 2)\nterminate at when speed(Earth) > 5 km/s"))
    events = {e.name: e for e in loaded.loaded.scenario.events}
    assert events["a"].time.count == 2
    c = events["terminate"].time.condition
    assert (c.quantity, c.body, c.op, c.value) == ("speed", "Earth", ">", 5.0)
    assert events["terminate"].time.describe() == "when speed(Earth) > 5 km/s"


def test_every_quantity_has_a_dimension_the_front_end_checks():
    from mis.interpreter.frontend.units import DIMENSIONS
    from mis.stdlib import quantities

    assert {q.dimension for q in quantities.QUANTITIES.values()} <= set(DIMENSIONS)
