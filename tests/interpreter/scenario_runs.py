"""Running a scenario text in-process for the interpreter's tests: checked first (no error
diagnostics allowed), then run in the given mode; by default the run must end "ok"."""

from __future__ import annotations

from mis.interpreter.execute import run
from mis.interpreter.session import check_text


def run_text(source: str, mode: str = "nominal", seed: int = 0, ok: bool = True):
    checked = check_text(source)
    assert [d.message for d in checked.diagnostics if d.severity == "error"] == []
    result = run(checked.loaded.scenario, mode, None, [], seed=seed)
    if ok:
        assert result.status == "ok", result.failure
    return result
