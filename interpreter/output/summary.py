"""The summary recorder: DIR/summary.json (the output contract, docs/output.md)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from mis.interpreter.output.recorder import QuietRecorder
from mis.interpreter.output import files


def _clean(value: Any) -> Any:
    """JSON-safe: NaN and infinities become null (the contract never carries NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


class SummaryRecorder(QuietRecorder):
    def __init__(self, path: Path):
        self.path = path

    def measurement(self, site: str, record: dict[str, Any]) -> None:
        self.measurements = getattr(self, "measurements", 0) + 1

    def finish(self, result: Any) -> None:
        summary = {
            "scenario": result.scenario,
            "mode": result.mode,
            "status": result.status,
            "events": result.events,
            "final": result.final,
        }
        if result.failure is not None:
            summary["failure"] = result.failure
        if getattr(result, "warnings", None):
            summary["warnings"] = result.warnings
        if result.navigation is not None:
            summary["navigation"] = result.navigation
        if getattr(result, "simulation", None) is not None:
            summary["simulation"] = result.simulation
        if getattr(result, "od", None) is not None:
            summary["od"] = result.od
        if getattr(result, "montecarlo", None) is not None:
            summary["montecarlo"] = result.montecarlo
        if getattr(result, "consistency", None) is not None:
            summary["consistency"] = result.consistency
        if getattr(result, "scan", None) is not None:
            summary["scan"] = result.scan
        files.write_text(self.path, json.dumps(_clean(summary), indent=2) + "\n")  # replaces the "running" marker
