"""Planning success of every logged skill in its task's test environments, cached on disk.

`evaluate_table(table, cache_dir)` fills `env_successes` / `env_total` (and, for K-GUI,
`pre_edit_env_successes` / `pre_edit_env_total`) for rows that have a skill object and no result
yet, with `ckf.robustness.evaluate_many(skills, seed=..., n_jobs=..., progress=...)`.

Cache: `<cache_dir>/<environment key>/<skill content hash>-seed<seed>.json`, where the
environment key identifies the task's environment set and the evaluator's version, so a new
environment set or planner never reuses stale results. A skill evaluated once is never
evaluated again (the same skill taught twice, e.g. an unedited K-GUI skill, is evaluated once).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any, Callable, Sequence

import pandas as pd

from analysis.load import Problem
from ckf.skill import Skill

Evaluator = Callable[..., Sequence[Any]]


@dataclasses.dataclass
class RobustnessRun:
    """What the analysis' robustness step did: the table with its env_* columns filled, one row per
    skill x environment, the problems found, how many skills were evaluated now or read from the cache."""

    table: pd.DataFrame                 # the input table with the env_* columns filled
    environments: pd.DataFrame          # one row per skill x environment
    problems: list[Problem]
    evaluated: int = 0                  # skills evaluated now
    cached: int = 0                     # skills read from the cache
    available: bool = True              # False when no evaluator could be imported


def _jsonable(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return _jsonable(dataclasses.asdict(x))
    if hasattr(x, "to_dict") and callable(x.to_dict):
        return _jsonable(x.to_dict())
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if hasattr(x, "tolist"):
        return x.tolist()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def result_to_dict(result: Any) -> dict:
    """One skill's result (ckf.robustness) -> {"successes", "total", "environments": [rows]}."""
    rows = None
    for name in ("environments", "rows", "results", "per_environment", "outcomes"):
        val = getattr(result, name, None)
        if val is None and isinstance(result, dict):
            val = result.get(name)
        if val is not None and not callable(val):
            rows = val
            break
    if isinstance(result, dict):
        successes, total = result.get("successes"), result.get("total")
    else:
        successes, total = getattr(result, "successes", None), getattr(result, "total", None)
    rows = _jsonable(list(rows)) if rows is not None else []
    rows = [r if isinstance(r, dict) else {"value": r} for r in rows]
    if successes is None:
        successes = sum(1 for r in rows if r.get("success"))
    if total is None:
        total = len(rows)
    # task-valid success (contract C3): missing in older results -> None (NA), never 0
    task = result.get("task_successes") if isinstance(result, dict) else getattr(result, "task_successes", None)
    if task is None and rows and all("task_done" in r for r in rows):
        task = sum(1 for r in rows if r.get("task_done"))
    return {"successes": int(successes), "total": int(total),
            "task_successes": int(task) if task is not None else None, "environments": rows}


def default_cache_dir() -> Path:
    """The user's cache folder for robustness results, shared by every report."""
    import os

    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ckf-study" / "robustness"


def environment_key(task: str) -> str:
    """A short key for the task's environment set + evaluator version ("unversioned" if unknown)."""
    parts: list[str] = [task]
    try:
        import ckf.environments as envs  # type: ignore
    except ImportError:
        envs = None
    found = False
    if envs is not None and callable(getattr(envs, "data_path", None)):
        try:   # the stored environment file: its bytes are the set
            parts.append(hashlib.sha256(Path(envs.data_path(task)).read_bytes()).hexdigest()[:16])
            found = True
        except Exception:  # noqa: BLE001 - try the other ways below
            pass
    if envs is not None and not found:
        for name in ("environment_set_hash", "environments_hash", "set_hash", "content_hash",
                     "version_hash", "fingerprint"):
            fn = getattr(envs, name, None)
            if callable(fn):
                try:
                    parts.append(str(fn(task)))
                    found = True
                    break
                except Exception:  # noqa: BLE001 - try the next way of identifying the set
                    pass
        if not found:
            for name in ("load", "load_environments", "environments", "get"):
                fn = getattr(envs, name, None)
                if callable(fn):
                    try:
                        data = _jsonable(fn(task))
                        parts.append(hashlib.sha256(json.dumps(data, sort_keys=True, default=str)
                                                    .encode()).hexdigest()[:12])
                        found = True
                        break
                    except Exception:  # noqa: BLE001
                        pass
        for name in ("VERSION", "ENVIRONMENTS_VERSION", "SCHEMA_VERSION", "__version__"):
            if hasattr(envs, name):
                parts.append(f"v{getattr(envs, name)}")
                break
    try:
        import ckf.robustness as rob  # type: ignore
        if callable(getattr(rob, "evaluator_fingerprint", None)):
            # the planner's code, default config and library versions: a changed planner
            # must not be served the old planner's results
            parts.append(f"e{rob.evaluator_fingerprint()}")
        else:
            for name in ("VERSION", "EVALUATION_VERSION", "__version__"):
                if hasattr(rob, name):
                    parts.append(f"e{getattr(rob, name)}")
                    break
    except ImportError:
        pass
    if not found:
        parts.append("unversioned")
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:12] if found else f"{task}-unversioned"


def default_evaluator() -> Evaluator | None:
    """ckf.robustness.evaluate_many, or None when ckf cannot be imported (robustness is then skipped)."""
    try:
        from ckf.robustness import evaluate_many  # type: ignore
    except ImportError:
        return None
    return evaluate_many


class Cache:
    """Content-addressed results: <root>/<environment key>/<skill hash>-seed<seed>.json.

    `root=None` is no cache (nothing read or written)."""

    def __init__(self, root: str | Path | None, seed: int = 0, measure: str = "kinematic",
                 goal_params: dict | None = None):
        self.root, self.seed = (Path(root) if root is not None else None), seed
        # the kinematic measure keeps the file names it had; the physics one has its own, and
        # the protocol's goal parameters (they change its verdicts) are part of it
        self.suffix = "" if measure == "kinematic" else f"-{measure}"
        if measure != "kinematic" and goal_params:
            self.suffix += "".join(f"-{k}{v:g}" for k, v in sorted(goal_params.items()))
        self._keys: dict[str, str] = {}

    def key(self, task: str) -> str:
        """The environment key of `task` (its environment set, the evaluator's code and libraries), computed once."""
        if task not in self._keys:
            self._keys[task] = environment_key(task)
        return self._keys[task]

    def path(self, skill: Skill) -> Path:
        """Where `skill`'s result is stored: <root>/<environment key>/<skill hash>-seed<seed>[-measure].json."""
        return self.root / self.key(skill.task) / f"{skill.content_hash()}-seed{self.seed}{self.suffix}.json"

    def get(self, skill: Skill) -> dict | None:
        """The stored result of `skill`, or None (no cache, no file, unreadable, or another skill's)."""
        if self.root is None:
            return None
        p = self.path(skill)
        try:
            d = json.loads(p.read_text())
        except (OSError, ValueError):
            return None
        if d.get("skill_hash") != skill.content_hash() or "successes" not in d:
            return None
        return d

    def put(self, skill: Skill, result: dict) -> Path | None:
        """Store `skill`'s result atomically; the path, or None when there is no cache or it cannot be written."""
        if self.root is None:
            return None
        p = self.path(skill)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError:
            return None    # an unwritable cache only costs time: results are still used
        body = {"skill_hash": skill.content_hash(), "task": skill.task, "seed": self.seed,
                "environment_key": self.key(skill.task), **result}
        tmp = p.with_suffix(f".{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps(body, indent=1))
            tmp.replace(p)
        except OSError:
            return None
        return p


def _measure_kw(evaluator: Evaluator, measure: str, goal_params: dict | None = None) -> dict:
    """{"measure": measure} (and the protocol's "goal_params", if any) for an evaluator that takes
    them (ckf.robustness.evaluate_many); {} for one written before issue 21 (its own verdict), and
    for the kinematic measure (the default)."""
    import inspect

    if measure == "kinematic":
        return {}
    try:
        params = inspect.signature(evaluator).parameters
    except (TypeError, ValueError):
        return {}
    anything = any(p.kind is p.VAR_KEYWORD for p in params.values())
    out = {"measure": measure} if "measure" in params or anything else {}
    if out and goal_params and ("goal_params" in params or anything):
        out["goal_params"] = dict(goal_params)
    return out


def evaluate_skills(skills: Sequence[Skill], cache_dir: str | Path | None, *, n_jobs: int = 1,
                    progress: bool = True, seed: int = 0, evaluator: Evaluator | None = None,
                    measure: str = "kinematic", goal_params: dict | None = None) -> tuple[dict[str, dict], int, int]:
    """{content hash: result dict} for the skills; (results, evaluated now, from cache).
    `measure`: which verdict task_done is ("physics" or "kinematic", ckf.robustness.MEASURES).

    Raises whatever the evaluator raises; `evaluate_table` turns that into a reported problem.
    """
    cache = Cache(cache_dir, seed, measure, goal_params)
    unique: dict[str, Skill] = {}
    for s in skills:
        unique.setdefault(s.content_hash(), s)
    results: dict[str, dict] = {}
    todo: list[Skill] = []
    for h, s in unique.items():
        hit = cache.get(s)
        if hit is not None:
            results[h] = hit
        else:
            todo.append(s)
    if todo:
        evaluator = evaluator or default_evaluator()
        if evaluator is None:
            raise ImportError("ckf.robustness.evaluate_many is not available")
        out = list(evaluator(todo, seed=seed, n_jobs=n_jobs, progress=progress, **_measure_kw(evaluator, measure, goal_params)))
        if len(out) != len(todo):
            raise RuntimeError(f"the evaluator returned {len(out)} results for {len(todo)} skills")
        for s, r in zip(todo, out):
            d = result_to_dict(r)
            cache.put(s, d)
            results[s.content_hash()] = {"skill_hash": s.content_hash(), "task": s.task, **d}
    return results, len(todo), len(unique) - len(todo)


def evaluate_table(table: pd.DataFrame, cache_dir: str | Path | None, *, n_jobs: int = 1,
                   progress: bool = True, seed: int = 0, evaluator: Evaluator | None = None,
                   include_pre_edit: bool = True, measure: str = "kinematic",
                   goal_params: dict | None = None) -> RobustnessRun:
    """Fill the table's robustness columns from the skills it holds (see module docstring);
    `goal_params`: the protocol's goal parameters the physics measure judges with."""
    table = table.copy()
    problems: list[Problem] = []
    jobs: list[tuple[int, str, Skill]] = []   # (row index, prefix, skill)
    for i, r in table.iterrows():
        if isinstance(r["skill"], Skill) and pd.isna(r["env_successes"]):
            jobs.append((i, "", r["skill"]))
        if include_pre_edit and isinstance(r["pre_edit_skill"], Skill) and pd.isna(r["pre_edit_env_successes"]):
            jobs.append((i, "pre_edit_", r["pre_edit_skill"]))
    if not jobs:
        return RobustnessRun(table, _env_frame(table, {}), problems)
    evaluator = evaluator or default_evaluator()
    cache_only = evaluator is None
    try:
        results, n_new, n_cached = evaluate_skills([s for _, _, s in jobs], cache_dir, n_jobs=n_jobs,
                                                   progress=progress, seed=seed,
                                                   evaluator=evaluator, measure=measure,
                                                   goal_params=goal_params)
    except ImportError:
        # no evaluator: use what the cache has, report the rest
        cache = Cache(cache_dir, seed, measure, goal_params)
        results = {s.content_hash(): c for _, _, s in jobs if (c := cache.get(s)) is not None}
        n_new, n_cached = 0, len(results)
        missing = {s.content_hash() for _, _, s in jobs} - set(results)
        if missing:
            problems.append(Problem("no_robustness", f"ckf.robustness is not available: {len(missing)} "
                                    "skill(s) not evaluated; robustness left out for them"))
    except Exception as e:  # noqa: BLE001 - an evaluation failure must not lose the rest of the report
        problems.append(Problem("no_robustness", f"robustness evaluation failed ({type(e).__name__}: "
                                f"{e}); robustness left out"))
        return RobustnessRun(table, _env_frame(table, {}), problems, available=not cache_only)
    for i, prefix, s in jobs:
        res = results.get(s.content_hash())
        if res is None:
            continue
        table.at[i, f"{prefix}env_successes"] = float(res["successes"])
        table.at[i, f"{prefix}env_total"] = float(res["total"])
        if res.get("task_successes") is not None and f"{prefix}env_task_successes" in table:
            table.at[i, f"{prefix}env_task_successes"] = float(res["task_successes"])
    return RobustnessRun(table, _env_frame(table, results), problems, n_new, n_cached,
                         available=not cache_only)


def _env_frame(table: pd.DataFrame, results: dict[str, dict]) -> pd.DataFrame:
    rows = []
    for _, r in table.iterrows():
        for which, h in (("final", r.get("skill_hash")), ("pre_edit", r.get("pre_edit_skill_hash"))):
            res = results.get(h) if isinstance(h, str) else None
            if not res:
                continue
            for j, env in enumerate(res.get("environments", [])):
                rows.append({"participant": r["participant"], "condition": r["condition"],
                             "task": r["task"], "which": which, "skill_hash": h, "env_index": j,
                             **_readable(env)})
    return pd.DataFrame(rows)


def _readable(env: dict) -> dict:
    """An environment row for people: scalars only, keyframes numbered from 1 (as everywhere)."""
    out = {k: v for k, v in env.items() if not isinstance(v, (dict, list))}
    if "failed_keyframe" in out:
        fk = out.pop("failed_keyframe")
        out["failed_keyframe_number"] = int(fk) + 1 if isinstance(fk, (int, float)) and fk == fk else None
    return out
