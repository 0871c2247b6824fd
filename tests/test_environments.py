"""Stored test environments: 15 per task, loadable, fixed, and graded (generous passes, tiny fails)."""

import json
import subprocess
import sys

import pytest

from ckf import environments as E
from ckf.planning import plan_skill, skill_from_natural
from ckf.scenes import build_scene
from ckf.tasks import TASKS


@pytest.mark.parametrize("task", list(TASKS))
def test_fifteen_environments_per_task(task):
    envs = E.load_environments(task)
    assert len(envs) == 15
    assert len({e.name for e in envs}) == 15
    for e in envs:
        assert e.task == task and 1 <= len(e.obstacles) <= 6
        assert {o.kind for o in e.obstacles} <= {"box", "cylinder"}
    text = E.describe(envs)
    assert all(e.name in text for e in envs)


def test_loading_is_stable():
    a = E.load_environments("platter")
    b = E.load_environments("platter")
    assert a == b


@pytest.mark.parametrize("task", list(TASKS))
def test_generous_succeeds_and_tiny_fails(task):
    generous = skill_from_natural(task, scale=1.0)
    tiny = skill_from_natural(task, scale=E.TINY_SCALE)
    ok_generous = ok_tiny = 0
    envs = E.load_environments(task)
    for i, env in enumerate(envs):
        scene = build_scene(task, env.obstacles)
        assert not scene.in_collision(scene.home_qpos, "open"), env.name
        ok_generous += plan_skill(generous, scene, seed=i).success
        ok_tiny += plan_skill(tiny, scene, seed=i).success
    assert ok_generous >= 13, f"generous skill only {ok_generous}/15"
    assert ok_tiny <= 10, f"tiny skill {ok_tiny}/15 - obstacles do not bite"


def test_generate_refuses_to_overwrite(tmp_path):
    E.save_environments("platter", E.load_environments("platter"), seed=0, directory=tmp_path)
    with pytest.raises(FileExistsError):
        E.save_environments("platter", E.load_environments("platter"), seed=0, directory=tmp_path)
    r = subprocess.run([sys.executable, "-m", "ckf.environments", "generate", "--seed", "1",
                        "--task", "platter"], capture_output=True, text=True)
    assert r.returncode == 1 and "refusing" in r.stderr
    doc = json.loads((tmp_path / "platter.json").read_text())
    assert doc["schema"] == E.SCHEMA and len(doc["environments"]) == 15


def test_generation_is_seeded():
    a = E.generate("box", seed=5, n=2, n_blocked=1)
    b = E.generate("box", seed=5, n=2, n_blocked=1)
    assert a == b


def test_missing_data_gives_a_fix(tmp_path):
    with pytest.raises(E.EnvironmentDataError) as e:
        E.load_environments("platter", tmp_path)
    assert "generate" in str(e.value)
