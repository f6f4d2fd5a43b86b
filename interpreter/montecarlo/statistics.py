"""Statistics of a Monte Carlo run (the `montecarlo` block of summary.json) and consistency diagnostics of
one simulated run (NIS, NEES, STEAP's residual-ratio histogram, divergence). The χ² and normal quantiles
are scipy.special's (the functions scipy.stats evaluates), imported inside the functions that need
them, so that importing this module (as `mis check` may) does not import scipy.

What a sample result holds (the executor's contract, interpreter/montecarlo/executor.py)
------------------------------------------------------------------------------
``{"index", "status": "ok"|"failed", "reason", "events": {NAME: EVENT} (or a list of EVENTs with "name",
as in summary.json), "final": {...}}``, where an EVENT may have

- ``dv_m_s``, ``fuel_kg``, ``burn_s``: numbers;
- ``bplane``: ``{"bdt_km", "bdr_km", "ltof_s", "c3_km2_s2", "v_inf_km_s"}`` as in summary.json (of the
  actual trajectory in a simulated sample), ``estimated_bplane`` (the filter's estimate) and
  ``bplane_error`` (estimated − actual) alike;
- ``elements``, ``estimated_elements``, ``elements_error``: osculating elements of the actual
  trajectory, of the estimate, and their difference (``a_km``, ``e``, ``i_deg``, ``rp_km``, ...);
- ``bplane_actual`` (a simulated prediction at a sphere crossing: the actual trajectory's B-plane at
  its own crossing) and ``bplane_delivery_error`` (that minus the sample's nominal's);
- ``target_errors``: ``{GROUP: {QUANTITY: number}}``, e.g. ``{"nav": {"bdt_km": .., "bdr_km": ..},
  "ex": {...}, "tot": {...}}`` (STEAP's ε_nav, ε_ex, ε_tot); a flat ``{QUANTITY: number}`` is the group
  ``"total"``.

Only samples with status "ok" enter the event statistics; a missing or non-finite number is left out
(each entry says its ``n``). σ is the sample standard deviation (ddof = 1); percentiles interpolate
linearly between order statistics (numpy's default). A value that cannot be computed (σ of one sample) is
None, so the block holds no NaN.

Ellipses follow stdlib/reports.py: semi-axes are √λ of the 2×2 covariance, theta is the major axis'
angle from the first quantity toward the second (B·T toward B·R), in (-90, 90] degrees.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

BPLANE_EXTRAS = ("ltof_s", "c3_km2_s2", "v_inf_km_s")
# a simulated prediction's B-plane: of the nominal (in SIMUL the estimate's trajectory), of the actual
# trajectory, and the actual's error from the nominal (what covariance mode's P_C describes)
BPLANE_KEYS = ("bplane", "bplane_actual", "bplane_error")
SCALARS = ("dv_m_s", "fuel_kg", "burn_s")
# STEAP §6.4: the residual-ratio intervals, [lower, upper)
RATIO_EDGES = (-math.inf, -2.5, -1.5, -0.5, 0.5, 1.5, 2.5, math.inf)
RATIO_LABELS = ("K < -5/2", "-5/2 <= K < -3/2", "-3/2 <= K < -1/2", "-1/2 <= K < 1/2", "1/2 <= K < 3/2",
                "3/2 <= K < 5/2", "K >= 5/2")


# --- distributions --------------------------------------------------------------------------------------


def normal_cdf(x: float) -> float:
    """Φ(x) = erfc(-x/√2) / 2, exact in terms of the C library's erfc."""
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def _probability(p: float) -> None:
    # scipy answers nan outside (0, 1); a quantile asked there is a caller's mistake
    if not 0.0 < p < 1.0:
        raise ValueError(f"a probability strictly between 0 and 1 is needed, not {p}")


def normal_ppf(p: float) -> float:
    """The standard normal quantile: scipy.special.ndtri, what scipy.stats.norm.ppf evaluates
    (scipy.special alone imports in a fraction of scipy.stats' second, which every Monte Carlo
    worker would pay)."""
    from scipy import special

    _probability(p)
    return float(special.ndtri(p))


def chi2_ppf(p: float, dof: float) -> float:
    """The χ² quantile 2 P⁻¹(dof/2, p), P the regularised lower incomplete gamma function: what
    scipy.stats.chi2.ppf evaluates (scipy.special.gammaincinv), the same bits."""
    from scipy import special

    _probability(p)
    if dof <= 0:
        raise ValueError(f"χ² needs a positive number of degrees of freedom, not {dof}")
    return float(2.0 * special.gammaincinv(0.5 * dof, p))


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion:
    (p̂ + z²/2n ± z √(p̂(1-p̂)/n + z²/4n²)) / (1 + z²/n)."""
    if trials <= 0:
        raise ValueError("the Wilson interval needs at least one trial")
    z = normal_ppf(0.5 + 0.5 * confidence)
    p, n, z2 = successes / trials, float(trials), z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


# --- descriptive statistics -----------------------------------------------------------------------------


def describe(values: Iterable[float]) -> dict[str, Any] | None:
    """{"n", "mean", "sigma", "p50", "p90", "p99", "min", "max"} of the finite values; None if there are
    none."""
    x = np.asarray([v for v in values if _number(v) is not None], dtype=float)
    if not x.size:
        return None
    p50, p90, p99 = np.percentile(x, [50.0, 90.0, 99.0])
    return {"n": int(x.size), "mean": float(x.mean()), "sigma": float(x.std(ddof=1)) if x.size > 1 else None,
            "p50": float(p50), "p90": float(p90), "p99": float(p99), "min": float(x.min()),
            "max": float(x.max())}


def sample_covariance(x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(mean, covariance with ddof = 1) of the rows of `x` (n samples × d quantities); the covariance is None
    for n < 2."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    mean = x.mean(axis=0)
    if len(x) < 2:
        return mean, None
    d = x - mean
    return mean, d.T @ d / (len(x) - 1)


def ellipse(cov2: np.ndarray) -> tuple[float, float, float]:
    """(smaa, smia, theta_deg) of a 2×2 covariance: λ = (a+b)/2 ± √(((a-b)/2)² + c²), θ = atan2(2c, a-b)/2."""
    (a, c), (_, b) = np.asarray(cov2, dtype=float)
    mid, half = 0.5 * (a + b), math.hypot(0.5 * (a - b), c)
    theta = 0.5 * math.degrees(math.atan2(2.0 * c, a - b))
    return math.sqrt(max(mid + half, 0.0)), math.sqrt(max(mid - half, 0.0)), 90.0 if theta == -90.0 else theta


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _sigma_and_rho(cov: np.ndarray) -> tuple[list[float], float | None]:
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    rho = float(cov[0, 1] / (sigma[0] * sigma[1])) if len(cov) > 1 and sigma[0] * sigma[1] > 0 else None
    return [float(s) for s in sigma], rho


# --- the montecarlo block -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Criterion:
    """A success criterion: the number at `path` (dot-separated keys into a sample result; in a list, an
    integer position or the element whose "name" matches) lies in [lower, upper] (either may be None).
    A sample that failed, or lacks the number, does not meet it."""

    path: str
    lower: float | None = None
    upper: float | None = None
    name: str | None = None

    @classmethod
    def within(cls, path: str, target: float, tolerance: float, name: str | None = None) -> Criterion:
        """`path` within target ± tolerance, e.g. within("events.loi.elements.r_km", 2838.0, 50.0)."""
        return cls(path, target - tolerance, target + tolerance, name)

    def met(self, result: Mapping[str, Any]) -> bool:
        if result.get("status") != "ok":
            return False
        v = _number(resolve(result, self.path))
        return (v is not None and (self.lower is None or v >= self.lower)
                and (self.upper is None or v <= self.upper))

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name or self.path, "path": self.path, "lower": self.lower, "upper": self.upper}


def resolve(result: Any, path: str) -> Any:
    """The value at a dotted path into a sample result, or None."""
    node = result
    for step in path.split("."):
        if isinstance(node, Mapping):
            node = node.get(step)
        elif isinstance(node, list):
            if step.lstrip("-").isdigit():
                i = int(step)
                node = node[i] if -len(node) <= i < len(node) else None
            else:
                node = next((e for e in node if isinstance(e, Mapping) and e.get("name") == step), None)
        else:
            return None
    return node


def success(results: Sequence[Mapping[str, Any]], criteria: Sequence[Criterion] = (),
            confidence: float = 0.95) -> dict[str, Any]:
    """Success probability of each criterion and of all together (status ok and every criterion met; with
    no criteria, the probability that a sample runs to its end), with Wilson intervals. Every sample is a
    trial."""
    def entry(hits: int) -> dict[str, Any]:
        lo, hi = wilson_interval(hits, len(results), confidence) if results else (None, None)
        return {"successes": hits, "trials": len(results),
                "probability": hits / len(results) if results else None, "ci_low": lo, "ci_high": hi}

    met = [[c.met(r) for r in results] for c in criteria]
    ok = [r.get("status") == "ok" for r in results]
    every = [all(col) for col in zip(ok, *met, strict=True)]
    return {"confidence": confidence, "criteria": [c.to_json() | entry(sum(m)) for c, m in zip(criteria, met,
                                                                                                strict=True)],
            "all": entry(sum(every))}


def event_records(result: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """A sample's events by name (from a mapping, or a summary.json-style list)."""
    events = result.get("events") or {}
    if isinstance(events, Mapping):
        return {str(k): v for k, v in events.items() if isinstance(v, Mapping)}
    return {str(e["name"]): e for e in events if isinstance(e, Mapping) and "name" in e}


def event_statistics(results: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per event (in the order first met): ΔV, fuel and burn statistics, the B-plane's sample means,
    covariance and 1σ ellipse, and the same for each group of target errors; from the ok samples."""
    per_event: dict[str, list[Mapping[str, Any]]] = {}
    for r in results:
        if r.get("status") == "ok":
            for name, event in event_records(r).items():
                per_event.setdefault(name, []).append(event)
    out: dict[str, dict[str, Any]] = {}
    for name, events in per_event.items():
        entry: dict[str, Any] = {"n": len(events)}
        for q in SCALARS:
            stats = describe(e.get(q) for e in events)
            if stats is not None:
                entry[q] = stats
        for key in BPLANE_KEYS:
            bplane = _bplane_statistics([e[key] for e in events if isinstance(e.get(key), Mapping)])
            if bplane is not None:
                entry[key] = bplane
        for key in ("elements", "estimated_elements", "elements_error"):
            elements = element_statistics([e.get(key) for e in events])
            if elements:
                entry[key] = elements
        groups = _target_error_groups(events)
        if groups:
            entry["target_errors"] = {g: _group_statistics(rows) for g, rows in groups.items()}
        out[name] = entry
    return out


def element_statistics(rows: Iterable[Any]) -> dict[str, Any]:
    """describe() of each number of a set of element records (``rp_km``, ``a_km``, ...): the perilune
    and orbit of the actual trajectory, of the estimate, or of their difference."""
    rows = [r for r in rows if isinstance(r, Mapping)]
    keys = dict.fromkeys(k for r in rows for k, v in r.items() if isinstance(v, (int, float))
                         and not isinstance(v, bool))
    out = {}
    for k in keys:
        stats = describe(r.get(k) for r in rows)
        if stats is not None:
            out[k] = stats
    return out


def final_statistics(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The final orbit over the ok samples: of the actual trajectory (``elements``), of the estimate
    and of the estimation error."""
    finals = [r.get("final") or {} for r in results if r.get("status") == "ok"]
    out: dict[str, Any] = {"n": len(finals)}
    for key in ("elements", "estimated_elements", "elements_error"):
        stats = element_statistics(f.get(key) for f in finals)
        if stats:
            out[key] = stats
    return out


def _bplane_statistics(bplanes: list[Mapping[str, Any]]) -> dict[str, Any] | None:
    pairs = [(_number(b.get("bdt_km")), _number(b.get("bdr_km"))) for b in bplanes]
    x = np.asarray([p for p in pairs if None not in p], dtype=float).reshape(-1, 2)
    if not len(x):
        return None
    mean, cov = sample_covariance(x)
    out: dict[str, Any] = {"n": len(x), "mean_bdt_km": float(mean[0]), "mean_bdr_km": float(mean[1]),
                           "sigma_bdt_km": None, "sigma_bdr_km": None, "rho": None, "smaa_km": None,
                           "smia_km": None, "theta_deg": None, "covariance_km2": None}
    if cov is not None:
        (s_t, s_r), rho = _sigma_and_rho(cov)
        smaa, smia, theta = ellipse(cov)
        out |= {"sigma_bdt_km": s_t, "sigma_bdr_km": s_r, "rho": rho, "smaa_km": smaa, "smia_km": smia,
                "theta_deg": theta, "covariance_km2": cov.tolist()}
    for q in BPLANE_EXTRAS:
        stats = describe(b.get(q) for b in bplanes)
        if stats is not None:
            out[f"mean_{q}"], out[f"sigma_{q}"] = stats["mean"], stats["sigma"]
    return out


def _target_error_groups(events: list[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for e in events:
        te = e.get("target_errors")
        if not isinstance(te, Mapping):
            continue
        if te and all(not isinstance(v, Mapping) for v in te.values()):
            te = {"total": te}
        for g, values in te.items():
            if isinstance(values, Mapping):
                groups.setdefault(str(g), []).append(values)
    return groups


def _group_statistics(rows: list[Mapping[str, Any]]) -> dict[str, Any]:
    """Mean, σ, covariance and (with two or more quantities) the ellipse of the first two, over the samples
    that have every quantity of the group's first sample."""
    names = [q for q in rows[0] if _number(rows[0][q]) is not None]
    values = [[_number(r.get(q)) for q in names] for r in rows]
    x = np.asarray([v for v in values if None not in v], dtype=float).reshape(-1, len(names))
    out: dict[str, Any] = {"n": len(x), "quantities": names, "mean": None, "sigma": None, "covariance": None,
                           "correlation": None, "ellipse": None}
    if not len(x) or not names:
        return out
    mean, cov = sample_covariance(x)
    out["mean"] = dict(zip(names, map(float, mean), strict=True))
    if cov is not None:
        sigma, _ = _sigma_and_rho(cov)
        out["sigma"] = dict(zip(names, sigma, strict=True))
        out["covariance"] = cov.tolist()
        scale = np.outer(sigma, sigma)
        corr = np.divide(cov, scale, out=np.zeros_like(cov), where=scale > 0)
        out["correlation"] = corr.tolist()
        if len(names) >= 2:
            smaa, smia, theta = ellipse(cov[:2, :2])
            out["ellipse"] = {"axes": names[:2], "smaa": smaa, "smia": smia, "theta_deg": theta}
    return out


def failure_reasons(results: Sequence[Mapping[str, Any]], top: int = 20) -> list[dict[str, Any]]:
    """The most frequent reasons of failed samples: [{"reason", "count", "first_index"}]."""
    failed = [r for r in results if r.get("status") != "ok"]
    counts = Counter(str(r.get("reason")) for r in failed)
    first: dict[str, int] = {}
    for r in failed:
        first.setdefault(str(r.get("reason")), int(r.get("index", -1)))
    return [{"reason": k, "count": c, "first_index": first[k]} for k, c in counts.most_common(top)]


def montecarlo_summary(results: Sequence[Mapping[str, Any]], seed: int, criteria: Sequence[Criterion] = (),
                       *, confidence: float = 0.95,
                       covariance_summary: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The `montecarlo` block of summary.json from the per-sample results: {"samples", "seed", "failures",
    "failure_reasons", "success", "events"}, plus "covariance_comparison" when a covariance-mode summary
    is given (compare_with_covariance)."""
    results = list(results)
    block: dict[str, Any] = {
        "samples": len(results), "seed": seed, "failures": sum(1 for r in results if r.get("status") != "ok"),
        "failure_reasons": failure_reasons(results), "success": success(results, criteria, confidence),
        "diverged": sum(1 for r in results if (r.get("simulation") or {}).get("diverged")),
        "events": event_statistics(results), "final": final_statistics(results)}
    probes = probe_statistics(results, confidence)
    if probes:
        block["probes"] = probes
    if covariance_summary is not None:
        block["covariance_comparison"] = compare_with_covariance(block, covariance_summary, confidence)
    return block


def probe_statistics(results: Sequence[Mapping[str, Any]],
                     confidence: float = 0.95) -> dict[str, dict[str, Any]]:
    """Per released probe, over the ok samples (their `simulation.probes`): the χ²(6) consistency of
    the NEES at the probe's stop (chi2_consistency) and the sample mean and σ of its estimation
    error."""
    rows: dict[str, list[Mapping[str, Any]]] = {}
    for r in results:
        if r.get("status") == "ok":
            for name, p in ((r.get("simulation") or {}).get("probes") or {}).items():
                rows.setdefault(name, []).append(p)
    out: dict[str, dict[str, Any]] = {}
    for name, found in rows.items():
        e = np.array([p["estimation_error"]["r_km"] + p["estimation_error"]["v_km_s"] for p in found],
                     dtype=float)
        mean, cov = sample_covariance(e)
        sigma = np.sqrt(np.diag(cov)) if cov is not None else None
        nees = [math.nan if p["nees"] is None else p["nees"] for p in found]  # null: a singular P_K
        out[name] = {"n": len(found), "nees": chi2_consistency(nees, 6, confidence),
                     "estimation_error": {
                         "mean_r_km": [float(c) for c in mean[:3]],
                         "mean_v_km_s": [float(c) for c in mean[3:]],
                         "sigma_r_km": None if sigma is None else [float(c) for c in sigma[:3]],
                         "sigma_v_km_s": None if sigma is None else [float(c) for c in sigma[3:]]}}
    return out


# --- Monte Carlo against covariance mode ----------------------------------------------------------------


def sigma_ratio_bounds(n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Where s/σ falls with probability `confidence` when n Gaussian samples have true σ:
    (n-1) s²/σ² ~ χ²(n-1), so s/σ ∈ [√(χ²_{α/2}/(n-1)), √(χ²_{1-α/2}/(n-1))]."""
    alpha = 1.0 - confidence
    k = n - 1
    return math.sqrt(chi2_ppf(alpha / 2, k) / k), math.sqrt(chi2_ppf(1 - alpha / 2, k) / k)


def compare_with_covariance(block: Mapping[str, Any], covariance_summary: Mapping[str, Any],
                            confidence: float = 0.95) -> dict[str, Any]:
    """Monte Carlo σ over covariance mode's predicted σ, event by event, where both exist: the B-plane
    (sigma_bdt_km, sigma_bdr_km, sigma_ltof_s, sigma_c3_km2_s2) of the actual trajectories against the
    control covariance's (`bplane.*`) and of the estimation error against the knowledge covariance's
    (`bplane_error.*`), the ΔV magnitude (sigma_dv_m_s), and of a simulated prediction's actual
    arrival at its own crossing and its delivery error from the nominal (`bplane_actual.*`,
    `bplane_delivery_error.*`) against the knowledge covariance's, the ΔV magnitude (sigma_dv_m_s), each
    target-error group's σ (covariance events carrying target_errors: {GROUP: {"sigma": {Q: σ}}}), and
    the mean |ΔV| over the Hoffman–Young statistical ΔV (dv_stat_m_s).

    Each comparison is {"montecarlo", "predicted", "ratio", "bounds", "consistent"}: the bounds are where
    the ratio falls with probability `confidence` if the prediction is right — χ² bounds for a σ
    (sigma_ratio_bounds), 1 ± z s/(√n · predicted) for a mean. The χ² bounds assume Gaussian samples; |ΔV|
    is not Gaussian, so its σ and mean comparisons are indicative."""
    cov_events = event_records(covariance_summary)
    out: dict[str, Any] = {}
    for name, mc in block.get("events", {}).items():
        ce = cov_events.get(name)
        if ce is None:
            continue
        entry: dict[str, Any] = {}
        cb = ce.get("bplane")
        if isinstance(cb, Mapping):
            # like with like: the actual B-plane's dispersion is the control (delivery) covariance's,
            # the estimation error's is the knowledge covariance's (STEAP P_C, P_K)
            for mc_key, predicted in (("bplane", cb.get("control")), ("bplane_error", cb)):
                mb = mc.get(mc_key)
                if not isinstance(mb, Mapping) or not isinstance(predicted, Mapping):
                    continue
                for key in ("sigma_bdt_km", "sigma_bdr_km", "sigma_ltof_s", "sigma_c3_km2_s2"):
                    c = _sigma_comparison(mb.get(key), predicted.get(key), mb.get("n", 0), confidence)
                    if c is not None:
                        entry[f"{mc_key}.{key}"] = c
            # a simulated prediction at a crossing: the actual arrival at its own crossing and its
            # delivery error from the sample's nominal, against the knowledge covariance
            for bkey in ("bplane_actual", "bplane_delivery_error"):
                mb = mc.get(bkey)
                if not isinstance(mb, Mapping):
                    continue
                for key in ("sigma_bdt_km", "sigma_bdr_km", "sigma_ltof_s", "sigma_c3_km2_s2"):
                    c = _sigma_comparison(mb.get(key), cb.get(key), mb.get("n", 0), confidence)
                    if c is not None:
                        entry[f"{bkey}.{key}"] = c
        dv = mc.get("dv_m_s")
        if isinstance(dv, Mapping):
            c = _sigma_comparison(dv.get("sigma"), ce.get("sigma_dv_m_s"), dv.get("n", 0), confidence)
            if c is not None:
                entry["sigma_dv_m_s"] = c
            c = _mean_comparison(dv, _number(ce.get("dv_stat_m_s")), confidence)
            if c is not None:
                entry["dv_stat_m_s"] = c
        for group, stats in (mc.get("target_errors") or {}).items():
            predicted = ((ce.get("target_errors") or {}).get(group) or {}).get("sigma") or {}
            for q, s in (stats.get("sigma") or {}).items():
                c = _sigma_comparison(s, predicted.get(q), stats.get("n", 0), confidence)
                if c is not None:
                    entry[f"target_errors.{group}.{q}"] = c
        if entry:
            out[name] = entry
    probes = {}
    for name, stop in probe_stops(event_records(covariance_summary).values()).items():
        stats = (block.get("probes") or {}).get(name) or {}
        mc, predicted = stats.get("estimation_error") or {}, stop.get("covariance") or {}
        n = stats.get("n", 0)
        entry = {}
        for key in ("sigma_r_km", "sigma_v_km_s"):
            for i, (s, q) in enumerate(zip(mc.get(key) or [], predicted.get(key) or [], strict=False)):
                c = _sigma_comparison(s, q, n, confidence)
                if c is not None:
                    entry[f"estimation_error.{key}.{i}"] = c
        if entry:
            probes[name] = entry
    out_block: dict[str, Any] = {"confidence": confidence, "events": out}
    if probes:  # each probe's estimation-error σ at its stop over its knowledge σ of covariance mode
        out_block["probes"] = probes
    return out_block


def probe_stops(events: Iterable[Mapping[str, Any]]) -> dict[str, Mapping[str, Any]]:
    """The stop record of every released probe by its name (a main probe's `probe_stop`, each
    miniprobe's `stop`), from a run's events."""
    out: dict[str, Mapping[str, Any]] = {}
    for e in events:
        if isinstance(e.get("probe_stop"), Mapping):
            out[str(e["probe"])] = e["probe_stop"]
        for m in e.get("miniprobes") or []:
            out[str(m["probe"])] = m["stop"]
    return out


def _sigma_comparison(mc: Any, predicted: Any, n: int, confidence: float) -> dict[str, Any] | None:
    mc, predicted = _number(mc), _number(predicted)
    if mc is None or predicted is None or predicted <= 0 or n < 2:
        return None
    lo, hi = sigma_ratio_bounds(n, confidence)
    ratio = mc / predicted
    return {"montecarlo": mc, "predicted": predicted, "ratio": ratio, "bounds": [lo, hi],
            "consistent": lo <= ratio <= hi}


def _mean_comparison(stats: Mapping[str, Any], predicted: float | None,
                     confidence: float) -> dict[str, Any] | None:
    mean, s, n = _number(stats.get("mean")), _number(stats.get("sigma")), int(stats.get("n", 0))
    if mean is None or s is None or predicted is None or predicted <= 0 or n < 2:
        return None
    half = normal_ppf(0.5 + 0.5 * confidence) * s / (math.sqrt(n) * predicted)
    ratio = mean / predicted
    return {"montecarlo": mean, "predicted": predicted, "ratio": ratio, "bounds": [1 - half, 1 + half],
            "consistent": 1 - half <= ratio <= 1 + half}


# --- consistency of one simulated run -------------------------------------------------------------------


def normalised_squares(x: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """x_kᵀ C_k⁻¹ x_k per step: x (N,) with C (N,) for scalars, or x (N, m) with C (N, m, m) or (m, m)."""
    x = np.asarray(x, dtype=float)
    cov = np.asarray(cov, dtype=float)
    if x.ndim == 1:
        return x * x / cov
    if cov.ndim == 2:
        cov = np.broadcast_to(cov, (len(x), *cov.shape))
    return np.einsum("ki,ki->k", x, np.linalg.solve(cov, x[..., None])[..., 0])


def nis(innovations: np.ndarray, innovation_covariances: np.ndarray) -> np.ndarray:
    """Normalised innovation squared ν_kᵀ S_k⁻¹ ν_k (S = H P⁻ Hᵀ + R, the residual's predicted covariance)."""
    return normalised_squares(innovations, innovation_covariances)


def nees(errors: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """Normalised estimation-error squared δe_kᵀ P_k⁻¹ δe_k (δe = estimate − actual, STEAP (6.13))."""
    return normalised_squares(errors, covariances)


def chi2_consistency(values: Sequence[float] | np.ndarray, dof: int | Sequence[int] | np.ndarray,
                     confidence: float = 0.95) -> dict[str, Any]:
    """χ² consistency of per-step NIS or NEES values with `dof` degrees of freedom each (one number, or one
    per step). Time-averaged: the sum of N values ~ χ²(Σ dof), so the mean lies in
    [χ²_{α/2}(Σ dof)/N, χ²_{1-α/2}(Σ dof)/N] with probability `confidence`. Per step: each value against
    [χ²_{α/2}(dof_k), χ²_{1-α/2}(dof_k)]; a consistent filter has about `confidence` of its steps inside.
    Non-finite values (a singular covariance) count as steps outside."""
    q = np.asarray(values, dtype=float).ravel()
    k = np.broadcast_to(np.asarray(dof, dtype=int), q.shape)
    if not q.size:
        raise ValueError("χ² consistency needs at least one step")
    alpha = 1.0 - confidence
    finite = np.isfinite(q)
    n_finite = int(finite.sum())
    step_lo, step_hi = np.empty(q.shape), np.empty(q.shape)
    for d in np.unique(k):
        step_lo[k == d] = chi2_ppf(alpha / 2, int(d))
        step_hi[k == d] = chi2_ppf(1 - alpha / 2, int(d))
    inside = finite & (q >= step_lo) & (q <= step_hi)
    total_dof = int(k[finite].sum())
    constant = bool(np.all(k == k[0]))
    out: dict[str, Any] = {"steps": int(q.size), "non_finite": int(q.size - n_finite),
                           "confidence": confidence, "dof": int(k[0]) if constant else None,
                           "dof_total": total_dof, "mean": None, "mean_bounds": None,
                           "mean_consistent": False,
                           "step_bounds": [float(step_lo[0]), float(step_hi[0])] if constant else None,
                           "fraction_inside": float(inside.mean()), "outside": int(q.size - inside.sum())}
    if n_finite:
        mean = float(q[finite].mean())
        lo = chi2_ppf(alpha / 2, total_dof) / n_finite
        hi = chi2_ppf(1 - alpha / 2, total_dof) / n_finite
        out |= {"mean": mean, "mean_bounds": [lo, hi], "mean_consistent": bool(lo <= mean <= hi) and
                n_finite == q.size}
    return out


def nis_statistics(innovations: np.ndarray, innovation_covariances: np.ndarray,
                   confidence: float = 0.95) -> dict[str, Any]:
    """chi2_consistency of the NIS, with the measurement dimension as degrees of freedom."""
    x = np.asarray(innovations, dtype=float)
    return chi2_consistency(nis(x, innovation_covariances), 1 if x.ndim == 1 else x.shape[1], confidence)


def nees_statistics(errors: np.ndarray, covariances: np.ndarray, confidence: float = 0.95) -> dict[str, Any]:
    """chi2_consistency of the NEES, with the state dimension as degrees of freedom."""
    x = np.asarray(errors, dtype=float)
    return chi2_consistency(nees(x, covariances), 1 if x.ndim == 1 else x.shape[1], confidence)


def ensemble_consistency(values: np.ndarray, dof: int, confidence: float = 0.95) -> dict[str, Any]:
    """Across M Monte Carlo runs (values: M runs × N steps of NEES or NIS): the per-step average over the
    runs ~ χ²(M dof)/M, so each step's average lies in [χ²_{α/2}(M dof)/M, χ²_{1-α/2}(M dof)/M]."""
    q = np.asarray(values, dtype=float)
    m = q.shape[0]
    alpha = 1.0 - confidence
    lo, hi = chi2_ppf(alpha / 2, m * dof) / m, chi2_ppf(1 - alpha / 2, m * dof) / m
    average = q.mean(axis=0)
    inside = np.isfinite(average) & (average >= lo) & (average <= hi)
    return {"runs": int(m), "steps": int(q.shape[1]), "dof": dof, "confidence": confidence,
            "step_average": [float(a) if math.isfinite(a) else None for a in average], "bounds": [lo, hi],
            "fraction_inside": float(inside.mean())}


def residual_ratio_histogram(ratios: Sequence[float] | np.ndarray) -> dict[str, Any]:
    """STEAP §6.4: the residual ratios K_j = ε_j / σ_εj (6.15) counted in the intervals −∞, −5/2, −3/2,
    −1/2, 1/2, 3/2, 5/2, ∞ (each [lower, upper)), with the Gaussian percentages Φ(upper) − Φ(lower):
    38.29 % in the middle, 24.17, 6.06 and 0.62 % on each side (STEAP prints 38.3, 24.17, 6.06, 0.62)."""
    k = np.asarray(ratios, dtype=float).ravel()
    k = k[np.isfinite(k)]
    rows = []
    for label, lo, hi in zip(RATIO_LABELS, RATIO_EDGES[:-1], RATIO_EDGES[1:], strict=True):
        count = int(((k >= lo) & (k < hi)).sum())
        theoretical = 100.0 * ((normal_cdf(hi) if math.isfinite(hi) else 1.0)
                               - (normal_cdf(lo) if math.isfinite(lo) else 0.0))
        rows.append({"interval": label, "lower": lo if math.isfinite(lo) else None,
                     "upper": hi if math.isfinite(hi) else None, "count": count,
                     "percent": 100.0 * count / k.size if k.size else None,
                     "theoretical_percent": theoretical})
    return {"n": int(k.size), "rows": rows}


def divergence(ratios: Sequence[float] | np.ndarray, et: Sequence[float] | np.ndarray | None = None,
               limit: float = 3.0, run: int = 3) -> dict[str, Any]:
    """The divergence flag of a filter from its time-ordered residual ratios K_j (STEAP §6.4, (6.16)).

    Rule: the filter diverges when `run` (default 3) consecutive residual ratios have |K| > `limit`
    (default 3); divergence starts at the first of them. A consistent filter gives |K| > 3 with probability
    0.27 % per residual, so three in a row by chance have probability about 2·10⁻⁸, while a diverging
    filter, as in STEAP's example K_201…209 = −2.4, −3.7, −4.4, …, −7.8, flags at K_202. A non-finite
    ratio counts as beyond the limit."""
    k = np.asarray(ratios, dtype=float).ravel()
    beyond = ~(np.abs(k) <= limit)
    start, length = None, 0
    for i, b in enumerate(beyond):
        length = length + 1 if b else 0
        if length == run:
            start = i - run + 1
            break
    finite = k[np.isfinite(k)]
    return {"diverged": start is not None, "start_index": start,
            "start_et": float(np.asarray(et, dtype=float)[start]) if start is not None and et is not None
            else None, "limit": limit, "run": run,
            "rule": f"{run} consecutive residual ratios with |K| > {limit:g}",
            "max_abs_ratio": float(np.abs(finite).max()) if finite.size else None}
