"""The incremental evaluator gives exactly the results of a full evaluation (issue 13), on
random edit sequences, for every task and both planner configurations; and it replans only
what an edit changed."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ckf.environments import load_environments
from ckf.incremental import FEEDBACK_CONFIG, HOME_SEEDED_CONFIG, IncrementalEvaluator
from ckf.planning import PlannerConfig, skill_from_natural
from ckf.robustness import evaluate
from ckf.skill import Skill
from ckf.tasks import TASKS

N_ENVS = 3
_EVALUATORS: dict = {}


def evaluator(task, config):
    key = (task, config.ik_start)
    if key not in _EVALUATORS:
        envs = load_environments(task, which="training")[:N_ENVS]
        _EVALUATORS[key] = IncrementalEvaluator(task, envs, seed=3, config=config)
    return _EVALUATORS[key]


def comparable(result):
    d = result.to_dict()
    for row in d["results"]:
        row.pop("planning_time_s")
    return d


def apply(skill, edit):
    op, where, vec = edit
    kfs = list(skill.keyframes)
    i = where % len(kfs)
    k = kfs[i]
    if op == "move":
        kfs[i] = k.replace(center=k.center + 0.05 * np.asarray(vec))
    elif op == "resize":
        kfs[i] = k.replace(half_extents=np.clip(k.half_extents * (1.0 + np.asarray(vec)), 1e-3, 0.4))
    elif op == "hand":
        kfs[i] = k.replace(hand="open" if k.hand == "closed" else "closed")
    elif op == "delete" and len(kfs) > 1:
        del kfs[i]
    elif op == "insert" and len(kfs) < 6:
        kfs.insert(i, k.replace(center=k.center + np.array([0.0, 0.0, 0.05])))
    elif op == "swap" and len(kfs) > 1:
        j = (i + 1) % len(kfs)
        kfs[i], kfs[j] = kfs[j], kfs[i]
    return Skill(skill.name, skill.task, tuple(kfs))


edits = st.lists(st.tuples(st.sampled_from(["move", "move", "resize", "hand", "delete", "insert", "swap"]),
                           st.integers(0, 10),
                           st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3)),
                 min_size=1, max_size=4)


@pytest.mark.parametrize("task", list(TASKS))
@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seq=edits, home_seeded=st.booleans())
def test_incremental_equals_full_evaluation(task, seq, home_seeded):
    check_edits(task, seq, HOME_SEEDED_CONFIG if home_seeded else PlannerConfig(), apply)


def check_edits(task, seq, config, apply_edit):
    """After each edit of the natural skill (scale 0.6), the incremental result equals a full one."""
    ev = evaluator(task, config)
    skill = skill_from_natural(task, scale=0.6)
    for edit in seq:
        skill = apply_edit(skill, edit)
        inc = ev.evaluate(skill)
        full = evaluate(skill, task, ev.environments, n_jobs=1, seed=3, config=ev.config)
        assert comparable(inc) == comparable(full)


def test_an_edit_replans_only_the_segments_that_touch_it():
    envs = load_environments("platter", which="training")[:4]
    ev = IncrementalEvaluator("platter", envs, config=HOME_SEEDED_CONFIG)
    nat = skill_from_natural("platter")
    k = nat.keyframes
    five = Skill("five", "platter", (k[0].replace(center=k[0].center + [0, 0, 0.1], hand="open"), k[0], k[1], k[2],
                                     k[2].replace(center=k[2].center + [0, 0, 0.12])))
    ev.evaluate(five)
    before = ev.stats()
    again = ev.evaluate(five)  # nothing changed: everything from the cache
    after = ev.stats()
    assert after.goal_misses == before.goal_misses and after.segment_misses == before.segment_misses
    assert again.successes == len(envs)
    kfs = list(five.keyframes)
    kfs[4] = kfs[4].replace(center=kfs[4].center + np.array([0.0, 0.0, 0.01]))  # edit the last keyframe
    ev.evaluate(Skill("five", "platter", tuple(kfs)))
    edited = ev.stats()
    # one new goal set and one new segment per scene: the four keyframes before it are reused
    assert edited.goal_misses - after.goal_misses == len(envs)
    assert edited.segment_misses - after.segment_misses == len(envs)
    # a middle one (not the grasp, kfs[1]: where the hand takes the cup decides how the cup hangs
    # in it, so every keyframe it is carried through is checked again, ckf.held)
    kfs[2] = kfs[2].replace(center=kfs[2].center + np.array([0.003, 0.0, 0.0]))
    ev.evaluate(Skill("five", "platter", tuple(kfs)))
    mid = ev.stats()
    assert mid.goal_misses - edited.goal_misses == len(envs)          # only its own goals
    assert mid.segment_misses - edited.segment_misses <= 4 * len(envs)  # into it, out of it (+ knock-on)


def test_feedback_scores_with_the_measure_planner():
    """The practice-scene score is the robustness measure's own evaluation of those scenes."""
    from ckf.feedback import FeedbackEvaluator

    envs = load_environments("box", which="training")[:4]
    assert FEEDBACK_CONFIG == PlannerConfig()
    skill = skill_from_natural("box", scale=0.5)
    fb = FeedbackEvaluator("box", envs, seed=2).evaluate(skill)
    full = evaluate(skill, "box", envs, n_jobs=1, seed=2)
    assert [(s.planned, s.task_done) for s in fb.scenes] == [(r.success, r.task_done) for r in full.results]


def test_feedback_api_counts_words_and_uses_training_scenes():
    from ckf.feedback import FeedbackEvaluator

    fb = FeedbackEvaluator("platter", load_environments("platter", which="training")[:5])
    good = fb.evaluate(skill_from_natural("platter"))
    assert good.n_ok == good.n_total == 5 and good.worst_keyframe is None
    assert "works in 5 of 5 practice scenes" in good.message()
    assert all(s.environment.startswith("platter-t") for s in good.scenes)
    nat = skill_from_natural("platter")
    off = Skill("off", "platter", nat.keyframes[:2] + (nat.keyframes[2].replace(
        center=nat.keyframes[2].center + np.array([0.0, -0.3, 0.0])),))
    bad = fb.evaluate(off)
    assert bad.n_ok < bad.n_total and bad.worst_keyframe == 2
    assert "c-keyframe 3" in bad.message().lower() and bad.worst_reason
    assert bad.to_dict()["skill_hash"] == off.content_hash()
    assert fb.environment(bad.failing()[0].environment).obstacles
    assert [s.task_done for s in fb.iter_scenes(off)] == [s.task_done for s in bad.scenes]
