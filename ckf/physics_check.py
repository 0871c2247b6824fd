"""The optional physics check of task-valid success (issue 16, `study evaluate --physics`).

The kinematic check (ckf.task_check) reads the task off the plan's goal poses. Here the plan is
executed in MuJoCo instead, with `ckf.planning.execute`'s tracking controller, in a copy of the
environment's scene whose manipulated object is a real body:

- the cup is a free body (200 g) that stands on the table, the platter, the bowl; when the hand
  closes with the tool point at it (the same Grasp rule) it is welded to the hand: its pose is
  set to follow the tool rigidly every step; when the hand opens it is released and falls and
  settles under gravity;
- the lid is a body on a hinge along the box's near top edge, leaning `LidGoal.rest_deg` back
  against its stop; the arm's geoms collide with it, so the hand really pushes it, and past upright it
  falls shut under gravity onto the box.

The task's goal is then checked on the simulated state: where the released cup came to rest
(upright, on the target region, resting on its surface), how the held cup was tipped at the
keyframe times (pouring), and whether the lid ended closed (at least `LidGoal.closed_deg`).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from ckf import task_check
from ckf.planning import Plan, execute
from ckf.scenes import Scene, scene_spec
from ckf.tasks import LidGoal, PlaceGoal, PourGoal, TaskSpec, get_task

CUP_MASS = 0.2
LID_MASS = 0.3
#: The lid leans back this far (rad) against its stop before it is pushed (LidGoal.rest_deg).
LID_REST = math.radians(get_task("box").goal.rest_deg)
SETTLE_S = 1.5


@dataclasses.dataclass(frozen=True)
class PhysicsVerdict:
    done: bool
    reason: str = ""


def physics_scene(task: TaskSpec | str, obstacles=()) -> Scene:
    """The environment's scene with the manipulated object as a dynamic body (see above)."""
    task = get_task(task)
    spec = scene_spec(task, obstacles)
    goal = task.goal
    if task.grasp is not None:
        obj = task.object(task.grasp.object)
        g = spec.geom(obj.name)
        rgba = list(g.rgba)
        spec.delete(g)
        body = spec.worldbody.add_body(name=f"{obj.name}_body", pos=list(obj.pos), quat=list(obj.quat))
        body.add_freejoint(name=f"{obj.name}_free")
        size = list(obj.size) + [0.0] * (3 - len(obj.size))
        cg = body.add_geom(name=obj.name, type=getattr(mujoco.mjtGeom, "mjGEOM_" + obj.kind.upper()), size=size,
                           mass=CUP_MASS, rgba=rgba)
        # touches the world (contype 1 / conaffinity 1 geoms) but not the arm (3 / 2): the hand
        # holds it through the weld, not through finger contacts
        cg.contype, cg.conaffinity = 1, 4
    if isinstance(goal, LidGoal):
        lid = task.object(goal.object)
        g = spec.geom(lid.name)
        rgba = list(g.rgba)
        spec.delete(g)
        body = spec.worldbody.add_body(name=f"{lid.name}_body", pos=[goal.hinge[0], goal.center_y, goal.hinge[1]])
        j = body.add_joint(name=f"{lid.name}_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0],
                           range=[LID_REST, math.pi / 2], damping=0.02)
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        # the hinge runs along the lid's far face (the box's top edge): turning, the lid never
        # cuts into the box, and closed it lies on top of it
        lg = body.add_geom(name=lid.name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(lid.size),
                           pos=[-lid.size[0], 0.0, goal.length / 2], mass=LID_MASS, rgba=rgba)
        lg.contype, lg.conaffinity = 3, 1  # pushed by the arm (contype 3), rests on the box
    return Scene(task, tuple(obstacles), None, model=spec.compile())


class _Follower:
    """The step hook: welds the grasped object to the hand, records what the goal needs."""

    def __init__(self, scene: Scene, plan: Plan):
        self.scene, self.task = scene, scene.task
        m = scene.model
        self.m, self.d = m, scene.data
        self.kin = scene.kin
        self.grasp = self.task.grasp
        self.goal = self.task.goal
        self.hand = "open"
        self.held = False
        self.grasped = False
        self.miss: float | None = None
        self.kf_times = list(plan.keyframe_times)
        self.kf_index = 0
        self.pour: PhysicsVerdict | None = None
        self.max_tilt = 0.0
        self.lid_adr = None
        if self.grasp is not None:
            self.obj = self.task.object(self.grasp.object)
            jid = m.joint(f"{self.obj.name}_free").id
            self.qadr, self.vadr = int(m.jnt_qposadr[jid]), int(m.jnt_dofadr[jid])
            self.bid = m.body(f"{self.obj.name}_body").id
        if isinstance(self.goal, LidGoal):
            jid = m.joint(f"{self.goal.object}_hinge").id
            self.lid_adr = int(m.jnt_qposadr[jid])
        self.started = False

    def tool(self) -> tuple[np.ndarray, np.ndarray]:
        sid = self.kin.site_id
        return self.d.site_xpos[sid].copy(), self.d.site_xmat[sid].reshape(3, 3).copy()

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        q = self.d.qpos[self.qadr:self.qadr + 7]
        return q[:3].copy(), task_check.quat_matrix(q[3:7])

    def __call__(self, t: float, hand: str) -> None:
        d = self.d
        if not self.started:
            self.started = True
            if self.lid_adr is not None:
                d.qpos[self.lid_adr] = LID_REST
                mujoco.mj_forward(self.m, d)
        if self.grasp is not None:
            if hand != self.hand:
                if hand == "closed" and not self.held:
                    p, r = self.tool()
                    c, rot = self.object_pose()
                    dist = float(task_check._distance_outside(self.obj, c[None], rot[None], p[None],
                                                              self.grasp.reach)[0])
                    if dist <= 0.0:
                        self.held = self.grasped = True
                        self.rel_pos = r.T @ (c - p)
                        self.rel_rot = r.T @ rot
                    else:
                        self.miss = dist if self.miss is None else min(self.miss, dist)
                elif hand == "open":
                    self.held = False
            if self.held:
                p, r = self.tool()
                rot = r @ self.rel_rot
                q = np.empty(4)
                mujoco.mju_mat2Quat(q, rot.reshape(-1))
                d.qpos[self.qadr:self.qadr + 3] = p + r @ self.rel_pos
                d.qpos[self.qadr + 3:self.qadr + 7] = q
                d.qvel[self.vadr:self.vadr + 6] = 0.0
        self.hand = hand
        while self.kf_times and t >= self.kf_times[0]:
            self.kf_times.pop(0)
            if self.held and isinstance(self.goal, PourGoal) and self.pour is None:
                c, rot = self.object_pose()
                checker = task_check.PourChecker(self.task, self.goal)
                v = checker.judge(self.obj, c, rot, self.kf_index)
                self.max_tilt = max(self.max_tilt, task_check.tilt_deg(rot))
                if v is not None:
                    self.pour = PhysicsVerdict(v.done, v.reason)
            self.kf_index += 1

    def verdict(self) -> PhysicsVerdict:
        goal = self.goal
        if isinstance(goal, LidGoal):
            angle = math.degrees(float(self.d.qpos[self.lid_adr]))
            if angle >= goal.closed_deg:
                return PhysicsVerdict(True)
            return PhysicsVerdict(False, f"the {goal.object} ended {angle:.0f} deg from upright (closed is "
                                         f"{goal.closed_deg:.0f}+)")
        if not self.grasped:
            where = "" if self.miss is None else f" (it closed {100 * self.miss:.0f} cm from it)"
            return PhysicsVerdict(False, f"the hand never took hold of the {self.obj.name}{where}")
        if isinstance(goal, PourGoal):
            if self.pour is not None:
                return self.pour
            return PhysicsVerdict(False, f"never tipped the {self.obj.name} past its pouring angle "
                                         f"(at most {self.max_tilt:.0f} deg)")
        if isinstance(goal, PlaceGoal):
            if self.held:
                return PhysicsVerdict(False, f"the {self.obj.name} is still in the hand at the end")
            c, rot = self.object_pose()
            # it came to rest: judge where, upright, and on the surface (not fallen off it)
            settled = dataclasses.replace(goal, max_drop=0.01, max_sink=0.01)
            checker = task_check.PlaceChecker(self.task, settled)
            v = checker.judge(self.obj, c, rot, None)
            return PhysicsVerdict(v.done, v.reason.replace("released", "left") if v.reason else "")
        raise ValueError(f"no physics check for goal kind {goal.kind!r}")


def check(plan: Plan, task: TaskSpec | str, obstacles=(), scene: Scene | None = None) -> PhysicsVerdict:
    """Execute a (successful) plan in the physics scene and check the task on the end state."""
    if not plan.success:
        return PhysicsVerdict(False, f"did not plan ({plan.reason})")
    scene = scene or physics_scene(task, obstacles)
    follower = _Follower(scene, plan)
    execute(plan, scene, settle_s=SETTLE_S, step_hook=follower, record_every=1000)
    return follower.verdict()

