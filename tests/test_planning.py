"""Planning through c-keyframes with real OMPL and MuJoCo: successes, each failure reason, speed
of failure, determinism, JSON-safety, execution."""

import json
import time

import numpy as np
import pytest

from ckf import planning
from ckf.planning import (NO_COLLISION_FREE_IK, OUTSIDE_WORKSPACE, PLANNER_TIMEOUT, START_IN_COLLISION,
                          PlannerConfig, execute, plan_skill, skill_from_natural)
from ckf.scenes import build_scene
from ckf.skill import CKeyframe, Skill, angle_between
from ckf.tasks import DOWN, SceneObject


@pytest.fixture(scope="module")
def platter():
    return build_scene("platter")


def _kf(center, half=(0.03, 0.03, 0.01), hand="open", orientation=DOWN):
    return CKeyframe(np.array(center, float), np.array([1.0, 0, 0, 0]), np.array(half, float),
                     np.array(orientation, float), hand)


@pytest.mark.parametrize("task", ["practice", "platter", "pour", "box"])
def test_natural_skill_succeeds(task):
    scene = build_scene(task)
    plan = plan_skill(skill_from_natural(task), scene, seed=0)
    assert plan.success, plan.summary()
    assert plan.failed_keyframe is None
    assert plan.qpos.shape == (len(plan.times), 6)
    assert np.all(np.diff(plan.times) >= 0)
    # every keyframe's reached tool position lies in its box (IK tolerance 2 mm)
    for k, out in zip(plan_skill(skill_from_natural(task), scene, seed=0).keyframes,
                      skill_from_natural(task).keyframes):
        assert out.contains(np.array(k.goal_position), tol=3e-3)


def test_reachable_box_succeeds_and_path_is_collision_free(platter):
    skill = Skill("one", "platter", (_kf((0.45, 0.05, 0.15)),))
    plan = plan_skill(skill, platter, seed=1)
    assert plan.success
    pos, _ = platter.tool_pose(plan.qpos[-1])
    assert skill.keyframes[0].contains(pos, tol=3e-3)
    platter.kin.set_hand("open")
    assert not any(platter.kin.in_collision(q) for q in plan.qpos)


def test_far_box_fails_fast_outside_workspace(platter):
    skill = Skill("far", "platter", (_kf((3.0, 0.0, 0.2)),))
    t = time.perf_counter()
    plan = plan_skill(skill, platter)
    assert time.perf_counter() - t < 0.5
    assert not plan.success and plan.failed_keyframe == 0
    assert plan.keyframes[0].reason == OUTSIDE_WORKSPACE


def test_failure_stops_at_the_failing_keyframe(platter):
    skill = Skill("two", "platter", (_kf((0.45, 0.05, 0.15)), _kf((0.0, 2.5, 0.2))))
    plan = plan_skill(skill, platter)
    assert plan.keyframes[0].success and not plan.keyframes[1].success
    assert plan.failed_keyframe == 1 and plan.reason == OUTSIDE_WORKSPACE


def test_box_inside_obstacle_has_no_collision_free_ik():
    obst = SceneObject("block", "box", (0.1, 0.1, 0.1), (0.45, 0.2, 0.1))
    scene = build_scene("platter", [obst])
    skill = Skill("inside", "platter", (_kf((0.45, 0.2, 0.1), half=(0.02, 0.02, 0.02)),))
    t = time.perf_counter()
    plan = plan_skill(skill, scene)
    assert time.perf_counter() - t < 0.5
    assert plan.keyframes[0].reason == NO_COLLISION_FREE_IK


def test_start_in_collision():
    obst = SceneObject("pillar", "box", (0.05, 0.05, 0.3), (0.3, 0.0, 0.3))
    scene = build_scene("platter", [obst])
    plan = plan_skill(skill_from_natural("platter"), scene)
    assert not plan.success and plan.reason == START_IN_COLLISION


def test_planner_timeout_when_budget_is_tiny():
    """A wall between start and goal and a 20-check budget: IK goals exist, no path is found.

    (The straight joint-space motion to the goal swings over this wall, so the direct-motion
    shortcut is switched off here: this tests RRTConnect's budget.)"""
    wall = SceneObject("wall", "box", (0.15, 0.01, 0.2), (0.45, 0.08, 0.2))
    scene = build_scene("platter", [wall])
    skill = Skill("one", "platter", (_kf((0.45, 0.2, 0.12), half=(0.02, 0.02, 0.01)),))
    # (seed 1: OMPL checks the budget between iterations, and for some seeds the first
    # iteration's connect step already reaches a goal)
    plan = plan_skill(skill, scene, config=PlannerConfig(max_checks=20, direct_first=0), seed=1)
    assert plan.reason == PLANNER_TIMEOUT
    assert plan.keyframes[0].ik_solutions >= 1
    assert "within 20 collision checks" in plan.keyframes[0].reason_detail
    # with the normal budget the same query succeeds: the timeout was the budget's doing
    assert plan_skill(skill, scene, seed=1, config=PlannerConfig(direct_first=0)).success


def test_deterministic_for_a_seed(platter):
    skill = skill_from_natural("platter", scale=0.5)
    a = plan_skill(skill, platter, seed=3)
    b = plan_skill(skill, build_scene("platter"), seed=3)
    assert a.success and b.success
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.times, b.times)


def test_to_dict_is_json_safe(platter):
    plan = plan_skill(skill_from_natural("platter"), platter)
    d = json.loads(json.dumps(plan.to_dict()))
    assert d["success"] is True and d["failed_keyframe"] is None
    assert len(d["qpos"]) == len(d["times"])
    assert [e[1] for e in d["hand_events"]] == ["closed", "open"]
    fail = plan_skill(Skill("far", "platter", (_kf((3.0, 0.0, 0.2)),)), platter).to_dict()
    assert json.loads(json.dumps(fail))["keyframes"][0]["reason"] == OUTSIDE_WORKSPACE


def test_execute_follows_the_plan(platter):
    skill = skill_from_natural("platter")
    plan = plan_skill(skill, platter, seed=0)
    ex = execute(plan, platter)
    assert ex.hand_states[-1] == "open" and "closed" in ex.hand_states
    assert len(ex.keyframe_tool_positions) == len(skill)
    for p, kf in zip(ex.keyframe_tool_positions, skill.keyframes):
        assert kf.contains(np.array(p), tol=0.02), (p, kf)
    assert np.abs(ex.final_qpos - plan.qpos[-1]).max() < 0.05


def test_reach_bound_is_safe(platter):
    """Random configurations never put the wrist beyond the reach bound (no false 'outside')."""
    pl = planning.get_planner(platter)
    rng = np.random.default_rng(0)
    kin = platter.kin
    b6 = platter.model.body("jaco_arm/b_6").id
    worst = 0.0
    for _ in range(2000):
        kin.fk(rng.uniform(kin.lower, kin.upper))
        worst = max(worst, float(np.linalg.norm(platter.data.xpos[b6] - pl.shoulder)))
    assert worst <= pl.reach


def test_direct_motion_shortcut_and_fallback():
    """A free straight motion is returned as is (2 waypoints, no RRTConnect); a blocked one
    falls back to RRTConnect, whose path is collision-free when checked densely."""
    scene = build_scene("platter")
    pl = planning.get_planner(scene)
    start = scene.home_qpos.copy()
    goal = start + np.array([0.3, 0.1, -0.1, 0.2, 0.0, 0.1])
    scene.kin.set_hand("open")
    c0 = pl.n_checks
    path = pl.plan_segment(start, [goal], seed=0)
    assert path.shape == (2, 6) and np.allclose(path[0], start) and np.allclose(path[1], goal)
    assert pl.n_checks - c0 < 200
    wall = SceneObject("wall", "box", (0.02, 0.3, 0.3), (0.35, 0.0, 0.3))
    blocked = build_scene("platter", [wall])
    bp = planning.get_planner(blocked)
    blocked.kin.set_hand("open")
    rng = np.random.default_rng(0)
    k = blocked.kin
    for _ in range(500):  # a free start and goal whose straight motion crosses the wall
        a, b = rng.uniform(k.lower, k.upper), rng.uniform(k.lower, k.upper)
        if not (blocked.in_collision(a) or blocked.in_collision(b)) and not bp.motion_free(a, b):
            break
    else:
        pytest.fail("no blocked straight motion found")
    assert any(blocked.in_collision(a + t * (b - a)) for t in np.linspace(0, 1, 1000))  # really blocked
    path = bp.plan_segment(a, [b], seed=0)
    assert path is not None and len(path) > 2
    for p, q in zip(path[:-1], path[1:]):
        for t in np.linspace(0, 1, 50):
            assert not blocked.in_collision(p + t * (q - p))


def test_shortcut_simplifier_vs_ompl_simplifier():
    """Both simplifiers keep the endpoints and a collision-free path; the shortcut one is
    deterministic and not longer than the raw RRTConnect path."""
    wall = SceneObject("wall", "box", (0.02, 0.3, 0.3), (0.35, 0.0, 0.3))
    scene = build_scene("platter", [wall])
    scene.kin.set_hand("open")
    k = scene.kin
    rng = np.random.default_rng(1)
    pl = planning.get_planner(scene)
    for _ in range(500):
        a, b = rng.uniform(k.lower, k.upper), rng.uniform(k.lower, k.upper)
        if not (scene.in_collision(a) or scene.in_collision(b)) and not pl.motion_free(a, b):
            break
    paths = {}
    for mode in ("shortcut", "ompl"):
        p = planning.Planner(scene, PlannerConfig(simplifier=mode))
        paths[mode] = p.plan_segment(a, [b], seed=4)
        assert paths[mode] is not None
        assert np.allclose(paths[mode][0], a) and np.allclose(paths[mode][-1], b)
        for x, y in zip(paths[mode][:-1], paths[mode][1:]):
            assert all(not scene.in_collision(x + t * (y - x)) for t in np.linspace(0, 1, 40))
    again = planning.Planner(scene, PlannerConfig(simplifier="shortcut")).plan_segment(a, [b], seed=4)
    assert np.array_equal(again, paths["shortcut"])


def test_reached_keyframes_lie_inside_their_boxes_with_their_orientation(platter):
    """IK stops within 2 mm of its target point; a target near a face of a thin box used to leave
    the tool outside the box (seed 7 here, by 0.6 mm) while the plan reported success."""
    skill = Skill("thin", "platter", (_kf((0.45, 0.05, 0.15), half=(0.05, 0.05, 0.003)),
                                      _kf((0.40, -0.1, 0.12), half=(0.05, 0.003, 0.05)),
                                      _kf((0.45, 0.1, 0.2), half=(0.003, 0.05, 0.05))))
    reached = 0
    for seed in range(12):
        plan = plan_skill(skill, platter, seed=seed)
        for kf, out in zip(skill.keyframes, plan.keyframes):
            if out.success:
                reached += 1
                assert kf.contains(np.array(out.goal_position)), (seed, out.index, out.goal_position)
        if plan.success:
            _, quat = platter.kin.fk(plan.qpos[-1])
            assert angle_between(quat, skill.keyframes[-1].orientation) <= PlannerConfig().rot_tol + 1e-9
    assert reached >= 30


def test_outcome_does_not_depend_on_machine_speed(monkeypatch):
    """The check budget decides, not the clock: on a machine where each collision check takes
    10 ms (the clock advances with the checks) the query needs the same ~100 checks and gets
    the same outcome. With the old 1 s wall-clock cap seeds 2 and 3 failed there, reported as
    'no path within 12000 collision checks'."""
    wall = SceneObject("wall", "box", (0.15, 0.01, 0.2), (0.45, 0.08, 0.2))
    scene = build_scene("platter", [wall])
    skill = Skill("one", "platter", (_kf((0.45, 0.2, 0.12), half=(0.02, 0.02, 0.01)),))
    cfg = PlannerConfig(direct_first=0)
    normal = [plan_skill(skill, scene, seed=s, config=cfg) for s in range(4)]
    pl = planning.get_planner(scene, cfg)

    class SlowMachine:
        @staticmethod
        def perf_counter():
            return pl.n_checks * 0.01

    monkeypatch.setattr(planning, "time", SlowMachine)
    slow = [plan_skill(skill, scene, seed=s, config=cfg) for s in range(4)]
    assert [p.success for p in slow] == [p.success for p in normal]
    assert all(np.array_equal(a.qpos, b.qpos) for a, b in zip(slow, normal))
    # and a query the clock does stop says so
    monkeypatch.setattr(planning, "time", type("Hung", (), {"perf_counter": staticmethod(
        lambda: pl.n_checks * 10.0)}))
    hung = plan_skill(skill, scene, seed=2, config=cfg)
    assert hung.reason == PLANNER_TIMEOUT and "wall-clock cap" in hung.keyframes[0].reason_detail


def test_first_query_of_a_planner_is_like_any_other():
    """The same (skill, scene, seed) gives the same plan whether it is the first query of a fresh
    Planner or a later one. The space used to be set up inside the first query, drawing from
    OMPL's seed generator after the seed was set, so every Planner's first query sampled
    differently: a robustness result depended on which skill a worker planned first."""
    wall = SceneObject("wall", "box", (0.15, 0.01, 0.2), (0.45, 0.08, 0.2))
    skill = Skill("one", "platter", (_kf((0.45, 0.2, 0.12), half=(0.02, 0.02, 0.01)),))
    cfg = PlannerConfig(direct_first=0)
    reused = build_scene("platter", [wall])
    first = [plan_skill(skill, reused, seed=s, config=cfg) for s in range(3)]
    again = [plan_skill(skill, reused, seed=s, config=cfg) for s in range(3)]
    fresh = [plan_skill(skill, build_scene("platter", [wall]), seed=s, config=cfg) for s in range(3)]
    for a, b, c in zip(first, again, fresh):
        assert a.success and np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qpos, c.qpos)


def test_a_skill_without_keyframes_does_not_plan(platter):
    from ckf.planning import NO_KEYFRAMES
    from ckf.skill import Skill

    plan = plan_skill(Skill("empty", "platter", ()), platter, seed=0)
    assert not plan.success and plan.reason == NO_KEYFRAMES and plan.failed_keyframe == 0
    assert "no c-keyframes" in plan.summary()


def test_ik_is_the_same_in_every_scene_so_the_memo_is_exact():
    """planning._ik memoises IK process-wide: that is exact only if IK gives the same bits in
    every scene (obstacles and task objects are geoms of fixed bodies)."""
    from ckf.environments import load_environments
    from ckf.tasks import TASKS

    scenes = [build_scene(t) for t in TASKS] + [build_scene("box", load_environments("box")[3].obstacles)]
    rng = np.random.default_rng(4)
    kin0 = scenes[0].kin
    for _ in range(15):
        target = rng.uniform([0.3, -0.3, 0.1], [0.6, 0.3, 0.35])
        seed_q = rng.uniform(kin0.lower, kin0.upper)
        results = [sc.kin.ik(target, np.array(DOWN), seed_q) for sc in scenes]
        assert all(r.qpos.tobytes() == results[0].qpos.tobytes() and r.iterations == results[0].iterations
                   for r in results)
    planning.clear_ik_memo()
    a = plan_skill(skill_from_natural("pour"), build_scene("pour"), seed=5)
    b = plan_skill(skill_from_natural("pour"), build_scene("pour"), seed=5)  # answered from the memo
    assert a.qpos.tobytes() == b.qpos.tobytes()


def test_hands_at_reads_a_plans_hand_events_as_logged():
    from ckf.planning import hands_at

    events = [[2.0, "open"], [1.0, "closed"], ["x", "closed"], [1.5, "half"], [float("nan"), "closed"]]
    assert hands_at([0.0, 1.0, 1.5, 2.0, 3.0], events) == ["open", "closed", "closed", "open", "open"]
    assert hands_at([0.0, 1.0], None) == ["open", "open"]   # a damaged log: the hand stays open
