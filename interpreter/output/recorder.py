"""The base of the recorders: every record of the runner's Recorder protocol
(interpreter/run/runner.py) received and dropped, so that a recorder defines only the records
it keeps."""

from __future__ import annotations

from typing import Any


class QuietRecorder:
    """Keeps nothing; a subclass overrides the records it wants."""

    def state(self, vehicle: str, et: float, x: Any) -> None:
        pass

    def event(self, record: dict[str, Any]) -> None:
        pass

    def covariance(self, vehicle: str, record: dict[str, Any]) -> None:
        pass

    def measurement(self, site: str, record: dict[str, Any]) -> None:
        pass

    def residual(self, site: str, record: dict[str, Any]) -> None:
        pass

    def verification(self, event: str, record: dict[str, Any]) -> None:
        pass

    def finish(self, result: Any) -> None:
        pass
