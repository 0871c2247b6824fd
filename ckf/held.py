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
"""

from __future__ import annotations

import mujoco
import numpy as np

from ckf import robot

#: How far (m) the planner's held cup stands clear of the real one at its side and top ...
MARGIN = 0.006
#: ... and how far its base lies above the real cup's base.
SLACK = 0.003
#: How far (m) the check measures the held cup's distance to the solids (`HeldCheck.clearance`).
LOOK = 0.05
#: A distance this far below 0 (m) is touching, not inside: a cup set exactly on a surface
#: measures -1e-17 there.
TOUCH = 1e-9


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
                                    pos=list(d.geom_xpos[g]), quat=list(q), contype=1, conaffinity=1)
        cup = spec.worldbody.add_body(name="held")
        cup.add_freejoint()  # (a mocap body would count as fixed: MuJoCo skips fixed-fixed pairs)
        r, h = self.obj.size
        cup.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r + MARGIN, h + (MARGIN - SLACK) / 2, 0],
                     pos=[0, 0, (SLACK + MARGIN) / 2], contype=1, conaffinity=1)
        self.model = spec.compile()
        # contacts are reported up to LOOK (m) apart, with their distance: one mj_collision gives
        # both whether the cup is free (no distance below 0) and how far it is from the near solids
        self.model.geom_margin[self.model.ngeom - 1] = LOOK
        self.data = mujoco.MjData(self.model)
        self._site = scene.kin.site_id
        self._rot = np.empty(9)
        self._quat = np.empty(4)
        self.offset: tuple[np.ndarray, np.ndarray] | None = None  # cup in the tool frame (pos, 3x3)
        #: a motion is checked at points where the cup moves at most `step` (m) from one to the
        #: next: `lever` (m) bounds how far any point of the held cup lies from any arm joint's
        #: axis, so a joint-space step dq moves it at most lever * |dq|_1
        self.step = MARGIN / 2
        self.lever = 1.2
        # the fixed geoms' world boxes (MuJoCo's geom_aabb: centre and half-sizes in the geom's
        # frame, turned into axis-aligned world boxes; planes apart, as half-spaces) and the held
        # cup's bounding radius about its body origin: a lower bound of the held cup's clearance
        # (`_sphere_bound`), so a cup far from everything needs no collision call
        hd0 = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, hd0)
        fixed = [g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] == 0]
        plane = int(mujoco.mjtGeom.mjGEOM_PLANE)
        # a plane collides as the half-space below it: its normal and a point of it
        self._plane_n = np.array([hd0.geom_xmat[g].reshape(3, 3)[:, 2] for g in fixed
                                  if self.model.geom_type[g] == plane]).reshape(-1, 3)
        self._plane_p = np.array([hd0.geom_xpos[g] for g in fixed if self.model.geom_type[g] == plane]).reshape(-1, 3)
        lo, hi = [], []
        for g in (g for g in fixed if self.model.geom_type[g] != plane):
            c, h = self.model.geom_aabb[g][:3], self.model.geom_aabb[g][3:]
            rot = hd0.geom_xmat[g].reshape(3, 3)
            centre = hd0.geom_xpos[g] + rot @ c
            half = np.abs(rot) @ h
            lo.append(centre - half)
            hi.append(centre + half)
        self._lo = np.array(lo).reshape(-1, 3)
        self._hi = np.array(hi).reshape(-1, 3)
        cg = self.model.body_geomadr[self.model.body("held").id]
        gr, gh = self.model.geom_size[cg][:2]
        self._radius = float(np.linalg.norm(self.model.geom_pos[cg])) + float(np.hypot(gr, gh))

    # -- the grasp ------------------------------------------------------------------------------
    def attaches(self, tool_pos: np.ndarray, cup_pos: np.ndarray, cup_rot: np.ndarray) -> bool:
        """Whether a hand closing with its tool point at `tool_pos` takes hold of the cup lying
        at (cup_pos, cup_rot): within `Grasp.reach` of its body (as ckf.task_check attaches)."""
        from ckf.task_check import _distance_outside

        reach = self.scene.task.grasp.reach
        return float(_distance_outside(self.obj, cup_pos[None], cup_rot[None], tool_pos[None], reach)[0]) <= 0.0

    def hold(self, tool_pos, tool_rot, cup_pos, cup_rot) -> None:
        """The cup is held from now on, where it lies relative to the tool (pos, 3x3 rotations)."""
        tool_rot = np.asarray(tool_rot, float).reshape(3, 3)
        self.offset = (tool_rot.T @ (np.asarray(cup_pos, float) - tool_pos), tool_rot.T @ np.asarray(cup_rot).reshape(3, 3))

    def release(self) -> None:
        self.offset = None

    def key(self) -> bytes | None:
        """What the check depends on besides the configuration (for caches): None when not held."""
        if self.offset is None:
            return None
        return self.offset[0].tobytes() + self.offset[1].tobytes()

    def cup_pose(self, tool_pos, tool_rot) -> tuple[np.ndarray, np.ndarray]:
        """The held cup's centre and rotation for a tool pose."""
        p, r = self.offset
        tool_rot = np.asarray(tool_rot, float).reshape(3, 3)
        return tool_pos + tool_rot @ p, tool_rot @ r

    # -- the check ------------------------------------------------------------------------------
    def _tool(self, q) -> tuple[np.ndarray, np.ndarray]:
        """The tool pose (pos, 3x3) at arm angles q (writes the scene data's arm joints)."""
        kin = self.scene.kin
        d = kin.data
        d.qpos[kin.qpos_adr] = q
        mujoco.mj_kinematics(kin.model, d)
        return d.site_xpos[self._site], d.site_xmat[self._site].reshape(3, 3)

    def _sphere_bound(self, centre: np.ndarray) -> float:
        """A lower bound (m) of the checked cup's distance to every fixed geom, its body origin at
        `centre`: its bounding sphere's distance to the geoms' world boxes and planes."""
        gap = np.maximum(np.maximum(self._lo - centre, centre - self._hi), 0.0)
        above = ((centre - self._plane_p) * self._plane_n).sum(axis=1)
        nearest = min(float(np.sqrt((gap * gap).sum(axis=1)).min(initial=np.inf)), float(above.min(initial=np.inf)))
        return nearest - self._radius

    def clearance(self, q) -> float:
        """How far (m) the checked (grown) held cup is from the nearest fixed geom at arm angles q;
        below 0: it is inside one (penetration). Exact below LOOK (MuJoCo's contact distances);
        at or beyond LOOK a lower bound (`_sphere_bound`, when that is already beyond LOOK) or LOOK.
        Writes the scene data's arm joints and runs its kinematics."""
        pos, rot = self.cup_pose(*self._tool(q))
        bound = self._sphere_bound(pos)
        if bound >= LOOK:
            return bound
        hd = self.data
        hd.qpos[0:3] = pos
        self._rot[:] = rot.ravel()
        mujoco.mju_mat2Quat(self._quat, self._rot)
        hd.qpos[3:7] = self._quat
        mujoco.mj_kinematics(self.model, hd)
        mujoco.mj_collision(self.model, hd)
        if hd.ncon == 0:
            return LOOK
        return float(hd.contact.dist[:hd.ncon].min())

    def motion_free(self, a, b) -> bool:
        """Whether the held cup clears the scene all along the straight joint motion a -> b.

        Conservative advancement: where the cup is `c` >= `step` clear of every solid
        (`clearance`), the motion goes on until any point of the cup could have moved `c` (`lever`
        bounds a point's travel per radian of joint motion) before the cup is looked at again;
        nearer than that, it is looked at wherever it has moved at most `step`, as the fixed-step
        check this replaces did everywhere (at points where no point of the cup moved more than
        `step` since the last look). Far fewer looks in free space, the same guarantee."""
        if self.offset is None:
            return True
        a = np.asarray(a, float)
        delta = np.asarray(b, float) - a
        length = float(np.abs(delta).sum()) * self.lever  # bound of any cup point's travel (m)
        if self.clearance(b) < -TOUCH:
            return False
        if length <= 0.0:
            return True
        t = 0.0
        while t < 1.0:
            clear = self.clearance(a + t * delta)
            if clear < -TOUCH:
                return False
            t += max(clear, self.step) / length
        return True

    def free(self, q) -> bool:
        """Whether the held cup clears the scene at arm angles q (True when nothing is held).
        Writes the scene data's arm joints and runs its kinematics."""
        if self.offset is None:
            return True
        return self.clearance(q) >= -TOUCH


def held_check(scene) -> HeldCheck | None:
    """The scene's HeldCheck, built once per scene (None: the task holds nothing)."""
    if scene.task.grasp is None:
        return None
    h = getattr(scene, "_held_check", None)
    if h is None:
        h = scene._held_check = HeldCheck(scene)
    return h
