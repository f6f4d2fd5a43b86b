"""Orbit determination numerics (stdlib/orbit_determination.py) validated against truth: a
two-body translunar arc (the conic propagator, exact), tracked in range and range rate by three
DSN stations (stdlib/observations.py) with Gaussian noise of known sigma, estimated from an a
priori 10 km and 10 m/s off.

- the batch recovers the truth within 3 sigma (every component) in at least 95 of 100 seeds;
- the post-fit residual rms is within 10 % of the noise sigma;
- the RTS smoother over the Kalman filter's pass agrees with the batch within a small fraction of
  sigma (the same linear problem, solved sequentially);
- an independent fit of the same model by scipy.optimize.least_squares (its own finite-difference
  Jacobian, no STM) matches the batch to a small fraction of sigma;
- an outlier pass is edited by the k-sigma rule and reported, and the estimate stays on truth;
- the consider share matches the estimate's actual shift under a bias of the consider parameter.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mis.stdlib import measurements as mm
from mis.stdlib.bodies import BODIES
from mis.stdlib import orbit_determination as od
from mis.stdlib.frames import earth_fixed_and_rate
from mis.stdlib.observations import GroundSite, RangePlugin, RangeRatePlugin
from mis.stdlib.propagators.conic import ConicPropagator
from mis.stdlib.timescales import to_et

T0 = to_et("2026-02-28T16:27:47.799")
X_TRUE = np.array([6575.751741, 95.812467, -149.113609, -0.2579063372, 9.5985733866, -5.2058632211])
STATIONS = {"goldstone": (35.4267, -116.89, 1.0), "madrid": (40.4314, -4.2481, 0.8),
            "canberra": (-35.4014, 148.9817, 0.7)}
SIGMA = {"range": 0.010, "range_rate": 1e-6}  # 10 m, 1 mm/s
P0 = np.diag([10.0] * 3 + [0.010] * 3) ** 2  # 10 km, 10 m/s
PROPAGATOR = ConicPropagator("Earth")


def _instrument(kind: str, station: str, bias=None):
    lat, lon, alt = STATIONS[station]
    site = GroundSite(station, mm.GeodeticStation(np.radians(lat), np.radians(lon), alt), np.radians(5.0))
    params = SimpleNamespace(sigma=SIGMA[kind], bias=bias, light_time=False)
    cls = RangePlugin if kind == "range" else RangeRatePlugin
    return cls(params, None, {"station": site}, f"dsn.{kind}.{station}")


class Tracking:
    """The truth's visible observations every `step` s over `hours`, and the measurement models."""

    def __init__(self, hours: float, step: float, bias=None):
        self.instruments = [_instrument(k, st, bias if k == "range" else None)
                            for st in STATIONS for k in ("range", "range_rate")]
        ets = T0 + 1800.0 + step * np.arange(int(hours * 3600.0 / step))
        states = od.chained_trajectory(PROPAGATOR, T0)(X_TRUE, ets).states
        self.earth = {float(t): earth_fixed_and_rate(float(t)) for t in ets}
        self.truth = []  # (et, model index, true value)
        for t, x in zip(ets, states, strict=True):
            for k, inst in enumerate(self.instruments):
                got = inst.observe(float(t), x, self.earth[float(t)])
                if not isinstance(got, str):
                    self.truth.append((float(t), k, got.value))

    def model(self, k: int, et: float, x: np.ndarray):
        got = self.instruments[k].observe(et, x, self.earth.get(et))
        return got if isinstance(got, str) else od.Modelled(got.value, got.h, got.partials)

    def problem(self, rng: np.random.Generator, x0: np.ndarray, offsets=None, **kw) -> od.Problem:
        obs = []
        for i, (t, k, value) in enumerate(self.truth):
            inst = self.instruments[k]
            noisy = value + rng.normal(0.0, inst.sigma) + (offsets or {}).get(i, 0.0)
            obs.append(od.Observed(t, inst.kind, inst.refs["station"].name, noisy, inst.sigma, k))
        return od.Problem(T0, x0, P0, obs, self.model, od.chained_trajectory(PROPAGATOR, T0), **kw)


def _apriori(rng: np.random.Generator) -> np.ndarray:
    """The truth moved 10 km and 10 m/s in random directions."""
    u, w = rng.normal(size=3), rng.normal(size=3)
    return X_TRUE + np.concatenate([10.0 * u / np.linalg.norm(u), 0.010 * w / np.linalg.norm(w)])


@pytest.fixture(scope="module")
def short():
    return Tracking(hours=12.0, step=1200.0)


@pytest.fixture(scope="module")
def long():
    return Tracking(hours=20.0, step=300.0)


@pytest.mark.slow
def test_batch_recovers_the_truth_within_3_sigma_in_95_of_100_seeds(short):
    inside = 0
    for seed in range(100):
        rng = np.random.default_rng(seed)
        result = od.batch(short.problem(rng, _apriori(rng)))
        assert result.converged
        sigma = np.sqrt(np.diag(result.covariance))
        inside += bool(np.all(np.abs(result.z - X_TRUE) < 3.0 * sigma))
    assert inside >= 95


def test_postfit_residual_rms_is_the_noise_sigma(long):
    rng = np.random.default_rng(11)
    problem = long.problem(rng, _apriori(rng))
    result = od.batch(problem)
    assert result.converged and len(problem.observations) > 250
    used = result.postfit.used
    sig = np.array([o.sigma for o in problem.observations])
    rms = np.sqrt(np.mean((result.postfit.y[used] / sig[used]) ** 2))
    assert rms == pytest.approx(1.0, rel=0.10)
    pre = od.station_statistics(problem, result.prefit)
    post = od.station_statistics(problem, result.postfit)
    for st in STATIONS:
        for kind in ("range", "range_rate"):
            assert post[st][kind]["rms_sigma"] == pytest.approx(1.0, rel=0.25)
            assert pre[st][kind]["rms_sigma"] > 100.0  # 10 km off: far outside the noise
    history = result.history
    assert history[0]["weighted_rms"] > 1e3 and history[-1]["weighted_rms"] == pytest.approx(rms, rel=1e-3)


def test_batch_and_rts_smoother_agree_within_sigma(short):
    rng = np.random.default_rng(3)
    problem = short.problem(rng, _apriori(rng))
    result = od.batch(problem)
    smooth = od.filter_and_smooth(problem, result.z, result.postfit.used)
    sigma = np.sqrt(np.diag(result.covariance))
    assert np.all(np.abs(smooth.z0 - result.z) < 0.01 * sigma)
    assert np.sqrt(np.diag(smooth.p0)) == pytest.approx(sigma, rel=1e-2)  # (0.1-0.3 %: conditioning)
    # the filter's last estimate, mapped back to t0 along the estimate's STM, is the same solution
    track = od.chained_trajectory(PROPAGATOR, T0)(result.z, np.array([smooth.t_final]))
    back = result.z + np.linalg.solve(track.stms[0], smooth.z_final - track.states[0])
    assert np.all(np.abs(back - result.z) < 0.01 * sigma)


def test_batch_matches_an_independent_scipy_least_squares_fit(short):
    from scipy.optimize import least_squares

    rng = np.random.default_rng(5)
    x0 = _apriori(rng)
    problem = short.problem(rng, x0)
    result = od.batch(problem)
    sig = np.array([o.sigma for o in problem.observations])
    value = np.array([o.value for o in problem.observations])
    prior = np.linalg.cholesky(np.linalg.inv(P0)).T  # |prior (x - x0)|² = (x - x0)^T P0^-1 (x - x0)

    def whitened(x):
        out = np.empty(len(value))
        arc = PROPAGATOR.propagate(T0, x, problem.observations[-1].et)  # no STM: the states only
        for i, o in enumerate(problem.observations):
            out[i] = (value[i] - short.model(o.model, o.et, arc.state(o.et)).value) / sig[i]
        return np.concatenate([out, prior @ (x - x0)])

    scale = np.sqrt(np.diag(P0))
    fit = least_squares(whitened, x0, x_scale=scale, diff_step=1e-9, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    sigma = np.sqrt(np.diag(result.covariance))
    assert np.all(np.abs(fit.x - result.z) < 0.005 * sigma)  # measured: 3e-4


def test_an_outlier_pass_is_edited_and_reported(long):
    rng = np.random.default_rng(8)
    madrid_range = [i for i, (t, k, _) in enumerate(long.truth)
                    if long.instruments[k].kind == "range" and long.instruments[k].refs["station"].name == "madrid"]
    bad = {i: 2.0 for i in madrid_range[5:12]}  # a pass 2 km (200 sigma) off
    x0 = _apriori(rng)
    edited = od.batch(long.problem(np.random.default_rng(8), x0, bad, edit_sigma=3.0))
    plain = od.batch(long.problem(np.random.default_rng(8), x0, bad))
    sigma = np.sqrt(np.diag(edited.covariance))
    assert set(np.flatnonzero(~edited.postfit.used)) >= set(bad)
    assert (~edited.postfit.used).sum() <= len(bad) + 3  # the noise: a few 3-sigma edits at most
    assert np.all(np.abs(edited.z - X_TRUE) < 3.0 * sigma)
    assert not np.all(np.abs(plain.z - X_TRUE) < 3.0 * sigma)  # unedited, the pass pulls it off
    stats = od.station_statistics(long.problem(np.random.default_rng(8), x0, bad), edited.postfit)
    assert stats["madrid"]["range"]["edited"] >= len(bad)
    assert any(h["edited"] >= len(bad) for h in edited.history)


def test_consider_share_is_the_shift_a_consider_bias_causes(short):
    bias = SimpleNamespace(sigma=0.005, partition="consider")
    tracking = Tracking(hours=12.0, step=1200.0, bias=bias)
    consider = tuple((inst.bias_parameter, 0.005) for inst in tracking.instruments if inst.bias_parameter)
    rng = np.random.default_rng(1)
    x0 = _apriori(rng)
    base = od.batch(tracking.problem(np.random.default_rng(1), x0, consider=consider[:1]))
    name = consider[0][0]
    k = next(i for i, inst in enumerate(tracking.instruments) if inst.bias_parameter == name)
    shifted = {i: 0.005 for i, (_, kk, _) in enumerate(tracking.truth) if kk == k}  # a 1-sigma bias
    moved = od.batch(tracking.problem(np.random.default_rng(1), x0, shifted, consider=consider[:1]))
    expected = np.sqrt(np.diag(base.consider_share))
    assert expected[:3].max() > 1e-3  # the bias matters
    assert np.abs(moved.z - base.z) == pytest.approx(expected, rel=0.02, abs=1e-9)


def test_a_solve_for_range_bias_is_recovered():
    bias = SimpleNamespace(sigma=0.050, partition="solve_for")
    tracking = Tracking(hours=20.0, step=600.0, bias=bias)
    name = next(inst.bias_parameter for inst in tracking.instruments
                if inst.bias_parameter and inst.refs["station"].name == "madrid")
    k = next(i for i, inst in enumerate(tracking.instruments) if inst.bias_parameter == name)
    true_bias = 0.030  # 30 m on Madrid's ranges
    offsets = {i: true_bias for i, (_, kk, _) in enumerate(tracking.truth) if kk == k}
    rng = np.random.default_rng(2)
    result = od.batch(tracking.problem(rng, _apriori(rng), offsets, solve_for=((name, 0.050),)))
    j = result.names.index(name)
    sigma = np.sqrt(np.diag(result.covariance))
    assert result.converged and sigma[j] < 0.5 * true_bias  # the data determine it
    assert abs(result.z[j] - true_bias) < 3.0 * sigma[j]
    assert np.all(np.abs(result.z[:6] - X_TRUE) < 3.0 * sigma[:6])


def _gm_world(dev):
    return ConicPropagator("Earth", mu=BODIES["Earth"].gm + dev.get("gm.Earth", 0.0))


def _gm_tracking(gm_offset: float, hours: float = 20.0, step: float = 600.0) -> Tracking:
    """Tracking of the truth flown with GM(Earth) + gm_offset."""
    global PROPAGATOR
    saved, PROPAGATOR = PROPAGATOR, _gm_world({"gm.Earth": gm_offset})
    try:
        return Tracking(hours=hours, step=step)
    finally:
        PROPAGATOR = saved


def _gm_problem(tracking: Tracking, rng, x0, partition: str, sigma: float) -> od.Problem:
    base = tracking.problem(rng, x0)
    trajectory = od.chained_trajectory(PROPAGATOR, T0, _gm_world, (("gm.Earth", 1e-3 * sigma),))
    parts = {"solve_for": ((("gm.Earth", sigma),), ()), "consider": ((), (("gm.Earth", sigma),))}[partition]
    return od.Problem(T0, x0, P0, base.observations, tracking.model, trajectory, *parts, dynamic=("gm.Earth",))


def test_a_solve_for_gm_is_recovered():
    offset, sigma = 2.0, 5.0  # km^3/s^2: GM(Earth) 5e-6 of itself off in the truth
    tracking = _gm_tracking(offset)
    rng = np.random.default_rng(6)
    x0 = _apriori(rng)
    result = od.batch(_gm_problem(tracking, rng, x0, "solve_for", sigma))
    s = np.sqrt(np.diag(result.covariance))
    assert result.converged and result.names[6] == "gm.Earth" and s[6] < offset / 2
    assert np.all(np.abs(result.z - np.concatenate([X_TRUE, [offset]])) < 3.0 * s)
    ignored = od.batch(tracking.problem(np.random.default_rng(6), x0))  # GM not estimated: a worse fit
    sig = np.array([o.sigma for o in tracking.problem(np.random.default_rng(6), x0).observations])
    rms = [np.sqrt(np.mean((r.postfit.y / sig) ** 2)) for r in (result, ignored)]
    assert rms[0] == pytest.approx(1.0, rel=0.1) and rms[1] > 1.05 * rms[0]


def test_the_consider_share_of_gm_is_the_shift_a_gm_error_causes():
    sigma = 0.5
    rng = np.random.default_rng(9)
    x0 = _apriori(rng)
    exact, off = _gm_tracking(0.0, 12.0, 1200.0), _gm_tracking(sigma, 12.0, 1200.0)
    base = od.batch(_gm_problem(exact, np.random.default_rng(9), x0, "consider", sigma))
    moved = od.batch(_gm_problem(off, np.random.default_rng(9), x0, "consider", sigma))
    expected = np.sqrt(np.diag(base.consider_share))
    assert expected[:3].max() > 0.1 * np.sqrt(np.diag(base.covariance))[:3].max()  # it matters
    assert np.abs(moved.z - base.z) == pytest.approx(expected, rel=0.02, abs=1e-9)
