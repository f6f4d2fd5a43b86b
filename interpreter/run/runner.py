"""The runner: walks the event graph in time order, propagating the vehicles between events
and handing each event to its handler. It emits records (states, events) to recorders and
never formats output itself.

Geometric times (periapsis(Moon), soi_entry(Moon) - 1 h, ...) are resolved when propagation
locates them. A resolution is final once the trajectory passes it; an event that changes the
trajectory before that point (a maneuver) sends the geometric event to be located again.
A numerical failure (a propagation guard, an epoch outside the ephemeris, a handler that
cannot complete) ends the run with status "failed", the event and the epoch where it
happened; it is a result, not a crash.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from mis.interpreter.run.context import Failure, RunContext, Vehicle, vehicle_elements
from mis.grammar.diagnostics import Diagnostic
from mis.interpreter.navigation.generalized import refusals
from mis.interpreter.navigation.od import refusals as od_refusals
from mis.interpreter.frontend.graph import EventGraph, Node, describe_root
from mis.interpreter.frontend.model.kinds import EVENT_KINDS, MODES, STATISTICAL
from mis.interpreter.run import constraints, verification
from mis.interpreter.run.handlers import HANDLERS
from mis.interpreter.frontend.model.scenario import Scenario
from mis.interpreter.navigation.covariance import NavigationError
from mis.stdlib.ephemeris import EphemerisRangeError
from mis.stdlib.propagators.base import Arc, EventHit, EventSpec, PropagationError
from mis.stdlib.timescales import et_to_iso

EPOCH_TOL = 1e-6  # s: events closer than this are at one epoch
DEDUPE = 1e-3  # s: occurrences of one geometric event closer than this are one (a re-located one)
CROSSING_DIRECTION = {"<": -1, "<=": -1, ">": +1, ">=": +1, "==": 0}  # of a condition's quantity
CHUNK = 5 * 86400.0  # s: propagation toward an unresolved geometric event goes in chunks


class Recorder(Protocol):
    def state(self, vehicle: str, et: float, x: np.ndarray) -> None: ...

    def event(self, record: dict[str, Any]) -> None: ...

    def covariance(self, vehicle: str, record: dict[str, Any]) -> None: ...

    def measurement(self, site: str, record: dict[str, Any]) -> None: ...

    def residual(self, site: str, record: dict[str, Any]) -> None: ...

    def finish(self, result: RunResult) -> None: ...


@dataclass
class RunResult:
    scenario: str
    mode: str
    status: str  # 'ok' | 'failed' | 'diverged' (simulate: the run ended, but its filter diverged)
    events: list[dict[str, Any]] = field(default_factory=list)
    final: dict[str, Any] = field(default_factory=dict)
    failure: dict[str, Any] | None = None
    navigation: dict[str, Any] | None = None  # covariance mode: the measurements processed
    simulation: dict[str, Any] | None = None  # simulate mode: the sample's consistency and errors
    od: dict[str, Any] | None = None  # od mode: the estimate from the tracking data
    montecarlo: dict[str, Any] | None = None  # montecarlo mode: the statistics of the samples
    warnings: list[dict[str, Any]] = field(default_factory=list)  # {"message", "et", "utc"}: results to heed
    consistency: dict[str, Any] | None = None  # consistency mode: covariance mode against the samples
    scan: dict[str, Any] | None = None  # scan mode: the points of a scan (interpreter/montecarlo/scan.py)


def unsupported(s: Scenario, mode: str) -> list[Diagnostic]:
    """Event kinds and modes this version cannot run yet, as positioned diagnostics."""
    out = []
    if mode not in MODES:
        out.append(Diagnostic(f"run mode '{mode}' is not available yet; this version runs "
                              + " and ".join(f"'{m}'" for m in MODES), s.mission.span_of("mode"), code="unsupported"))
    if mode in STATISTICAL:
        for e in s.events:
            if e.kind == "initial" and e.covariance is None:
                out.append(Diagnostic(f"{mode} mode needs the initial covariance of '{e.name}' "
                                      "(covariance diag(...))", e.span_of(), code="unsupported"))
    out.extend(refusals(s, mode))
    out.extend(od_refusals(s, mode))
    return out


def skipped_events(s: Scenario, mode: str) -> dict[str, str]:
    """The events a run in `mode` passes over, with the reason: every mode runs every valid
    scenario, and says up front (skip_warnings) what it leaves out. An event kind runs in the modes
    its declaration names (interpreter/frontend/model/kinds.py) and is skipped in the others."""
    out = {}
    for e in s.events:
        kind = EVENT_KINDS[e.kind]
        if mode not in kind.modes:
            out[e.name] = f"{e.kind} '{e.name}' " + kind.skipped.format(mode=mode, modes=" or ".join(kind.modes))
    return out


def skip_warnings(s: Scenario, mode: str) -> list[Diagnostic]:
    """skipped_events as positioned warnings, for the CLI to print before the run."""
    events = {e.name: e for e in s.events}
    return [Diagnostic(f"skipped in {mode} mode: {why}", events[name].span_of(), severity="warning", code="skipped")
            for name, why in skipped_events(s, mode).items()]


class Runner:
    def __init__(self, ctx: RunContext, graph: EventGraph, recorders: Sequence[Recorder]):
        self.ctx = ctx
        self.graph = graph
        self.skip = skipped_events(ctx.scenario, ctx.mode)
        self.recorders = list(recorders)
        self.done: set[str] = ctx.done
        ctx.emit = self._emit_state
        ctx.recorders = self.recorders
        self.result = RunResult(ctx.scenario.mission.title, ctx.mode, "ok")

    # -- records
    def _emit_states(self, v: Vehicle, arc: Arc, t_end: float) -> None:
        if not self.recorders:  # a Monte Carlo sample: nothing to evaluate the arc for
            return
        step = self.ctx.scenario.output.state_step
        span = t_end - arc.t0
        n = max(1, int(np.ceil(abs(span) / step)))
        for k in range(1, n + 1):
            t = arc.t0 + span * k / n
            x = arc.state(t)
            for r in self.recorders:
                r.state(v.name, t, self.ctx.to_output(x, t))

    def _emit_state(self, vehicle: str, et: float, x: np.ndarray) -> None:
        for r in self.recorders:
            r.state(vehicle, et, self.ctx.to_output(x, et))

    def _emit_event(self, record: dict[str, Any]) -> None:
        self.result.events.append(record)
        for r in self.recorders:
            r.event(record)

    # -- the walk
    def run(self) -> RunResult:
        try:
            self._walk()
            self._unmet()
        except (PropagationError, EphemerisRangeError, Failure) as e:
            et = getattr(e, "et", None)
            event = getattr(e, "event", None) or "propagation"
            if getattr(e, "record", None) is not None and event in self.graph.nodes:  # its report stays
                node = self.graph.nodes[event]
                self._emit_event({"name": event, "kind": node.kind, "et": et,
                                  "utc": et_to_iso(et) if et is not None else None, **e.record})
            self.result.status = "failed"
            self.result.failure = {"event": event, "et": et, "utc": et_to_iso(et) if et is not None else None,
                                   "message": str(e)}
        self._finish()
        return self.result

    def _walk(self) -> None:
        for node in sorted((n for n in self.graph.nodes.values() if n.kind == "initial"), key=lambda n: n.order):
            self._execute([node])
        while True:
            pending = [n for n in self.graph.static_order() if n.name not in self.done]
            roots = self.graph.geometric_roots()
            if not pending and not roots:
                return
            if self._terminated():
                return
            self._advance(pending[0] if pending else None, roots)

    def _advance(self, next_static: Node | None, roots: set[tuple]) -> None:
        """Propagate to the next stop — a static event, a planned measurement (covariance mode),
        or an event resolved on the way — and run what is due there.

        When an unresolved geometric event has an event before it (`soi_entry(Moon) - 1 h`), the
        propagation looks ahead in chunks without moving the vehicle until it finds the
        geometric event, then moves the vehicle only as far as the earliest event due."""
        v, nav = self.ctx.vehicle, self.ctx.strategy.nav  # its measurement plan
        limit = self.ctx.t_start + self.ctx.scenario.mission.max_duration
        target = next_static.et if next_static is not None else min(v.et + CHUNK, limit)
        if next_static is not None and next_static.et < v.et - EPOCH_TOL:
            raise Failure(f"{next_static.kind} '{next_static.name}' falls before the vehicle's epoch",
                          next_static.et, next_static.name)
        measurement = nav.due(target) if nav is not None else None
        if measurement is not None and measurement < v.et - EPOCH_TOL:  # never propagate backwards
            raise Failure(f"internal error: the measurement at {et_to_iso(measurement)} was passed by the vehicle "
                          f"at {et_to_iso(v.et)}", v.et, "propagation")
        stop = measurement if measurement is not None else target
        lookback = any(n.dynamic and n.et is None and n.offset < 0 and n.name not in self.done
                       for n in self.graph.nodes.values())
        tracked = self._tracked()
        specs = list(dict.fromkeys(self._spec(root) for root in tracked))
        arcs: list[Arc] = []
        t, x = v.et, v.x
        while True:
            arc = self.ctx.propagator.propagate(t, x, stop, stm=self.ctx.strategy.linearized, events=specs)
            arcs.append(arc)
            t_next = self._resolved(arcs, v.et)
            if next_static is not None or measurement is not None:
                t_next = arc.t1 if t_next is None else min(t_next, arc.t1)
            stuck = arc.stopped_by is not None and arc.t1 < stop - EPOCH_TOL
            if t_next is not None or stuck or not lookback or stop >= limit - EPOCH_TOL:
                break
            t, x, stop = arc.t1, arc.x1, min(arc.t1 + CHUNK, limit)
        hit = arcs[-1].stopped_by
        impact = hit is not None and hit.spec.kind == "impact" and not any(self._matches(r, hit) for r in roots)
        if impact and (t_next is None or t_next >= arcs[-1].t1 - EPOCH_TOL):  # nothing to do before the impact
            for a in arcs:
                self._emit_states(v, a, a.t1)
            self._count(tracked, arcs, v.et, arcs[-1].t1)
            v.et, v.x = arcs[-1].t1, arcs[-1].x1
            raise Failure(f"impact on {hit.spec.body} at {et_to_iso(hit.et)}", hit.et, "propagation")
        if t_next is None:  # nothing due in this chunk
            if arcs[-1].t1 >= limit - EPOCH_TOL and next_static is None:
                missing = ", ".join(describe_root(r) for r in sorted(roots, key=str))
                raise Failure(f"{missing} not met by {et_to_iso(arcs[-1].t1)}, the end of the mission's "
                              f"max_duration ({self.ctx.scenario.mission.max_duration / 86400:g} d)", arcs[-1].t1,
                              "propagation")
            t_next = arcs[-1].t1
        t_next = max(t_next, v.et)
        if nav is not None and len(arcs) > 1:  # a look-ahead crossed planned measurements: stop at the first
            first = nav.due(t_next)
            if first is not None and first < t_next - EPOCH_TOL:
                t_next = measurement = max(first, v.et)
        self._count(tracked, arcs, v.et, t_next)
        for a in arcs:  # move along the arcs up to t_next
            if a.t0 >= t_next - EPOCH_TOL and a is not arcs[0]:
                break
            end = min(t_next, a.t1)
            self._emit_states(v, a, end)
            self._move(v, a, end)
        if nav is not None and measurement is not None and abs(t_next - measurement) <= EPOCH_TOL:
            self._measure(t_next)
        while True:  # events a handler schedules at this same epoch run in this pass too
            due = [n for n in self.graph.nodes.values()
                   if n.et is not None and n.name not in self.done and abs(n.et - t_next) <= EPOCH_TOL]
            if not due or self._terminated():
                return
            self._execute(sorted(due, key=self.graph._key))

    def _spec(self, root: tuple) -> EventSpec:
        """The propagator's event for a geometric root (graph.root_of): a node crossing either way for
        ascending_node/descending_node (filtered in `_matches`), a crossing of a quantity for 'when'."""
        _, kind, body, parameter, _ = root
        if kind == "when":
            quantity, op, value = parameter
            return EventSpec("when", body, value=value, quantity=quantity, direction=CROSSING_DIRECTION[op])
        if kind in ("ascending_node", "descending_node"):
            return EventSpec("node", body)
        value = self.ctx.env.radius(body) + parameter if parameter is not None else None
        return EventSpec(kind, body, terminal=kind == "impact", value=value)

    def _matches(self, root: tuple, hit: EventHit) -> bool:
        if hit.spec != self._spec(root):
            return False
        if root[1] in ("ascending_node", "descending_node"):  # the body-relative z velocity's sign
            vz = hit.state[5] - self.ctx.env.state(root[2], self.ctx.propagator.center, hit.et)[5] \
                if root[2] != self.ctx.propagator.center else hit.state[5]
            return (vz > 0.0) == (root[1] == "ascending_node")
        return True

    def _passed(self, root: tuple) -> float | None:
        """The epoch of the root's occurrence if the vehicle has passed it, else None."""
        seen = self.ctx.occurrences.get(root[1:4], [])
        return seen[root[4] - 1] if len(seen) >= root[4] else None

    def _tracked(self) -> list[tuple]:
        """The roots whose occurrences the propagation looks for: those of events not yet run whose
        occurrence the vehicle has not passed (each occurrence on the way is counted)."""
        return sorted({n.root for n in self.graph.nodes.values()
                       if n.dynamic and not n.executed and self._passed(n.root) is None}, key=str)

    def _hits(self, root: tuple, arcs: Sequence[Arc], after: float, until: float = math.inf) -> list[float]:
        """The epochs of the root's occurrences on the arcs in (after, until], one per DEDUPE."""
        seen = self.ctx.occurrences.get(root[1:4], [])
        last = max(after, seen[-1] + DEDUPE if seen else -math.inf)
        out: list[float] = []
        for a in arcs:
            for h in a.events:
                if last < h.et <= until + EPOCH_TOL and (not out or h.et - out[-1] > DEDUPE) \
                        and self._matches(root, h):
                    out.append(h.et)
        return out

    def _count(self, roots: Sequence[tuple], arcs: Sequence[Arc], start: float, end: float) -> None:
        """Record the occurrences the vehicle passed moving from `start` to `end` along the arcs."""
        for key, root in {r[1:4]: r for r in roots}.items():
            self.ctx.occurrences.setdefault(key, []).extend(self._hits(root, arcs, start, end))

    def _resolved(self, arcs: Sequence[Arc], now: float) -> float | None:
        """Resolve the geometric roots whose occurrence the arcs reach (the n-th counted along the
        trajectory as flown); the earliest epoch now due on them."""
        t_next = None
        for root in sorted(self.graph.geometric_roots(), key=str):
            seen = len(self.ctx.occurrences.get(root[1:4], []))
            ahead = self._hits(root, arcs, now - EPOCH_TOL)
            if seen + len(ahead) < root[4]:
                continue
            et = self._passed(root) if seen >= root[4] else ahead[root[4] - seen - 1]
            for n in self.graph.resolve(root, et):
                if n.et < now - EPOCH_TOL:
                    raise Failure(f"{n.kind} '{n.name}' resolves to {et_to_iso(n.et)}, before the "
                                  f"vehicle's epoch {et_to_iso(now)}", n.et, n.name)
                if n.et <= arcs[-1].t1 + EPOCH_TOL and (t_next is None or n.et < t_next):
                    t_next = n.et
        return t_next

    def _unmet(self) -> None:
        """Events at a geometric time or a condition that the run ended before: warnings saying which
        condition was not met by when."""
        v = self.ctx.vehicle
        for n in self.graph.nodes.values():
            if n.dynamic and n.name not in self.done:
                self.result.warnings.append({
                    "message": f"{n.kind} '{n.name}' did not happen: {describe_root(n.root)} was not met by "
                               f"{et_to_iso(v.et)}, the end of the run", "et": v.et, "utc": et_to_iso(v.et),
                    "code": "not-met"})

    def _terminated(self) -> bool:
        return any(self.graph.nodes[n].kind == "terminate" for n in self.done if n in self.graph.nodes)

    def _move(self, v: Vehicle, arc: Arc, t: float) -> None:
        """The vehicle to epoch t along the arc; the covariance layer along with it."""
        nav, sample = self.ctx.strategy.covariance(), self.ctx.strategy.sample
        reference = None  # the targeted reference X_ref = X̃ − offset, flown (not linearised) beside X̃
        if sample is not None and np.any(sample.offset) and t != v.et:
            ref_arc = self.ctx.propagator.propagate(v.et, v.x - sample.offset, t)
            reference = ref_arc.x1 if ref_arc.t1 == t else None
        if nav is not None and t != v.et:
            stm = arc.stm if t == arc.t1 else self.ctx.propagator.propagate(v.et, v.x, t, stm=True).stm
            phi_a = nav.advance(v.et, v.x, t, stm)
            if phi_a is not None:
                try:
                    self.ctx.strategy.advance(v.et, t, phi_a)
                except NavigationError as e:
                    raise Failure(str(e), e.et, e.event) from None
        v.x = arc.state(t) if t != arc.t1 else arc.x1
        v.et = t
        if reference is not None:
            sample.offset = v.x - reference
        if nav is not None:
            record = self.ctx.strategy.covariance_record(t, v.x)
            for r in self.recorders:
                r.covariance(v.name, record)

    def _measure(self, et: float) -> None:
        v, nav, sample = self.ctx.vehicle, self.ctx.strategy.nav, self.ctx.strategy.sample
        x_earth = self.ctx.shift(v.x, et, self.ctx.propagator.center, "Earth")
        x_actual = self.ctx.shift(sample.x_actual, et, self.ctx.propagator.center, "Earth") if sample else None
        try:
            records, residuals = nav.measure(et, x_earth, sample, x_actual)
        except NavigationError as e:
            raise Failure(str(e), e.et, e.event) from None
        for rec in records:
            for r in self.recorders:
                r.measurement(rec["site"], rec)
        for rec in residuals:
            for r in self.recorders:
                r.residual(rec["site"], rec)
        if residuals and self.ctx.scenario.mission.estimator.extended:
            shift = self.ctx.strategy.recenter()  # an extended filter: the nominal follows the estimate
            if shift:
                v.x = v.x + np.array(shift["shift_km"] + shift["shift_km_s"])
        if records:
            record = self.ctx.strategy.covariance_record(et, v.x)
            for r in self.recorders:
                r.covariance(v.name, record)

    def _execute(self, nodes: list[Node]) -> None:
        for node in nodes:
            v = self.ctx.vehicle
            before = None if v.x is None else v.x.copy()
            if node.et is not None and node.kind != "initial":
                v.et = node.et
            et0, mass0 = v.et, v.mass  # the ignition of a burn
            actual = self.ctx.strategy.nav.actual if self.ctx.strategy.nav is not None else None
            if actual is not None:
                actual.event = node
            if node.name in self.skip:  # reported as skipped, with the reason; the run goes on
                data = {"skipped": self.skip[node.name]}
                self.result.warnings.append({"message": self.skip[node.name], "et": v.et, "utc": et_to_iso(v.et),
                                             "code": "skipped"})
            else:
                data = HANDLERS[node.kind](self.ctx, node)
                self._check_burn(node, data, et0, before, mass0)
            if actual is not None:
                actual.after_event(self.ctx, node, data, before)
            self.done.add(node.name)
            node.executed = True
            self.graph.pin(node.name, node.et if node.et is not None else v.et)  # offsets count from here
            record = {"name": node.name, "kind": node.kind, "et": v.et, "utc": et_to_iso(v.et), **data}
            record = self.ctx.strategy.label(self.ctx, record)  # simulate: actual, estimated, error
            self._emit_event(record)
            changed = before is None or not np.array_equal(before, v.x)
            if changed and before is not None:
                for root in {n.root for n in self.graph.nodes.values() if n.dynamic and n.name not in self.done}:
                    if self._passed(root) is None:  # the trajectory changed: locate them again
                        self.graph.unresolve(root)
            if changed:  # the state after the event (the state before it is already recorded)
                for r in self.recorders:
                    r.state(v.name, v.et, self.ctx.to_output(v.x, v.et))
            if node.kind == "terminate":
                return

    def _check_burn(self, node: Node, data: dict[str, Any], et0: float, x0: np.ndarray | None,
                    mass0: float | None) -> None:
        """MAESTRO's constraints at an executed burn's ignition (warnings when violated) and its
        verification (mode 5) when the event asks for one: both added to the event's record."""
        found, messages = constraints.evaluate(self.ctx, node, data, et0, x0)
        if found is not None:
            data["constraints"] = found
            self.result.warnings.extend({"message": m, "et": et0, "utc": et_to_iso(et0), "code": "constraint"}
                                        for m in messages)
        record, history = verification.verify(self.ctx, node, data, et0, x0, mass0)
        if record is not None:
            data["verification"] = record
            for r in self.recorders:
                if hasattr(r, "verification"):  # recorders that keep verification histories
                    for message in history:
                        r.verification(node.name, message)

    def _flag_divergence(self, div: dict[str, Any] | None) -> None:
        """A diverged filter (STEAP §6.4, statistics.divergence) is a result, not a success: the
        run's status becomes 'diverged' and a warning names the epoch where it began."""
        if not div or not div.get("diverged") or self.result.status != "ok":
            return
        self.result.status = "diverged"
        k = div.get("max_abs_ratio")
        self.result.warnings.append({
            "message": f"the filter diverged at {div.get('start_utc')}: {div['rule']} (largest finite |K| "
                       f"{'none' if k is None else f'{k:.3g}'}); the estimate after it is not to be trusted",
            "et": div.get("start_et"), "utc": div.get("start_utc"), "code": "diverged"})

    def _finish(self) -> None:
        v = self.ctx.vehicle
        nav = self.ctx.strategy.nav
        if nav is not None:
            self.result.navigation = {
                "estimator": self.ctx.scenario.mission.estimator.plugin, "parameters": list(nav.layout.names[6:]),
                "measurements_processed": nav.counts["processed"], "measurements_skipped": nav.counts["skipped"],
            }
            if self.ctx.probe_nav:  # the released probes' schedules (interpreter/navigation/probes.py)
                self.result.navigation["probes"] = self.ctx.probe_nav
            if nav.actual is not None and nav.actual.started and nav.started:
                self.result.navigation["actual"] = {  # the final statistics, assumed and actual
                    "et": v.et, "utc": et_to_iso(v.et), "assumed": nav.state_sigmas(),
                    "actual": nav.actual.sigmas()}
        if v.x is not None:
            self.result.od = self.ctx.strategy.od
            self.result.simulation = self.ctx.strategy.summary(self.ctx, v)
            if self.result.simulation is not None:
                self._flag_divergence(self.result.simulation.get("divergence"))
        if v.x is not None:
            self.result.final = {
                "vehicle": v.name, "et": v.et, "utc": et_to_iso(v.et), "center": self.ctx.output_center,
                "r_km": [float(c) for c in self.ctx.to_output(v.x, v.et)[:3]],
                "v_km_s": [float(c) for c in self.ctx.to_output(v.x, v.et)[3:]],
                "mass_kg": v.mass,
                "elements": vehicle_elements(self.ctx, v),
            }
            self.result.final = self.ctx.strategy.label_final(self.ctx, self.result.final)
        for r in self.recorders:
            r.finish(self.result)
