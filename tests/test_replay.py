"""study replay: session log -> Rerun recording, read back with rerun.chunk.RrdReader."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")

from study.cli import main  # noqa: E402
from study.replay.fixtures import write_demo_session  # noqa: E402

RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture(scope="module")
def home(tmp_path_factory):
    h = tmp_path_factory.mktemp("home")
    old = os.environ.get("HOME")
    os.environ["HOME"] = str(h)  # the rerun CLI writes ~/.config/rerun there
    yield h
    if old is None:
        os.environ.pop("HOME", None)
    else:
        os.environ["HOME"] = old


@pytest.fixture(scope="module")
def session(tmp_path_factory, home):
    root = tmp_path_factory.mktemp("sessions")
    counts = write_demo_session(root, "P01", teaching_s=30.0, seed=0)
    return counts


@pytest.fixture(scope="module")
def rrd(session, tmp_path_factory):
    out = tmp_path_factory.mktemp("rrd") / "P01.rrd"
    assert main(["replay", str(session.path.parent), "--save", str(out)]) == 0
    return out


class Rec:
    """What an .rrd holds, per entity: rows, component columns, record batches."""

    def __init__(self, path):
        from rerun.chunk import RrdReader

        self.rows = defaultdict(int)
        self.batches = defaultdict(list)
        self.static = defaultdict(bool)
        for ch in RrdReader(str(path)).stream():
            rb = ch.to_record_batch()
            self.rows[ch.entity_path] += ch.num_rows
            self.batches[ch.entity_path].append(rb)
            self.static[ch.entity_path] |= ch.is_static

    def with_column(self, column: str, under: str = "/") -> dict:
        out = defaultdict(int)
        for e, rbs in self.batches.items():
            if e.startswith(under):
                for rb in rbs:
                    if column in rb.schema.names:
                        out[e] += rb.num_rows
        return dict(out)

    def values(self, entity: str, column: str) -> list:
        out = []
        for rb in sorted(self.batches[entity], key=lambda rb: _first_time(rb)):
            if column in rb.schema.names:
                times = _times(rb)
                out += list(zip(times, rb.column(column).to_pylist()))
        return sorted(out, key=lambda x: x[0])

    def times(self, under: str = "/") -> np.ndarray:
        ts = [_times(rb) for e, rbs in self.batches.items() if e.startswith(under) for rb in rbs
              if "session" in rb.schema.names]
        return np.concatenate(ts) if ts else np.zeros(0)


def _times(rb) -> np.ndarray:
    import pyarrow as pa

    if "session" not in rb.schema.names:
        return np.full(rb.num_rows, -np.inf)
    return rb.column("session").cast(pa.int64()).to_numpy(zero_copy_only=False) / 1e9


def _first_time(rb) -> float:
    t = _times(rb)
    return float(t[0]) if len(t) else -np.inf


def test_entities_and_counts(session, rrd):
    r = Rec(rrd)
    # c-keyframe boxes: one row per /skill snapshot and per /teach/gui event
    boxes = {e: n for e, n in r.with_column("Boxes3D:centers", "/world/").items() if e.endswith("/skill/boxes")}
    assert sum(boxes.values()) == session.skill_snapshots + session.gui_events
    assert set(boxes) == {"/world/1_K_platter/skill/boxes", "/world/2_G_pour/skill/boxes",
                          "/world/3_KG_box/skill/boxes"}
    arrows = {e: n for e, n in r.with_column("Arrows3D:vectors").items() if e.endswith("/skill/orientation")}
    assert sum(arrows.values()) == sum(boxes.values())
    # recorded keyframes: one Points3D row per keyframe_recorded, the last row of a demo holds all of them
    kf = {e: n for e, n in r.with_column("Points3D:positions").items() if "/demos/" in e}
    assert sum(kf.values()) == session.keyframes
    last = r.values("/world/1_K_platter/demos/0/keyframes", "Points3D:positions")[-1][1]
    assert len(last) == 3  # the platter task's three keyframes
    # robot: every moving link gets one transform per /robot/state (+ the start pose)
    links = r.with_column("Transform3D:translation", "/world/robot/")
    assert len(links) >= 10
    assert set(links.values()) == {session.robot_states + 1}
    assert any(r.static[e] for e in r.rows if e.startswith("/world/robot/") and e.endswith("/mesh"))
    # every event (all but the 30 Hz robot state) is a text log row
    text = r.with_column("TextLog:text", "/events/")
    text.pop("/events/replay", None)
    assert sum(text.values()) == session.messages - session.robot_states
    assert text["/events/teach/gui"] == session.by_channel["/teach/gui"]
    # scene objects per stage, fixed table, previews, phase and timer
    for e in ("/world/practice/objects/cup", "/world/1_K_platter/objects/platter", "/world/2_G_pour/objects/bowl",
              "/world/3_KG_box/objects/lid", "/world/table/table"):
        assert r.rows[e] >= 1, e
    paths = {e: n for e, n in r.with_column("LineStrips3D:strips").items() if e.endswith("/preview/path")}
    assert sum(paths.values()) == session.previews
    assert r.with_column("Transform3D:translation", "/world/preview_robot/")
    assert r.with_column("Scalars:scalars", "/timer/")["/timer/remaining_s"] == session.by_channel["/timer"]
    assert r.rows["/status"] == session.by_channel["/phase"] + session.by_channel["/timer"]
    # stage changes clear the previous stage
    assert r.with_column("Clear:is_recursive").get("/world/1_K_platter") == 1


def test_preview_marks_failed_keyframe(rrd):
    r = Rec(rrd)
    rows = r.values("/world/1_K_platter/preview/keyframes", "Points3D:labels")
    assert len(rows) == 2
    ok_labels, failed_labels = rows[0][1], rows[1][1]
    assert all(label.endswith("ok") for label in ok_labels)
    assert "unreachable" in failed_labels[-1]


def test_box_rotation_and_deletion(rrd):
    r = Rec(rrd)
    rows = r.values("/world/2_G_pour/skill/boxes", "Boxes3D:quaternions")
    # G: three boxes created, box 1 rotated 20 degrees about z, ... box 2 deleted
    quats = [q for _, q in rows]
    rotated = np.array(quats[-1][0])  # x-y-z-w
    a = np.radians(20) / 2
    assert np.allclose(rotated, [0, 0, np.sin(a), np.cos(a)], atol=1e-6)
    sizes = [len(q) for q in quats]
    assert max(sizes) == 3 and sizes[-1] == 2


def test_link_geometry_matches_mujoco():
    """Body transforms (x-y-z-w) applied to the static geoms reproduce MuJoCo's own geom poses."""
    from scipy.spatial.transform import Rotation

    from ckf.scenes import build_scene
    from study.replay.geometry import SceneGeometry

    sc = build_scene("pour")
    g = SceneGeometry(sc.model, sc.data)
    q = np.array(sc.home_qpos) + 0.4
    pos, quat = g.body_poses(sc.kin, q[None], ["closed"])
    import mujoco

    sc.kin.set_qpos(q)
    sc.kin.set_hand("closed")
    mujoco.mj_kinematics(sc.model, sc.data)
    checked = 0
    for b, bg in enumerate(g.bodies):
        R = Rotation.from_quat(quat[0, b])  # scipy's default order is x-y-z-w, as Rerun's
        for p in bg.primitives:
            gid = sc.model.geom(p.name).id
            assert np.allclose(pos[0, b] + R.apply(p.pos), sc.data.geom_xpos[gid], atol=1e-9)
            checked += 1
        if bg.mesh_vertices is not None:
            world = pos[0, b] + R.apply(bg.mesh_vertices.astype(float))
            gids = [i for i in range(sc.model.ngeom) if sc.model.geom_bodyid[i] == bg.body_id
                    and sc.model.geom_type[i] == mujoco.mjtGeom.mjGEOM_MESH]
            # MuJoCo centres each mesh on its geom frame: the mean vertex lies near a geom's origin
            d = min(np.linalg.norm(world.mean(0) - sc.data.geom_xpos[i]) for i in gids)
            assert d < 0.1
            checked += 1
    assert checked >= 15


def test_two_conversions_compare_equal(session, rrd, tmp_path, home):
    again = tmp_path / "again.rrd"
    assert main(["replay", str(session.path.parent), "--save", str(again)]) == 0
    res = subprocess.run([str(RERUN), "rrd", "compare", str(rrd), str(again)], capture_output=True, text=True,
                         env={**os.environ, "HOME": str(home)}, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]


def test_from_to_restrict_the_range(session, tmp_path):
    t_from, t_to = 70.0, 100.0
    out = tmp_path / "range.rrd"
    assert main(["replay", str(session.path.parent), "--save", str(out), "--from", "1:10", "--to", str(t_to)]) == 0
    r = Rec(out)
    ts = r.times()
    assert len(ts) and ts.min() >= t_from - 1e-6 and ts.max() <= t_to + 1e-6
    from study.log import SessionHistory
    from study.log.records import RobotStateRecord

    inside = [x for x in SessionHistory.read(session.path.parent).records if t_from <= x.t_mono <= t_to]
    text = r.with_column("TextLog:text", "/events/")
    text.pop("/events/replay", None)
    states = sum(isinstance(x, RobotStateRecord) for x in inside)
    assert sum(text.values()) == len(inside) - states
    links = r.with_column("Transform3D:translation", "/world/robot/")
    assert set(links.values()) <= {states, states + 1}
    # the state at --from is shown at --from: the G stage's three boxes created before 70 s
    rows = r.values("/world/2_G_pour/skill/boxes", "Boxes3D:centers")
    assert rows and abs(rows[0][0] - t_from) < 1e-6 and len(rows[0][1]) == 3


def test_truncated_log_converts_and_says_so(session, tmp_path, capsys):
    folder = tmp_path / "P09"
    folder.mkdir()
    data = session.path.read_bytes()
    (folder / "session.mcap").write_bytes(data[: len(data) // 2])
    out = tmp_path / "cut.rrd"
    assert main(["replay", str(folder), "--save", str(out)]) == 0
    err = capsys.readouterr().err
    assert "salvaged" in err and "session.mcap" in err
    r = Rec(out)
    warn = r.values("/events/replay", "TextLog:text")
    assert any("the log ends here" in text[0] for _, text in warn)
    n_text = sum(v for e, v in r.with_column("TextLog:text", "/events/").items() if e != "/events/replay")
    assert 0 < n_text < session.messages - session.robot_states


def test_resumed_session_reads_all_segments(tmp_path):
    from study.log import SessionWriter
    from study.log.records import RobotStateRecord, SessionRecord

    counts = write_demo_session(tmp_path, "P02", teaching_s=10.0)
    t0 = counts.t_end + 5
    w = SessionWriter(counts.path.parent, mono=lambda: t0, wall=lambda: 1.8e9, background_flush=False)
    w.write(SessionRecord.of(event="resume", participant="P02", segment=1))
    w.write(SessionRecord.of(event="interrupted", participant="P02", gap={"seconds": 5}))
    for i in range(10):
        w.write(RobotStateRecord.of(condition="KG", qpos=[0.1 * i] * 6, hand="open", t_mono=t0 + i / 30))
    w.close()
    out = tmp_path / "resumed.rrd"
    assert main(["replay", str(counts.path.parent), "--save", str(out)]) == 0
    r = Rec(out)
    assert set(r.with_column("Transform3D:translation", "/world/robot/").values()) == {counts.robot_states + 11}
    levels = [lv for _, lv in r.values("/events/session", "TextLog:level")]
    assert levels.count(["WARN"]) == 2


def test_bad_input_exit_code_2(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert main(["replay", str(missing), "--save", str(tmp_path / "x.rrd")]) == 2
    assert str(missing) in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["replay", str(empty), "--save", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert str(empty) in err and "no session log" in err and "Fix" in err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "session.mcap").write_text("this is not an mcap file\n" * 20)
    assert main(["replay", str(bad), "--save", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert "not an MCAP file" in err and "session.mcap" in err
    assert main(["replay", str(bad), "--save", str(tmp_path / "x.rrd"), "--from", "soon"]) == 2
    assert "not a time" in capsys.readouterr().err
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.skipif(sys.platform != "linux", reason="display detection is for Linux")
def test_no_display_and_no_save_is_a_clear_error(session, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["replay", str(session.path.parent)]) == 2  # never spawns a viewer here
    err = capsys.readouterr().err
    assert "no display" in err and "--save P01.rrd" in err


def test_simulated_session_if_the_simulator_exists(tmp_path):
    """A session from the study's simulator (`study simulate`), when it is there."""
    pytest.importorskip("study.simulated")

    res = subprocess.run([sys.executable, "-m", "study.cli", "simulate", "--participants", "1", "--out",
                          str(tmp_path), "--seed", "0", "--no-preview"], capture_output=True, text=True, timeout=300)
    if res.returncode != 0:
        pytest.skip(f"study simulate failed: {res.stderr[-500:]}")
    folders = sorted(p.parent for p in tmp_path.rglob("session.mcap"))
    assert folders
    out = tmp_path / "sim.rrd"
    assert main(["replay", str(folders[0]), "--save", str(out)]) == 0
    from study.log import SessionHistory

    h = SessionHistory.read(folders[0])
    msgs = [(x.channel, x) for x in h.records]
    n = defaultdict(int)
    for ch, _ in msgs:
        n[ch] += 1
    n["keyframes"] = sum(run.keyframes for c in h.conditions for run in (c.practice, c.teaching))
    r = Rec(out)
    boxes = {e: v for e, v in r.with_column("Boxes3D:centers", "/world/").items() if e.endswith("/skill/boxes")}
    assert sum(boxes.values()) == n["/skill"] + n["/teach/gui"]
    kf = {e: v for e, v in r.with_column("Points3D:positions").items() if "/demos/" in e}
    assert sum(kf.values()) == n["keyframes"]
    text = r.with_column("TextLog:text", "/events/")
    text.pop("/events/replay", None)
    assert sum(text.values()) == len(msgs) - n["/robot/state"]
    assert r.with_column("Transform3D:translation", "/world/robot/")


def test_resumed_session_with_a_cut_first_segment(tmp_path, home, capsys):
    """A cut segment that a resume continued is marked where it was cut; the replay does not 'end' there."""
    from study.log import SessionWriter, read_session
    from study.log.records import SessionRecord

    counts = write_demo_session(tmp_path, "P03", teaching_s=10.0)
    data = counts.path.read_bytes()
    counts.path.write_bytes(data[: len(data) * 2 // 3])
    cut_at = read_session(counts.path).segments[0].last_t_mono
    t0 = counts.t_end + 5
    w = SessionWriter(counts.path.parent, mono=lambda: t0, wall=lambda: 1.8e9, background_flush=False)
    w.write(SessionRecord.of(event="resume", participant="P03", segment=1))
    w.close()
    out = tmp_path / "cut_resumed.rrd"
    assert main(["replay", str(counts.path.parent), "--save", str(out)]) == 0
    err = capsys.readouterr().err
    assert "ends where the readable log ends" not in err and "was cut here" in err
    warn = Rec(out).values("/events/replay", "TextLog:text")
    assert not any("the log ends here" in text[0] for _, text in warn)
    (t, _), = [(t, text) for t, text in warn if "was cut here" in text[0]]
    assert t == pytest.approx(cut_at, abs=1e-3)


def test_parse_time_rejects_typos():
    from study.replay import ReplayError, parse_time

    assert parse_time("1:35") == 95 and parse_time("0:01:35") == 95 and parse_time("95.5") == 95.5
    for bad in ("1:75", "-5", "1:-3", "inf", "1:inf", "abc"):
        with pytest.raises(ReplayError, match="not a time"):
            parse_time(bad)


def _rows(r: "Rec", entity: str, column: str) -> tuple[np.ndarray, list]:
    """(times, values) of one component column of an entity, in time order."""
    rows = r.values(entity, column)
    return np.array([t for t, _ in rows]), [v for _, v in rows]


def _world_point(r: "Rec", entity: str, local: np.ndarray, t: float) -> np.ndarray:
    """A point given in a recorded body's frame, in the world, from the .rrd's Transform3D at time t
    (latest at t; quaternions read as x-y-z-w, as Rerun stores them)."""
    from scipy.spatial.transform import Rotation

    ts, trans = _rows(r, entity, "Transform3D:translation")
    _, quats = _rows(r, entity, "Transform3D:quaternion")
    i = int(np.searchsorted(ts, t + 1e-6, side="right")) - 1
    assert i >= 0, f"{entity} has no transform at {t}"
    q = np.array(quats[i]).reshape(-1)
    return np.array(trans[i]).reshape(-1) + Rotation.from_quat(q).apply(local)


def test_recorded_arm_preview_arm_and_boxes_match_mujoco(session, rrd):
    """Read back from the .rrd: the tool point carried by the recorded hand transform is where MuJoCo
    puts the tool site for the logged joint angles (live arm and the preview's arm), and each link
    hangs off its parent (consecutive link origins are as far apart as in MuJoCo: no scattered links);
    the c-keyframe boxes are where the log's keyframes are, with the box rotation (x-y-z-w)."""
    import mujoco

    from ckf.scenes import build_scene
    from study.replay.geometry import slug

    r = Rec(rrd)
    sc = build_scene("platter")
    model, data = sc.model, sc.data
    site = sc.kin.site_id
    body = int(model.site_bodyid[site])
    hand = "/world/robot/" + slug(model.body(body).name.removeprefix("jaco_arm"))
    local = np.array(model.site_pos[site], dtype=float)
    assert not np.allclose(local, 0)  # an offset: a wrong quaternion order would move the point

    def mujoco_tool(q, h="open"):
        sc.kin.set_hand(h)
        data.qpos[sc.kin.qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        return data.site_xpos[site].copy(), data.xpos.copy()

    from study.log import SessionHistory
    from study.log.records import RobotStateRecord

    history = SessionHistory.read(session.path.parent)
    states = [x for x in history.records if isinstance(x, RobotStateRecord)]
    assert len(states) > 20
    for m in states[:: max(1, len(states) // 15)]:
        want, xpos = mujoco_tool(np.array(m.qpos), m.hand or "open")
        got = _world_point(r, hand, local, m.t_mono)
        assert np.allclose(got, want, atol=1e-6), (m.t_mono, got, want)
        # the chain: every recorded link origin is where MuJoCo has it (links attached, not scattered)
        for b in range(model.nbody):
            name = model.body(b).name
            ent = "/world/robot/" + slug(name.removeprefix("jaco_arm"))
            if name.startswith("jaco_arm") and r.rows.get(ent):
                ts, trans = _rows(r, ent, "Transform3D:translation")
                i = int(np.searchsorted(ts, m.t_mono + 1e-6, side="right")) - 1
                assert np.allclose(np.array(trans[i]).reshape(-1), xpos[b], atol=1e-6), ent

    # the preview's arm follows the plan's joint angles
    previews = [(p.t_mono, p.plan) for c in history.conditions
                for p in c.teaching.preview_results if isinstance(p.plan, dict) and p.plan.get("qpos")]
    assert previews
    ghost = "/world/preview_robot/" + hand.rsplit("/", 1)[1]
    t0, plan = previews[0]
    q = np.array(plan["qpos"], dtype=float)
    times = np.array(plan["times"], dtype=float)
    for k in (0, len(q) // 2, len(q) - 1):
        want, _ = mujoco_tool(q[k])
        got = _world_point(r, ghost, local, t0 + times[k] - times[0])
        assert np.allclose(got, want, atol=1e-6)
    path_t, paths = _rows(r, "/world/1_K_platter/preview/path", "LineStrips3D:strips")
    tool_path = np.array(paths[0][0]).reshape(-1, 3)
    assert np.allclose(tool_path[-1], mujoco_tool(q[-1])[0], atol=1e-6)

    # c-keyframe boxes: centres and x-y-z-w rotations of the last /skill snapshot of the stage
    snaps = history.condition("K").teaching.skills
    assert history.condition("K").task == "platter"
    last = snaps[-1].skill["keyframes"]
    bt, centers = _rows(r, "/world/1_K_platter/skill/boxes", "Boxes3D:centers")
    _, bquats = _rows(r, "/world/1_K_platter/skill/boxes", "Boxes3D:quaternions")
    i = int(np.searchsorted(bt, snaps[-1].t_mono + 1e-6, side="right")) - 1
    assert np.allclose(np.array(centers[i]).reshape(-1, 3), [k["center"] for k in last], atol=1e-6)
    wxyz = np.array([k["rotation"] for k in last], dtype=float)
    assert np.allclose(np.array(bquats[i]).reshape(-1, 4), wxyz[:, [1, 2, 3, 0]], atol=1e-6)


def test_simulated_platter_boxes_sit_on_the_cup_and_platter(tmp_path, home):
    """In a simulated session (with previews), the K platter skill's first c-keyframe box holds the
    cup's grasp point and its last the platter's; the timer plot breaks between teaching phases."""
    pytest.importorskip("study.simulated")
    from ckf.tasks import get_task

    res = subprocess.run([sys.executable, "-m", "study.cli", "simulate", "--participants", "1", "--out",
                          str(tmp_path), "--seed", "0"], capture_output=True, text=True, timeout=300)
    if res.returncode != 0:
        pytest.skip(f"study simulate failed: {res.stderr[-500:]}")
    folder = sorted(p.parent for p in tmp_path.rglob("session.mcap"))[0]
    out = tmp_path / "sim.rrd"
    assert main(["replay", str(folder), "--save", str(out)]) == 0
    r = Rec(out)
    objs = {o.name: np.array(o.pos) for o in get_task("platter").objects}
    boxes = [e for e in r.with_column("Boxes3D:centers", "/world/") if e.endswith("_K_platter/skill/boxes")]
    assert boxes
    _, centers = _rows(r, boxes[0], "Boxes3D:centers")
    _, halves = _rows(r, boxes[0], "Boxes3D:half_sizes")
    c, h = np.array(centers[-1]).reshape(-1, 3), np.array(halves[-1]).reshape(-1, 3)
    for k, name in ((0, "cup"), (len(c) - 1, "platter")):
        # the box (its half sizes plus the object's radius) spans the object's centre in x and y
        assert np.all(np.abs(c[k, :2] - objs[name][:2]) <= h[k, :2] + 0.13), (name, c[k], objs[name])
    # the teaching timer is cleared when each teaching phase ends (3 conditions), so the plot does not
    # draw a line from one phase's last value up to the next phase's 10:00
    assert r.with_column("Clear:is_recursive").get("/timer/remaining_s") == 3


def test_constants_come_from_the_recorded_protocol(tmp_path, home):
    """A two-condition study with a 5-minute limit: the status says "of 2", the time left starts at
    5:00 and the timer plot's scale is 300 s (nothing of the paper's 600 s and "of 3")."""
    import re

    from study.protocol import load_protocol
    from study.replay.convert import StudyConstants, load_session

    text = (Path(__file__).resolve().parents[1] / "protocols" / "kurenkov2015.toml").read_text()
    text = re.sub(r'\[\[conditions\]\]\nid = "KG".*?(?=\[tasks\])', "", text, flags=re.S)
    text = text.replace('order = ["platter", "pour", "box"]', 'order = ["pour", "box"]')
    text = text.replace('platter = "Place the cup anywhere on the platter."\n', "")
    text = text.replace("teaching_limit_s = 600", "teaching_limit_s = 300").replace("warning_s = 540",
                                                                                     "warning_s = 240")
    path = tmp_path / "two.toml"
    path.write_text(text)
    proto = load_protocol(path)
    assert proto.condition_ids == ("K", "G")
    counts = write_demo_session(tmp_path, "P03", teaching_s=10.0, order=("G", "K"), tasks=("pour", "box"),
                                protocol=proto)
    h = load_session(counts.path.parent)
    assert StudyConstants.of(h) == StudyConstants(300.0, 2, "protocol")
    out = tmp_path / "two.rrd"
    assert main(["replay", str(counts.path.parent), "--save", str(out)]) == 0
    status = [t[0] for _, t in Rec(out).values("/status", "TextDocument:text")]
    assert any("(condition 2 of 2)" in s for s in status) and not any("of 3" in s for s in status)
    assert any("Time left:** 5:00" in s for s in status) and not any("10:00" in s for s in status)


def test_read_only_save_folder_is_refused_first(session, tmp_path, capsys):
    """--save into a folder that cannot be written: exit 2 naming the folder, before any work."""
    import subprocess as sp

    ro = tmp_path / "ro"
    ro.mkdir()
    mounted = False
    if os.geteuid() == 0:
        mounted = sp.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)], capture_output=True).returncode == 0
        if not mounted:
            pytest.skip("running as root and cannot mount a read-only tmpfs: no read-only folder to test")
    else:
        ro.chmod(0o555)
    try:
        assert main(["replay", str(session.path.parent), "--save", str(ro / "P01.rrd")]) == 2
        err = capsys.readouterr().err
        assert str(ro) in err and "cannot write" in err and "Fix:" in err
        assert not any(ro.iterdir())
    finally:
        if mounted:
            sp.run(["umount", "-l", str(ro)], capture_output=True)
        else:
            ro.chmod(0o755)


def _random_protocol(draw_ids, modes, tasks, limit, warning):
    import copy
    import tomllib

    from study.protocol import protocol_from_dict

    raw = tomllib.loads((Path(__file__).resolve().parents[1] / "protocols" / "kurenkov2015.toml").read_text())
    data = copy.deepcopy(raw)
    data["study"]["name"] = "random_" + "_".join(draw_ids)
    data["conditions"] = [{"id": c, "name": f"Mode {c}", "mode": m, "description": f"{m} teaching",
                           "instructions": f"Teach with {m}."} for c, m in zip(draw_ids, modes)]
    data["tasks"]["order"] = list(tasks)
    data["tasks"]["descriptions"] = {t: raw["tasks"]["descriptions"][t] for t in set(tasks)}
    data["timing"].update(teaching_limit_s=limit, warning_s=warning)
    return protocol_from_dict(data, "random.toml", "")


@pytest.mark.slow
def test_random_protocols_replay_names_their_conditions_tasks_and_limits(tmp_path_factory, home):
    """Property: for random valid protocols (2-4 conditions, their modes, tasks, limits) the replay's
    stages are exactly the protocol's conditions x tasks in the session's order, the status counts
    "of N" and the time left starts at the protocol's limit."""
    from hypothesis import assume, given, settings, strategies as st

    from study.protocol import ProtocolError

    ids = st.lists(st.text("ABCDEFGHKLMNPQRSTUVWXYZ", min_size=1, max_size=3), min_size=2, max_size=4, unique=True)

    @settings(max_examples=4, deadline=None, derandomize=True)
    @given(ids=ids, data=st.data(), limit=st.integers(60, 1200))
    def check(ids, data, limit):
        n = len(ids)
        modes = data.draw(st.lists(st.sampled_from(["kinesthetic", "gui", "kgui"]), min_size=n, max_size=n))
        tasks = data.draw(st.lists(st.sampled_from(["platter", "pour", "box"]), min_size=n, max_size=n))
        try:
            proto = _random_protocol(ids, modes, tasks, limit, limit - 30)
        except ProtocolError:
            assume(False)
        order = tuple(data.draw(st.permutations(ids)))
        root = tmp_path_factory.mktemp("prop")
        counts = write_demo_session(root, "P01", teaching_s=12.0, order=order, tasks=tuple(tasks), protocol=proto)
        out = root / "p.rrd"
        assert main(["replay", str(counts.path.parent), "--save", str(out)]) == 0
        r = Rec(out)
        stages = {e.split("/")[2] for e in r.rows if e.startswith("/world/") and e.count("/") >= 3
                  and e.split("/")[2] not in ("table", "robot", "preview_robot", "practice")}
        assert stages == {f"{i + 1}_{c}_{t}" for i, (c, t) in enumerate(zip(order, tasks))}
        status = [t[0] for _, t in r.values("/status", "TextDocument:text")]
        assert any(f"(condition {n} of {n})" in s for s in status)
        assert not any(f" of {k})" in s for s in status for k in range(1, 6) if k != n)
        assert any(f"Time left:** {limit // 60}:{limit % 60:02d}" in s for s in status)

    check()
