"""The task's physical world: the Jaco and the task's objects as MuJoCo bodies (issue 21).

One world model serves the teaching page, the preview, the simulated teachers and the measure.
`World(task, obstacles)` compiles the environment's scene (`ckf.scenes`) with the manipulated
objects made physical by the task's goal module (`ckf.goals`):

- the cup is a free body standing on the table. It is *held* only through a weld equality
  constraint between the hand and the cup that MuJoCo's solver enforces, and that is switched on
  only when the hand is closed and at least two fingers touch the cup; it is switched off when
  the hand opens, or when the cup is forced out of the hand (the weld stretched past
  `SLIP_DISTANCE` / `SLIP_ANGLE_DEG`: knocked against the scene, pushed into a solid). The cup
  collides with everything, the arm included, in the hand or not; its pose is never written.
- the pour cup is hollow and holds `N_BALLS` small spheres (real free bodies) that pour out
  when it tips; the bowl is hollow too, so that what lands in it stays there.
- the lid is a slab on a hinge along the box's near top edge; any part of the arm pushes it.

Use (the teaching page, a preview, the measure):

    w = World("platter", env.obstacles)
    w.reset(qpos=task.home_qpos, hand="open")   # arm pose, fingers, objects at their start
    w.move_arm(q, "closed", 1 / 30)             # drive the arm towards q for 1/30 s of physics
    w.poses()      # {"cup": {"pos": [x, y, z], "quat": [w, x, y, z]}, "ball_00": {...}, ...}
    w.held         # True while the weld holds the cup
    run = execute(plan, w)                      # a Plan executed; see Run
    run.outcome.done, run.outcome.reason        # "Only 4 of 24 balls reached the bowl"
    run.timeline.poses_at(i)                    # the objects at frame i (30 frames a second)

Poses are those of each object's centre as `ckf.tasks.SceneObject` places it (the lid: the
slab's centre), so a viewer draws the task's own shapes at them. Quaternions are w-x-y-z.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Sequence

from ckf import robot  # sets MUJOCO_GL before dm_control is imported  # noqa: I001
from ckf.scenes import scene_spec
from ckf.tasks import SceneObject, TaskSpec, get_task

import mujoco
import numpy as np

#: One control tick: the controller (and the grasp, the recorder) runs at 100 Hz; physics
#: steps TIMESTEP in between, in C (`mj_step(..., nstep)`).
CONTROL_DT = 0.01
#: The world's physics step (the planning scenes keep the Jaco's 2 ms): 5 mm balls falling at
#: 1.5 m/s move 6 mm a step, less than their diameter; the weld's and contacts' time constants
#: (10, 20 ms) stay above two steps, as MuJoCo's soft constraints need.
TIMESTEP = 0.005
#: Frames of a Run's timeline per second (the page animates and the log records at this rate).
FRAME_RATE = 30.0
#: The held cup slips out of the hand when the weld is stretched this far (m, degrees).
SLIP_DISTANCE = 0.015
SLIP_ANGLE_DEG = 12.0
#: Fingers that must touch the cup, with the hand closed, for the grasp to take hold; one
#: finger suffices when the pinch point (between the finger tips) is inside the cup's body
#: (within `Grasp.reach` of it, where the cup is now): the hand closed around it.
GRASP_FINGERS = 2
#: After the plan, the world runs on until every object is at rest (speeds below these), at
#: most SETTLE_MAX_S seconds; REST_S of rest in a row counts as at rest.
REST_LINEAR = 0.01
REST_ANGULAR = 0.2
REST_S = 0.1
SETTLE_MAX_S = 2.0
#: The arm is blocked (something stops it: the held cup pressed on a solid, an object in its
#: way) when its tool point is this far (m) from where the plan has it: a real arm's
#: controller would stop there; the execution fails (ckf.world.execute).
BLOCKED_DISTANCE = 0.03
#: Finger bodies of the Jaco hand (the grasp test's contacts).
FINGER_BODIES = tuple(f"{robot.HAND_PREFIX}{n}_{i}" for i in (1, 2, 3) for n in ("b_finger", "b_finger_tip"))
HAND_BODY = f"{robot.HAND_PREFIX}hand"


def _quat(mat: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, float).reshape(-1))
    return q


class World:
    """The physical world of one task in one environment (see the module docstring).

    Attributes for callers: `task` (TaskSpec), `obstacles`, `model` / `data` (MuJoCo),
    `kin` (`ckf.robot.Kinematics` on this model), `objects` (names reported by `poses()`, in
    order), `goal` (the task's goal module instance, `ckf.goals`).
    """

    def __init__(self, task: TaskSpec | str, obstacles: Iterable[SceneObject] = ()):
        from ckf import goals

        self.task = get_task(task)
        self.obstacles = tuple(obstacles)
        self.goal = goals.goal_for(self.task)
        spec = scene_spec(self.task, self.obstacles)
        self.goal.add_physics(spec, self.task)
        spec.option.timestep = TIMESTEP
        # ~200 dofs with the pour's contents: a sparse constraint Jacobian is ~2x cheaper a step
        spec.option.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
        # islands at rest sleep (the cup and its contents before the grasp, balls in the bowl):
        # MuJoCo wakes them on contact; ~1/3 less CPU for a pour
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.kin = robot.Kinematics(self.model, self.data)
        self.dt = float(m.opt.timestep)
        self.substeps = max(1, int(round(CONTROL_DT / self.dt)))
        self._arm_act = np.array([m.actuator(n).id for n in robot.ARM_JOINTS])
        self._finger_act = np.array([m.actuator(n).id for n in robot.FINGER_JOINTS])
        self._lo, self._hi = m.actuator_ctrlrange[self._arm_act].T.copy()
        self._flo, self._fhi = m.actuator_ctrlrange[self._finger_act].T.copy()
        # objects reported: a site at each object's centre (added by the goal module)
        self.objects: tuple[str, ...] = tuple(self.goal.object_sites(self.task))
        self._sites = np.array([m.site(f"{n}_center").id for n in self.objects], dtype=int)
        # free bodies and hinges whose rest ends a settle
        self._free_dofs = np.array([m.jnt_dofadr[j] + k for j in range(m.njnt)
                                    if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE for k in range(6)], dtype=int)
        self._object_hinges = np.array([m.jnt_dofadr[j] for j in range(m.njnt)
                                        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
                                        and not m.joint(j).name.startswith(robot.ARM_PREFIX)], dtype=int)
        # the grasp: the weld between hand and cup, the cup's and the fingers' geoms
        self.grasp = self.task.grasp
        self._weld = None
        if self.grasp is not None:
            name = self.grasp.object
            self._weld = m.equality(f"{name}_grasp").id
            self._hand_body = m.body(HAND_BODY).id
            self._cup_body = m.body(name).id
            self._cup_geoms = np.flatnonzero(m.geom_bodyid == self._cup_body)
            self._is_cup_geom = m.geom_bodyid == self._cup_body
            self._qbuf = np.empty(4)
            finger_ids = [m.body(b).id for b in FINGER_BODIES]
            self._finger_of_geom = np.full(m.ngeom, -1, dtype=int)
            for k, b in enumerate(finger_ids):
                self._finger_of_geom[m.geom_bodyid == b] = k // 2
        self._views()
        self._q_ref = np.zeros(6)
        self._ref_kin = None
        self.hand = "open"
        self.held = False
        self._armed = False
        self.time = 0.0
        self._initial = self.goal.initial_state(self)
        self.reset()

    # -- state ----------------------------------------------------------------------------------
    def reset(self, qpos: Sequence[float] | None = None, hand: str = "open") -> None:
        """Objects at their start (contents settled in the cup), the arm at `qpos` (default the
        task's home pose) at rest, fingers as `hand` says, nothing held, time 0."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if self._initial is not None:
            d.qpos[:] = self._initial
        q = np.asarray(self.task.home_qpos if qpos is None else qpos, float)
        self.kin.set_qpos(q)
        self.kin.set_hand(hand)
        self._q_ref = q.copy()
        self.hand = hand
        self._armed = hand == "closed"
        self._set_weld(False)
        self.time = 0.0
        self.goal.reset(self)
        mujoco.mj_forward(m, d)

    def set_arm(self, qpos: Sequence[float], hand: str | None = None) -> None:
        """Put the arm at joint angles `qpos` at once (a teleport of the arm only, for a pose the
        page sets without motion); the objects stay where they are. Prefer `move_arm`, which
        moves the arm through the physics so that it pushes what it meets."""
        q = np.asarray(qpos, float)
        self.kin.set_qpos(q)
        self.data.qvel[self.kin.dof_adr] = 0.0
        self._q_ref = q.copy()
        if hand is not None:
            self.set_hand(hand)
        mujoco.mj_forward(self.model, self.data)

    def set_hand(self, hand: str) -> None:
        """The hand's commanded state ("open" / "closed"); the fingers move there by their
        actuators while the world steps. Opening releases a held cup at once."""
        if hand not in robot.HAND_QPOS:
            raise ValueError(f"hand state {hand!r} is not one of {tuple(robot.HAND_QPOS)}")
        if hand == "open" and self.held:
            self._set_weld(False)
        if hand != self.hand:
            # a grasp takes hold only while the fingers close: after a slip the hand must
            # open and close again to pick the cup up
            self._armed = hand == "closed"
        self.hand = hand

    @property
    def arm_qpos(self) -> np.ndarray:
        """The arm's six joint angles now."""
        return self.data.qpos[self.kin.qpos_adr].copy()

    @property
    def finger_qpos(self) -> np.ndarray:
        """The three finger joints' angles now (rad)."""
        return self.data.qpos[self.kin.finger_adr].copy()

    # -- stepping -------------------------------------------------------------------------------
    def _views(self) -> None:
        """Views into MjData's arrays and scratch buffers for the per-tick arithmetic: a control
        tick runs in Python (~100 per simulated second), so it avoids index arrays and
        temporaries (the same arithmetic, in the same order, as the plain expressions)."""
        m, d, kin = self.model, self.data, self.kin

        def part(arr, adr):
            a = int(adr[0])
            contiguous = list(adr) == list(range(a, a + len(adr)))
            return arr[a:a + len(adr)] if contiguous else None

        self._v_qarm = part(d.qpos, kin.qpos_adr)
        self._v_qfing = part(d.qpos, kin.finger_adr)
        self._v_ctrl_arm = part(d.ctrl, self._arm_act)
        self._v_ctrl_fing = part(d.ctrl, self._finger_act)
        self._v_applied = part(d.qfrc_applied, kin.dof_adr)
        self._v_bias = part(d.qfrc_bias, kin.dof_adr)
        self._fast = all(v is not None for v in (self._v_qarm, self._v_qfing, self._v_ctrl_arm, self._v_ctrl_fing,
                                                 self._v_applied, self._v_bias))
        self._buf6 = np.empty(6)
        self._buf3 = np.empty(3)
        self._zero6 = np.zeros(6)
        if self.grasp is not None:
            self._v_hand_xmat = d.xmat[self._hand_body]
            self._v_hand_xquat = d.xquat[self._hand_body]
            self._v_hand_xpos = d.xpos[self._hand_body]
            self._v_cup_xquat = d.xquat[self._cup_body]
            self._v_cup_xpos = d.xpos[self._cup_body]
            if self._weld is not None:
                self._v_eq_pos = m.eq_data[self._weld, 3:6]
                self._v_eq_quat = m.eq_data[self._weld, 6:10]
            self._want_p = np.empty(3)

    def tick(self, q_ref: Sequence[float], v_ref: Sequence[float] | None = None) -> None:
        """One control tick (CONTROL_DT): the arm's velocity actuators track `q_ref` (plus the
        feed-forward velocity `v_ref`), gravity compensated; the fingers go to the hand state;
        physics steps; then the grasp is updated (take hold on finger contact, slip when the
        weld is stretched)."""
        m, d, kin = self.model, self.data, self.kin
        q_ref = np.asarray(q_ref, float)
        v = self._zero6 if v_ref is None else np.asarray(v_ref, float)
        target = robot.HAND_QPOS[self.hand]
        if self._fast:
            # ctrl = clip(v + 20 (q_ref - q)), fingers clip(5 (target - q)), gravity compensated
            b = self._buf6
            np.subtract(q_ref, self._v_qarm, out=b)
            np.multiply(20.0, b, out=b)
            np.add(v, b, out=b)
            np.maximum(b, self._lo, out=b)
            np.minimum(b, self._hi, out=self._v_ctrl_arm)
            np.copyto(self._v_applied, self._v_bias)
            f = self._buf3
            np.subtract(target, self._v_qfing, out=f)
            np.multiply(5.0, f, out=f)
            np.maximum(f, self._flo, out=f)
            np.minimum(f, self._fhi, out=self._v_ctrl_fing)
        else:
            q = d.qpos[kin.qpos_adr]
            # (np.minimum/maximum: np.clip's wrappers cost more than the arithmetic here)
            d.ctrl[self._arm_act] = np.minimum(np.maximum(v + 20.0 * (q_ref - q), self._lo), self._hi)
            d.qfrc_applied[kin.dof_adr] = d.qfrc_bias[kin.dof_adr]
            d.ctrl[self._finger_act] = np.minimum(np.maximum(5.0 * (target - d.qpos[kin.finger_adr]), self._flo),
                                                  self._fhi)
        mujoco.mj_step(m, d, nstep=self.substeps)
        self.time += self.substeps * self.dt
        self._q_ref = q_ref
        if self.grasp is not None:
            self._update_grasp()

    def move_arm(self, qpos: Sequence[float], hand: str | None = None, seconds: float = CONTROL_DT) -> dict:
        """Drive the arm from where it is commanded now to joint angles `qpos` over `seconds`
        of physics (the teaching page calls this once a frame with the IK's answer), with the
        hand commanded to `hand` (unchanged if None). Returns `poses()` at the end."""
        if hand is not None:
            self.set_hand(hand)
        n = max(1, int(round(seconds / CONTROL_DT)))
        start = self._q_ref.copy()
        goal = np.asarray(qpos, float)
        v = (goal - start) / (n * CONTROL_DT)
        for i in range(1, n + 1):
            self.tick(start + (goal - start) * (i / n), v)
        return self.poses()

    def settle(self, max_s: float = SETTLE_MAX_S) -> bool:
        """Hold the arm where it is and run until every object is at rest (or `max_s`);
        True if it came to rest."""
        rest, t = 0.0, 0.0
        while t < max_s:
            self.tick(self._q_ref)
            t += CONTROL_DT
            rest = rest + CONTROL_DT if self.at_rest() else 0.0
            if rest >= REST_S:
                return True
        return False

    def at_rest(self) -> bool:
        """Every free object slower than REST_LINEAR (m/s) / REST_ANGULAR (rad/s), every object
        hinge slower than REST_ANGULAR."""
        v = self.data.qvel
        if len(self._free_dofs):
            f = v[self._free_dofs].reshape(-1, 6)
            if np.abs(f[:, :3]).max() > REST_LINEAR or np.abs(f[:, 3:]).max() > REST_ANGULAR:
                return False
        if len(self._object_hinges) and np.abs(v[self._object_hinges]).max() > REST_ANGULAR:
            return False
        return True

    # -- the grasp ------------------------------------------------------------------------------
    def _set_weld(self, on: bool) -> None:
        if self._weld is None:
            return
        d, m = self.data, self.model
        if on:
            # the weld holds the cup where it is in the hand now: relpose = cup in hand frame
            p1, r1 = d.xpos[self._hand_body], d.xmat[self._hand_body].reshape(3, 3)
            p2, r2 = d.xpos[self._cup_body], d.xmat[self._cup_body].reshape(3, 3)
            rel = r1.T @ (p2 - p1)
            m.eq_data[self._weld, 0:3] = 0.0
            m.eq_data[self._weld, 3:6] = rel
            m.eq_data[self._weld, 6:10] = _quat(r1.T @ r2)
            m.eq_data[self._weld, 10] = 1.0
        d.eq_active[self._weld] = 1 if on else 0
        self.held = bool(on)

    def fingers_touching(self) -> int:
        """How many of the hand's three fingers touch the cup now."""
        d = self.data
        if d.ncon == 0:
            return 0
        g = d.contact.geom[: d.ncon]
        cup = self._is_cup_geom[g]
        f = self._finger_of_geom[g]
        touching = (cup[:, 0] & (f[:, 1] >= 0)) | (cup[:, 1] & (f[:, 0] >= 0))
        if not touching.any():
            return 0
        which = np.where(cup[:, 0], f[:, 1], f[:, 0])[touching]
        return int(len(np.unique(which)))

    def weld_stretch(self) -> tuple[float, float]:
        """How far (m, degrees) the held cup is from where the weld holds it."""
        want_p = self._want_p
        mujoco.mju_mulMatVec3(want_p, self._v_hand_xmat, self._v_eq_pos)
        want_q = self._qbuf
        mujoco.mju_mulQuat(want_q, self._v_hand_xquat, self._v_eq_quat)
        c = abs(float(want_q @ self._v_cup_xquat))
        e = self._buf3
        np.subtract(self._v_cup_xpos, self._v_hand_xpos, out=e)
        np.subtract(e, want_p, out=e)
        dist = math.sqrt(float(e @ e))
        return dist, math.degrees(2.0 * math.acos(min(1.0, c)))

    def _update_grasp(self) -> None:
        if self.held:
            dist, ang = self.weld_stretch()
            if dist > SLIP_DISTANCE or ang > SLIP_ANGLE_DEG:
                self._armed = False
                self._set_weld(False)
                self.goal.on_slip(self)
        elif self.hand == "closed" and self._armed:
            n = self.fingers_touching()
            if n >= GRASP_FINGERS or (n >= 1 and self.pinch_in_cup()):
                self._armed = False
                self._set_weld(True)
                self.goal.on_grasp(self)

    def pinch_in_cup(self) -> bool:
        """Whether the tool point lies within `Grasp.reach` of the cup's body where it is now."""
        from ckf import task_check

        d = self.data
        obj = self.task.object(self.grasp.object)
        c, rot = d.xpos[self._cup_body], d.xmat[self._cup_body].reshape(3, 3)
        p = d.site_xpos[self.kin.site_id]
        return float(task_check._distance_outside(obj, c[None], rot[None], p[None], self.grasp.reach)[0]) <= 0.0

    def planned_tool_path(self, qpos: np.ndarray) -> np.ndarray:
        """The tool point (m, 3) at each of the joint configurations `qpos` (m, 6), by forward
        kinematics on a second MjData (this world's state is not touched)."""
        if self._ref_kin is None:
            self._ref_kin = robot.Kinematics(self.model, mujoco.MjData(self.model))
        return np.array([self._ref_kin.fk(q)[0] for q in np.asarray(qpos, float)]).reshape(-1, 3)

    def blocker_words(self) -> str:
        """What the arm and the held cup touch now, in words ("the platter", "an obstacle")."""
        from ckf.goals.cup import HeldCup

        m, d = self.model, self.data
        arm = {b for b in range(m.nbody) if m.body(b).name.startswith(robot.ARM_PREFIX)}
        if self.grasp is not None:
            arm.add(self._cup_body)
        names = []
        for a, b in d.contact.geom[: d.ncon]:
            ba, bb = m.geom_bodyid[a], m.geom_bodyid[b]
            if (ba in arm) == (bb in arm):
                continue
            other = b if ba in arm else a
            if self.grasp is not None and self.held and m.geom_bodyid[other] == self._cup_body:
                continue
            w = HeldCup._geom_words(self, int(other))
            if w.startswith("ball_"):
                continue
            if w not in names:
                names.append(w)
        if not names:
            return "something in its way"
        held = f"the {self.grasp.object} in the hand pressed on " if self.held else ""
        return held + " and ".join(names[:2])

    # -- what a viewer needs -----------------------------------------------------------------------
    def poses(self) -> dict[str, dict[str, list[float]]]:
        """Each object's centre: {"<name>": {"pos": [x, y, z], "quat": [w, x, y, z]}}."""
        d = self.data
        out = {}
        for name, s in zip(self.objects, self._sites):
            out[name] = {"pos": [float(x) for x in d.site_xpos[s]],
                         "quat": [float(x) for x in _quat(d.site_xmat[s])]}
        return out

    def pose_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """poses() as arrays: positions (n, 3) and w-x-y-z quaternions (n, 4), in `objects` order."""
        d = self.data
        pos = d.site_xpos[self._sites].copy()
        quat = np.array([_quat(d.site_xmat[s]) for s in self._sites]).reshape(-1, 4)
        return pos, quat


# -- executing a plan -------------------------------------------------------------------------------
@dataclasses.dataclass
class Timeline:
    """What happened, FRAME_RATE frames a second: time (s), the arm's joints (F, 6), the
    fingers' joints (F, 3), the commanded hand state, the objects' centre positions (F, n, 3)
    and w-x-y-z quaternions (F, n, 4) in `objects` order."""

    objects: tuple[str, ...]
    times: np.ndarray
    arm_qpos: np.ndarray
    finger_qpos: np.ndarray
    hand: list[str]
    obj_pos: np.ndarray
    obj_quat: np.ndarray

    def __len__(self) -> int:
        return len(self.times)

    def poses_at(self, i: int) -> dict[str, dict[str, list[float]]]:
        """Frame i's objects as World.poses() gives them."""
        return {n: {"pos": [float(x) for x in self.obj_pos[i, k]], "quat": [float(x) for x in self.obj_quat[i, k]]}
                for k, n in enumerate(self.objects)}


@dataclasses.dataclass(frozen=True)
class Event:
    """Something the world did: `kind` ("grasped", "released", "slipped", "knocked", ...), at
    time `t`, during c-keyframe `keyframe` (0-based: the one the arm was moving to or at),
    and in words."""

    kind: str
    t: float
    keyframe: int | None
    words: str


@dataclasses.dataclass(frozen=True)
class Outcome:
    """The task judged on the executed world: `done`, why not in words (`reason`, "" when
    done), the c-keyframe it failed at (0-based, None if none in particular), what happened
    as words a participant reads (`summary`: "The cup was carried to the platter and stands
    on it."), the events, and measurements (`details`, e.g. {"in_bowl": 27, "balls": 30})."""

    done: bool
    reason: str = ""
    keyframe: int | None = None
    summary: str = ""
    events: tuple[Event, ...] = ()
    details: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class Run:
    """One executed plan: the timeline (for the page and the log) and the outcome."""

    timeline: Timeline
    outcome: Outcome
    duration_s: float
    settled: bool


def execute(plan, world: World, *, record: bool = True, settle_max_s: float = SETTLE_MAX_S) -> Run:
    """Execute a Plan (`ckf.planning.Plan`) in `world` from its start and judge the task.

    The world is reset to the plan's start pose; the arm's actuators track the planned joint
    path (100 Hz control, physics in between), hand events switch the fingers when the plan
    says; the grasp, slips and the objects are the physics'. After the plan the world runs on
    until every object is at rest (at most `settle_max_s`). The task's goal module follows
    the whole motion (every control tick) and judges the end state: `Run.outcome`.
    A plan that did not plan (success False) is executed as far as it goes: the outcome says
    it did not plan. `record=False` skips the timeline (the measure does not need it).
    """
    start = plan.qpos[0] if len(plan.qpos) else world.task.home_qpos
    world.reset(start, "open")
    goal = world.goal
    goal.begin(world, plan)
    times = np.asarray(plan.times, float)
    qpos = np.asarray(plan.qpos, float)
    events = list(plan.hand_events)
    kf_times = list(plan.keyframe_times)
    n_ticks = int(math.ceil((float(times[-1]) if len(times) else 0.0) / CONTROL_DT)) if len(times) > 1 else 0
    every = max(1, int(round(1.0 / (FRAME_RATE * CONTROL_DT))))
    frames: list[tuple] = []

    def snap(t: float) -> None:
        pos, quat = world.pose_arrays()
        frames.append((t, world.arm_qpos, world.finger_qpos, world.hand, pos, quat))

    if record:
        snap(0.0)
    # the references at every tick, at once: joints at tick ends, tool points there
    tick_t = (np.arange(n_ticks + 1) * CONTROL_DT) if n_ticks else np.zeros(1)
    q_at = np.stack([np.interp(tick_t, times, qpos[:, j]) for j in range(qpos.shape[1])], 1) if n_ticks else None
    v_at = np.diff(q_at, axis=0) / CONTROL_DT if n_ticks else None
    path = world.planned_tool_path(qpos) if n_ticks else None
    tool_at = np.stack([np.interp(tick_t, times, path[:, j]) for j in range(3)], 1) if n_ticks else None
    blocked: Event | None = None
    site = world.kin.site_id
    ends = _keyframe_ends(plan)
    kf_at = np.minimum(np.searchsorted(ends, tick_t, side="left"), len(ends) - 1).tolist() if len(ends) else None
    tool_now = world.data.site_xpos[site]  # (a view: the tool point after each tick)
    e = np.empty(3)
    for k in range(n_ticks):
        t = k * CONTROL_DT
        while events and events[0][0] <= t + 1e-9:
            world.set_hand(events.pop(0)[1])
        goal.keyframe = kf_at[k] if kf_at is not None else None
        world.tick(q_at[k + 1], v_at[k])
        goal.observe(world)
        if blocked is None:
            np.subtract(tool_now, tool_at[k + 1], out=e)
            off = math.sqrt(float(e @ e))
            if off > BLOCKED_DISTANCE:
                k_ = goal.keyframe
                blocked = Event("blocked", world.time, k_,
                                f"The arm was blocked{'' if k_ is None else f' on its way to keyframe {k_ + 1}'}: "
                                f"its hand was held {100 * off:.0f} cm off its path by "
                                f"{world.blocker_words()}.")
        if record and (k + 1) % every == 0:
            snap(world.time)
        if blocked is not None:
            break  # the controller stops: the arm holds where it is, the world settles
    end_q = qpos[-1] if len(qpos) else world.arm_qpos
    if blocked is None:
        while events:
            world.set_hand(events.pop(0)[1])
        goal.keyframe = len(kf_times) - 1 if kf_times else None
    else:
        end_q = world.arm_qpos
        if not record:
            settle_max_s = 0.0  # the verdict is the block; the measure need not watch the rest
    rest, t = 0.0, 0.0
    settled = False
    k = 0
    while t < settle_max_s:
        world.tick(end_q)
        goal.observe(world)
        t += CONTROL_DT
        k += 1
        if record and k % every == 0:
            snap(world.time)
        rest = rest + CONTROL_DT if world.at_rest() else 0.0
        if rest >= REST_S:
            settled = True
            break
    if record and (not frames or frames[-1][0] < world.time):
        snap(world.time)
    outcome = goal.judge(world, plan, settled)
    if blocked is not None:
        events = tuple(sorted(outcome.events + (blocked,), key=lambda e: e.t))
        # the first thing that went wrong: a real arm's controller stops there
        outcome = Outcome(False, blocked.words, blocked.keyframe, blocked.words, events,
                          {**outcome.details, "then": outcome.reason})
    if frames:
        ts, aq, fq, hs, ps, qs = zip(*frames)
        tl = Timeline(world.objects, np.array(ts), np.array(aq), np.array(fq), list(hs), np.array(ps), np.array(qs))
    else:
        n = len(world.objects)
        tl = Timeline(world.objects, np.zeros(0), np.zeros((0, 6)), np.zeros((0, 3)), [], np.zeros((0, n, 3)),
                      np.zeros((0, n, 4)))
    return Run(tl, outcome, world.time, settled)


def _keyframe_ends(plan) -> np.ndarray:
    """When each c-keyframe's part of the plan ends: its arrival, plus its hand action."""
    from ckf.planning import HAND_ACTION_S

    ends = np.asarray(plan.keyframe_times, float).copy()
    for t, _ in plan.hand_events:
        i = int(np.argmin(np.abs(ends - t))) if len(ends) else -1
        if i >= 0 and abs(ends[i] - t) < 1e-9:
            ends[i] += HAND_ACTION_S
    return ends


_WORLDS: dict[tuple, World] = {}


def world_for(task: TaskSpec | str, obstacles: Iterable[SceneObject] = ()) -> World:
    """A World for (task, obstacles), built once per process (a few ms to ~0.1 s) and reused
    (32 kept). `execute` resets it, so reuse is safe between executions, not across threads."""
    task = get_task(task)
    obstacles = tuple(obstacles)
    key = (task.name, tuple(o.to_dict().__repr__() for o in obstacles))
    w = _WORLDS.get(key)
    if w is None:
        if len(_WORLDS) >= 32:
            _WORLDS.pop(next(iter(_WORLDS)))
        w = _WORLDS[key] = World(task, obstacles)
    return w
