"""Seeded test environments: collision objects around each task's area (the paper's Sec. VI.D).

Each task has 15 environments, generated ONCE by `python -m ckf.environments generate --seed N`
and stored in `ckf/data/environments/<task>.json`; `load_environments(task)` only reads them,
nothing is re-rolled at run time.

How an environment is made: most environments get one *blocker*, an object standing on the
table (or hanging above it) right next to, or on, the natural position of one of the task's
keyframes, but smaller than that keyframe's region; plus 1-3 clutter objects elsewhere around
the task area that leave the keyframe regions free. A candidate is kept only if a skill with
generous boxes (the natural keyframes' spreads) still plans in it with two seeds, the arm's
start pose is collision-free, and, for a blocker environment, a skill with tiny boxes at the
natural positions fails in it. So small or badly placed c-keyframes fail and generous, correct
ones succeed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Iterable

import numpy as np

from ckf.tasks import TASKS, SceneObject, TaskSpec, get_task

SCHEMA = "ckf.environments"
SCHEMA_VERSION = 1
N_ENVIRONMENTS = 15
N_BLOCKED = 10
DATA_DIR = Path(__file__).parent / "data" / "environments"
OBSTACLE_RGBA = (0.75, 0.2, 0.6, 0.85)
#: Scale of the "tiny boxes at one spot" skill used to check that blockers bite.
TINY_SCALE = 0.05


class EnvironmentDataError(ValueError):
    pass


@dataclasses.dataclass(frozen=True)
class Environment:
    name: str
    task: str
    obstacles: tuple[SceneObject, ...]
    note: str = ""

    def to_dict(self) -> dict:
        return {"name": self.name, "note": self.note, "obstacles": [o.to_dict() for o in self.obstacles]}

    @classmethod
    def from_dict(cls, d: dict, task: str) -> "Environment":
        return cls(d["name"], task, tuple(SceneObject.from_dict(o) for o in d["obstacles"]), d.get("note", ""))


def data_path(task: str, directory: Path | None = None) -> Path:
    return Path(directory or DATA_DIR) / f"{get_task(task).name}.json"


def load_environments(task: str | TaskSpec, directory: str | Path | None = None) -> list[Environment]:
    """The stored test environments of a task."""
    task = get_task(task)
    path = data_path(task.name, Path(directory) if directory else None)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise EnvironmentDataError(
            f"{path}: no test environments for task '{task.name}'. Fix: run "
            f"`python -m ckf.environments generate --seed 0 --task {task.name}`") from None
    except json.JSONDecodeError as e:
        raise EnvironmentDataError(f"{path}: not valid JSON ({e.msg}, line {e.lineno}). Fix: regenerate "
                                   "it with `python -m ckf.environments generate --seed N --force`") from None
    if doc.get("schema") != SCHEMA or doc.get("version") != SCHEMA_VERSION:
        raise EnvironmentDataError(f"{path}: field 'schema'/'version': expected {SCHEMA} v{SCHEMA_VERSION}. "
                                   "Fix: regenerate the file")
    try:
        return [Environment.from_dict(e, task.name) for e in doc["environments"]]
    except (KeyError, TypeError, ValueError) as e:
        raise EnvironmentDataError(f"{path}: bad environment entry ({e}). Fix: regenerate the file") from None


def get_environment(task: str, name: str) -> Environment:
    for e in load_environments(task):
        if e.name == name:
            return e
    raise KeyError(f"task '{task}' has no environment '{name}'")


def describe(envs: Environment | Iterable[Environment]) -> str:
    """Human-readable lines: one header per environment, one line per obstacle."""
    if isinstance(envs, Environment):
        envs = [envs]
    lines = []
    for e in envs:
        lines.append(f"{e.name} ({e.task}): {len(e.obstacles)} obstacles" + (f" - {e.note}" if e.note else ""))
        for o in e.obstacles:
            size = " x ".join(f"{200 * s:.0f}" for s in (o.size if o.kind == "box" else (o.size[0], o.size[0], o.size[1])))
            pos = ", ".join(f"{p:+.2f}" for p in o.pos)
            lines.append(f"    {o.kind:8s} {size:>16s} cm at [{pos}]")
    return "\n".join(lines)


# -- generation ----------------------------------------------------------------------------------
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
             progress: bool = False, max_candidates: int = 400) -> list[Environment]:
    """Roll and validate environments for one task (slow: plans in every candidate)."""
    from ckf.planning import plan_skill, skill_from_natural
    from ckf.scenes import build_scene

    task = get_task(task)
    rng = np.random.default_rng([int(seed), sorted(TASKS).index(task.name)])
    generous = skill_from_natural(task, scale=1.0)
    tiny = skill_from_natural(task, scale=TINY_SCALE)
    blockable = [i for i, k in enumerate(task.natural_keyframes) if max(k.spread) > 0.02]
    envs: list[Environment] = []
    tries = 0
    while len(envs) < n:
        tries += 1
        if tries > max_candidates:
            raise RuntimeError(f"{task.name}: only {len(envs)} valid environments in {max_candidates} candidates")
        blocked = blockable[len(envs) % len(blockable)] if len(envs) < n_blocked else None
        obstacles, note = _candidate(task, rng, blocked)
        scene = build_scene(task, obstacles)
        if scene.in_collision(scene.home_qpos, "open"):
            continue
        if not all(plan_skill(generous, scene, seed=s).success for s in (0, 1)):
            continue
        if blocked is not None and plan_skill(tiny, scene, seed=0).success:
            continue
        env = Environment(f"{task.name}-{len(envs) + 1:02d}", task.name, tuple(obstacles), note)
        envs.append(env)
        if progress:
            print(f"  {env.name}: {note} ({tries} candidates so far)", file=sys.stderr)
    return envs


def save_environments(task: str, envs: list[Environment], seed: int, directory: Path | None = None,
                      force: bool = False) -> Path:
    path = data_path(task, directory)
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists; the stored environments are fixed data. "
                              "Pass --force to replace them (results will no longer be comparable)")
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"schema": SCHEMA, "version": SCHEMA_VERSION, "task": task, "seed": int(seed),
           "generator": "ckf.environments.generate", "environments": [e.to_dict() for e in envs]}
    path.write_text(json.dumps(doc, indent=1) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ckf.environments")
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate", help="generate and store the test environments (once)")
    g.add_argument("--seed", type=int, required=True)
    g.add_argument("--task", choices=list(TASKS), action="append")
    g.add_argument("--force", action="store_true", help="replace existing stored environments")
    g.add_argument("--dir", type=Path, default=None)
    d = sub.add_parser("describe", help="describe the stored environments")
    d.add_argument("--task", choices=list(TASKS), action="append")
    args = ap.parse_args(argv)
    tasks = args.task or list(TASKS)
    if args.cmd == "generate":
        for t in tasks:
            path = data_path(t, args.dir)
            if path.exists() and not args.force:
                print(f"{path} exists; refusing to overwrite fixed test data (use --force)", file=sys.stderr)
                return 1
        for t in tasks:
            print(f"generating {t} ...", file=sys.stderr)
            envs = generate(t, args.seed, progress=True)
            print(save_environments(t, envs, args.seed, args.dir, force=args.force))
        return 0
    for t in tasks:
        print(describe(load_environments(t)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
