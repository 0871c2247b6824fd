"""The held cup in the planner's validity check (ckf.held, issue 21): plans carry it clear of the
scene's solids, and the physical world agrees."""

import numpy as np
import pytest

from ckf.held import held_check
from ckf.planning import get_planner, plan_skill, skill_from_natural
from ckf.scenes import build_scene
from ckf.skill import Skill
from ckf.task_check import quat_matrix
from ckf.world import execute, world_for


def test_a_held_cup_collides_with_the_table_but_may_stand_on_it():
    scene = build_scene("platter")
    h = held_check(scene)
    q = np.array(scene.home_qpos)
    p, quat = scene.kin.fk(q)
    rot = quat_matrix(quat)
    half = h.obj.size[1]
    assert h.free(q)  # nothing held: nothing to check
    h.hold(p, rot, p - [0, 0, p[2] - half], np.eye(3))  # standing on the table
    assert h.free(q)
    h.hold(p, rot, p - [0, 0, p[2] - half + 0.01], np.eye(3))  # 1 cm into it
    assert not h.free(q)
    h.release()
    assert h.free(q)


def _held_samples(plan, scene):
    """The plan's joint samples while the hand is closed after the first closing keyframe."""
    closed = [t for t, s in plan.hand_events if s == "closed"]
    opened = [t for t, s in plan.hand_events if s == "open"]
    t0 = closed[0]
    t1 = next((t for t in opened if t > t0), plan.times[-1])
    return plan.qpos[(plan.times > t0) & (plan.times < t1)], t0


def _deepest_real_cup(plan, scene):
    """The deepest (m, < 0: into a solid) the cup, as grasped and at its real size (the check's
    margins taken off), comes to the scene's fixed geoms over the carried part of the plan, and
    how many samples that part has."""
    samples, t_grasp = _held_samples(plan, scene)
    h = held_check(scene)
    p, quat = scene.kin.fk(plan.qpos[np.searchsorted(plan.times, t_grasp)])
    gid = h.model.ngeom - 1
    size, pos = h.model.geom_size[gid].copy(), h.model.geom_pos[gid].copy()
    h.model.geom_size[gid, :2] = h.obj.size
    h.model.geom_pos[gid] = 0.0
    try:
        h.hold(p, quat_matrix(quat), np.array(h.obj.pos), np.eye(3))
        return min(h.clearance(q) for q in samples), len(samples)
    finally:
        h.model.geom_size[gid], h.model.geom_pos[gid] = size, pos
        h.release()


@pytest.mark.parametrize("held", [True, False])
def test_plans_carry_the_cup_clear_of_the_platter(held):
    """A carried keyframe whose box reaches from 1.5 cm inside the platter to 6.5 cm above it: the
    arm alone is free at its centre (the cup 1.5 cm in the platter); with the held cup checked the
    plan goes where the cup clears it. Checked with the real cup's size, at every carried sample."""
    g, lift, place = skill_from_natural("platter").keyframes
    low = place.replace(center=place.center + [0, 0, -0.02], half_extents=np.array([0.01, 0.01, 0.04]),
                        hand="closed")
    scene = build_scene("platter")
    if not held:
        get_planner(scene).held = None  # the planner before ckf.held: the arm alone
    plan = plan_skill(Skill("low", "platter", (g, lift, low, lift, place)), scene, seed=0)
    assert plan.success, plan.reason
    deepest, n = _deepest_real_cup(plan, scene)
    assert n > 10
    if held:  # at most its base's slack and one step of the motion check: under the physics' 5 mm
        from ckf.goals.cup import PENETRATION_LIMIT
        from ckf.held import SLACK

        assert deepest >= -(SLACK + held_check(scene).step) - 2e-4
        assert SLACK + held_check(scene).step < PENETRATION_LIMIT
    else:
        assert deepest < -0.01


def test_the_natural_pour_pours_in_physics():
    plan = plan_skill(skill_from_natural("pour"), build_scene("pour"), seed=0)
    o = execute(plan, world_for("pour"), record=False).outcome
    assert o.done, o.reason


# -- a full cup is carried upright until the pour ------------------------------------------------
#: pour-01 of the pour test set stored before 2026-12-22: a slab hanging at the natural lift pose
#: (the natural pour's planned lift turned the full cup 141 degrees and poured it on the table)
_LIFT_SLAB = ({"name": "blocker", "kind": "box", "size": [0.020016, 0.02, 0.019904],
               "pos": [0.385329, -0.253415, 0.21084]},)


def _cup_tilts(plan, scene):
    """The held cup's tilt (deg) at each plan sample, with the sample's keyframe index (the
    keyframe the arm moves to), from the grasp on; the cup grasped standing upright."""
    kt = np.asarray(plan.keyframe_times)
    t_grasp = [t for t, s in plan.hand_events if s == "closed"][0]
    rot0 = quat_matrix(scene.kin.fk(plan.qpos[np.searchsorted(plan.times, t_grasp)])[1])
    out = []
    for t, q in zip(plan.times, plan.qpos):
        if t <= t_grasp:
            continue
        rot = quat_matrix(scene.kin.fk(q)[1]) @ rot0.T
        out.append((int(np.searchsorted(kt, t - 1e-9)), float(np.degrees(np.arccos(np.clip(rot[2, 2], -1, 1))))))
    return out


@pytest.mark.parametrize("limited", [True, False])
def test_a_full_cup_is_carried_upright_until_the_pour(limited):
    """The natural pour where a slab hangs at the natural lift pose: with the carry tilt
    (ckf.goals.pour.CARRY_TILT_DEG) the planned motions keep the full cup within it up to the
    pour keyframe (index 4), which may tip it; without it the lift's path turns the cup over."""
    from ckf.goals.pour import CARRY_TILT_DEG
    from ckf.tasks import SceneObject

    scene = build_scene("pour", tuple(SceneObject.from_dict(o) for o in _LIFT_SLAB))
    h = held_check(scene)
    saved = h.carry_tilt
    if not limited:
        h.carry_tilt = None
    try:
        plan = plan_skill(skill_from_natural("pour"), scene, seed=0)
    finally:
        h.carry_tilt = saved
    assert plan.success, plan.reason
    tilts = _cup_tilts(plan, scene)
    before = max(t for k, t in tilts if k < 4)
    if limited:
        assert before <= CARRY_TILT_DEG + 0.5  # (the densified samples of checked motions)
        assert max(t for k, t in tilts if k == 4) > 90  # the pour itself tips it
    else:
        assert before > 90


def test_the_tilt_limit_refuses_a_tipped_cup_and_frees_it_after_the_pour():
    from ckf.planning import PlannerConfig
    from ckf.kfgeom import orientation_matrices

    scene = build_scene("pour")
    h = held_check(scene)
    approach, grasp, lift, over, pour, upright = skill_from_natural("pour").keyframes
    plan = plan_skill(Skill("p", "pour", (approach, grasp, lift, over)), scene, seed=0)
    assert plan.success
    q_over = plan.qpos[-1]
    p, quat = scene.kin.fk(q_over)
    h.begin()
    h.hold(p, quat_matrix(quat), p + [0.0, 0.0, -0.04], np.eye(3))
    tipped = q_over.copy()
    tipped[5] += 1.2  # the wrist's last joint turns the side-held cup about a horizontal axis
    assert h.free(tipped)  # nothing limits it yet
    h.limit_tilt(orientation_matrices(over), q_over, PlannerConfig().rot_tol)
    assert h.max_tilt is not None and h.free(q_over) and not h.free(tipped)
    assert not h.motion_free(q_over, tipped)
    h.reached()
    h.limit_tilt(orientation_matrices(pour), q_over, PlannerConfig().rot_tol)  # the pour: free to tip
    assert h.max_tilt is None and h.free(tipped)
    h.reached()
    assert h.poured
    h.limit_tilt(orientation_matrices(over), q_over, PlannerConfig().rot_tol)  # poured: nothing to keep in
    assert h.max_tilt is None
    h.release()


@pytest.mark.parametrize("task", ["platter", "pour"])
def test_the_compiled_walk_visits_the_points_and_answers_as_mujoco_alone(task):
    """ckf._held_kernel proves only points MuJoCo finds clear beyond REACH: random carried motions
    get the same verdicts and the same number of checks with it as with MuJoCo at every point,
    and its bound never exceeds MuJoCo's distance where MuJoCo measures one."""
    from ckf.held import REACH

    scene = build_scene(task)
    h = held_check(scene)
    home = np.array(scene.home_qpos)
    p, quat = scene.kin.fk(home)
    h.hold(p, quat_matrix(quat), np.array(h.obj.pos), np.eye(3))
    k, *packed = h._walker()
    rng = np.random.default_rng(3)
    proved = 0
    for _ in range(120):
        a = home + rng.normal(0, 0.4, 6)
        b = a + rng.normal(0, 0.3, 6)
        with_kernel, alone = [], []
        v1 = h.motion_free(a, b, lambda: with_kernel.append(1))
        h._walker = lambda: None
        v2 = h.motion_free(a, b, lambda: alone.append(1))
        del h._walker
        assert (v1, len(with_kernel)) == (v2, len(alone))
        lb = k.lower_bound(*packed, a)
        c = h.clearance(a)
        assert c >= REACH or lb <= c + 1e-9
        proved += lb >= REACH
    assert proved > 10  # the proof does prove points


def test_the_standing_cup_is_in_the_arms_way_until_the_hand_takes_it(monkeypatch):
    """platter-07: the natural skill's approach used to sweep a finger tip ~1 cm through the
    standing cup (physics: pushed 4 cm away, never grasped). With the standing cup an obstacle
    (ckf.held.HeldCheck.standing_*) the approach keeps out of it and physics grasps and places."""
    from ckf.environments import load_environments
    from ckf.held import STANDING_TOLERANCE, HeldCheck
    from ckf.robustness import planning_seed

    envs = load_environments("platter")
    i = [e.name for e in envs].index("platter-07")
    skill = skill_from_natural("platter")

    def deepest_before_grasp(plan, scene):
        h = held_check(scene)
        h.standing = True
        scene.kin.set_hand("open")  # (as the approach is planned)
        t_grasp = next(t for t, s in plan.hand_events if s == "closed")
        return min(h.standing_clearance(q) for q, t in zip(plan.qpos, plan.times) if t <= t_grasp)

    scene = build_scene("platter", envs[i].obstacles)
    plan = plan_skill(skill, scene, seed=planning_seed(0, i))
    assert plan.success, plan.reason
    assert deepest_before_grasp(plan, scene) >= -STANDING_TOLERANCE - 1e-3
    assert execute(plan, world_for("platter", envs[i].obstacles), record=False).outcome.done

    monkeypatch.setattr(HeldCheck, "standing_free", lambda self, q: True)
    monkeypatch.setattr(HeldCheck, "standing_motion_free", lambda self, a, b: True)
    scene = build_scene("platter", envs[i].obstacles)
    plan = plan_skill(skill, scene, seed=planning_seed(0, i))
    assert deepest_before_grasp(plan, scene) < -0.005  # the sweep through the cup, as before
