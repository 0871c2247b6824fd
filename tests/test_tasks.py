"""Task data: importable without MuJoCo, well formed, and every natural keyframe region reachable."""

import itertools
import subprocess
import sys

import numpy as np
import pytest

from ckf.tasks import TASKS, NaturalKeyframe, SceneObject, TaskSpec, UnknownTaskError, get_task


def test_four_tasks():
    assert set(TASKS) == {"practice", "platter", "pour", "box"}
    for name, t in TASKS.items():
        assert isinstance(t, TaskSpec) and t.name == name and t.description
        assert len(t.home_qpos) == 6
        assert all(isinstance(o, SceneObject) for o in t.objects)
        assert len(t.natural_keyframes) >= 3
        for k in t.natural_keyframes:
            assert isinstance(k, NaturalKeyframe)
            assert abs(np.linalg.norm(k.orientation) - 1) < 1e-9
            assert min(k.spread) > 0


def test_unknown_task_lists_known_ones():
    with pytest.raises(KeyError) as e:
        get_task("juggle")
    assert isinstance(e.value, UnknownTaskError)
    for name in TASKS:
        assert name in str(e.value)


def test_import_without_mujoco():
    code = ("import sys, ckf.tasks; bad = [m for m in ('mujoco', 'dm_control', 'ompl') if m in sys.modules];"
            "sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_scene_object_validation():
    with pytest.raises(ValueError):
        SceneObject("x", "sphere", (0.1,), (0, 0, 0))
    with pytest.raises(ValueError):
        SceneObject("x", "box", (0.1, 0.1), (0, 0, 0))
    o = SceneObject("x", "cylinder", (0.1, 0.2), (0, 0, 0))
    assert SceneObject.from_dict(o.to_dict()) == o


@pytest.mark.parametrize("task", list(TASKS))
def test_natural_keyframe_regions_reachable(task):
    """Every corner, edge middle and the centre of each spread has a collision-free IK solution."""
    from ckf.scenes import build_scene

    scene = build_scene(task)
    kin = scene.kin
    rng = np.random.default_rng(0)
    for nk in TASKS[task].natural_keyframes:
        for signs in itertools.product((-1, 0, 1), repeat=3):
            p = np.array(nk.position) + np.array(signs) * np.array(nk.spread)
            seeds = [scene.home_qpos] + [rng.uniform(kin.lower, kin.upper) for _ in range(40)]
            found = False
            for s in seeds:
                r = kin.ik(p, np.array(nk.orientation), s)
                if r.success and not scene.in_collision(r.qpos, nk.hand):
                    pos, quat = scene.tool_pose(r.qpos)
                    assert np.linalg.norm(pos - p) < 3e-3
                    found = True
                    break
            assert found, f"{task}/{nk.label}: no collision-free IK at {p.round(3)}"
