"""The actual values of the uncertain parameters in simulate and Monte Carlo modes: each sample draws
every declared parameter (GM, station location; solve_for, consider, ignore) from its prior.
Truth: over a Monte Carlo the estimation error has the filter's P_K (consider: the consider
covariance; ignore: the generalized covariance's P_actual) within chi-square bounds, also along the
direction the parameter dominates, where the same filter flown without the draws falls far below
them; the draws have the prior's variance; a station displaced by δ moves a measurement by its
analytic station partials times δ; the same seed gives the same draws, and the store keeps them."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg
from scenario_runs import final_covariance

from mis.interpreter.run.execute import run
from mis.interpreter.montecarlo.sample import montecarlo
from mis.interpreter.navigation.covariance import parameters
from mis.interpreter.frontend.session import check_text
from mis.interpreter.navigation.simulation import SampleLayer
from mis.interpreter.montecarlo.statistics import chi2_ppf
from mis.stdlib.environment import Environment
from mis.stdlib.ephemeris import Ephemeris
from mis.stdlib.measurements import GeodeticStation, displaced, station_range, station_range_rate

# A translunar coast tracked by Madrid from T0 + 3 h (its pass) to T0 + 8 h. The small injection
# errors (0.1 km, 0.1 m/s) keep the linearised filter of simulate mode in the linear regime.
COAST = '''mission "actual parameters" {{
  epoch 2026-02-28T16:27:47.799 UTC
  propagator nbody {{ bodies [Earth, Moon, Sun] }}
}}
{world}
{body}
station madrid {{ lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 10 deg{station} }}
initial injection at T0 {{
  state cartesian ICRF Earth {{
    r [6575.751741, 95.812467, -149.113609] km; v [-0.2579063372, 9.5985733866, -5.2058632211] km/s
  }}
  covariance diag(0.1 km, 0.1 km, 0.1 km, 0.1 m/s, 0.1 m/s, 0.1 m/s)
}}
measure dsn from T0 + 3 h to T0 + 8 h every 10 min {{
  range madrid {{ sigma 10 m }}
  range_rate madrid {{ sigma 1 mm/s }}
}}
terminate at T0 + 8 h
'''

CASES = {  # name: (world, body, station)
    "gm consider": ("", "body Earth { gm_sigma 1 km^3/s^2 consider }", ""),
    "gm ignore": ("world actual { }", "body Earth { gm_sigma 1 km^3/s^2 ignore }", ""),
    "station solve_for": ("", "", "; location_sigma 10 m solve_for"),
}
SAMPLES, OFF_SAMPLES = 150, 20


def scenario(world="", body="", station=""):
    checked = check_text(COAST.format(world=world, body=body, station=station))
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    return checked.loaded.scenario


def error(e: dict) -> list[float]:
    return e["r_km"] + e["v_km_s"]


def mean_nees(x: np.ndarray, p: np.ndarray) -> float:
    return float(np.mean(np.einsum("ij,ij->i", x, np.linalg.solve(p, x.T).T)))


def bounds(dof: int, n: int) -> tuple[float, float]:
    """0.999 two-sided bounds of the mean of n chi-square(dof) variables."""
    return chi2_ppf(0.0005, dof * n) / n, chi2_ppf(0.9995, dof * n) / n


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_monte_carlo_with_drawn_parameters_matches_the_filters_covariance(case, tmp_path, monkeypatch):
    """SAMPLES samples through the Monte Carlo executor (in-process) and its store. The mean NEES of the
    final estimation error against P (the filter's P_K; for an ignore parameter the generalized
    covariance's P_actual) is within the chi2(6n)/n bounds, and so is its 1-dof part along w, the
    direction where P most exceeds P_0, the covariance of a filter without the parameter. Against P_0
    the same samples are far outside, and the filter flown with the draws switched off has along w a
    mean far below the lower bound: without the draws this test fails."""
    world, body, station = CASES[case]
    s = scenario(world, body, station)
    last = final_covariance(s)
    p = np.array(last["P_actual"] if world else last["P"])
    p0 = np.array(final_covariance(scenario()).get("P"))
    lam, vec = scipy.linalg.eigh(p, p0)
    w = vec[:, -1]
    assert lam[-1] > 10, lam  # the parameter matters to the final error

    mc = montecarlo(s, 0, SAMPLES, tmp_path, workers=1, scheduler=None, resume=False)
    assert mc.failures == 0
    sims = [r["simulation"] for r in mc.results]
    x = np.array([error(sim["estimation_error_final"]) for sim in sims])
    lo6, hi6 = bounds(6, SAMPLES)
    nees = mean_nees(x, p)
    assert lo6 < nees < hi6, (case, nees, lo6, hi6)
    lo1, hi1 = bounds(1, SAMPLES)
    along = float(np.mean((x @ w) ** 2) / (w @ p @ w))
    assert lo1 < along < hi1, (case, along, lo1, hi1)
    assert mean_nees(x, p0) > 3 * hi6, (case, mean_nees(x, p0))

    priors = {q.name: q.sigma for q in parameters(s)}
    drawn = np.array([[sim["parameters"][k] for k in priors] for sim in sims])
    ratio = np.var(drawn, axis=0, ddof=1) / np.array(list(priors.values())) ** 2
    assert np.all(chi2_ppf(0.0005, SAMPLES - 1) / (SAMPLES - 1) < ratio), (case, ratio)
    assert np.all(ratio < chi2_ppf(0.9995, SAMPLES - 1) / (SAMPLES - 1)), (case, ratio)

    monkeypatch.setattr(SampleLayer, "draw_parameters", lambda self: None)  # the actual world as assumed
    off = []
    for seed in range(OFF_SAMPLES):
        result = run(s, "simulate", None, [], seed=seed)
        assert result.status == "ok" and result.simulation["parameters"] == {}
        off.append(error(result.simulation["final"]["estimation_error"]))
    off_along = float(np.mean((np.array(off) @ w) ** 2) / (w @ p @ w))
    assert off_along < bounds(1, OFF_SAMPLES)[0], (case, off_along)


def test_the_same_seed_draws_the_same_parameters_and_the_summary_and_store_record_them(tmp_path):
    s = scenario("", CASES["gm consider"][1], CASES["station solve_for"][2])
    names = ["gm.Earth", "station.madrid.lat", "station.madrid.lon", "station.madrid.alt"]
    first = run(s, "simulate", tmp_path / "a", seed=5, index=2)
    again = run(s, "simulate", None, [], seed=5, index=2)
    other = run(s, "simulate", None, [], seed=5, index=3)
    assert list(first.simulation["parameters"]) == names
    assert again.simulation["parameters"] == first.simulation["parameters"]
    assert again.simulation["final"] == first.simulation["final"]
    assert all(other.simulation["parameters"][k] != first.simulation["parameters"][k] for k in names)
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["simulation"]["parameters"] == first.simulation["parameters"]

    mc = montecarlo(s, 5, 3, tmp_path / "mc", workers=1, scheduler=None, resume=False)
    stored = mc.results[2]["simulation"]
    assert stored["parameters"] == first.simulation["parameters"]
    assert stored["estimation_error_final"] == first.simulation["final"]["estimation_error"]


def test_a_gm_the_actual_world_gives_is_not_drawn():
    """As in the generalized covariance: `gm_scale` makes the actual GM known, not drawn."""
    s = scenario("world actual { gm_scale Earth 1.000002 }", CASES["gm consider"][1],
                 CASES["station solve_for"][2])
    result = run(s, "simulate", None, [], seed=1)
    assert result.status == "ok", result.failure
    assert "gm.Earth" not in result.simulation["parameters"]
    assert "station.madrid.alt" in result.simulation["parameters"]


def test_shifted_environment_moves_gm_by_the_delta_over_overrides_and_scales():
    env = Environment(Ephemeris(), {"Earth": 398600.0}, {"Moon": 1.01, "Earth": 1.001})
    out = env.shifted({"gm.Moon": 0.5, "gm.Earth": -2.0})
    assert out.gm("Moon") == pytest.approx(env.gm("Moon") + 0.5, rel=1e-15)
    assert out.gm("Earth") == pytest.approx(env.gm("Earth") - 2.0, rel=1e-15)
    assert out.gm("Sun") == env.gm("Sun") and env.gm("Moon") != out.gm("Moon")  # env itself unchanged
    with pytest.raises(ValueError, match="station.madrid.lat"):
        env.shifted({"station.madrid.lat": 1e-6})


@pytest.mark.parametrize("model", [station_range, station_range_rate])
def test_a_displaced_station_moves_the_measurement_by_its_station_partials(model):
    """Central differences of the model at displaced stations against the analytic partials (STAPRL)."""
    st = GeodeticStation(np.radians(40.4314), np.radians(-4.2481), 0.8)
    x = np.array([-52000.0, 71000.0, 30500.0, -1.2, 1.9, 0.7])
    et = 825595269.0
    m = model(x, st, et)
    for j, (comp, step) in enumerate((("lat", 1e-7), ("lon", 1e-7), ("alt", 1e-3))):
        d = model(x, displaced(st, {comp: step}), et).value - model(x, displaced(st, {comp: -step}), et).value
        assert d / (2 * step) == pytest.approx(m.partials["station"][0, j], rel=1e-5, abs=1e-12)
    with pytest.raises(ValueError):
        displaced(st, {"radius": 1.0})
