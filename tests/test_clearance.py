"""ckf.clearance's proof against MuJoCo's own collision test, on the real scenes: it may only
ever skip checks MuJoCo answers "no contact", and plans with it are bit for bit those without."""

import hashlib

import mujoco
import numpy as np
import pytest

from ckf.environments import load_environments
from ckf.planning import Planner, plan_skill, skill_from_natural
from ckf.robustness import planning_seed
from ckf.scenes import build_scene
from ckf.tasks import TASKS


def _scenes(task, n_envs=3):
    return [build_scene(task)] + [build_scene(task, e.obstacles) for e in load_environments(task)[:n_envs]]


@pytest.mark.parametrize("task", list(TASKS))
def test_a_proved_pose_never_touches_anything(task):
    """Random poses (a quarter of them in contact) and poses near the task's keyframes, both hands:
    no pose the proof calls free has a MuJoCo contact, and it proves most free poses free."""
    rng = np.random.default_rng(3)
    for scene in _scenes(task):
        kin = scene.kin
        free = kin.clearance_test()
        assert free is not None
        near = [kin.ik(kf.center, np.asarray(kf.orientation, float), np.zeros(6)).qpos
                for kf in skill_from_natural(task).keyframes]
        poses = list(rng.uniform(kin.lower, kin.upper, size=(600, 6)))
        poses += [q + rng.normal(0.0, 0.05, 6) for q in near for _ in range(60)]
        for hand in ("open", "closed"):
            kin.set_hand(hand)
            n_free = n_proved = 0
            for q in poses:
                q = np.ascontiguousarray(np.clip(q, kin.lower, kin.upper))
                proved = free(q)
                contact = kin.mujoco_contact(q)
                assert not (proved and contact), (task, hand, q.tolist(), kin.contacts(q))
                n_free += not contact
                n_proved += proved
            assert n_free > 100 and n_proved > 0.8 * n_free, (task, hand, n_proved, n_free)


def test_geom_boxes_hold_every_mesh_vertex():
    """The proof bounds a mesh geom by geom_aabb: every vertex (hence the convex hull MuJoCo
    collides) lies inside it, in the geom's frame, up to the float32 rounding of the stored
    vertices (~1e-9 m; the proof's allowance is 1e-4 m)."""
    m = build_scene("platter").model
    checked = 0
    for g in range(m.ngeom):
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        mesh = m.geom_dataid[g]
        verts = m.mesh_vert[m.mesh_vertadr[mesh]:m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
        centre, half = m.geom_aabb[g][:3], m.geom_aabb[g][3:]
        assert np.all(np.abs(verts - centre) <= half + 1e-7), m.geom(g).name
        checked += 1
    assert checked >= 10


def test_hand_moved_behind_its_back_is_noticed():
    """Fingers written into qpos directly (not through set_hand), as a simulation leaves them: the
    proof sees its tables are stale and rebuilds them, and stays sound."""
    scene = build_scene("platter", load_environments("platter")[0].obstacles)
    kin = scene.kin
    free = kin.clearance_test()
    rng = np.random.default_rng(5)
    for _ in range(40):
        scene.data.qpos[kin.finger_adr] = rng.uniform(0.15, 1.35, 3)
        for q in rng.uniform(kin.lower, kin.upper, size=(25, 6)):
            q = np.ascontiguousarray(q)
            assert not (free(q) and kin.mujoco_contact(q))


def test_switched_off_by_the_environment(monkeypatch):
    monkeypatch.setenv("CKF_CLEARANCE", "off")
    assert build_scene("platter").kin.clearance_test() is None


def _pair(task, env_index, monkeypatch):
    env = load_environments(task)[env_index]
    with_proof = build_scene(task, env.obstacles)
    monkeypatch.setenv("CKF_CLEARANCE", "off")
    without = build_scene(task, env.obstacles)
    assert without.kin.clearance_test() is None
    monkeypatch.delenv("CKF_CLEARANCE")
    assert with_proof.kin.clearance_test() is not None
    return with_proof, without


def test_motion_checks_are_ompls(monkeypatch):
    """OMPL's own DiscreteMotionValidator (the planner without the proof) and the proof's motion
    check: the same answer and the same number of checked points, motion by motion."""
    proof, plain = _pair("platter", 3, monkeypatch)
    a_pl, b_pl = Planner(proof), Planner(plain)
    rng = np.random.default_rng(0)
    kin = proof.kin
    blocked = 0
    for _ in range(250):
        a = rng.uniform(kin.lower, kin.upper)
        b = np.clip(a + rng.normal(0.0, 0.4, 6), kin.lower, kin.upper)
        if kin.in_collision(a):
            continue
        c1, c2 = a_pl.n_checks, b_pl.n_checks
        r1 = a_pl.si.checkMotion(a_pl._state(a), a_pl._state(b))
        r2 = b_pl.si.checkMotion(b_pl._state(a), b_pl._state(b))
        assert (r1, a_pl.n_checks - c1) == (r2, b_pl.n_checks - c2)
        blocked += not r1
    assert blocked > 10


@pytest.mark.parametrize("task", ["platter", "box"])
def test_plans_are_bit_for_bit_those_without_the_proof(task, monkeypatch):
    for i in (0, 4):
        proof, plain = _pair(task, i, monkeypatch)
        for scale in (0.3, 1.0):
            skill = skill_from_natural(task, scale=scale)
            p1 = plan_skill(skill, proof, seed=planning_seed(0, i))
            p2 = plan_skill(skill, plain, seed=planning_seed(0, i))
            assert [k.to_dict() | {"planning_time_s": 0} for k in p1.keyframes] == \
                   [k.to_dict() | {"planning_time_s": 0} for k in p2.keyframes]
            assert hashlib.md5(p1.qpos.tobytes() + p1.times.tobytes()).digest() == \
                   hashlib.md5(p2.qpos.tobytes() + p2.times.tobytes()).digest()


def test_the_proofs_forward_kinematics_is_mujocos():
    from ckf import _clearance_kernel as kernel

    scene = build_scene("platter")
    kin = scene.kin
    kin.clearance_test()
    clear = kin._clearance_obj
    bodies = sorted(clear._chain_row, key=clear._chain_row.get)
    rng = np.random.default_rng(2)
    xpos, xmat = np.empty((len(bodies), 3)), np.empty((len(bodies), 3, 3))
    for q in rng.uniform(kin.lower, kin.upper, size=(50, 6)):
        kernel._frames(clear.chain, np.ascontiguousarray(q), xpos, xmat)
        kin.mujoco_contact(q)  # runs mj_kinematics at q
        for k, b in enumerate(bodies):
            assert np.abs(xpos[k] - scene.data.xpos[b]).max() < 1e-12
            assert np.abs(xmat[k].ravel() - scene.data.xmat[b]).max() < 1e-12


def test_pairs_left_out_are_apart_everywhere_within_the_bounds():
    """The arm pairs _never_near proved (left out of every pose's proof): MuJoCo's own distance
    at random angles within the bounds, both hands, never below their gap; and a pose outside
    the bounds is not proved (MuJoCo decides)."""
    from ckf import clearance

    scene = build_scene("platter")
    kin = scene.kin
    free = kin.clearance_test()
    clear = kin._clearance_obj
    rng = np.random.default_rng(4)
    fromto = np.zeros(6)
    for hand in ("open", "closed"):
        kin.set_hand(hand)
        tables = clear.tables_for(scene.data.qpos)
        kept = {(int(clear.geoms[int(r[0])]), int(clear.geoms[int(r[1])])) for r in tables[2]}
        left_out = [(a, b, mg) for a, b, mg in clear.pairs_all
                    if clear.link[clear._row[a]] >= 0 and clear.link[clear._row[b]] >= 0
                    and clear.link[clear._row[a]] != clear.link[clear._row[b]] and (a, b) not in kept]
        assert len(left_out) >= 10, hand
        assert len(tables[8]) > 0  # the joints those proofs rely on are bounded in the kernel
        data = mujoco.MjData(scene.model)
        data.qpos[:] = scene.data.qpos
        for q in rng.uniform(kin.lower, kin.upper, size=(400, 6)):
            data.qpos[kin.qpos_adr] = q
            mujoco.mj_kinematics(scene.model, data)
            for a, b, margin in left_out:
                assert mujoco.mj_geomDistance(scene.model, data, a, b, 1.0, fromto) > margin + clearance.ALLOWANCE
    kin.set_hand("open")
    q = np.ascontiguousarray(scene.home_qpos, float)
    assert free(q)
    outside = q.copy()
    j = int(tables[8][0, 0])
    outside[j] = kin.upper[j] + 0.1
    assert not free(outside)
