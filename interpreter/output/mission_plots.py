"""The flight director's plots of a lunar-orbit mission (MAESTRO's displays, raeb-maestro §3.5, §6):

- `orbit_<body>`: the final orbit about a body seen in its own plane, to scale: the body's disk, the
  approach, one revolution after each burn in orbit, the line of nodes on the body's equator, the
  events labelled around the orbit without overlapping, and a table of the final elements (a, e, i,
  rp, ra, their altitudes, the period);
- `verification_<event>`: a burn verification (mode 5): thrust and mass against time since ignition,
  each station's range-rate change and doppler shift (solid where the station sees the vehicle), and
  the target summary with the station coverage at ignition.

Both read only the run's files (run_data.Run), like the plots of plots.py.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.output import paths
from mis.interpreter.output.plots import VEHICLE_COLORS, Plot, _declutter, _figure, _km, _legend
from mis.interpreter.output.run_data import Run
from mis.stdlib.bodies import BODIES

ORBIT_PIECES = 12  # pieces of the Hermite path per state record interval (50 s at the default 10 min)
PHASE_COLORS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


# ---- the final orbit in its plane


def final_orbit(run: Run) -> tuple[str, dict[str, Any]] | None:
    """The body and elements of the run's final closed orbit about a body other than the Sun, if any."""
    el = (run.summary.get("final") or {}).get("elements") or {}
    body = el.get("center")
    if body not in BODIES or body == "Sun" or el.get("e") is None or el["e"] >= 1.0 or el.get("a_km") is None:
        return None
    return body, el


def period_s(el: dict[str, Any], body: str) -> float:
    """The osculating period 2 pi sqrt(a^3 / GM) (s)."""
    return 2.0 * math.pi * math.sqrt(el["a_km"] ** 3 / BODIES[body].gm)


def element_rows(el: dict[str, Any], body: str) -> list[tuple[str, str]]:
    """The final elements as (label, value) rows, shared by the plot and the report."""
    radius = BODIES[body].radius
    p = period_s(el, body)
    ra = el.get("ra_km")
    return [("a", f"{el['a_km']:,.3f} km"), ("e", f"{el['e']:.6f}"), ("i", f"{el['i_deg']:.4f}°"),
            ("Ω", f"{el['raan_deg']:.3f}°"), ("ω", f"{el['argp_deg']:.3f}°"),
            ("r_p", f"{el['rp_km']:,.3f} km (alt. {el['rp_km'] - radius:,.1f} km)"),
            ("r_a", "—" if ra is None else f"{ra:,.3f} km (alt. {ra - radius:,.1f} km)"),
            ("period", f"{p / 3600.0:.4f} h ({p / 60.0:,.2f} min)"), ("frame", str(el.get("frame", "")))]


def orbit_summary(el: dict[str, Any], body: str) -> str:
    """One line of the final elements: a, e, i, rp, ra, period."""
    ra = el.get("ra_km")
    return (f"a {el['a_km']:,.1f} km, e {el['e']:.5f}, i {el['i_deg']:.3f}°, rp {el['rp_km']:,.1f} km, "
            f"ra {'—' if ra is None else f'{ra:,.1f} km'}, period {period_s(el, body) / 3600.0:.3f} h")


def _relative_path(run: Run, body: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Epochs and positions of the main vehicle's smooth path relative to `body` (km, ICRF)."""
    track = run.tracks.get(str(run.primary))
    if track is None:
        return None
    t, path = paths.dense(track.et, track.r, track.v, min_pieces=ORBIT_PIECES)
    if body == run.center:
        return t, path
    at_records = run.body_track(body, str(run.primary))
    if at_records is None:
        return None
    return t, path - paths.at(track.et, at_records, t)


def _plane_axes(points: np.ndarray, pole: np.ndarray) -> np.ndarray:
    """Rows x̂ (toward the ascending node on the body's equator), ŷ, ĥ of the plane of `points`
    (a revolution about the body's centre): ĥ the least-squares normal, along the motion."""
    _, _, vt = np.linalg.svd(points - 0.0, full_matrices=False)
    h = vt[2]
    if np.cross(points[0], points[len(points) // 4]) @ h < 0:
        h = -h
    node = np.cross(pole, h)
    x = node / np.linalg.norm(node) if np.linalg.norm(node) > 1e-9 else vt[0]
    return np.array([x, np.cross(h, x), h])


def _spread(angles: list[float], gap: float) -> list[float]:
    """Label angles at least `gap` apart around the circle, each as near its own angle as the gaps
    allow (a few passes of pairwise repulsion, in order)."""
    order = sorted(range(len(angles)), key=lambda k: angles[k])
    out = [angles[k] for k in order]
    for _ in range(200):
        moved = False
        for j in range(len(out)):
            a, b = out[j - 1], out[j]
            d = (b - a) % (2 * math.pi) if len(out) > 1 else 2 * math.pi
            if d < gap:
                push = 0.5 * (gap - d) + 1e-6
                out[j - 1], out[j] = a - push, b + push
                moved = True
        if not moved:
            break
    result = [0.0] * len(angles)
    for k, a in zip(order, out, strict=True):
        result[k] = a
    return result


def _events_in_orbit(run: Run, t: np.ndarray, rel: np.ndarray, t_from: float) -> list[tuple[str, np.ndarray, bool]]:
    out = []
    for e in run.events:
        if e["et"] >= t_from and t[0] <= e["et"] <= t[-1]:
            k = int(np.argmin(np.abs(t - e["et"])))
            out.append((e["name"], rel[k], e.get("dv_m_s") is not None))
    return out


def orbit_plot(run: Run) -> Plot | None:
    """The final orbit in its plane, to scale, with the events and the final elements."""
    found = final_orbit(run)
    if found is not None and found[0] == run.center:  # an orbit about the centre: trajectory_<centre> shows it
        return None
    data = _relative_path(run, found[0]) if found else None
    if found is None or data is None:
        return None
    body, el = found
    t, rel = data
    p = period_s(el, body)
    last = t >= t[-1] - p
    from mis.stdlib import frames  # the body's pole (IAU), for the line of nodes

    pole = frames.pole(body, float(t[-1])) if body in frames.IAU_ROTATION else np.array([0.0, 0.0, 1.0])
    axes = _plane_axes(rel[last], pole)
    flat = rel @ axes.T
    reach = 1.6 * max(el.get("ra_km") or el["rp_km"], el["rp_km"])
    fig = _orbit_figure(run, body, el, t, flat, reach, p)
    return Plot(f"orbit_{body.lower()}", f"Final orbit about {body}",
                f"The final orbit about {body} in its own plane, to scale (x toward the ascending node on "
                f"{body}'s equator): the approach, one revolution after each burn in orbit, the events, and "
                "the final osculating elements.", fig)


def _orbit_figure(run: Run, body: str, el: dict[str, Any], t: np.ndarray, flat: np.ndarray, reach: float,
                  p: float) -> Any:
    from matplotlib.patches import Circle

    fig, (ax, info) = _figure(2, width_ratios=[1.45, 1.0])
    radius = BODIES[body].radius
    ax.add_patch(Circle((0, 0), radius, color="0.75", zorder=0, label=f"{body} (radius {radius:,.1f} km)"))
    near = np.linalg.norm(flat[:, :2], axis=1) <= reach
    burns = [e for e in run.events if e.get("dv_m_s") is not None and (e.get("elements") or {}).get("center") == body
             and (e.get("elements") or {}).get("e", 2.0) < 1.0]
    start = burns[0]["et"] if burns else t[-1] - p
    approach = near & (t <= start)
    ax.plot(flat[approach, 0], flat[approach, 1], color="0.55", linewidth=1.0, label="approach")
    for k, e in enumerate(burns):
        t1 = burns[k + 1]["et"] if k + 1 < len(burns) else None
        seg = (t >= e["et"]) & (t <= min(e["et"] + period_s(e["elements"], body), t1 or math.inf))
        if t1 is None:
            seg = t >= t[-1] - p
        ax.plot(flat[seg, 0], flat[seg, 1], color=PHASE_COLORS[k % len(PHASE_COLORS)] if t1 else "k",
                linewidth=1.0 if t1 else 1.8, label=f"after {e['name']}" if t1 else "final orbit (last revolution)")
    ax.plot([-reach, reach], [0, 0], color="0.4", linestyle="--", linewidth=0.7, label=f"line of nodes ({body} equator)")
    _label_events(ax, _events_in_orbit(run, t, flat, start), reach)
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.set_xlabel("toward the ascending node (km)")
    ax.set_ylabel("in the orbit plane, 90° ahead (km)")
    ax.grid(True, linewidth=0.3)
    _km(ax)
    handles, labels = ax.get_legend_handles_labels()
    info.legend(handles, labels, loc="lower center", fontsize="small", frameon=False, ncols=2)
    _element_table(info, el, body, run)
    fig.suptitle(f"{run.summary.get('scenario', '')}: final orbit about {body}, in its plane (to scale)")
    return fig


def _label_events(ax: Any, events: list[tuple[str, np.ndarray, bool]], reach: float) -> None:
    """Events as markers, their names on a ring outside the orbit with leader lines, spread so that
    no two labels overlap."""
    if not events:
        return
    angles = [math.atan2(p[1], p[0]) for _, p, _ in events]
    ring = 0.8 * reach
    spread = _spread(angles, gap=min(0.26, 2 * math.pi / len(events)))
    labels, steps = [], []
    for (name, p, burn), a in zip(events, spread, strict=True):
        ax.plot([p[0]], [p[1]], "^" if burn else "o", color="tab:red" if burn else "k", markersize=5,
                zorder=3, gid=f"event:{name}")
        x, y = ring * math.cos(a), ring * math.sin(a)
        labels.append(ax.annotate(name, (p[0], p[1]), xytext=(x, y), textcoords="data", fontsize="small",
                                  ha="left" if math.cos(a) >= 0 else "right", va="center",
                                  arrowprops={"arrowstyle": "-", "color": "0.5", "linewidth": 0.6}))
        steps.append((0.0, 0.03 * reach * (1.0 if math.sin(a) >= 0 else -1.0)))  # away from the equator line
    _declutter(ax.figure, labels, steps)


def _element_table(ax: Any, el: dict[str, Any], body: str, run: Run) -> None:
    ax.axis("off")
    final = run.summary.get("final") or {}
    rows = element_rows(el, body)
    ax.set_title(f"Final elements about {body} (osculating)\n{final.get('utc', '')}", fontsize="medium")
    table = ax.table(cellText=[[v] for _, v in rows], rowLabels=[k for k, _ in rows], loc="upper center",
                     cellLoc="left", colWidths=[0.8], bbox=[0.22, 0.3, 0.78, 0.65])
    table.auto_set_font_size(False)
    table.set_fontsize(9)


# ---- burn verification


def verification_plot(run: Run, event: dict[str, Any]) -> Plot:
    """MAESTRO's verification display: thrust, mass, range rate and doppler against time since
    ignition, and the target summary."""
    v = event["verification"]
    h = v["history"]
    fig = _verification_figure(run, event["name"], v, h)
    return Plot(f"verification_{event['name']}", f"Burn verification of {event['name']}",
                f"The finite burn of {event['name']} ({v['ignition_utc']}): thrust and mass, each station's "
                "range-rate change and doppler shift against time since ignition (dashed: below the station's "
                "mask), and the target summary with the station coverage at ignition.", fig)


def _verification_figure(run: Run, name: str, v: dict[str, Any], h: dict[str, Any]) -> Any:
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from mis.interpreter.output.plots import DPI, FIGSIZE

    fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(3, 2, width_ratios=[1.5, 1.0])
    thrust = fig.add_subplot(grid[0, 0])
    rate = fig.add_subplot(grid[1, 0], sharex=thrust)
    doppler = fig.add_subplot(grid[2, 0], sharex=thrust)
    info = fig.add_subplot(grid[:, 1])
    t = np.asarray(h["t_s"])
    lines = thrust.plot(t, h["thrust_n"], color="tab:red", linewidth=1.6, label="thrust (N, left)")
    thrust.set_ylabel("thrust (N)", color="tab:red")
    thrust.set_ylim(0.0, 1.15 * max(h["thrust_n"]))  # from zero: the thrust's level, apart from the mass
    mass = thrust.twinx()
    lines += mass.plot(t, h["mass_kg"], color="tab:blue", linestyle="--", linewidth=1.6, label="mass (kg, right)")
    mass.set_ylabel("mass (kg)", color="tab:blue")
    mass.ticklabel_format(axis="y", useOffset=False)
    thrust.legend(lines, [ln.get_label() for ln in lines], fontsize="small", loc="lower left")
    has_doppler = False
    for k, (station, s) in enumerate(h["stations"].items()):
        color = VEHICLE_COLORS[k % len(VEHICLE_COLORS)]
        rr = np.asarray(s["range_rate_km_s"]) * 1e3
        seen = np.asarray(s["visible"], dtype=bool)
        _masked(rate, t, rr - rr[0], seen, color, station)
        if s.get("doppler_hz") is not None:
            has_doppler = True
            _masked(doppler, t, np.asarray(s["doppler_hz"]) / 1e3, seen, color, station)
    rate.set_ylabel("Δ range rate (m/s)")
    doppler.set_ylabel("doppler (kHz)")
    doppler.set_xlabel("time since ignition (s)")
    if not has_doppler:
        doppler.text(0.5, 0.5, "no station declares a frequency", transform=doppler.transAxes, ha="center")
    for ax in (thrust, rate, doppler):
        ax.grid(True, linewidth=0.3)
    handles, labels = rate.get_legend_handles_labels()
    info.legend(handles, labels, loc="lower left", fontsize="small", title="stations (dashed: below the mask)",
                title_fontsize="small", frameon=False)
    _summary_text(info, v)
    fig.suptitle(f"{run.summary.get('scenario', '')}: verification of {name}")
    return fig


def _masked(ax: Any, t: np.ndarray, y: np.ndarray, seen: np.ndarray, color: str, label: str) -> None:
    """A station's series: solid where it sees the vehicle, dotted where it does not."""
    ax.plot(t, np.where(seen, y, np.nan), color=color, linewidth=1.6, label=label if seen.any() else None)
    if not seen.all():
        ax.plot(t, np.where(seen, np.nan, y), color=color, linewidth=1.3, linestyle=(0, (2, 2)),
                label=None if seen.any() else f"{label} (below its mask)")


def _summary_text(ax: Any, v: dict[str, Any]) -> None:
    ax.axis("off")
    att = v["attitude"]
    lines = [f"ignition   {v['ignition_utc']}", f"burn time  {v['burn_s']:.2f} s   ΔV {v['dv_m_s']:.3f} m/s",
             f"fuel       {v['fuel_kg']:.3f} kg   mass {v['mass_kg']:.2f} kg",
             f"attitude   RA {att['ra_deg']:.2f}°  Dec {att['dec_deg']:.2f}°",
             f"Sun angle  {v['sun_angle_deg']:.2f}°", ""]
    ca = v.get("closest_approach")
    if v.get("stop_failure"):
        lines += [f"stop ({v['stop']}) not reached:", f"  {v['stop_failure'][:44]}"]
    elif ca is not None:
        imp, d = v["impulsive_closest_approach"], v["finite_minus_impulsive"]
        lines += [f"closest approach to {v['body']}", f"  {ca['utc']}",
                  f"  r {ca['r_km']:,.2f} km   i {ca['inclination_deg']:.3f}°",
                  f"  impulse: r {imp['r_km']:,.2f} km  i {imp['inclination_deg']:.3f}°",
                  f"  finite−impulse: {d['dt_s']:+.1f} s  {d['dr_km']:+.2f} km  {d['di_deg']:+.3f}°"]
    else:
        el, d = v["elements"], v["finite_minus_impulsive"]
        lines += [f"at burnout about {v['body']}", f"  a {el['a_km']:,.3f} km  e {el['e']:.6f}",
                  f"  i {el['i_deg']:.4f}°  rp {el['rp_km']:,.3f} km",
                  f"  finite−impulse: Δa {d.get('a_km', 0):+.3g} km  Δe {d.get('e', 0):+.2e}"]
    lines += ["", "coverage at ignition", f"  {'station':<10} {'LT':<5}  {'el':>6}  {'az':>6}  {'ρdot km/s':>9}"]
    for station, c in v["coverage"].items():
        el_s = "—" if c["elevation_deg"] is None else f"{c['elevation_deg']:5.1f}°"
        az_s = "—" if c["azimuth_deg"] is None else f"{c['azimuth_deg']:5.1f}°"
        lines.append(f"  {station:<10} {c['local_time']}  {el_s:>6}  {az_s:>6}  {c['range_rate_km_s']:9.4f}"
                     f"{'' if c['visible'] else '  masked'}")
    ax.text(0.0, 1.0, "\n".join(lines), transform=ax.transAxes, va="top", ha="left", family="monospace",
            fontsize=8)


def figures(run: Run) -> list[Plot]:
    """The plots of this module that the run's outputs allow."""
    out = [p for p in (orbit_plot(run),) if p is not None]
    out += [verification_plot(run, e) for e in run.events if e.get("verification")]
    return out
