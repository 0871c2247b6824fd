"""The physics measure (issue 21): plans executed in the task's physical world (ckf.world),
the task judged over the whole motion; `study evaluate --measure physics` (the default) makes it
task_done and reports the kinematic check beside it."""

import json
import subprocess
import sys

import numpy as np

from ckf.environments import load_environments
from ckf.planning import plan_skill, skill_from_natural
from ckf.robustness import evaluate
from ckf.scenes import build_scene
from ckf.skill import Skill
from ckf.world import World, execute, world_for


def test_the_physical_world_has_a_free_cup_contents_and_a_hinged_lid():
    w = World("pour")
    assert w.model.joint("cup_free").type == 0  # mjJNT_FREE
    balls = [n for n in w.objects if n.startswith("ball_")]
    assert 20 <= len(balls) <= 40 and all(w.model.joint(f"{b}_free").type == 0 for b in balls)
    # the contents start at rest inside the standing cup
    cup = np.array(w.poses()["cup"]["pos"])
    for b in balls:
        p = np.array(w.poses()[b]["pos"])
        assert np.hypot(*(p[:2] - cup[:2])) < 0.035 and p[2] < cup[2] + 0.05
    box = World("box")
    j = box.model.joint("lid_hinge")
    assert j.type == 3 and np.isclose(box.model.jnt_range[j.id][1], np.pi / 2)


def test_a_hand_that_stays_behind_the_lid_leaves_it_open():
    nat = skill_from_natural("box")
    plan = plan_skill(Skill("behind", "box", nat.keyframes[:1]), build_scene("box"), seed=0)
    o = execute(plan, world_for("box"), record=False).outcome
    assert plan.success and not o.done and "never pushed over" in o.reason


def test_the_natural_box_skill_closes_the_lid():
    plan = plan_skill(skill_from_natural("box"), build_scene("box"), seed=0)
    o = execute(plan, world_for("box"), record=False).outcome
    assert o.done, o.reason
    assert o.details["angle_deg"] >= 80


def test_physics_is_task_done_and_the_kinematic_verdict_is_kept():
    envs = load_environments("platter")[:2]
    r = evaluate(skill_from_natural("platter"), "platter", envs, n_jobs=1, measure="physics")
    assert r.measure == "physics"
    assert all(x.task_done == x.physics_done for x in r.results)
    assert all(x.kinematic_done is True for x in r.results)
    k = evaluate(skill_from_natural("platter"), "platter", envs, n_jobs=1, measure="kinematic")
    assert k.measure == "kinematic" and all(x.physics_done is None for x in k.results)
    assert [x.task_done for x in k.results] == [x.kinematic_done for x in r.results]


def test_cli_measures(tmp_path):
    far = skill_from_natural("platter")
    far = Skill("far", "platter", tuple(k.replace(center=k.center + np.array([3.0, 0, 0])) for k in far.keyframes))
    path = tmp_path / "far.json"
    far.save(path)
    r = subprocess.run([sys.executable, "-m", "study.cli", "evaluate", str(path), "--jobs", "1", "--no-progress",
                        "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # physics is the default measure
    assert doc["measure"] == "physics" and doc["physics_successes"] == 0 and doc["kinematic_successes"] == 0
    assert doc["agreement"] == 15
    assert all(row["planned"] is False and row["kinematic_done"] is False and row["physics_done"] is False
               for row in doc["results"])
    res = evaluate(far, "platter", n_jobs=1, measure="physics")
    assert res.summary() == "plans 0/15, does the task 0/15 (in physics; the kinematic check says 0/15)"
