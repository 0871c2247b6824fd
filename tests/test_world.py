"""The physical world (ckf.world, issue 21): the cup is a free body held only by a weld that
MuJoCo enforces once closed fingers touch it; poses are reported as the page and the log want."""

import numpy as np
import pytest

from ckf.planning import plan_skill, skill_from_natural
from ckf.scenes import build_scene
from ckf.skill import Skill
from ckf.world import World, execute, world_for


def _plan(skill, task, obstacles=()):
    return plan_skill(skill, build_scene(task, obstacles), seed=0)


def test_world_reports_each_objects_pose_and_holds_nothing_at_the_start():
    w = World("platter")
    poses = w.poses()
    assert list(poses) == ["cup"]
    assert np.allclose(poses["cup"]["pos"], [0.35, -0.25, 0.05], atol=2e-3)
    assert len(poses["cup"]["quat"]) == 4 and not w.held
    assert w.model.joint("cup_free").type == 0  # a free body: its pose is the physics'
    assert w.data.eq_active[w.model.equality("cup_grasp").id] == 0


def test_the_cup_stands_still_while_the_arm_waits():
    w = World("platter")
    before = np.array(w.poses()["cup"]["pos"])
    assert w.settle(0.5)
    assert np.allclose(w.poses()["cup"]["pos"], before, atol=1e-3)


def test_the_natural_place_grasps_carries_and_places_the_cup():
    run = execute(_plan(skill_from_natural("platter"), "platter"), world_for("platter"))
    o = run.outcome
    assert o.done, o.reason
    assert "stands on it" in o.summary
    kinds = [(e.kind, e.keyframe) for e in o.events]
    assert kinds[:2] == [("grasped", 0), ("released", 2)]
    tl = run.timeline
    assert len(tl) > 30 and tl.obj_pos.shape == (len(tl), 1, 3)
    assert tl.poses_at(len(tl) - 1)["cup"]["pos"][2] > 0.02 + 0.045  # standing on the platter
    assert np.linalg.norm(tl.obj_pos[-1, 0, :2] - [0.5, 0.2]) < 0.12


def test_a_hand_that_never_closes_takes_nothing():
    nat = skill_from_natural("platter")
    never = Skill("open", "platter", tuple(k.replace(hand="open") for k in nat.keyframes))
    run = execute(_plan(never, "platter"), world_for("platter"))
    assert not run.outcome.done and "never took hold" in run.outcome.reason


def test_move_arm_drives_the_arm_through_the_physics():
    w = World("box")
    q0 = w.arm_qpos
    q1 = q0 + np.array([0.1, 0, 0, 0, 0, 0])
    w.move_arm(q1, "open", 0.5)
    w.settle(0.5)
    assert np.allclose(w.arm_qpos, q1, atol=0.02)
    assert set(w.poses()) == {"lid"}


def test_the_pours_contents_settle_with_the_obstacles_that_reach_the_cup():
    """The settled balls are keyed by what they depend on: an obstacle that reaches the cup gets its
    own settle whichever world a process built first; one far away shares the empty scene's."""
    from ckf.goals import pour
    from ckf.tasks import SceneObject, get_task

    task = get_task("pour")
    cup = task.object(task.grasp.object)
    x, y, z = cup.pos
    # a box pressing into the cup's wall (it pushes the cup while the balls settle), and one far off
    near = (SceneObject("blocker", "box", (0.01, 0.01, 0.02), (x + cup.size[0], y, z + 0.02)),)
    far = (SceneObject("blocker", "box", (0.01, 0.01, 0.02), (x + 0.3, y + 0.3, z + 0.02)),)
    pour._INITIAL.clear()
    first_near = World("pour", near)._initial.copy()
    empty = World("pour")._initial
    assert World("pour", far)._initial is empty
    assert not np.array_equal(first_near, empty)  # the box moved the cup and its balls
    pour._INITIAL.clear()
    World("pour")
    assert np.array_equal(World("pour", near)._initial, first_near)  # the same, built second
