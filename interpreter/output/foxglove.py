"""Foxglove channels of a run, so that run.mcap opens meaningfully in Foxglove's 3D panel.

A recorder (the runner's Recorder protocol) that writes through a channel writer it is given
(the MCAP recorder's), so the runner knows nothing of the format:

- `/tf` (`foxglove.FrameTransforms`), at every state record: the root frame is the output centre
  (e.g. `Earth`, ICRF axes); each other body shown (the Moon of a translunar run, the planets of
  an interplanetary one: see `shown_bodies`) and each vehicle is a child frame translated to its
  position, with ICRF axes.
- `/poses/<vehicle>` (`foxglove.PosesInFrame`), at every state record: the vehicle's pose in the
  centre frame, its x axis along the velocity.
- `/scene` (`foxglove.SceneUpdate`), one message at the run's first epoch, written when the run
  ends: the bodies as spheres of their radii (locked to their frames), each vehicle's trajectory
  as a line strip (and, near a body it approaches, the body-relative path locked to that body's
  frame), ΔV arrows at maneuvers and labels at events.
- `/scene/covariance/<vehicle>` (`foxglove.SceneUpdate`), at every covariance record: the 3-sigma
  position ellipsoid of the knowledge covariance, locked to the vehicle's frame.

Foxglove shows, after a seek, the latest message of each topic, so every message holds all that
its topic shows at that time (the overview in /scene, the current ellipsoid in
/scene/covariance/<vehicle>). The scene unit is the kilometre (Foxglove labels it metres).
/tf, /poses and /scene are written when the run ends (MCAP allows messages out of time order; the
index orders them), when the bodies that matter are known.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mis.interpreter.output import foxglove_schemas as fs
from mis.interpreter.output import paths
from mis.interpreter.output.recorder import QuietRecorder
from mis.stdlib.bodies import BODIES
from mis.stdlib.timescales import et_to_unix_ns

# write(topic, schema, et, message): the MCAP recorder's channel writer
Write = Callable[[str, dict[str, Any], float, dict[str, Any]], None]

DEFAULT_BODIES: tuple[str, ...] = ()  # beyond those the run shows to matter (FoxgloveRecorder.shown_bodies)
BODY_COLORS = {
    "Sun": (1.0, 0.85, 0.2), "Mercury": (0.6, 0.6, 0.6), "Venus": (0.9, 0.8, 0.5), "Earth": (0.2, 0.45, 0.9),
    "Moon": (0.7, 0.7, 0.7), "Mars": (0.85, 0.35, 0.2), "Jupiter": (0.85, 0.7, 0.5),
}
VEHICLE_COLOR = (1.0, 0.55, 0.0)
BURN_COLOR = (0.9, 0.1, 0.1)
ELLIPSOID_COLOR = (0.2, 0.9, 0.4)
BODY_PATH_RANGE = 2.0  # body-relative paths are drawn within this many sphere-of-influence radii


def stamp(et: float, log_time: Callable[[float], int] = et_to_unix_ns) -> dict[str, int]:
    ns = log_time(et)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def color(rgb: tuple[float, float, float], a: float = 1.0) -> dict[str, float]:
    return {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": a}


def vec(v: Iterable[float]) -> dict[str, float]:
    x, y, z = (float(c) for c in v)
    return {"x": x, "y": y, "z": z}


IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def quaternion_x_to(d: np.ndarray) -> dict[str, float]:
    """The shortest rotation taking +x to the direction d (x, y, z, w)."""
    n = np.linalg.norm(d)
    if n == 0.0:
        return dict(IDENTITY)
    u = d / n
    q = np.array([0.0, -u[2], u[1], 1.0 + u[0]])  # (x × u, 1 + x·u), normalised below
    if q[3] < 1e-12:  # u = -x: half a turn about z
        return {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}
    q /= np.linalg.norm(q)
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def quaternion_of_matrix(m: np.ndarray) -> dict[str, float]:
    """Quaternion of a proper rotation matrix (columns: the rotated axes), Shepperd's method."""
    t = np.trace(m)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (m[j, i] + m[i, j]) / s
        v[k] = (m[k, i] + m[i, k]) / s
        q = (v[0], v[1], v[2], (m[k, j] - m[j, k]) / s)
    norm = math.sqrt(sum(c * c for c in q))
    return dict(zip("xyzw", (float(c / norm) for c in q), strict=True))


def entity(timestamp: dict[str, int], frame_id: str, id_: str, *, frame_locked: bool = False,
           **primitives: Any) -> dict[str, Any]:
    out = {"timestamp": timestamp, "frame_id": frame_id, "id": id_, "lifetime": {"sec": 0, "nsec": 0},
           "frame_locked": frame_locked, "metadata": []}
    for name in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        out[name] = primitives.pop(name, [])
    out["metadata"] = [{"key": k, "value": str(v)} for k, v in primitives.pop("metadata", {}).items()]
    assert not primitives, primitives
    return out


def text(position: Iterable[float], label: str, size: float = 14.0) -> dict[str, Any]:
    return {"pose": {"position": vec(position), "orientation": dict(IDENTITY)}, "billboard": True,
            "font_size": size, "scale_invariant": True, "color": color((1.0, 1.0, 1.0)), "text": label}


def line_strip(points: Iterable[Iterable[float]], rgb: tuple[float, float, float]) -> dict[str, Any]:
    return {"type": 0, "pose": {"position": vec((0, 0, 0)), "orientation": dict(IDENTITY)}, "thickness": 2.0,
            "scale_invariant": True, "points": [vec(p) for p in points], "color": color(rgb), "colors": [],
            "indices": []}


def sphere(position: Iterable[float], diameters: Iterable[float], rgb: tuple[float, float, float],
           a: float = 1.0, orientation: dict[str, float] | None = None) -> dict[str, Any]:
    return {"pose": {"position": vec(position), "orientation": orientation or dict(IDENTITY)},
            "size": vec(diameters), "color": color(rgb, a)}


@dataclass
class _Track:
    """A vehicle's state records, in the order they came."""

    et: list[float] = field(default_factory=list)
    r: list[np.ndarray] = field(default_factory=list)
    v: list[np.ndarray] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.et), np.array(self.r), np.array(self.v)


class FoxgloveRecorder(QuietRecorder):
    """Keeps the states during the run and writes /tf, /poses and /scene when it ends, once it
    knows which bodies matter (the ellipsoids are written as they come)."""

    def __init__(self, write: Write, center: str, env: Any = None, bodies: Iterable[str] = DEFAULT_BODIES,
                 log_time: Callable[[float], int] = et_to_unix_ns):
        """`env` answers state(body, center, et), radius(body) and soi(body) (an Environment; by
        default DE421 with the standard constants); `bodies` are shown whatever the trajectory does;
        `log_time` is the writer's et -> ns (the timestamps in the messages equal the log times)."""
        self._write = write
        self._log_time = log_time
        self.center = center
        self._env = env
        self._bodies = [b for b in dict.fromkeys([center, *bodies]) if b in BODIES]
        self._tracks: dict[str, _Track] = {}
        self._events: list[tuple[str | None, dict[str, Any]]] = []  # (vehicle, record)
        self._last_vehicle: str | None = None
        self._positions: dict[tuple[str, float], np.ndarray | None] = {}

    @property
    def env(self) -> Any:
        if self._env is None:
            from mis.stdlib.environment import Environment
            from mis.stdlib.ephemeris import Ephemeris

            self._env = Environment(Ephemeris())
        return self._env

    def _position(self, body: str, et: float) -> np.ndarray | None:
        """The body relative to the centre (km), None outside the ephemeris."""
        key = (body, et)
        if key not in self._positions:
            try:
                self._positions[key] = np.asarray(self.env.state(body, self.center, et)[:3], dtype=float)
            except (ValueError, KeyError):
                self._positions[key] = None
        return self._positions[key]

    def _fill(self, body: str, ets: list[float]) -> None:
        """`_position` of the body at many epochs, evaluated at once (the ephemeris' `positions`)."""
        todo = np.array([et for et in dict.fromkeys(ets) if (body, et) not in self._positions], dtype=float)
        if body == self.center or len(todo) == 0:
            return
        eph = self.env.ephemeris
        inside = (todo >= eph.et_min) & (todo <= eph.et_max)
        try:
            found = eph.positions(body, self.center, todo[inside])
        except KeyError:  # not in this ephemeris: _position says None
            return
        self._positions.update(((body, float(et)), p) for et, p in zip(todo[inside], found))
        self._positions.update(((body, float(et)), None) for et in todo[~inside])

    # -- the Recorder protocol
    def state(self, vehicle: str, et: float, x: np.ndarray) -> None:
        track = self._tracks.setdefault(vehicle, _Track())
        track.et.append(float(et))
        track.r.append(np.asarray(x[:3], dtype=float))
        track.v.append(np.asarray(x[3:6], dtype=float))
        self._last_vehicle = vehicle

    def event(self, record: dict[str, Any]) -> None:
        self._events.append((record.get("vehicle", self._last_vehicle), record))

    def covariance(self, vehicle: str, record: dict[str, Any]) -> None:
        p = np.asarray(record["P"], dtype=float)[:3, :3]
        lam, axes = np.linalg.eigh(0.5 * (p + p.T))
        if np.linalg.det(axes) < 0:
            axes[:, 2] = -axes[:, 2]
        semi = 3.0 * np.sqrt(np.clip(lam, 0.0, None))
        et = record["et"]
        shape = sphere((0, 0, 0), 2.0 * semi, ELLIPSOID_COLOR, 0.5, quaternion_of_matrix(axes))
        ellipsoid = entity(stamp(et, self._log_time), vehicle, f"covariance/{vehicle}", frame_locked=True,
                           spheres=[shape],
                           metadata={"semi_axes_3sigma_km": ", ".join(f"{s:.6g}" for s in semi)})
        self._write(f"/scene/covariance/{vehicle}", fs.SCENE_UPDATE, et,
                    {"deletions": [], "entities": [ellipsoid]})

    def finish(self, result: Any) -> None:
        if not self._tracks:
            return
        bodies = self.shown_bodies()
        for b in bodies:
            self._fill(b, [et for t in self._tracks.values() for et in t.et])
        self._write_frames(bodies)
        t0 = min(t.et[0] for t in self._tracks.values())
        ts0 = stamp(t0, self._log_time)
        radii = [float(np.linalg.norm(r)) for t in self._tracks.values() for r in t.r]
        extent = max(radii, default=0.0) or 1.0
        entities = [self._body_entity(ts0, b) for b in bodies]
        for vehicle, track in self._tracks.items():
            et, r, v = track.arrays()
            _, path = paths.dense(et, r, v)  # through every record: the overview is drawn once
            entities.append(entity(ts0, self.center, f"trajectory/{vehicle}",
                                   lines=[line_strip(path, VEHICLE_COLOR)], metadata={"vehicle": vehicle}))
            entities.extend(self._body_paths(ts0, vehicle, track, bodies))
        first = next(iter(self._tracks))
        for vehicle, record in self._events:  # an event before any state (the initial one): the first vehicle
            if (vehicle or first) in self._tracks:
                entities.append(self._event_entity(ts0, vehicle or first, record, extent))
        self._write("/scene", fs.SCENE_UPDATE, t0, {"deletions": [], "entities": entities})

    # -- which bodies, and their frames
    def shown_bodies(self) -> list[str]:
        """The centre, the bodies asked for, those an event names (elements, B-plane), the centre's
        satellites or planets the vehicle comes within BODY_PATH_RANGE spheres of influence of, and the
        centre's parent once the vehicle leaves the centre's sphere of influence."""
        shown = list(self._bodies)
        for _, record in self._events:
            for key in ("elements", "bplane"):
                shown.append((record.get(key) or {}).get("center"))
        parent = BODIES[self.center].parent if self.center in BODIES else None
        soi = float(self.env.soi(self.center)) if self.center in BODIES else math.inf
        if parent is not None and any(np.max(np.linalg.norm(t.arrays()[1], axis=1)) > soi
                                      for t in self._tracks.values()):
            shown.append(parent)
        for body in (b for b, info in BODIES.items() if info.parent == self.center and b not in shown):
            reach = BODY_PATH_RANGE * float(self.env.soi(body))
            for track in self._tracks.values():
                et, r, _ = track.arrays()
                step = max(1, len(et) // 500)  # a coarse look: a sphere of influence spans many records
                self._fill(body, [float(x) for x in et[::step]])
                near = [np.linalg.norm(r[i] - p) <= reach for i in range(0, len(et), step)
                        if (p := self._position(body, float(et[i]))) is not None]
                if any(near):
                    shown.append(body)
                    break
        return [b for b in dict.fromkeys(shown) if b in BODIES]

    def _write_frames(self, bodies: list[str]) -> None:
        """/tf and /poses/<vehicle> at every state record, in time order."""
        order = sorted((et, k, i) for k, track in enumerate(self._tracks.values())
                       for i, et in enumerate(track.et))
        tracks = list(self._tracks.items())
        for et, k, i in order:
            vehicle, track = tracks[k]
            r, v = track.r[i], track.v[i]
            ts = stamp(et, self._log_time)
            transforms = []
            for b in bodies:
                p = self._position(b, et) if b != self.center else None
                if p is not None:
                    transforms.append({"timestamp": ts, "parent_frame_id": self.center, "child_frame_id": b,
                                       "translation": vec(p), "rotation": dict(IDENTITY)})
            transforms.append({"timestamp": ts, "parent_frame_id": self.center, "child_frame_id": vehicle,
                               "translation": vec(r), "rotation": dict(IDENTITY)})
            self._write("/tf", fs.FRAME_TRANSFORMS, et, {"transforms": transforms})
            self._write(f"/poses/{vehicle}", fs.POSES_IN_FRAME, et, {
                "timestamp": ts, "frame_id": self.center,
                "poses": [{"position": vec(r), "orientation": quaternion_x_to(v)}]})

    # -- /scene entities
    def _body_entity(self, ts0: dict[str, int], body: str) -> dict[str, Any]:
        radius = float(self.env.radius(body))
        rgb = BODY_COLORS.get(body, (0.8, 0.8, 0.8))
        return entity(ts0, body, f"body/{body}", frame_locked=True,
                      spheres=[sphere((0, 0, 0), (2 * radius,) * 3, rgb)],
                      texts=[text((0, 0, 1.3 * radius), body)], metadata={"radius_km": radius})

    def _body_paths(self, ts0: dict[str, int], vehicle: str, track: _Track, bodies: list[str],
                    ) -> list[dict[str, Any]]:
        """Body-relative paths near the bodies the vehicle approaches, each run of points within
        BODY_PATH_RANGE spheres of influence a line strip, locked to the body's frame."""
        out = []
        et, r, v = track.arrays()
        t, path = paths.dense(et, r, v)
        for body in bodies:
            soi = float(self.env.soi(body))
            if body == self.center or not math.isfinite(soi):
                continue
            at_records = [self._position(body, float(x)) for x in et]
            if any(p is None for p in at_records):
                continue
            reach = BODY_PATH_RANGE * soi
            if not np.any(np.linalg.norm(r - np.array(at_records), axis=1) <= reach):
                continue
            rel = path - paths.at(et, np.array(at_records), t)
            runs: list[list[np.ndarray]] = [[]]
            for point in rel:
                if np.linalg.norm(point) <= reach:
                    runs[-1].append(point)
                elif runs[-1]:
                    runs.append([])
            lines = [line_strip(run, VEHICLE_COLOR) for run in runs if len(run) >= 2]
            if lines:
                out.append(entity(ts0, body, f"trajectory/{vehicle}/{body}", frame_locked=True, lines=lines,
                                  metadata={"vehicle": vehicle, "relative_to": body}))
        return out

    def _event_entity(self, ts0: dict[str, int], vehicle: str, record: dict[str, Any], extent: float,
                      ) -> dict[str, Any]:
        track = self._tracks[vehicle]
        i = int(np.argmin([abs(t - record["et"]) for t in track.et]))
        r = track.r[i]
        label = f"{record['name']} ({record['kind']})"
        meta: dict[str, Any] = {"kind": record["kind"], "utc": record["utc"]}
        arrows = []
        dv = record.get("dv_km_s")
        if dv is not None:
            length = 0.08 * extent  # not to scale: the ΔV is in the label and the metadata
            pose = {"position": vec(r), "orientation": quaternion_x_to(np.asarray(dv, dtype=float))}
            arrows.append({"pose": pose, "shaft_length": 0.7 * length, "shaft_diameter": 0.04 * length,
                           "head_length": 0.3 * length, "head_diameter": 0.1 * length,
                           "color": color(BURN_COLOR)})
            label = f"{record['name']} ΔV {record.get('dv_m_s', 0.0):.3f} m/s"
            meta["dv_m_s"] = record.get("dv_m_s")
        marker = sphere(r, (0.005 * extent,) * 3, BURN_COLOR if arrows else (1.0, 1.0, 1.0))
        return entity(ts0, self.center, f"event/{record['name']}", arrows=arrows, spheres=[marker],
                      texts=[text(r, label)], metadata=meta)
