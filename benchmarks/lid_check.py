"""The kinematic lid check's cost and its verdicts: `python benchmarks/lid_check.py [--baseline TREE]
[--record FILE | --compare FILE] [--rounds N]`.

Inputs: four box skills (benchmarks/lid_agreement.py's: natural, GUI default box, giant boxes,
push 40 cm sideways), each planned once in the 15 test and 15 training environments with the
robustness evaluation's seed, plus the hand-made poses of tests/test_task_check.py. For each:
the plan check (`check_plan` along the plan's timed tool paths) and 16 goal samples in the boxes
(`region_fraction`'s straight lines, the evaluation's generator) and 64 more (seeds 1-4), every
sample's done / failure code / decisive c-keyframe / lid angle, and the verdict texts.

--record FILE stores them (a pickle; keep it out of the repo), --compare FILE checks this tree
gives the same (lid angles within 1e-9 degrees). Timing: the task check's CPU over all inputs
(plan checks + 16 goal samples) and `evaluate_many` of the natural box skill (planning + check,
15 test scenes), this tree and --baseline TREE in alternate subprocesses on the same inputs;
medians of --rounds rounds and their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile

import numpy as np

TOL_DEG = 1e-9


def inputs() -> list[dict]:
    """(skill, start, obstacles, plan, tool paths) per skill and environment."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from lid_agreement import skills

    from ckf.environments import load_environments
    from ckf.planning import plan_skill
    from ckf.robustness import _scene_for, plan_tool_paths, planning_seed, start_tool_pose

    out = []
    for which in ("test", "training"):
        for ei, env in enumerate(load_environments("box", which=which)):
            scene = _scene_for("box", env)
            for name, sk in skills().items():
                plan = plan_skill(sk, scene, seed=planning_seed(0, ei))
                out.append({"case": f"{which} {env.name} {name}", "env": ei, "skill": sk, "plan": plan,
                            "start": start_tool_pose(scene), "obstacles": tuple(scene.obstacles),
                            "paths": plan_tool_paths(scene, plan) if plan.success else None})
    return out


def hand_made() -> list[tuple[str, object, list, tuple]]:
    """The box poses of tests/test_task_check.py: (name, start, poses, obstacles)."""
    from ckf import task_check as T
    from ckf.tasks import PUSH, SIDE, TASKS, SceneObject
    from study.session.teaching.editor import default_keyframe

    def pose(p, q, hand):
        return T.Pose(np.array(p, float), T.quat_matrix(q), hand)

    start = (0.3, 0.0, 0.35)
    nk = TASKS["box"].natural_keyframes
    behind, push, press = (pose(k.position, k.orientation, k.hand) for k in nk)
    k = default_keyframe("box")
    rest = pose(k.center, k.orientation, k.hand)
    post = SceneObject("post", "box", (0.02, 0.02, 0.05), (0.52, -0.22, 0.15))
    return [("natural", start, [behind, push, press], ()),
            ("short", start, [behind, pose((0.37, -0.22, 0.24), PUSH, "closed")], ()),
            ("nudge", start, [behind, pose((0.39, -0.22, 0.24), PUSH, "closed")], ()),
            ("over", start, [pose((0.5, -0.22, 0.40), SIDE, "closed"), push, press], ()),
            ("beside", (0.3, 0.4, 0.35), [pose(np.array(nk[0].position) + [0, 0.4, 0], SIDE, "closed"),
                                          pose(np.array(nk[1].position) + [0, 0.4, 0], PUSH, "closed")], ()),
            ("post", start, [behind, push, press], (post,)),
            ("default rest", start, [rest], ()),
            ("default up", start, [rest, pose(np.asarray(k.center) + [0.0, 0.0, 0.3], k.orientation, k.hand)], ()),
            ("default back", start, [rest, pose((0.3, 0.0, 0.35), k.orientation, k.hand)], ())]


def _state(ch) -> dict:
    return {"ok": ch.ok.copy(), "code": ch.code.copy(), "kf": ch.kf.copy(), "value": ch.value.copy(),
            "angle": ch.angle.copy(), "text": [ch.text(j) if not ch.ok[j] else None for j in range(ch.n)]}


def _poses_state(start, poses, obstacles, paths=None) -> dict:
    from ckf.task_check import World
    from ckf.tasks import get_task

    world = World(get_task("box"), start, 1, "open", obstacles)
    for i, p in enumerate(poses):
        world.step(i, p.position[None], p.matrix[None], p.hand, paths[i] if paths is not None and i < len(paths) else None)
    return _state(world.finish())


def _region_state(skill, start, obstacles, rng, n=16) -> dict:
    """region_fraction's goal samples, every sample's state kept."""
    from ckf import kfgeom
    from ckf.task_check import World
    from ckf.tasks import get_task

    world = World(get_task("box"), start, n, "open", obstacles)
    for i, k in enumerate(skill.keyframes):
        world.step(i, kfgeom.sample(k, n, rng), kfgeom.matrices(k)[1], k.hand)
    return _state(world.finish())


def verdicts(cases: list[dict]) -> dict:
    from ckf.robustness import region_rng
    from ckf.task_check import assess, check_plan, check_poses, plan_poses, segment_times

    out = {}
    for c in cases:
        plan = c["plan"]
        r = {}
        if plan.success:
            seg = segment_times(plan)
            paths = [(p[0], p[1], seg[i] if i < len(seg) and len(seg[i]) == len(p[0]) else None)
                     for i, p in enumerate(c["paths"])]
            r["plan"] = _poses_state(c["start"], plan_poses(plan), c["obstacles"], paths)
            r["plan_verdict"] = check_plan("box", plan, c["start"], c["obstacles"], c["paths"])
        r["region"] = _region_state(c["skill"], c["start"], c["obstacles"], region_rng(0, c["env"]))
        for s in range(1, 5):
            r[f"region{s}"] = _region_state(c["skill"], c["start"], c["obstacles"], region_rng(s, c["env"]))
        r["assess"] = assess("box", c["skill"], plan, c["start"], region_rng(0, c["env"]),
                             obstacles=c["obstacles"], paths=c["paths"] if plan.success else None)
        out[c["case"]] = r
    for name, start, poses, obstacles in hand_made():
        out["hand-made " + name] = {"poses": _poses_state(start, poses, obstacles),
                                    "verdict": check_poses("box", start, poses, obstacles=obstacles)}
    return out


def differences(ref: dict, new: dict) -> list[str]:
    bad = []
    for case, r in ref.items():
        n = new.get(case)
        if n is None:
            bad.append(f"{case}: missing")
            continue
        for key, v in r.items():
            w = n[key]
            if isinstance(v, dict):
                for f in ("ok", "code", "kf", "text"):
                    if not np.array_equal(np.asarray(v[f], object), np.asarray(w[f], object)):
                        bad.append(f"{case} {key} {f}: {v[f]} != {w[f]}")
                for f in ("angle", "value"):
                    d = np.abs(np.asarray(v[f]) - np.asarray(w[f]))
                    if not (d <= TOL_DEG).all():
                        bad.append(f"{case} {key} {f}: differs by up to {d.max():.3g}")
            elif v != w:
                bad.append(f"{case} {key}: {v} != {w}")
    return bad


_TIMING = r"""
import pickle, sys, time, json
from ckf.robustness import region_rng
from ckf.task_check import assess
cases = pickle.load(open(sys.argv[1], "rb"))
what = sys.argv[2]
def check():
    for c in cases:
        p = c["plan"]
        assess("box", c["skill"], p, c["start"], region_rng(0, c["env"]), obstacles=c["obstacles"],
               paths=c["paths"] if p.success else None)
if what == "check":
    check()  # warm (hand points, caches)
    t = time.process_time(); check(); print(json.dumps(time.process_time() - t))
else:
    from ckf.environments import load_environments
    from ckf.planning import skill_from_natural
    from ckf.robustness import evaluate_many
    envs = load_environments("box"); sk = [skill_from_natural("box")]
    evaluate_many(sk, "box", envs, n_jobs=1, seed=0)  # warm (scenes, hand points)
    t = time.process_time(); evaluate_many(sk, "box", envs, n_jobs=1, seed=0)
    print(json.dumps(time.process_time() - t))
"""


def _time(tree: str, pkl: str, what: str) -> float:
    out = subprocess.run([sys.executable, "-c", _TIMING, pkl, what], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=tree), cwd=tree)
    if out.returncode:
        raise SystemExit(out.stderr)
    return json.loads(out.stdout)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--record", metavar="FILE", help="store this tree's verdicts")
    ap.add_argument("--compare", metavar="FILE", help="check this tree's verdicts against stored ones")
    ap.add_argument("--baseline", metavar="TREE", help="another checkout to time against")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    cases = inputs()
    if args.record or args.compare:
        v = verdicts(cases)
        if args.record:
            with open(args.record, "wb") as f:
                pickle.dump(v, f)
            print(f"recorded {len(v)} cases to {args.record}")
        if args.compare:
            with open(args.compare, "rb") as f:
                bad = differences(pickle.load(f), v)
            n = len(v)
            print(f"compared {n} cases: {'IDENTICAL' if not bad else f'{len(bad)} DIFFERENCES'}")
            for b in bad[:30]:
                print("  ", b)
            if bad:
                return 1
    if args.baseline:
        with tempfile.NamedTemporaryFile(suffix=".pkl", delete=False) as f:
            pickle.dump(cases, f)
        trees = {"this tree": os.getcwd(), "baseline": args.baseline}
        for what, label in (("check", f"task check, {len(cases)} skill-environments"),
                            ("evaluate", "evaluate_many natural box, 15 scenes")):
            t: dict[str, list[float]] = {k: [] for k in trees}
            for r in range(args.rounds):
                for k in (trees if r % 2 == 0 else reversed(list(trees))):
                    t[k].append(_time(trees[k], f.name, what))
            med = {k: float(np.median(v)) for k, v in t.items()}
            print(f"{label}: this tree {1000 * med['this tree']:.0f} ms CPU, baseline "
                  f"{1000 * med['baseline']:.0f} ms (x{med['this tree'] / med['baseline']:.2f}; "
                  f"medians of {args.rounds})")
        os.unlink(f.name)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
