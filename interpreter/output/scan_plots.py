"""The plots of a scan (summary.json's `scan` block), MAESTRO's displays of §3.5 (NASA CR-132924):

- `scan_<scan>_<output>`: each output against the primary variable P (the first that takes more
  than one value), one curve per value of the secondary S (the next), the "P=/S=" line plots; a
  third varied variable gives one panel per value; the least value is starred and labelled;
- `scan_<scan>_<output>_map`: for two numeric varied variables (a 2-D grid), the contour map of
  the output over them with its least value marked (the printer contour maps of the retro-attitude
  and flight-time scans); a third variable gives one panel per value.

Failed points are left out of the curves and blank in the maps (their reasons are in scan.csv).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mis.interpreter.output.plots import Plot, _figure
from mis.interpreter.output.run_data import Run

MAX_PANELS = 4  # panels of a third variable's values shown (its first values)
MAX_CURVES = 12  # curves of a secondary variable's values drawn (its first values)


def scan_plots(run: Run) -> list[Plot]:
    """Every plot of the run's scan block (none when the run is not a scan)."""
    b = run.summary.get("scan")
    if not b or not b.get("rows"):
        return []
    varied = [k for k, v in enumerate(b["variables"]) if len(v["values"]) > 1]
    if not varied:
        return []
    out = [_lines(b, o, varied) for o in b["outputs"]]
    numeric = [k for k in varied if _is_numeric(b["variables"][k])]
    if len(numeric) >= 2 and numeric[:2] == varied[:2] and b.get("combine") == "grid":
        out.extend(_map(b, o, varied) for o in b["outputs"])
    return [p for p in out if p is not None]


def _is_numeric(v: dict[str, Any]) -> bool:
    return all(isinstance(x, int | float) for x in v.get("numbers") or [None])


def _axis_label(v: dict[str, Any]) -> str:
    unit = v.get("unit")
    if not unit:
        return v["path"]
    return f"{v['path']} ({unit}" + (f" after {v['anchor']})" if v.get("anchor") else ")")


def _output_label(o: dict[str, Any]) -> str:
    return f"{o['name']} ({o['unit']})" if o["unit"] else o["name"]


def _value_label(v: dict[str, Any], i: int) -> str:
    n = (v.get("numbers") or [None] * len(v["values"]))[i]
    if n is None:
        return v["values"][i]
    return f"{n:g} {v['unit']}".strip()


def _index(b: dict[str, Any], row: dict[str, Any]) -> list[int]:
    """The index of a row's value in each variable (the rows carry the values, not their indices)."""
    out = []
    for v in b["variables"]:
        value = row["variables"][v["path"]]
        keys = v["numbers"] if isinstance(value, int | float) and v.get("numbers") else v["values"]
        out.append(keys.index(value))
    return out


def _x(b: dict[str, Any], k: int) -> list[float]:
    v = b["variables"][k]
    return list(v["numbers"]) if _is_numeric(v) else list(range(len(v["values"])))


def _panels(b: dict[str, Any], varied: list[int]) -> tuple[int | None, list[int]]:
    if len(varied) < 3:
        return None, [0]
    third = varied[2]
    return third, list(range(min(len(b["variables"][third]["values"]), MAX_PANELS)))


def _lines(b: dict[str, Any], o: dict[str, Any], varied: list[int]) -> Plot | None:
    p, s = varied[0], varied[1] if len(varied) > 1 else None
    third, panels = _panels(b, varied)
    rows = [(r, _index(b, r)) for r in b["rows"]]
    if not any(r["outputs"].get(o["name"]) is not None for r, _ in rows):
        return None
    fig, axes = _figure(len(panels), sharey=True)
    xs, pv = _x(b, p), b["variables"][p]
    best = min(((r["outputs"][o["name"]], r, ix) for r, ix in rows if r["outputs"].get(o["name"]) is not None),
               key=lambda t: t[0])
    curves = range(min(len(b["variables"][s]["values"]), MAX_CURVES)) if s is not None else [None]
    for ax, panel in zip(axes, panels, strict=True):
        for c in curves:
            pts = sorted((xs[ix[p]], r["outputs"][o["name"]]) for r, ix in rows
                         if r["outputs"].get(o["name"]) is not None and (c is None or ix[s] == c)
                         and (third is None or ix[third] == panel))
            if pts:
                label = f"S={_value_label(b['variables'][s], c)}" if c is not None else None
                ax.plot(*zip(*pts, strict=True), marker="o", markersize=4, label=label)
        _mark_best(ax, best, xs, p, third, panel, o)
        ax.set_xlabel(f"P = {_axis_label(pv)}")
        if not _is_numeric(pv):
            ax.set_xticks(xs, pv["values"], rotation=20, fontsize="small")
        if third is not None:
            ax.set_title(f"{b['variables'][third]['path']} = {_value_label(b['variables'][third], panel)}",
                         fontsize="medium")
        ax.grid(True, linewidth=0.3)
    handles = {label: h for ax in axes for h, label in zip(*ax.get_legend_handles_labels(), strict=True)}
    fig.legend(list(handles.values()), list(handles), loc="outside right upper", fontsize="small",
               title=f"S = {b['variables'][s]['path']}" if s is not None else None)
    axes[0].set_ylabel(_output_label(o))
    _readable_y(axes[0], [r["outputs"][o["name"]] for r, _ in rows if r["outputs"].get(o["name"]) is not None])
    fig.suptitle(f"scan {b['name']}: {o['name']} against {pv['path']}")
    return Plot(f"scan_{b['name']}_{_stem(o['name'])}", f"scan {b['name']}: {o['name']}",
                f"{o['name']} against {pv['path']} (P), one curve per {b['variables'][s]['path'] if s is not None else 'scan'}"
                " value (S); the star marks the least value.", fig)


def _readable_y(ax: Any, values: list[float]) -> None:
    """Plain tick labels (no '+2.837999e3' offset); a spread below 1e-5 of the values is shown as a
    flat line in a band of +-0.01 % (at least 1e-9) rather than magnified into noise."""
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    lo, hi = min(values), max(values)
    mid = 0.5 * (lo + hi)
    if hi - lo < 1e-5 * max(abs(mid), 1e-300):
        half = max(1e-4 * abs(mid), 1e-9)
        ax.set_ylim(mid - half, mid + half)


def _mark_best(ax: Any, best: tuple, xs: list[float], p: int, third: int | None, panel: int,
               o: dict[str, Any]) -> None:
    value, row, ix = best
    if third is not None and ix[third] != panel:
        return
    ax.plot([xs[ix[p]]], [value], marker="*", markersize=14, color="k", linestyle="none",
            label=f"least {value:.4g} {o['unit']}".strip())


def _map(b: dict[str, Any], o: dict[str, Any], varied: list[int]) -> Plot | None:
    p, s = varied[0], varied[1]
    third, panels = _panels(b, varied)
    xs, ys = _x(b, p), _x(b, s)
    rows = [(r, _index(b, r)) for r in b["rows"]]
    grids = []
    for panel in panels:
        z = np.full((len(ys), len(xs)), np.nan)
        for r, ix in rows:
            value = r["outputs"].get(o["name"])
            if value is not None and (third is None or ix[third] == panel):
                z[ix[s], ix[p]] = value
        grids.append(z)
    finite = np.concatenate([g[np.isfinite(g)] for g in grids])
    if finite.size < 4 or len(xs) < 2 or len(ys) < 2:
        return None
    fig, axes = _figure(len(panels), sharey=True)
    levels = _levels(float(finite.min()), float(finite.max()))
    for ax, panel, z in zip(axes, panels, grids, strict=True):
        filled = ax.contourf(xs, ys, z, levels=levels, cmap="viridis", extend="neither")
        lines = ax.contour(xs, ys, z, levels=levels[::2], colors="k", linewidths=0.5)
        ax.clabel(lines, fontsize="x-small", fmt="%.4g")
        ax.plot(*np.meshgrid(xs, ys), linestyle="none", marker=".", color="w", markersize=3)
        title = "" if third is None else \
            f"{b['variables'][third]['path']} = {_value_label(b['variables'][third], panel)}\n"
        if np.isfinite(z).any():
            j, i = np.unravel_index(np.nanargmin(z), z.shape)
            ax.plot([xs[i]], [ys[j]], marker="*", markersize=18, color="r", markeredgecolor="w", linestyle="none",
                    clip_on=False, zorder=5)
            title += (f"least (red star) {z[j, i]:.4g} {o['unit']}" + ("\n" if third is not None else " ")
                      + f"at ({xs[i]:g}, {ys[j]:g})").replace("  ", " ")
        ax.set_title(title, fontsize="small" if third is not None else "medium")
        ax.set_xlabel(_axis_label(b["variables"][p]))
    axes[0].set_ylabel(_axis_label(b["variables"][s]))
    fig.colorbar(filled, ax=list(axes), label=_output_label(o))
    fig.suptitle(f"scan {b['name']}: {o['name']} over {b['variables'][p]['path']} and {b['variables'][s]['path']}")
    return Plot(f"scan_{b['name']}_{_stem(o['name'])}_map", f"scan {b['name']}: map of {o['name']}",
                f"Contour map of {o['name']} over the grid of {b['variables'][p]['path']} and "
                f"{b['variables'][s]['path']} (white dots: the points); the red star marks the least value.", fig)


def _levels(lo: float, hi: float) -> np.ndarray:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi - lo <= 1e-12 * max(abs(lo), abs(hi), 1.0):
        half = max(abs(lo) * 1e-3, 1e-9)
        return np.linspace(lo - half, hi + half, 3)
    return np.linspace(lo, hi, 13)


def _stem(name: str) -> str:
    return name.replace(".", "_")
