"""Event handlers: one function per event kind, reading and writing the run's state.

A handler gets the run context and the graph node, changes the vehicle's state where the
event does, and returns the event's results (the fields of its `/event` record and of its
entry in summary.json). Which function handles which kind, and in which modes, is the event
kind's declaration (interpreter/frontend/model/kinds.py); `HANDLERS` is derived from it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mis.interpreter.frontend.graph import Node
from mis.interpreter.frontend.model.kinds import EVENT_KINDS
from mis.interpreter.run.context import RunContext
from mis.interpreter.run.handlers import burns  # noqa: F401  (registers the `burn` kind)

Handler = Callable[[RunContext, Node], dict[str, Any]]

HANDLERS: dict[str, Handler] = {name: kind.load() for name, kind in EVENT_KINDS.items()}
