"""The physical world in teaching (issue 21b): a demonstration moves the cup, the log records it on
/world/objects, a preview is an execution whose words the page shows, replay and export draw both.

One session (module fixture, ~10-20 s): practice in K-GUI (the practice task's cup), a kinesthetic
demonstration driven through the runner as the page drives it (30 Hz robot states on a session
clock the test advances): down to the cup, close the hand, lift, carry, open the hand; then the
editor with the natural skill previewed, and the same skill with the hand opened too early.
Real MuJoCo physics (`ckf.world`), real OMPL plans, the MCAP log read back.
"""

from __future__ import annotations

import numpy as np
import pytest

from browser_util import natural_skill
from study import runner as R


class Clock:
    t = 0.0

    def __call__(self) -> float:
        return self.t


def _cup(view):
    return np.array(view["objects"]["cup"]["pos"])


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from ckf.scenes import build_scene
    from ckf.tasks import get_task

    root = tmp_path_factory.mktemp("world")
    clock = Clock()
    runner = R.Runner(None, "W1", root=root, order=["KG", "G", "K"], clock=clock, preview="sync")
    runner.handle(R.Next())  # practice, K-GUI
    task = runner.view()["task"]
    spec, scene = get_task(task), build_scene(task)
    grasp = spec.natural_keyframes[0]
    q = [np.array(scene.home_qpos, float)]
    seen = {}

    def guide(pos, hand, seconds=1.0):
        goal = scene.kin.wrap(scene.kin.ik(np.asarray(pos, float), np.asarray(grasp.orientation), q[0]).qpos)
        n = int(seconds * 30)
        for i in range(1, n + 1):
            clock.t += 1 / 30
            runner.handle(R.RobotState((q[0] + (goal - q[0]) * i / n).tolist(), hand=hand))
        q[0] = goal

    def wait(seconds):
        for _ in range(int(seconds * 30)):
            clock.t += 1 / 30
            runner.tick()

    seen["start"] = _cup(runner.view())
    runner.handle(R.DemonstrationStarted())
    guide(np.add(grasp.position, [0, 0, 0.08]), "open")
    guide(grasp.position, "open")
    seen["before_close"] = _cup(runner.view())
    runner.handle(R.HandToggled(hand="closed"))
    wait(1.0)
    runner.handle(R.KeyframeRecorded(*scene.tool_pose(q[0]), qpos=q[0].tolist()))
    lift = np.add(grasp.position, [0.05, 0.1, 0.12])
    guide(lift, "closed", 1.5)
    seen["lifted"] = _cup(runner.view())
    seen["tool_lifted"] = scene.tool_pose(q[0])[0]
    runner.handle(R.HandToggled(hand="open"))
    wait(2.0)
    seen["released"] = _cup(runner.view())
    wait(2.0)
    seen["later"] = _cup(runner.view())
    runner.handle(R.DemonstrationEnded())
    runner.handle(R.OpenEditor())
    natural_skill(runner.handle, spec, len(runner.skill.keyframes))  # the task's natural skill, small boxes
    results = []
    runner.subscribe(lambda n: results.append(n) if n.kind in ("preview_planned", "preview_result") else None)
    runner.handle(R.PreviewRequest())
    clock.t += 10  # watching it
    runner.handle(R.GuiSelect(1))
    runner.handle(R.HandToggled(hand="open"))  # let go of the cup while lifting it
    runner.handle(R.PreviewRequest())
    clock.t += 10
    runner.handle(R.Note("watched the preview"))
    runner.close()
    from study.log import SessionHistory

    h = SessionHistory.read(runner.folder)
    return {"history": h, "seen": seen, "notices": results, "folder": runner.folder, "spec": spec}


def test_the_cup_follows_the_closed_hand_and_stays_put_when_released(session):
    s = session["seen"]
    assert np.allclose(s["before_close"], s["start"], atol=0.005)  # the open hand around it: it stands
    # carried: the cup rose with the hand (about the lift) and is near the tool
    assert s["lifted"][2] > s["start"][2] + 0.08, s["lifted"]
    assert np.linalg.norm(s["lifted"] - s["tool_lifted"]) < 0.08
    # released: it fell back to the table (the cup's centre a half-height above it) and stayed
    cup = next(o for o in session["spec"].objects if o.name == "cup")
    assert abs(s["released"][2] - cup.size[1]) < 0.01, s["released"]
    assert np.linalg.norm(s["released"] - s["later"]) < 1e-3


def test_object_poses_are_logged_while_they_move_and_only_then(session):
    from study.log.records import WorldObjectsRecord

    h = session["history"]
    recs = [r for r in h.records if isinstance(r, WorldObjectsRecord)]
    assert recs and recs[0].event == "reset" and recs[0].phase == "practice"
    assert set(recs[0].objects) >= {"cup"} and recs[0].task == "practice"
    moved = [r for r in recs if r.event == "moved"]
    assert len(moved) > 20  # the carry, at the robot state's rate
    for r in moved:
        for p in r.objects.values():
            assert len(p["pos"]) == 3 and abs(np.linalg.norm(p["quat"]) - 1) < 1e-3
    # nothing is logged while the world rests: the last 2 s of waiting after the cup settled
    t_later = max(r.t_mono for r in h.records if type(r).__name__ == "KinestheticRecord"
                  and r.event == "demonstration_ended")
    quiet = [r for r in moved if t_later - 1.9 < r.t_mono <= t_later]
    assert not quiet, [r.t_mono for r in quiet]
    # the carried cup's logged height follows the robot states' times (poses at the states' rate)
    ts = np.array([r.t_mono for r in moved if "cup" in r.objects])
    assert np.median(np.diff(ts)) <= 1 / 30 + 1e-6


def test_a_preview_is_an_execution_and_the_page_says_what_happened(session):
    from study.log.records import PreviewRecord
    from study.teach.reasons import preview_outcome

    kinds = [n.kind for n in session["notices"]]
    assert kinds == ["preview_planned", "preview_result"] * 2  # the plan is announced before its execution
    results = [r for r in session["history"].records if isinstance(r, PreviewRecord) and r.event == "result"]
    good, dropped = results[-2], results[-1]
    assert good.plan["success"] and good.execution["done"], good.execution
    ok, idx, text = preview_outcome(good.to_dict())
    assert ok and "stands on it" in text
    ex = good.execution
    assert len(ex["times"]) == len(ex["qpos"]) == len(ex["hand"]) > 30
    assert "cup" in ex["objects"] and len(ex["objects"]["cup"]) == len(ex["times"])
    # the executed cup ends where the goal wanted it: up off the table and down again
    z = np.array(ex["objects"]["cup"])[:, 2]
    assert z.max() > z[0] + 0.05 and abs(z[-1] - z[0]) < 0.01
    # the hand opened while lifting: the plan still reaches every keyframe, the page does not call it a success
    assert dropped.plan["success"] and not dropped.execution["done"]
    ok, idx, text = preview_outcome(dropped.to_dict())
    assert not ok and "the task was not done" in text and dropped.execution["summary"] in text


def test_replay_and_export_move_the_objects(session, tmp_path, monkeypatch):
    pytest.importorskip("rerun")
    monkeypatch.setenv("HOME", str(tmp_path))
    from study.export.foxglove import export_foxglove
    from study.export.timeline import read_timeline
    from study.replay import convert

    res = convert(session["folder"], save=tmp_path / "w.rrd")
    assert res.counts.get("object_poses", 0) > 20
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for ch in RrdReader(str(tmp_path / "w.rrd")).stream():
        rb = ch.to_record_batch()
        if any("Transform3D:translation" in n for n in rb.schema.names):
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    assert max(n for e, n in rows.items() if e.endswith("practice/objects/cup")) > 20
    assert rows.get("/world/preview_objects/cup", 0) > 30  # the executed preview's cup
    out = export_foxglove(read_timeline(session["folder"]), tmp_path / "w.foxglove.mcap")
    assert out.messages["/world/objects"] > 20 and out.messages["/preview/objects"] > 30


def test_the_page_plays_the_plan_at_once_then_the_execution_then_the_words():
    from study.teach.preview_motion import HOLD_S, PreviewMotion

    plan = {"times": [0.0, 1.0, 2.0], "qpos": [[0.0] * 6, [1.0] * 6, [2.0] * 6],
            "hand_events": [[1.0, "closed"]]}
    m = PreviewMotion(7, plan, t0=100.0)
    assert m.moves
    q, hand, poses = m.at(100.5)  # the planned arm plays before the execution is here; no objects yet
    assert np.allclose(q, 0.5) and hand == "open" and poses is None
    assert not m.finished(103.0)  # played, but the result is not here: held at the end
    times = [0.0, 1.0, 2.0, 3.0]
    ex = {"times": times, "qpos": [[0.0] * 6, [0.9] * 6, [1.9] * 6, [1.9] * 6], "hand": ["open", "closed",
                                                                                        "closed", "open"],
          "objects": {"cup": [[0, 0, 0.05, 1, 0, 0, 0], [0, 0, 0.05, 1, 0, 0, 0], [0, 0, 0.2, 1, 0, 0, 0],
                              [0, 0, 0.05, 1, 0, 0, 0]]}}
    m.attach({"plan": plan, "execution": ex}, (False, 1, "words"))
    q, hand, poses = m.at(102.0)  # the executed arm and the objects from the moment reached
    assert np.allclose(q, 1.9) and hand == "closed" and poses["cup"]["pos"][2] == 0.2
    assert not m.finished(102.5) and m.finished(103.0)  # the execution's settling is played too
    assert not m.over(103.0) and m.over(103.0 + HOLD_S)
