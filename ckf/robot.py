"""The simulated Kinova Jaco arm and three-finger hand (from dm_control), kinematics and IK.

The arm and hand are dm_control's `JacoArm` / `JacoHand` entities; `add_jaco(root)` attaches
them to an `mjcf.RootElement` at a mount pose. The tool point is the hand's pinch site (between
the finger tips). `Kinematics` wraps one compiled `MjModel` and ONE reused `MjData` (a new MjData
per query costs ~0.5 ms) and provides forward kinematics, collision checks and a damped
least-squares IK for position + orientation with restarts.

The Jaco's `common.xml` disables MuJoCo's `nativeccd`; `add_jaco` enables it again (colliding
checks go from ~80 to ~30 us).
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings

# dm_control probes GLFW at import and warns when there is no display; we never render here.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"
warnings.filterwarnings("ignore", message=".*DISPLAY environment variable.*")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

ARM_PREFIX = "jaco_arm/"
HAND_PREFIX = "jaco_arm/jaco_hand/"
ARM_JOINTS = tuple(f"{ARM_PREFIX}joint_{i}" for i in range(1, 7))
FINGER_JOINTS = tuple(f"{HAND_PREFIX}finger_{i}" for i in range(1, 4))
TOOL_SITE = f"{HAND_PREFIX}pinchsite"
#: Finger joint angles for the two hand states (joint range is 0.15 .. 1.35 rad).
HAND_QPOS = {"open": 0.5, "closed": 1.1}
#: Planning bounds for the arm's unlimited joints (1, 4, 5, 6), radians.
UNLIMITED_RANGE = (-np.pi, np.pi)


def add_jaco(root, pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0)):
    """Attach dm_control's Jaco arm + hand to an mjcf root at `pos`; return (arm, hand) entities."""
    from dm_control.entities.manipulators import kinova

    arm = kinova.JacoArm()
    hand = kinova.JacoHand(use_pinch_site_as_tcp=True)
    arm.attach(hand)
    frame = root.worldbody.attach(arm.mjcf_model)
    frame.pos = list(pos)
    frame.quat = list(quat)
    # common.xml sets nativeccd="disable"; the attached child's option is merged into the root.
    root.option.flag.nativeccd = "enable"
    arm.mjcf_model.option.flag.nativeccd = "enable"
    hand.mjcf_model.option.flag.nativeccd = "enable"
    return arm, hand


def quat_error(target_wxyz: np.ndarray, current_wxyz: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame) taking the current orientation to the target."""
    neg = np.empty(4)
    mujoco.mju_negQuat(neg, current_wxyz)
    dq = np.empty(4)
    mujoco.mju_mulQuat(dq, target_wxyz, neg)
    err = np.empty(3)
    mujoco.mju_quat2Vel(err, dq, 1.0)
    return err


@dataclasses.dataclass
class IKResult:
    """One IK solve: the joint angles, success, the position (m) and rotation (rad) errors left, the
    iterations used, and the tool pose it computed (compiled solver only)."""

    qpos: np.ndarray
    success: bool
    pos_error: float
    rot_error: float
    iterations: int
    #: the tool pose at qpos as the IK computed it (successful compiled calls; else None)
    tool_pos: np.ndarray | None = None
    tool_quat: np.ndarray | None = None


class Kinematics:
    """FK, IK and collision checks for the arm in one compiled model, with one reused MjData."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None):
        self.model = model
        self.data = data if data is not None else mujoco.MjData(model)
        self.joint_ids = np.array([model.joint(n).id for n in ARM_JOINTS])
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in self.joint_ids])
        self.dof_adr = np.array([model.jnt_dofadr[j] for j in self.joint_ids])
        self.finger_adr = np.array([model.jnt_qposadr[model.joint(n).id] for n in FINGER_JOINTS])
        f0 = int(self.finger_adr[0])  # a slice when contiguous (5x cheaper than an index array)
        self._fingers = slice(f0, f0 + 3) if list(self.finger_adr) == [f0, f0 + 1, f0 + 2] else self.finger_adr
        self.site_id = model.site(TOOL_SITE).id
        lo = np.empty(6)
        hi = np.empty(6)
        for i, j in enumerate(self.joint_ids):
            if model.jnt_limited[j]:
                lo[i], hi[i] = model.jnt_range[j]
            else:
                lo[i], hi[i] = UNLIMITED_RANGE
        self.lower, self.upper = lo, hi
        self._unlimited = np.array([not model.jnt_limited[j] for j in self.joint_ids])
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._chain = None  # ckf.chain_ik.Chain, built on the first ik()
        self._clearance = None  # ckf.clearance's free(q), built on the first check (False: not available)
        self._clearance_obj = None  # the ckf.clearance.Clearance behind it
        self._qbuf = np.empty(6)
        self.n_checks = 0

    # -- state ------------------------------------------------------------------------------
    def set_qpos(self, q: np.ndarray) -> None:
        """Put the arm's 6 joint angles (rad) into the shared MjData (no kinematics run)."""
        self.data.qpos[self.qpos_adr] = q

    def set_hand(self, state: str) -> None:
        """Set the fingers to the hand state "open" or "closed" (KeyError for another)."""
        self.data.qpos[self._fingers] = HAND_QPOS[state]

    def wrap(self, q: np.ndarray) -> np.ndarray:
        """Map unlimited joints into the planning bounds (same physical configuration)."""
        q = np.array(q, dtype=float)
        u = self._unlimited
        q[u] = (q[u] + np.pi) % (2 * np.pi) - np.pi  # elementwise, the same doubles as per joint
        return q

    def within_limits(self, q: np.ndarray) -> bool:
        """Whether joint angles q lie within the arm's joint limits (1e-9 rad tolerance)."""
        return bool(np.all(q >= self.lower - 1e-9) and np.all(q <= self.upper + 1e-9))

    # -- kinematics --------------------------------------------------------------------------
    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool (pinch site) position and w-x-y-z orientation at arm joint angles q."""
        self.set_qpos(q)
        mujoco.mj_kinematics(self.model, self.data)
        pos = self.data.site_xpos[self.site_id].copy()
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self.site_id])
        return pos, quat

    def in_collision(self, q: np.ndarray) -> bool:
        """Whether the arm (and hand) touches the world or itself at q (current hand state):
        MuJoCo's answer, skipped where ckf.clearance proves there is no contact."""
        self.n_checks += 1
        free = self.clearance_test()
        if free is not None:
            qb = self._qbuf
            qb[:] = q
            if free(qb):
                return False
        return self.mujoco_contact(q)

    def mujoco_contact(self, q: np.ndarray) -> bool:
        """MuJoCo's own answer at q, never the proof's (what the proof cannot decide; diagnostics)."""
        d = self.data
        d.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        return d.ncon > 0

    def clearance_test(self):
        """free(q) -> bool: True when ckf.clearance proves that MuJoCo would find no contact at arm
        angles q (a C-contiguous float64 array) in this model and data, with the other joints as
        they are; None when the proof is off (CKF_CLEARANCE=off) or does not cover the model."""
        if self._clearance is None:
            from ckf import clearance

            self._clearance = False
            if clearance.enabled():
                try:
                    self._clearance_obj = clearance.Clearance(self.model, self.qpos_adr, self.chain, self.lower,
                                                              self.upper)
                    self._clearance = self._clearance_obj.checker(self.data.qpos)
                except clearance.Unsupported:
                    pass
        return self._clearance or None

    def prepare_collision_proof(self) -> None:
        """Build ckf.clearance's tables for both hand states now (a process that forks workers
        does this first, so that they inherit them; the first scene of a process also proves the
        arm's own pairs apart, ~0.2 s a hand state). The data's qpos is left as it was."""
        if self.clearance_test() is None:
            return
        for state in HAND_QPOS:
            self.proof_tables(state)

    def proof_tables(self, hand: str) -> tuple:
        """ckf.clearance's tables for the data's joints as they are, the fingers as `hand` leaves
        them (clearance_test() must not be None)."""
        qpos = self.data.qpos.copy()
        qpos[self._fingers] = HAND_QPOS[hand]
        return self._clearance_obj.tables_for(qpos)

    def proof_chain(self) -> np.ndarray:
        """The chain table ckf.clearance's kernels take (clearance_test() must not be None)."""
        return self._clearance_obj.chain

    def certified_motion(self, segment: float, contact):
        """ckf.clearance's motion check for this model and data (clearance_test() must not be None)."""
        self.clearance_test()
        return self._clearance_obj.motion_checker(self.data.qpos, segment, contact)

    def contacts(self, q: np.ndarray) -> list[tuple[str, str]]:
        """Names of the geom pairs in contact at q (for diagnostics; always MuJoCo's)."""
        self.mujoco_contact(q)
        m, d = self.model, self.data
        return [(m.geom(d.contact[i].geom1).name, m.geom(d.contact[i].geom2).name) for i in range(d.ncon)]

    def ik(self, pos: np.ndarray, quat: np.ndarray, seed_q: np.ndarray, *, max_iter: int = 60,
           pos_tol: float = 2e-3, rot_tol: float = 0.02, damping: float = 1e-3,
           rot_weight: float = 0.5, stall_window: int = 10, stall_ratio: float = 0.9) -> IKResult:
        """Damped least squares from one seed, compiled (ckf.chain_ik): the algorithm of
        `ik_mujoco` below, ~40x faster a call; results agree with it to rounding."""
        q, ok, pe, re, its, tool_pos, tool_quat = self.chain.ik(pos, quat, seed_q, max_iter, pos_tol, rot_tol,
                                                                 damping, rot_weight, stall_window, stall_ratio)
        return IKResult(self.wrap(q), ok, pe, re, its, tool_pos, tool_quat)

    def ik_in_box(self, pos: np.ndarray, quat: np.ndarray, seed_q: np.ndarray, box: np.ndarray, *,
                  max_iter: int = 60, pos_tol: float = 2e-3, rot_tol: float = 0.02) -> tuple[np.ndarray, bool, bool]:
        """`ik`, and whether the tool it reached lies in a c-keyframe's box with the orientation
        within tolerance: (wrapped q, converged, converged and inside), in one compiled call (the
        planner's goal sampling; `box` = centre, row-major rotation, half extents, angle tolerance)."""
        d = IK_DEFAULTS  # damping, rot_weight, stall_window, stall_ratio: those of ik()
        return self.chain.ik_in_box(np.asarray(pos, float), np.asarray(quat, float), seed_q, box, int(max_iter),
                               float(pos_tol), float(rot_tol), d["damping"], d["rot_weight"], d["stall_window"],
                               d["stall_ratio"])

    def prepare_ik(self) -> None:
        """Load (or compile) the compiled IK now: a process that forks workers does this first, so
        that they inherit it instead of each paying numba's import and cache load (~0.5 s)."""
        from ckf.chain_ik import warm

        warm()

    @property
    def chain(self):
        """The arm's ckf.chain_ik.Chain (read from the model on first use)."""
        if self._chain is None:
            from ckf.chain_ik import Chain

            self._chain = Chain.from_model(self.model, self.site_id, self.joint_ids, self.lower, self.upper,
                                           ~self._unlimited)
        return self._chain

    def ik_mujoco(self, pos: np.ndarray, quat: np.ndarray, seed_q: np.ndarray, *, max_iter: int = 60,
                  pos_tol: float = 2e-3, rot_tol: float = 0.02, damping: float = 1e-3,
                  rot_weight: float = 0.5, stall_window: int = 10, stall_ratio: float = 0.9) -> IKResult:
        """The reference IK on MuJoCo's own kinematics (mj_kinematics, mj_jacSite) through the
        Python bindings: what `ik` computes, kept to test it against and as the benchmark's
        baseline. Damped least squares from one seed; joints 2 and 3 (the limited ones) are clamped.

        Gives up early when the error (position + 0.1 m/rad x orientation) has not shrunk by
        `1 - stall_ratio` over the last `stall_window` iterations: a call that stalls like this
        almost never converges later (measured: stalled calls keep >= 10 cm error), and failed
        calls otherwise run all `max_iter` iterations. `stall_window=0` disables this.

        The hot loop avoids numpy.linalg (its Python-side checks cost more than the 6x6 solve):
        (J J^T + damping I) is factored and solved with MuJoCo's Cholesky routines, into
        preallocated buffers.
        """
        m, d = self.model, self.data
        q = np.array(seed_q, dtype=float)
        # scalars as Python floats: the same IEEE doubles as numpy's float64 scalars (so the same
        # bits), at a fraction of the interpreter cost per operation
        tx, ty, tz = np.asarray(pos, float).tolist()
        target_quat = np.asarray(quat, float)
        cur = np.empty(4)
        neg = np.empty(4)
        dq4 = np.empty(4)
        rot = np.empty(3)
        err = np.empty(6)
        jac = np.empty((6, 6))
        jac_t = jac.T
        a = np.empty((6, 6))
        y = np.empty(6)
        dq = np.empty(6)
        lam_eye = damping * np.eye(6)
        jacp, jacr = self._jacp, self._jacr
        adr, sid = self.qpos_adr, self.site_id
        d0 = int(self.dof_adr[0])
        if list(self.dof_adr) != list(range(d0, d0 + 6)):  # pragma: no cover - contiguous in our scenes
            raise ValueError("the arm's dofs are expected to be contiguous")
        jacp_arm, jacr_arm = jacp[:, d0:d0 + 6], jacr[:, d0:d0 + 6]
        jac_p, jac_r = jac[:3], jac[3:]
        a0 = int(adr[0])
        qsl = slice(a0, a0 + 6) if list(adr) == list(range(a0, a0 + 6)) else adr
        lo1, hi1, lo2, hi2 = (float(self.lower[1]), float(self.upper[1]), float(self.lower[2]),
                              float(self.upper[2]))
        pos_tol2, rot_tol2 = pos_tol * pos_tol, rot_tol * rot_tol
        qpos, xpos, xmat = d.qpos, d.site_xpos, d.site_xmat
        site_pos, site_mat = xpos[sid], xmat[sid]
        kinematics, com_pos, jac_site = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_jacSite
        mat2quat, neg_quat, mul_quat, quat2vel = (mujoco.mju_mat2Quat, mujoco.mju_negQuat,
                                                  mujoco.mju_mulQuat, mujoco.mju_quat2Vel)
        chol_factor, chol_solve, dot, multiply = mujoco.mju_cholFactor, mujoco.mju_cholSolve, np.dot, np.multiply
        sqrt = math.sqrt
        pe2 = re2 = math.inf
        hist = [math.inf] * max(stall_window, 1)
        stall2 = stall_ratio * stall_ratio
        for it in range(max_iter):
            qpos[qsl] = q
            kinematics(m, d)
            sx, sy, sz = site_pos.tolist()
            ex = tx - sx
            ey = ty - sy
            ez = tz - sz
            mat2quat(cur, site_mat)
            neg_quat(neg, cur)
            mul_quat(dq4, target_quat, neg)
            quat2vel(rot, dq4, 1.0)
            rx, ry, rz = rot.tolist()
            pe2 = ex * ex + ey * ey + ez * ez
            re2 = rx * rx + ry * ry + rz * rz
            if pe2 < pos_tol2 and re2 < rot_tol2:
                return IKResult(self.wrap(q), True, sqrt(pe2), sqrt(re2), it)
            if stall_window:
                e2 = pe2 + 0.01 * re2
                slot = it % stall_window
                if e2 > stall2 * hist[slot]:
                    return IKResult(self.wrap(q), False, sqrt(pe2), sqrt(re2), it + 1)
                hist[slot] = e2
            com_pos(m, d)
            jac_site(m, d, jacp, jacr, sid)
            jac_p[...] = jacp_arm
            multiply(jacr_arm, rot_weight, out=jac_r)
            err[:] = (ex, ey, ez, rx * rot_weight, ry * rot_weight, rz * rot_weight)
            dot(jac, jac_t, out=a)
            a += lam_eye
            chol_factor(a, 0.0)
            chol_solve(y, a, err)
            dot(jac_t, y, out=dq)
            n2 = float(dot(dq, dq))
            if n2 > 0.25:
                dq *= 0.5 / sqrt(n2)
            q += dq
            q1, q2 = q[1], q[2]
            if q1 < lo1:
                q[1] = lo1
            elif q1 > hi1:
                q[1] = hi1
            if q2 < lo2:
                q[2] = lo2
            elif q2 > hi2:
                q[2] = hi2
        return IKResult(self.wrap(q), False, math.sqrt(pe2), math.sqrt(re2), max_iter)

    def ik_multi(self, pos, quat, seeds, **kw) -> IKResult | None:
        """First successful IK over several seeds, or None."""
        for s in seeds:
            r = self.ik(pos, quat, s, **kw)
            if r.success:
                return r
        return None


#: ik()'s own defaults of the parameters ik_in_box does not take (read from its signature, so
#: the two cannot drift apart)
import inspect as _inspect  # noqa: E402

IK_DEFAULTS = {k: v.default for k, v in _inspect.signature(Kinematics.ik).parameters.items()
                if k in ("damping", "rot_weight", "stall_window", "stall_ratio")}


def tool_axes(quat_wxyz) -> np.ndarray:
    """3x3 matrix whose columns are the tool frame axes in world coordinates."""
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, float))
    return mat.reshape(3, 3)
