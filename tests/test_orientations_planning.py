"""Planning, robustness and the incremental evaluator on c-keyframes with several orientations
(issue 27), with real MuJoCo scenes and OMPL."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation as R

from ckf.planning import (NO_COLLISION_FREE_IK, OUTSIDE_WORKSPACE, PlannerConfig, get_planner, keyframe_goals,
                          plan_skill, skill_from_natural)
from ckf.robustness import evaluate
from ckf.scenes import build_scene
from ckf.skill import CKeyframe, Skill, angle_between
from ckf.tasks import DOWN, SIDE, SceneObject, TASKS
from test_incremental import apply as apply_plain
from test_incremental import check_edits

#: a slab 16 cm above the target: the arm cannot come down on it from above, but from the side.
#: (At y = -0.2 the side approach no longer plans since the standing cup, 15 cm away at
#: (0.35, -0.25), is an obstacle for the open hand: a pocket under the slab beside the cup.)
SLAB = SceneObject("slab", "box", (0.06, 0.06, 0.02), (0.5, -0.1, 0.28))
UP = np.array([1.0, 0.0, 0.0, 0.0])  # fingers up: the hand upside down under its wrist


def grasp(*orientations, center=(0.5, -0.1, 0.12)):
    return CKeyframe(np.array(center, float), np.array([1.0, 0, 0, 0]), np.full(3, 0.02),
                     np.array(orientations[0], float), "open", tuple(np.array(q, float) for q in orientations))


@pytest.fixture(scope="module")
def blocked():
    return build_scene("platter", (SLAB,))


def test_where_one_orientation_is_blocked_the_other_plans(blocked):
    one = plan_skill(Skill("down", "platter", (grasp(DOWN),)), blocked, seed=0)
    assert not one.success and one.reason == NO_COLLISION_FREE_IK
    for orientations, used in (((DOWN, SIDE), 1), ((SIDE, DOWN), 0)):
        plan = plan_skill(Skill("two", "platter", (grasp(*orientations),)), blocked, seed=0)
        assert plan.success, plan.summary()
        out = plan.keyframes[0]
        assert out.orientation_index == used and plan.to_dict()["keyframes"][0]["orientation_index"] == used
        assert angle_between(np.array(out.goal_quat), np.array(orientations[used])) < 0.021
        again = plan_skill(Skill("two", "platter", (grasp(*orientations),)), blocked, seed=0)
        assert np.array_equal(again.qpos, plan.qpos)  # deterministic


def test_the_goals_are_each_orientations_first_goals_pooled(blocked):
    planner = get_planner(build_scene("platter"))
    home = planner.scene.home_qpos
    two = keyframe_goals(planner, grasp(DOWN, SIDE), 0, 5, home, "open")
    assert two.orientations.count(0) == 2 and two.orientations.count(1) == 2
    for m, q in enumerate((DOWN, SIDE)):
        alone = keyframe_goals(planner, grasp(q), 0, 5, home, "open")
        mine = [g for g, w in zip(two.goals, two.orientations) if w == m]
        assert all(np.array_equal(a, b) for a, b in zip(mine, alone.goals[:2]))


def test_failure_reasons_when_every_orientation_fails():
    planner = get_planner(build_scene("platter"))
    far = keyframe_goals(planner, grasp(DOWN, SIDE, center=(2.5, 0, 0.2)), 0, 0, planner.scene.home_qpos, "open")
    assert far.reason == OUTSIDE_WORKSPACE and "orientation 2" in far.detail
    # under the table: reachable, no collision-free solution with either orientation
    low = keyframe_goals(planner, grasp(DOWN, UP, center=(0.45, 0.0, -0.1)), 0, 0, planner.scene.home_qpos, "open")
    assert low.reason in (NO_COLLISION_FREE_IK, OUTSIDE_WORKSPACE) and not low.goals


def test_every_orientation_must_do_the_task_in_the_goal_region():
    """The goal region is box x orientations: a release that also allows the cup tipped on its side
    fails the samples that take that orientation."""
    skill = skill_from_natural("platter")
    release = next(i for i, kf in enumerate(skill.keyframes) if kf.hand == "open" and i > 0)
    tipped = (R.from_euler("x", 90, degrees=True) * R.from_quat(skill.keyframes[release - 1].orientation,
                                                                  scalar_first=True)).as_quat(scalar_first=True)
    kfs = list(skill.keyframes)
    for i in (release - 1, release):
        kfs[i] = kfs[i].replace(orientations=(kfs[i].orientation, tipped))
    bad = Skill("tipped", "platter", tuple(kfs))
    good = evaluate(skill, "platter", n_jobs=1)
    worse = evaluate(bad, "platter", n_jobs=1)
    assert good.task_successes == 15
    assert worse.task_successes < 15
    assert all(r.task_fraction <= 0.75 for r in worse.results)


# -- the incremental evaluator stays exact with orientation edits -------------------------------------
def _turned(q, vec, deg=70.0):
    v = np.asarray(vec, float)
    if np.linalg.norm(v) < 1e-6:
        v = np.array([0.0, 0.0, 1.0])
    return (R.from_rotvec(np.radians(deg) * v / max(np.linalg.norm(v), 1.0)) * R.from_quat(q, scalar_first=True)
            ).as_quat(scalar_first=True)


def apply(skill, edit):
    op, where, vec = edit
    kfs = list(skill.keyframes)
    i = where % len(kfs)
    k = kfs[i]
    if op == "orient_add" and k.n_orientations < 3:
        kfs[i] = k.orientation_added(_turned(k.orientations[-1], vec))
    elif op == "orient_remove" and k.n_orientations > 1:
        kfs[i] = k.orientation_removed(where % k.n_orientations)
    elif op == "orient_turn":
        j = where % k.n_orientations
        kfs[i] = k.with_orientation(j, _turned(k.orientations[j], vec, 25.0))
    else:
        return apply_plain(skill, edit)
    return Skill(skill.name, skill.task, tuple(kfs))


edits = st.lists(st.tuples(st.sampled_from(["orient_add", "orient_add", "orient_remove", "orient_turn", "move",
                                            "hand", "delete", "insert"]),
                           st.integers(0, 10), st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3)),
                 min_size=1, max_size=4)


@pytest.mark.parametrize("task", list(TASKS))
@settings(max_examples=4, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seq=edits)
def test_incremental_equals_full_evaluation_with_orientation_edits(task, seq):
    check_edits(task, seq, PlannerConfig(), apply)


#: the obstacles of pour-05 in the pour test set stored before 2026-12-22, where this was found
_OLD_POUR_05 = (
    {"name": "blocker", "kind": "box", "size": [0.02, 0.02, 0.01781589493313353],
     "pos": [0.49643978808121514, -0.11960334312516732, 0.2035869230417805]},
    {"name": "clutter_0", "kind": "cylinder", "size": [0.024806686889722367, 0.11389195244011747],
     "pos": [0.6497689969727541, 0.0988569355700756, 0.11389195244011747]},
    {"name": "clutter_1", "kind": "cylinder", "size": [0.04649247942711479, 0.07722404392225407],
     "pos": [0.49025810790554536, 0.10284773321301952, 0.07722404392225407]},
    {"name": "clutter_2", "kind": "box", "size": [0.022462682942180137, 0.03218112001790158, 0.08820083025678235],
     "pos": [0.4109112014703644, 0.12507434965247097, 0.08820083025678235],
     "quat": [0.9998893871217899, 0.0, 0.0, 0.01487324850903372]},
)


def test_a_later_failure_sends_the_plan_back_to_the_other_orientation():
    """The pour tipped to either side (the issue's example): in pour-05 the cup tipped the other
    way is the nearer goal, but from there the arm cannot get back to the last keyframe; the plan
    goes back and pours the natural way instead."""
    from ckf.robustness import planning_seed
    from ckf.tasks import POUR, SceneObject

    # the pour as its natural keyframes stood before issue 21 (grasp, lift, pour, upright),
    # planned for the arm alone (no held cup, ckf.held): the scenario this test was found in
    def kf(c, o, s):
        return CKeyframe(center=np.array(c), rotation=np.array([1.0, 0, 0, 0]), half_extents=np.array(s),
                         orientation=np.array(o), hand="closed")

    k = [kf((0.35, -0.25, 0.095), SIDE, (0.01,) * 3), kf((0.4, -0.25, 0.22), SIDE, (0.05, 0.05, 0.04)),
         kf((0.5, -0.12, 0.2), POUR, (0.04, 0.03, 0.03)), kf((0.48, -0.2, 0.22), SIDE, (0.05, 0.05, 0.04))]
    grasped = R.from_quat(k[1].orientation, scalar_first=True)
    tip = R.from_quat(k[2].orientation, scalar_first=True) * grasped.inv()
    other = (tip.inv() * grasped).as_quat(scalar_first=True)
    i = 4  # pour-05 of the pour test set stored before 2026-12-22 (regenerated since)
    scene = build_scene("pour", tuple(SceneObject.from_dict(o) for o in _OLD_POUR_05))
    get_planner(scene).held = None

    def plan(*orientations):
        kfs = k[:2] + [k[2].replace(orientations=orientations)] + k[3:]
        return plan_skill(Skill("pour", "pour", tuple(kfs)), scene, seed=planning_seed(0, i))

    alone = plan(other)
    assert not alone.success and alone.failed_keyframe == 3
    both = plan(k[2].orientation, other)
    assert both.success and both.keyframes[2].orientation_index == 0
    reversed_ = plan(other, k[2].orientation)
    assert reversed_.success and reversed_.keyframes[2].orientation_index == 1
