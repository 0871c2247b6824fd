"""Evaluator speed on this machine (issue 13): `python benchmarks/evaluator.py [--quick] [--baseline TREE]`.

Prints, with medians (p50) and p90s:
  fixed costs   process start, imports, composing the base scene, compiling one obstacle
                scene, building a Planner, building a FeedbackEvaluator (15 scenes);
  full          CPU of evaluating a 5-keyframe platter skill in the 15 test scenes on one core
                (planning + task check), against planning alone in the same run;
  edit          CPU of re-evaluating it after a one-keyframe edit with ckf.incremental, for the
                measure's planner (= FEEDBACK_CONFIG) and HOME_SEEDED_CONFIG, as a ratio to the full evaluation (full
                evaluations start with an empty IK memo; edits keep what the evaluator learnt); then the
                same edits with and without ckf.clearance's proof, alternated in one process;
  30 x 15       the study's 30 skills x 15 test environments on 2 workers, each run in a fresh
                process (cold): workers forked after the scenes are built (the default) against
                fresh loky workers (CKF_WORKERS=loky) and, with --baseline TREE, another
                checkout, alternated; wall, each process's CPU and the critical path on idle
                cores (parent CPU + slowest worker's CPU: the wall two free cores would give),
                serial CPU per evaluation, outcomes against serial evaluation, and the same table
                again in each process (warm: scenes built, compiled IK loaded); then, per task,
                the cells HOME_SEEDED_CONFIG changes against the measure's planner (which
                live feedback uses, FEEDBACK_CONFIG), listed.
"""

from __future__ import annotations

import argparse
import gc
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
    subprocess.run([sys.executable, "-c", code], check=True, env=env, capture_output=True, cwd=tree)
    return time.perf_counter() - t


_TABLE = r"""
import json, os, sys, tempfile, time
t0 = time.perf_counter()
import numpy as np
from ckf.planning import skill_from_natural
import ckf.robustness as rob
imports = time.perf_counter() - t0
log = tempfile.mktemp()
orig = rob._run_chunk
def chunk(*a, **k):  # each worker's own CPU clock after each job: its total CPU at the end
    out = orig(*a, **k)
    with open(log, "a") as f:
        f.write(f"{os.getpid()} {time.process_time()}\n")
    return out
rob._run_chunk = chunk
skills = [skill_from_natural("platter", scale=float(s), name=f"s{i}") for i, s in enumerate(np.linspace(0.05, 1.2, 30))]
t, c = time.perf_counter(), time.process_time()
res = rob.evaluate_many(skills, "platter", n_jobs=2)
wall, parent = time.perf_counter() - t, time.process_time() - c
cpu = {}
for line in open(log):
    pid, tt = line.split()
    cpu[pid] = max(cpu.get(pid, 0.0), float(tt))
# warm: the same table again in this process (scenes built, compiled IK loaded, IK memo emptied),
# as a second table of an analysis runs
import ckf.planning as planning
if hasattr(planning, "clear_ik_memo"):
    planning.clear_ik_memo()
t = time.perf_counter()
again = rob.evaluate_many(skills, "platter", n_jobs=2)
warm = time.perf_counter() - t
same = [[list(o) for o in r.outcomes()] for r in again] == [[list(o) for o in r.outcomes()] for r in res]
print(json.dumps({"wall": wall, "warm_wall": warm, "warm_same": same, "imports": imports, "parent_cpu": parent,
                  "worker_cpu": sorted(cpu.values()), "load": os.getloadavg()[0],
                  "outcomes": [[list(o) for o in r.outcomes()] for r in res]}))
"""


def run_table(tree: str, workers: str) -> dict:
    """The 30 x 15 table in a fresh process of `tree` (cold: nothing imported or built before)."""
    env = dict(os.environ, PYTHONPATH=tree, CKF_WORKERS=workers)
    # cwd = the tree: `python -c` puts the current directory first on sys.path, so run from the
    # project root a "baseline" would import the project's own ckf (it did before 2026-12-18)
    out = subprocess.run([sys.executable, "-c", _TABLE], env=env, capture_output=True, text=True, check=True,
                         cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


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


def _noop(x):
    return x


def fork_start() -> None:
    """The fixed cost of a forked worker: fork 2 from this process (imports done, scenes built),
    first result back."""
    import multiprocessing

    times = []
    for _ in range(3):
        t = time.perf_counter()
        with multiprocessing.get_context("fork").Pool(2) as pool:
            pool.map(_noop, [0, 1])
        times.append(time.perf_counter() - t)
    print(f"fixed: forking 2 workers from this process and a first result back {ms(times)}")


def full_and_edit(reps: int, n_edits: int) -> None:
    from ckf.environments import load_environments
    from ckf.incremental import HOME_SEEDED_CONFIG, IncrementalEvaluator, SceneCache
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
    for config in (PlannerConfig(), HOME_SEEDED_CONFIG):  # (the first is FEEDBACK_CONFIG: feedback's planner)
        # one evaluator's scenes alive at a time, as in a session: more scenes in the process
        # fill the caches and slow every evaluation down (up to 1.5x measured)
        if config != ev.config:
            ev = scenes = None
            gc.collect()
            ev = IncrementalEvaluator("platter", envs, config=config)
        scenes = ev.scenes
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


def edit_with_and_without_proof(n_edits: int) -> None:
    """The measure's planner, the same edit sequence on two evaluators, one with ckf.clearance's
    proof and one without (CKF_CLEARANCE=off), alternated edit by edit in this process (each with
    its own IK memo), so that the machine's speed changes hit both alike: the proof's share of an
    edit's CPU, whatever the machine is doing. Two evaluators' scenes in one process fill the
    caches more than one does, so both figures run a little higher than the single-evaluator
    rows above."""
    import ckf.planning as planning
    from ckf.environments import load_environments
    from ckf.incremental import IncrementalEvaluator
    from ckf.skill import Skill

    five = five_keyframe_skill()
    envs = load_environments("platter")
    memo, evs = {}, {}
    saved = os.environ.get("CKF_CLEARANCE")
    try:
        for name in ("on", "off"):  # the proof is chosen when a scene's first collision check runs
            os.environ["CKF_CLEARANCE"] = name
            planning._IK_MEMO = memo[name] = {}
            evs[name] = IncrementalEvaluator("platter", envs)
            evs[name].evaluate(five)
    finally:
        if saved is None:
            os.environ.pop("CKF_CLEARANCE", None)
        else:
            os.environ["CKF_CLEARANCE"] = saved
    rng = np.random.default_rng(7)
    skill, times, same = five, {"on": [], "off": []}, True
    for e in range(n_edits):
        i = int(rng.integers(len(skill.keyframes)))
        kfs = list(skill.keyframes)
        kfs[i] = kfs[i].replace(center=kfs[i].center + rng.normal(0.0, 0.01, 3))
        skill = Skill("five", "platter", tuple(kfs))
        out = {}
        for name in (("on", "off") if e % 2 else ("off", "on")):
            planning._IK_MEMO = memo[name]
            c = time.process_time()
            out[name] = evs[name].evaluate(skill).outcomes()
            times[name].append(time.process_time() - c)
        same &= out["on"] == out["off"]
    planning._IK_MEMO = {}
    on, off = np.array(times["on"]), np.array(times["off"])
    print(f"edit, with the clearance proof CPU {ms(on)}; without (CKF_CLEARANCE=off) CPU {ms(off)}; "
          f"ratio of medians {np.median(on) / np.median(off):.2f}, median of paired ratios "
          f"{np.median(on / off):.2f}; outcomes identical: {same}")


def table(baseline: str | None, rounds: int = 2) -> None:
    from ckf.incremental import HOME_SEEDED_CONFIG
    from ckf.planning import skill_from_natural
    from ckf.robustness import evaluate_many

    scales = np.linspace(0.05, 1.2, 30)
    skills = [skill_from_natural("platter", scale=float(s), name=f"s{i}") for i, s in enumerate(scales)]
    runs: dict[str, list[dict]] = {}
    trees = [("fork", HERE, "fork"), ("loky", HERE, "loky")] + ([("baseline", baseline, "fork")] if baseline else [])
    for _ in range(rounds):  # alternated, so that load changes hit every variant alike
        for name, tree, workers in trees:
            runs.setdefault(name, []).append(run_table(tree, workers))
    t, c = time.perf_counter(), time.process_time()
    ser = evaluate_many(skills, "platter", n_jobs=1)
    cpu = time.process_time() - c
    serial = [[list(o) for o in r.outcomes()] for r in ser]
    ref = np.median([r["wall"] for r in runs["loky"]])
    print(f"30 x 15 platter, 2 workers, each run in a fresh process (cold), {rounds} rounds alternated; "
          f"serial CPU {1e3 * cpu / 450:.1f} ms per evaluation, {sum(r.successes for r in ser)}/450 plan")
    for name, rs in runs.items():
        walls = [r["wall"] for r in rs]
        crit = [r["parent_cpu"] + max(r["worker_cpu"] or [0.0]) for r in rs]
        loads = ", ".join(f"{r['load']:.1f}" for r in rs)
        workers = "; ".join(", ".join(f"{x:.2f}" for x in r["worker_cpu"]) for r in rs)
        same = all(r["outcomes"] == serial for r in rs)
        warm = [r["warm_wall"] for r in rs]
        print(f"  {name:8s} warm (a second table in the same process) wall {', '.join(f'{w:.2f}' for w in warm)} s "
              f"(p50 {np.median(warm):.2f}), outcomes as the cold run: {all(r['warm_same'] for r in rs)}")
        print(f"  {name:8s} wall {', '.join(f'{w:.2f}' for w in walls)} s (p50 {np.median(walls):.2f}; "
              f"x{np.median(walls) / ref:.2f} of loky) at load {loads}; parent CPU p50 "
              f"{np.median([r['parent_cpu'] for r in rs]):.2f} s, per-worker CPU {workers} s; critical path on "
              f"idle cores (parent + slowest worker CPU) p50 {np.median(crit):.2f} s; outcomes == serial: {same}")
    for task in ("platter", "pour", "box", "practice"):
        sk = [skill_from_natural(task, scale=float(s), name=f"s{i}") for i, s in enumerate(scales)]
        ref_ = ser if task == "platter" else evaluate_many(sk, task, n_jobs=2)
        hs = evaluate_many(sk, task, n_jobs=2, config=HOME_SEEDED_CONFIG)
        diff = [(s.name, a, b) for s, ra, rb in zip(sk, ref_, hs) for a, b in zip(ra.results, rb.results)
                if (a.success, a.task_done) != (b.success, b.task_done)]
        print(f"  HOME_SEEDED_CONFIG vs the measure's planner (= FEEDBACK_CONFIG), {task} 30 x 15: plans "
              f"{sum(r.successes for r in hs)} vs {sum(r.successes for r in ref_)}, does the task "
              f"{sum(r.task_successes for r in hs)} vs {sum(r.task_successes for r in ref_)}; {len(diff)} of 450 cells differ")
        for name, a, b in diff[:16]:
            def what(r):
                if not r.success:
                    return f"{r.reason} at c-keyframe {(r.failed_keyframe or 0) + 1} ({r.detail})"
                return "plans, does the task" if r.task_done else f"plans, task fails ({r.task_reason})"
            print(f"    {name} (scale {scales[int(name[1:])]:.3f}) {a.environment}: measure {what(a)}; home-seeded {what(b)}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, no 30 x 15")
    ap.add_argument("--baseline", default=None, metavar="TREE",
                    help="another checkout whose planner the 30 x 15 outcomes are compared with")
    args = ap.parse_args()
    fixed_costs()
    fork_start()
    full_and_edit(5 if args.quick else 11, 10 if args.quick else 60)
    gc.collect()
    edit_with_and_without_proof(20 if args.quick else 100)
    if not args.quick:
        table(args.baseline)
    try:
        print(f"load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    except OSError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
