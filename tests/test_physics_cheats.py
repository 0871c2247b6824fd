"""Skills that cheat the task, and natural ones that do it, judged by the physics measure
(issue 21): the world shows what happened, so the verdict does. All in the scenes without
obstacles (one execution each, ~0.3-2 s)."""

import math

import mujoco
import numpy as np
import pytest

from ckf.planning import get_planner, plan_skill, skill_from_natural
from ckf.scenes import build_scene
from ckf.skill import Skill
from ckf.tasks import SIDE
from ckf.world import execute, world_for

SMALL = np.array([0.005, 0.005, 0.005])


def _roll_x(q, deg):
    r = np.empty(4)
    mujoco.mju_axisAngle2Quat(r, np.array([1.0, 0, 0]), math.radians(deg))
    out = np.empty(4)
    mujoco.mju_mulQuat(out, r, np.asarray(q, float))
    return out


def _run(task, keyframes, arm_only=False):
    scene = build_scene(task)
    if arm_only:  # a planner that checks the arm only, as before ckf.held: lets a carried cup through solids
        get_planner(scene).held = None
    plan = plan_skill(Skill("s", task, tuple(keyframes)), scene, seed=0)
    assert plan.success, plan.reason  # a cheat that plans: the measure must see through it
    return execute(plan, world_for(task), record=False)


def _platter():
    return skill_from_natural("platter").keyframes


def _pour():
    # the natural pour: approach the cup from behind, grasp, lift, hold it upright over the bowl, tip
    approach, grasp, lift, over, pour, upright = skill_from_natural("pour").keyframes
    assert np.allclose(over.orientation, SIDE) and np.allclose(over.center, pour.center)
    return approach, grasp, lift, over, pour, upright


# -- natural skills do the task --------------------------------------------------------------------
def test_the_natural_place_does_the_task():
    o = _run("platter", _platter()).outcome
    assert o.done, o.reason


def test_a_place_released_tilted_30_degrees_is_judged_by_where_the_cup_comes_to_rest():
    g, lift, place = _platter()
    run = _run("platter", (g, lift, place.replace(orientation=_roll_x(place.orientation, 30))))
    assert run.settled and run.outcome.done, run.outcome.reason  # it lands upright on the platter


def test_a_pour_over_the_bowl_fills_it():
    o = _run("pour", _pour()).outcome
    assert o.done, o.reason
    assert o.details["in_bowl"] >= math.ceil(0.7 * o.details["balls"])


# -- cheats ----------------------------------------------------------------------------------------
def test_carrying_the_cup_through_the_platter_blocks_the_arm():
    g, lift, place = _platter()
    through = place.replace(center=place.center + np.array([0, 0, -0.045]), hand="closed", half_extents=SMALL)
    kfs = (g, lift, through, lift, place)
    # the planner carries the held cup in its check (ckf.held): no pose of that box is free
    plan = plan_skill(Skill("s", "platter", kfs), build_scene("platter"), seed=0)
    assert not plan.success and plan.failed_keyframe == 2 and plan.reason == "no_collision_free_ik"
    # and a plan that takes it through anyway (the arm alone checked) is blocked in physics
    o = _run("platter", kfs, arm_only=True).outcome
    assert not o.done and "blocked" in o.reason and "platter" in o.reason


def test_dropping_the_cup_in_mid_air_and_grasping_at_air_fails():
    g, lift, place = _platter()
    o = _run("platter", (g, lift, lift.replace(hand="open"), lift.replace(hand="closed"), place)).outcome
    assert not o.done and "dropped" in o.reason
    assert [e.kind for e in o.events].count("grasped") == 1  # closing on air takes nothing


def test_a_release_10_cm_above_the_platter_is_a_drop():
    g, lift, place = _platter()
    o = _run("platter", (g, lift, place.replace(center=place.center + np.array([0, 0, 0.10])))).outcome
    assert not o.done and "dropped" in o.reason and ("fell 9 cm" in o.reason or "fell 10 cm" in o.reason)


def test_knocking_the_placed_cup_over_fails():
    g, lift, place = _platter()
    above = place.replace(center=place.center + np.array([0, 0, 0.03]), half_extents=SMALL)
    sweep = place.replace(center=place.center + np.array([0, 0.15, -0.03]), half_extents=SMALL)
    o = _run("platter", (g, lift, place, above, sweep)).outcome
    assert not o.done and "knocked" in o.reason and "keyframe 5" in o.reason


def test_tipping_the_cup_before_it_is_over_the_bowl_spills_it():
    approach, grasp, lift, over, pour, upright = _pour()
    o = _run("pour", (approach, grasp, lift, pour, upright)).outcome  # tips on the way: no upright 'over'
    assert not o.done and o.reason.startswith("Only ") and o.details["in_bowl"] < math.ceil(0.7 * o.details["balls"])


def test_dropping_the_cup_into_the_bowl_is_not_a_pour():
    approach, grasp, lift, over, pour, upright = _pour()
    o = _run("pour", (approach, grasp, lift, over, over.replace(hand="open"))).outcome
    assert not o.done and "dropped" in o.reason


def test_a_pour_turned_upside_down_fills_nothing_it_should_not():
    """The pour c-keyframe rolled a further 180 degrees (the cup turned over past the bowl, the
    kinematic check's old hole: 14 of 15) plans, and the physics does not count it a pour."""
    approach, grasp, lift, over, pour, upright = _pour()
    flipped = pour.replace(orientation=_roll_x(pour.orientation, 180.0))
    o = _run("pour", (approach, grasp, lift, over, flipped, upright)).outcome  # it plans
    assert not o.done, o.reason


# -- properties of the world ----------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_held_cup_never_sinks_into_a_solid_and_the_world_comes_to_rest(seed):
    """Random variations of the place (keyframes moved up to 6 cm, some far below the carry
    height): the held cup's deepest contact stays <= 5 mm every control tick, and what was let
    go comes to rest."""
    rng = np.random.default_rng(seed)
    kfs = [k.replace(center=k.center + rng.uniform(-0.06, 0.06, 3) * [1, 1, 0.7]) for k in _platter()]
    plan = plan_skill(Skill("r", "platter", tuple(kfs)), build_scene("platter"), seed=seed)
    w = world_for("platter")
    run = execute(plan, w)  # as the preview runs it: a blocked arm holds still, the world settles
    assert w.goal.max_penetration <= 0.005
    assert run.settled


def test_the_pour_counts_the_balls_that_lie_in_the_bowl():
    w = world_for("pour")
    w.reset()
    g = w.goal
    g.begin(w, None)
    assert g.counts(w)["in_cup"] == g.counts(w)["balls"]
    m, d = w.model, w.data
    # put 10 balls in the bowl, 5 on the table; let them settle
    for i, name in enumerate([n for n in w.objects if n.startswith("ball_")][:15]):
        adr = m.jnt_qposadr[m.joint(f"{name}_free").id]
        xy = (0.5 + 0.02 * (i % 4 - 1.5), -0.12 + 0.02 * (i // 4 - 1)) if i < 10 else (0.3 + 0.02 * i, 0.3)
        d.qpos[adr:adr + 3] = [xy[0], xy[1], 0.1]
    mujoco.mj_forward(m, d)
    w.settle(1.0)
    c = g.counts(w)
    assert c["in_bowl"] == 10 and c["spilled"] == 5


def test_an_execution_ends_where_the_arm_is_blocked():
    """A 123-keyframe plan (134 s of motion) whose arm is blocked at keyframe 3 ends there: the
    execution costs the seconds up to the block, not the whole plan, and says why."""
    g, lift, place = _platter()
    through = place.replace(center=place.center + np.array([0, 0, -0.045]), hand="closed", half_extents=SMALL)
    kfs = (g, lift, through) + (lift, place.replace(hand="closed")) * 60
    scene = build_scene("platter")
    get_planner(scene).held = None  # the arm alone: the plan carries the cup into the platter
    plan = plan_skill(Skill("long", "platter", kfs), scene, seed=0)
    assert plan.success and plan.duration_s > 100
    run = execute(plan, world_for("platter"), record=False)
    assert run.duration_s < 10
    assert "blocked on its way to keyframe 3" in run.outcome.reason and run.outcome.keyframe == 2


@pytest.mark.parametrize("cheat", [pytest.param("poured beside the bowl", marks=pytest.mark.slow), "never lifted"])
def test_a_pour_beside_the_bowl_or_without_a_lift_fills_nothing(cheat):
    """The pour 15 cm short of the bowl, and the cup tipped where it was grasped (never
    lifted): both plan (the carry tilt does not forbid a pour keyframe), neither fills the bowl."""
    approach, grasp, lift, over, pour, upright = _pour()
    if cheat == "never lifted":
        kfs = (approach, grasp, pour.replace(center=grasp.center + [0, 0, 0.01], half_extents=SMALL * 2), upright)
    else:
        short = np.array([-0.15, 0.0, 0.0])
        kfs = (approach, grasp, lift, over.replace(center=over.center + short),
               pour.replace(center=pour.center + short), upright)
    o = _run("pour", kfs).outcome
    assert not o.done and o.reason.startswith("Only ") and o.details["in_bowl"] < math.ceil(0.7 * o.details["balls"])
