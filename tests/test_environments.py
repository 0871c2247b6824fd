"""Stored test environments: 15 per task, loadable, fixed, and graded (generous passes, tiny fails)."""

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ckf import environment_generator as G
from ckf import environments as E
from ckf.planning import plan_skill, skill_from_natural
from ckf.robustness import environment_result
from ckf.scenes import build_scene
from ckf.tasks import TASKS


@pytest.mark.parametrize("which", E.SETS)
@pytest.mark.parametrize("task", list(TASKS))
def test_fifteen_environments_per_task(task, which):
    envs = E.load_environments(task, which=which)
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


@pytest.mark.parametrize("which", E.SETS)
@pytest.mark.parametrize("task", list(TASKS))
def test_no_obstacle_reaches_into_a_region_the_goal_keeps_clear(task, which):
    """The cup where it stands and the pour's column over the bowl are free in every stored
    scene (the pour sets stored before 2026-12-22 had lift blockers through the cup and
    blockers over the bowl: regenerated)."""
    from ckf.goals import goal_for

    regions = goal_for(task).keep_clear()
    for e in E.load_environments(task, which=which):
        for o in e.obstacles:
            assert not any(r.meets_box(*G._aabb(o)) for r in regions), (e.name, o.name)


def test_the_goals_regions_refuse_obstacles_in_the_cup_and_over_the_bowl():
    from ckf.tasks import SceneObject, get_task

    pour = get_task("pour")
    cup, bowl = pour.object("cup"), pour.object("bowl")

    def post(x, y, top, r=0.02):
        return SceneObject("o", "cylinder", (r, top / 2), (x, y, top / 2))

    r = cup.size[0] + 0.02  # a post's axis from the cup's, when they touch
    assert G._in_a_clear_region(pour, [post(cup.pos[0] + r + 0.01, cup.pos[1], 0.3)])  # within the grasp's reach
    assert not G._in_a_clear_region(pour, [post(cup.pos[0] + r + 0.02, cup.pos[1], 0.3)])
    slab = SceneObject("s", "box", (0.02, 0.02, 0.01), (bowl.pos[0], bowl.pos[1], 0.4))
    assert G._in_a_clear_region(pour, [slab])  # over the bowl, however high
    assert not G._in_a_clear_region(get_task("platter"), [slab])
    # a box turned about z reaches further than its half sizes: its footprint counts
    turned = SceneObject("t", "box", (0.005, 0.06, 0.1), (cup.pos[0] + 0.07, cup.pos[1], 0.1),
                         (float(np.cos(0.4)), 0.0, 0.0, float(np.sin(0.4))))
    assert G._in_a_clear_region(pour, [turned])
    assert not G._in_a_clear_region(pour, [SceneObject("t", "box", (0.005, 0.06, 0.1),
                                                       (cup.pos[0] + 0.07, cup.pos[1], 0.1))])


@pytest.mark.parametrize("which", E.SETS)
@pytest.mark.parametrize("task", list(TASKS))
def test_generous_succeeds_and_tiny_fails(task, which):
    """The grading holds for planning success and for task-valid success (issue 16), in the
    test set and in the training set."""
    generous = skill_from_natural(task, scale=1.0)
    tiny = skill_from_natural(task, scale=G.TINY_SCALE)
    ok_generous = ok_tiny = task_generous = task_tiny = 0
    envs = E.load_environments(task, which=which)
    for i, env in enumerate(envs):
        scene = build_scene(task, env.obstacles)
        assert not scene.in_collision(scene.home_qpos, "open"), env.name
        pg, pt = plan_skill(generous, scene, seed=i), plan_skill(tiny, scene, seed=i)
        ok_generous += pg.success
        ok_tiny += pt.success
        task_generous += bool(environment_result(env.name, generous, pg, scene, 0, i).task_done)
        task_tiny += bool(environment_result(env.name, tiny, pt, scene, 0, i).task_done)
    assert ok_generous >= 13, f"generous skill only {ok_generous}/15"
    assert ok_tiny <= 10, f"tiny skill {ok_tiny}/15 - obstacles do not bite"
    assert task_generous >= 13, f"generous skill does the task in only {task_generous}/15"
    assert task_tiny <= 10, f"tiny skill does the task in {task_tiny}/15"


@pytest.mark.parametrize("task", list(TASKS))
def test_no_training_scene_equals_a_test_scene(task):
    test = E.load_environments(task)
    training = E.load_environments(task, which="training")
    test_scenes = {e.obstacles for e in test}
    assert not any(e.obstacles in test_scenes for e in training)
    assert not {e.name for e in test} & {e.name for e in training}
    # nor is any single obstacle shared (another seed of the same generator)
    test_obstacles = {o for e in test for o in e.obstacles}
    assert not any(o in test_obstacles for e in training for o in e.obstacles)


def test_generate_refuses_to_overwrite(tmp_path):
    E.save_environments("platter", E.load_environments("platter"), seed=0, directory=tmp_path)
    with pytest.raises(FileExistsError):
        E.save_environments("platter", E.load_environments("platter"), seed=0, directory=tmp_path)
    r = subprocess.run([sys.executable, "-m", "ckf.environment_generator", "--seed", "1",
                        "--task", "platter"], capture_output=True, text=True)
    assert r.returncode == 1 and "refusing" in r.stderr
    doc = json.loads((tmp_path / "platter.json").read_text())
    assert doc["schema"] == E.SCHEMA and len(doc["environments"]) == 15


def test_generation_is_seeded():
    a = G.generate("box", seed=5, n=2, n_blocked=1)
    b = G.generate("box", seed=5, n=2, n_blocked=1)
    assert a == b


def test_missing_data_gives_a_fix(tmp_path):
    with pytest.raises(E.EnvironmentDataError) as e:
        E.load_environments("platter", tmp_path)
    assert "python -m ckf.environment_generator --seed 0 --task platter" in str(e.value)


def _write(tmp_path, text: bytes | str):
    d = tmp_path / "envs"
    d.mkdir(exist_ok=True)
    p = d / "platter.json"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return d


def _good_doc() -> dict:
    return json.loads(E.data_path("platter").read_text())


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d["environments"][2]["obstacles"][0].__setitem__("size", [0.1, "x", 0.1]),
     "environments[2].obstacles[0].size"),
    (lambda d: d["environments"][0]["obstacles"][0].__setitem__("pos", [0.1, 0.2]),
     "environments[0].obstacles[0].pos"),
    (lambda d: d["environments"][1]["obstacles"][0].__setitem__("kind", "sphere"),
     "environments[1].obstacles[0].kind"),
    (lambda d: d["environments"][1]["obstacles"][0].__setitem__("size", [1e300, 1, 1]),
     "environments[1].obstacles[0].size"),
    (lambda d: d["environments"][0].pop("obstacles"), "environments[0].obstacles"),
    (lambda d: d["environments"][0].__setitem__("name", d["environments"][1]["name"]), "environments[1].name"),
    (lambda d: d.__setitem__("task", "pour"), "task"),
    (lambda d: d.__setitem__("version", 99), "schema/version"),
])
def test_malformed_fields_are_named(tmp_path, mutate, field):
    doc = _good_doc()
    mutate(doc)
    d = _write(tmp_path, json.dumps(doc))
    with pytest.raises(E.EnvironmentDataError) as e:
        E.load_environments("platter", d)
    msg = str(e.value)
    assert "platter.json" in msg and f"field '{field}'" in msg and "Fix:" in msg


@pytest.mark.parametrize("raw", [b"\xff\xfe{", b"[" * 100000, b'{"a": 1' , b"1" * 5000, b"null", b""])
def test_malformed_files_give_one_clear_error(tmp_path, raw):
    d = _write(tmp_path, raw)
    with pytest.raises(E.EnvironmentDataError) as e:
        E.load_environments("platter", d)
    assert "platter.json" in str(e.value) and "Fix:" in str(e.value)


def test_oversized_file_is_refused_before_parsing(tmp_path, monkeypatch):
    monkeypatch.setattr(E, "MAX_FILE_BYTES", 1000)
    d = _write(tmp_path, json.dumps(_good_doc()))
    with pytest.raises(E.EnvironmentDataError) as e:
        E.load_environments("platter", d)
    assert "bytes" in str(e.value)


_json = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=8),
                     lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4),
                     max_leaves=20)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(path=st.lists(st.sampled_from(["environments", 0, 1, "obstacles", "size", "pos", "quat", "rgba",
                                      "name", "kind", "collides", "note"]), min_size=1, max_size=5),
       value=_json)
def test_fuzz_any_edit_loads_or_gives_a_clear_error(tmp_path, path, value):
    """Replace whatever sits at a random path of a good file with random JSON: it loads, or it
    gives one EnvironmentDataError naming the file and a fix; never another exception."""
    doc = _good_doc()
    node = doc
    for key in path[:-1]:
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            break
    try:
        node[path[-1]] = value
    except (TypeError, IndexError):
        pass
    d = _write(tmp_path, json.dumps(doc))
    try:
        envs = E.load_environments("platter", d)
    except E.EnvironmentDataError as e:
        assert "platter.json" in str(e) and "Fix:" in str(e)
    else:
        assert all(isinstance(e, E.Environment) for e in envs)


def test_cli_lists_the_training_set():
    r = subprocess.run([sys.executable, "-m", "study.cli", "environments", "--task", "pour", "--set", "training"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "pour: 15 training environments" in r.stdout and "pour-t15" in r.stdout
