"""Rolling the seeded environments of a task, once: the candidates, and the plans that keep one.

How an environment is made: most environments get one *blocker*, an object standing on the
table (or hanging above it) somewhere in the region of one of the task's keyframes, but smaller
than that region; plus 1-3 clutter objects elsewhere around the task area that leave the
keyframe regions free. No obstacle reaches into a region the task's goal keeps clear
(`ckf.goals.Goal.keep_clear`: the cup where it stands, the pour's region over the bowl). A
candidate is kept only if a skill with generous boxes (the natural keyframes' spreads) still
plans in it and does the task with three seeds (the evaluation's one also in physics), the arm's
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
#: A blocker's centre lies within this fraction of its keyframe's spread of the natural
#: position (1: anywhere in the region). 0.35 until 2026-12-22, when the pour sets were
#: regenerated: with the carried cup checked, a blocker that near the centre of a lift or
#: upright region left the cup no room in 19 of 20 candidates.
BLOCKER_OFFSET = 1.0
#: A blocker slot that refused this many candidates in a row moves on to the next blockable
#: keyframe (the pour training set's 7th slot refused 253 lift blockers: the lift and upright
#: regions overlap, and a slab that blocks the lift pose often blocks both). The pour test set
#: never needed more than 110 in a row, so the rule leaves it as it was generated.
SLOT_PATIENCE = 150


def _boxes_overlap(c1, h1, c2, h2, margin=0.0) -> bool:
    return bool(np.all(np.abs(np.asarray(c1) - np.asarray(c2)) <= np.asarray(h1) + np.asarray(h2) + margin))


def _aabb(o: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned box (centre, half-extents) around an obstacle (boxes turn about z only)."""
    if o.kind == "box":
        c, sn = abs(o.quat[0] ** 2 - o.quat[3] ** 2), abs(2 * o.quat[0] * o.quat[3])  # |cos|, |sin| of the yaw
        hx, hy, hz = o.size
        return np.array(o.pos), np.array([c * hx + sn * hy, sn * hx + c * hy, hz])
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
    off = rng.uniform(-BLOCKER_OFFSET, BLOCKER_OFFSET, 2) * s[:2]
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
    """Whether a point lies where the task's goal must move (the lid's closing sweep, the bowl's
    pour column): a blocker there makes the task impossible for every skill, so such keyframes
    get no blocker (found by the physics check: 6 of the first 15 box environments had the lid's
    way shut blocked). The goal module says where that is (`ckf.goals.Goal.in_the_way`)."""
    from ckf.goals import goal_for

    return task.goal is not None and goal_for(task).in_the_way(position)


def _in_a_clear_region(task: TaskSpec, obstacles: list[SceneObject]) -> bool:
    """Whether an obstacle reaches into a region the goal keeps clear (`ckf.goals.Goal.keep_clear`:
    the cup where it starts, grown by the grasp's reach; the pour's column over the bowl). Found
    by the planner's held-cup check (ckf.held): in the pour sets stored before it, the lift
    blocker stood through the cup in pour-04, -07, -10, -t01 and -t04."""
    from ckf.goals import goal_for

    if task.goal is None:
        return False
    regions = goal_for(task).keep_clear()
    return any(r.meets_box(*_aabb(o)) for o in obstacles for r in regions)


def _does_the_task(task: TaskSpec, scene, plan, obstacles: list[SceneObject], physics: bool) -> bool:
    """Whether a successful plan does the task: the kinematic check, then (`physics`) the plan
    executed in the physical world (ckf.world), the measure itself."""
    from ckf.task_check import check_plan, needs_paths

    start = start_tool_pose(scene)
    if not check_plan(task, plan, start, obstacles, plan_tool_paths(scene, plan) if needs_paths(task) else None).done:
        return False
    if not physics or task.goal is None:
        return True
    from ckf.world import World, execute

    return bool(execute(plan, World(task, obstacles), record=False).outcome.done)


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
             progress: bool = False, max_candidates: int = 400, which: str = "test",
             physics: bool = True) -> list[Environment]:
    """Roll and validate environments for one task (slow: plans in every candidate).

    A candidate is also kept only if the generous skill's plans do the task there (task-valid
    success, ckf.task_check) and, with `physics`, the one the robustness evaluation makes for
    that slot does it in the physical world (ckf.world); no obstacle may reach into a region the
    goal keeps clear (`ckf.goals.Goal.keep_clear`).
    Training environments are named `<task>-tNN`, test environments `<task>-NN`."""
    from ckf.planning import plan_skill, skill_from_natural
    from ckf.scenes import build_scene

    task = get_task(task)
    rng = np.random.default_rng([int(seed), sorted(TASKS).index(task.name)])
    generous = skill_from_natural(task, scale=1.0)
    tiny = skill_from_natural(task, scale=TINY_SCALE)
    blockable = [i for i, k in enumerate(task.natural_keyframes)
                 if max(k.spread) > 0.02 and not _in_the_goals_way(task, k.position)]
    envs: list[Environment] = []
    tries = 0
    skipped = 0     # blocker slots that moved on to the next keyframe (SLOT_PATIENCE)
    refused = 0     # candidates refused in a row for this slot
    while len(envs) < n:
        tries += 1
        if tries > max_candidates:
            raise RuntimeError(f"{task.name}: only {len(envs)} valid environments in {max_candidates} candidates")
        if refused >= SLOT_PATIENCE:
            skipped, refused = skipped + 1, 0
        refused += 1
        blocked = blockable[(len(envs) + skipped) % len(blockable)] if len(envs) < n_blocked else None
        obstacles, note = _candidate(task, rng, blocked)
        if _in_a_clear_region(task, obstacles):
            continue
        scene = build_scene(task, obstacles)
        if scene.in_collision(scene.home_qpos, "open"):
            continue
        # the cheap refusals first: a blocker that lets the tiny skill through, then each seed
        if blocked is not None and plan_skill(tiny, scene, seed=0).success:
            continue
        # seeds 0 and 1, and the seed the robustness evaluation (seed 0) plans this slot with;
        # that one's plan must also do the task in physics (`physics`), as the measure judges it
        eval_seed = planning_seed(0, len(envs))
        ok = True
        for s in sorted({0, 1, eval_seed}):
            plan = plan_skill(generous, scene, seed=s)
            if not plan.success or not _does_the_task(task, scene, plan, obstacles, physics and s == eval_seed):
                ok = False
                break
        if not ok:
            continue
        refused = 0
        prefix = "t" if which == "training" else ""
        env = Environment(f"{task.name}-{prefix}{len(envs) + 1:02d}", task.name, tuple(obstacles), note)
        envs.append(env)
        if progress:
            print(f"  {env.name}: {note} ({tries} candidates so far)", file=sys.stderr)
    return envs


def main(argv: list[str] | None = None) -> int:
    """`python -m ckf.environment_generator --seed N [--task T] [--set test|training] [--force]
    [--max-candidates K]`: roll
    and store each task's environments; 1 (nothing written) if a stored file exists without --force."""
    g = argparse.ArgumentParser(prog="python -m ckf.environment_generator",
                                description="generate and store a task's environments (once)")
    g.add_argument("--seed", type=int, required=True)
    g.add_argument("--task", choices=list(TASKS), action="append")
    g.add_argument("--force", action="store_true", help="replace existing stored environments")
    g.add_argument("--dir", type=Path, default=None)
    g.add_argument("--max-candidates", type=int, default=400,
                   help="give up (nothing written) after this many candidates per task")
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
            envs = generate(t, args.seed, progress=True, which=args.which, max_candidates=args.max_candidates)
            print(save_environments(t, envs, args.seed, args.dir, force=args.force, which=args.which))
        return 0


if __name__ == "__main__":
    sys.exit(main())
