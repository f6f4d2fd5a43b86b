"""Event handlers: one function per event kind, reading and writing the run's state.

A handler gets the run context and the graph node, changes the vehicle's state where the
event does, and returns the event's results (the fields of its `/event` record and of its
entry in summary.json). Kinds without a handler are refused before a run starts
(runner.unsupported), naming the kind.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mis.interpreter.run.context import RunContext
from mis.interpreter.frontend.graph import Node
from mis.interpreter.run.handlers import basic, burns, guidance, orbits, probes, targeting

Handler = Callable[[RunContext, Node], dict[str, Any]]

HANDLERS: dict[str, Handler] = {
    "initial": basic.handle_initial,
    "maneuver": basic.handle_maneuver,
    "predict": basic.handle_predict,
    "eigen": basic.handle_eigen,
    "quasi_linear": basic.handle_quasi_linear,
    "terminate": basic.handle_terminate,
    "targeting": targeting.handle_targeting,
    "midcourse": guidance.handle_midcourse,
    "burn": burns.handle_burn,
    "insertion": orbits.handle_insertion,
    "trim": orbits.handle_trim,
    "probe_release": probes.handle_probe_release,
}
