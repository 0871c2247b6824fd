"""The compiled IK (ckf.chain_ik) against MuJoCo's own kinematics, on the real scenes."""

import numpy as np
import pytest

from ckf.chain_ik import Chain
from ckf.scenes import build_scene
from ckf.skill import angle_between
from ckf.tasks import DOWN, SIDE, TASKS


@pytest.fixture(scope="module")
def scene():
    return build_scene("platter")


def test_forward_kinematics_is_mujocos_to_rounding():
    rng = np.random.default_rng(0)
    for task in TASKS:
        kin = build_scene(task).kin
        kin.ik(np.array([0.45, 0.0, 0.1]), np.array(DOWN), kin.lower * 0)  # builds the chain
        for _ in range(50):
            q = rng.uniform(kin.lower, kin.upper)
            pos, quat = kin.fk(q)
            cpos, cquat = kin._chain.fk(q)
            assert np.abs(pos - cpos).max() < 1e-12
            assert min(np.abs(quat - cquat).max(), np.abs(quat + cquat).max()) < 1e-12


def test_ik_agrees_with_the_mujoco_reference(scene):
    """Same success, same iteration count, the same joint angles to rounding (random targets near
    reachable poses, random seeds: converged, stalled and exhausted calls all occur)."""
    kin = scene.kin
    rng = np.random.default_rng(1)
    outcomes = set()
    for _ in range(150):
        pos, quat = kin.fk(rng.uniform(kin.lower, kin.upper))
        pos = pos + rng.normal(0.0, 0.05, 3)
        seed = rng.uniform(kin.lower, kin.upper)
        ref = kin.ik_mujoco(pos, quat, seed)
        new = kin.ik(pos, quat, seed)
        assert (new.success, new.iterations) == (ref.success, ref.iterations)
        assert np.abs(new.qpos - ref.qpos).max() < 1e-9
        outcomes.add((ref.success, ref.iterations == 60))
        if new.success:
            p, o = kin.fk(new.qpos)
            assert np.linalg.norm(p - pos) < 2e-3 and angle_between(o, quat) < 0.02
            assert np.abs(new.tool_pos - p).max() < 1e-12
    assert (True, False) in outcomes and (False, False) in outcomes  # converged and stalled calls


def test_ik_in_box_flags_solutions_as_the_planner_checks_them(scene):
    kin = scene.kin
    rng = np.random.default_rng(2)
    flags = set()
    for _ in range(80):
        centre = rng.uniform([0.3, -0.3, 0.05], [0.6, 0.3, 0.3])
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        half = rng.uniform(0.0005, 0.03, 3)
        quat = np.array(DOWN if rng.random() < 0.5 else SIDE, float)
        box = np.concatenate([centre, rot.ravel(), half + 1e-9, [0.02 + 1e-9]])
        seed = rng.uniform(kin.lower, kin.upper)
        target = centre + rot @ (half * rng.uniform(-1.0, 1.0, 3))  # near a face: IK's 2 mm may leave it
        q, ok, inside = kin.ik_in_box(target, quat, seed, box)
        ref = kin.ik(target, quat, seed)
        assert ok == ref.success and q.tobytes() == ref.qpos.tobytes()  # (the wrap in the kernel too)
        if ok:
            p, o = kin.fk(q)
            expect = bool(np.all(np.abs((p - centre) @ rot) <= half + 1e-9)) and angle_between(o, quat) <= 0.02 + 1e-9
            assert inside == expect
        flags.add((ok, inside))
    assert {(True, True), (True, False)} <= flags


def test_chain_refuses_a_model_it_does_not_describe(scene):
    m, kin = scene.model, scene.kin
    with pytest.raises(ValueError, match="arm's hinges"):
        Chain.from_model(m, kin.site_id, kin.joint_ids[:5], kin.lower, kin.upper, ~kin._unlimited)


def test_warm_loads_the_kernels_with_the_types_every_caller_uses(scene):
    """After chain_ik.warm() no numba code runs again (a Ctrl-C landing inside numba's loader
    could be lost): planning, the hand guide's IK and FK use only the signatures warm() loaded."""
    from ckf import chain_ik
    from ckf.planning import plan_skill, skill_from_natural

    from ckf import _clearance_kernel, _goal_kernel

    chain_ik.warm()
    k = chain_ik.kernel()
    kernels = {f: getattr(k, f) for f in ("ik", "ik_in_box", "fk_site")}
    kernels |= {f: getattr(_clearance_kernel, f) for f in ("certify", "motion")}  # the collision checks'
    kernels["goal_search"] = _goal_kernel.goal_search
    before = {f: list(fn.signatures) for f, fn in kernels.items()}
    assert all(len(v) == 1 for v in before.values())
    plan_skill(skill_from_natural("platter"), scene, seed=3)
    kin = scene.kin
    kin.ik((0.45, 0.1, 0.1), DOWN, kin.lower[::-1][::-1], max_iter=40)  # tuples and views are made contiguous
    kin._chain.fk(np.zeros((2, 6))[:, 0].repeat(3))
    kin.in_collision(kin.lower[::-1][::-1])
    assert {f: list(fn.signatures) for f, fn in kernels.items()} == before
