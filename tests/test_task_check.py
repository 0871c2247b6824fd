"""The task predicates (ckf.task_check) on hand-made tool poses: rim, tilt, lip, lid, grasp."""

import math

import numpy as np
import pytest

from ckf import task_check as T
from ckf.goals.lid_check import LidChecker
from ckf.goals.place import PlaceChecker
from ckf.goals.pour import PourChecker
from ckf.tasks import DOWN, GRASP_Z, PUSH, SIDE, TASKS, get_task

START = (0.3, 0.0, 0.35)  # about the tool position at the home pose


def pose(p, q, hand):
    return T.Pose(np.array(p, float), T.quat_matrix(q), hand)


def rot_x(deg):
    a = math.radians(deg)
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def platter_run(dx, z=0.105, hand_at_grasp="closed", release="open"):
    grasp = pose((0.35, -0.25, GRASP_Z), DOWN, hand_at_grasp)
    place = pose((0.5 + dx, 0.2, z), DOWN, release)
    return T.check_poses("platter", START, [grasp, pose((0.42, 0.0, 0.22), DOWN, hand_at_grasp), place])


def test_cup_just_inside_and_just_outside_the_rim():
    rim = TASKS["platter"].goal.radius
    assert platter_run(rim - 0.005).done
    out = platter_run(rim + 0.005)
    assert not out.done and "outside the platter" in out.reason and out.keyframe == 2


def test_cup_released_too_high_or_pushed_into_the_platter():
    assert not platter_run(0.0, z=0.105 + 0.05).done
    low = platter_run(0.0, z=0.105 - 0.04)
    assert not low.done and "below" in low.reason


def test_hand_never_closing_or_never_opening_does_no_task():
    never = platter_run(0.0, hand_at_grasp="open")
    assert not never.done and "never" in never.reason
    kept = platter_run(0.0, release="closed")
    assert not kept.done and "still in the hand" in kept.reason


def test_grasp_only_when_the_hand_is_at_the_cup():
    miss = T.check_poses("platter", START, [pose((0.45, -0.25, GRASP_Z), DOWN, "closed"),
                                            pose((0.5, 0.2, 0.105), DOWN, "open")])
    assert not miss.done and "cm from the cup" in miss.reason


def test_released_upright_vs_tilted():
    task = get_task("platter")
    checker = PlaceChecker(task, task.goal)
    cup = task.object("cup")
    centre = np.array([0.5, 0.2, 0.02 + 0.05])
    assert checker.judge(cup, centre, np.eye(3), 0).done
    tilted = checker.judge(cup, centre, rot_x(40), 0)
    assert not tilted.done and "tilted" in tilted.reason


@pytest.mark.parametrize("tilt, poured", [(80, None), (120, True)])
def test_pour_tilted_80_vs_120_degrees(tilt, poured):
    task = get_task("pour")
    cup = task.object("cup")
    rot = rot_x(-tilt)  # top towards +y
    lip0 = T.lip_point(cup, np.zeros(3), rot)
    centre = np.array([0.5, -0.12, 0.16]) - lip0  # lip over the bowl's centre
    v = PourChecker(task, task.goal).judge(cup, centre, rot, 2)
    assert (v is None) if poured is None else v.done


def test_pour_with_the_lip_beside_the_bowl_spills():
    task = get_task("pour")
    cup = task.object("cup")
    rot = rot_x(-110)
    centre = np.array([0.5, -0.12 - 0.2, 0.16]) - T.lip_point(cup, np.zeros(3), rot)
    v = PourChecker(task, task.goal).judge(cup, centre, rot, 2)
    assert not v.done and "spilled" in v.reason


def test_natural_pour_poses_pour_into_the_bowl():
    nk = TASKS["pour"].natural_keyframes
    poses = [pose(k.position, k.orientation, k.hand) for k in nk]
    assert T.check_poses("pour", START, poses).done
    k = next(i for i, n in enumerate(nk) if n.label == "pour into bowl")
    away = poses[:k] + [pose(np.array(nk[k].position) + [0, 0.4, 0], nk[k].orientation, "closed")] + poses[k + 1:]
    v = T.check_poses("pour", START, away)
    assert not v.done and "spilled" in v.reason


def test_lid_open_vs_closed():
    nk = TASKS["box"].natural_keyframes
    behind, push, press = (pose(k.position, k.orientation, k.hand) for k in nk)
    assert T.check_poses("box", START, [behind, push, press]).done
    # stopping just behind the lid leaves it open (the hand's fingers reach 2.4 cm past the
    # tool point in x with PUSH)
    short = pose((0.37, -0.22, 0.24), PUSH, "closed")
    v = T.check_poses("box", START, [behind, short])
    assert not v.done and "never pushed" in v.reason
    # pushing it only a few degrees, short of its balance, leaves it standing
    nudge = pose((0.39, -0.22, 0.24), PUSH, "closed")
    v = T.check_poses("box", START, [behind, nudge])
    assert not v.done and "only" in v.reason
    # coming over the top from the front does not push it shut
    over = [pose((0.5, -0.22, 0.40), SIDE, "closed"), push, press]
    assert not T.check_poses("box", START, over).done
    # beside the lid (40 cm sideways) does nothing
    beside = [behind, pose(np.array(nk[1].position) + [0, 0.4, 0], PUSH, "closed")]
    assert not T.check_poses("box", (0.3, 0.4, 0.35), [pose(np.array(nk[0].position) + [0, 0.4, 0], SIDE,
                                                               "closed")] + beside[1:]).done


def test_practice_edge_strip():
    grasp = pose((0.35, -0.25, GRASP_Z), DOWN, "closed")
    on = T.check_poses("practice", START, [grasp, pose((0.6, 0.2, 0.085), DOWN, "open")])
    off = T.check_poses("practice", START, [grasp, pose((0.5, 0.2, 0.085), DOWN, "open")])
    assert on.done and not off.done and "off the marked table edge" in off.reason


def test_region_fraction_giant_box_scores_below_natural():
    from ckf.planning import skill_from_natural

    nat = skill_from_natural("platter")
    giant = nat.__class__("giant", "platter", tuple(k.replace(half_extents=np.array([0.5, 0.5, 0.3]))
                                                    for k in nat.keyframes))
    rng = np.random.default_rng(0)
    assert T.region_fraction("platter", nat, START, rng, 32).fraction == 1.0
    g = T.region_fraction("platter", giant, START, rng, 32)
    assert g.fraction < 0.2 and g.reason


@pytest.mark.parametrize("task", TASKS)
def test_region_fractions_of_many_scenes_at_once_equal_one_call_per_scene(task):
    """region_fractions follows all scenes' samples in one World (goals without obstacles): the
    same RegionResult, reason and keyframe included, as region_fraction scene by scene."""
    from ckf.environments import load_environments
    from ckf.planning import skill_from_natural

    envs = load_environments(task)[:6]
    obstacles = [e.obstacles for e in envs]
    for scale in (0.3, 1.0, 2.5, 6.0):
        skill = skill_from_natural(task, scale=scale)
        batched = T.region_fractions(task, skill, START, [np.random.default_rng([s, 16]) for s in range(6)],
                                     obstacles=obstacles)
        single = [T.region_fraction(task, skill, START, np.random.default_rng([s, 16]), obstacles=obs)
                  for s, obs in enumerate(obstacles)]
        assert batched == single


@pytest.mark.parametrize("task", TASKS)
def test_check_plans_of_many_scenes_at_once_equal_one_check_per_plan(task):
    from ckf.environments import load_environments
    from ckf.planning import plan_skill, skill_from_natural
    from ckf.robustness import plan_tool_paths, start_tool_pose
    from ckf.scenes import build_scene

    envs = load_environments(task)
    # blocker environments and clutter-only ones (with the carried cup in the planner's check,
    # ckf.held, the small platter skill plans in none of the first five blocker environments)
    scenes = [build_scene(task, e.obstacles) for e in envs[:3] + envs[-2:]]
    start = start_tool_pose(scenes[0])
    for scale in (0.5, 2.0):
        plans = [plan_skill(skill_from_natural(task, scale=scale), sc, seed=s) for s, sc in enumerate(scenes)]
        paths = [plan_tool_paths(sc, p) if T.needs_paths(task) and p.success else None for sc, p in zip(scenes, plans)]
        obstacles = [sc.obstacles for sc in scenes]
        single = [T.check_plan(task, p, start, obs, pa) for p, obs, pa in zip(plans, obstacles, paths)]
        assert T.check_plans(task, plans, start, obstacles, paths) == single
        assert any(p.success for p in plans)


def test_every_task_states_a_goal_with_a_checker():
    for t in TASKS.values():
        assert t.goal is not None and T.checker_class(t.goal.kind)
        if t.grasp is not None:
            t.object(t.grasp.object)


def test_an_obstacle_in_the_lids_way_keeps_it_from_closing():
    from ckf.tasks import SceneObject

    nk = TASKS["box"].natural_keyframes
    poses = [pose(k.position, k.orientation, k.hand) for k in nk]
    post = SceneObject("post", "box", (0.02, 0.02, 0.05), (0.52, -0.22, 0.15))
    assert T.check_poses("box", START, poses).done
    v = T.check_poses("box", START, poses, obstacles=[post])
    assert not v.done and "obstacle stops the lid" in v.reason
    beside = SceneObject("beside", "box", (0.02, 0.02, 0.05), (0.52, 0.2, 0.15))
    assert T.check_poses("box", START, poses, obstacles=[beside]).done


def test_a_hand_left_in_the_lids_sweep_holds_it_up():
    """The GUI's default box for the box task (a 5 cm cube at the task area's centre, hand
    open and pointing down): the hand comes down in front of the lid, which falls onto it and
    rests there (MuJoCo: it ends 20-49 degrees from upright); lifting the hand straight up
    afterwards lets it fall shut, pulling the hand back towards the robot drags it open."""
    from study.session.teaching.editor import default_keyframe

    k = default_keyframe("box")
    rest = pose(k.center, k.orientation, k.hand)
    v = T.check_poses("box", START, [rest])
    assert not v.done and "resting on the hand" in v.reason
    up = pose(np.asarray(k.center) + [0.0, 0.0, 0.3], k.orientation, k.hand)
    assert T.check_poses("box", START, [rest, up]).done
    back = pose((0.3, 0.0, 0.35), k.orientation, k.hand)
    v = T.check_poses("box", START, [rest, back])
    assert not v.done and "falls back open" in v.reason


def test_a_fast_push_coasts_over_the_balance_a_slow_one_does_not():
    nk = TASKS["box"].natural_keyframes
    behind = pose(nk[0].position, nk[0].orientation, "closed")
    nudge = pose((0.39, -0.22, 0.24), PUSH, "closed")
    line = np.linspace(behind.position, nudge.position, 9)[1:]
    rots = np.repeat(nudge.matrix[None], len(line), axis=0)
    for duration, closes in ((0.2, True), (20.0, False)):
        times = np.linspace(1.0, 1.0 + duration, len(line))
        world = T.World(get_task("box"), START)
        world.step(0, behind.position[None], behind.matrix[None], "closed", (np.zeros((0, 3)), np.zeros((0, 3, 3))))
        world.time = 1.0
        world.step(1, nudge.position[None], nudge.matrix[None], "closed", (line, rots, times))
        assert bool(world.finish().ok[0]) is closes, duration


def test_hand_points_lie_on_the_models_collision_hulls():
    """The hand points are vertices of the hand's collision meshes, posed as the hand state has
    them: the closed fingers' points are nearer the hand's axis than the open ones'."""
    from ckf.scenes import build_scene

    o, c = T.hand_points("open"), T.hand_points("closed")
    assert o.shape == c.shape and len(o) >= 50
    assert np.allclose(o[:, 2].max(), 0.0, atol=0.005)          # the finger tips end at the tool point
    assert np.hypot(c[:, 0], c[:, 1]).max() < np.hypot(o[:, 0], o[:, 1]).max()
    # every point lies within the hand's bounding box in the compiled model
    sc = build_scene("box")
    sc.kin.set_qpos(np.zeros(6))
    sc.kin.set_hand("open")
    import mujoco

    mujoco.mj_forward(sc.model, sc.data)
    sp, sm = sc.data.site_xpos[sc.kin.site_id], sc.data.site_xmat[sc.kin.site_id].reshape(3, 3)
    world = sp + o @ sm.T
    hand = [g for g in range(sc.model.ngeom) if sc.model.body(sc.model.geom_bodyid[g]).name.startswith("jaco_arm/jaco_hand/")]
    lo = np.min([sc.data.geom_xpos[g] - sc.model.geom_rbound[g] for g in hand], axis=0)
    hi = np.max([sc.data.geom_xpos[g] + sc.model.geom_rbound[g] for g in hand], axis=0)
    assert (world >= lo - 1e-6).all() and (world <= hi + 1e-6).all()


def _lid_outcomes():
    """Every goal sample's lid state for natural and giant box regions, and hand-made poses."""
    from ckf import kfgeom
    from ckf.planning import skill_from_natural
    from study.session.teaching.editor import default_keyframe

    nat = skill_from_natural("box")
    giant = nat.__class__("giant", "box", tuple(k.replace(half_extents=np.array([0.3, 0.3, 0.2]))
                                                for k in nat.keyframes))
    out = []
    for skill in (nat, giant):
        rng = np.random.default_rng(3)
        world = T.World(get_task("box"), START, 16)
        for i, k in enumerate(skill.keyframes):
            world.step(i, kfgeom.sample(k, 16, rng), kfgeom.matrices(k)[1], k.hand)
        ch = world.finish()
        out.append((ch.ok.copy(), ch.code.copy(), ch.kf.copy(), ch.angle.copy()))
    nk = TASKS["box"].natural_keyframes
    k = default_keyframe("box")
    for poses in ([pose(p.position, p.orientation, p.hand) for p in nk], [pose(k.center, k.orientation, k.hand)]):
        world = T.World(get_task("box"), START)
        for i, p in enumerate(poses):
            world.step(i, p.position[None], p.matrix[None], p.hand)
        ch = world.finish()
        out.append((ch.ok.copy(), ch.code.copy(), ch.kf.copy(), ch.angle.copy()))
    return out


def test_the_lids_fast_paths_give_the_step_by_step_answer(monkeypatch):
    """The lid followed many steps at once (`_chunk`) and on Python floats for one or two samples
    (`FEW_SAMPLES`) ends as stepping one step at a time with numpy does."""
    fast = _lid_outcomes()
    monkeypatch.setattr(T, "FEW_SAMPLES", 0)
    monkeypatch.setattr(LidChecker, "_chunk", lambda self, polar, reach, cols, dts, rows: np.zeros(len(rows), bool))
    slow = _lid_outcomes()
    assert any(o[0].any() for o in fast) and any((~o[0]).any() for o in fast)
    for (ok, code, kf, angle), (ok2, code2, kf2, angle2) in zip(fast, slow):
        assert (ok == ok2).all() and (code == code2).all() and (kf == kf2).all()
        assert np.abs(angle - angle2).max() <= 1e-9
