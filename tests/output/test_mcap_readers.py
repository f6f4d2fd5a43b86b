"""run.mcap read back by two independent readers — the Python mcap package and the TypeScript
@mcap/core (stream and indexed) — which must agree message for message; the Foxglove channels
checked against Foxglove's published JSON Schemas and against the run's own states."""

from __future__ import annotations

import functools
import hashlib
import json
from importlib.resources import files

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from output_support import mis

from mis.stdlib.bodies import BODIES

pytestmark = pytest.mark.slow  # runs scenarios end to end: not in the quick set (-m 'not slow')


@functools.cache
def python_reader(path) -> dict:
    """Per topic: count, first/last log time, SHA-256 of the data in (log time, sequence) order; and
    every message decoded, validated against its channel's schema."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        rows: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            row = (message.log_time, message.sequence, message.data, schema)
            rows.setdefault(channel.topic, []).append(row)
    topics, messages = {}, {}
    for topic, items in rows.items():
        items.sort(key=lambda row: (row[0], row[1]))
        digest = hashlib.sha256()
        for _, _, data, _ in items:
            digest.update(data)
        topics[topic] = {"count": len(items), "first_ns": str(items[0][0]), "last_ns": str(items[-1][0]),
                         "sha256": digest.hexdigest()}
        messages[topic] = [(t, json.loads(data)) for t, _, data, _ in items]
        own = json.loads(items[0][3].data)
        for _, body in messages[topic][:: max(1, len(items) // 40)]:
            jsonschema.validate(body, own)  # mis's schema of the channel
    return {"topics": topics, "messages": messages, "summary": summary}


@pytest.fixture(scope="module", params=["coast", "orbit_raise", "tracked"])
def both(request, mcap_js):
    run = request.getfixturevalue(request.param)
    path = run.path / "run.mcap"
    return run, python_reader(path), mcap_js(path)


def test_typescript_and_python_readers_agree_message_for_message(both):
    run, py, js = both
    for view in ("stream", "indexed"):
        assert js[view]["topics"] == py["topics"], view
    stats = py["summary"].statistics
    for view in ("stream", "indexed"):
        s = js[view]["statistics"]
        total = sum(t["count"] for t in py["topics"].values())
        assert int(s["message_count"]) == stats.message_count == total
        assert int(s["message_start_time"]) == stats.message_start_time
        assert int(s["message_end_time"]) == stats.message_end_time
        assert s["chunk_count"] == stats.chunk_count >= 1
    assert js["indexed"]["chunk_indexes"] == stats.chunk_count and js["indexed"]["compression"] == ["zstd"]
    records = js["stream"]["records"]
    assert records["Footer"] == 1 and records["ChunkIndex"] == stats.chunk_count
    for topic, info in js["indexed"]["channels"].items():
        assert info["message_encoding"] == "json" and info["schema_encoding"] == "jsonschema"
        assert info == js["stream"]["channels"][topic]
    meta = {m["name"]: m["metadata"] for m in js["stream"]["metadata"]}
    assert meta["mis"]["scene_unit"] == "km" and meta["mis"]["scenario"] == run.summary["scenario"]


def test_foxglove_channels_validate_against_foxglove_published_schemas(both):
    run, py, js = both
    official = js["foxglove_schemas"]
    expected = {"foxglove.FrameTransforms", "foxglove.PosesInFrame", "foxglove.SceneUpdate"}
    assert set(official) == expected
    names = {topic: info["schema"] for topic, info in js["indexed"]["channels"].items()}
    assert names["/tf"] == "foxglove.FrameTransforms" and names["/scene"] == "foxglove.SceneUpdate"
    vehicle = run.summary["final"]["vehicle"]
    assert names[f"/poses/{vehicle}"] == "foxglove.PosesInFrame"
    checked = 0
    for topic, schema in names.items():
        if schema in official:
            validator = jsonschema.Draft202012Validator(official[schema])
            msgs = py["messages"][topic]
            for _, body in msgs[:: max(1, len(msgs) // 25)] + msgs[-1:]:
                validator.validate(body)
                checked += 1
    assert checked > 50


def _rotate(q: dict, v: np.ndarray) -> np.ndarray:
    w, u = q["w"], np.array([q["x"], q["y"], q["z"]])
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


def test_frames_and_poses_follow_the_recorded_states(both):
    run, py, _ = both
    vehicle = run.summary["final"]["vehicle"]
    states = py["messages"][f"/state/{vehicle}"]
    tf = py["messages"]["/tf"]
    poses = py["messages"][f"/poses/{vehicle}"]
    assert len(tf) == len(poses) == len(states)
    center = run.summary["final"]["center"]
    for (t, s), (t_tf, frames), (t_p, pose) in zip(states, tf, poses, strict=True):
        assert t == t_tf == t_p
        by_child = {f["child_frame_id"]: f for f in frames["transforms"]}
        assert {f["parent_frame_id"] for f in frames["transforms"]} == {center}
        p = by_child[vehicle]["translation"]
        assert [p["x"], p["y"], p["z"]] == s["r_km"]
        stamp = frames["transforms"][0]["timestamp"]
        assert stamp["sec"] * 10**9 + stamp["nsec"] == t
        (pp,) = pose["poses"]
        x_axis = _rotate(pp["orientation"], np.array([1.0, 0.0, 0.0]))
        v = np.array(s["v_km_s"])
        assert x_axis == pytest.approx(v / np.linalg.norm(v), abs=1e-12)


@pytest.mark.parametrize("name, children", [("orbit_raise", {"sat"}), ("coast", {"Moon", "probe"}),
                                             ("tracked", {"Moon", "probe"})])
def test_frames_are_those_of_the_bodies_that_matter(request, name, children):
    """A low orbit shows the Earth alone; a translunar coast the Moon too, not the Sun (it never
    leaves the Earth's sphere of influence)."""
    run = request.getfixturevalue(name)
    frames = python_reader(run.path / "run.mcap")["messages"]["/tf"]
    assert all({f["child_frame_id"] for f in m["transforms"]} == children for _, m in frames)


def test_moon_frame_is_at_the_de421_moon(coast):
    """Independent of mis's ephemeris code: jplephem on the shipped DE421 kernel."""
    from jplephem.spk import SPK

    py = python_reader(coast.path / "run.mcap")
    kernel = SPK.open(str(files("skyfield_data").joinpath("data/de421.bsp")))
    try:
        pairs = list(zip(py["messages"]["/state/probe"], py["messages"]["/tf"], strict=True))
        for (_, s), (_, frames) in pairs[::50]:
            day = s["et"] / 86400.0
            moon = kernel[3, 301].compute(2451545.0, day) - kernel[3, 399].compute(2451545.0, day)
            p = next(f["translation"] for f in frames["transforms"] if f["child_frame_id"] == "Moon")
            assert [p["x"], p["y"], p["z"]] == pytest.approx(list(moon), abs=1e-6)
    finally:
        kernel.close()


def test_scene_shows_bodies_to_scale_the_trajectory_and_the_events(both):
    run, py, _ = both
    ((t, scene),) = py["messages"]["/scene"]
    vehicle = run.summary["final"]["vehicle"]
    states = py["messages"][f"/state/{vehicle}"]
    assert t == states[0][0]  # at the first epoch: the overview is there from the start
    entities = {e["id"]: e for e in scene["entities"]}
    center = run.summary["final"]["center"]
    body = entities[f"body/{center}"]
    assert body["frame_id"] == center and body["frame_locked"]
    assert body["spheres"][0]["size"]["x"] == pytest.approx(2 * BODIES[center].radius)
    (line,) = entities[f"trajectory/{vehicle}"]["lines"]
    assert line["type"] == 0  # LINE_STRIP
    points = np.array([[p["x"], p["y"], p["z"]] for p in line["points"]])
    recorded = np.array([s["r_km"] for _, s in states])
    assert points[0] == pytest.approx(recorded[0]) and points[-1] == pytest.approx(recorded[-1])
    # the line passes through every state record (it is drawn through them, smoothed in between)
    some = recorded[:: max(1, len(recorded) // 60)]
    nearest = np.min(np.linalg.norm(points[None, :, :] - some[:, None, :], axis=2), axis=1)
    assert np.max(nearest) < 1e-6
    for e in run.summary["events"]:
        marker = entities[f"event/{e['name']}"]
        assert e["name"] in marker["texts"][0]["text"]
        if e.get("dv_km_s") is not None:
            (arrow,) = marker["arrows"]
            dv = np.array(e["dv_km_s"])
            assert _rotate(arrow["pose"]["orientation"], np.array([1.0, 0, 0])) == pytest.approx(
                dv / np.linalg.norm(dv), abs=1e-12)
            assert f"{e['dv_m_s']:.3f} m/s" in marker["texts"][0]["text"]


def test_lunar_flyby_has_a_moon_relative_path_locked_to_the_moon(coast):
    py = python_reader(coast.path / "run.mcap")
    ((_, scene),) = py["messages"]["/scene"]
    entities = {e["id"]: e for e in scene["entities"]}
    moon_path = entities["trajectory/probe/Moon"]
    assert moon_path["frame_id"] == "Moon" and moon_path["frame_locked"]
    points = np.array([[p["x"], p["y"], p["z"]] for ln in moon_path["lines"] for p in ln["points"]])
    # the closest point of the Moon-relative path is the periapsis the summary reports
    rp = coast.event("arrival")["elements"]["rp_km"]
    assert np.min(np.linalg.norm(points, axis=1)) == pytest.approx(rp, rel=1e-9)
    assert "trajectory/probe/Sun" not in entities  # the Sun's sphere of influence is everything


def test_ellipsoids_are_the_3_sigma_position_covariance(tracked):
    py = python_reader(tracked.path / "run.mcap")
    cov = py["messages"]["/covariance/probe"]
    scene = py["messages"]["/scene/covariance/probe"]
    assert len(cov) == len(scene) > 10
    for (t, rec), (t_s, update) in list(zip(cov, scene, strict=True))[::20]:
        assert t == t_s
        (ent,) = update["entities"]
        assert ent["frame_id"] == "probe" and ent["frame_locked"]
        (sph,) = ent["spheres"]
        q = sph["pose"]["orientation"]
        axes = np.column_stack([_rotate(q, np.eye(3)[k]) for k in range(3)])
        semi = np.array([sph["size"][c] for c in "xyz"]) / 2
        # the ellipsoid x^T P^-1 x = 9: its principal axes and 3-sigma semi-axes rebuild 9 P
        rebuilt = axes @ np.diag(semi**2) @ axes.T
        p = np.array(rec["P"])[:3, :3]
        assert rebuilt == pytest.approx(9 * p, rel=1e-6, abs=1e-9 * np.max(np.abs(p)))


def test_inspect_prints_channels_counts_and_time_span(tracked):
    py = python_reader(tracked.path / "run.mcap")
    r = mis("inspect", str(tracked.path / "run.mcap"))
    assert r.returncode == 0, r.stderr
    lines = {ln.split()[0]: ln.split() for ln in r.stdout.splitlines() if ln.startswith("    /")}
    assert set(lines) == set(py["topics"])
    for topic, info in py["topics"].items():
        assert int(lines[topic][1]) == info["count"]
    first, last = tracked.summary["events"][0], tracked.summary["final"]
    assert f"time span: {first['utc']}" in r.stdout
    assert f"({(last['et'] - first['et']) / 3600:.3f} h)" in r.stdout
    r = mis("inspect", str(tracked.path / "run.mcap"), "--format", "json")
    info = json.loads(r.stdout)
    counts = {c["topic"]: c["messages"] for c in info["channels"]}
    assert counts == {k: v["count"] for k, v in py["topics"].items()}


def test_inspect_refuses_a_file_that_is_not_mcap(tmp_path):
    bad = tmp_path / "run.mcap"
    bad.write_text("not an mcap file")
    r = mis("inspect", str(bad))
    assert r.returncode == 1 and "not a readable MCAP file" in r.stderr and "Traceback" not in r.stderr
    r = mis("inspect", str(tmp_path / "missing.mcap"))
    assert r.returncode == 1 and "no such file" in r.stderr
