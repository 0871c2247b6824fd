"""Jaco kinematics on the real MuJoCo model: FK/IK agree, nativeccd is on, hand states differ."""

import mujoco
import numpy as np

from ckf import robot
from ckf.scenes import build_scene
from ckf.tasks import DOWN, SIDE


def test_nativeccd_enabled_and_joints():
    s = build_scene("platter")
    assert not (s.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
    assert tuple(s.arm_joint_names) == robot.ARM_JOINTS
    assert len(s.arm_qpos_adr) == 6


def test_ik_reaches_pose_and_fk_agrees():
    s = build_scene("platter")
    k = s.kin
    for target, quat in [((0.45, 0.1, 0.1), DOWN), ((0.4, -0.25, 0.12), SIDE)]:
        r = k.ik(np.array(target), np.array(quat), s.home_qpos)
        assert r.success, (target, r)
        pos, q = s.tool_pose(r.qpos)
        assert np.linalg.norm(pos - target) < 2e-3
        assert robot.quat_error(np.array(quat), q).dot(robot.quat_error(np.array(quat), q)) < 0.02 ** 2
        assert k.within_limits(r.qpos)


def test_ik_fails_for_unreachable_target():
    s = build_scene("platter")
    r = s.kin.ik(np.array([2.0, 0.0, 0.3]), np.array(DOWN), s.home_qpos)
    assert not r.success


def test_hand_open_and_closed_move_fingers():
    s = build_scene("platter")
    k = s.kin
    k.set_hand("open")
    mujoco.mj_kinematics(s.model, s.data)
    tip = s.model.body("jaco_arm/jaco_hand/b_finger_tip_1").id
    open_pos = s.data.xpos[tip].copy()
    k.set_hand("closed")
    mujoco.mj_kinematics(s.model, s.data)
    assert np.linalg.norm(s.data.xpos[tip] - open_pos) > 0.01


def test_collision_detects_arm_in_table():
    s = build_scene("platter")
    q = s.home_qpos.copy()
    assert not s.in_collision(q, "open")
    # reach far down below the table top
    r = s.kin.ik(np.array([0.45, 0.0, -0.05]), np.array(DOWN), s.home_qpos)
    assert s.in_collision(r.qpos, "open")


def test_ik_gives_up_early_when_stalled_but_still_converges():
    """The stall exit cuts failed calls short without changing converged results."""
    s = build_scene("platter")
    k = s.kin
    far = k.ik(np.array([2.0, 0.0, 0.3]), np.array(DOWN), s.home_qpos)
    assert not far.success and far.iterations < 60
    full = k.ik(np.array([2.0, 0.0, 0.3]), np.array(DOWN), s.home_qpos, stall_window=0)
    assert not full.success and full.iterations == 60
    a = k.ik(np.array([0.45, 0.1, 0.1]), np.array(DOWN), s.home_qpos)
    b = k.ik(np.array([0.45, 0.1, 0.1]), np.array(DOWN), s.home_qpos, stall_window=0)
    assert a.success and b.success and np.array_equal(a.qpos, b.qpos)
