"""IK: our damped least squares compiled (`ckf.robot.Kinematics.ik`, ckf.chain_ik), the same
algorithm on MuJoCo's kinematics through the bindings (`Kinematics.ik_mujoco`, the reference)
and dm_control's `qpos_from_site_pose`, the solver the project was meant to use, on the same
targets.

Run on demand: `python benchmarks/ik.py`. Targets are tool poses of random collision-free
configurations of the platter scene (so every target is reachable); each solver starts from the
home pose, as the planner's first IK call does. Success: within 2 mm and 0.02 rad. Prints medians
and the ratio of our time to dm_control's, measured in the same run.
"""

from __future__ import annotations

import time

import numpy as np
from absl import logging as absl_logging

from ckf import robot  # noqa: F401  (sets MUJOCO_GL before dm_control is imported)
from ckf.scenes import build_scene
from ckf.skill import angle_between
from dm_control import mujoco as dm_mujoco
from dm_control.utils.inverse_kinematics import qpos_from_site_pose

absl_logging.set_verbosity(absl_logging.ERROR)  # dm_control logs every non-converged call


def targets(scene, n, rng):
    kin, out = scene.kin, []
    while len(out) < n:
        q = rng.uniform(kin.lower, kin.upper)
        if not kin.in_collision(q):
            out.append(scene.tool_pose(q))
    return out


def main(n: int = 60) -> None:
    rng = np.random.default_rng(0)
    scene = build_scene("platter")
    kin, home = scene.kin, np.asarray(scene.home_qpos, float)
    goals = targets(scene, n, rng)
    physics = dm_mujoco.Physics.from_xml_string(scene.to_xml(), assets=scene.assets())
    site = next(physics.model.id2name(i, "site") for i in range(physics.model.nsite)
                if physics.model.id2name(i, "site").endswith("pinchsite"))
    joints = [physics.model.id2name(physics.model.jnt_qposadr.tolist().index(a), "joint") for a in kin.qpos_adr]

    def ours(pos, quat):
        t = time.perf_counter()
        r = kin.ik(pos, quat, home)
        return time.perf_counter() - t, r.qpos

    def reference(pos, quat):
        t = time.perf_counter()
        r = kin.ik_mujoco(pos, quat, home)
        return time.perf_counter() - t, r.qpos

    def dm(pos, quat):
        physics.data.qpos[kin.qpos_adr] = home
        t = time.perf_counter()
        r = qpos_from_site_pose(physics, site, target_pos=pos, target_quat=quat, joint_names=joints,
                                tol=1e-6, max_steps=100, inplace=False)
        return time.perf_counter() - t, r.qpos[kin.qpos_adr]

    kin.prepare_ik()  # numba's compile or cache load is a one-off, not part of a call
    for name, solve in (("ckf DLS on MuJoCo (reference)", reference), ("ckf DLS compiled", ours),
                        ("dm_control qpos_from_site_pose", dm)):
        times, ok = [], 0
        for pos, quat in goals:
            dt, q = solve(pos, quat)
            times.append(dt)
            p, o = scene.tool_pose(q)
            ok += np.linalg.norm(p - pos) < 2e-3 and angle_between(o, quat) < 0.02
        med = float(np.median(times))
        if name.endswith("(reference)"):
            base = med
        print(f"{name:32s} median {med * 1e3:6.3f} ms  p90 {np.percentile(times, 90) * 1e3:6.3f} ms  "
              f"success {ok}/{n}  time ratio to the reference {med / base:.2f}")


if __name__ == "__main__":
    main()
