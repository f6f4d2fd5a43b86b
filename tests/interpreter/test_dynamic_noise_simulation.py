"""Dynamic noise in simulate and Monte Carlo modes: over each interval the filter predicts across,
the actual state receives a kick w ~ N(0, Q'(Δt)) of STEAP (5.23) (Q' from the actual world's
`dynamic_noise`, else the assumed world's). Truth: the kicks have Q's variances; over a Monte
Carlo the final estimation error has the filter's P_K (assumed noise only) or the generalized
covariance's P_actual (an actual noise 4x the assumed) within chi-square bounds, also along the
direction the noise dominates, where the same filter flown without the kicks falls far below them;
without dynamic noise (or with K = 0) nothing is drawn and a sample is as before."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import scipy.linalg
from scenario_runs import TRACKED_COAST as COAST
from scenario_runs import checked_scenario, final_covariance

from mis.interpreter.run.execute import run
from mis.interpreter.montecarlo.sample import montecarlo
from mis.interpreter.navigation.covariance import CovarianceLayer
from mis.interpreter.navigation.simulation import SampleLayer
from mis.interpreter.montecarlo.statistics import chi2_ppf
from mis.stdlib.estimation import dynamic_noise

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

# A translunar coast tracked for 8 h (scenario_runs.TRACKED_COAST). Its small
# injection errors keep the linearised filter in the linear regime; K = 1e-17 km^2/s^4 over the
# 10 min between measurements (0.19 m, 1.9 mm/s per step) makes P_K 73 times P_K without noise
# along one direction.
K = 1e-17  # km^2/s^4
ASSUMED = f"world assumed {{ dynamic_noise [{K}, {K}, {K}] km^2/s^4 }}"
ACTUAL_4X = f"world actual {{ dynamic_noise [{4 * K}, {4 * K}, {4 * K}] km^2/s^4 }}"
SAMPLES, OFF_SAMPLES = 200, 40


def scenario(*worlds: str):
    return checked_scenario(COAST.format(world="\n".join(worlds), bias=""))


def error(e: dict) -> list[float]:
    return e["r_km"] + e["v_km_s"]


def final_errors(s, n: int) -> np.ndarray:
    out = []
    for seed in range(n):
        result = run(s, "simulate", None, [], seed=seed)
        assert result.status == "ok", result.failure
        out.append(error(result.simulation["final"]["estimation_error"]))
    return np.array(out)


def mean_nees(x: np.ndarray, p: np.ndarray) -> float:
    return float(np.mean(np.einsum("ij,ij->i", x, np.linalg.solve(p, x.T).T)))


def along(x: np.ndarray, p: np.ndarray, w: np.ndarray) -> float:
    return float(np.mean((x @ w) ** 2) / (w @ p @ w))


def bounds(dof: int, n: int) -> tuple[float, float]:
    """0.999 two-sided bounds of the mean of n chi-square(dof) variables."""
    return chi2_ppf(0.0005, dof * n) / n, chi2_ppf(0.9995, dof * n) / n


def noise_direction(p: np.ndarray) -> np.ndarray:
    """w: where p most exceeds P_K of the filter without dynamic noise (which it clearly does)."""
    p0 = np.array(final_covariance(scenario())["P"])
    lam, vec = scipy.linalg.eigh(p, p0)
    assert lam[-1] > 20 and np.trace(np.linalg.solve(p0, p)) > 5 * 6, lam  # the noise matters
    return vec[:, -1]


def test_a_kick_has_the_variances_of_q_and_the_actual_worlds_noise_comes_first():
    """20000 kicks over 600 s: each component's variance is Q's diagonal (5.23) within chi-square
    bounds; the actual world's K comes before the assumed one, which stands in when it has none."""
    s = scenario(ASSUMED, ACTUAL_4X)
    worlds = {w.name: w for w in s.worlds}
    nav = SimpleNamespace(noise=worlds["assumed"].dynamic_noise)  # what a kick asks of the filter
    layer = SampleLayer(nav, np.random.default_rng(3), None, worlds["actual"])
    assert list(layer.dynamic_noise()) == [4 * K] * 3
    kicks = np.array([layer.dynamic_kick(100.0, 700.0) for _ in range(20000)])
    n = len(kicks)
    ratio = np.var(kicks, axis=0, ddof=1) / np.diag(dynamic_noise([4 * K] * 3, 600.0))
    assert np.all(chi2_ppf(0.0005, n - 1) / (n - 1) < ratio), ratio
    assert np.all(ratio < chi2_ppf(0.9995, n - 1) / (n - 1)), ratio
    assert list(SampleLayer(nav, np.random.default_rng(3), None, None).dynamic_noise()) == [K] * 3
    quiet = SampleLayer(SimpleNamespace(noise=None), np.random.default_rng(3), None, None)
    assert quiet.dynamic_kick(100.0, 700.0) is None


def test_monte_carlo_with_assumed_dynamic_noise_matches_the_filters_covariance(tmp_path, monkeypatch):
    """SAMPLES samples through the Monte Carlo executor: the mean NEES of the final estimation error
    against P_K (no world actual: the actual noise is the assumed one) within chi2(6n)/n, and its
    1-dof part along w (noise_direction) within chi2(n)/n. With the kicks switched off both fall
    below their lower bounds: without the kicks this test fails."""
    s = scenario(ASSUMED)
    p = np.array(final_covariance(s)["P"])
    w = noise_direction(p)
    mc = montecarlo(s, 0, SAMPLES, tmp_path, workers=1, scheduler=None, resume=False)
    assert mc.failures == 0
    x = np.array([error(r["simulation"]["estimation_error_final"]) for r in mc.results])
    lo6, hi6 = bounds(6, SAMPLES)
    lo1, hi1 = bounds(1, SAMPLES)
    nees, nees_w = mean_nees(x, p), along(x, p, w)
    print(f"assumed noise: mean NEES {nees:.3f} in ({lo6:.3f}, {hi6:.3f}); along w {nees_w:.3f} "
          f"in ({lo1:.3f}, {hi1:.3f})")
    assert lo6 < nees < hi6
    assert lo1 < nees_w < hi1

    monkeypatch.setattr(SampleLayer, "dynamic_kick", lambda self, t0, t1: None)
    off = final_errors(s, OFF_SAMPLES)
    off_nees, off_w = mean_nees(off, p), along(off, p, w)
    print(f"kicks off: mean NEES {off_nees:.3f} (lower bound {bounds(6, OFF_SAMPLES)[0]:.3f}); "
          f"along w {off_w:.4f} (lower bound {bounds(1, OFF_SAMPLES)[0]:.3f})")
    assert off_nees < bounds(6, OFF_SAMPLES)[0]
    assert off_w < bounds(1, OFF_SAMPLES)[0]


def test_an_actual_noise_4x_the_assumed_matches_the_generalized_covariance_not_the_filters():
    """The actual world's dynamic_noise is the truth's: the samples' mean NEES against P_actual of the
    generalized covariance (zero mean) within bounds, against the filter's P_K far above them."""
    s = scenario(ASSUMED, ACTUAL_4X)
    last = final_covariance(s)
    p_k, p_actual = np.array(last["P"]), np.array(last["P_actual"])
    assert np.max(np.abs(last["mean_actual"])) == 0.0
    w = noise_direction(p_actual)
    x = final_errors(s, SAMPLES)
    lo6, hi6 = bounds(6, SAMPLES)
    lo1, hi1 = bounds(1, SAMPLES)
    nees, nees_w, nees_k = mean_nees(x, p_actual), along(x, p_actual, w), mean_nees(x, p_k)
    print(f"actual noise 4x: mean NEES vs P_actual {nees:.3f}, along w {nees_w:.3f}; vs P_K {nees_k:.3f} "
          f"(bounds ({lo6:.3f}, {hi6:.3f}))")
    assert lo6 < nees < hi6
    assert lo1 < nees_w < hi1
    assert nees_k > 1.5 * hi6


def test_without_dynamic_noise_nothing_is_drawn_and_a_sample_is_unchanged(monkeypatch):
    """The random stream: a run without dynamic noise, with K = 0 in the assumed world and with K = 0
    in the actual world draw the same numbers (no kick draws any), so the actual trajectory is the
    same to the bit; with dynamic noise, a kick is drawn over exactly the intervals the filter predicts
    across."""
    predicted, kicked = [], []
    advance, kick = CovarianceLayer.advance, SampleLayer.dynamic_kick

    def spy_advance(self, t0, x0, t1, phi):
        out = advance(self, t0, x0, t1, phi)
        if out is not None:
            predicted.append((t0, t1))
        return out

    def spy_kick(self, t0, t1):
        out = kick(self, t0, t1)
        kicked.append((t0, t1, out is not None))
        return out

    monkeypatch.setattr(CovarianceLayer, "advance", spy_advance)
    monkeypatch.setattr(SampleLayer, "dynamic_kick", spy_kick)
    zero = "dynamic_noise [0, 0, 0] km^2/s^4"
    runs = {}
    for name, worlds in {"absent": (), "assumed zero": (f"world assumed {{ {zero} }}",),
                         "actual zero": (f"world actual {{ {zero} }}",)}.items():
        predicted.clear(), kicked.clear()
        runs[name] = run(scenario(*worlds), "simulate", None, [], seed=4)
        assert runs[name].status == "ok" and len(kicked) > 40
        assert not any(k for *_, k in kicked)
    base = runs["absent"].simulation
    assert runs["actual zero"].simulation == base  # the same filter, the same random numbers
    same = runs["assumed zero"].simulation  # the filter adds a zero Q: its estimate to round-off
    assert same["final"]["actual_deviation"] == base["final"]["actual_deviation"]
    assert same["residuals"] == base["residuals"]
    assert error(same["final"]["estimation_error"]) == pytest.approx(error(base["final"]["estimation_error"]),
                                                                      rel=1e-9, abs=1e-15)
    predicted.clear(), kicked.clear()
    noisy = run(scenario(ASSUMED), "simulate", None, [], seed=4)
    assert noisy.status == "ok"
    assert [(a, b) for a, b, _ in kicked] == predicted and all(k for *_, k in kicked)
    assert noisy.simulation["final"]["actual_deviation"] != base["final"]["actual_deviation"]
