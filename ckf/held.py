"""The held object in the planner's validity check (issue 21): a carried cup must clear the scene.

The planning scenes leave the manipulated objects out (`SceneObject.collides=False`), so before
this a plan carried the cup through the platter, an obstacle or the bowl wherever the arm alone
was free, and the physical world (`ckf.world`) then blocked the arm. While the hand holds the
cup (from a c-keyframe that closes the hand with the tool point at the cup, `Grasp.reach`, until
one that opens it) every configuration the planner accepts must also leave the cup, carried
rigidly as it was grasped, clear of every fixed geom of the scene (table, furniture, obstacles).

`HeldCheck(scene)` answers that with MuJoCo: a small model of the scene's fixed collision geoms
(copied from the scene's compiled model) and the cup as a free body; one check is the arm's
forward kinematics in the scene's model, the cup placed at the tool pose times its grasp offset,
and `mj_collision` of the small model. The checked cup is the cup grown by `MARGIN` at its side
and top (the physics' cup follows the plan within a few mm, its wall boxes stand 1.5 mm proud of
its radius, and a held cup grazing a solid is stopped by it: found executing plans that passed
with a shrunk cup) and with its base `SLACK` above the real one (a cup resting on a surface, or
set down on it, touches it; the physics allows `ckf.goals.cup.PENETRATION_LIMIT`).

A full cup is also kept upright (`Goal.carry_tilt_deg`, the pour's contents): from the grasp until
the pour keyframe (the first held c-keyframe whose orientation tips the cup past that tilt), every
accepted configuration keeps the cup's axis within the carry tilt of vertical (or within its tilt
at the motion's start, if more), so the planner cannot spill the contents between keyframes (found
in pour-01: the natural pour's planned lift turned the full cup 141 deg and poured it on the table).
The motion check advances on that angle as on the distance: a straight joint motion turns the cup
by at most the sum of its joints' |dq|.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ckf import robot

#: How far (m) the planner's held cup stands clear of the real one at its side and top ...
MARGIN = 0.006
#: ... and how far its base lies above the real cup's base.
SLACK = 0.003
#: Distances to the scene are measured up to this far (m): a motion check steps on by them.
REACH = 0.05
#: A motion check of a tilt-limited cup looks again at least every this many radians of turn.
TILT_STEP = 0.01
#: The standing cup (not yet grasped) is an obstacle for the arm: an arm geom may graze it by this
#: much (m; the open fingers around it at the grasp, MuJoCo's distances to the Jaco's meshes), no
#: more. Found: an approach that swept a finger tip 1 cm through it pushed it 4 cm in physics.
STANDING_TOLERANCE = 0.003
#: How far (m) the hand's geoms reach beyond the tool point (the levers of standing_motion_free).
HAND_EXTENT = 0.1
#: A point is proved beyond REACH (or clear, for free()) without MuJoCo only with this much to
#: spare (m): covers rounding between the compiled forward kinematics and MuJoCo's, and the spread
#: of MuJoCo's cylinder-box distances (~0.2 mm between poses a rounding error apart, measured)
#: many times.
ALLOWANCE = 0.005


class HeldCheck:
    """Collision of a held cylinder with the fixed geoms of one scene (see the module docstring)."""

    def __init__(self, scene):
        task = scene.task
        self.scene = scene
        self.obj = task.object(task.grasp.object)
        if self.obj.kind != "cylinder":
            raise ValueError(f"task {task.name!r}: the held object {self.obj.name!r} must be a cylinder, "
                             f"not a {self.obj.kind}")
        m = scene.model
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        spec = mujoco.MjSpec()
        spec.option.timestep = 0.002
        arm = {b for b in range(m.nbody) if m.body(b).name.startswith(robot.ARM_PREFIX)}
        for g in range(m.ngeom):
            if m.geom_bodyid[g] in arm or not (m.geom_contype[g] or m.geom_conaffinity[g]):
                continue
            q = np.empty(4)
            mujoco.mju_mat2Quat(q, d.geom_xmat[g])
            spec.worldbody.add_geom(type=mujoco.mjtGeom(int(m.geom_type[g])), size=list(m.geom_size[g]),
                                    pos=list(d.geom_xpos[g]), quat=list(q), contype=1, conaffinity=1,
                                    margin=REACH)  # contacts within REACH: the distance to them
        cup = spec.worldbody.add_body(name="held")
        cup.add_freejoint()  # (a mocap body would count as fixed: MuJoCo skips fixed-fixed pairs)
        r, h = self.obj.size
        cup.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r + MARGIN, h + (MARGIN - SLACK) / 2, 0],
                     pos=[0, 0, (SLACK + MARGIN) / 2], contype=1, conaffinity=1)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._site = scene.kin.site_id
        self._rot = np.empty(9)
        self._quat = np.empty(4)
        self.offset: tuple[np.ndarray, np.ndarray] | None = None  # cup in the tool frame (pos, 3x3)
        #: a motion is checked at points where the cup moves at most its clearance, and at least
        #: `step` (m), from one to the next (motion_free)
        # (SLACK + step stays under the physics' PENETRATION_LIMIT, 5 mm: the real cup's base
        # lies SLACK below the checked one's, which may sink `step` between two checks)
        self.step = 0.0015
        # per arm joint: how far a point of the carried cup can lie from that joint's axis (m),
        # bounded by the chain's link lengths beyond it, the tool, the cup's offset and its size
        arm = [m.body(f"{robot.ARM_PREFIX}b_{i}").id for i in range(1, 7)]
        mujoco.mj_kinematics(m, d)
        links = [float(np.linalg.norm(m.body_pos[b])) for b in arm]
        tool = float(np.linalg.norm(d.site_xpos[scene.kin.site_id] - d.xpos[arm[-1]]))
        self._chain = np.array([sum(links[i + 1:]) + tool for i in range(6)])
        self._size = float(np.hypot(r, h)) + MARGIN
        self.lever = self._chain + 1.0  # (until a grasp: hold() sets it)
        from ckf.goals import goal_for

        carry = goal_for(task).carry_tilt_deg if task.goal is not None else None
        #: the full cup's tilt limit (rad; None: the goal has no contents to keep in)
        self.carry_tilt = None if carry is None else float(np.radians(carry))
        self.poured = False      # the pour keyframe was reached: nothing is kept upright any more
        self.max_tilt: float | None = None  # the limit on the current motion (rad; None: none)
        self._tips = False       # the c-keyframe planned now is the pour (limit_tilt)
        # the standing cup (an obstacle for the arm until the hand takes it): the scene's own cup
        # geom (it collides with nothing there) and the arm's colliding geoms
        names = [m.geom(g).name for g in range(m.ngeom)]
        arm_bodies = {b for b in range(m.nbody) if m.body(b).name.startswith(robot.ARM_PREFIX)}
        self._cup_geom = names.index(self.obj.name) if self.obj.name in names else None
        self._arm_geoms = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] in arm_bodies
                                    and (m.geom_contype[g] or m.geom_conaffinity[g])], dtype=int)
        self._arm_rbound = m.geom_rbound[self._arm_geoms].copy()
        self.standing = False    # checked between begin() and the first hold()
        # (a solid cup only: a hollow one's inside is no obstacle, the fingers may reach into it)
        if task.goal is not None and getattr(goal_for(task), "hollow", False):
            self._cup_geom = None
        # the compiled walk's geometry (ckf._held_kernel): the checked cup's box, the fixed geoms
        self._box = np.array([0.0, 0.0, (SLACK + MARGIN) / 2, r + MARGIN, r + MARGIN, h + (MARGIN - SLACK) / 2])
        self._boxes, self._planes = self._fixed_bounds()
        self._consts: np.ndarray | None = None  # (per grasp: for the offset in self._consts_for)
        self._consts_for = None
        self._out = np.empty(2)
        self._views = None  # (_measure's views into the MjData arrays, built on first use)

    def _fixed_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Each fixed geom's bounding box (MuJoCo's geom_aabb, in the world: centre, rotation
        row-major, half sizes) and each plane (a point, its unit normal), as ckf._held_kernel
        packs them."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        cup = m.body("held").id
        boxes, planes = [], []
        for g in range(m.ngeom):
            if m.geom_bodyid[g] == cup:
                continue
            rot = d.geom_xmat[g].reshape(3, 3)
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                planes.append([*d.geom_xpos[g], *rot[:, 2]])
                continue
            aabb = m.geom_aabb[g]
            boxes.append([*(d.geom_xpos[g] + rot @ aabb[:3]), *rot.ravel(), *aabb[3:]])
        return np.array(boxes, float).reshape(-1, 15), np.array(planes, float).reshape(-1, 6)

    def _walker(self):
        """(ckf._held_kernel, its packed chain, constants, boxes, planes) for the grasp now, or
        None when CKF_CLEARANCE=off or a tilt limit holds (every point then goes to MuJoCo's check
        of the arm's pose: a tilt's spare angle sets the next point too, and MuJoCo's kinematics
        must give it)."""
        from ckf import clearance

        if self.max_tilt is not None or not clearance.enabled():
            return None
        if self._consts_for is not self.offset:
            self._consts_for = self.offset
            from ckf import _held_kernel

            ch = self.scene.kin.chain
            qpos0 = np.array([ch.qpos0[j] if j >= 0 else 0.0 for j in ch.joint])
            self._chain_rows = np.ascontiguousarray(np.column_stack(
                [ch.body_pos, ch.body_quat, ch.jnt_axis, ch.jnt_pos, ch.joint.astype(float), qpos0]))
            site_rot = np.empty(9)
            mujoco.mju_quat2Mat(site_rot, np.asarray(ch.site_quat, float))
            off_p, off_r = self.offset
            self._consts = np.concatenate([ch.site_pos, site_rot, off_p, np.asarray(off_r, float).ravel(), self._box])
            self._kernel = _held_kernel
        return self._kernel, self._chain_rows, self._consts, self._boxes, self._planes

    # -- the grasp ------------------------------------------------------------------------------
    def attaches(self, tool_pos: np.ndarray, cup_pos: np.ndarray, cup_rot: np.ndarray) -> bool:
        """Whether a hand closing with its tool point at `tool_pos` takes hold of the cup lying
        at (cup_pos, cup_rot): within `Grasp.reach` of its body (as ckf.task_check attaches)."""
        from ckf.task_check import _distance_outside

        reach = self.scene.task.grasp.reach
        return float(_distance_outside(self.obj, cup_pos[None], cup_rot[None], tool_pos[None], reach)[0]) <= 0.0

    def hold(self, tool_pos, tool_rot, cup_pos, cup_rot) -> None:
        """The cup is held from now on, where it lies relative to the tool (pos, 3x3 rotations)."""
        self.standing = False
        tool_rot = np.asarray(tool_rot, float).reshape(3, 3)
        self.offset = (tool_rot.T @ (np.asarray(cup_pos, float) - tool_pos), tool_rot.T @ np.asarray(cup_rot).reshape(3, 3))
        self.lever = self._chain + float(np.linalg.norm(self.offset[0])) + self._size

    def release(self) -> None:
        """The hand let go: nothing is held, the checks are of the arm alone again."""
        self.offset = None
        self.max_tilt, self._tips = None, False

    def begin(self) -> None:
        """A plan starts: nothing held, the cup full and standing where the task puts it."""
        self.release()
        self.poured = False
        self.standing = self._cup_geom is not None

    def snapshot(self) -> tuple:
        """What a plan going back to an earlier c-keyframe restores (`restore`)."""
        return self.offset, self.poured, self.standing

    def restore(self, snap: tuple) -> None:
        """Back to a `snapshot`."""
        self.offset, self.poured, self.standing = snap
        self.max_tilt, self._tips = None, False

    # -- the standing cup, before the hand takes it ------------------------------------------------
    def standing_free(self, q) -> bool:
        """Whether the arm at angles q keeps out of the standing cup (True once it was grasped, or
        outside a plan): no arm geom more than STANDING_TOLERANCE into it."""
        return not self.standing or self.standing_clearance(q) >= -STANDING_TOLERANCE

    def standing_motion_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """standing_free along the straight joint motion a -> b: from a, each next point as far on
        as the arm's distance to the cup lets any arm point move (at least `step`)."""
        if not self.standing:
            return True
        a = np.asarray(a, float)
        dq = np.asarray(b, float) - a
        rate = float(np.abs(dq) @ (self._chain + HAND_EXTENT))
        t = 0.0
        while True:
            c = self.standing_clearance(a + t * dq)
            if c < -STANDING_TOLERANCE:
                return False
            if t >= 1.0 or rate == 0.0:
                return True
            t = min(1.0, t + max(c + STANDING_TOLERANCE, self.step) / rate)

    def standing_clearance(self, q) -> float:
        """How far (m, up to REACH; < 0: into it) the arm's nearest geom is from the standing cup at
        arm angles q (MuJoCo's geom distance to the scene's cup geom, for geoms whose bounding
        sphere comes within REACH). Writes the scene data's arm joints and runs its kinematics."""
        kin = self.scene.kin
        m, d = kin.model, kin.data
        d.qpos[kin.qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        cup = self._cup_geom
        gap = np.linalg.norm(d.geom_xpos[self._arm_geoms] - d.geom_xpos[cup], axis=1) - self._arm_rbound
        best = REACH
        for g in self._arm_geoms[gap < m.geom_rbound[cup] + REACH]:
            best = min(best, float(mujoco.mj_geomDistance(m, d, int(g), cup, REACH, None)))
        return best

    def tilt(self, tool_rot) -> float:
        """The held cup's tilt from vertical (rad) at a tool rotation (3x3)."""
        axis_z = (np.asarray(tool_rot, float).reshape(3, 3) @ self.offset[1])[2, 2]
        return float(np.arccos(np.clip(axis_z, -1.0, 1.0)))

    def limit_tilt(self, orientations, q_start, tol: float) -> None:
        """Before planning towards a c-keyframe with these tool orientations (3x3 each, met within
        `tol` rad) from arm angles `q_start`: while a full cup is held, a c-keyframe that keeps
        it within the carry tilt is reached without tipping it further than that (or than its
        tilt at the start); the first that tips it further is the pour, and frees it from then on
        (`reached`)."""
        self.max_tilt, self._tips = None, False
        if self.offset is None or self.carry_tilt is None or self.poured:
            return
        if max(self.tilt(r) for r in orientations) + tol <= self.carry_tilt:
            kin = self.scene.kin
            kin.set_qpos(q_start)
            mujoco.mj_kinematics(kin.model, kin.data)
            self.max_tilt = max(self.carry_tilt, self.tilt(kin.data.site_xmat[self._site]) + 1e-9)
        else:
            self._tips = True

    def reached(self) -> None:
        """The c-keyframe planned after `limit_tilt` was reached (if it tipped the cup, it poured it)."""
        self.poured = self.poured or self._tips
        self.max_tilt, self._tips = None, False

    def key(self) -> bytes | None:
        """What the check depends on besides the configuration (for caches): None when not held."""
        if self.offset is None:
            return None
        limit = b"" if self.max_tilt is None else np.float64(self.max_tilt).tobytes()
        return self.offset[0].tobytes() + self.offset[1].tobytes() + limit

    def cup_pose(self, tool_pos, tool_rot) -> tuple[np.ndarray, np.ndarray]:
        """The held cup's centre and rotation for a tool pose."""
        p, r = self.offset
        tool_rot = np.asarray(tool_rot, float).reshape(3, 3)
        return tool_pos + tool_rot @ p, tool_rot @ r

    # -- the check ------------------------------------------------------------------------------
    def upright(self, q) -> bool:
        """Whether the held cup is within the motion's tilt limit at arm angles q (True without
        one): the arm's forward kinematics only, so the planner asks it before any collision check."""
        if self.max_tilt is None or self.offset is None:
            return True
        kin = self.scene.kin
        d = kin.data
        d.qpos[kin.qpos_adr] = q
        mujoco.mj_kinematics(kin.model, d)
        return self.tilt(d.site_xmat[self._site]) <= self.max_tilt

    def motion_upright(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight joint motion a -> b keeps the held cup within the tilt limit: each
        next point as far on as the angle still to spare allows (at least TILT_STEP rad of turn)."""
        if self.max_tilt is None or self.offset is None:
            return True
        kin = self.scene.kin
        d = kin.data
        dq = np.asarray(b, float) - a
        turn = float(np.abs(dq).sum())
        t = 0.0
        while True:
            d.qpos[kin.qpos_adr] = a + t * dq
            mujoco.mj_kinematics(kin.model, d)
            spare = self.max_tilt - self.tilt(d.site_xmat[self._site])
            if spare < 0.0:
                return False
            if t >= 1.0 or turn == 0.0:
                return True
            t = min(1.0, t + max(spare, TILT_STEP) / turn)

    def free(self, q) -> bool:
        """Whether the held cup clears the scene at arm angles q (True when nothing is held):
        proved by the compiled bound where the cup is clearly apart, else MuJoCo's check (which
        writes the scene data's arm joints and runs its kinematics)."""
        if self.offset is None:
            return True
        walker = self._walker()
        if walker is None:
            return self.clearance(q) >= 0.0
        k, chain, consts, boxes, planes = walker
        if k.lower_bound(chain, consts, boxes, planes, np.ascontiguousarray(q, float)) >= ALLOWANCE:
            return True
        return self.clearance(q) >= 0.0


    def motion_free(self, a: np.ndarray, b: np.ndarray, count=None) -> bool:
        """Whether the held cup clears the scene along the straight joint motion a -> b: from a,
        each next point is as far on as the cup's clearance at this one lets it move (at least
        `step`): |dq_j| times joint j's lever bounds the cup's travel. `count()` per check."""
        if self.offset is None:
            return True
        a = np.ascontiguousarray(a, float)
        dq = np.asarray(b, float) - a
        rate = float(np.abs(dq) @ self.lever)  # m of cup travel per unit of the motion, at most
        turn = float(np.abs(dq).sum())  # rad the cup turns per unit of the motion, at most
        t = 0.0
        walker = self._walker()
        out = self._out
        while True:
            if walker is not None:
                # compiled: the points where the cup is provably beyond REACH (their clearance is
                # REACH, as MuJoCo would answer), up to the first it cannot prove
                k, chain, consts, boxes, planes = walker
                status = k.walk(chain, consts, boxes, planes, a, dq, t, rate, self.step, REACH, ALLOWANCE, out)
                t = float(out[0])
                if count is not None:
                    for _ in range(int(out[1])):
                        count()
                if status == k.FREE:
                    return True
            # MuJoCo's check where the cup may be near (on the arm's pose from MuJoCo's own
            # kinematics: its distances jump by ~0.2 mm between poses a rounding error apart,
            # and the next point depends on them)
            if count is not None:
                count()
            c, spare = self._measure(a + t * dq)
            if c < 0.0 or spare < 0.0:
                return False
            if t >= 1.0 or rate == 0.0:
                return True
            dt = max(c, self.step) / rate
            if self.max_tilt is not None and turn > 0.0:
                dt = min(dt, max(spare, TILT_STEP) / turn)
            t = min(1.0, t + dt)

    def clearance(self, q) -> float:
        """How far (m, up to REACH) the checked cup is from the nearest fixed geom at arm angles q
        (< 0: in it, or tipped past the motion's tilt limit). Writes the scene data's arm joints and
        runs its kinematics."""
        c, spare = self._measure(q)
        return c if spare >= 0.0 else -1.0

    def _measure(self, q) -> tuple[float, float]:
        """(clearance as `clearance` has it but for the tilt, rad the cup may still tip: inf when
        nothing limits it) at arm angles q."""
        if self._views is None:
            kin = self.scene.kin
            d = kin.data
            a = int(kin.qpos_adr[0])
            arm = d.qpos[a:a + 6] if list(kin.qpos_adr) == list(range(a, a + 6)) else None
            self._views = (kin.model, d, arm, d.site_xpos[self._site], d.site_xmat[self._site].reshape(3, 3),
                           self.data.qpos[0:3], self.data.qpos[3:7], np.empty(3), np.empty((3, 3)))
        model, d, arm, t_pos, t_rot, cup_pos, cup_quat, pos, rot = self._views
        if arm is not None:
            arm[:] = q
        else:
            d.qpos[self.scene.kin.qpos_adr] = q
        mujoco.mj_kinematics(model, d)
        # the cup's pose: tool_pos + tool_rot @ p, tool_rot @ r (cup_pose's arithmetic)
        p, r = self.offset
        np.matmul(t_rot, p, out=pos)
        np.add(t_pos, pos, out=cup_pos)
        np.matmul(t_rot, r, out=rot)
        spare = np.inf
        if self.max_tilt is not None:
            spare = self.max_tilt - float(np.arccos(np.clip(rot[2, 2], -1.0, 1.0)))
        self._rot[:] = rot.ravel()
        mujoco.mju_mat2Quat(self._quat, self._rot)
        cup_quat[:] = self._quat
        hd = self.data
        mujoco.mj_kinematics(self.model, hd)
        mujoco.mj_collision(self.model, hd)
        if hd.ncon == 0:
            return REACH, spare
        return float(hd.contact.dist.min()), spare


def held_check(scene) -> HeldCheck | None:
    """The scene's HeldCheck, built once per scene (None: the task holds nothing)."""
    if scene.task.grasp is None:
        return None
    h = getattr(scene, "_held_check", None)
    if h is None:
        h = scene._held_check = HeldCheck(scene)
    return h


def warm() -> None:
    """Load (or compile) ckf._held_kernel with the argument types the real calls use (see
    ckf.chain_ik.warm)."""
    from ckf import _held_kernel as k

    chain = np.zeros((1, 15))
    chain[0, 3] = 1.0
    consts = np.zeros(30)
    boxes, planes = np.zeros((0, 15)), np.zeros((0, 6))
    k.walk(chain, consts, boxes, planes, np.zeros(6), np.zeros(6), 0.0, 0.0, 0.0015, REACH, ALLOWANCE, np.empty(2))
    k.lower_bound(chain, consts, boxes, planes, np.zeros(6))
