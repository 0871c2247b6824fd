"""The teaching model: a task scene from `ckf.scenes` plus what the browser GUI needs.

Added to the task's mjcf root before compiling:
- `teach_handle`: a mocap body welded to the Jaco's last link (`b_6`). The participant drags it
  (double-click it, then Ctrl + right-drag to move, Ctrl + left-drag to rotate) and the compliant
  arm follows: kinesthetic teaching on a screen.
- `teach_ckf_<i>` for i < POOL: mocap bodies, one per c-keyframe slot, each with a nearly
  transparent box geom (alpha 0.01: invisible, but MuJoCo's picking ignores alpha-0 geoms). The
  visible translucent box and the two orientation arrows are drawn as extra geoms by the GUI
  editor's viewer plugin; the viewer resizes its local copy of the pick geom to the box's size.
  Unused slots are parked far below the floor.

The arm bodies get gravity compensation and a fraction of their joint friction, so the arm is
light in the hand and stays where it is left.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from ckf import robot  # sets MUJOCO_GL before dm_control is imported  # noqa: F401

#: Number of c-keyframe slots in the model (more than any skill in the study needs).
POOL = 12
PARK_POS = np.array([0.0, 0.0, -5.0])
PICK_RGBA = (0.2, 0.6, 1.0, 0.01)
HANDLE_RGBA = (1.0, 0.55, 0.0, 0.9)
FRICTION_SCALE = 0.05
HANDLE_BODY = "teach_handle"
WRIST_BODY = f"{robot.ARM_PREFIX}b_6"


@dataclasses.dataclass
class TeachModel:
    """The compiled teaching model and the ids the plugins need."""

    task: str
    model: mujoco.MjModel
    home_qpos: np.ndarray
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    finger_qpos_adr: np.ndarray
    arm_act: np.ndarray
    finger_act: np.ndarray
    tool_site: int
    handle_mocap: int
    handle_body: int
    slot_bodies: np.ndarray  # body id per slot
    slot_mocap: np.ndarray  # mocap id per slot
    slot_geoms: np.ndarray  # pick geom id per slot
    weld: int

    def slot_of_body(self, body: int) -> int:
        hits = np.flatnonzero(self.slot_bodies == body)
        return int(hits[0]) if hits.size else -1

    def tool_pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        pos = data.site_xpos[self.tool_site].copy()
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.site_xmat[self.tool_site])
        return pos, quat


def _compose(task: str):
    from ckf import scenes

    return scenes.compose(task)


def build_teach_model(task: str = "practice") -> TeachModel:
    """Compose the task scene, add the handle and the c-keyframe slots, compile."""
    root = _compose(task)
    wb = root.worldbody
    wb.add("body", name=HANDLE_BODY, mocap=True, pos=[0.4, 0.0, 0.3]).add(
        "geom", name="teach_handle_geom", type="sphere", size=[0.03], rgba=list(HANDLE_RGBA),
        contype=0, conaffinity=0, group=0)
    for i in range(POOL):
        wb.add("body", name=f"teach_ckf_{i}", mocap=True, pos=list(PARK_POS - [0, 0, i * 0.1])).add(
            "geom", name=f"teach_ckf_{i}_pick", type="box", size=[0.01, 0.01, 0.01],
            rgba=list(PICK_RGBA), contype=0, conaffinity=0, group=0)
    root.statistic.center = [0.3, 0.0, 0.15]
    root.statistic.extent = 1.0
    xml = root.to_xml_string()
    assets = root.get_assets()
    spec = mujoco.MjSpec.from_string(xml, assets=assets)
    # the weld is added on the spec: mjcf would need the attached arm's body element
    wrist = None
    for b in spec.bodies:
        if b.name == WRIST_BODY:
            wrist = b
    if wrist is None:
        raise RuntimeError(f"the task scene has no body {WRIST_BODY!r}; is the Jaco in it?")
    eq = spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name1=HANDLE_BODY, name2=WRIST_BODY,
                           objtype=mujoco.mjtObj.mjOBJ_BODY)
    eq.name = "teach_handle_weld"
    eq.solref = [0.02, 1.0]
    # relpose = identity: the handle frame coincides with the wrist frame (not the qpos0 offset)
    eq.data = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0]
    for b in spec.bodies:
        if b.name.startswith(robot.ARM_PREFIX):
            b.gravcomp = 1.0
    for j in spec.joints:
        if j.name.startswith(robot.ARM_PREFIX):
            j.frictionloss = j.frictionloss * FRICTION_SCALE
            j.damping = [max(float(j.damping[0]), 0.5), *list(j.damping[1:])]
    spec.visual.global_.offwidth = 640
    model = spec.compile()
    # put the handle's ball between the fingers (the pinch site), where it is not hidden by the
    # wrist's own geometry and where a person expects to take hold of the hand
    d = mujoco.MjData(model)
    d.qpos[[model.jnt_qposadr[model.joint(n).id] for n in robot.ARM_JOINTS]] = _home(task)
    mujoco.mj_forward(model, d)
    b = model.body(WRIST_BODY).id
    offset = d.xmat[b].reshape(3, 3).T @ (d.site_xpos[model.site(robot.TOOL_SITE).id] - d.xpos[b])
    for g in spec.geoms:
        if g.name == "teach_handle_geom":
            g.pos = offset
    model = spec.compile()
    return _index(task, model)


def _home(task: str) -> np.ndarray:
    from ckf.tasks import get_task
    return np.array(get_task(task).home_qpos, float)


def _index(task: str, model: mujoco.MjModel) -> TeachModel:
    from ckf.tasks import get_task

    def jadr(name):
        return model.jnt_qposadr[model.joint(name).id]

    arm_qpos = np.array([jadr(n) for n in robot.ARM_JOINTS])
    arm_dof = np.array([model.jnt_dofadr[model.joint(n).id] for n in robot.ARM_JOINTS])
    fingers = np.array([jadr(n) for n in robot.FINGER_JOINTS])
    act_joint = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)}
    arm_act = np.array([act_joint.get(model.joint(n).id, -1) for n in robot.ARM_JOINTS])
    finger_act = np.array([act_joint.get(model.joint(n).id, -1) for n in robot.FINGER_JOINTS])
    slots = np.array([model.body(f"teach_ckf_{i}").id for i in range(POOL)])
    handle = model.body(HANDLE_BODY).id
    return TeachModel(
        task=task, model=model, home_qpos=np.array(get_task(task).home_qpos, float),
        arm_qpos_adr=arm_qpos, arm_dof_adr=arm_dof, finger_qpos_adr=fingers,
        arm_act=arm_act, finger_act=finger_act,
        tool_site=model.site(robot.TOOL_SITE).id,
        handle_mocap=int(model.body_mocapid[handle]), handle_body=handle,
        slot_bodies=slots, slot_mocap=np.array([model.body_mocapid[b] for b in slots]),
        slot_geoms=np.array([model.geom(f"teach_ckf_{i}_pick").id for i in range(POOL)]),
        weld=model.equality("teach_handle_weld").id)


def reset_data(tm: TeachModel, data: mujoco.MjData, qpos=None, hand: str = "open") -> None:
    """Home pose (or `qpos`), hand state, handle on the wrist, slots parked."""
    mujoco.mj_resetData(tm.model, data)
    data.qpos[tm.arm_qpos_adr] = tm.home_qpos if qpos is None else qpos
    data.qpos[tm.finger_qpos_adr] = robot.HAND_QPOS[hand]
    for i, m in enumerate(tm.slot_mocap):
        data.mocap_pos[m] = PARK_POS - [0, 0, i * 0.1]
    mujoco.mj_forward(tm.model, data)
    snap_handle(tm, data)
    hold(tm, data, hand)


def snap_handle(tm: TeachModel, data: mujoco.MjData) -> None:
    """Put the handle where the wrist is (so the weld exerts no force)."""
    b = tm.model.body(WRIST_BODY).id
    data.mocap_pos[tm.handle_mocap] = data.xpos[b]
    data.mocap_quat[tm.handle_mocap] = data.xquat[b]


def hold(tm: TeachModel, data: mujoco.MjData, hand: str) -> None:
    """Actuator targets: arm where it is, fingers at the hand state."""
    for a, adr in zip(tm.arm_act, tm.arm_qpos_adr):
        if a >= 0:
            data.ctrl[a] = data.qpos[adr]
    for a in tm.finger_act:
        if a >= 0:
            data.ctrl[a] = robot.HAND_QPOS[hand]
