"""Plots of a run: PNGs of the expected size and not blank, SVGs well formed, one plot per thing
the run has, and the drawn values equal to summary.json's (read from the figures' artists)."""

from __future__ import annotations

import json
import os
import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from output_support import SCENARIOS, mis

from mis.interpreter.montecarlo.executor import Job, read_store, run_samples, sample_rng
from mis.interpreter.output import plots, run_data
from mis.interpreter.output.mcap_recorder import McapRecorder
from mis.stdlib.kepler import kepler_step
from mis.stdlib.timescales import et_to_iso, to_et

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')

pytest.importorskip("matplotlib", reason="the plots extra (matplotlib) is not installed")

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
EXPECTED = {
    "coast": {"trajectory_earth", "trajectory_moon", "bplane_soi"},
    "orbit_raise": {"trajectory_earth"},
    "tracked": {"trajectory_earth", "trajectory_moon", "bplane_before", "bplane_soi", "sigma_probe"},
}


def png_size(path: Path) -> tuple[int, int]:
    """Width and height from the IHDR chunk (PNG spec: signature, then IHDR first)."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    return struct.unpack(">II", data[16:24])


def artists(fig, gid: str) -> list:
    return [a for ax in fig.axes for a in (*ax.lines, *ax.patches, *ax.collections) if a.get_gid() == gid]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_plot_is_written_as_png_and_svg_of_the_expected_size(request, name):
    run = request.getfixturevalue(name)
    folder = run.path / "plots"
    assert {p.stem for p in folder.glob("*.png")} == EXPECTED[name]
    assert {p.stem for p in folder.glob("*.svg")} == EXPECTED[name]
    import matplotlib.image

    for png in folder.glob("*.png"):
        assert png_size(png) == (plots.FIGSIZE[0] * plots.DPI, plots.FIGSIZE[1] * plots.DPI)
        pixels = matplotlib.image.imread(png)[..., :3]
        colours = np.unique((pixels * 255).round().astype(np.uint8).reshape(-1, 3), axis=0)
        assert len(colours) > 50, png  # lines, text, antialiasing: not a blank canvas
        assert np.mean(np.any(pixels < 0.9, axis=-1)) > 0.01, png  # ink on at least 1 % of the page
    for svg in folder.glob("*.svg"):
        root = ET.parse(svg).getroot()
        assert root.tag == "{http://www.w3.org/2000/svg}svg"


def test_axes_have_labels_with_units_and_legends(tracked):
    run = run_data.load(tracked.path)
    for plot in plots.figures(run):
        for ax in plot.figure.axes:
            assert "(" in ax.get_ylabel(), (plot.name, ax.get_ylabel())
            # an x label with its unit, or a shared time axis labelled on the panel below
            labelled = [a for a in plot.figure.axes if a is ax or ax.get_shared_x_axes().joined(ax, a)]
            assert any("(" in a.get_xlabel() for a in labelled), (plot.name, ax.get_xlabel())
        assert any(ax.get_legend() is not None for ax in plot.figure.axes), plot.name


def test_bplane_plot_draws_the_summary_values(tracked):
    run = run_data.load(tracked.path)
    by_name = {p.name: p for p in plots.figures(run)}
    for e in tracked.summary["events"]:
        if not e.get("bplane"):
            continue
        b, fig = e["bplane"], by_name[f"bplane_{e['name']}"].figure
        (predicted,) = artists(fig, "bplane:predicted")
        assert (predicted.get_xdata()[0], predicted.get_ydata()[0]) == (b["bdt_km"], b["bdr_km"])
        nominal = (b["bdt_km"], b["bdr_km"])
        drawn = (("bplane:knowledge1", b, 1, (0, 0)), ("bplane:knowledge3", b, 3, (0, 0)),
                 ("bplane:control1", b["control"], 1, nominal), ("bplane:control3", b["control"], 3, nominal))
        for gid, source, k, center in drawn:
            (ell,) = artists(fig, gid)
            assert ell.center == pytest.approx(center)
            assert (ell.width, ell.height, ell.angle) == pytest.approx(
                (2 * k * source["smaa_km"], 2 * k * source["smia_km"], source["theta_deg"]))


def test_ellipse_convention_matches_the_sigmas(tracked):
    """The drawn 1-sigma ellipse's extent along B.T and B.R is sigma_bdt and sigma_bdr (the shadow of
    an ellipse x^T C^-1 x = 1 on an axis is the square root of C's diagonal term), and its tilt
    follows rho."""
    run = run_data.load(tracked.path)
    fig = next(p for p in plots.figures(run) if p.name == "bplane_soi").figure
    (ell,) = artists(fig, "bplane:knowledge1")
    b = tracked.event("soi")["bplane"]
    t = np.linspace(0, 2 * np.pi, 20001)
    # the unit circle through matplotlib's own mapping of the patch
    outline = ell.get_patch_transform().transform(np.column_stack([np.cos(t), np.sin(t)]))
    assert np.max(np.abs(outline[:, 0])) == pytest.approx(b["sigma_bdt_km"], rel=1e-6)
    assert np.max(np.abs(outline[:, 1])) == pytest.approx(b["sigma_bdr_km"], rel=1e-6)
    # and its tilt is the correlation's: the point of largest B.T is at (sigma_T, rho sigma_R)
    right = outline[np.argmax(outline[:, 0])]
    assert right[1] == pytest.approx(b["rho"] * b["sigma_bdr_km"], rel=1e-3)


def test_trajectory_plots_mark_the_events_where_the_run_recorded_them(coast):
    run = run_data.load(coast.path)
    by_name = {p.name: p for p in plots.figures(run)}
    final = coast.summary["final"]["r_km"]
    xy, xz = artists(by_name["trajectory_earth"].figure, "event:arrival")
    assert (xy.get_xdata()[0], xy.get_ydata()[0], xz.get_ydata()[0]) == pytest.approx(final)
    # Moon-centred: the arrival (closest approach) is at the periapsis radius of the summary
    xy, xz = artists(by_name["trajectory_moon"].figure, "event:arrival")
    r = np.array([xy.get_xdata()[0], xy.get_ydata()[0], xz.get_ydata()[0]])
    assert np.linalg.norm(r) == pytest.approx(coast.event("arrival")["elements"]["rp_km"], rel=1e-9)


def test_maneuvers_are_marked_on_the_orbit(orbit_raise):
    run = run_data.load(orbit_raise.path)
    (plot,) = plots.figures(run)
    (xy, _) = artists(plot.figure, "event:raise")
    track = run.tracks["sat"]
    i = int(np.argmin(np.abs(track.et - orbit_raise.event("raise")["et"])))
    assert (xy.get_xdata()[0], xy.get_ydata()[0]) == pytest.approx(tuple(track.r[i][:2]))
    assert xy.get_marker() == "^"


def test_sigma_plot_ends_at_the_terminal_knowledge(tracked):
    run = run_data.load(tracked.path)
    fig = next(p for p in plots.figures(run) if p.name == "sigma_probe").figure
    (rss_r,) = artists(fig, "sigma:rss_r")
    (rss_v,) = artists(fig, "sigma:rss_v")
    end = tracked.event("arrival")["covariance"]
    assert rss_r.get_ydata()[-1] == pytest.approx(end["sigma_rss_r_km"], rel=1e-9)
    assert rss_v.get_ydata()[-1] == pytest.approx(end["sigma_rss_v_km_s"] * 1e3, rel=1e-9)
    hours = (tracked.summary["final"]["et"] - tracked.summary["events"][0]["et"]) / 3600
    assert rss_r.get_xdata()[-1] == pytest.approx(hours)


# ---- the Monte Carlo and residual hooks, on a run written for the purpose


def fake_sample(job, index: int) -> dict:
    """A Monte Carlo sample for the executor: a midcourse ΔV and an arrival B-plane, from the sample's
    own random stream; one sample in ten fails."""
    rng = sample_rng(job, index)
    if index % 10 == 9:
        return {"index": index, "status": "failed", "reason": "targeting did not converge at mc1"}
    b = rng.multivariate_normal([4000.0, -1500.0], [[400.0, 100.0], [100.0, 900.0]])
    return {"index": index, "status": "ok", "reason": None, "events": [
        {"name": "start", "kind": "initial"},
        {"name": "mc1", "kind": "midcourse", "dv_m_s": float(abs(rng.normal(3.0, 1.0)))},
        {"name": "arrival", "kind": "predict", "bplane": {"bdt_km": float(b[0]), "bdr_km": float(b[1])}}]}


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> Path:
    """A run folder with a midcourse, a B-plane, Monte Carlo samples (in the executor's store) and
    residuals, written with the MCAP recorder and the Monte Carlo executor."""
    folder = tmp_path_factory.mktemp("synthetic")
    et0 = to_et("2026-03-01T00:00:00", "UTC")
    mu = 398600.436233
    r0, v0 = np.array([7000.0, 0.0, 0.0]), np.array([0.0, 7.5, 1.0])
    rec = McapRecorder(folder / "run.mcap", "Earth")
    for k in range(13):
        r, v = kepler_step(mu, r0, v0, 600.0 * k)
        rec.state("sc", et0 + 600.0 * k, np.concatenate([r, v]))
        if k >= 6:  # a probe released half-way, on a slightly faster orbit
            r, v = kepler_step(mu, r0, v0 * 1.01, 600.0 * k)
            rec.state("probe", et0 + 600.0 * k, np.concatenate([r, v]))
    rng = np.random.default_rng(5)
    for k in range(1, 60):
        et = et0 + 120.0 * k
        for site, kind, sigma in (("goldstone", "range", 0.01), ("madrid", "range_rate", 1e-6)):
            predicted = sigma * (1 + 5 * np.exp(-k / 10))
            eps = float(rng.normal(0, predicted))
            rec.residual(site, {"et": et, "utc": et_to_iso(et), "kind": kind, "site": site, "residual": eps,
                                "sigma": predicted, "ratio": eps / predicted})
    events = [
        {"name": "start", "kind": "initial", "et": et0, "utc": et_to_iso(et0), "mass_kg": 500.0},
        {"name": "mc1", "kind": "midcourse", "et": et0 + 3600, "utc": et_to_iso(et0 + 3600),
         "dv_km_s": [0.001, 0, 0], "dv_m_s": 1.0, "fuel_kg": 0.2, "mass_kg": 499.8},
        {"name": "arrival", "kind": "predict", "et": et0 + 7200, "utc": et_to_iso(et0 + 7200),
         "bplane": {"center": "Moon", "pole": "ecliptic", "bdt_km": 4000.0, "bdr_km": -1500.0},
         "target": {"bdt_km": 4100.0, "bdr_km": -1450.0}},
    ]
    for e in events:
        rec.event(e)

    class Result:
        scenario, mode, status = "synthetic", "montecarlo", "ok"

    rec.finish(Result())
    run_samples(fake_sample, Job(5, None, "synthetic"), 400, folder, workers=1, progress=False)
    ok = [fake_sample(Job(5, None, "synthetic"), i) for i in range(400) if i % 10 != 9]
    dv = np.array([s["events"][1]["dv_m_s"] for s in ok])
    points = np.array([[s["events"][2]["bplane"][k] for k in ("bdt_km", "bdr_km")] for s in ok])
    stats = {"mean": float(dv.mean()), "sigma": float(dv.std()), "p50": float(np.percentile(dv, 50)),
             "p90": float(np.percentile(dv, 90)), "p99": float(np.percentile(dv, 99))}
    (folder / "summary.json").write_text(json.dumps({
        "scenario": "synthetic", "mode": "montecarlo", "status": "ok", "events": events,
        "final": {"vehicle": "sc", "center": "Earth", "mass_kg": 499.8},
        "montecarlo": {"samples": 400, "seed": 5, "failures": 40, "events": {
            "mc1": {"dv_m_s": stats},
            "arrival": {"bplane": {"mean_bdt_km": float(points[:, 0].mean()),
                                   "mean_bdr_km": float(points[:, 1].mean()),
                                   "sigma_bdt_km": 20.0, "sigma_bdr_km": 30.0, "rho": 0.1}}}}}))
    return folder


def test_monte_carlo_scatter_and_dv_histogram_show_the_stored_samples(synthetic):
    run = run_data.load(synthetic)
    by_name = {p.name: p for p in plots.figures(run)}
    _, stored = read_store(synthetic)
    ok = [r for r in stored if r["status"] == "ok"]
    assert len(ok) == 360  # the failed samples are left out
    points = np.array([[r["events"][2]["bplane"]["bdt_km"], r["events"][2]["bplane"]["bdr_km"]] for r in ok])
    (scatter,) = artists(by_name["bplane_arrival"].figure, "bplane:montecarlo")
    assert np.asarray(scatter.get_offsets()) == pytest.approx(points)
    (target,) = artists(by_name["bplane_arrival"].figure, "bplane:target")
    assert (target.get_xdata()[0], target.get_ydata()[0]) == (4100.0, -1450.0)
    (ax,) = by_name["dv_histogram"].figure.axes
    assert sum(p.get_height() for p in ax.patches) == len(ok)
    p99 = run.summary["montecarlo"]["events"]["mc1"]["dv_m_s"]["p99"]
    assert any(line.get_xdata()[0] == p99 for line in ax.lines)


def test_every_vehicle_is_drawn_and_the_events_on_the_main_one(synthetic):
    run = run_data.load(synthetic)
    (plot,) = [p for p in plots.figures(run) if p.name.startswith("trajectory_")]
    labels = {ln.get_label() for ln in plot.figure.axes[0].lines}
    assert {"sc trajectory", "probe trajectory"} <= labels
    (xy, _) = artists(plot.figure, "event:mc1")
    track = run.tracks["sc"]
    i = int(np.argmin(np.abs(track.et - run.summary["events"][1]["et"])))
    assert (xy.get_xdata()[0], xy.get_ydata()[0]) == pytest.approx(tuple(track.r[i][:2]))


def test_residuals_are_drawn_in_display_units_with_3_sigma_bands(synthetic):
    run = run_data.load(synthetic)
    plot = next(p for p in plots.figures(run) if p.name == "residuals")
    by_label = {(ax.get_ylabel(), ln.get_label()): ln for ax in plot.figure.axes for ln in ax.lines}
    rng_dots = by_label[("range residual (m)", "goldstone")]
    band = by_label[("range residual (m)", "goldstone ±3σ")]
    recs = run.residuals["goldstone"]
    assert rng_dots.get_ydata() == pytest.approx([r["residual"] * 1e3 for r in recs])
    assert band.get_ydata() == pytest.approx([3 * r["sigma"] * 1e3 for r in recs])
    rr = by_label[("range_rate residual (mm/s)", "madrid")]
    assert rr.get_ydata() == pytest.approx([r["residual"] * 1e6 for r in run.residuals["madrid"]])


def test_plot_command_writes_plots_and_report(synthetic):
    r = mis("plot", str(synthetic), "--format", "svg")
    assert r.returncode == 0, r.stderr
    written = {Path(line).name for line in r.stdout.split()}
    assert {"dv_histogram.svg", "residuals.svg", "bplane_arrival.svg", "report.html"} <= written
    assert not list((synthetic / "plots").glob("*.png"))


def test_without_matplotlib_plot_says_how_to_install_it(tmp_path, coast):
    hidden = tmp_path / "hide"
    (hidden / "matplotlib").mkdir(parents=True)
    (hidden / "matplotlib" / "__init__.py").write_text("raise ImportError('matplotlib hidden by the test')\n")
    env = {"PYTHONPATH": os.pathsep.join([str(hidden), *filter(None, [os.environ.get("PYTHONPATH")])])}
    run_args = ("run", str(SCENARIOS / "two_body.mis"), "--out", str(tmp_path), "--plots")
    for args in (("plot", str(coast.path)), run_args):
        r = mis(*args, env=env)
        assert r.returncode == 2, r.stderr
        assert "pip install '.[plots]' in a checkout of mis" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "summary.json").exists()  # refused before running


def test_plot_of_a_folder_without_a_run_is_an_input_error(tmp_path):
    r = mis("plot", str(tmp_path))
    assert r.returncode == 1 and "no summary.json" in r.stderr


def zero_spread_sample(job: Job, index: int) -> dict:
    """Every sample alike: a burn of no spread (3 m/s to the last bit or two) and one B-plane point,
    the nominal's, as a Monte Carlo of a scenario without dispersions gives."""
    return {"index": index, "status": "ok", "reason": None, "events": [
        {"name": "start", "kind": "initial"},
        {"name": "mc1", "kind": "midcourse", "dv_m_s": 3.0 + (4e-16 if index % 2 else 0.0)},
        {"name": "arrival", "kind": "predict", "bplane": {"bdt_km": 4000.0, "bdr_km": -1500.0}}]}


def test_every_plot_copes_with_zero_spread(tmp_path):
    """Issue 14, finding 7: a burn of zero spread made the ΔV histogram raise "Too many bins for
    data range" (mis plot, mis run --plots: exit 70). Truth: the 50 samples all fall in the
    histogram (counted), the scatter holds the 50 identical points, and both files are written."""
    folder = tmp_path
    et0 = to_et("2026-03-01T00:00:00", "UTC")
    rec = McapRecorder(folder / "run.mcap", "Earth")
    mu, r0, v0 = 398600.436233, np.array([7000.0, 0.0, 0.0]), np.array([0.0, 7.5, 1.0])
    for k in range(7):
        r, v = kepler_step(mu, r0, v0, 600.0 * k)
        rec.state("sc", et0 + 600.0 * k, np.concatenate([r, v]))
    events = [
        {"name": "start", "kind": "initial", "et": et0, "utc": et_to_iso(et0), "mass_kg": 500.0},
        {"name": "mc1", "kind": "midcourse", "et": et0 + 1800, "utc": et_to_iso(et0 + 1800), "dv_m_s": 3.0},
        {"name": "arrival", "kind": "predict", "et": et0 + 3600, "utc": et_to_iso(et0 + 3600),
         "bplane": {"center": "Moon", "pole": "ecliptic", "bdt_km": 4000.0, "bdr_km": -1500.0}},
    ]
    for e in events:
        rec.event(e)

    class Result:
        scenario, mode, status = "zero spread", "montecarlo", "ok"

    rec.finish(Result())
    run_samples(zero_spread_sample, Job(1, None, "synthetic"), 50, folder, workers=1, progress=False)
    (folder / "summary.json").write_text(json.dumps({
        "scenario": "zero spread", "mode": "montecarlo", "status": "ok", "events": events,
        "final": {"vehicle": "sc", "center": "Earth", "mass_kg": 500.0},
        "montecarlo": {"samples": 50, "seed": 1, "failures": 0, "events": {
            "mc1": {"dv_m_s": {"mean": 3.0, "sigma": 0.0, "p50": 3.0, "p90": 3.0, "p99": 3.0}},
            "arrival": {"bplane": {"mean_bdt_km": 4000.0, "mean_bdr_km": -1500.0, "sigma_bdt_km": 0.0,
                                   "sigma_bdr_km": 0.0, "rho": None}}}}}))
    run = run_data.load(folder)
    by_name = {p.name: p for p in plots.figures(run)}
    (ax,) = by_name["dv_histogram"].figure.axes
    assert sum(p.get_height() for p in ax.patches) == 50
    (scatter,) = artists(by_name["bplane_arrival"].figure, "bplane:montecarlo")
    assert np.asarray(scatter.get_offsets()) == pytest.approx(np.tile([4000.0, -1500.0], (50, 1)))
    r = mis("plot", str(folder), "--format", "svg")
    assert r.returncode == 0, r.stderr
    assert {"dv_histogram.svg", "bplane_arrival.svg"} <= {Path(line).name for line in r.stdout.split()}
