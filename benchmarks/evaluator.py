"""Evaluator speed on this machine (issue 13): `python benchmarks/evaluator.py [--quick] [--baseline TREE]`.

Prints, with medians (p50) and p90s:
  fixed costs   process start, imports, composing the base scene, compiling one obstacle
                scene, building a Planner, building a FeedbackEvaluator (15 scenes);
  full          CPU of evaluating a 5-keyframe platter skill in the 15 test scenes on one core
                (planning + task check), against planning alone in the same run;
  edit          CPU of re-evaluating it after a one-keyframe edit with ckf.incremental, for the
                measure's planner and FEEDBACK_CONFIG, as a ratio to the full evaluation (full
                evaluations start with an empty IK memo; edits keep what the evaluator learnt);
  30 x 15       wall of the study's 30 skills x 15 test environments on 2 loky workers (cold:
                fresh workers; warm: the same call again on the reused workers), serial CPU per
                evaluation, and whether the outcomes equal those of serial evaluation and (with
                --baseline /path/to/another/checkout) of that tree's planner, run in the same
                session in a subprocess: the differences are listed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402


def ms(xs) -> str:
    xs = np.asarray(xs) * 1e3
    return f"p50 {np.median(xs):7.1f} ms  p90 {np.percentile(xs, 90):7.1f} ms  (n={len(xs)})"


def five_keyframe_skill():
    from ckf.planning import skill_from_natural
    from ckf.skill import Skill

    k = skill_from_natural("platter").keyframes
    approach = k[0].replace(center=k[0].center + np.array([0, 0, 0.1]), half_extents=np.array([0.03, 0.03, 0.02]),
                            hand="open")
    retreat = k[2].replace(center=k[2].center + np.array([0, 0, 0.12]), half_extents=np.array([0.05, 0.05, 0.03]))
    return Skill("five", "platter", (approach, k[0], k[1], k[2], retreat))


def subprocess_s(code: str, tree: str = HERE) -> float:
    env = dict(os.environ, PYTHONPATH=tree)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env, capture_output=True)
    return time.perf_counter() - t


_TABLE = r"""
import json, sys, time
import numpy as np
from ckf.planning import skill_from_natural
from ckf.robustness import evaluate_many
skills = [skill_from_natural("platter", scale=float(s), name=f"s{i}") for i, s in enumerate(np.linspace(0.05, 1.2, 30))]
t = time.perf_counter()
res = evaluate_many(skills, "platter", n_jobs=2)
wall = time.perf_counter() - t
print(json.dumps({"wall": wall, "outcomes": [[list(o) for o in r.outcomes()] for r in res]}))
"""


def fixed_costs() -> None:
    start = [subprocess_s("pass") for _ in range(3)]
    imports = [subprocess_s("import ckf.robustness, ckf.planning, ompl.base, mujoco") for _ in range(3)]
    print(f"fixed: python start {ms(start)}")
    print(f"fixed: python start + imports (ckf, mujoco, ompl, scipy) {ms(imports)}")
    from ckf.environments import load_environments
    from ckf.planning import get_planner
    from ckf.scenes import build_scene

    t = time.perf_counter()
    build_scene("platter")
    print(f"fixed: composing the base scene with dm_control.mjcf (once per process): "
          f"{1e3 * (time.perf_counter() - t):.0f} ms")
    envs = load_environments("platter")
    comp, plan = [], []
    for e in envs:
        t = time.perf_counter()
        sc = build_scene("platter", e.obstacles)
        comp.append(time.perf_counter() - t)
        t = time.perf_counter()
        get_planner(sc)
        plan.append(time.perf_counter() - t)
    print(f"fixed: compiling one obstacle scene {ms(comp)}; building its Planner {ms(plan)}")
    from ckf.feedback import FeedbackEvaluator

    t = time.perf_counter()
    FeedbackEvaluator("platter")
    print(f"fixed: FeedbackEvaluator('platter') (15 training scenes): {1e3 * (time.perf_counter() - t):.0f} ms")


def full_and_edit(reps: int, n_edits: int) -> None:
    from ckf.environments import load_environments
    from ckf.incremental import FEEDBACK_CONFIG, IncrementalEvaluator, SceneCache
    from ckf.planning import PlannerConfig, clear_ik_memo, plan_skill
    from ckf.robustness import environment_result, planning_seed
    from ckf.skill import Skill

    five = five_keyframe_skill()
    envs = load_environments("platter")
    ev = IncrementalEvaluator("platter", envs)
    scenes = ev.scenes
    for sc in scenes:  # warm: planners built, nothing cached
        plan_skill(five, sc, seed=1)

    def plan_only():
        for i, sc in enumerate(scenes):
            plan_skill(five, sc, seed=planning_seed(0, i))

    def with_task():
        for i, (e, sc) in enumerate(zip(envs, scenes)):
            p = plan_skill(five, sc, seed=planning_seed(0, i))
            environment_result(e.name, five, p, sc, 0, i)

    def cpu(fn, cold=True):
        if cold:  # a new skill: nothing of it memoised (the IK memo would answer repeats)
            clear_ik_memo()
        c = time.process_time()
        fn()
        return time.process_time() - c

    base, full = [], []
    for _ in range(reps):  # interleaved, so that load changes hit both alike
        base.append(cpu(plan_only))
        full.append(cpu(with_task))
    print(f"full, 5 keyframes x 15 scenes, one core, planning only (today's evaluation): CPU {ms(base)}")
    print(f"full, 5 keyframes x 15 scenes, one core, planning + task check:            CPU {ms(full)}  "
          f"ratio {np.median(full) / np.median(base):.2f}")
    for config in (PlannerConfig(), FEEDBACK_CONFIG):
        ev = IncrementalEvaluator("platter", envs, config=config)
        ev.evaluate(five)
        cold = []
        for _ in range(max(3, reps // 2)):
            ev.caches = [SceneCache() for _ in scenes]
            cold.append(cpu(lambda: ev.evaluate(five)))
        rng = np.random.default_rng(7)
        skill = five
        ev.evaluate(skill)
        edit = []
        for _ in range(n_edits):
            i = int(rng.integers(len(skill.keyframes)))
            kfs = list(skill.keyframes)
            kfs[i] = kfs[i].replace(center=kfs[i].center + rng.normal(0.0, 0.01, 3))
            skill = Skill("five", "platter", tuple(kfs))
            edit.append(cpu(lambda: ev.evaluate(skill), cold=False))
        print(f"incremental, ik_start={config.ik_start!r}: full (empty cache) CPU {ms(cold)}; after a one-keyframe "
              f"edit CPU {ms(edit)}  edit/full {np.median(edit) / np.median(cold):.2f}")


def table(baseline: str | None) -> None:
    from ckf.incremental import FEEDBACK_CONFIG
    from ckf.planning import skill_from_natural
    from ckf.robustness import evaluate_many

    skills = [skill_from_natural("platter", scale=float(s), name=f"s{i}") for i, s in enumerate(np.linspace(0.05, 1.2, 30))]
    t = time.perf_counter()
    cold = evaluate_many(skills, "platter", n_jobs=2)
    cold_wall = time.perf_counter() - t
    t = time.perf_counter()
    evaluate_many(skills, "platter", n_jobs=2)
    warm_wall = time.perf_counter() - t
    t, c = time.perf_counter(), time.process_time()
    ser = evaluate_many(skills, "platter", n_jobs=1)
    cpu = time.process_time() - c
    same = [r.outcomes() for r in ser] == [r.outcomes() for r in cold]
    print(f"30 x 15 platter, 2 loky workers: cold {cold_wall:.2f} s wall, warm (reused workers) {warm_wall:.2f} s "
          f"wall; serial CPU {1e3 * cpu / 450:.1f} ms per evaluation; plans {sum(r.successes for r in cold)}/450, "
          f"does the task {sum(r.task_successes for r in cold)}/450; serial == parallel: {same}")
    fb = evaluate_many(skills, "platter", n_jobs=2, config=FEEDBACK_CONFIG)
    diff = [(s.name, a.environment, a.success, b.success) for s, ra, rb in zip(skills, cold, fb)
            for a, b in zip(ra.results, rb.results) if a.success != b.success]
    print(f"  FEEDBACK_CONFIG (ik_start='home') on the same table: plans {sum(r.successes for r in fb)}/450; "
          f"{len(diff)} of 450 planning outcomes differ from the measure's planner")
    if baseline:
        out = subprocess.run([sys.executable, "-c", _TABLE], env=dict(os.environ, PYTHONPATH=baseline),
                             capture_output=True, text=True, check=True)
        doc = json.loads(out.stdout.strip().splitlines()[-1])
        base = [[tuple(o) for o in r] for r in doc["outcomes"]]
        ours = [[(e, s, why) for e, s, why in r.outcomes()] for r in cold]
        diffs = [(skills[i].name, a[0], a[1:], b[1:]) for i, (ra, rb) in enumerate(zip(base, ours))
                 for a, b in zip(ra, rb) if tuple(a) != tuple(b)]
        print(f"  baseline tree {baseline}: cold {doc['wall']:.2f} s wall (this tree / baseline "
              f"{cold_wall / doc['wall']:.2f}); outcomes identical: {not diffs}")
        for d in diffs[:20]:
            print(f"    differs: {d}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, no 30 x 15")
    ap.add_argument("--baseline", default=None, metavar="TREE",
                    help="another checkout whose planner the 30 x 15 outcomes are compared with")
    args = ap.parse_args()
    fixed_costs()
    full_and_edit(5 if args.quick else 11, 10 if args.quick else 40)
    if not args.quick:
        table(args.baseline)
    try:
        print(f"load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    except OSError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
