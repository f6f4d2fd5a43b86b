"""The one registry of event kinds: each declares its model class, its handler and the run modes
it runs in. The model's `Event` union, the runner's handler table and the mode refusals are
derived from it; the grammar's EVENT_KIND keywords are checked against it
(tests/interpreter/test_event_kinds.py).

An event kind is one model class with `@event_kind(handler=..., modes=...)` and one handler
function `(ctx, node) -> dict` (interpreter/run/handlers/); a kind a user writes is also a keyword
of EVENT_KIND in grammar/mis.lark. Kinds that only handlers create (`burn`) say `written=False`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from typing import Any

MODES = ("nominal", "covariance", "simulate", "montecarlo", "od")
STATISTICAL = ("covariance", "simulate", "montecarlo")  # the modes with a covariance


@dataclass(frozen=True)
class EventKind:
    name: str
    model: type
    handler: str  # "module:function", imported when a run needs it
    modes: tuple[str, ...] = MODES
    written: bool = True  # a keyword of the language; False: created by handlers only
    skipped: str = "does not run in {mode} mode (it runs in {modes} mode)"  # why, in the other modes

    def load(self) -> Callable[..., dict[str, Any]]:
        module, _, fn = self.handler.partition(":")
        return getattr(import_module(module), fn)


EVENT_KINDS: dict[str, EventKind] = {}


def event_kind(handler: str, modes: tuple[str, ...] = MODES, written: bool = True, skipped: str | None = None,
               ) -> Callable[[type], type]:
    """Register the decorated model class as the event kind its `kind` field names: it runs in
    `modes` and is skipped in the others, with `skipped` as the reason ({mode}, {modes})."""
    for m in modes:
        if m not in MODES:
            raise ValueError(f"unknown run mode {m!r}")

    def register(cls: type) -> type:
        name = cls.model_fields["kind"].default
        EVENT_KINDS[name] = EventKind(name, cls, handler, tuple(modes), written,
                                      skipped or EventKind.skipped)
        return cls

    return register


def written() -> tuple[EventKind, ...]:
    """The kinds a scenario may write, in declaration order."""
    return tuple(k for k in EVENT_KINDS.values() if k.written)
