"""Every task scene compiles, the arm starts collision-free, the task area is reachable, XML works."""

import mujoco
import numpy as np
import pytest

from ckf.scenes import build_scene
from ckf.tasks import TASKS, SceneObject


@pytest.mark.parametrize("task", list(TASKS))
def test_scene_compiles_and_start_is_free(task):
    s = build_scene(task)
    assert isinstance(s.model, mujoco.MjModel) and isinstance(s.data, mujoco.MjData)
    assert s.task.name == task
    assert not s.in_collision(s.home_qpos, "open"), s.kin.contacts(s.home_qpos)
    for obj in TASKS[task].objects:
        assert s.model.geom(obj.name).id >= 0
    # XML round trip: the browser GUI and the replay load this
    xml = s.to_xml()
    m = mujoco.MjModel.from_xml_string(xml, s.assets())
    assert m.nq == s.model.nq and m.ngeom == s.model.ngeom


@pytest.mark.parametrize("task", list(TASKS))
def test_task_area_reachable(task):
    s = build_scene(task)
    nk = TASKS[task].natural_keyframes[-1]
    r = s.kin.ik(np.array(nk.position), np.array(nk.orientation), s.home_qpos)
    if not r.success:
        rng = np.random.default_rng(0)
        r = s.kin.ik_multi(np.array(nk.position), np.array(nk.orientation),
                           [rng.uniform(s.kin.lower, s.kin.upper) for _ in range(20)])
    assert r is not None and r.success
    pos, _ = s.tool_pose(r.qpos)
    assert np.linalg.norm(pos - np.array(nk.position)) < 3e-3


def test_obstacles_are_added_and_collide():
    obst = SceneObject("pillar", "box", (0.05, 0.05, 0.3), (0.3, 0.0, 0.3))
    s = build_scene("platter", [obst])
    assert s.model.geom("obstacle_pillar").id >= 0
    # the home pose has the tool at (0.3, 0, 0.35): inside the pillar
    assert s.in_collision(s.home_qpos, "open")


@pytest.mark.parametrize("task", list(TASKS))
def test_cached_build_compiles_the_composed_model(task):
    """build_scene (cached base MjSpec + obstacle geoms) == compiling compose()'s mjcf XML."""
    from ckf import scenes
    from ckf.environments import load_environments

    env = load_environments(task)[0]
    for obstacles in ((), env.obstacles):
        fast = build_scene(task, obstacles).model
        root = scenes.compose(task, obstacles)
        ref = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
        assert fast.ngeom == ref.ngeom and fast.nbody == ref.nbody
        for field in dir(ref):
            value = getattr(ref, field, None)
            if field.startswith("_") or not isinstance(value, (np.ndarray, bytes)):
                continue
            other = getattr(fast, field)
            if isinstance(value, bytes):
                assert value == other, field
            else:
                assert value.shape == other.shape and np.array_equal(value, other), field
