"""The browser front end's parts without a browser: geometry of face drags, failed previews as
sentences (from a real OMPL plan), the world drawn from the model, and the arm holding still."""

from __future__ import annotations

import numpy as np
import pytest

from study.teach import geometry
from study.teach.reasons import SENTENCES, explain, preview_outcome


def test_face_drag_moves_that_face_only():
    rot = geometry.from_rpy_deg(10, -20, 35)
    c, h = np.array([0.4, 0.1, 0.2]), np.array([0.03, 0.05, 0.02])
    for axis, sign, face, n in geometry.face_centres(c, rot, h):
        c2, h2 = geometry.drag_face(c, rot, h, axis, sign, face + 0.04 * n)
        assert h2[axis] == pytest.approx(h[axis] + 0.02)
        assert np.allclose(np.delete(h2, axis), np.delete(h, axis))
        assert np.allclose(c2 - n * h2[axis], c - n * h[axis])  # the opposite face stayed
        c3, h3 = geometry.drag_face(c, rot, h, axis, sign, face - 1.0 * n)  # through the opposite face
        assert h3[axis] == pytest.approx(0.005)


def test_roll_pitch_yaw_are_world_axes():
    q = geometry.from_rpy_deg(0, 0, 90)
    assert np.allclose(geometry.matrix(q) @ [1, 0, 0], [0, 1, 0], atol=1e-9)
    for rpy in [(10, 20, 30), (-170, 45, 5), (0, -80, 120)]:
        assert np.allclose(geometry.rpy_deg(geometry.from_rpy_deg(*rpy)), rpy, atol=1e-6)
    down = (0.0, 1.0, 0.0, 0.0)
    assert geometry.angle_between(geometry.from_rpy_deg(*geometry.rpy_deg(down)), down) < 1e-9


def test_every_planner_reason_reads_as_a_sentence_with_a_hint():
    from ckf import planning

    for code in (*planning.FAILURE_REASONS, planning.NOT_ATTEMPTED):
        assert code in SENTENCES, code
        s, h = explain(code, 2)
        assert code not in s + h and s.endswith(".") and h
        if code not in (planning.START_IN_COLLISION, planning.NO_KEYFRAMES):  # (neither is about a keyframe)
            assert "keyframe 3" in s.lower()
    s, h = explain("some_new_reason", 0)
    assert "some_new_reason" not in s and "keyframe 1" in s


def test_a_real_failed_plan_names_the_box_and_the_fix():
    from ckf.planning import plan_skill
    from ckf.skill import CKeyframe, Provenance, Skill

    far = CKeyframe((1.6, 0.0, 0.2), (1, 0, 0, 0), (0.02, 0.02, 0.02), (0.0, 1.0, 0.0, 0.0), "open")
    near = CKeyframe((0.45, 0.0, 0.12), (1, 0, 0, 0), (0.03, 0.03, 0.03), (0.0, 1.0, 0.0, 0.0), "open")
    skill = Skill("t", "practice", (near, far), Provenance(kind="created", source="gui", created=Provenance.now()))
    plan = plan_skill(skill, "practice", seed=1).to_dict()
    ok, idx, text = preview_outcome({"plan": plan})
    assert not ok and idx == 1 and "keyframe 2" in text and "closer to the robot" in text
    assert plan["reason"] not in text
    ok, idx, text = preview_outcome({"plan": None, "error": "the skill has no c-keyframes yet"})
    assert not ok and "Create a keyframe" in text


def test_world_is_the_models_geometry_posed_by_forward_kinematics():
    import viser

    from ckf.scenes import build_scene
    from study.teach.world import World

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        w = World(server.scene, "pour")
        scene = build_scene("pour")
        q = np.array(scene.home_qpos) + 0.3
        w.pose(q, "closed")
        scene.kin.set_qpos(q)
        scene.kin.set_hand("closed")
        import mujoco
        mujoco.mj_kinematics(scene.model, scene.data)
        for b in w.arm_bodies:
            assert np.allclose(w.frames[b].position, scene.data.xpos[b])
        tool, _ = w.fk(q)
        assert np.allclose(tool, scene.tool_pose(q)[0])
        assert len(w.arm_bodies) >= 9 and len(w.nodes) > len(w.arm_bodies)
        w.remove()
    finally:
        server.stop()


def test_the_arm_holds_exactly_still_with_no_input(tmp_path):
    """60 s of session time in kinesthetic teaching, 30 loop steps a second, nothing dragged."""
    from study import runner as R
    from study.log import read_session
    from study.teach.app import Frontend

    t = [0.0]
    runner = R.Runner(None, "S3", root=tmp_path, order=["K", "G", "KG"], clock=lambda: t[0], preview="off")
    runner.handle(R.Next())
    runner.handle(R.Next())  # teaching K
    fe = Frontend(runner)
    fe.start()
    try:
        q0 = fe.world.qpos.copy()
        for _ in range(60 * 30):
            t[0] += 1 / 30
            fe.step()
        assert np.max(np.abs(fe.world.qpos - q0)) <= 1e-3
        assert np.array_equal(fe.world.qpos, q0)
    finally:
        fe.close()
        runner.close()
    log = read_session(runner.folder)
    assert log.channel("/robot/state") == []
    ticks = [m for m in log.where("/timer", event="tick") if m["condition"] == "K"]
    assert 59 <= len(ticks) <= 61  # the loop did advance the runner's timer meanwhile


def test_the_page_loop_goes_on_while_the_runner_is_busy(tmp_path):
    """While another thread holds the runner (learning after End demonstration), a loop step
    does not wait for it, joints reported meanwhile are kept and reach the log afterwards."""
    import threading

    from study import runner as R
    from study.log import read_session
    from study.teach.app import Frontend

    runner = R.Runner(None, "S4", root=tmp_path, order=["K", "G", "KG"], preview="off")
    runner.handle(R.Next())  # practice K
    fe = Frontend(runner)
    fe.start()
    held, release = threading.Event(), threading.Event()

    def busy() -> None:
        with runner.unless_busy() as free:
            assert free
            held.set()
            release.wait(30)

    try:
        holder = threading.Thread(target=busy)
        holder.start()
        assert held.wait(10)
        q = (np.asarray(fe.world.qpos) + 0.05).tolist()
        stepper = threading.Thread(target=lambda: (fe.step(), fe.send_qpos(q, True), fe.step()))
        stepper.start()
        stepper.join(10)
        assert not stepper.is_alive(), "the page's loop waited for the busy runner"
        assert fe.busy and fe._pending_qpos is not None
        release.set()
        holder.join(10)
        fe.step()
        assert not fe.busy and fe._pending_qpos is None
    finally:
        release.set()
        fe.close()
        runner.close()
    states = read_session(runner.folder).channel("/robot/state")
    assert len(states) == 1 and np.allclose(states[0]["qpos"], q)


def test_the_warning_names_the_time_left_in_words():
    from study.session.timer import time_phrase

    assert [time_phrase(s) for s in (60, 540.0004, 90, 8, 1, 0.4)] == [
        "1 minute", "9 minutes", "1 minute 30 seconds", "8 seconds", "1 second", "0 seconds"]


def test_labels_of_boxes_side_by_side_do_not_overlap():
    """Issue 22: labels of neighbouring boxes lay on top of each other until unreadable."""
    from study.teach.boxes import LABEL_CLEAR_M, LABEL_STEP_M, label_spots

    kf = {"rotation": [1.0, 0.0, 0.0, 0.0], "half_extents": [0.04, 0.04, 0.04]}
    kfs = [dict(kf, center=[0.45 + 0.01 * i, 0.0, 0.12]) for i in range(5)] + [dict(kf, center=[0.45, 0.4, 0.12])]
    spots = label_spots(kfs, selected=None)
    for i in range(len(spots)):
        for j in range(i):
            a, b = spots[i], spots[j]
            assert np.linalg.norm(a[:2] - b[:2]) >= LABEL_CLEAR_M or abs(a[2] - b[2]) >= LABEL_STEP_M - 1e-9
    assert np.allclose(spots[5], [0.45, 0.4, 0.12 + 0.04 + 0.04])  # alone: just above its box
    assert label_spots(kfs, selected=5)[5][2] > spots[5][2]  # the selected one above its rings
