"""Consistency mode: covariance mode and a Monte Carlo of the same scenario, compared quantity by
quantity with the sampling confidence interval of each ratio and a verdict (issue 14).

`run_consistency` runs the Monte Carlo samples (interpreter/montecarlo/sample.py) and covariance mode; the
covariance run's events, trajectory and covariances are the run's summary.json and run.mcap, next
to the `montecarlo` block of the samples' statistics and the `consistency` block built here from the
samples themselves.

Compared per event (Monte Carlo over covariance mode):

- a prediction's B-plane (`predict`): the σ of B·T and B·R of the samples' actual trajectories where
  they reach the event (`bplane_actual`), and the σ of B·T, B·R, LTOF and C3 of each sample's actual
  minus its nominal (`bplane_delivery_error`): covariance mode's P_C is the dispersion about the targeted
  nominal, which SIMUL re-targets to the estimate at each midcourse (STEAP (7.3), (7.6), (7.16)).
  The actual trajectories' LTOF and C3 σ are shown too, not checked: a law with free arrival time
  (2VBP) leaves them to vary from sample to sample with the re-targeted nominal, which P_C does not
  count;
- a midcourse's ΔV: the sample mean |ΔV| over the Hoffman–Young statistical ΔV ρ (7.49), the rms
  |ΔV| over √(tr S) = √(ρ² + σ²) (7.50), and the σ of |ΔV| over σ (shown, not checked: |ΔV| is not
  Gaussian, and a later midcourse's is a scale mixture over the earlier one's execution errors).

Each comparison has the ratio r and its confidence interval for the true ratio: for a σ,
r·√((n−1)/χ²_{1−α/2}) .. r·√((n−1)/χ²_{α/2}) (χ²(n−1), Gaussian samples); for a mean, Student's t
on the sample values; for an rms, Student's t on the squares, square-rooted. The verdict of a
checked row: `agree` (r within the tolerance and the interval holds 1), `close` (within the
tolerance, the samples resolve a difference), `inconclusive` (outside the tolerance, the interval
holds 1: more samples), `disagree` (outside, and the interval excludes 1). The run's verdict is
`disagree` if any checked row disagrees, else `inconclusive` if any is inconclusive, else `agree`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

CONFIDENCE = 0.95
TOLERANCE = {"bplane": 0.15, "dv": 0.10}  # the agreement asked of a shipped covariance/MC pair (issue 14)
CHECKED_ACTUAL = ("bdt_km", "bdr_km")
ERROR_QUANTITIES = ("bdt_km", "bdr_km", "ltof_s", "c3_km2_s2")


def sigma_ratio_interval(ratio: float, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The confidence interval of σ_true/σ_pred from r = s/σ_pred of n Gaussian samples:
    (n−1) s²/σ² ~ χ²(n−1)."""
    from scipy.stats import chi2

    alpha, k = 1.0 - confidence, n - 1
    return ratio * math.sqrt(k / chi2.ppf(1.0 - alpha / 2, k)), ratio * math.sqrt(k / chi2.ppf(alpha / 2, k))


def mean_interval(values: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Student's t interval of the mean of `values`."""
    from scipy.stats import t

    n = values.size
    half = t.ppf(0.5 + 0.5 * confidence, n - 1) * float(values.std(ddof=1)) / math.sqrt(n)
    m = float(values.mean())
    return m - half, m + half


def _row(mc: float, predicted: float, ci: tuple[float, float], n: int, tolerance: float, checked: bool,
         note: str = "") -> dict[str, Any]:
    ratio = mc / predicted
    lo, hi = ci
    within = abs(ratio - 1.0) <= tolerance
    holds_one = lo <= 1.0 <= hi
    if not checked:
        verdict = "shown"
    elif within:
        verdict = "agree" if holds_one else "close"
    else:
        verdict = "inconclusive" if holds_one else "disagree"
    out = {"montecarlo": mc, "covariance": predicted, "ratio": ratio, "ci": [lo, hi], "n": n,
           "tolerance": tolerance, "checked": checked, "verdict": verdict}
    if note:
        out["note"] = note
    return out


def _values(samples: Sequence[Mapping[str, Any]], event: str, key: str, q: str | None = None) -> np.ndarray:
    out = []
    for r in samples:
        e = r.get("events", {}).get(event) if isinstance(r.get("events"), Mapping) else next(
            (x for x in r.get("events") or [] if x.get("name") == event), None)
        if e is None:
            continue
        v = e.get(key)
        v = v.get(q) if q is not None and isinstance(v, Mapping) else (v if q is None else None)
        if isinstance(v, (int, float)) and math.isfinite(v):
            out.append(float(v))
    return np.asarray(out, dtype=float)


def _sigma_row(values: np.ndarray, predicted: Any, tolerance: float, checked: bool, confidence: float,
               note: str = "") -> dict[str, Any] | None:
    if values.size < 3 or not isinstance(predicted, (int, float)) or not predicted > 0:
        return None
    s = float(values.std(ddof=1))
    r = s / predicted
    return _row(s, float(predicted), sigma_ratio_interval(r, values.size, confidence), values.size, tolerance,
                checked, note)


def compare(samples: Sequence[Mapping[str, Any]], covariance_events: Sequence[Mapping[str, Any]],
            confidence: float = CONFIDENCE) -> dict[str, Any]:
    """The `consistency` block from the ok samples and covariance mode's events (module docstring)."""
    ok = [r for r in samples if r.get("status") == "ok"]
    events: dict[str, dict[str, Any]] = {}
    for ce in covariance_events:
        name, rows = ce.get("name"), {}
        b = ce.get("bplane")
        if ce.get("kind") == "predict" and isinstance(b, Mapping):
            for q in ERROR_QUANTITIES:
                checked = q in CHECKED_ACTUAL
                note = "" if checked else ("not controlled by a free-time law: varies with each sample's "
                                           "re-targeted nominal, which P_C does not count")
                row = _sigma_row(_values(ok, name, "bplane_actual", q), b.get(f"sigma_{q}"),
                                 TOLERANCE["bplane"], checked, confidence, note)
                if row is not None:
                    rows[f"bplane_actual.sigma_{q}"] = row
            for q in ERROR_QUANTITIES:
                row = _sigma_row(_values(ok, name, "bplane_delivery_error", q), b.get(f"sigma_{q}"),
                                 TOLERANCE["bplane"], True, confidence)
                if row is not None:
                    rows[f"bplane_delivery_error.sigma_{q}"] = row
        rho, sig = ce.get("dv_stat_m_s"), ce.get("sigma_dv_m_s")
        dv = _values(ok, name, "dv_m_s")
        if isinstance(rho, (int, float)) and rho > 0 and dv.size >= 3:
            lo, hi = mean_interval(dv, confidence)
            rows["dv_m_s.mean"] = _row(float(dv.mean()), float(rho), (lo / rho, hi / rho), dv.size,
                                       TOLERANCE["dv"], True)
            rms_pred = math.sqrt(rho * rho + (sig or 0.0) ** 2)
            lo2, hi2 = mean_interval(dv * dv, confidence)
            ci = (math.sqrt(max(lo2, 0.0)) / rms_pred, math.sqrt(hi2) / rms_pred)
            rows["dv_m_s.rms"] = _row(math.sqrt(float((dv * dv).mean())), rms_pred, ci, dv.size,
                                      TOLERANCE["dv"], True)
            row = _sigma_row(dv, sig, TOLERANCE["dv"], False, confidence,
                             "|dV| is not Gaussian: indicative only")
            if row is not None:
                rows["dv_m_s.sigma"] = row
        if rows:
            events[str(name)] = rows
    verdicts = [r["verdict"] for rows in events.values() for r in rows.values() if r["checked"]]
    overall = ("disagree" if "disagree" in verdicts else "inconclusive" if "inconclusive" in verdicts
               else "agree" if verdicts else "nothing to compare")
    return {"samples": len(samples), "ok": len(ok), "confidence": confidence,
            "tolerance": {"bplane_sigma": TOLERANCE["bplane"], "dv": TOLERANCE["dv"]},
            "verdict": overall, "counts": {v: verdicts.count(v) for v in sorted(set(verdicts))},
            "events": events}


def table(block: Mapping[str, Any]) -> str:
    """The block as the terminal shows it: one line per event and quantity."""
    lines = [f"{'event':10s} {'quantity':32s} {'covariance':>12s} {'montecarlo':>12s} {'ratio':>7s} "
             f"{int(100 * block['confidence'])}% interval    verdict"]
    for name, rows in block["events"].items():
        for q, r in rows.items():
            lo, hi = r["ci"]
            lines.append(f"{name:10s} {q:32s} {r['covariance']:12.5g} {r['montecarlo']:12.5g} "
                         f"{r['ratio']:7.3f} [{lo:6.3f}, {hi:6.3f}]   {r['verdict']}")
    counts = ", ".join(f"{k} {v}" for k, v in block["counts"].items())
    lines.append(f"verdict: {block['verdict']} ({counts}; {block['ok']} of {block['samples']} samples ok; "
                 f"tolerance {100 * block['tolerance']['bplane_sigma']:g} % on B-plane sigmas, "
                 f"{100 * block['tolerance']['dv']:g} % on dV)")
    return "\n".join(lines)


def run_consistency(s: Any, out: Path, *, samples: int, seed: int, workers: int | None = None,
                    scheduler: str | None = None, resume: bool = False, recorders: list | None = None) -> Any:
    """The Monte Carlo samples, then covariance mode writing run.mcap and summary.json with the
    `montecarlo` and `consistency` blocks (mode "consistency")."""
    from mis.interpreter.run.execute import environment, run
    from mis.interpreter.montecarlo.sample import montecarlo
    from mis.interpreter.output.mcap_recorder import McapRecorder
    from mis.interpreter.output.summary import SummaryRecorder

    out.mkdir(parents=True, exist_ok=True)
    mc = montecarlo(s, seed, samples, out, workers=workers, scheduler=scheduler, resume=resume)
    recs = [*(recorders or []), _Blocks(mc, seed, workers, scheduler),
            McapRecorder(out / "run.mcap", s.mission.center, env=environment(s)),
            SummaryRecorder(out / "summary.json")]
    result = run(s, "covariance", None, recs)
    result.mode = "consistency"
    return result


class _Blocks:
    """Attaches the Monte Carlo statistics and the comparison to the covariance run (whose events are
    the predictions) before the summary is written; a failed covariance run gets neither."""

    def __init__(self, mc: Any, seed: int, workers: int | None, scheduler: str | None):
        self.mc, self.seed, self.workers, self.scheduler = mc, seed, workers, scheduler

    def state(self, *a: Any) -> None: pass
    def event(self, *a: Any) -> None: pass
    def covariance(self, *a: Any) -> None: pass
    def measurement(self, *a: Any) -> None: pass
    def residual(self, *a: Any) -> None: pass

    def finish(self, result: Any) -> None:
        from mis.interpreter.montecarlo import statistics

        result.mode = "consistency"
        if result.status != "ok":
            return
        mc = self.mc
        block = statistics.montecarlo_summary(mc.results, self.seed,
                                              covariance_summary={"events": result.events})
        block.update(store=str(mc.store), elapsed_s=mc.elapsed_s, samples_per_s=mc.rate, workers=self.workers,
                     scheduler=self.scheduler, reused=mc.reused)
        result.montecarlo = block
        result.consistency = compare(mc.results, result.events)
