"""A recorder that shows the run's progress in simulated time (rich), on a terminal only."""

from __future__ import annotations

import sys
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from mis.interpreter.frontend.model.scenario import Scenario
from mis.interpreter.output.recorder import QuietRecorder
from mis.stdlib.timescales import et_to_iso


class ProgressRecorder(QuietRecorder):
    def __init__(self, scenario: Scenario):
        self.console = Console(stderr=True)
        self.enabled = sys.stderr.isatty()
        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[utc]}"),
            TimeElapsedColumn(), console=self.console, transient=True, disable=not self.enabled,
        )
        self.task = self.progress.add_task(scenario.mission.title, total=None, utc="")

    def __enter__(self) -> ProgressRecorder:
        self.progress.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.progress.stop()

    def state(self, vehicle: str, et: float, x: Any) -> None:
        if self.enabled:
            self.progress.update(self.task, utc=et_to_iso(et, 0))

    def event(self, record: dict[str, Any]) -> None:
        if self.enabled:
            self.progress.update(self.task, description=f"{record['kind']} {record['name']}")
