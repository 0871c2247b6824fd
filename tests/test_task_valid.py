"""Task-valid success beside planning success (issue 16): the robustness table ranks a
well-taught skill above an oversized or misplaced one, with the paper's measure unchanged."""

import json

import numpy as np
import pytest

from ckf.planning import skill_from_natural
from ckf.robustness import EnvironmentResult, RobustnessResult, evaluate
from ckf.skill import Skill
from ckf.tasks import TASKS

#: the c-keyframe that does the task (release / pour / push)
DOING = {"practice": 2, "platter": 2, "pour": 4, "box": 1}
#: planning success of the misplaced skills, as measured before the task check existed (issue 16)
MISPLACED_PLANS = {"platter": 6, "pour": 15, "box": 15}


def giant(task):
    nat = skill_from_natural(task)
    return Skill("giant", task, tuple(k.replace(half_extents=np.array([0.5, 0.5, 0.3])) for k in nat.keyframes))


def misplaced(task):
    kfs = list(skill_from_natural(task).keyframes)
    i = DOING[task]
    kfs[i] = kfs[i].replace(center=kfs[i].center + np.array([0.0, 0.4, 0.0]))
    return Skill("misplaced", task, tuple(kfs))


@pytest.mark.parametrize("task", list(TASKS))
def test_natural_does_the_task_giant_and_misplaced_do_not(task):
    nat = evaluate(skill_from_natural(task), n_jobs=1)
    big = evaluate(giant(task), n_jobs=1)
    mis = evaluate(misplaced(task), n_jobs=1)
    assert nat.successes == 15 and nat.task_successes >= 14
    assert all(r.task_fraction >= 0.75 for r in nat.results if r.task_done)
    # planning success as before: the paper's measure cannot tell them apart
    assert big.successes == 15
    if task in MISPLACED_PLANS:
        assert mis.successes == MISPLACED_PLANS[task]
    assert big.task_successes <= 2 and mis.task_successes <= 2
    assert all(r.task_reason for r in big.results + mis.results if not r.task_done)
    # a giant box's goal region mostly misses the task (a lid is sometimes knocked shut by chance)
    assert np.mean([r.task_fraction for r in big.results]) < 0.5
    # the natural box region: about 1 in 8 of its straight-line samples pushes at the lid's top
    # edge with fingers over it, and the lid then rests on the hand at the press keyframe
    assert np.mean([r.task_fraction for r in nat.results]) > (0.8 if task == "box" else 0.9)


@pytest.mark.parametrize("task", ["practice", "platter", "pour"])
def test_a_hand_that_never_closes_does_no_task(task):
    nat = skill_from_natural(task)
    never = Skill("open hand", task, tuple(k.replace(hand="open") for k in nat.keyframes))
    r = evaluate(never, n_jobs=1)
    assert r.successes >= 13 and r.task_successes == 0
    assert all("never" in x.task_reason for x in r.results if x.success)


def test_box_lid_needs_a_push_not_a_grasp():
    nat = skill_from_natural("box")
    stay = Skill("stays behind", "box", (nat.keyframes[0],))
    r = evaluate(stay, n_jobs=1)
    assert r.successes == 15 and r.task_successes == 0


def test_results_carry_task_fields_and_old_results_read_as_missing():
    r = evaluate(skill_from_natural("platter"), n_jobs=1)
    d = json.loads(json.dumps(r.to_dict()))
    assert d["task_successes"] == r.task_successes
    row = d["results"][0]
    assert {"task_done", "task_fraction", "task_reason"} <= set(row)
    old = {k: v for k, v in row.items() if not k.startswith("task_")}
    e = EnvironmentResult.from_dict(old)
    assert e.task_done is None and e.task_fraction is None
    assert RobustnessResult("s", "h", "platter", 0, (e,)).task_successes is None
    assert "NA" in RobustnessResult("s", "h", "platter", 0, (e,)).summary()
