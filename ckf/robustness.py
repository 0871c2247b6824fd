"""Robustness of c-keyframe skills: plan each in every stored test environment (paper Sec. VI.D).

`evaluate(skill)` plans the skill in its task's 15 environments and reports per-environment
planning success (`success`, the paper's measure) and failure reason, and task-valid success
(`task_done`: planned AND the planned motion does the task AND the boxes' goal region does it,
see `ckf.task_check`); `evaluate_many(skills)` does many skills at once (the analysis' whole
robustness table). Work is split by environment: a worker builds an environment's scene once
and plans every skill for it. Parallel with joblib (loky processes), or on a Dask distributed
cluster when given `scheduler=` (an address such as "tcp://10.0.0.5:8786", or a Client or
LocalCluster object). Deterministic: the planning seed of (skill, environment) is derived from
`seed` and the environment's index only.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from typing import Any, Callable, Iterable, Sequence

from ckf.environments import Environment, load_environments
from ckf.skill import Skill
from ckf.tasks import TaskSpec, get_task
from ckf.errors import CkfError


@dataclasses.dataclass(frozen=True)
class EnvironmentResult:
    """One skill planned in one test environment: did it plan (`success`, the paper's measure) and if not
    why and at which c-keyframe; did it do the task (`task_done`, by `measure`) and both verdicts.
    `planning_time_s` is wall-clock seconds."""

    environment: str
    success: bool
    reason: str = ""
    failed_keyframe: int | None = None
    detail: str = ""
    planning_time_s: float = 0.0
    #: task-valid success (None: not checked, e.g. a result cached before the check existed)
    task_done: bool | None = None
    #: fraction of the goal samples in the boxes that do the task (None: not checked)
    task_fraction: float | None = None
    task_reason: str = ""            # "" when done
    #: the c-keyframe (0-based) the task failed at: planning failure, wrong release/pour/push,
    #: or where the failing goal samples are most often decided (None: done, or not known)
    task_keyframe: int | None = None
    #: the physics measure (ckf.world; None: not run): the plan executed in the task's
    #: physical world, the task judged over the whole motion (issue 21)
    physics_done: bool | None = None
    physics_reason: str = ""
    #: the fast kinematic check's verdict (ckf.task_check; None: not run). `task_done` is the
    #: verdict of the measure the evaluation was run with (`measure`): "physics" or "kinematic"
    kinematic_done: bool | None = None
    measure: str = "kinematic"

    def to_dict(self) -> dict[str, Any]:
        """Every field as a JSON-ready dict (what `study evaluate --json` and the cache write)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "EnvironmentResult":
        """From to_dict() output; fields it lacks (older results) read as not checked (None)."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


@dataclasses.dataclass(frozen=True)
class RobustnessResult:
    """One skill's results in every test environment of its task, with the planning seed used."""

    skill: str
    skill_hash: str
    task: str
    seed: int
    results: tuple[EnvironmentResult, ...]

    @property
    def successes(self) -> int:
        """Environments where the skill plans (the paper's robustness measure)."""
        return sum(r.success for r in self.results)

    @property
    def total(self) -> int:
        """How many environments were evaluated (15 for the stored sets)."""
        return len(self.results)

    @property
    def task_successes(self) -> int | None:
        """Environments where the skill plans AND does the task; None if any was not checked."""
        if any(r.task_done is None for r in self.results):
            return None
        return sum(bool(r.task_done) for r in self.results)

    @property
    def physics_successes(self) -> int | None:
        """Environments where the executed plan does the task in physics; None if not run."""
        if not self.results or any(r.physics_done is None for r in self.results):
            return None
        return sum(bool(r.physics_done) for r in self.results)

    @property
    def kinematic_successes(self) -> int | None:
        """Environments where the kinematic check says the skill does the task; None if not run."""
        if not self.results or any(r.kinematic_done is None for r in self.results):
            return None
        return sum(bool(r.kinematic_done) for r in self.results)

    @property
    def measure(self) -> str:
        """The measure `task_done` is the verdict of ("physics" or "kinematic")."""
        return self.results[0].measure if self.results else "kinematic"

    def disagreements(self) -> list[EnvironmentResult]:
        """Environments where the kinematic and the physics verdicts on the task differ."""
        return [r for r in self.results if r.physics_done is not None and r.kinematic_done is not None
                and bool(r.physics_done) != bool(r.kinematic_done)]

    def summary(self) -> str:
        """One line, e.g. 'plans 11/15, does the task 9/15' (with the kinematic count under physics)."""
        ts = self.task_successes
        text = (f"plans {self.successes}/{self.total}, does the task "
                f"{'NA' if ts is None else ts}/{self.total}")
        if self.measure == "physics":
            ks = self.kinematic_successes
            text += f" (in physics; the kinematic check says {'NA' if ks is None else ks}/{self.total})"
        return text

    @property
    def rate(self) -> float:
        """Planning successes as a fraction of the environments (0.0 when there are none)."""
        return self.successes / self.total if self.total else 0.0

    def __str__(self) -> str:
        return f"{self.successes}/{self.total}"

    def outcomes(self) -> list[tuple[str, bool, str]]:
        """(environment, planned, reason) per environment, in order."""
        return [(r.environment, r.success, r.reason) for r in self.results]

    def to_dict(self) -> dict[str, Any]:
        """The counts and every environment's result as a JSON-ready dict (`study evaluate --json`)."""
        return {"skill": self.skill, "skill_hash": self.skill_hash, "task": self.task, "seed": self.seed,
                "successes": self.successes, "task_successes": self.task_successes,
                "physics_successes": self.physics_successes, "kinematic_successes": self.kinematic_successes,
                "measure": self.measure, "total": self.total,
                "results": [r.to_dict() for r in self.results]}

    def table(self) -> str:
        """A text table, one line per environment (plans, task, region %, reason) and the totals."""
        physics = self.measure == "physics"
        lines = [f"{'environment':14s} {'plans':6s} {'task':6s} " + (f"{'kinem.':7s}" if physics else "")
                 + f"{'region':7s} reason"]
        for r in self.results:
            why = "" if r.success else f"{r.reason} at keyframe {(r.failed_keyframe or 0) + 1}: {r.detail}"
            if r.success and r.task_done is False:
                why = r.task_reason
            task = "NA" if r.task_done is None else ("ok" if r.task_done else "FAIL")
            region = "NA" if r.task_fraction is None else f"{100 * r.task_fraction:.0f} %"
            kin = ""
            if physics:
                kin = f"{'NA' if r.kinematic_done is None else ('ok' if r.kinematic_done else 'FAIL'):7s}"
            lines.append(f"{r.environment:14s} {'ok' if r.success else 'FAIL':6s} {task:6s} {kin}{region:7s} {why}")
        lines.append(f"total: {self.summary()}")
        return "\n".join(lines)


#: Modules whose code decides a planning outcome (with the stored environment file, hashed by
#: the analysis' cache, and the libraries' versions below).
_EVALUATOR_MODULES = ("planning", "robot", "chain_ik", "_chain_kernel", "clearance", "_clearance_kernel", "scenes",
                      "tasks", "robustness", "skill", "task_check", "environments", "kfgeom", "world", "held",
                      "goals/__init__", "goals/cup", "goals/place", "goals/pour", "goals/lid", "goals/lid_check",
                      "_held_kernel", "_goal_kernel")


def evaluator_fingerprint() -> str:
    """A hash of everything besides the skill and the environment set that decides an outcome:
    the source of the planning modules, the default PlannerConfig and the versions of MuJoCo,
    OMPL, dm_control and numba. Any change gives a new value, so caches keyed by it never serve
    results of an older planner."""
    import hashlib
    import importlib.metadata as md
    from pathlib import Path

    from ckf.planning import PlannerConfig

    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in _EVALUATOR_MODULES:
        h.update(name.encode() + b"\0" + (here / f"{name}.py").read_bytes())
    h.update(repr(PlannerConfig()).encode())
    for dist in ("mujoco", "ompl", "dm_control", "numba"):
        try:
            h.update(f"{dist}={md.version(dist)}".encode())
        except md.PackageNotFoundError:
            h.update(f"{dist}=?".encode())
    return h.hexdigest()[:16]


def planning_seed(seed: int, env_index: int) -> int:
    """The planner's seed for environment `env_index` under evaluation seed `seed` (the same for every skill)."""
    return int(seed) * 1009 + int(env_index)


# -- the work unit (runs in a worker process) ----------------------------------------------------
_SCENES: dict[tuple, Any] = {}


def _cached_scene(cache: dict, limit: int, task: str, env: Environment, build: Callable):
    """A scene built once per process for (task, environment); the cache is emptied past `limit`."""
    key = (task, env.name, tuple(o.to_dict().__repr__() for o in env.obstacles))
    scene = cache.get(key)
    if scene is None:
        if len(cache) > limit:
            cache.clear()
        scene = cache[key] = build(task, env.obstacles)
    return scene


def _scene_for(task: str, env: Environment):
    from ckf.scenes import build_scene

    return _cached_scene(_SCENES, 64, task, env, build_scene)


def start_tool_pose(scene):
    """The tool pose (ckf.task_check.Pose) at the scene's start pose (where every plan starts)."""
    pose = getattr(scene, "_start_tool", None)
    if pose is None:
        from ckf.task_check import Pose, quat_matrix

        pos, quat = scene.kin.fk(scene.home_qpos)
        pose = Pose(pos, quat_matrix(quat), "open")
        scene._start_tool = pose
    return pose


def region_rng(seed: int, env_index: int):
    """The generator of an environment's goal samples (ckf.task_check.region_fraction)."""
    import numpy as np

    return np.random.default_rng([planning_seed(seed, env_index), 16])


def plan_tool_paths(scene, plan) -> list:
    """The tool poses (positions (m,3), rotations (m,3,3)) of a plan's trajectory samples, per
    keyframe segment (for goals whose outcome depends on the path, ckf.task_check.needs_paths)."""
    import numpy as np

    from ckf.task_check import quat_matrix

    out, prev = [], -1.0
    for tk in plan.keyframe_times:
        idx = np.nonzero((plan.times > prev) & (plan.times <= tk))[0]
        poses = [scene.kin.fk(plan.qpos[j]) for j in idx]
        out.append((np.array([p for p, _ in poses]).reshape(-1, 3),
                    np.array([quat_matrix(q) for _, q in poses]).reshape(-1, 3, 3)))
        prev = tk
    return out


def environment_result(env_name: str, skill: Skill, plan, scene, seed: int, env_index: int,
                       region: Any = None, verdict: Any = None) -> EnvironmentResult:
    """One environment's result from a skill's plan there: planning outcome + task outcome
    (`region`, `verdict`: the goal region's RegionResult and the plan's TaskVerdict if computed
    already, by ckf.task_check.region_fractions / check_plans)."""
    from ckf.task_check import assess, needs_paths

    fk = plan.failed_keyframe
    detail = "" if fk is None else plan.keyframes[-1].reason_detail
    paths = None
    if plan.success and verdict is None and needs_paths(scene.task):
        paths = plan_tool_paths(scene, plan)
    t = assess(scene.task, skill, plan, start_tool_pose(scene), None if region is not None else
               region_rng(seed, env_index), obstacles=scene.obstacles, paths=paths, region=region,
               verdict=verdict)
    return EnvironmentResult(env_name, plan.success, plan.reason, fk, detail, plan.planning_time_s,
                             t.done, t.fraction, t.reason, None if t.done else t.keyframe, kinematic_done=t.done)


_WORLDS: dict[tuple, Any] = {}

#: The two measures of task success: "physics" (the plan executed in ckf.world, judged over
#: the whole motion: the measure) and "kinematic" (ckf.task_check on the planned tool poses and
#: goal samples in the boxes: fast, used for live feedback, its agreement with physics reported).
MEASURES = ("physics", "kinematic")
#: the most c-keyframes `study evaluate` executes in physics: the execution costs ~0.015 CPU s per
#: simulated second of motion, ~1.3 s of motion per c-keyframe, in each of 15 environments, so 300
#: c-keyframes take ~45 s on 2 cores (1,000 would take ~2 minutes). The kinematic measure has no
#: such limit (1,000 c-keyframes: ~10 s). Measured on this machine (issue 24).
MAX_PHYSICS_KEYFRAMES = 300


def _world_for(task: str, env: Environment):
    from ckf.world import World

    return _cached_scene(_WORLDS, 32, task, env, World)


def physics_result(res: EnvironmentResult, plan, task: str, env: Environment,
                   goal_params: dict | None = None) -> EnvironmentResult:
    """`res` (planning + kinematic verdict) with the physics measure's verdict as `task_done`;
    `goal_params`: the protocol's goal parameters (ckf.goals.GOAL_PARAMS, e.g. pour_fraction)."""
    from ckf.world import execute

    kin = res.task_done
    if not plan.success:
        return dataclasses.replace(res, physics_done=False, physics_reason=f"did not plan ({plan.reason})",
                                   kinematic_done=kin, measure="physics")
    world = _world_for(task, env)
    world.goal.configure(goal_params)
    out = execute(plan, world, record=False).outcome
    return dataclasses.replace(res, task_done=out.done, task_reason=out.reason,
                               task_keyframe=None if out.done else out.keyframe,
                               physics_done=out.done, physics_reason=out.reason, kinematic_done=kin,
                               measure="physics")


_SKILLS: dict[str, Skill] = {}


def _skill_from_dict(sd: dict) -> Skill:
    """Skill.from_dict, one object per skill per process: a worker plans each skill in many
    environments, and its c-keyframes' rotation matrices (ckf.kfgeom, cached per object) are
    then computed once instead of once per environment."""
    import json

    key = json.dumps(sd, sort_keys=True)
    skill = _SKILLS.get(key)
    if skill is None:
        if len(_SKILLS) > 1024:
            _SKILLS.clear()
        skill = _SKILLS[key] = Skill.from_dict(sd, "<evaluate>")
    return skill


def _run_chunk(task: str, env_dict: dict, env_index: int, skill_dicts: list[dict], seed: int,
               config: dict | None = None, measure: str = "kinematic", goal_params: dict | None = None) -> list[dict]:
    from ckf.environments import Environment
    from ckf.planning import PlannerConfig, plan_skill

    env = Environment.from_dict(env_dict, task)
    scene = _scene_for(task, env)
    cfg = PlannerConfig(**config) if config else None
    out = []
    for sd in skill_dicts:
        skill = _skill_from_dict(sd)
        plan = plan_skill(skill, scene, seed=planning_seed(seed, env_index), config=cfg)
        res = environment_result(env.name, skill, plan, scene, seed, env_index)
        if measure == "physics":
            res = physics_result(res, plan, task, env, goal_params)
        out.append(res.to_dict())
    return out


# -- drivers -----------------------------------------------------------------------------------
def _resolve_task(skills: Sequence[Skill], task: str | TaskSpec | None) -> str:
    if task is not None:
        return get_task(task).name
    names = {s.task for s in skills}
    if len(names) != 1:
        raise ValueError(f"skills are for different tasks ({', '.join(sorted(names))}); pass task=")
    return get_task(names.pop()).name


def evaluate_many(skills: Iterable[Skill], task: str | TaskSpec | None = None,
                  environments: Sequence[Environment] | None = None, *, n_jobs: int = -1,
                  scheduler: Any = None, seed: int = 0, progress: bool = False,
                  chunk_skills: int = 8, config: Any = None, physics: bool = False,
                  measure: str | None = None, goal_params: dict | None = None) -> list[RobustnessResult]:
    """Evaluate several skills; one RobustnessResult per skill, in order.

    With task=None each skill is evaluated in its own task's environments. `config`: a
    ckf.planning.PlannerConfig (default: the paper measure's planner). `measure`: which verdict
    `task_done` is, "physics" (every plan executed in ckf.world) or "kinematic" (the default
    here, fast; `physics=True` is measure="physics"). Both report `kinematic_done`.
    `goal_params`: the protocol's goal parameters for the physics verdict (`[analysis]`, e.g.
    {"pour_fraction": 0.7}; ckf.goals.GOAL_PARAMS); those not given take the task data's values.
    """
    from ckf.goals import check_params

    goal_params = check_params(goal_params) or None
    measure = measure or ("physics" if physics else "kinematic")
    if measure not in MEASURES:
        raise ValueError(f"measure must be one of {', '.join(MEASURES)}, not {measure!r}")
    skills = list(skills)
    if not skills:
        return []
    if task is None and environments is None and len({s.task for s in skills}) > 1:
        by_task: dict[str, list[int]] = {}
        for i, s in enumerate(skills):
            by_task.setdefault(get_task(s.task).name, []).append(i)
        results: list[RobustnessResult | None] = [None] * len(skills)
        for t, idx in by_task.items():
            for i, r in zip(idx, evaluate_many([skills[i] for i in idx], t, None, n_jobs=n_jobs,
                                               scheduler=scheduler, seed=seed, progress=progress,
                                               chunk_skills=chunk_skills, config=config,
                                               measure=measure, goal_params=goal_params)):
                results[i] = r
        return results  # type: ignore[return-value]
    tname = _resolve_task(skills, task)
    envs = list(environments) if environments is not None else load_environments(tname)
    skill_dicts = [s.to_dict() for s in skills]
    cfg = dataclasses.asdict(config) if config is not None else None
    jobs = []
    for ei, env in enumerate(envs):
        for start in range(0, len(skill_dicts), chunk_skills):
            jobs.append((ei, start, (tname, env.to_dict(), ei, skill_dicts[start:start + chunk_skills], int(seed), cfg,
                                  measure, goal_params)))
    outputs = _run_jobs(jobs, n_jobs, scheduler, progress, desc=f"evaluating {tname}")
    per_skill: list[list[EnvironmentResult | None]] = [[None] * len(envs) for _ in skills]
    for (ei, start, _), res in zip(jobs, outputs):
        for k, d in enumerate(res):
            per_skill[start + k][ei] = EnvironmentResult.from_dict(d)
    return [RobustnessResult(s.name, s.content_hash(), tname, int(seed), tuple(per_skill[i]))  # type: ignore[arg-type]
            for i, s in enumerate(skills)]


def evaluate(skill: Skill, task: str | TaskSpec | None = None,
             environments: Sequence[Environment] | None = None, *, n_jobs: int = -1,
             scheduler: Any = None, seed: int = 0, progress: bool = False,
             config: Any = None, physics: bool = False, measure: str | None = None,
             goal_params: dict | None = None) -> RobustnessResult:
    """Plan the skill in each environment; per-environment success and failure reason."""
    return evaluate_many([skill], task, environments, n_jobs=n_jobs, scheduler=scheduler, seed=seed,
                         progress=progress, chunk_skills=1, config=config, physics=physics, measure=measure,
                         goal_params=goal_params)[0]


def _bar(total: int, progress: bool, desc: str):
    if not progress:
        return None
    from tqdm import tqdm

    # one step = one skill planned in one environment (a job holds a chunk of skills of one environment)
    return tqdm(total=total, desc=desc, unit="plan", file=sys.stderr, leave=False)


def _n_plans(args: tuple) -> int:
    """How many skill x environment plans one job (`_run_chunk`'s arguments) makes."""
    return len(args[3])


#: How local worker processes start: "fork" (default on Linux) forks them from this process after
#: it has built every scene the jobs need, so they start with the imports done and the scenes
#: compiled; "loky" starts fresh joblib processes (each pays ~1-2 s of start, imports and scene
#: composition; used anyway where fork is unsafe). Set by the environment variable CKF_WORKERS.
WORKER_START = ("fork", "loky")


def _fork_ok() -> bool:
    """Forking is safe only on Linux with no other thread alive (a thread holding a lock at the
    fork would leave the child's copy of that lock held forever)."""
    import os
    import threading

    how = os.environ.get("CKF_WORKERS", "fork")
    if how not in WORKER_START:
        raise ValueError(f"CKF_WORKERS must be one of {', '.join(WORKER_START)}, not {how!r}")
    return how == "fork" and sys.platform.startswith("linux") and threading.active_count() == 1


def _run_chunk_args(args: tuple) -> list[dict]:
    return _run_chunk(*args)


def _run_jobs(jobs: list, n_jobs: int, scheduler: Any, progress: bool, desc: str) -> list:
    if scheduler is None:
        from joblib import cpu_count

        workers = cpu_count() if n_jobs in (None, -1) else max(1, int(n_jobs))
        workers = min(workers, len(jobs))
        if workers > 1 and _fork_ok():
            return _run_forked(jobs, workers, progress, desc)
    bar = _bar(sum(_n_plans(args) for _, _, args in jobs), progress, desc)
    try:
        if scheduler is not None:
            return _run_dask(jobs, scheduler, bar)
        if workers <= 1:
            out = []
            for _, _, args in jobs:
                out.append(_run_chunk(*args))
                if bar is not None:
                    bar.update(_n_plans(args))
            return out
        from joblib import Parallel, delayed

        par = Parallel(n_jobs=workers, backend="loky", return_as="generator")
        out = []
        for (_, _, args), res in zip(jobs, par(delayed(_run_chunk)(*args) for _, _, args in jobs)):
            out.append(res)
            if bar is not None:
                bar.update(_n_plans(args))
        return out
    finally:
        if bar is not None:
            bar.close()


def _run_forked(jobs: list, workers: int, progress: bool, desc: str) -> list:
    """The jobs on `workers` processes forked from this one once it has built their scenes:
    a worker's fixed cost is the fork (~10-30 ms), not a new interpreter, imports and scene
    composition (~1-2 s each, benchmarks/README.md). Outcomes are those of serial evaluation
    (every plan depends only on its skill, scene and seed)."""
    import multiprocessing

    for task, env_dict in {(a[0], a[2]): (a[0], a[1]) for _, _, a in jobs}.values():
        scene = _scene_for(task, Environment.from_dict(env_dict, task))
        # the collision proof's tables for both hands, built once here, not in every worker
        scene.kin.prepare_collision_proof()
        if any(a[6] == "physics" for _, _, a in jobs):
            _world_for(task, Environment.from_dict(env_dict, task))  # and the physical world
    scene.kin.prepare_ik()  # the compiled IK, loaded once here, not in every worker
    pool = multiprocessing.get_context("fork").Pool(workers, initializer=_forked_worker_signals)
    bar = _bar(sum(_n_plans(args) for _, _, args in jobs), progress, desc)  # (its thread starts after the fork)
    finished = False
    try:
        out = []
        for (_, _, args), res in zip(jobs, pool.imap(_run_chunk_args, [a for _, _, a in jobs])):
            out.append(res)
            if bar is not None:
                bar.update(_n_plans(args))
        finished = True
        return out
    finally:
        if finished:
            pool.close()  # the workers exit on their own
        else:
            pool.terminate()  # an error or a stop in the parent: end them now
        pool.join()
        if bar is not None:
            bar.close()


def _forked_worker_signals() -> None:
    """A forked worker inherits its parent's signal handlers (the CLI turns SIGTERM into an
    exception that prints a traceback): back to the defaults; Ctrl-C is the parent's to handle."""
    import signal

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # and it must not outlive a parent killed outright (no cleanup ran): Linux sends it SIGTERM
    try:
        import ctypes
        import os

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
        if os.getppid() == 1:  # the parent died before the call
            os._exit(0)
    except (OSError, AttributeError):
        pass


class SchedulerError(CkfError, RuntimeError):
    """A Dask scheduler address nothing answers at (or that is not one); the message names it and the fix."""


#: seconds to wait for a Dask scheduler to answer (Dask's own default is 30 s, with retries)
CONNECT_TIMEOUT_S = 10.0
_SCHEDULER_FIX = ("Fix: start one (`dask scheduler`, then `dask worker ADDRESS` on each machine) and give the "
                  "address it prints, e.g. --scheduler tcp://10.0.0.5:8786; or leave out --scheduler to "
                  "evaluate on this machine (--jobs)")


def connect_scheduler(address: str, timeout: float | None = None):
    """A Dask Client for `address`, or SchedulerError naming the address, what went wrong and the fix.

    A TCP address is probed first (a refused connection answers at once, where Dask retries until
    its timeout); then the Client gets `timeout` seconds to shake hands with the scheduler."""
    import asyncio
    import socket

    from dask.distributed import Client
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    where = f"--scheduler {address}"
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    try:
        proto, loc = parse_address(str(address).strip())
        from distributed.comm.registry import backends
        if proto not in backends:
            raise ValueError(f"unknown scheme {proto}://; Dask knows {', '.join(f'{b}://' for b in backends)}")
        if proto == "tcp":
            host, port = parse_host_port(loc)
            if not 0 < int(port) < 65536:
                raise ValueError(f"port {port} is outside 1..65535")
    except (ValueError, TypeError) as e:
        raise SchedulerError(f"{where}: not a scheduler address ({e}). {_SCHEDULER_FIX}") from None
    if proto == "tcp":
        try:
            socket.create_connection((host, int(port)), timeout=min(timeout, 5.0)).close()
        except OSError as e:
            why = e.strerror or type(e).__name__
            if isinstance(e, socket.timeout):
                why = "no answer within 5 s"
            raise SchedulerError(f"{where}: no Dask scheduler answers there ({why}). {_SCHEDULER_FIX}") from None
    try:  # one handshake and one question, in a loop of its own: a server that is not a
        # scheduler (or sends garbage) fails here, before a Client exists to be cleaned up after
        kind = asyncio.run(asyncio.wait_for(_identity(address, timeout), timeout + 1))
    except Exception as e:  # anything a foreign server can make the comm layer raise
        why = (f"no answer within {timeout:g} s" if isinstance(e, (TimeoutError, asyncio.TimeoutError))
               else f"{type(e).__name__}: {str(e)[:120]}")
        raise SchedulerError(f"{where}: does not answer as a Dask scheduler ({why}). {_SCHEDULER_FIX}") from None
    if kind != "Scheduler":
        raise SchedulerError(f"{where}: answers, but as {kind or 'something else'}, not a Dask scheduler. "
                             f"{_SCHEDULER_FIX}")
    return Client(address, set_as_default=False, timeout=timeout)


async def _identity(address: str, timeout: float) -> str | None:
    """The `type` a Dask server at `address` says it is ("Scheduler" for a scheduler)."""
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        reply = await comm.read()
    finally:
        comm.abort()
    return reply.get("type") if isinstance(reply, dict) else None


def _run_dask(jobs: list, scheduler: Any, bar) -> list:
    from dask.distributed import Client

    own = False
    if isinstance(scheduler, Client):
        client = scheduler
    elif isinstance(scheduler, str):
        client = connect_scheduler(scheduler)
        own = True
    else:  # a cluster object (LocalCluster, ...)
        client = Client(scheduler, set_as_default=False)
        own = True
    try:
        futures = [client.submit(_run_chunk, *args, pure=False) for _, _, args in jobs]
        out: list = []
        for (_, _, args), fut in zip(jobs, futures):  # in order; each result as soon as it is there
            out.append(fut.result())
            if bar is not None:
                bar.update(_n_plans(args))
        return out
    finally:
        if own:
            client.close()


def timed_evaluate_many(skills, **kw) -> tuple[list[RobustnessResult], float]:
    """evaluate_many(skills, **kw) and its wall-clock seconds."""
    t = time.perf_counter()
    r = evaluate_many(skills, **kw)
    return r, time.perf_counter() - t
