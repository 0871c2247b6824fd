"""Rolling the seeded environments of a task, once: the candidates, and the plans that keep one.

How an environment is made: most environments get one *blocker*, an object standing on the
table (or hanging above it) right next to, or on, the natural position of one of the task's
keyframes, but smaller than that keyframe's region; plus 1-3 clutter objects elsewhere around
the task area that leave the keyframe regions free. A candidate is kept only if a skill with
generous boxes (the natural keyframes' spreads) still plans in it with two seeds, the arm's
start pose is collision-free, and, for a blocker environment, a skill with tiny boxes at the
natural positions fails in it. So small or badly placed c-keyframes fail and generous, correct
ones succeed.

It plans in every candidate (ckf.robustness), so it is slow and lives apart from
`ckf.environments`, which only reads the stored sets.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ckf.environments import (N_BLOCKED, N_ENVIRONMENTS, SETS, Environment, data_path, save_environments)
from ckf.robustness import plan_tool_paths, planning_seed, start_tool_pose
from ckf.tasks import TASKS, SceneObject, TaskSpec, get_task

OBSTACLE_RGBA = (0.75, 0.2, 0.6, 0.85)
#: Scale of the "tiny boxes at one spot" skill used to check that blockers bite.
TINY_SCALE = 0.05


def _boxes_overlap(c1, h1, c2, h2, margin=0.0) -> bool:
    return bool(np.all(np.abs(np.asarray(c1) - np.asarray(c2)) <= np.asarray(h1) + np.asarray(h2) + margin))


def _aabb(o: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    if o.kind == "box":
        return np.array(o.pos), np.array(o.size)  # obstacles are axis-aligned or yaw-only (small yaw)
    return np.array(o.pos), np.array([o.size[0], o.size[0], o.size[1]])


def _standing(kind: str, x: float, y: float, hx: float, hy: float, top: float, base: float, name: str,
              yaw: float = 0.0) -> SceneObject:
    hz = max((top - base) / 2, 0.01)
    quat = (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))
    if kind == "cylinder":
        return SceneObject(name, "cylinder", (min(hx, hy), hz), (x, y, base + hz), rgba=OBSTACLE_RGBA)
    return SceneObject(name, "box", (hx, hy, hz), (x, y, base + hz), quat, rgba=OBSTACLE_RGBA)


def _support_height(task: TaskSpec, x: float, y: float) -> float:
    """Top of whatever fixed object is under (x, y), else the table (0)."""
    top = 0.0
    for o in task.objects:
        if not o.collides:
            continue
        c, h = _aabb(o)
        if abs(x - c[0]) <= h[0] and abs(y - c[1]) <= h[1]:
            top = max(top, c[2] + h[2])
    return top


def _blocker(task: TaskSpec, rng: np.random.Generator, k_index: int, name: str) -> SceneObject:
    nk = task.natural_keyframes[k_index]
    p = np.array(nk.position)
    s = np.array(nk.spread)
    off = rng.uniform(-0.35, 0.35, 2) * s[:2]
    hx = max(0.02, rng.uniform(0.25, 0.5) * s[0])
    hy = max(0.02, rng.uniform(0.25, 0.5) * s[1])
    x, y = p[0] + off[0], p[1] + off[1]
    if rng.uniform() < 0.3 and p[2] > 0.15:
        # a hanging slab right at the keyframe's height
        hz = rng.uniform(0.015, 0.03)
        return SceneObject(name, "box", (hx, hy, hz), (x, y, p[2] + rng.uniform(-0.3, 0.3) * s[2]),
                           rgba=OBSTACLE_RGBA)
    base = _support_height(task, x, y)
    kind = "cylinder" if rng.uniform() < 0.4 else "box"
    return _standing(kind, x, y, hx, hy, p[2] + rng.uniform(0.02, 0.08), base, name,
                     yaw=float(rng.uniform(-0.3, 0.3)))


def _clutter(task: TaskSpec, rng: np.random.Generator, name: str) -> SceneObject | None:
    c = np.array(task.area_center)
    h = np.array(task.area_half_extents)
    for _ in range(50):
        x = c[0] + rng.uniform(-1.4, 1.4) * h[0]
        y = c[1] + rng.uniform(-1.4, 1.4) * h[1]
        hx, hy = rng.uniform(0.02, 0.06, 2)
        top = rng.uniform(0.06, 0.3)
        kind = "cylinder" if rng.uniform() < 0.4 else "box"
        o = _standing(kind, x, y, hx, hy, top, _support_height(task, x, y), name,
                      yaw=float(rng.uniform(-0.3, 0.3)))
        oc, oh = _aabb(o)
        if np.hypot(x, y) < 0.22:  # keep clear of the arm's base
            continue
        clash = False
        for nk in task.natural_keyframes:
            if _boxes_overlap(oc, oh, nk.position, nk.spread, margin=0.1):
                clash = True
        for obj in task.objects:
            if not obj.collides and _boxes_overlap(oc, oh, *_aabb(obj), margin=0.06):
                clash = True  # the cup / lid stay free
        if not clash:
            return o
    return None


def _in_the_goals_way(task: TaskSpec, position) -> bool:
    """Whether a point lies where the task's goal must move (the lid's closing sweep): a blocker
    there makes the task impossible for every skill, so such keyframes get no blocker (found by
    the physics check: 6 of the first 15 box environments had the lid's way shut blocked). The
    goal module says where that is (`ckf.goals.Goal.in_the_way`)."""
    from ckf.goals import goal_for

    return task.goal is not None and goal_for(task).in_the_way(position)


def _through_the_held_object(task: TaskSpec, obstacles: list[SceneObject]) -> bool:
    """Whether an obstacle stands in (or within 1 cm of) the object the hand must pick up, where
    it starts: no skill could carry it away (found by the planner's held-cup check, ckf.held:
    in the stored pour test set, pour-04, -07 and -10 have the lift blocker through the cup)."""
    if task.grasp is None:
        return False
    oc, oh = _aabb(task.object(task.grasp.object))
    return any(_boxes_overlap(oc, oh, *_aabb(o), margin=0.01) for o in obstacles)


def _candidate(task: TaskSpec, rng: np.random.Generator, blocked: int | None) -> tuple[list[SceneObject], str]:
    obstacles: list[SceneObject] = []
    note = "clutter only"
    if blocked is not None:
        obstacles.append(_blocker(task, rng, blocked, "blocker"))
        note = f"blocks part of keyframe '{task.natural_keyframes[blocked].label}'"
    for i in range(int(rng.integers(1, 4))):
        o = _clutter(task, rng, f"clutter_{i}")
        if o is not None:
            obstacles.append(o)
    return obstacles, note


def generate(task: str | TaskSpec, seed: int, n: int = N_ENVIRONMENTS, n_blocked: int = N_BLOCKED,
             progress: bool = False, max_candidates: int = 400, which: str = "test") -> list[Environment]:
    """Roll and validate environments for one task (slow: plans in every candidate).

    A candidate is also kept only if the generous skill's plan does the task there (task-valid
    success, ckf.task_check); the test set stored before that check passes it too (tested).
    Training environments are named `<task>-tNN`, test environments `<task>-NN`."""
    from ckf.planning import plan_skill, skill_from_natural
    from ckf.scenes import build_scene
    from ckf.task_check import check_plan, needs_paths

    task = get_task(task)
    rng = np.random.default_rng([int(seed), sorted(TASKS).index(task.name)])
    generous = skill_from_natural(task, scale=1.0)
    tiny = skill_from_natural(task, scale=TINY_SCALE)
    blockable = [i for i, k in enumerate(task.natural_keyframes)
                 if max(k.spread) > 0.02 and not _in_the_goals_way(task, k.position)]
    envs: list[Environment] = []
    tries = 0
    while len(envs) < n:
        tries += 1
        if tries > max_candidates:
            raise RuntimeError(f"{task.name}: only {len(envs)} valid environments in {max_candidates} candidates")
        blocked = blockable[len(envs) % len(blockable)] if len(envs) < n_blocked else None
        obstacles, note = _candidate(task, rng, blocked)
        if _through_the_held_object(task, obstacles):
            continue
        scene = build_scene(task, obstacles)
        if scene.in_collision(scene.home_qpos, "open"):
            continue
        # seeds 0 and 1, and the seed the robustness evaluation (seed 0) plans this slot with
        seeds = sorted({0, 1, planning_seed(0, len(envs))})
        plans = [plan_skill(generous, scene, seed=s) for s in seeds]
        if not all(p.success for p in plans):
            continue
        start = start_tool_pose(scene)
        if not all(check_plan(task, p, start, obstacles,
                              plan_tool_paths(scene, p) if needs_paths(task) else None).done for p in plans):
            continue
        if blocked is not None and plan_skill(tiny, scene, seed=0).success:
            continue
        prefix = "t" if which == "training" else ""
        env = Environment(f"{task.name}-{prefix}{len(envs) + 1:02d}", task.name, tuple(obstacles), note)
        envs.append(env)
        if progress:
            print(f"  {env.name}: {note} ({tries} candidates so far)", file=sys.stderr)
    return envs


def main(argv: list[str] | None = None) -> int:
    """`python -m ckf.environment_generator --seed N [--task T] [--set test|training] [--force]`: roll
    and store each task's environments; 1 (nothing written) if a stored file exists without --force."""
    g = argparse.ArgumentParser(prog="python -m ckf.environment_generator",
                                description="generate and store a task's environments (once)")
    g.add_argument("--seed", type=int, required=True)
    g.add_argument("--task", choices=list(TASKS), action="append")
    g.add_argument("--force", action="store_true", help="replace existing stored environments")
    g.add_argument("--dir", type=Path, default=None)
    g.add_argument("--set", choices=SETS, default="test", dest="which",
                   help="test (the robustness measure, seed 0) or training (feedback only, seed 1)")
    args = g.parse_args(argv)
    tasks = args.task or list(TASKS)
    if True:
        for t in tasks:
            path = data_path(t, args.dir, args.which)
            if path.exists() and not args.force:
                print(f"{path} exists; refusing to overwrite fixed test data (use --force)", file=sys.stderr)
                return 1
        for t in tasks:
            print(f"generating {args.which} {t} ...", file=sys.stderr)
            envs = generate(t, args.seed, progress=True, which=args.which)
            print(save_environments(t, envs, args.seed, args.dir, force=args.force, which=args.which))
        return 0


if __name__ == "__main__":
    sys.exit(main())
