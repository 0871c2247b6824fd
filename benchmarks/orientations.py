"""C-keyframes with several orientations (issue 27): `python benchmarks/orientations.py [--quick] [--baseline TREE]`.

Prints
  goal search   CPU of `ckf.planning.keyframe_goals` for every natural c-keyframe of the four
                tasks in the 15 test scenes (IK memo emptied before each pass), with its own
                orientation ("one"), with a second one (the first turned 90 degrees about the
                tool's axis: the same approach, the wrist rolled; "two"), and with a second one
                the arm cannot take (the fingers pointing up out of the table; "two, blocked");
                medians of per-pass ratios against "one" measured in the same run, alternated;
  serial CPU    with --baseline TREE: CPU of the platter and pour 30 x 15 tables evaluated serially in one
                process of each tree (scenes and kernels loaded first), alternated: the figure a loaded
                machine distorts least;
  30 x 15       with --baseline TREE (a checkout before issue 27): the study's 30 scaled natural
                skills x 15 test environments of every task (single-orientation skills) in a
                fresh process of each tree, alternated: every result field except the timing
                ones compared cell by cell, the plans' joint paths hashed, and wall and CPU.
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

TASKS = ("practice", "platter", "pour", "box")


def _variants(kf):
    from scipy.spatial.transform import Rotation as R

    o = R.from_quat(kf.orientation, scalar_first=True)
    rolled = (o * R.from_euler("z", 90, degrees=True)).as_quat(scalar_first=True)
    up = np.array([1.0, 0.0, 0.0, 0.0])  # the tool's z (the fingers) along +z: the hand upside down
    return {"one": kf.replace(), "two": kf.replace(orientations=(kf.orientation, rolled)),
            "two, blocked": kf.replace(orientations=(kf.orientation, up)),
            "rolled alone": kf.replace(orientations=(rolled,)), "blocked alone": kf.replace(orientations=(up,))}


def goal_search(passes: int) -> None:
    from ckf import planning
    from ckf.environments import load_environments
    from ckf.planning import get_planner, keyframe_goals, skill_from_natural
    from ckf.robustness import planning_seed
    from ckf.scenes import build_scene

    cells = []  # (planner, kf variants, index, seed)
    for task in TASKS:
        scenes = [build_scene(task, e.obstacles) for e in load_environments(task)]
        kfs = skill_from_natural(task).keyframes
        for s, sc in enumerate(scenes):
            pl = get_planner(sc)
            for i, kf in enumerate(kfs):
                cells.append((task, pl, sc, _variants(kf), i, planning_seed(0, s)))
    names = ("one", "two", "two, blocked", "rolled alone", "blocked alone")
    cpu = {n: [] for n in names}
    goals = {n: 0 for n in names}
    used = {n: [0, 0] for n in names}
    for _ in range(passes):
        for n in names:  # alternated within a pass
            planning.clear_ik_memo()
            c = time.process_time()
            for task, pl, sc, var, i, seed in cells:
                gs = keyframe_goals(pl, var[n], i, seed, sc.home_qpos, "open")
                goals[n] += len(gs.goals)
                for m in gs.orientations or [0] * len(gs.goals):
                    used[n][min(m, 1)] += 1
            cpu[n].append(time.process_time() - c)
    base = np.asarray(cpu["one"])
    print(f"goal search: {len(cells)} c-keyframe x scene cells of the four tasks' natural skills, {passes} passes, "
          f"CPU per pass (IK memo emptied):")
    for n in names:
        ratio = np.median(np.asarray(cpu[n]) / base)
        print(f"  {n:13s} p50 {1e3 * np.median(cpu[n]) / len(cells):6.2f} ms a cell; x{ratio:.2f} of one; "
              f"goals per cell {goals[n] / passes / len(cells):.2f} (first orientation {used[n][0] // passes}, "
              f"second {used[n][1] // passes})")


_TABLE = r"""
import hashlib, json, os, time
import numpy as np
from ckf.planning import plan_skill, skill_from_natural
from ckf.environments import load_environments
from ckf.scenes import build_scene
import ckf.robustness as rob
out = {}
for task in ("practice", "platter", "pour", "box"):
    skills = [skill_from_natural(task, scale=float(s), name=f"s{i}") for i, s in enumerate(np.linspace(0.05, 1.2, 30))]
    t, c = time.perf_counter(), time.process_time()
    res = rob.evaluate_many(skills, task, n_jobs=2)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    cells = []
    for r in res:
        for e in r.results:
            d = e.to_dict()
            d.pop("planning_time_s", None)
            cells.append(d)
    # plans of every 5th skill, serially, hashed joint path by joint path
    h = hashlib.sha256()
    for env_i, e in enumerate(load_environments(task)):
        sc = build_scene(task, e.obstacles)
        for sk in skills[::5]:
            p = plan_skill(sk, sc, seed=rob.planning_seed(0, env_i))
            h.update(np.ascontiguousarray(p.qpos).tobytes())
            h.update(json.dumps([[k.success, k.reason, k.reason_detail, k.goal_position] for k in p.keyframes]).encode())
    out[task] = {"wall": wall, "cpu": cpu, "cells": cells, "plans": h.hexdigest(), "load": os.getloadavg()[0],
                 "plan": sum(c["success"] for c in cells), "task": sum(bool(c.get("task_done")) for c in cells)}
print(json.dumps(out))
"""


_SERIAL = r"""
import json, os, sys, time
import numpy as np
from ckf.planning import skill_from_natural
import ckf.robustness as rob
rob.evaluate_many([skill_from_natural("platter")], "platter", n_jobs=1)  # scenes built, kernels loaded
out = {}
for task in sys.argv[1:]:
    skills = [skill_from_natural(task, scale=float(s), name=f"s{i}") for i, s in enumerate(np.linspace(0.05, 1.2, 30))]
    c = time.process_time()
    rob.evaluate_many(skills, task, n_jobs=1)
    out[task] = time.process_time() - c
print(json.dumps(out))
"""


def serial_cpu(tree: str, tasks) -> dict:
    env = dict(os.environ, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, "-c", _SERIAL, *tasks], env=env, capture_output=True, text=True, check=True,
                         cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def cpu_tables(baseline: str, rounds: int, tasks=("platter", "pour")) -> None:
    runs = {"new": [], "baseline": []}
    for _ in range(rounds):
        for name, tree in (("baseline", baseline), ("new", HERE)):
            runs[name].append(serial_cpu(tree, tasks))
    print(f"30 x 15 single-orientation tables, serial CPU in one process (scenes and kernels loaded first), "
          f"{rounds} rounds alternated, load {os.getloadavg()[0]:.1f}:")
    for task in tasks:
        n = [r[task] for r in runs["new"]]
        b = [r[task] for r in runs["baseline"]]
        print(f"  {task:8s} new {', '.join(f'{x:.2f}' for x in n)} s, baseline {', '.join(f'{x:.2f}' for x in b)} s; "
              f"p50 ratio x{np.median(n) / np.median(b):.3f}")


def run_table(tree: str) -> dict:
    env = dict(os.environ, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, "-c", _TABLE], env=env, capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def tables(baseline: str, rounds: int) -> None:
    runs = {"new": [], "baseline": []}
    for _ in range(rounds):
        for name, tree in (("baseline", baseline), ("new", HERE)):
            runs[name].append(run_table(tree))
    print(f"30 x 15 single-orientation tables, {rounds} rounds alternated (fresh process each, 2 workers):")
    for task in TASKS:
        b, n = runs["baseline"][0][task], runs["new"][0][task]
        diff = sum(x != y for x, y in zip(b["cells"], n["cells"]))
        same_plans = all(r[task]["plans"] == b["plans"] for k in runs for r in runs[k])
        wb = [r[task]["wall"] for r in runs["baseline"]]
        wn = [r[task]["wall"] for r in runs["new"]]
        loads = ", ".join(f"{r[task]['load']:.1f}" for k in runs for r in runs[k])
        print(f"  {task:8s} cells differing {diff} of {len(b['cells'])}; plans {n['plan']} = {b['plan']}, "
              f"task {n['task']} = {b['task']}; plan paths hash equal: {same_plans}; wall p50 new {np.median(wn):.2f} s / "
              f"baseline {np.median(wb):.2f} s (x{np.median(wn) / np.median(wb):.2f}) at load {loads}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer passes")
    ap.add_argument("--baseline", default=None, metavar="TREE", help="a checkout before issue 27, for the 30 x 15 tables")
    ap.add_argument("--cpu-only", action="store_true", help="with --baseline: only the serial CPU comparison")
    args = ap.parse_args()
    if not args.cpu_only:
        goal_search(3 if args.quick else 7)
    if args.baseline:
        cpu_tables(args.baseline, 1 if args.quick else 3)
        if not args.cpu_only:
            tables(args.baseline, 1 if args.quick else 2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
