"""`study export foxglove`: the written MCAP carries foxglove-sdk's own schemas, every message decodes
with them, and decodes back to the session log's boxes, keyframes and (by MuJoCo forward kinematics)
joint poses, on the session's timeline."""

from __future__ import annotations

import subprocess
import sys
from collections import defaultdict

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from study.log import read_session
from study.replay.fixtures import write_demo_session

TOPIC_SCHEMA = {"/robot/model": "SceneUpdate", "/robot/transforms": "FrameTransforms", "/scene/world": "SceneUpdate",
                "/skill/boxes": "SceneUpdate", "/demos/keyframes": "SceneUpdate", "/preview/plan": "SceneUpdate",
                "/preview/robot": "SceneUpdate", "/preview/transforms": "FrameTransforms", "/events": "Log",
                "/world/objects": "FrameTransforms", "/world/balls": "SceneUpdate", "/preview/objects": "SceneUpdate"}


def study(*args):
    return subprocess.run([sys.executable, "-m", "study.cli", *args], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    root = tmp_path_factory.mktemp("fox")
    counts = write_demo_session(root, "P01", teaching_s=20.0, robot_hz=10.0)
    return root / "P01", counts


@pytest.fixture(scope="module")
def exported(session):
    folder, _ = session
    out = folder.parent / "P01.foxglove.mcap"
    r = study("export", "foxglove", str(folder), str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "Foxglove messages" in r.stdout
    return out


def decode_all(path):
    """(topic, log_time, decoded protobuf message, raw bytes, schema) for every message, with message classes
    built from the schema records the file itself carries."""
    out, classes = [], {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if schema.id not in classes:
                assert schema.encoding == "protobuf"
                pool = descriptor_pool.DescriptorPool()
                for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                    pool.Add(fd)
                classes[schema.id] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            out.append((channel.topic, msg.log_time, classes[schema.id].FromString(msg.data), msg.data, schema))
    return out, summary


def test_schemas_are_the_installed_sdk_definitions_and_every_message_conforms(exported):
    import foxglove.messages as fm

    msgs, summary = decode_all(exported)
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    # the physical world's topics have messages only when the log has object poses or executed
    # previews (this made-up log has neither: tests/test_teach_world.py exports a real one)
    physical = {"/world/balls", "/preview/objects", "/world/objects"}
    assert set(TOPIC_SCHEMA) - physical <= set(by_topic) <= set(TOPIC_SCHEMA)
    for topic, cls in TOPIC_SCHEMA.items():
        if topic not in by_topic:
            continue
        official = getattr(fm, cls).get_schema()
        sch = by_topic[topic]
        assert (sch.name, sch.encoding, sch.data) == (official.name, official.encoding, official.data), topic
    for topic, _, decoded, raw, schema in msgs:
        # strict: re-encoding the decoded message gives the same bytes (no unknown or misplaced fields)
        assert decoded.SerializeToString() == raw, topic
        assert schema.name == f"foxglove.{TOPIC_SCHEMA[topic]}"


def test_boxes_match_every_skill_snapshot_of_the_log(session, exported):
    folder, counts = session
    log = read_session(folder)
    msgs, _ = decode_all(exported)
    boxes = [(t, m) for topic, t, m, _, _ in msgs if topic == "/skill/boxes" and m.entities]
    snapshots = [m for ch, m in log.messages if ch == "/skill" and m["skill"]["keyframes"]]
    assert len(boxes) == len(snapshots) > 0
    for (t, update), snap in zip(boxes, snapshots):
        assert [d.type for d in update.deletions] == [1]  # delete-all: each message is the whole state
        kfs = snap["skill"]["keyframes"]
        assert len(update.entities) == len(kfs)
        for e, kf in zip(update.entities, kfs):
            (cube,), arrows = e.cubes, e.arrows
            p, q, s = cube.pose.position, cube.pose.orientation, cube.size
            assert np.allclose([p.x, p.y, p.z], kf["center"])
            w, x, y, z = np.array(kf["rotation"]) / np.linalg.norm(kf["rotation"])
            assert np.allclose([q.x, q.y, q.z, q.w], [x, y, z, w])
            assert np.allclose([s.x, s.y, s.z], 2 * np.array(kf["half_extents"]))
            assert dict((kv.key, kv.value) for kv in e.metadata)["hand"] == kf["hand"]
            assert len(arrows) == 3
            # the blue (z) arrow points along the hand orientation's z axis
            from scipy.spatial.transform import Rotation

            o = Rotation.from_quat(kf["orientation"], scalar_first=True)
            a = arrows[2].pose.orientation
            along = Rotation.from_quat([a.x, a.y, a.z, a.w]).apply([1, 0, 0])
            assert np.allclose(along, o.apply([0, 0, 1]), atol=1e-9)


def test_recorded_keyframes_and_previews(session, exported):
    folder, counts = session
    log = read_session(folder)
    msgs, _ = decode_all(exported)
    demo = [m for topic, _, m, _, _ in msgs if topic == "/demos/keyframes"]
    recorded = [m for ch, m in log.messages if ch == "/teach/kinesthetic" and m["event"] == "keyframe_recorded"]
    # the message after each recorded keyframe holds it, as the last sphere of its demonstration
    shown = [u for u in demo if u.entities]
    assert len(recorded) == counts.keyframes and len(shown) >= len(recorded)
    last = shown[-1]
    final_positions = [[s.pose.position.x, s.pose.position.y, s.pose.position.z]
                       for e in last.entities for s in e.spheres]
    assert np.allclose(final_positions[-1], recorded[-1]["keyframe"]["position"])
    previews = [m for topic, _, m, _, _ in msgs if topic == "/preview/plan" and m.entities]
    assert len(previews) == counts.previews
    results = [m for ch, m in log.messages if ch == "/preview" and m["event"] == "result"]
    for upd, res in zip(previews, results):
        goals = next(e for e in upd.entities if e.id == "preview/goals")
        ok = [k for k in res["plan"]["keyframes"] if k["goal_position"] is not None]
        assert len(goals.spheres) == len(ok)


def test_link_transforms_are_mujoco_forward_kinematics_of_the_logged_joints(session, exported):
    import mujoco

    from ckf.scenes import build_scene

    folder, counts = session
    log = read_session(folder)
    msgs, _ = decode_all(exported)
    model_msg = next(m for topic, _, m, _, _ in msgs if topic == "/robot/model")
    body_of = {e.frame_id: dict((kv.key, kv.value) for kv in e.metadata)["mujoco_body"] for e in model_msg.entities}
    assert all(e.frame_locked for e in model_msg.entities)
    assert sum(len(tri.indices) for e in model_msg.entities for tri in e.triangles) > 3000  # the link meshes
    tfs = [(t, m) for topic, t, m, _, _ in msgs if topic == "/robot/transforms"]
    states = [m for ch, m in log.messages if ch == "/robot/state"]
    first_state_t = states[0]["t_mono"]
    first_t = log.messages[0][1]["t_mono"]
    if first_state_t > first_t:  # the home pose is shown until the first logged joint state
        tfs = tfs[1:]
    assert len(tfs) == len(states) == counts.robot_states
    scene = build_scene("platter")
    model, data = scene.model, scene.data
    for (t, msg), st in list(zip(tfs, states))[:: max(1, len(states) // 25)]:
        assert {tf.child_frame_id for tf in msg.transforms} == set(body_of)
        scene.kin.set_hand(st["hand"])
        data.qpos[scene.kin.qpos_adr] = st["qpos"]
        mujoco.mj_kinematics(model, data)
        for tf in msg.transforms:
            assert tf.parent_frame_id == "world"
            b = model.body(body_of[tf.child_frame_id]).id
            tr, q = tf.translation, tf.rotation
            assert np.allclose([tr.x, tr.y, tr.z], data.xpos[b], atol=1e-9)
            w, x, y, z = data.xquat[b]
            assert np.allclose([q.x, q.y, q.z, q.w], [x, y, z, w], atol=1e-9)


def test_log_time_is_the_session_timeline(session, exported):
    folder, _ = session
    log = read_session(folder)
    msgs, summary = decode_all(exported)
    t_mono = [m["t_mono"] for _, m in log.messages]
    span_ns = summary.statistics.message_end_time - summary.statistics.message_start_time
    assert abs(span_ns / 1e9 - (max(t_mono) - min(t_mono))) < 1e-3
    # events: one foxglove.Log per message except robot states, at that message's place on the timeline
    events = [(t, m) for topic, t, m, _, _ in msgs if topic == "/events"]
    others = [(ch, m) for ch, m in log.messages if ch != "/robot/state"]
    assert len(events) == len(others)
    with open(folder / "session.mcap", "rb") as f:  # the log's own log_time of each message
        log_times = [msg.log_time for _, ch, msg in make_reader(f).iter_messages(log_time_order=False)
                     if ch.topic != "/robot/state"]
    assert len(log_times) == len(events)
    for (t, ev), (ch, m), lt in zip(events, others, log_times):
        assert ev.name == ch
        assert abs(t - lt) <= 1000  # the same place on the timeline as in the session log (within 1 us)
        assert ev.timestamp.seconds * 10**9 + ev.timestamp.nanos == t
    assert any(ev.level == 3 for _, ev in events)  # a failed preview is a warning
    meta = {}
    with open(exported, "rb") as f:
        for rec in make_reader(f).iter_metadata():
            meta[rec.name] = rec.metadata
    src = meta["export_source"]
    assert src["participant"] == "P01" and src["condition_order"] == "K,G,KG"
    # the session log's own metadata (who, protocol, clock) is carried over unchanged
    with open(folder / "session.mcap", "rb") as f:
        for rec in make_reader(f).iter_metadata():
            assert meta[rec.name] == rec.metadata, rec.name


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    root = tmp_path_factory.mktemp("simfox")
    r = study("simulate", "--participants", "1", "--out", str(root / "sim"), "--no-preview", "--no-progress")
    assert r.returncode == 0, r.stderr
    return root / "sim" / "S01"


def test_simulated_session_exports_its_whole_simulated_length(simulated, tmp_path):
    out = tmp_path / "S01.mcap"
    r = study("export", "foxglove", str(simulated), str(out))
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stderr  # stderr is a pipe here: no carriage-return frames
    msgs, summary = decode_all(out)
    log = read_session(simulated)
    t = [m["t_mono"] for _, m in log.messages]
    span = (summary.statistics.message_end_time - summary.statistics.message_start_time) / 1e9
    assert span > 60 and abs(span - (max(t) - min(t))) < 1e-3
    per_topic = defaultdict(int)
    for topic, *_ in msgs:
        per_topic[topic] += 1
    assert per_topic["/skill/boxes"] and per_topic["/robot/transforms"] and per_topic["/scene/world"] >= 4


def test_refuses_to_overwrite_and_names_bad_input(session, exported, tmp_path):
    folder, _ = session
    before = exported.read_bytes()
    r = study("export", "foxglove", str(folder), str(exported))
    assert r.returncode == 2 and "exists" in r.stderr and "--overwrite" in r.stderr
    assert exported.read_bytes() == before
    r = study("export", "foxglove", str(tmp_path / "nope"), str(tmp_path / "x.mcap"))
    assert r.returncode == 2 and "no such session" in r.stderr and "Traceback" not in r.stderr
    r = study("export", "foxglove", str(folder), str(folder / "session.1.mcap"))
    assert r.returncode == 2 and "log segment" in r.stderr
    assert not (folder / "session.1.mcap").exists()
    r = study("export", "foxglove", str(folder), str(tmp_path / "no" / "dir" / "x.mcap"))
    assert r.returncode == 2 and "no such folder" in r.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["session.mcap"]  # the session folder is untouched


def test_preview_arm_plays_each_plan_on_the_timeline(session, exported):
    import mujoco

    from ckf.scenes import build_scene

    folder, counts = session
    log = read_session(folder)
    msgs, _ = decode_all(exported)
    times = [t for _, t, _, _, _ in msgs]
    assert times == sorted(times)  # written in log_time order, the animation between the records
    with open(folder / "session.mcap", "rb") as f:
        result_times = [msg.log_time for _, ch, msg in make_reader(f).iter_messages(log_time_order=False)
                        if ch.topic == "/preview" and b'"result"' in msg.data]
    results = [m for ch, m in log.messages if ch == "/preview" and m["event"] == "result"]
    ghost = [(t, m) for topic, t, m, _, _ in msgs if topic == "/preview/robot"]
    shown = [t for t, m in ghost if m.entities]
    assert shown == result_times  # the preview's arm appears as each plan comes back
    assert all(e.frame_id.startswith("preview/") and e.frame_locked for e in ghost[0][1].entities)
    frames = [(t, m) for topic, t, m, _, _ in msgs if topic == "/preview/transforms"]
    scene = build_scene("platter")
    model, data = scene.model, scene.data
    body_of = {e.frame_id: dict((kv.key, kv.value) for kv in e.metadata)["mujoco_body"] for e in ghost[0][1].entities}
    res, t_res = results[0], result_times[0]
    plan_t = np.array(res["plan"]["times"]) - res["plan"]["times"][0]
    mine = [(t, m) for t, m in frames if t_res <= t <= t_res + int(plan_t[-1] * 1e9) + 1]
    assert len(mine) == len(plan_t)
    for (t, m), q, pt in list(zip(mine, res["plan"]["qpos"], plan_t))[::7]:
        assert abs((t - t_res) / 1e9 - pt) < 1e-6
        scene.kin.set_hand("open")  # the fixture's plans keep the hand open
        data.qpos[scene.kin.qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        for tf in m.transforms:
            b = model.body(body_of[tf.child_frame_id]).id
            assert np.allclose([tf.translation.x, tf.translation.y, tf.translation.z], data.xpos[b], atol=1e-9)
    # each animation ends (an empty update) before the next plan comes back
    for a, b in zip(shown, shown[1:] + [times[-1] + 1]):
        assert any(a < t <= b and not m.entities for t, m in ghost)


def test_a_truncated_log_exports_what_was_read_and_says_so(simulated, tmp_path):
    folder = simulated
    cut = tmp_path / "S01"
    cut.mkdir()
    data = (folder / "session.mcap").read_bytes()
    (cut / "session.mcap").write_bytes(data[: len(data) * 2 // 3])
    out = tmp_path / "cut.mcap"
    r = study("export", "foxglove", str(cut), str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "salvaged" in r.stderr and "Traceback" not in r.stderr
    msgs, _ = decode_all(out)
    assert any(topic == "/robot/transforms" for topic, *_ in msgs)
    assert (cut / "session.mcap").read_bytes() == data[: len(data) * 2 // 3]  # the log itself is untouched
