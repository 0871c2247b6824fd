"""Robustness evaluation: per-environment results, graded outcomes, determinism, joblib, Dask, CLI."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ckf.environments import load_environments
from ckf.planning import skill_from_natural
from ckf.robustness import evaluate, evaluate_many


def test_evaluate_generous_vs_tiny():
    g = evaluate(skill_from_natural("platter"), n_jobs=1)
    t = evaluate(skill_from_natural("platter", scale=0.05), n_jobs=1)
    assert g.total == t.total == 15
    assert g.successes >= 13 and t.successes <= 10
    assert all(r.reason == "" for r in g.results if r.success)
    assert all(r.reason for r in t.results if not r.success)
    d = json.loads(json.dumps(t.to_dict()))
    assert d["successes"] == t.successes and len(d["results"]) == 15
    assert str(t) == f"{t.successes}/15"


def test_deterministic_and_parallel_matches_serial():
    envs = load_environments("box")[:6]
    skills = [skill_from_natural("box", scale=s) for s in (1.0, 0.3)]
    serial = evaluate_many(skills, "box", envs, n_jobs=1, seed=2)
    again = evaluate_many(skills, "box", envs, n_jobs=1, seed=2)
    par = evaluate_many(skills, "box", envs, n_jobs=2, seed=2)
    assert [r.outcomes() for r in serial] == [r.outcomes() for r in again] == [r.outcomes() for r in par]


def test_forked_and_loky_workers_match_serial(monkeypatch):
    """Workers forked after the scenes are built (the default on Linux) and fresh loky processes
    (CKF_WORKERS=loky) give the serial outcomes; a bad CKF_WORKERS names the variable."""
    import ckf.robustness as rob

    envs = load_environments("platter")[:4]
    skills = [skill_from_natural("platter", scale=s) for s in (1.0, 0.2, 0.05)]
    serial = [r.to_dict() for r in evaluate_many(skills, "platter", envs, n_jobs=1, seed=1)]
    # forked in a fresh interpreter: this test process may hold other tests' threads (then forking
    # is refused and the loky path runs instead)
    code = ("import json, ckf.robustness as rob\n"
            "from ckf.environments import load_environments\n"
            "from ckf.planning import skill_from_natural\n"
            "assert rob._fork_ok()\n"
            "envs = load_environments('platter')[:4]\n"
            "skills = [skill_from_natural('platter', scale=s) for s in (1.0, 0.2, 0.05)]\n"
            "rs = rob.evaluate_many(skills, 'platter', envs, n_jobs=2, seed=1, chunk_skills=1)\n"
            "print(json.dumps([r.to_dict() for r in rs]))\n")
    env = {k: v for k, v in os.environ.items() if k != "CKF_WORKERS"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env,
                          cwd=Path(__file__).resolve().parents[1])
    assert done.returncode == 0, done.stderr
    forked = json.loads(done.stdout.strip().splitlines()[-1])
    monkeypatch.setenv("CKF_WORKERS", "loky")
    assert not rob._fork_ok()
    loky = [r.to_dict() for r in evaluate_many(skills, "platter", envs, n_jobs=2, seed=1, chunk_skills=1)]

    def outcome(rs):  # everything but the timing
        return [[{k: v for k, v in e.items() if k != "planning_time_s"} for e in r["results"]] for r in rs]

    assert outcome(serial) == outcome(forked) == outcome(loky)
    monkeypatch.setenv("CKF_WORKERS", "threads")
    with pytest.raises(ValueError, match="CKF_WORKERS"):
        evaluate_many(skills, "platter", envs, n_jobs=2)


def test_mixed_tasks_use_their_own_environments():
    res = evaluate_many([skill_from_natural("pour"), skill_from_natural("practice")],
                        environments=None, n_jobs=1)
    assert [r.task for r in res] == ["pour", "practice"]
    assert res[0].results[0].environment.startswith("pour-")


def test_dask_scheduler_gives_same_result():
    distributed = pytest.importorskip("dask.distributed")
    envs = load_environments("platter")[:3]
    skill = skill_from_natural("platter", scale=0.3)
    local = evaluate(skill, "platter", envs, n_jobs=1)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        remote = evaluate(skill, "platter", envs, scheduler=cluster.scheduler_address)
    assert remote.outcomes() == local.outcomes()


def test_cli_evaluate_table_and_errors(tmp_path):
    path = tmp_path / "skill.json"
    skill_from_natural("platter").save(path)
    # the kinematic measure: the planned poses (the physics measure, the default, is tested in
    # tests/test_task_physics.py: the natural skill's held cup hits obstacles in some scenes)
    r = subprocess.run([sys.executable, "-m", "study.cli", "evaluate", str(path), "--task", "platter",
                        "--jobs", "1", "--measure", "kinematic"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "platter-01" in r.stdout and "total: " in r.stdout and "/15" in r.stdout
    assert "plans 15/15, does the task 15/15" in r.stdout
    r = subprocess.run([sys.executable, "-m", "study.cli", "evaluate", str(path), "--jobs", "1", "--json",
                        "--no-progress", "--measure", "kinematic"], capture_output=True, text=True)
    doc = json.loads(r.stdout)
    assert doc["task_successes"] == 15 and len(doc["results"]) == 15
    assert all(row["planned"] is True and row["task_done"] is True and row["kinematic_done"] is True
               for row in doc["results"])
    # 0-based indices beside the 1-based numbers a person reads, and the JSON says which is which
    assert "count from 1" in doc["keyframe_indexing"]
    assert all(row["failed_keyframe_number"] is None and row["task_keyframe_number"] is None
               for row in doc["results"])
    bad = subprocess.run([sys.executable, "-m", "study.cli", "evaluate", str(path), "--task", "juggle"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "juggle" in bad.stderr and "platter" in bad.stderr
    broken = tmp_path / "broken.json"
    broken.write_text('{"schema": "ckf.skill", "version": 1, "name": "x", "task": "platter"}')
    r = subprocess.run([sys.executable, "-m", "study.cli", "evaluate", str(broken)], capture_output=True, text=True)
    assert r.returncode == 2 and "broken.json" in r.stderr and "keyframes" in r.stderr
    r = subprocess.run([sys.executable, "-m", "study.cli", "environments", "--task", "box"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "box-15" in r.stdout
