"""Navigation of released probes in simulate mode (STEAP SIMUL PROBS): the probe's actual state from
the bus's plus the separation error, its estimate from the bus's, its own scheduled measurements.
Checked against covariance mode's P_K of the probe (the χ² bounds of a Monte Carlo's mean NEES and
sample σ, without and with probe measurements), the bus itself (a probe released without ΔV flies
as the bus), the bus's own simulation (unchanged, bit for bit, by a probe and its schedule) and
`mis run` (summary.json, /residual/<site>)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from scenario_runs import Capture, checked_scenario

from mis.interpreter.montecarlo import statistics
from mis.interpreter.run.execute import run
from mis.interpreter.montecarlo.sample import sample
from mis.interpreter.montecarlo.executor import Job
from mis.interpreter.output import schemas
from mis.interpreter.navigation.probes import probe_generator

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

MIS = Path(sys.executable).parent / "mis"
SEED = 7
SAMPLES = 150
CONFIDENCE = 0.99  # of the χ² bounds a Monte Carlo statistic is held to

# An eccentric Earth orbit from its perigee at 7000 km; dispersions small enough that the linear
# filter's second-order terms (range curvature d²/2r) stay well below the noise.
HEADER = '''mission "probe sim" {
  epoch 2026-03-01T00:00:00 UTC
  propagator conic { center Earth }
  mode simulate
}
spacecraft bus {
  mass 500 kg
  probe lander { mass 50 kg; kind main }
}
station center { geocentric }
initial injection at T0 {
  state cartesian ICRF Earth { r [7000, 0, 0] km; v [0, 9.8, 3.6] km/s }
  covariance diag(100 m, 200 m, 50 m, 0.1 m/s, 0.05 m/s, 0.2 m/s)
}
measure bus_track from T0 + 10 min to T0 + 20 h every 1 h { range center { sigma 10 m } }
'''
RELEASE = '''probe_release drop at T0 + 1 h {
  probe lander; dv [0.001, 0, 0] km/s; stop T0 + 10 h; separation_sigma 0.1 m/s
}
'''
END = 'terminate at T0 + 12 h\n'
PROBE_TRACK = '''measure lander_track from T0 to T0 + 20 h every 30 min {
  vehicle lander
  range center { sigma 100 m; bias 100 m consider }
}
'''
COAST = HEADER + RELEASE + END
TRACKED = HEADER + RELEASE + END + PROBE_TRACK


def simulate(scenario, index: int, seed: int = SEED, recorders=()):
    result = run(scenario, "simulate", None, list(recorders), seed=seed, index=index)
    assert result.status == "ok", result.failure
    return result


def probe_stop(result) -> dict:
    return next(e for e in result.events if e["kind"] == "probe_release")["probe_stop"]


def final_probe_p(scenario, mode: str = "covariance") -> np.ndarray:
    cap = Capture()
    result = run(scenario, mode, None, [cap], seed=SEED)
    assert result.status == "ok", result.failure
    return np.array(cap.covariances["lander"][-1]["P"])


def monte_carlo(text: str) -> dict:
    """SAMPLES Monte Carlo samples in-process (the workers' mc_run.sample): the probe's estimation
    errors and NEES at its stop, the records, covariance mode's run and its P_K of the probe there."""
    s = checked_scenario(text)
    job = Job(SEED, s.model_dump(mode="json", by_alias=True))
    records = [sample(job, index) for index in range(SAMPLES)]
    assert all(r["status"] == "ok" for r in records)
    probes = [r["simulation"]["probes"]["lander"] for r in records]
    errors = [p["estimation_error"]["r_km"] + p["estimation_error"]["v_km_s"] for p in probes]
    cap = Capture()
    predicted = run(s, "covariance", None, [cap])
    return {"errors": np.array(errors), "nees": np.array([p["nees"] for p in probes]), "records": records,
            "predicted": predicted, "P": np.array(cap.covariances["lander"][-1]["P"])}


@pytest.fixture(scope="module")
def coast() -> dict:
    return monte_carlo(COAST)


@pytest.fixture(scope="module")
def tracked() -> dict:
    return monte_carlo(TRACKED)


def check_against_covariance(mc: dict, label: str) -> None:
    """Mean NEES within the χ²(6 N)/N bounds; each component's sample σ over covariance mode's σ
    within the χ²(N-1) bounds; the sample mean's Mahalanobis N m̄ᵀ P⁻¹ m̄ below χ²_6's quantile."""
    e, p = mc["errors"], mc["P"]
    check = statistics.chi2_consistency(statistics.nees(e, p), 6, CONFIDENCE)
    mean, cov = statistics.sample_covariance(e)
    ratios = np.sqrt(np.diag(cov) / np.diag(p))
    lo, hi = statistics.sigma_ratio_bounds(len(e), CONFIDENCE)
    bias = float(len(e) * mean @ np.linalg.solve(p, mean))
    m_lo, m_hi = check["mean_bounds"]
    print(f"{label}: mean NEES {check['mean']:.3f} in [{m_lo:.3f}, {m_hi:.3f}]; "
          f"σ_MC/σ_cov {np.array2string(ratios, precision=3)} in [{lo:.3f}, {hi:.3f}]; "
          f"N m̄ᵀP⁻¹m̄ {bias:.2f}; rms |δe_r| {np.sqrt(np.mean(np.sum(e[:, :3]**2, 1))):.3f} km "
          f"(√tr P_r {np.sqrt(np.trace(p[:3, :3])):.3f} km)")
    assert check["mean_consistent"]
    assert np.all((lo <= ratios) & (ratios <= hi))
    assert bias < statistics.chi2_ppf(CONFIDENCE, 6)
    # each sample's own NEES is against its filter's P_K, which is covariance mode's
    assert np.allclose(mc["nees"], statistics.nees(e, p), rtol=1e-6)


def test_the_probe_filter_in_simulate_mode_is_covariance_modes():
    s = checked_scenario(TRACKED)
    assert np.array_equal(final_probe_p(s, "simulate"), final_probe_p(s))


def test_probe_estimation_error_without_measurements_matches_its_covariance(coast):
    check_against_covariance(coast, "bus knowledge + separation, propagated")


def test_probe_estimation_error_with_measurements_matches_its_covariance(tracked):
    check_against_covariance(tracked, "19 probe ranges with a consider bias")


@pytest.mark.parametrize("which", ["coast", "tracked"])
def test_the_montecarlo_block_holds_the_probe_against_covariance_mode(request, which):
    mc = request.getfixturevalue(which)
    block = statistics.montecarlo_summary(mc["records"], SEED, confidence=CONFIDENCE,
                                          covariance_summary={"events": mc["predicted"].events})
    stats = block["probes"]["lander"]
    assert stats["n"] == SAMPLES and stats["nees"]["mean"] == pytest.approx(float(np.mean(mc["nees"])))
    assert stats["nees"]["mean_consistent"]
    compared = block["covariance_comparison"]["probes"]["lander"]
    assert len(compared) == 6 and all(c["consistent"] for c in compared.values())
    stop = probe_stop(mc["predicted"])["covariance"]
    assert compared["estimation_error.sigma_r_km.0"]["predicted"] == stop["sigma_r_km"][0]


def test_probe_measurements_shrink_the_estimation_error(coast, tracked):
    def rms(mc):
        return float(np.sqrt(np.mean(np.sum(mc["errors"][:, :3] ** 2, 1))))

    print(f"rms position estimation error at the stop: {rms(coast):.3f} km without, "
          f"{rms(tracked):.3f} km with")
    assert rms(tracked) < 0.3 * rms(coast)


def test_a_probe_released_without_dv_or_separation_error_flies_as_the_bus():
    """No ΔV, no separation error, the bus untracked after the release, both to T0 + 12 h: the probe's
    actual state and estimate are the bus's, so are its deviations and NEES."""
    text = HEADER.replace("to T0 + 20 h every 1 h", "to T0 + 50 min every 10 min") + \
        "probe_release drop at T0 + 1 h { probe lander; stop T0 + 12 h }\n" + END
    result = simulate(checked_scenario(text), 3)
    probe, bus = probe_stop(result)["simulation"], result.simulation["final"]
    for key in ("actual_deviation", "estimate", "estimation_error"):
        for part in ("r_km", "v_km_s"):
            assert np.allclose(probe[key][part], bus[key][part], rtol=1e-7, atol=1e-9), (key, part)
    assert probe["nees"] == pytest.approx(bus["nees"], rel=1e-6)
    assert probe["separation_error_m_s"] == [0.0, 0.0, 0.0] and probe["residuals"] == 0


def test_the_same_seed_gives_the_same_probe_result():
    s = checked_scenario(TRACKED)
    first, again, other = (probe_stop(simulate(s, i))["simulation"] for i in (5, 5, 6))
    assert first == again
    assert first["estimation_error"] != other["estimation_error"]


def test_the_bus_simulation_is_unchanged_by_the_probe_and_its_schedule():
    """The probe draws from its own generator: the bus's random stream, and so every bus number, is
    that of a run without the probe (where a zero maneuver stops the bus at the release epoch, as
    the release does: the same arcs, bit for bit)."""

    def bus(text: str, index: int):
        cap = Capture()
        result = simulate(checked_scenario(text), index, recorders=[cap])
        events = [e for e in result.events if e["kind"] not in ("probe_release", "maneuver")]
        residuals = [r for r in cap.residuals if "vehicle" not in r]
        covariances = [(c["et"], c["P"]) for c in cap.covariances["bus"]]
        final = {k: v for k, v in result.final.items() if k != "mass_kg"}  # less the probe's mass
        return result.simulation, events, residuals, covariances, final

    without = HEADER + "maneuver hold at T0 + 1 h { dv [0, 0, 0] m/s }\n" + END
    for index in (0, 1):
        alone = bus(without, index)
        assert len(alone[2]) == 12 and alone[0]["parameters"] == {}
        assert bus(COAST, index) == alone
        assert bus(TRACKED, index) == alone


def test_the_probe_generator_is_its_own_stream():
    bus = np.random.default_rng([SEED, 4]).normal(size=4)
    lander = probe_generator(SEED, 4, "lander").normal(size=4)
    assert not np.allclose(bus, lander)
    assert not np.allclose(lander, probe_generator(SEED, 4, "spare").normal(size=4))
    assert np.array_equal(lander, probe_generator(SEED, 4, "lander").normal(size=4))


def test_the_probe_stop_reports_its_simulation_and_residuals():
    cap = Capture()
    result = simulate(checked_scenario(TRACKED), 2, recorders=[cap])
    sim = probe_stop(result)["simulation"]
    assert sim["residuals"] == 19 and sim["nis"]["steps"] == 19
    assert list(sim["parameters"]) == ["bias.lander_track.range.center.0"]  # the bus's draws are not repeated
    lo, hi = sim["nees_bounds"]
    assert (lo, hi) == pytest.approx((statistics.chi2_ppf(0.025, 6), statistics.chi2_ppf(0.975, 6)))
    assert sim["nees_consistent"] == (lo <= sim["nees"] <= hi)
    assert result.navigation["probes"]["lander"]["measurements_processed"] == 19
    mine = [r for r in cap.residuals if r.get("vehicle") == "lander"]
    assert len(mine) == 19 and len(cap.residuals) == 19 + result.simulation["residuals"]
    for r in mine:
        jsonschema.validate(r, schemas.RESIDUAL)
    assert [m["et"] for m in cap.measurements if m.get("vehicle") == "lander"] == [r["et"] for r in mine]
    record = sample(Job(SEED, checked_scenario(TRACKED).model_dump(mode="json", by_alias=True)), 2)
    assert record["simulation"]["probes"]["lander"] == {k: sim[k] for k in ("nees", "estimation_error")}


def test_run_writes_the_probe_simulation_to_summary_and_mcap(tmp_path):
    f = tmp_path / "probe.mis"
    f.write_text(TRACKED)
    done = subprocess.run([str(MIS), "run", str(f), "--out", str(tmp_path / "out"), "--seed", "3"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    stop = next(e for e in summary["events"] if e["kind"] == "probe_release")["probe_stop"]
    assert stop["simulation"]["residuals"] == 19 and "covariance" in stop
    topics: dict[str, list[dict]] = {}
    with open(tmp_path / "out" / "run.mcap", "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            topics.setdefault(channel.topic, []).append(json.loads(message.data))
    residuals = topics["/residual/center"]
    assert sum(1 for r in residuals if r.get("vehicle") == "lander") == 19
    assert sum(1 for r in residuals if "vehicle" not in r) == summary["simulation"]["residuals"]


MINIS = '''mission "minis sim" {
  epoch 2026-03-01T00:00:00 UTC
  propagator conic { center Earth }
  mode simulate
}
spacecraft bus {
  mass 500 kg
  probe minis { mass 10 kg; kind mini }
}
station center { geocentric }
initial injection at T0 {
  state cartesian ICRF Earth { r [100000, 0, 0] km; v [-3.0, 0.3, 0.1] km/s }
  covariance diag(100 m, 200 m, 50 m, 0.1 m/s, 0.05 m/s, 0.2 m/s)
}
measure bus_track from T0 + 10 min to T0 + 20 h every 1 h { range center { sigma 10 m } }
probe_release spin at T0 + 1 h {
  probe minis; body Earth; entry_radius 6478 km; spin_rate 60 deg/s; boom 2 m; separation_sigma 0.1 m/s
  sites [[12.01, -52.63] deg, [11.21, -52.13] deg, [11.21, -53.13] deg]
}
measure mini_track from T0 + 2 h to T0 + 20 h every 2 h { vehicle minis; range center { sigma 100 m } }
terminate at T0 + 2 h
'''


def test_miniprobes_are_navigated_each_with_its_own_draws():
    """A hyperbolic Earth approach to an entry sphere ~8 h after the release: each miniprobe (targeted
    from the sample's estimate) carries its sample to entry through its 3 ranges of `mini_track`."""
    cap = Capture()
    result = simulate(checked_scenario(MINIS), 1, recorders=[cap])
    release = next(e for e in result.events if e["kind"] == "probe_release")
    sims = {m["probe"]: m["stop"]["simulation"] for m in release["miniprobes"]}
    assert list(sims) == ["minis_1", "minis_2", "minis_3"]
    for name, sim in sims.items():
        assert sim["residuals"] == 3 and np.isfinite(sim["nees"])
        assert sum(1 for r in cap.residuals if r.get("vehicle") == name) == 3
        assert np.linalg.norm(sim["separation_error_m_s"]) > 0
    errors = [tuple(s["separation_error_m_s"]) for s in sims.values()]
    assert len(set(errors)) == 3  # three generators, one per miniprobe's name


# The bus is tracked from three DSN stations until the release, so that its knowledge (P_K, ~0.1 km)
# is far sharper than its dispersion about the nominal (P_C, the 2 km / 0.2 m/s injection propagated).
RETARGETED = '''mission "minis retargeted" {
  epoch 2026-03-01T00:00:00 UTC
  propagator conic { center Earth }
  mode simulate
}
spacecraft bus {
  mass 500 kg
  probe minis { mass 10 kg; kind mini }
}
station goldstone { lat 35.4267 deg; lon -116.89 deg; alt 1.0 km; min_elevation 5 deg }
station madrid { lat 40.4314 deg; lon -4.2481 deg; alt 0.8 km; min_elevation 5 deg }
station canberra { lat -35.4014 deg; lon 148.9817 deg; alt 0.7 km; min_elevation 5 deg }
initial injection at T0 {
  state cartesian ICRF Earth { r [100000, 0, 0] km; v [-3.0, 0.3, 0.1] km/s }
  covariance diag(500 m, 500 m, 500 m, 0.05 m/s, 0.05 m/s, 0.05 m/s)
}
measure bus_track from T0 + 10 min to T0 + 4 h every 10 min {
  range goldstone { sigma 10 m }
  range madrid { sigma 10 m }
  range canberra { sigma 10 m }
  range_rate goldstone { sigma 1 mm/s }
  range_rate madrid { sigma 1 mm/s }
  range_rate canberra { sigma 1 mm/s }
}
probe_release spin at T0 + 4.5 h {
  probe minis; body Earth; entry_radius 6478 km; spin_rate 60 deg/s; boom 2 m; separation_sigma 0.01 m/s
  sites [[12.01, -52.63] deg, [11.21, -52.13] deg, [11.21, -53.13] deg]
}
terminate at T0 + 5 h
'''


def test_miniprobes_fly_the_control_covariance_that_covariance_mode_assumes():
    """STEAP PROBE: a miniprobe's release is targeted from the estimate, so its control covariance is
    its knowledge, P_C = P_K + Q. Truth: covariance mode's P of each miniprobe at its entry (linear,
    independent of the draws). In each sample the release is targeted from the sample's estimate, so
    the actual deviations δX = X − X̃ of the probes from their nominals (nonlinear flights) have,
    component by component, an rms over 8 samples within the χ²(8) 99.9 % bounds of covariance
    mode's σ (the probe matched by its site: a sample may number the probes differently). Targeted
    from the bus's nominal (the old code) the deviation is the bus's dispersion P_C, 6-24 σ."""
    n = 8
    s = checked_scenario(RETARGETED)
    cap = Capture()
    predicted = run(s, "covariance", None, [cap], seed=SEED)
    assert predicted.status == "ok", predicted.failure
    sigma = {}
    for m in next(e for e in predicted.events if e["kind"] == "probe_release")["miniprobes"]:
        cov = m["stop"]["covariance"]
        assert cov["control"]["sigma_r_km"] == pytest.approx(cov["sigma_r_km"], rel=1e-9)  # P_C = P_K
        assert max(cov["sigma_r_km"]) < 0.25  # km: the knowledge, from a 0.5 km prior
        sigma[tuple(m["site_deg"])] = np.sqrt(np.diag(cap.covariances[m["probe"]][-1]["P"])[:6])
    normalised: dict[tuple, list[np.ndarray]] = {site: [] for site in sigma}
    for index in range(n):
        for m in next(e for e in simulate(s, index).events if e["kind"] == "probe_release")["miniprobes"]:
            d, site = m["stop"]["simulation"]["actual_deviation"], tuple(m["site_deg"])
            normalised[site].append(np.array(d["r_km"] + d["v_km_s"]) / sigma[site])
    lo, hi = (math.sqrt(statistics.chi2_ppf(q, n) / n) for q in (0.0005, 0.9995))
    for site, values in normalised.items():
        assert len(values) == n
        ratios = np.sqrt(np.mean(np.square(values), axis=0))  # rms of δX_j / σ_j, zero mean
        print(f"site {site}: rms δX/σ_cov {np.array2string(ratios, precision=2)} in [{lo:.2f}, {hi:.2f}]")
        assert np.all((lo <= ratios) & (ratios <= hi)), (site, ratios)
