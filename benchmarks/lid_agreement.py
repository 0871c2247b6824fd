"""Kinematic lid check vs the physics check (issue 16): `python benchmarks/lid_agreement.py [--baseline TREE]`.

For four box skills (the natural one, the GUI's default new box, every box 1 m x 1 m x 0.6 m, the
push keyframe 40 cm sideways) in the 15 test and the 15 training environments: the plan (the
robustness evaluation's seed), its kinematic verdict (`ckf.task_check.check_plan`: does the
planned motion close the lid), task-valid success (that AND 3/4 of the goal samples in the
boxes) and the physics verdict (`ckf.world.execute`: the plan executed in the physical world, lid at
least 80 degrees at rest). Prints the agreement table and the task check's CPU per environment
(`environment_result`: tool paths + plan check + 16 goal samples), medians; with --baseline the
same CPU figure of another checkout's task check on the same plans, in a subprocess.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time

import numpy as np


def skills():
    from ckf.planning import skill_from_natural
    from ckf.skill import Skill
    from study.session.teaching.editor import default_keyframe

    nat = skill_from_natural("box")
    kfs = list(nat.keyframes)
    kfs[1] = kfs[1].replace(center=kfs[1].center + np.array([0.0, 0.4, 0.0]))
    return {"natural": nat, "GUI default box": Skill("default", "box", (default_keyframe("box"),)),
            "giant boxes": Skill("giant", "box", tuple(k.replace(half_extents=np.array([0.5, 0.5, 0.3]))
                                                        for k in nat.keyframes)),
            "push 40 cm sideways": Skill("misplaced", "box", tuple(kfs))}


def collect() -> list[dict]:
    from ckf.environments import load_environments
    from ckf.planning import plan_skill
    from ckf.robustness import _scene_for, _world_for, planning_seed
    from ckf.world import execute

    rows = []
    for which in ("test", "training"):
        for ei, env in enumerate(load_environments("box", which=which)):
            scene = _scene_for("box", env)
            for name, sk in skills().items():
                plan = plan_skill(sk, scene, seed=planning_seed(0, ei))
                v = execute(plan, _world_for("box", env), record=False).outcome
                rows.append({"set": which, "env": ei, "skill": name, "plan": plan, "physics": v.done,
                             "physics_reason": v.reason})
    return rows


_TIMING = r"""
import pickle, sys, time, json
import numpy as np
from ckf.environments import load_environments
from ckf.robustness import _scene_for, environment_result
rows, skills = pickle.load(open(sys.argv[1], "rb"))
out = {}
for r in rows:
    env = load_environments("box", which=r["set"])[r["env"]]
    scene = _scene_for("box", env)
    environment_result(env.name, skills[r["skill"]], r["plan"], scene, 0, r["env"])  # warm
    t = time.process_time()
    res = environment_result(env.name, skills[r["skill"]], r["plan"], scene, 0, r["env"])
    out.setdefault(r["skill"], []).append(time.process_time() - t)
print(json.dumps({k: float(np.median(v)) for k, v in out.items()}))
"""


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", metavar="TREE", help="another checkout whose task check to time on the same plans")
    args = ap.parse_args()
    from ckf.robustness import environment_result, plan_tool_paths, start_tool_pose, _scene_for
    from ckf.environments import load_environments
    from ckf.task_check import check_plan

    t0 = time.perf_counter()
    rows = collect()
    print(f"planned and simulated {len(rows)} skill-environments in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    sk = skills()
    table: dict[tuple, list[int]] = {}
    disagree = []
    for r in rows:
        env = load_environments("box", which=r["set"])[r["env"]]
        scene = _scene_for("box", env)
        plan = r["plan"]
        paths = plan_tool_paths(scene, plan) if plan.success else None
        kin = check_plan("box", plan, start_tool_pose(scene), scene.obstacles, paths)
        res = environment_result(env.name, sk[r["skill"]], plan, scene, 0, r["env"])
        t = table.setdefault((r["skill"], r["set"]), [0, 0, 0, 0, 0, 0])
        t[0] += plan.success
        t[1] += kin.done
        t[2] += bool(res.task_done)
        t[3] += r["physics"]
        t[4] += kin.done == r["physics"]
        t[5] += 1
        if kin.done != r["physics"]:
            disagree.append(f"{env.name} {r['skill']}: kinematic {'closes' if kin.done else 'open: ' + kin.reason}; "
                            f"physics {'closes' if r['physics'] else r['physics_reason']}")
    print("| skill | set | plans | planned motion closes the lid (kinematic) | does the task (task-valid) "
          "| closes in physics | kinematic = physics |")
    print("|---|---|---|---|---|---|---|")
    for (name, which), t in table.items():
        n = t[5]
        print(f"| {name} | {which} | {t[0]}/{n} | {t[1]}/{n} | {t[2]}/{n} | {t[3]}/{n} | {t[4]}/{n} |")
    total = sum(t[4] for t in table.values()), sum(t[5] for t in table.values())
    print(f"\nagreement kinematic vs physics on the planned motions: {total[0]}/{total[1]}")
    for d in disagree:
        print("  differs:", d)
    with tempfile.NamedTemporaryFile(suffix=".pkl", delete=False) as f:
        pickle.dump(([{k: v for k, v in r.items() if k != "physics_reason"} for r in rows], sk), f)
    trees = [("this tree", os.getcwd())] + ([("baseline", args.baseline)] if args.baseline else [])
    cpu = {}
    for label, tree in trees:
        out = subprocess.run([sys.executable, "-c", _TIMING, f.name], capture_output=True, text=True,
                             env=dict(os.environ, PYTHONPATH=tree), cwd=tree)
        if out.returncode:
            print(out.stderr, file=sys.stderr)
            return 1
        cpu[label] = json.loads(out.stdout)
    os.unlink(f.name)
    print("\ntask check CPU per environment (environment_result, median ms):")
    for name in sk:
        line = f"  {name:22s} " + "  ".join(f"{label} {1000 * cpu[label][name]:.1f}" for label, _ in trees)
        if args.baseline:
            line += f"  (x{cpu['this tree'][name] / cpu['baseline'][name]:.2f})"
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
