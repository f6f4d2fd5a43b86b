"""DIR/report.html: one self-contained page per run (no network: inline CSS, the plots as data
URIs), from the run's outputs: the event timeline, the ΔV and fuel budget, the maneuver constraints,
the B-plane results, navigation and Monte Carlo statistics and burn verifications where present, the
final state and the final orbit about a body, and the plots.

Every number taken from summary.json sits in a cell that names its source
(`data-event`, `data-field`), so tools and tests can check the page against the summary.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

from mis.interpreter.output import files
from mis.interpreter.output.run_data import Run

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em auto;
       max-width: 72em; color: #222; line-height: 1.4; padding: 0 1em; }
h1 { margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; white-space: nowrap; }
th { background: #f3f3f3; } td.text, th.text { text-align: left; }
.status-ok { color: #17702a; font-weight: bold; } .status-failed { color: #b00020; font-weight: bold; }
.status-diverged { color: #a35200; font-weight: bold; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; } .note { color: #555; font-size: 0.9em; }
"""

# field -> (heading, format): fixed decimals for values, 4 significant digits for sigmas
BPLANE_FIELDS = [
    ("center", "centre", None), ("bdt_km", "B·T (km)", ".3f"), ("bdr_km", "B·R (km)", ".3f"),
    ("b_km", "|B| (km)", ".3f"), ("b_theta_deg", "θ (deg)", ".3f"), ("ltof_s", "LTOF (s)", ".3f"),
    ("c3_km2_s2", "C3 (km²/s²)", ".6f"), ("v_inf_km_s", "v∞ (km/s)", ".6f"), ("rp_km", "rp (km)", ".3f"),
    ("inclination_deg", "i (deg)", ".3f"),
]
BPLANE_SIGMAS = [
    ("sigma_bdt_km", "σB·T (km)", ".4g"), ("sigma_bdr_km", "σB·R (km)", ".4g"), ("rho", "ρ", ".4f"),
    ("smaa_km", "SMAA (km)", ".4g"), ("smia_km", "SMIA (km)", ".4g"),
    ("theta_deg", "θ ellipse (deg)", ".3f"),
    ("sigma_ltof_s", "σLTOF (s)", ".4g"), ("sigma_c3_km2_s2", "σC3 (km²/s²)", ".4g"),
]


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _num(value: Any, fmt: str | None) -> str:
    if value is None:
        return "—"
    if fmt is None or isinstance(value, str):
        return _e(value)
    if isinstance(value, float) and not math.isfinite(value):
        return "—"
    return format(value, fmt)


def _cell(value: Any, fmt: str | None, event: str | None = None, field: str | None = None) -> str:
    attrs = ""
    if event is not None and field is not None and value is not None:
        attrs = f' data-event="{_e(event)}" data-field="{_e(field)}"'
    cls = ' class="text"' if fmt is None else ""
    return f"<td{cls}{attrs}>{_num(value, fmt)}</td>"


def _table(headings: list[str], rows: list[str], text_columns: int = 0) -> str:
    ths = "".join(f'<th class="text">{_e(h)}</th>' if i < text_columns else f"<th>{_e(h)}</th>"
                  for i, h in enumerate(headings))
    return f"<table><thead><tr>{ths}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _timeline(run: Run) -> str:
    rows = []
    for e in run.events:
        el = e.get("elements") or {}
        bp = e.get("bplane") or {}
        note = e.get("note", "")
        if bp:
            note = f"B-plane about {bp.get('center')}" + (f"; {note}" if note else "")
        name = e["name"]
        rows.append("<tr>" + _cell(name, None) + _cell(e["kind"], None) + _cell(e["utc"], None)
                    + _cell((e["et"] - run.t0) / 3600.0, ".4f")
                    + _cell(e.get("dv_m_s"), ".3f", name, "dv_m_s")
                    + _cell(e.get("mass_kg"), ".3f", name, "mass_kg") + _cell(el.get("center"), None)
                    + _cell(el.get("rp_km"), ".3f", name, "elements.rp_km")
                    + _cell(el.get("e"), ".6f", name, "elements.e") + _cell(note, None) + "</tr>")
    return _table(["event", "kind", "epoch (UTC)", "T+ (h)", "ΔV (m/s)", "mass after (kg)", "centre",
                   "rp (km)", "e", "notes"], rows, 3)


def _budget(run: Run) -> str:
    burns = [e for e in run.events if e.get("dv_m_s") is not None]
    if not burns:
        return '<p class="note">No maneuvers: the ΔV budget is zero.</p>'
    statistical = any(e.get("dv_stat_m_s") is not None for e in burns)
    rows = []
    for e in burns:
        name = e["name"]
        row = ("<tr>" + _cell(name, None) + _cell(e["kind"], None) + _cell(e["utc"], None)
               + _cell(e["dv_m_s"], ".3f", name, "dv_m_s") + _cell(e.get("fuel_kg"), ".3f", name, "fuel_kg")
               + _cell(e.get("burn_s"), ".1f", name, "burn_s")
               + _cell(e.get("mass_kg"), ".3f", name, "mass_kg"))
        if statistical:
            row += (_cell(e.get("dv_stat_m_s"), ".3f", name, "dv_stat_m_s")
                    + _cell(e.get("sigma_dv_m_s"), ".3f", name, "sigma_dv_m_s"))
        rows.append(row + "</tr>")
    total_dv = sum(e["dv_m_s"] for e in burns)
    total_fuel = sum(e.get("fuel_kg") or 0.0 for e in burns)
    rows.append('<tr><th class="text" colspan="3">total</th>' + _cell(total_dv, ".3f", "total", "dv_m_s")
                + _cell(total_fuel, ".3f", "total", "fuel_kg") + "<td></td><td></td>"
                + ("<td></td><td></td>" if statistical else "") + "</tr>")
    headings = ["event", "kind", "epoch (UTC)", "ΔV (m/s)", "fuel (kg)", "burn (s)", "mass after (kg)"]
    if statistical:
        headings += ["statistical ΔV (m/s)", "σΔV (m/s)"]
    first = next((e.get("mass_kg") for e in run.events if e.get("mass_kg") is not None), None)
    final = (run.summary.get("final") or {}).get("mass_kg")
    masses = ""
    if first is not None:
        masses = (f'<p>Mass: initial <span data-field="initial_mass_kg">{_num(first, ".3f")}</span> kg, '
                  f'final <span data-field="final_mass_kg">{_num(final, ".3f")}</span> kg.</p>')
    return _table(headings, rows, 3) + masses


def _bplanes(run: Run) -> str:
    events = [e for e in run.events if e.get("bplane")]
    if not events:
        return '<p class="note">No B-plane predictions in this run.</p>'
    rows = []
    for e in events:
        b = e["bplane"]
        cells = "".join(_cell(b.get(f), fmt, e["name"], f"bplane.{f}") for f, _, fmt in BPLANE_FIELDS)
        when = _cell(e.get("to_utc", e["utc"]), None)
        rows.append("<tr>" + _cell(e["name"], None) + when + cells + "</tr>")
    out = _table(["event", "predicted for (UTC)"] + [h for _, h, _ in BPLANE_FIELDS], rows, 3)
    with_sigmas = [e for e in events if e["bplane"].get("sigma_bdt_km") is not None]
    kinds = (("Knowledge (filter) uncertainty", None), ("Control (delivery) dispersion", "control"))
    for title, key in kinds:
        rows = []
        for e in with_sigmas:
            b = e["bplane"] if key is None else (e["bplane"].get(key) or {})
            if b:
                prefix = "bplane." if key is None else f"bplane.{key}."
                cells = "".join(_cell(b.get(f), fmt, e["name"], prefix + f) for f, _, fmt in BPLANE_SIGMAS)
                rows.append("<tr>" + _cell(e["name"], None) + cells + "</tr>")
        if rows:
            headings = ["event"] + [h for _, h, _ in BPLANE_SIGMAS]
            out += f"<h3>{_e(title)}, 1σ</h3>" + _table(headings, rows, 1)
    return out


def _navigation(run: Run) -> str:
    nav = run.summary.get("navigation")
    if not nav:
        return ""
    params = ", ".join(nav.get("parameters") or []) or "none"
    return ("<h2>Navigation</h2>"
            f"<p>Estimator <b>{_e(nav.get('estimator'))}</b>; measurements processed "
            f'<span data-field="measurements_processed">{_e(nav.get("measurements_processed"))}</span>, '
            f'skipped <span data-field="measurements_skipped">{_e(nav.get("measurements_skipped"))}</span>; '
            f"augmented parameters: {_e(params)}.</p>")


OD_UNITS = {"range": (1e3, "m"), "range_rate": (1e6, "mm/s")}


def _od(run: Run) -> str:
    """Orbit determination (od mode): convergence, the estimate's sigmas and the residuals."""
    od = run.summary.get("od")
    if not od:
        return ""
    state = "converged" if od.get("converged") else f"not converged ({_e(od.get('message'))})"
    out = (f"<h2>Orbit determination</h2><p>Batch least squares from {_e(', '.join(od.get('files') or []))}: "
           f"{_e(od.get('observations'))} observations, {state} in {_e(od.get('iterations'))} iterations, "
           f"{_e(od.get('edited_count'))} edited; the smoother "
           f"{'agrees' if (od.get('smoother') or {}).get('agrees_within_sigma') else 'does not agree'} "
           f"with the batch within its sigma. Epoch {_e(od.get('epoch_utc'))}.</p>")
    cov = od.get("covariance") or {}
    noise, total = cov.get("sigma_noise") or {}, cov.get("sigma_total") or {}
    rows = ["<tr>" + _cell(n, None) + _cell(v, ".10g", "od", f"estimate.values.{i}")
            + _cell(noise.get(n), ".4g", "od", f"covariance.sigma_noise.{n}")
            + _cell(total.get(n), ".4g", "od", f"covariance.sigma_total.{n}") + "</tr>"
            for i, (n, v) in enumerate(zip((od.get("estimate") or {}).get("names", []),
                                            (od.get("estimate") or {}).get("values", []), strict=False))]
    out += "<h3>Estimate (km, km/s)</h3>" + _table(["name", "value", "σ noise", "σ with consider"], rows, 1)
    rows = []
    res = od.get("residuals") or {}
    for station, kinds in sorted((res.get("postfit") or {}).items()):
        for kind, post in sorted(kinds.items()):
            factor, unit = OD_UNITS.get(kind, (1.0, ""))
            pre = ((res.get("prefit") or {}).get(station) or {}).get(kind) or {}
            scaled = [None if x is None else x * factor for x in (pre.get("rms"), post.get("mean"), post.get("rms"))]
            rows.append("<tr>" + _cell(station, None) + _cell(f"{kind} ({unit})", None)
                        + _cell(post.get("count"), None) + _cell(post.get("edited"), None)
                        + "".join(_cell(x, ".4g", "od", f"residuals.{w}.{station}.{kind}")
                                  for x, w in zip(scaled, ("prefit.rms", "postfit.mean", "postfit.rms"), strict=True))
                        + _cell(post.get("rms_sigma"), ".3f", "od", f"residuals.postfit.{station}.{kind}.rms_sigma")
                        + "</tr>")
    if rows:
        out += "<h3>Residuals</h3>" + _table(["station", "kind", "count", "edited", "pre-fit rms", "post-fit mean",
                                              "post-fit rms", "post-fit rms / σ"], rows, 2)
    return out


def _montecarlo(run: Run) -> str:
    mc = run.summary.get("montecarlo")
    if not mc:
        return ""
    out = (f"<h2>Monte Carlo</h2><p>{_e(mc.get('samples'))} samples, seed {_e(mc.get('seed'))}, "
           f"{_e(mc.get('failures'))} failed.</p>")
    rows = []
    for name, entry in (mc.get("events") or {}).items():
        dv = (entry or {}).get("dv_m_s")
        if dv:
            cells = "".join(_cell(dv.get(k), ".3f", name, f"montecarlo.dv_m_s.{k}")
                            for k in ("mean", "sigma", "p50", "p90", "p99"))
            rows.append("<tr>" + _cell(name, None) + cells + "</tr>")
    if rows:
        out += "<h3>ΔV (m/s)</h3>" + _table(["event", "mean", "σ", "p50", "p90", "p99"], rows, 1)
    rows = []
    keys = ("mean_bdt_km", "mean_bdr_km", "sigma_bdt_km", "sigma_bdr_km", "rho")
    for name, entry in (mc.get("events") or {}).items():
        b = (entry or {}).get("bplane")
        if b:
            cells = "".join(_cell(b.get(k), ".4f" if k == "rho" else ".3f", name, f"montecarlo.bplane.{k}")
                            for k in keys)
            rows.append("<tr>" + _cell(name, None) + cells + "</tr>")
    if rows:
        headings = ["event", "mean B·T (km)", "mean B·R (km)", "σB·T (km)", "σB·R (km)", "ρ"]
        out += "<h3>B-plane</h3>" + _table(headings, rows, 1)
    return out


def _scan(run: Run) -> str:
    """The scan's table: a row per point, its variables and outputs; the least of each output in bold."""
    b = run.summary.get("scan")
    if not b:
        return ""
    out = (f"<h2>Scan {_e(b.get('name'))}</h2><p>{_e(b.get('points'))} points ({_e(b.get('combine'))}), "
           f"{_e(b.get('failed'))} failed; <code>scan.csv</code> has the same table.</p>")
    least = {n: m.get("index") for n, m in (b.get("minimum") or {}).items()}
    rows = []
    for row in b.get("rows") or []:
        cells = "".join(_cell(row["variables"].get(v["path"]), None if not v.get("unit") else ".6g")
                        for v in b["variables"])
        for o in b["outputs"]:
            bold = ' style="font-weight:bold"' if least.get(o["name"]) == row["index"] else ""
            cells += (f'<td data-scan-row="{row["index"]}" data-output="{_e(o["name"])}"{bold}>'
                      f'{_num(row["outputs"].get(o["name"]), ".6g")}</td>')
        rows.append("<tr>" + _cell(row["index"], "d") + cells + _cell(row.get("reason") or row.get("status"), None)
                    + "</tr>")
    headings = (["point", *(v["path"] + (f" ({v['unit']}" + (f" after {v['anchor']})" if v.get("anchor") else ")")
                                         if v.get("unit") else "") for v in b["variables"]),
                 *(o["name"] + (f" ({o['unit']})" if o["unit"] else "") for o in b["outputs"]), "status"])
    return out + _table(headings, rows)


def _final(run: Run) -> str:
    f = run.summary.get("final") or {}
    if not f:
        return ""
    r, v = f.get("r_km") or [None] * 3, f.get("v_km_s") or [None] * 3
    row = ("<tr>" + _cell(f.get("vehicle"), None) + _cell(f.get("utc"), None) + _cell(f.get("center"), None)
           + "".join(_cell(c, ".3f", "final", f"r_km.{i}") for i, c in enumerate(r))
           + "".join(_cell(c, ".6f", "final", f"v_km_s.{i}") for i, c in enumerate(v))
           + _cell(f.get("mass_kg"), ".3f", "final", "mass_kg") + "</tr>")
    return "<h2>Final state</h2>" + _table(["vehicle", "epoch (UTC)", "centre", "x (km)", "y (km)", "z (km)",
                                            "vx (km/s)", "vy (km/s)", "vz (km/s)", "mass (kg)"], [row], 3)


ORBIT_FIELDS = [("a_km", "a (km)", ".3f"), ("e", "e", ".6f"), ("i_deg", "i (deg)", ".4f"),
                ("raan_deg", "Ω (deg)", ".3f"), ("argp_deg", "ω (deg)", ".3f"), ("rp_km", "rp (km)", ".3f"),
                ("ra_km", "ra (km)", ".3f")]


def _final_orbit(run: Run) -> str:
    """The final osculating orbit about a body (a lunar orbit's a, e, i, rp, ra, period, altitudes)."""
    from mis.interpreter.output.mission_plots import final_orbit, period_s

    found = final_orbit(run)
    if found is None:
        return ""
    body, el = found
    from mis.stdlib.bodies import BODIES

    radius = BODIES[body].radius
    cells = "".join(_cell(el.get(f), fmt, "final", f"elements.{f}") for f, _, fmt in ORBIT_FIELDS)
    ra = el.get("ra_km")
    row = ("<tr>" + _cell(el.get("frame"), None) + cells + _cell(period_s(el, body) / 3600.0, ".4f")
           + _cell(el["rp_km"] - radius, ".1f") + _cell(None if ra is None else ra - radius, ".1f") + "</tr>")
    return (f"<h2>Final orbit about {_e(body)}</h2>"
            f"<p>Osculating elements at {_e((run.summary.get('final') or {}).get('utc'))}, about {_e(body)} "
            f"(radius {radius:,.1f} km).</p>"
            + _table(["frame"] + [h for _, h, _ in ORBIT_FIELDS] + ["period (h)", "rp altitude (km)",
                                                                  "ra altitude (km)"], [row], 1))


def _constraints(run: Run) -> str:
    """MAESTRO's constraints at each burn: the spin-axis/Sun angle and tracking coverage."""
    events = [e for e in run.events if e.get("constraints")]
    if not events:
        return ""
    rows = []
    for e in events:
        c, name = e["constraints"], e["name"]
        sun, vis = c.get("sun_angle") or {}, c.get("visibility") or {}
        rows.append("<tr>" + _cell(name, None) + _cell(c.get("utc"), None)
                    + _cell(sun.get("value_deg"), ".2f", name, "constraints.sun_angle.value_deg")
                    + _cell(f"{sun['min_deg']:g} to {sun['max_deg']:g}" if sun else None, None)
                    + _cell(sun.get("margin_deg"), ".2f", name, "constraints.sun_angle.margin_deg")
                    + _cell(", ".join(vis.get("visible", [])) or ("none" if vis else None), None)
                    + _cell(vis.get("margin_deg"), ".2f", name, "constraints.visibility.margin_deg")
                    + _cell("VIOLATED" if c.get("violated") else "ok", None) + "</tr>")
    return ("<h2>Maneuver constraints</h2>"
            + _table(["burn", "ignition (UTC)", "Sun angle (deg)", "allowed (deg)", "margin (deg)",
                      "stations in view", "elevation margin (deg)", "verdict"], rows, 2))


def _verifications(run: Run) -> str:
    """Burn verifications (MAESTRO mode 5): the target summary and the coverage at ignition."""
    events = [e for e in run.events if e.get("verification")]
    if not events:
        return ""
    rows, cover = [], []
    for e in events:
        v, name = e["verification"], e["name"]
        att = v["attitude"]
        ca = v.get("closest_approach")
        if v.get("stop_failure"):
            stop = f"not reached: {v['stop_failure']}"
        elif ca:
            stop = f"closest approach {ca['utc']}: r {ca['r_km']:,.2f} km, i {ca['inclination_deg']:.3f}°"
        else:
            stop = f"burnout: a {v['elements']['a_km']:,.3f} km, e {v['elements']['e']:.6f}"
        diff = ", ".join(f"{k} {val:+.4g}" for k, val in (v.get("finite_minus_impulsive") or {}).items())
        rows.append("<tr>" + _cell(name, None) + _cell(v["ignition_utc"], None)
                    + _cell(v["burn_s"], ".2f", name, "verification.burn_s")
                    + _cell(v["fuel_kg"], ".3f", name, "verification.fuel_kg")
                    + _cell(att["ra_deg"], ".2f", name, "verification.attitude.ra_deg")
                    + _cell(att["dec_deg"], ".2f", name, "verification.attitude.dec_deg")
                    + _cell(v["sun_angle_deg"], ".2f", name, "verification.sun_angle_deg")
                    + _cell(stop, None) + _cell(diff, None) + "</tr>")
        for st, c in v["coverage"].items():
            cover.append("<tr>" + _cell(name, None) + _cell(st, None) + _cell(c["local_time"], None)
                         + _cell(c["elevation_deg"], ".1f") + _cell(c["azimuth_deg"], ".1f")
                         + _cell(c["range_rate_km_s"], ".4f") + _cell("yes" if c["visible"] else "no", None)
                         + "</tr>")
    return ("<h2>Burn verification</h2>"
            + _table(["burn", "ignition (UTC)", "burn (s)", "fuel (kg)", "RA (deg)", "Dec (deg)",
                      "Sun angle (deg)", "at the stop (finite burn)", "finite − impulse"], rows, 2)
            + "<h3>Station coverage at ignition</h3>"
            + _table(["burn", "station", "local time", "elevation (deg)", "azimuth (deg)", "range rate (km/s)",
                      "visible"], cover, 3))


def _figures(plots: list[tuple[str, str, Path]]) -> str:
    """(title, caption, image file) as <figure>s with the image inlined as a data URI."""
    out = []
    for title, caption, path in plots:
        mime = "image/svg+xml" if path.suffix == ".svg" else "image/png"
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        out.append(f'<figure id="plot-{_e(path.stem)}">'
                   f'<img src="data:{mime};base64,{data}" alt="{_e(title)}">'
                   f"<figcaption><b>{_e(title)}.</b> {_e(caption)}</figcaption></figure>")
    return "".join(out)


def render(run: Run, plots: list[tuple[str, str, Path]] = ()) -> str:
    s = run.summary
    status = s.get("status", "?")
    failure = s.get("failure")
    span = ""
    if run.events:
        last = max(e["et"] for e in run.events)
        span = (f"; from {_e(run.events[0]['utc'])} to {_e(max(run.events, key=lambda e: e['et'])['utc'])} "
                f"({(last - run.t0) / 3600.0:.3f} h)")
    head = (f"<h1>{_e(s.get('scenario', 'mis run'))}</h1>"
            f'<p>Mode <b>{_e(s.get("mode"))}</b>, '
            f'status <span class="status-{_e(status)}">{_e(status)}</span>'
            f"{span}. Outputs: <code>run.mcap</code>, <code>summary.json</code> in "
            f"<code>{_e(run.folder)}</code>.</p>")
    if failure:
        head += (f'<p class="status-failed">Failed at {_e(failure.get("event"))} ({_e(failure.get("utc"))}): '
                 f"{_e(failure.get('message'))}</p>")
    body = (head + "<h2>Event timeline</h2>" + _timeline(run) + "<h2>ΔV and fuel budget</h2>" + _budget(run)
            + _constraints(run) + "<h2>B-plane</h2>" + _bplanes(run) + _navigation(run) + _od(run)
            + _montecarlo(run) + _scan(run)
            + _verifications(run) + _final(run) + _final_orbit(run))
    if plots:
        body += "<h2>Plots</h2>" + _figures(list(plots))
    body += '<p class="note">Written by mis from the run\'s summary.json and run.mcap.</p>'
    title = _e(f"{s.get('scenario', 'mis run')} — mis report")
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{title}</title>'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<style>{STYLE}</style></head>"
            f"<body>{body}</body></html>\n")


def write(run: Run, path: Path, plots: list[tuple[str, str, Path]] = ()) -> Path:
    files.write_text(path, render(run, plots))
    return path


def build(folder: Path, formats: tuple[str, ...] = ("png", "svg"), with_plots: bool = True,
          ) -> tuple[Path, list[Path]]:
    """Read the run in `folder`, write its plots (folder/plots/NAME.FORMAT) when `with_plots`
    (matplotlib needed: see plots.available()) and folder/report.html; the report inlines the PNG
    of each plot, or its SVG when only SVG is written."""
    from mis.interpreter.output import run_data

    run = run_data.load(folder)
    written: list[Path] = []
    figures: list[tuple[str, str, Path]] = []
    if with_plots:
        from mis.interpreter.output import plots

        made = plots.write(run, run.folder / "plots", formats, on_plot=written.append)
        embed = "png" if "png" in formats else formats[0]
        figures = [(p.title, p.caption, run.folder / "plots" / f"{p.name}.{embed}") for p in made]
        for p in made:
            p.figure.clear()
    return write(run, run.folder / "report.html", figures), written
