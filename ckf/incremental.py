"""Robustness evaluation that replans only what an edit changed (issue 13, live feedback).

`IncrementalEvaluator(task).evaluate(skill)` gives the same RobustnessResult as
`ckf.robustness.evaluate(skill, task, environments, seed=..., config=...)` (a full evaluation;
only the timing fields differ), but keeps every environment's scene built and, per scene, the
results of the planner's two per-keyframe steps (`ckf.planning.keyframe_goals`: reach test +
IK goals; `keyframe_segment`: the motion to them), keyed by everything they depend on:

  goals    (keyframe index, the c-keyframe's box/orientations/hand, seed, IK start, hand before,
            the held cup's grasp if the hand holds it: ckf.held)
  segment  (that goal key, the configuration the arm starts from)

Both steps are pure functions of their keys and the scene, so a cached result is valid exactly
while its key matches, and the plan is the one `plan_skill` makes (both go through
`ckf.planning.plan_with`). After an edit to c-keyframe k, keyframes before k hit the cache.
With the paper measure's planner (PlannerConfig.ik_start="current") keyframe k+1's IK starts
from where keyframe k ends, so every keyframe from k on is planned again. With
ik_start="home" (HOME_SEEDED_CONFIG) a keyframe's goals do not depend on the keyframes before it:
only segment k and k+1 are planned again unless the arm then ends elsewhere, and keyframes
after that reuse their cached goals and segments.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Sequence

import numpy as np

from ckf.environments import Environment, load_environments
from ckf.planning import (GoalSet, Planner, PlannerConfig, Segment, keyframe_goals, keyframe_segment,
                          plan_with)
from ckf.robustness import EnvironmentResult, RobustnessResult, environment_result, planning_seed
from ckf.skill import CKeyframe, Skill
from ckf.tasks import TaskSpec, get_task

#: The planner configuration live feedback uses: the robustness measure's own planner, so the
#: practice-scene score is computed exactly as the test-set measure is (differences come from the
#: scenes only). Measured and rejected (benchmarks/README.md): HOME_SEEDED_CONFIG, which made edits
#: replan less but changed what the score says: on the 30 x 15 tables it changed 14 platter, 23
#: pour, 20 practice and 151 box cells of 450 (box task done 179 vs 291: other IK branches, so
#: other joint-space paths past the lid; ik_start="home" alone changed 92 box cells).
FEEDBACK_CONFIG = PlannerConfig()

#: IK goals seeded from the start pose (a keyframe's goals do not depend on the keyframes before
#: it, so an edit replans only the segments that touch the edited c-keyframe) and goal draws that
#: do not depend on the scene (goal_seed: a keyframe's IK calls recur in every scene and are solved
#: once, ckf.planning._ik's memo). IncrementalEvaluator sets goal_seed to its seed.
HOME_SEEDED_CONFIG = PlannerConfig(ik_start="home", goal_seed=0)


def keyframe_key(kf: CKeyframe) -> tuple:
    """Everything of a c-keyframe the planner reads, as bytes (exact equality)."""
    return (np.asarray(kf.center, float).tobytes(), np.asarray(kf.rotation, float).tobytes(),
            np.asarray(kf.half_extents, float).tobytes(), np.asarray(kf.orientation, float).tobytes(), kf.hand) + \
        tuple(np.asarray(q, float).tobytes() for q in kf.orientations[1:])


@dataclasses.dataclass
class CacheStats:
    """Hits and misses of the incremental evaluator's per-keyframe caches (goal sets and segments)."""

    goal_hits: int = 0
    goal_misses: int = 0
    segment_hits: int = 0
    segment_misses: int = 0


class SceneCache:
    """The per-keyframe planning results of one scene, keyed by their inputs."""

    def __init__(self, max_entries: int = 20000):
        self.max_entries = max_entries
        self._goals: dict[tuple, GoalSet] = {}
        self._segments: dict[tuple, Segment] = {}
        self._last_goal_key: tuple = ()
        self.stats = CacheStats()

    def _bound(self) -> None:
        if len(self._goals) + len(self._segments) > self.max_entries:
            self._goals.clear()
            self._segments.clear()

    def goals(self, planner: Planner, kf: CKeyframe, index: int, seed: int, ik_start: np.ndarray,
              travel_hand: str) -> GoalSet:
        # (the held cup's grasp, ckf.held: the checks include it while the hand holds it)
        """The c-keyframe's goal set (IK solutions in its box) for these inputs: cached, else computed."""
        key = (index, keyframe_key(kf), int(seed), np.asarray(ik_start, float).tobytes(), travel_hand,
               planner.held_key())
        self._last_goal_key = key
        hit = self._goals.get(key)
        if hit is not None:
            self.stats.goal_hits += 1
            return hit
        self.stats.goal_misses += 1
        self._bound()
        gs = keyframe_goals(planner, kf, index, seed, ik_start, travel_hand)
        self._goals[key] = gs
        return gs

    def segment(self, planner: Planner, goal_set: GoalSet, current: np.ndarray, index: int, seed: int,
                hand: str) -> Segment:
        # plan_with calls segment() right after goals() for the same keyframe
        """The motion into the goal set just asked for (`goals` right before) from `current`: cached,
        else planned."""
        key = (self._last_goal_key, np.asarray(current, float).tobytes(), hand)
        hit = self._segments.get(key)
        if hit is not None:
            self.stats.segment_hits += 1
            return hit
        self.stats.segment_misses += 1
        seg = keyframe_segment(planner, goal_set, current, index, seed, hand)
        self._segments[key] = seg
        return seg


class IncrementalEvaluator:
    """A task's environments with their scenes built once and planning results cached.

    environments: default the task's TRAINING set (feedback must not see the test set);
    seed/config: as for ckf.robustness.evaluate, whose results this reproduces exactly."""

    def __init__(self, task: str | TaskSpec, environments: Sequence[Environment] | None = None, *,
                 which: str = "training", seed: int = 0, config: PlannerConfig | None = None):
        from ckf.scenes import build_scene

        self.task = get_task(task)
        self.environments = list(environments) if environments is not None else \
            load_environments(self.task, which=which)
        self.seed = int(seed)
        self.config = config or PlannerConfig()
        if self.config.goal_seed is not None and self.config.goal_seed != self.seed:
            self.config = dataclasses.replace(self.config, goal_seed=self.seed)
        self.scenes = [build_scene(self.task, e.obstacles) for e in self.environments]
        self.caches = [SceneCache() for _ in self.scenes]
        self._regions: tuple[tuple, list] = ((), [])  # (skill key, RegionResult per scene)

    def evaluate(self, skill: Skill, superseded=None) -> RobustnessResult | None:
        """The skill's result in every environment (the same as a full evaluation). The task
        checks of all scenes run together once every scene is planned (ckf.task_check's
        region_fractions / check_plans); `superseded()`, asked after each scene's plan, can
        stop the evaluation early (then None)."""
        from ckf.robustness import plan_tool_paths, start_tool_pose
        from ckf.task_check import check_plans, needs_paths

        plans = []
        for i in range(len(self.scenes)):
            plans.append(self._plan(skill, i))
            if superseded is not None and superseded():
                return None
        path_task = needs_paths(self.task)
        paths = [plan_tool_paths(sc, p) if path_task and p.success else None for sc, p in zip(self.scenes, plans)]
        verdicts = check_plans(self.task, plans, start_tool_pose(self.scenes[0]),
                               [sc.obstacles for sc in self.scenes], paths)
        return RobustnessResult(skill.name, skill.content_hash(), self.task.name, self.seed, tuple(
            environment_result(e.name, skill, plan, sc, self.seed, i, region=self._region(skill, i), verdict=v)
            for i, (e, sc, plan, v) in enumerate(zip(self.environments, self.scenes, plans, verdicts))))

    def _plan(self, skill: Skill, index: int):
        cache = self.caches[index]
        return plan_with(skill, self.scenes[index], cache.goals, cache.segment, seed=planning_seed(self.seed, index),
                         config=self.config)

    def iter_scenes(self, skill: Skill, order: Sequence[int] | None = None):
        """(scene index, EnvironmentResult) one scene at a time, so a caller can show the score
        as it fills in instead of waiting for the slowest scene; `order` picks the order
        (e.g. the scenes that failed last time first)."""
        for i in (range(len(self.scenes)) if order is None else order):
            yield i, self.evaluate_scene(skill, i)

    def evaluate_scene(self, skill: Skill, index: int) -> EnvironmentResult:
        """One environment's result (scenes are independent: callers may interleave them)."""
        plan = self._plan(skill, index)
        return environment_result(self.environments[index].name, skill, plan, self.scenes[index], self.seed, index,
                                  region=self._region(skill, index))

    def _region(self, skill: Skill, index: int):
        """The goal region's result of the skill in scene `index`: computed for every scene at
        once on the skill's first scene (ckf.task_check.region_fractions), kept for the rest."""
        from ckf.robustness import region_rng, start_tool_pose
        from ckf.task_check import region_fractions

        key = tuple(keyframe_key(k) for k in skill.keyframes)
        if self._regions[0] != key:
            self._regions = (key, region_fractions(
                self.task, skill, start_tool_pose(self.scenes[0]),
                [region_rng(self.seed, i) for i in range(len(self.scenes))],
                obstacles=[sc.obstacles for sc in self.scenes]))
        return self._regions[1][index]

    def stats(self) -> CacheStats:
        """The caches' hits and misses summed over every scene."""
        total = CacheStats()
        for c in self.caches:
            for f in dataclasses.fields(CacheStats):
                setattr(total, f.name, getattr(total, f.name) + getattr(c.stats, f.name))
        return total


def timed(fn, *args) -> tuple[object, float, float]:
    """(result, wall seconds, CPU seconds) of fn(*args)."""
    t, c = time.perf_counter(), time.process_time()
    out = fn(*args)
    return out, time.perf_counter() - t, time.process_time() - c
