"""The arm's IK, compiled: the damped least squares of `ckf.robot.Kinematics.ik_mujoco` on the
kinematic chain read from the MuJoCo model, run by numba in one call instead of ~15 MuJoCo and
numpy calls per iteration.

Why: IK was about half of a robustness evaluation's CPU (issue 13's speed targets). One DLS
iteration is a few hundred floating-point operations, but through the Python bindings it cost
~20 us of call overhead (mj_kinematics, mj_comPos, mj_jacSite, four quaternion routines, three
dots, a Cholesky). Here a whole IK call costs a few microseconds.

What is compiled is only the chain from the world to the tool site: each body's fixed offset
(body_pos, body_quat) and its hinge (jnt_axis, jnt_pos, qpos0), read from the compiled MjModel by
`Chain.from_model`, never typed in; forward kinematics composes them exactly as MuJoCo's
mj_kinematics does, and the Jacobian of a hinge is axis x (site - anchor), as mj_jacSite gives.
The algorithm (seed, damping, step cap, clamping of the limited joints, stall exit, tolerances)
is that of the reference. Results agree with the reference to rounding, not bit for bit
(different summation order), so at the margins an IK call can converge one iteration sooner
or later; tests/test_chain_ik.py checks forward kinematics against MuJoCo to 1e-12 and the
solutions against MuJoCo's own FK, and benchmarks/README.md lists what this changed in the
robustness tables.

numba compiles on first use and caches the machine code beside this file (`cache=True`), so a
process pays the compile (~2-4 s) only once per installation; importing numba costs ~0.3 s and
happens on the first IK call, not when ckf is imported.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

_KERNEL = None


@dataclasses.dataclass(frozen=True)
class Chain:
    """The bodies from the world to the tool site's body, in order, as arrays for the kernel."""

    body_pos: np.ndarray     # (n, 3) offset from the parent body
    body_quat: np.ndarray    # (n, 4) w-x-y-z
    joint: np.ndarray        # (n,) index of the body's arm hinge in q (0..5), or -1 (fixed body)
    jnt_axis: np.ndarray     # (n, 3) hinge axis in the body frame
    jnt_pos: np.ndarray      # (n, 3) hinge anchor in the body frame
    qpos0: np.ndarray        # (6,) reference angle of each arm joint
    site_pos: np.ndarray     # (3,) the tool site in its body's frame
    site_quat: np.ndarray    # (4,)
    limited: np.ndarray      # (6,) joints whose range is clamped during IK
    lower: np.ndarray        # (6,)
    upper: np.ndarray        # (6,)
    bodies: tuple = ()       # the MjModel body ids of the rows (from_model)

    @property
    def arrays(self) -> tuple:
        """The kernels' chain arguments, in their order (ckf._goal_kernel takes them as one tuple)."""
        return (self.body_pos, self.body_quat, self.joint, self.jnt_axis, self.jnt_pos, self.qpos0, self.site_pos,
                self.site_quat, self.limited, self.lower, self.upper)

    @classmethod
    def from_model(cls, model, site_id: int, joint_ids, lower, upper, limited) -> "Chain":
        """The kinematic chain from the model's world body to site `site_id` through the arm's joints
        (`joint_ids`), with their limits: what the compiled IK kernels take. ValueError for a chain with a
        mocap body or a joint that is not one of the arm's hinges."""
        import mujoco

        bodies = []
        b = int(model.site_bodyid[site_id])
        while b != 0:
            bodies.append(b)
            b = int(model.body_parentid[b])
        bodies.reverse()
        index = {int(j): i for i, j in enumerate(joint_ids)}
        n = len(bodies)
        joint = np.full(n, -1, np.int64)
        axis = np.zeros((n, 3))
        anchor = np.zeros((n, 3))
        qpos0 = np.zeros(6)
        for k, body in enumerate(bodies):
            if int(model.body_mocapid[body]) >= 0:
                raise ValueError(f"body {model.body(body).name!r} on the tool's chain is a mocap body")
            for j in range(int(model.body_jntadr[body]), int(model.body_jntadr[body]) + int(model.body_jntnum[body])):
                if j not in index or int(model.jnt_type[j]) != int(mujoco.mjtJoint.mjJNT_HINGE):
                    raise ValueError(f"joint {model.joint(j).name!r} on the tool's chain is not one of the "
                                     f"arm's hinges; the compiled IK handles one arm hinge per body")
                if joint[k] >= 0:
                    raise ValueError(f"body {model.body(body).name!r} has two joints")
                joint[k] = index[j]
                axis[k] = model.jnt_axis[j]
                anchor[k] = model.jnt_pos[j]
                qpos0[index[j]] = model.qpos0[model.jnt_qposadr[j]]
        if sorted(int(x) for x in joint if x >= 0) != list(range(6)):
            raise ValueError("the tool's chain does not pass through all six arm joints")
        return cls(np.ascontiguousarray(model.body_pos[bodies], float),
                   np.ascontiguousarray(model.body_quat[bodies], float), joint, axis, anchor, qpos0,
                   np.array(model.site_pos[site_id], float), np.array(model.site_quat[site_id], float),
                   np.asarray(limited, np.bool_).copy(), np.asarray(lower, float).copy(),
                   np.asarray(upper, float).copy(), tuple(bodies))

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Tool position and w-x-y-z orientation at q (the kernel's forward kinematics)."""
        k = kernel()
        pos, quat = np.empty(3), np.empty(4)
        k.fk_site(self.body_pos, self.body_quat, self.joint, self.jnt_axis, self.jnt_pos, self.qpos0,
                  self.site_pos, self.site_quat, np.ascontiguousarray(q, float), pos, quat,
                  np.empty((len(self.joint), 3)), np.empty((len(self.joint), 3)))
        return pos, quat

    def ik(self, pos, quat, seed_q, max_iter: int, pos_tol: float, rot_tol: float, damping: float,
           rot_weight: float, stall_window: int, stall_ratio: float):
        """(q, success, position error, rotation error, iterations, tool position, tool quaternion);
        q is not wrapped (Kinematics.ik wraps it); the tool pose is None when IK failed."""
        k = kernel()
        q = np.array(seed_q, dtype=float)  # a C-contiguous copy (numba compiles once per layout)
        out = np.empty(10)
        its = k.ik(self.body_pos, self.body_quat, self.joint, self.jnt_axis, self.jnt_pos, self.qpos0,
                   self.site_pos, self.site_quat, self.limited, self.lower, self.upper,
                   np.ascontiguousarray(pos, float), np.ascontiguousarray(quat, float), q, int(max_iter),
                   float(pos_tol), float(rot_tol), float(damping), float(rot_weight), int(stall_window),
                   float(stall_ratio), out)
        ok = bool(out[0] > 0.5)
        return (q, ok, float(out[1]), float(out[2]), int(its), out[3:6].copy() if ok else None,
                out[6:10].copy() if ok else None)


    def ik_in_box(self, pos, quat, seed_q, box, max_iter: int, pos_tol: float, rot_tol: float, damping: float,
                  rot_weight: float, stall_window: int, stall_ratio: float) -> tuple[np.ndarray, bool, bool]:
        """(q wrapped as Kinematics.wrap does, converged, converged with the tool in the box and its orientation within
        the tolerance): `box` as _chain_kernel.ik_in_box reads it."""
        k = kernel()
        q = np.array(seed_q, dtype=float)
        out = np.empty(11)
        k.ik_in_box(self.body_pos, self.body_quat, self.joint, self.jnt_axis, self.jnt_pos, self.qpos0,
                    self.site_pos, self.site_quat, self.limited, self.lower, self.upper,
                    np.ascontiguousarray(pos, float), np.ascontiguousarray(quat, float), q, int(max_iter),
                    float(pos_tol), float(rot_tol), float(damping), float(rot_weight), int(stall_window),
                    float(stall_ratio), np.ascontiguousarray(box, float), out)
        return q, bool(out[0] > 0.5), bool(out[10] > 0.5)


def warm() -> None:
    """Load (or compile) every kernel now (the IK's, ckf.clearance's and the goal search's), with
    the argument types the real calls use (C-contiguous float64 arrays, int64 joint indices, a
    bool mask), so that no numba code runs later: a
    session loads it before it serves its page (a Ctrl-C landing inside numba's loader could be
    lost), a parent before it forks its workers."""
    chain = Chain(np.zeros((6, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (6, 1)), np.arange(6, dtype=np.int64),
                  np.tile([0.0, 0.0, 1.0], (6, 1)), np.zeros((6, 3)), np.zeros(6), np.zeros(3),
                  np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(6, np.bool_), -np.ones(6), np.ones(6))
    target, quat = np.array([0.1, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0])
    chain.ik(target, quat, np.zeros(6), 1, 2e-3, 0.02, 1e-3, 0.5, 10, 0.9)
    chain.ik_in_box(target, quat, np.zeros(6), np.zeros(16), 1, 2e-3, 0.02, 1e-3, 0.5, 10, 0.9)
    chain.fk(np.zeros(6))
    from ckf import _goal_kernel, clearance, held  # the collision checks' kernels, the goal search's, the held cup's

    clearance.warm()
    _goal_kernel.warm()
    held.warm()
    # numba's loading leaves cyclic garbage whose finalizers (llvmlite's ObjectRef.__del__) would
    # otherwise run at some later collection: a Ctrl-C landing in one of them is lost
    import gc

    gc.collect()


def kernel():
    """The compiled functions (numba is imported, and compiles or loads its cache, on first use)."""
    global _KERNEL
    if _KERNEL is None:
        from ckf import _chain_kernel

        _KERNEL = _chain_kernel
    return _KERNEL


def wrap_angle(x: float) -> float:
    """The planner's wrap of an unlimited joint into [-pi, pi) (as Kinematics.wrap)."""
    return (x + math.pi) % (2 * math.pi) - math.pi
