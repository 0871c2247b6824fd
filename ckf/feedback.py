"""Live robustness feedback while teaching (issue 13): "your skill works in N of M practice scenes".

The small API the teaching page calls after each edit (G, KG) or finished demonstration (K):

    fb = FeedbackEvaluator("platter")          # builds the task's TRAINING scenes once (~0.3-0.6 s)
    r = fb.evaluate(skill)                     # after every edit; incremental (ckf.incremental)
    r.n_ok, r.n_total                          # task-valid successes in the practice scenes
    r.worst_keyframe, r.worst_reason           # which c-keyframe fails most often, and why
    r.message()                                # the sentence to show
    r.to_dict()                                # what to log (skill hash, per scene, latency)
    for s in fb.iter_scenes(skill): ...        # the same, one scene at a time (a filling meter)
    fb.environment(r.scenes[i].environment)    # a failing scene's obstacles, to draw

Only the training environments are used (`ckf.environments.load_environments(task,
which="training")`), never the test set the robustness measure uses, so feedback cannot leak
into the measure. The score is task-valid success (planned and does the task, ckf.task_check),
evaluated with FEEDBACK_CONFIG, the robustness measure's own planner (the same results as
ckf.robustness.evaluate on these scenes), incrementally: an edit to c-keyframe k replans k and
the keyframes after it. `config=HOME_SEEDED_CONFIG` replans less after an edit but scores
differently from the measure (benchmarks/README.md).
"""

from __future__ import annotations

import collections
import dataclasses
import re
import time
from typing import Any, Sequence

from ckf.environments import Environment
from ckf.incremental import FEEDBACK_CONFIG, IncrementalEvaluator
from ckf.planning import (NO_COLLISION_FREE_IK, NO_KEYFRAMES, OUTSIDE_WORKSPACE, PLANNER_TIMEOUT,
                          START_IN_COLLISION, PlannerConfig)
from ckf.robustness import EnvironmentResult, RobustnessResult
from ckf.skill import Skill
from ckf.tasks import TaskSpec

#: Planning failures in words (k is the 1-based c-keyframe number).
PLANNING_WORDS = {
    OUTSIDE_WORKSPACE: "c-keyframe {k} is out of the arm's reach (move its box closer)",
    NO_COLLISION_FREE_IK: "the arm cannot reach c-keyframe {k}'s box without touching an obstacle "
                          "(enlarge or move the box)",
    PLANNER_TIMEOUT: "no collision-free path into c-keyframe {k} was found (enlarge or move its box)",
    START_IN_COLLISION: "the arm's start pose collides in this scene",
    NO_KEYFRAMES: "the skill has no c-keyframes",
}


@dataclasses.dataclass(frozen=True)
class SceneFeedback:
    """How the skill fares in one practice scene: planned, did the task, and if not which c-keyframe
    fails and why, in words for the participant."""

    environment: str
    planned: bool
    task_done: bool
    keyframe: int | None          # the failing c-keyframe (0-based), None when it works
    reason: str                   # in words, "" when it works


@dataclasses.dataclass(frozen=True)
class FeedbackResult:
    """One live-feedback evaluation of a skill in its task's practice scenes: the counts, the c-keyframe
    failing most often and why, every scene, and the wall and CPU seconds it took."""

    skill_hash: str
    task: str
    n_ok: int                     # practice scenes where the skill plans AND does the task
    n_planned: int                # practice scenes where it plans (the paper's measure)
    n_total: int
    worst_keyframe: int | None    # the c-keyframe (0-based) that fails in the most scenes
    worst_count: int              # in how many scenes it fails
    worst_reason: str             # why, in words (its commonest reason)
    scenes: tuple[SceneFeedback, ...]
    wall_s: float
    cpu_s: float

    def message(self) -> str:
        """The sentence the participant reads, e.g. 'Your skill works in 3 of 5 practice scenes. ...'."""
        text = f"Your skill works in {self.n_ok} of {self.n_total} practice scenes."
        if self.worst_keyframe is not None:
            text += (f" C-keyframe {self.worst_keyframe + 1} fails most often ({self.worst_count} "
                     f"scene{'s' if self.worst_count != 1 else ''}): {self.worst_reason}.")
        return text

    def failing(self) -> list[SceneFeedback]:
        """The practice scenes where the skill does not do the task."""
        return [s for s in self.scenes if not s.task_done]

    def to_dict(self) -> dict[str, Any]:
        """Every field as a plain dict (scenes as dicts)."""
        return dataclasses.asdict(self)


def _words(r: EnvironmentResult) -> tuple[int | None, str]:
    if not r.success:
        k = r.failed_keyframe
        return k, PLANNING_WORDS.get(r.reason, r.reason).format(k=(k or 0) + 1)
    if r.task_done:
        return None, ""
    return r.task_keyframe, re.sub(r"^the planned motion at c-keyframe \d+: ", "", r.task_reason)


def _kind(reason: str) -> str:
    """A reason with its numbers removed, so that one kind of failure is counted together."""
    return re.sub(r"\s+\d+(\.\d+)?\s*(cm|deg|m)\b", "", re.sub(r"\d+ of \d+ ", "", reason))


def summarise(result: RobustnessResult, wall_s: float = 0.0, cpu_s: float = 0.0) -> FeedbackResult:
    """The feedback view of a robustness result."""
    scenes = []
    for r in result.results:
        k, why = _words(r)
        scenes.append(SceneFeedback(r.environment, r.success, bool(r.task_done), k, why))
    fails = [s for s in scenes if not s.task_done]
    worst, count, reason = None, 0, ""
    by_kf = collections.Counter(s.keyframe for s in fails if s.keyframe is not None)
    if by_kf:
        worst, count = by_kf.most_common(1)[0]
        kinds = collections.Counter(_kind(s.reason) for s in fails if s.keyframe == worst)
        top = kinds.most_common(1)[0][0]
        reason = next(s.reason for s in fails if s.keyframe == worst and _kind(s.reason) == top)
    return FeedbackResult(result.skill_hash, result.task, sum(s.task_done for s in scenes),
                          sum(s.planned for s in scenes), len(scenes), worst, count, reason,
                          tuple(scenes), wall_s, cpu_s)


class FeedbackEvaluator:
    """Evaluates a skill in its task's training (practice) scenes, incrementally."""

    def __init__(self, task: str | TaskSpec, environments: Sequence[Environment] | None = None, *,
                 seed: int = 0, config: PlannerConfig | None = FEEDBACK_CONFIG):
        self.evaluator = IncrementalEvaluator(task, environments, which="training", seed=seed,
                                              config=config)
        self.task = self.evaluator.task
        # the collision proof's tables of every scene and both hands now, not on the first edit
        # (~0.2-0.5 s: the first scene of a process also proves the arm's own pairs apart)
        for sc in self.evaluator.scenes:
            sc.kin.prepare_collision_proof()

    def evaluate(self, skill: Skill) -> FeedbackResult:
        """The skill evaluated in every practice scene (reusing what earlier edits planned);
        a skill without c-keyframes fails every scene at once."""
        t, c = time.perf_counter(), time.process_time()
        if not skill.keyframes:
            envs = self.evaluator.environments
            scenes = tuple(SceneFeedback(e.name, False, False, None, "the skill has no c-keyframes")
                           for e in envs)
            return FeedbackResult(skill.content_hash(), self.task.name, 0, 0, len(envs), None, 0,
                                  "the skill has no c-keyframes", scenes, 0.0, 0.0)
        result = self.evaluator.evaluate(skill)
        return summarise(result, time.perf_counter() - t, time.process_time() - c)

    def iter_scenes(self, skill: Skill):
        """SceneFeedback per practice scene as each is evaluated (for a meter that fills in)."""
        for _, r in self.evaluator.iter_scenes(skill):
            k, why = _words(r)
            yield SceneFeedback(r.environment, r.success, bool(r.task_done), k, why)

    def environment(self, name: str) -> Environment:
        """A practice scene by name (its obstacles, to draw a failing scene)."""
        for e in self.evaluator.environments:
            if e.name == name:
                return e
        raise KeyError(f"no practice scene {name!r}; there are "
                       + ", ".join(e.name for e in self.evaluator.environments))
