"""The optional physics check (issue 16): plans executed in MuJoCo with the cup welded while
grasped and a hinged lid pushed by the hand agree with the kinematic task check."""

import json
import subprocess
import sys

import numpy as np
import pytest

from ckf import physics_check as P
from ckf.environments import load_environments
from ckf.planning import plan_skill, skill_from_natural
from ckf.robustness import evaluate
from ckf.scenes import build_scene
from ckf.skill import Skill
from ckf.tasks import TASKS


@pytest.mark.slow
@pytest.mark.parametrize("task", list(TASKS))
def test_kinematic_and_physics_verdicts_agree_on_the_natural_skill(task):
    envs = load_environments(task)[:3]
    r = evaluate(skill_from_natural(task), task, envs, n_jobs=1, physics=True)
    assert r.physics_successes == r.task_successes == 3
    assert not r.disagreements()
    assert "in physics 3/3" in r.summary()


def test_physics_scene_has_a_free_cup_and_a_hinged_lid():
    sc = P.physics_scene("platter")
    assert sc.model.joint("cup_free").type == 0  # mjJNT_FREE
    box = P.physics_scene("box")
    j = box.model.joint("lid_hinge")
    assert j.type == 3 and np.allclose(box.model.jnt_range[j.id], [P.LID_REST, np.pi / 2])


def test_a_hand_that_never_closes_leaves_the_cup_in_physics():
    nat = skill_from_natural("platter")
    never = Skill("open", "platter", tuple(k.replace(hand="open") for k in nat.keyframes))
    plan = plan_skill(never, build_scene("platter"), seed=0)
    v = P.check(plan, "platter")
    assert plan.success and not v.done and "never took hold" in v.reason


def test_a_hand_that_stays_behind_the_lid_leaves_it_open_in_physics():
    nat = skill_from_natural("box")
    plan = plan_skill(Skill("behind", "box", nat.keyframes[:1]), build_scene("box"), seed=0)
    v = P.check(plan, "box")
    assert plan.success and not v.done and "upright" in v.reason


def test_cli_physics_flag(tmp_path):
    far = skill_from_natural("platter")
    far = Skill("far", "platter", tuple(k.replace(center=k.center + np.array([3.0, 0, 0])) for k in far.keyframes))
    path = tmp_path / "far.json"
    far.save(path)
    r = subprocess.run([sys.executable, "-m", "study.cli", "evaluate", str(path), "--jobs", "1", "--physics",
                        "--no-progress"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "plans 0/15, does the task 0/15 (in physics 0/15)" in r.stdout
    assert "verdicts agree in all 15" in r.stdout
    r = subprocess.run([sys.executable, "-m", "study.cli", "evaluate", str(path), "--jobs", "1", "--physics",
                        "--no-progress", "--json"], capture_output=True, text=True)
    doc = json.loads(r.stdout)
    assert doc["physics_successes"] == 0 and all(row["physics_done"] is False for row in doc["results"])
