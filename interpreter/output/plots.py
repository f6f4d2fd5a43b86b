"""Plots of a finished run, from its outputs (run_data.Run: summary.json, run.mcap, samples.duckdb),
with matplotlib's Agg canvas (no display, no pyplot state). matplotlib is the optional extra
`mis[plots]`; `available()` says whether it is installed.

Each plot is made when its data exist:
- `trajectory_<centre>`: the trajectory in the centre's frame (ICRF axes), X–Y and X–Z, with the
  other bodies' paths and the events;
- `trajectory_<body>`: the same relative to each body the vehicle comes within two spheres of
  influence of (the Moon of a translunar run), from the bodies' positions in /tf;
- `bplane_<event>`: each B-plane prediction: the predicted B, the target where the event has one,
  the 1σ and 3σ ellipses of the control (delivery) and knowledge covariances (covariance mode),
  and the Monte Carlo points (OUT/samples.duckdb);
- `sigma_<vehicle>`: the 1σ position and velocity knowledge against time (covariance mode);
- `estimation_error_<vehicle>`: the simulated estimation error against that σ (simulate mode);
- `dv_histogram`: the ΔV of each maneuver over the Monte Carlo samples (OUT/samples.duckdb);
- `residuals`: measurement residuals with ±3σ bands, per measurement kind;
- `scan_*`: a scan's outputs against its variables, and their contour maps (scan_plots.py).
- `orbit_<body>` and `verification_<event>`: the final orbit in its plane and the burn
  verifications (interpreter/output/mission_plots.py).
- `od_convergence` and `od_residuals_<station>` (od mode): the batch's iterations, and each
  station's post-fit residuals with the ±3σ noise band and the edited observations.
- `evolution_<event>`: an `evolution` event's eccentricity, argument of periapsis and inclination
  against days, mean (averaged propagator) over osculating (full integration).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mis.interpreter.output import files, paths
from mis.interpreter.output.run_data import Run
from mis.stdlib.bodies import BODIES, soi_radius

INSTALL_HINT = "plots need matplotlib: pip install '.[plots]' in a checkout of mis (or pip install matplotlib)"
FIGSIZE = (10.0, 6.0)  # inches
DPI = 100  # so a PNG is 1000 x 600 pixels
FORMATS = ("png", "svg")
BODY_RANGE = 2.0  # body-centred plots show the trajectory within this many spheres of influence
BODY_COLORS = {"Earth": "tab:blue", "Moon": "0.5", "Sun": "gold", "Mars": "tab:red"}

# measurement kinds: (factor from the contract's unit, display unit)
UNITS = {"range": (1e3, "m"), "range_rate": (1e6, "mm/s"), "optical_range": (1.0, "km"),
         "star_planet_angle": (math.degrees(1.0) * 3600.0, "arcsec"),
         "planet_diameter": (math.degrees(1.0) * 3600.0, "arcsec")}


def available() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class Plot:
    name: str  # the file stem under DIR/plots/
    title: str
    caption: str
    figure: Any  # matplotlib.figure.Figure


def _figure(ncols: int = 1, nrows: int = 1, figsize: tuple[float, float] = FIGSIZE, **kw: Any) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes.ravel()


def _km(ax: Any) -> None:
    """Whole kilometres with thousands separators, few enough ticks not to collide; an axis that
    reaches 200,000 km writes its ticks in thousands ("150k"), which a narrow panel has room for."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    def formatter(axis: Any) -> FuncFormatter:
        def text(v: float, _: Any) -> str:
            big = max(abs(x) for x in axis.get_view_interval()) >= 2e5
            return f"{v / 1e3:,.0f}k" if big and v != 0 else f"{v:,.0f}"
        return FuncFormatter(text)

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(MaxNLocator(6))
        axis.set_major_formatter(formatter(axis))


def _legend(ax: Any, **kw: Any) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, fontsize="small", **kw)


def _hours(run: Run, et: Any) -> Any:
    return (np.asarray(et, dtype=float) - run.t0) / 3600.0


def _event_lines(ax: Any, run: Run) -> None:
    """Events as dotted vertical lines on a time axis (hours from the run's start), named at the top."""
    for e in run.events:
        t = float(_hours(run, e["et"]))
        ax.axvline(t, color="0.6", linestyle=":", linewidth=0.8)
        ax.annotate(e["name"], (t, 1.0), xycoords=("data", "axes fraction"), rotation=90, fontsize="x-small",
                    va="top", ha="right", color="0.35")


def _event_points(run: Run, vehicle: str, rel: np.ndarray, keep: np.ndarray | None = None,
                  ) -> list[tuple[dict[str, Any], np.ndarray]]:
    """Each event and the vehicle's position (rel: per state record) at it, where `keep` allows."""
    track = run.tracks[vehicle]
    out = []
    for e in run.events:
        i = int(np.argmin(np.abs(track.et - e["et"])))
        if abs(track.et[i] - e["et"]) < 1.0 and (keep is None or keep[i]):
            out.append((e, rel[i]))
    return out


# ---- trajectories


VEHICLE_COLORS = ("tab:orange", "tab:cyan", "tab:olive", "tab:pink", "tab:brown", "tab:gray")


def _trajectory(run: Run, body: str, tracks: dict[str, np.ndarray], others: dict[str, np.ndarray],
                events: list[tuple[dict[str, Any], np.ndarray]]) -> Plot:
    """One frame's plot: every vehicle's path (km, relative to `body`), other bodies' paths, events."""
    from matplotlib.patches import Circle

    fig, axes = _figure(2)
    extent = max((float(np.nanmax(np.abs(p))) for p in tracks.values() if np.isfinite(p).any()), default=0.0)
    scale, unit = (1e6, "10⁶ km") if extent > 2e6 else (1.0, "km")  # interplanetary: millions of km
    radius = (BODIES[body].radius if body in BODIES else 0.0) / scale
    labels: list[Any] = []
    for ax, (i, j, a, b) in zip(axes, [(0, 1, "X", "Y"), (0, 2, "X", "Z")], strict=True):
        ax.add_patch(Circle((0, 0), radius, color=BODY_COLORS.get(body, "0.3"), alpha=0.4, zorder=0,
                            label=f"{body} (to scale)"))
        for k, (vehicle, path) in enumerate(tracks.items()):
            ax.plot(path[:, i] / scale, path[:, j] / scale, color=VEHICLE_COLORS[k % len(VEHICLE_COLORS)],
                    linewidth=1.5 if k == 0 else 1.0, label=f"{vehicle} trajectory")
        for name, other in others.items():
            ax.plot(other[:, i] / scale, other[:, j] / scale, linestyle="--", linewidth=1.0,
                    color=BODY_COLORS.get(name, "0.4"), label=f"{name} path")
            ax.plot(other[-1:, i] / scale, other[-1:, j] / scale, "o", color=BODY_COLORS.get(name, "0.4"),
                    markersize=4)
        for e, p in events:
            burn = e.get("dv_m_s") is not None
            ax.plot([p[i] / scale], [p[j] / scale], "^" if burn else "o", color="tab:red" if burn else "k",
                    markersize=6, gid=f"event:{e['name']}")
        labels += [ax.annotate(text, (p[i] / scale, p[j] / scale), textcoords="offset points", xytext=(4, 4),
                               fontsize="small")
                   for text, p in _event_labels(events, i, j, 0.08 * max(extent, radius * scale))]
        ax.set_xlabel(f"{a} ({unit}, ICRF axes)")
        ax.set_ylabel(f"{b} ({unit}, ICRF axes)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, linewidth=0.3)
        _km(ax)
    _legend(axes[0], loc="best")
    fig.suptitle(f"{run.summary.get('scenario', '')}: {', '.join(tracks)}, {body}-centred")
    _declutter(fig, labels)  # on the finished figure, as it will be laid out
    near = f"{body} (within {BODY_RANGE:g} spheres of influence)"
    what = "the run's centre" if body == run.center else near
    return Plot(f"trajectory_{body.lower()}", f"Trajectory, {body}-centred",
                f"The trajectory relative to {what}, projected on the ICRF X–Y and X–Z planes; "
                "events marked (triangles: maneuvers).", fig)


def _event_labels(events: list[tuple[dict[str, Any], np.ndarray]], i: int, j: int, near: float,
                  ) -> list[tuple[str, np.ndarray]]:
    """One label per group of events drawn within `near` (km) of each other in the (i, j)
    projection, so that names never print over one another: a lone name, two names, or the first
    and last of a run of events (the lunar orbit's events at the scale of the approach)."""
    groups: list[list[tuple[dict[str, Any], np.ndarray]]] = []
    for e, p in events:
        home = next((g for g in groups if math.hypot(g[0][1][i] - p[i], g[0][1][j] - p[j]) < near), None)
        if home is None:
            groups.append([(e, p)])
        else:
            home.append((e, p))
    out = []
    for g in groups:
        names = [e["name"] for e, _ in g]
        text = ", ".join(names) if len(names) <= 2 else f"{names[0]} … {names[-1]} ({len(names)} events)"
        out.append((text, g[0][1]))
    return out


def _declutter(fig: Any, labels: list[Any], steps: list[tuple[float, float]] | None = None) -> None:
    """Move each label by its step (in its own text coordinates; default 11 points down) until its
    box overlaps no label placed before it, on the figure as laid out."""
    if len(labels) < 2:
        return
    from matplotlib.text import Text

    renderer = fig.canvas.get_renderer()
    fig.canvas.draw()
    placed: list[Any] = []
    for k, label in enumerate(labels):
        dx, dy = (0.0, -11.0) if steps is None else steps[k]
        for _ in range(40):
            box = Text.get_window_extent(label, renderer)  # the text, not its leader line
            if not any(box.overlaps(other) for other in placed):  # `placed` holds padded boxes
                break
            x, y = label.xyann
            label.xyann = (x + dx, y + dy)
        placed.append(Text.get_window_extent(label, renderer).expanded(1.02, 1.5))  # room for a re-layout


def _relative(run: Run, vehicle: str, body: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The vehicle's smooth path relative to `body`, NaN beyond BODY_RANGE spheres of influence, and
    its state records relative to the body; None if /tf lacks the body or the vehicle stays away."""
    track = run.tracks[vehicle]
    at_records = run.body_track(body, vehicle)
    if at_records is None:
        return None
    reach = BODY_RANGE * soi_radius(body)
    t, path = paths.dense(track.et, track.r, track.v)
    rel = path - paths.at(track.et, at_records, t)
    near = np.linalg.norm(rel, axis=1) <= reach
    if near.sum() < 2:
        return None
    return np.where(near[:, None], rel, np.nan), track.r - at_records


def trajectory_plots(run: Run) -> list[Plot]:
    """The centre's frame, then each body's frame that a vehicle comes near, every vehicle in each."""
    if not run.tracks:
        return []
    primary = str(run.primary)
    vehicles = [primary, *(v for v in run.tracks if v != primary)]
    main = run.tracks[primary]
    centred = {}
    for v in vehicles:
        tr = run.tracks[v]
        keep = paths.thin(tr.et, tr.r, v=tr.v)
        centred[v] = paths.dense(tr.et[keep], tr.r[keep], tr.v[keep])[1]
    bodies = [b for b in run.body_positions
              if b in BODIES and b != run.center and math.isfinite(soi_radius(b))]
    others = {}
    for b in bodies:
        p = run.body_track(b, primary)
        if p is not None and np.min(np.linalg.norm(main.r - p, axis=1)) < 4.0 * soi_radius(b):
            others[b] = p
    out = [_trajectory(run, run.center, centred, others, _event_points(run, primary, main.r))]
    reach = {b: BODY_RANGE * soi_radius(b) for b in bodies}
    for body in bodies:
        rel = {v: r for v in vehicles if (r := _relative(run, v, body)) is not None}
        if not rel:
            continue
        events = []
        if primary in rel:
            records = rel[primary][1]
            events = _event_points(run, primary, records, np.linalg.norm(records, axis=1) <= reach[body])
        plot = _trajectory(run, body, {v: r[0] for v, r in rel.items()}, {}, events)
        from mis.interpreter.output.mission_plots import final_orbit, orbit_summary

        found = final_orbit(run)
        if found is not None and found[0] == body:  # the orbit the run ends in, in numbers
            title = plot.figure.get_suptitle()
            plot.figure.suptitle(f"{title}\nfinal orbit: {orbit_summary(*reversed(found))}", fontsize="medium")
        out.append(plot)
    return out


# ---- B-plane


def _ellipse(ax: Any, center: tuple[float, float], b: dict[str, Any], k: float, style: dict[str, Any],
             label: str, gid: str) -> None:
    from matplotlib.patches import Ellipse

    ax.add_patch(Ellipse(center, 2 * k * b["smaa_km"], 2 * k * b["smia_km"], angle=b["theta_deg"], fill=False,
                         label=label, gid=gid, **style))


def _has_ellipse(b: dict[str, Any] | None) -> bool:
    return bool(b) and all(b.get(k) is not None for k in ("smaa_km", "smia_km", "theta_deg"))


def _bplane_overview(ax: Any, event: dict[str, Any], points: np.ndarray | None) -> None:
    """The B-plane about the body: its radius, the predicted B, the target, the control ellipses and
    the Monte Carlo points."""
    from matplotlib.patches import Circle

    b = event["bplane"]
    body = b.get("center", "")
    if body in BODIES:
        ax.add_patch(Circle((0, 0), BODIES[body].radius, color=BODY_COLORS.get(body, "0.5"), alpha=0.5,
                            label=f"{body} radius"))
    ax.plot([0], [0], "+", color="k")
    nominal = (b["bdt_km"], b["bdr_km"])
    ax.plot([nominal[0]], [nominal[1]], "x", color="tab:blue", markersize=9, markeredgewidth=2,
            label=f"predicted B ({nominal[0]:,.1f}, {nominal[1]:,.1f}) km", gid="bplane:predicted")
    target = _target(event)
    if target is not None:
        ax.plot([target[0]], [target[1]], "*", color="tab:green", markersize=12, label="target",
                gid="bplane:target")
    control = b.get("control")
    if _has_ellipse(control):
        _ellipse(ax, nominal, control, 1.0, {"color": "tab:purple"}, "control 1σ", "bplane:control1")
        _ellipse(ax, nominal, control, 3.0, {"color": "tab:purple", "linestyle": "--"}, "control 3σ",
                 "bplane:control3")
    if points is not None:
        ax.scatter(points[:, 0], points[:, 1], s=6, color="tab:orange", alpha=0.6,
                   label=f"Monte Carlo ({len(points)})", gid="bplane:montecarlo")
    ax.set_xlabel("B·T (km)")
    ax.set_ylabel("B·R (km)")
    ax.set_title(f"{body} B-plane at {event['name']} ({b.get('pole', '')} pole)")
    _km(ax)


def _bplane_zoom(ax: Any, event: dict[str, Any], points: np.ndarray | None) -> None:
    """About the predicted B: the knowledge ellipses (covariance mode), the Monte Carlo points and
    the target, relative to it."""
    b = event["bplane"]
    nominal = np.array([b["bdt_km"], b["bdr_km"]])
    ax.plot([0], [0], "x", color="tab:blue", label="predicted B")
    title = []
    if _has_ellipse(b):
        _ellipse(ax, (0.0, 0.0), b, 1.0, {"color": "tab:blue"}, "knowledge 1σ", "bplane:knowledge1")
        _ellipse(ax, (0.0, 0.0), b, 3.0, {"color": "tab:blue", "linestyle": "--"}, "knowledge 3σ",
                 "bplane:knowledge3")
        title = [f"knowledge: σB·T {b['sigma_bdt_km']:.3g} km, σB·R {b['sigma_bdr_km']:.3g} km,",
                 f"ρ {b['rho']:.3f}, SMAA {b['smaa_km']:.3g} km, SMIA {b['smia_km']:.3g} km"]
    if points is not None:
        rel = points - nominal
        ax.scatter(rel[:, 0], rel[:, 1], s=6, color="tab:orange", alpha=0.6, label="Monte Carlo",
                   gid="bplane:montecarlo_zoom")
        title = title or [f"Monte Carlo: {len(points)} samples about the predicted B"]
    target = _target(event)
    if target is not None and points is not None:
        ax.plot([target[0] - nominal[0]], [target[1] - nominal[1]], "*", color="tab:green", markersize=12,
                label="target")
    ax.set_xlabel("ΔB·T from predicted (km)")
    ax.set_ylabel("ΔB·R from predicted (km)")
    ax.set_title("\n".join(title))
    ax.autoscale_view()


def _target(event: dict[str, Any]) -> tuple[float, float] | None:
    t = event.get("target") or {}
    return (t["bdt_km"], t["bdr_km"]) if t.get("bdt_km") is not None and t.get("bdr_km") is not None else None


def bplane_plot(run: Run, event: dict[str, Any]) -> Plot:
    b = event["bplane"]
    samples = ((run.samples or {}).get("events", {}).get(event["name"]) or {}).get("bplane")
    points = np.asarray(samples, dtype=float).reshape(-1, 2) if samples else None
    zoom = _has_ellipse(b) or points is not None
    fig, axes = _figure(2 if zoom else 1)
    _bplane_overview(axes[0], event, points)
    if zoom:
        _bplane_zoom(axes[1], event, points)
    for ax in axes:
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, linewidth=0.3)
        _legend(ax, loc="best")
    fig.suptitle(f"{run.summary.get('scenario', '')}: B-plane, {event['name']}")
    parts = ["the predicted B"]
    parts += ["the target"] if _target(event) else []
    parts += ["the control (delivery) 1σ/3σ ellipses"] if _has_ellipse(b.get("control")) else []
    parts += ["the Monte Carlo points"] if points is not None else []
    right = "the knowledge 1σ/3σ ellipses" if _has_ellipse(b) else "the Monte Carlo points"
    return Plot(f"bplane_{event['name']}", f"B-plane at {event['name']}",
                f"The {b.get('center', '')} B-plane predicted at {event['name']} ({event['utc']}): "
                + ", ".join(parts) + (f"; right: {right} about the predicted B" if zoom else "") + ".", fig)


# ---- covariance, Monte Carlo, residuals


def sigma_plot(run: Run, vehicle: str, records: list[dict[str, Any]]) -> Plot:
    fig, (rx, vx) = _figure(1, 2, sharex=True)
    t = _hours(run, [r["et"] for r in records])
    sr = np.array([r["sigma_r_km"] for r in records])
    sv = np.array([r["sigma_v_km_s"] for r in records]) * 1e3
    for k, axis in enumerate("xyz"):
        rx.plot(t, sr[:, k], linewidth=1.0, label=f"σ{axis}")
        vx.plot(t, sv[:, k], linewidth=1.0, label=f"σv{axis}")
    rx.plot(t, np.linalg.norm(sr, axis=1), color="k", linewidth=1.5, label="RSS", gid="sigma:rss_r")
    vx.plot(t, np.linalg.norm(sv, axis=1), color="k", linewidth=1.5, label="RSS", gid="sigma:rss_v")
    if all("P_control" in r for r in records):
        pc = np.array([np.diag(r["P_control"]) for r in records])
        rx.plot(t, np.sqrt(pc[:, :3].sum(axis=1)), color="tab:purple", linestyle="--", label="control RSS")
        vx.plot(t, np.sqrt(pc[:, 3:6].sum(axis=1)) * 1e3, color="tab:purple", linestyle="--",
                label="control RSS")
    for ax, unit in ((rx, "position 1σ (km)"), (vx, "velocity 1σ (m/s)")):
        ax.set_yscale("log")
        ax.set_ylabel(unit)
        ax.grid(True, which="major", linewidth=0.4)
        ax.grid(True, which="minor", linewidth=0.2, alpha=0.4)
        _event_lines(ax, run)
        _legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    vx.set_xlabel("time from start (h)")
    fig.suptitle(f"{run.summary.get('scenario', '')}: {vehicle} knowledge uncertainty (ICRF)")
    return Plot(f"sigma_{vehicle}", f"Knowledge uncertainty of {vehicle}",
                "1σ position and velocity knowledge against time (ICRF components and RSS; dashed: the "
                "control covariance, never measurement-updated), events dotted.", fig)


def estimation_error_plot(run: Run, vehicle: str, records: list[dict[str, Any]]) -> Plot:
    """Simulate mode: the filter's estimation error x̂ − x against the σ it claims (STEAP (6.13)):
    each ICRF component over its own σ with the ±3σ band (top), and the RSS error against the RSS
    σ, log scale (bottom); position left, velocity right."""
    fig, axes = _figure(2, 2, sharex=True, figsize=(FIGSIZE[0], FIGSIZE[1] * 1.3))
    t = _hours(run, [r["et"] for r in records])
    for col, (err_key, sig_key, scale, unit) in enumerate((
            ("estimation_error_r_km", "sigma_r_km", 1.0, "km"),
            ("estimation_error_v_km_s", "sigma_v_km_s", 1e3, "m/s"))):
        err = np.array([r[err_key] for r in records]) * scale
        sig = np.array([r[sig_key] for r in records]) * scale
        top, bottom = axes[col], axes[2 + col]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(sig > 0, err / sig, np.nan)
        for k, axis in enumerate("xyz"):
            top.plot(t, ratio[:, k], linewidth=0.9, marker=".", markersize=2, label=f"{axis}")
        for level in (-3.0, 3.0):
            top.axhline(level, color="tab:red", linestyle="--", linewidth=1.0,
                        label="±3σ" if level > 0 else None)
        top.set_ylabel(f"{'position' if col == 0 else 'velocity'} error / σ")
        bottom.plot(t, np.linalg.norm(err, axis=1), color="k", linewidth=1.2, label="|x̂ − x|")
        bottom.plot(t, 3.0 * np.linalg.norm(sig, axis=1), color="tab:red", linestyle="--", linewidth=1.0,
                    label="3σ RSS")
        bottom.set_yscale("log")
        bottom.set_ylabel(f"RSS error ({unit})")
        bottom.set_xlabel("time from start (h)")
        for ax in (top, bottom):
            ax.grid(True, linewidth=0.4)
            _event_lines(ax, run)
            _legend(ax, loc="lower right")
    fig.suptitle(f"{run.summary.get('scenario', '')}: {vehicle} estimation error against its σ (ICRF, "
                 "simulated truth)")
    return Plot(f"estimation_error_{vehicle}", f"Estimation error of {vehicle}",
                "Simulate mode: the filter's estimate minus the simulated truth, each component over the "
                "filter's own σ with the ±3σ band, and the RSS error against 3σ RSS; events dotted.", fig)


def histogram_bins(values: Any) -> tuple[int, tuple[float, float]]:
    """Bins and range of a histogram of `values` that any spread allows: values alike to within
    a few ulps (a burn without dispersion) get a centred range of +-0.1 % (at least 1e-6), where
    numpy's own would be narrower than its bins can resolve ("Too many bins for data range")."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return 1, (0.0, 1.0)
    lo, hi = float(v.min()), float(v.max())
    bins = min(40, max(5, v.size // 10))
    if hi - lo <= 1e-9 * max(abs(lo), abs(hi), 1.0):
        mid, half = 0.5 * (lo + hi), max(1e-3 * abs(0.5 * (lo + hi)), 1e-6)
        return bins, (mid - half, mid + half)
    return bins, (lo, hi)


def dv_histogram_plot(run: Run, dvs: dict[str, list[float]]) -> Plot:
    fig, axes = _figure(len(dvs))
    stats = (run.summary.get("montecarlo") or {}).get("events", {})
    for ax, (name, values) in zip(axes, dvs.items(), strict=True):
        bins, span = histogram_bins(values)
        ax.hist(values, bins=bins, range=span, color="tab:blue", alpha=0.75, label="samples")
        s = (stats.get(name) or {}).get("dv_m_s") or {}
        for key, style in (("mean", "-"), ("p90", "--"), ("p99", ":")):
            if s.get(key) is not None:
                ax.axvline(s[key], color="k", linestyle=style, label=f"{key} {s[key]:.3f} m/s")
        ax.set_xlabel("ΔV (m/s)")
        ax.set_ylabel("samples")
        ax.set_title(f"{name} ({len(values)} samples)")
        ax.grid(True, linewidth=0.3)
        _legend(ax, loc="upper right")
    fig.suptitle(f"{run.summary.get('scenario', '')}: ΔV over the Monte Carlo samples")
    return Plot("dv_histogram", "ΔV histograms",
                "The ΔV of each maneuver over the Monte Carlo samples, with the mean, 90th and 99th "
                "percentiles.", fig)


def residual_plot(run: Run) -> Plot:
    by_kind: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for site, records in run.residuals.items():
        for rec in records:  # a released probe's residuals (its `vehicle`) apart from the main vehicle's
            label = f"{site} ({rec['vehicle']})" if rec.get("vehicle") else site
            by_kind.setdefault(rec.get("kind", "?"), {}).setdefault(label, []).append(rec)
    fig, axes = _figure(1, len(by_kind), sharex=True)
    for ax, (kind, sites) in zip(axes, sorted(by_kind.items()), strict=True):
        factor, unit = UNITS.get(kind, (1.0, "contract units"))
        drawn: list[np.ndarray] = []
        for site, recs in sorted(sites.items()):
            t = _hours(run, [r["et"] for r in recs])
            value = np.array([r["residual"] for r in recs]) * factor
            sigma = np.array([r["sigma"] for r in recs]) * factor
            dots = ax.plot(t, value, ".", markersize=3, label=f"{site}")
            band = {"color": dots[0].get_color(), "linewidth": 0.8, "alpha": 0.7}
            ax.plot(t, 3 * sigma, "-", label=f"{site} ±3σ", **band)
            ax.plot(t, -3 * sigma, "-", **band)
            drawn += [np.abs(value), 3 * sigma]
        # the first residuals of a pass carry the prior's large sigma: scale to the bulk, not to them
        values, bands = np.concatenate(drawn[0::2]), np.concatenate(drawn[1::2])
        lim = 1.3 * max(float(np.percentile(values, 98)), float(np.percentile(bands, 75)))
        if lim > 0:
            ax.set_ylim(-lim, lim)
        ax.axhline(0.0, color="0.3", linewidth=0.6)
        ax.set_ylabel(f"{kind} residual ({unit})")
        ax.grid(True, linewidth=0.3)
        _legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("time from start (h)")
    fig.suptitle(f"{run.summary.get('scenario', '')}: measurement residuals")
    return Plot("residuals", "Measurement residuals",
                "Residuals (observed − predicted) per measurement kind and site, with ±3σ bands of the "
                "predicted innovation σ.", fig)


def od_residual_plot(run: Run, station: str, records: list[dict[str, Any]]) -> Plot:
    """An od run's post-fit residuals of one station against time, per measurement kind, with the
    ±3σ band of the noise; the edited observations marked (at their residual, clipped to the axes)."""
    kinds = sorted({r["kind"] for r in records})
    fig, axes = _figure(1, len(kinds), sharex=True)
    for ax, kind in zip(axes, kinds, strict=True):
        factor, unit = UNITS.get(kind, (1.0, "contract units"))
        recs = [r for r in records if r["kind"] == kind and r.get("residual") is not None]
        kept = [r for r in recs if not r.get("edited")]
        edited = [r for r in recs if r.get("edited")]
        sigma = factor * max((r["sigma"] for r in recs), default=1.0)
        lim = 1.3 * max([3 * sigma, *(abs(r["residual"]) * factor for r in kept)])
        t = _hours(run, [r["et"] for r in kept])
        ax.plot(t, [r["residual"] * factor for r in kept], ".", markersize=4, color="tab:blue",
                label=f"post-fit ({len(kept)})")
        if edited:
            ax.plot(_hours(run, [r["et"] for r in edited]),
                    [max(-lim * 0.95, min(lim * 0.95, r["residual"] * factor)) for r in edited], "x",
                    color="tab:red", markersize=6, label=f"edited ({len(edited)}, clipped)")
        for sign in (1.0, -1.0):
            ax.axhline(sign * 3 * sigma, color="tab:orange", linewidth=1.0,
                       label="±3σ (noise)" if sign > 0 else None)
        ax.axhline(0.0, color="0.3", linewidth=0.6)
        ax.set_ylim(-lim, lim)
        ax.set_ylabel(f"{kind} residual ({unit})")
        ax.grid(True, linewidth=0.3)
        _legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("time from start (h)")
    fig.suptitle(f"{run.summary.get('scenario', '')}: {station} post-fit residuals of the batch")
    return Plot(f"od_residuals_{station}", f"OD residuals, {station}",
                f"Post-fit residuals (observed − computed at the batch estimate) of {station} per measurement "
                "kind, with the ±3σ band of the measurement noise; crosses are the observations the k-sigma "
                "editing left out (clipped to the axes).", fig)


def od_convergence_plot(run: Run, od: dict[str, Any]) -> Plot:
    """The batch iterations: weighted rms of the residuals and the correction in units of its sigma."""
    hist = od["history"]
    it = [h["iteration"] for h in hist]
    fig, axes = _figure(1, 1)
    ax = axes[0]
    ax.semilogy(it, [h["weighted_rms"] for h in hist], "o-", color="tab:blue", label="weighted rms of residuals")
    ax.semilogy(it, [max(h["correction_sigma"], 1e-12) for h in hist], "s--", color="tab:green",
                label="correction / its σ")
    ax.axhline(1.0, color="0.3", linewidth=0.8, linestyle=":", label="1 (the noise)")
    for h, prev in zip(hist[1:], hist[:-1], strict=True):
        if h["edited"] != prev["edited"]:
            ax.axvline(h["iteration"], color="tab:red", linewidth=0.8, alpha=0.6)
            ax.annotate(f"{h['edited']} edited", (h["iteration"], 0.02), xycoords=("data", "axes fraction"),
                        rotation=90, fontsize="small", va="bottom", ha="right", color="tab:red")
    ax.set_xlabel("iteration")
    ax.set_ylabel("(dimensionless)")
    ax.set_xticks(it)
    ax.grid(True, which="both", linewidth=0.3)
    _legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    state = "converged" if od.get("converged") else "not converged"
    fig.suptitle(f"{run.summary.get('scenario', '')}: batch least squares, {state} in {len(hist)} iterations")
    return Plot("od_convergence", "OD batch convergence",
                "The batch weighted least squares by iteration: the weighted rms of the residuals (1 when the "
                "fit matches the noise) and the size of the correction in units of its sigma; red lines mark "
                "a new edited set.", fig)


def od_plots(run: Run, od: dict[str, Any]) -> list[Plot]:
    """An od run's plots: its convergence and each station's residuals."""
    return [od_convergence_plot(run, od),
            *(od_residual_plot(run, site, recs) for site, recs in sorted(run.residuals.items()) if recs)]


# ---- all of them


def _series(values: list[Any]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def evolution_plot(run: Run, event: dict[str, Any]) -> Plot:
    """Mean and osculating e, argument of periapsis and inclination of an `evolution` event."""
    fig, axes = _figure(1, 3, sharex=True, figsize=(10.0, 8.0))
    mean, osc = event["mean"], event.get("osculating")
    rows = (("e", "eccentricity"), ("argp_deg", "arg. of periapsis (deg)"),
            ("i_deg", "inclination (deg)"))

    def values(history: dict[str, Any], key: str) -> np.ndarray:
        y = _series(history[key])
        return (y + 180.0) % 360.0 - 180.0 if key == "argp_deg" else y

    for ax, (key, label) in zip(axes, rows, strict=True):
        if osc is not None:
            ax.plot(osc["t_days"], values(osc, key), ".", color="0.65", markersize=1.5,
                    label="osculating (full integration)", gid=f"evolution:osculating:{key}")
        style = {"linestyle": "none", "marker": ".", "markersize": 3} if key == "argp_deg" else {"linewidth": 1.8}
        ax.plot(mean["t_days"], values(mean, key), color="tab:blue", label="mean (numerical averaging)",
                gid=f"evolution:mean:{key}", **style)
        ax.set_ylabel(label)
        ax.grid(True, linewidth=0.4)
    axes[0].set_ylim(bottom=0.0)
    axes[1].set_ylim(-180.0, 180.0)
    axes[1].set_yticks(range(-180, 181, 90))
    _legend(axes[0], loc="upper left")
    axes[-1].set_xlabel(f"days from {event.get('utc', '')[:10]}")
    avg = event.get("averaging", {})
    fig.suptitle(f"{run.summary.get('scenario', '')}: orbit evolution about the {event.get('body', '')} "
                 f"({avg.get('intervals')} x {avg.get('points')}-point averaging)")
    return Plot(f"evolution_{event['name']}", f"Orbit evolution ({event['name']})",
                "Eccentricity, argument of periapsis and inclination to the body's equator against days: the "
                "mean elements of the averaging propagator (line) over the osculating elements of a full "
                "integration of the same forces (dots).", fig)


def figures(run: Run) -> list[Plot]:
    """Every plot the run's outputs allow."""
    out = trajectory_plots(run)
    for e in run.events:
        if e.get("bplane"):
            out.append(bplane_plot(run, e))
        if e.get("kind") == "evolution" and e.get("mean"):
            out.append(evolution_plot(run, e))
    for vehicle, records in run.covariances.items():
        if records:
            out.append(sigma_plot(run, vehicle, records))
        errors = [r for r in records if "estimation_error_r_km" in r]
        if errors:
            out.append(estimation_error_plot(run, vehicle, errors))
    dvs = {name: list(entry["dv_m_s"]) for name, entry in ((run.samples or {}).get("events") or {}).items()
           if entry and entry.get("dv_m_s")}
    if dvs:
        out.append(dv_histogram_plot(run, dvs))
    od = run.summary.get("od")
    if od:  # an od run's residuals are post-fit ones, of a fit: plotted with it
        out.extend(od_plots(run, od))
    elif any(run.residuals.values()):
        out.append(residual_plot(run))
    from mis.interpreter.output import mission_plots  # the final orbit, burn verifications
    from mis.interpreter.output.scan_plots import scan_plots

    return out + mission_plots.figures(run) + scan_plots(run)


def write(run: Run, folder: Path, formats: tuple[str, ...] = FORMATS,
          on_plot: Callable[[Path], None] | None = None) -> list[Plot]:
    """Write every plot into `folder` (DIR/plots) as NAME.png and/or NAME.svg."""
    files.safe_folder(folder)
    plots = figures(run)
    for p in plots:
        for fmt in formats:
            path = folder / f"{p.name}.{fmt}"
            out = files.AtomicFile(path)
            try:
                p.figure.savefig(out.file, format=fmt, dpi=DPI, metadata=_metadata(fmt))
            except BaseException:
                out.abort()
                raise
            out.commit()
            if on_plot is not None:
                on_plot(path)
    return plots


def _metadata(fmt: str) -> dict[str, Any]:
    # no creation date: the same run gives the same files
    return {"Date": None} if fmt == "svg" else {"Software": "mis (matplotlib)"}
