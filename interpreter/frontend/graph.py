"""The event graph: one node per event, with its time reference resolved as far as the text
allows, the dependencies between events, and the static checks that run before anything is
propagated (unknown references, cycles, impossible orders).

A node's time is `root + offset`, where the root is T0, an epoch, or a geometric event
(periapsis(Moon), ...) that only the run can locate; chains through other events
(`after mc1 + 2 h`) are folded into the offset, and each node keeps its `anchors`, the events of
that chain with its offset from each. Nodes whose root is geometric are *dynamic*. An offset
from an event counts from the epoch at which that event happened: when an anchor executes, the
node is pinned to its epoch (`EventGraph.pin`), so a maneuver at the anchor's geometric root
(insertion loi at periapsis(Moon)) does not send `loi + 1 d` to the periapsis of the new orbit.
Handlers that create events (an insertion decision scheduling its execution, a probe
release) add nodes to the graph during the run (`EventGraph.add`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib.util import find_spec

from mis.grammar.diagnostics import Diagnostic, Span
from mis.interpreter.frontend.model.scenario import EventBase, Scenario
from mis.interpreter.frontend.model.types import TimeSpec
from mis.stdlib.bodies import EPHEMERIDES

T0_ROOT = ("T0",)


@dataclass
class Node:
    name: str
    kind: str
    event: EventBase
    order: int  # position in the file: ties at one epoch go in file order
    depends_on: str | None = None  # the event this one's time is counted from
    root: tuple = T0_ROOT  # ('T0',) | ('epoch', et) | ('geometric', kind, body, parameter, count): root_of
    offset: float = 0.0  # seconds from the root
    after: set[str] = field(default_factory=set)  # events that must precede at equal epochs
    et: float | None = None  # the resolved epoch (static nodes: before the run)
    executed: bool = False  # set by the runner; an executed node's epoch is final
    # the events this node's time is counted from, nearest first, with its offset from each
    anchors: tuple[tuple[str, float], ...] = ()

    @property
    def dynamic(self) -> bool:
        return self.root[0] == "geometric"


def root_of(t: TimeSpec) -> tuple:
    """The root of a geometric time or a condition, as the runner locates it: ('geometric', kind, body,
    parameter, count), the parameter being impact's altitude (km) or, for kind 'when', the
    condition (quantity, op, value), count the occurrence counted from the initial state."""
    if t.base == "condition" and t.condition is not None:
        c = t.condition
        return ("geometric", "when", c.body, (c.quantity, c.op, c.value), 1)
    return ("geometric", t.geometric, t.body, t.altitude, t.count)


def describe_root(root: tuple) -> str:
    """A geometric root as it is written: `apoapsis(Earth, 3)`, `when altitude(Moon) < 120 km`."""
    _, kind, body, parameter, count = root
    if kind == "when":
        quantity, op, value = parameter
        return TimeSpec(base="condition", condition={"quantity": quantity, "body": body, "op": op,
                                                     "value": value}).describe()
    return TimeSpec(base="geometric", geometric=kind, body=body, altitude=parameter, count=count).describe()


@dataclass
class EventGraph:
    t0: float
    nodes: dict[str, Node]
    diagnostics: list[Diagnostic]

    def static_order(self) -> list[Node]:
        """The nodes with known epochs, in run order."""
        return sorted((n for n in self.nodes.values() if n.et is not None), key=self._key)

    def _key(self, n: Node) -> tuple:
        return (n.et, self._depth(n), n.order)

    def _depth(self, n: Node, seen: frozenset = frozenset()) -> int:
        """Ordering depth at equal epochs: after X puts a node behind X."""
        deps = [self.nodes[a] for a in n.after if a in self.nodes and a not in seen]
        return 1 + max((self._depth(d, seen | {n.name}) for d in deps), default=-1)

    def static_time(self, t: TimeSpec) -> float | None:
        """The epoch of a time known before the run (T0, an epoch, an event whose epoch is known),
        or None for a time only the trajectory can tell."""
        if t.base == "T0":
            return self.t0 + t.offset
        if t.base == "epoch" and t.epoch is not None:
            return t.epoch.et + t.offset
        node = self.nodes.get(t.event) if t.base == "event" else None
        if node is not None and node.et is not None:
            return node.et + t.offset
        return None

    def geometric_roots(self) -> set[tuple]:
        return {n.root for n in self.nodes.values() if n.dynamic and n.et is None}

    def resolve(self, root: tuple, et: float) -> list[Node]:
        """Fix the epoch of every node whose root is `root` (a geometric event just located)."""
        out = []
        for n in self.nodes.values():
            if n.root == root and n.et is None and not n.executed:
                n.et = et + n.offset
                out.append(n)
        return out

    def unresolve(self, root: tuple) -> None:
        """Forget the epochs of the nodes of `root` not yet executed (the trajectory changed)."""
        for n in self.nodes.values():
            if n.root == root and not n.executed:
                n.et = None

    def pin(self, name: str, et: float) -> list[Node]:
        """Event `name` happened at `et`: every node not yet executed whose time counts from it
        gets the static root ('epoch', et) and its offset from `name` (the nearer anchors stay)."""
        out = []
        for n in self.nodes.values():
            k = next((i for i, (a, _) in enumerate(n.anchors) if a == name), None)
            if k is None or n.executed:
                continue
            n.root, n.offset, n.anchors = ("epoch", et), n.anchors[k][1], n.anchors[:k]
            n.et = et + n.offset
            out.append(n)
        return out

    def add(self, node: Node) -> None:
        """A node created during the run (e.g. an insertion's execution)."""
        node.order = len(self.nodes)
        self.nodes[node.name] = node


def build(s: Scenario, t0: float, initial_epochs: dict[str, float] | None = None) -> EventGraph:
    """The graph of a validated scenario; its diagnostics say what cannot be run.
    `initial_epochs`: epochs of initial states solved before the run (a zero iterate's injection)."""
    nodes: dict[str, Node] = {}
    first = next((e.name for e in s.events if e.kind == "initial"), None)
    for i, e in enumerate(s.events):
        if e.name in nodes:
            continue  # a duplicate name: reported by the name checks
        time = e.time or TimeSpec(base="T0")
        if e.time is None and e.kind != "initial" and first is not None:  # a general targeting block:
            time = TimeSpec(relation="after", base="event", event=first)  # reported right after the start
        if initial_epochs and e.name in initial_epochs:
            time = TimeSpec(base="T0", offset=initial_epochs[e.name] - t0)
        node = Node(e.name, e.kind, e, i)
        if time.base == "event":
            node.depends_on = time.event
        elif time.base == "epoch" and time.epoch is not None:
            node.root = ("epoch", time.epoch.et)
        elif time.base in ("geometric", "condition"):
            node.root = root_of(time)
        if time.relation == "after" and time.base == "event":
            node.after.add(time.event)
        node.offset = time.offset
        nodes[e.name] = node
    diags: list[Diagnostic] = []
    _fold_chains(nodes, diags)
    for n in nodes.values():
        if n.root == T0_ROOT:
            n.et = t0 + n.offset
        elif n.root[0] == "epoch":
            n.et = n.root[1] + n.offset
    graph = EventGraph(t0, nodes, diags)
    _check_ephemeris(s, diags)
    _check_order(graph, s, diags)
    return graph


def _check_ephemeris(s: Scenario, diags: list[Diagnostic]) -> None:
    """The chosen ephemeris's kernel package must be installed (DE440 is an optional extra)."""
    info = EPHEMERIDES[s.mission.ephemeris]
    if info.install and find_spec(info.module) is None:
        diags.append(Diagnostic(
            f"ephemeris {info.name} needs the package {info.module.replace('_', '-')}, which is not installed",
            s.mission.span_of("ephemeris") or s.mission.span_of(), code="ephemeris-missing",
            hints=(f"from a checkout of mis: {info.install} (the kernel is {info.title}, 114 MB); "
                   f"or use `ephemeris de421`, shipped with mis ({EPHEMERIDES['de421'].first[:4]}-"
                   f"{EPHEMERIDES['de421'].last[:4]})",)))


def _fold_chains(nodes: dict[str, Node], diags: list[Diagnostic]) -> None:
    """Replace `event + offset` references by their roots; report cycles and unknown events."""
    folded: dict[str, tuple[tuple, float, tuple]] = {}
    for n in nodes.values():
        chain = [n.name]
        anchors: list[tuple[str, float]] = []
        cur, offset, root = n, n.offset, n.root
        while cur.depends_on is not None:
            dep = nodes.get(cur.depends_on)
            if dep is None:
                root = ("unknown",)  # an unknown name: reported by the name checks
                break
            if dep.name in chain:
                cycle = " -> ".join(chain[chain.index(dep.name):] + [dep.name])
                if dep.name == n.name:
                    diags.append(Diagnostic(f"the times of these events refer to each other in a cycle: {cycle}",
                                            n.event.span_of("time"), code="cycle"))
                root = ("cycle",)
                break
            chain.append(dep.name)
            anchors.append((dep.name, offset))
            offset += dep.offset
            cur, root = dep, dep.root
        bad = root[0] in ("unknown", "cycle")
        folded[n.name] = (root, 0.0 if bad else offset, () if bad else tuple(anchors))
        n.after.update(chain[1:2])
    for name, (root, offset, anchors) in folded.items():
        nodes[name].root, nodes[name].offset, nodes[name].anchors = root, offset, anchors


def _check_order(graph: EventGraph, s: Scenario, diags: list[Diagnostic]) -> None:
    nodes = graph.nodes
    initials = [n for n in nodes.values() if n.kind == "initial"]
    if not initials:
        diags.append(Diagnostic("there is no 'initial' event: the run needs an initial state",
                                s.mission.span_of() or Span(1, 1, 1, 1), code="no-initial"))
        return
    start = min((n.et for n in initials if n.et is not None), default=None)
    terminates = [n for n in nodes.values() if n.kind == "terminate"]
    end = min((n.et for n in terminates if n.et is not None), default=None)
    ephemeris = EPHEMERIDES[s.mission.ephemeris]
    lo, hi = ephemeris.span_et
    for n in nodes.values():
        if n.root in (("unknown",), ("cycle",)):
            continue
        if n.et is not None and not (lo <= n.et <= hi):
            diags.append(Diagnostic(
                f"{n.kind} '{n.name}' falls outside the {ephemeris.title} ephemeris "
                f"({ephemeris.first} to {ephemeris.last})"
                + ("; `ephemeris de440` covers 1549-12-31 to 2650-01-25" if ephemeris.name == "de421"
                   and EPHEMERIDES["de440"].span_et[0] <= n.et <= EPHEMERIDES["de440"].span_et[1] else ""),
                n.event.span_of("time") or n.event.span_of(), code="ephemeris-span"))
            continue
        if n.kind == "initial" and n.dynamic:
            diags.append(Diagnostic("an initial state cannot be at a geometric event", n.event.span_of("time"),
                                    code="order"))
        if n.et is None or n.kind == "initial":
            continue
        if start is not None and n.et < start:
            diags.append(Diagnostic(
                f"{n.kind} '{n.name}' is scheduled {(start - n.et) / 3600:.4g} h before the initial state",
                n.event.span_of("time"), code="order"))
        elif end is not None and n.et > end and n.kind != "terminate":
            diags.append(Diagnostic(
                f"{n.kind} '{n.name}' comes after the termination ({(n.et - end) / 3600:.4g} h later) and never runs",
                n.event.span_of("time"), severity="warning", code="order"))
