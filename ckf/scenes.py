"""Task scenes composed with dm_control.mjcf: floor, table, the Jaco, task objects, obstacles.

`build_scene(task, obstacles=())` returns a `Scene` holding the mjcf root (for the browser GUI
and the replay: `scene.to_xml()` / `scene.mjcf_root`), the compiled `MjModel`, one `MjData`
reused for every query, and a `Kinematics` helper for the arm. Obstacles are `SceneObject`s.

Building is cached per process: the task's scene without obstacles is composed with
dm_control.mjcf once (~0.15 s: the Jaco's XML is parsed into mjcf objects) and kept as an
`mujoco.MjSpec`; a scene with obstacles copies that spec, adds the obstacle geoms to its
`obstacles` body and compiles (~8 ms). The compiled model is the same as compiling the composed
mjcf XML (tested field by field). `Scene.mjcf_root` is composed on first access.
"""

from __future__ import annotations

import threading
from typing import Iterable

from ckf import robot  # sets MUJOCO_GL before dm_control is imported  # noqa: I001
from ckf.tasks import (TABLE_HEIGHT, TABLE_THICKNESS, TABLE_X, TABLE_Y, SceneObject, TaskSpec,
                       get_task)

import mujoco
import numpy as np

OBSTACLE_RGBA = (0.75, 0.2, 0.6, 0.8)


def _add_object(body, obj: SceneObject, prefix: str = ""):
    kw = dict(name=prefix + obj.name, type=obj.kind, size=list(obj.size), pos=list(obj.pos),
              quat=list(obj.quat), rgba=list(obj.rgba))
    if not obj.collides:
        kw.update(contype=0, conaffinity=0)
    else:
        kw.update(contype=1, conaffinity=1)
    return body.add("geom", **kw)


def compose(task: TaskSpec | str, obstacles: Iterable[SceneObject] = ()):
    """The scene's mjcf RootElement (not compiled)."""
    from dm_control import mjcf

    task = get_task(task)
    root = mjcf.RootElement(model=f"ckf_{task.name}")
    root.compiler.angle = "radian"
    root.visual.headlight.ambient = [0.4, 0.4, 0.4]
    root.asset.add("texture", name="grid", type="2d", builtin="checker", width=256, height=256,
                   rgb1=[0.3, 0.32, 0.35], rgb2=[0.25, 0.27, 0.3])
    root.asset.add("material", name="grid", texture="grid", texrepeat=[8, 8], reflectance=0.1)
    root.worldbody.add("light", name="top", pos=[0.3, 0, 2.0], dir=[0, 0, -1], directional=True)
    root.worldbody.add("geom", name="floor", type="plane", size=[3, 3, 0.1], pos=[0, 0, -TABLE_HEIGHT],
                       material="grid", contype=1, conaffinity=1)
    cx, cy = (TABLE_X[0] + TABLE_X[1]) / 2, (TABLE_Y[0] + TABLE_Y[1]) / 2
    hx, hy = (TABLE_X[1] - TABLE_X[0]) / 2, (TABLE_Y[1] - TABLE_Y[0]) / 2
    root.worldbody.add("geom", name="table", type="box", size=[hx, hy, TABLE_THICKNESS / 2],
                       pos=[cx, cy, -TABLE_THICKNESS / 2], rgba=[0.55, 0.42, 0.3, 1],
                       contype=1, conaffinity=1)
    leg_h = (TABLE_HEIGHT - TABLE_THICKNESS) / 2
    for i, (x, y) in enumerate([(TABLE_X[0] + 0.05, TABLE_Y[0] + 0.05), (TABLE_X[0] + 0.05, TABLE_Y[1] - 0.05),
                                (TABLE_X[1] - 0.05, TABLE_Y[0] + 0.05), (TABLE_X[1] - 0.05, TABLE_Y[1] - 0.05)]):
        root.worldbody.add("geom", name=f"table_leg_{i}", type="box", size=[0.03, 0.03, leg_h],
                           pos=[x, y, -TABLE_THICKNESS - leg_h], rgba=[0.45, 0.34, 0.24, 1],
                           contype=0, conaffinity=0)
    objects = root.worldbody.add("body", name="objects")
    for obj in task.objects:
        _add_object(objects, obj)
    obs = root.worldbody.add("body", name="obstacles")
    for i, obj in enumerate(obstacles):
        _add_object(obs, obj, prefix="obstacle_")
    # the base stands 1 mm above the table so that it does not touch it
    robot.add_jaco(root, pos=(0.0, 0.0, 0.001))
    root.worldbody.add("camera", name="overview", pos=[1.6, -1.2, 1.0], xyaxes=[0.6, 0.8, 0, -0.35, 0.26, 0.9])
    return root


class Scene:
    """A compiled task scene with one reused MjData and the arm's kinematics."""

    def __init__(self, task: TaskSpec, obstacles: tuple[SceneObject, ...], mjcf_root=None,
                 model: mujoco.MjModel | None = None):
        self.task = task
        self.obstacles = tuple(obstacles)
        self._mjcf_root = mjcf_root
        if model is None:
            root = self.mjcf_root
            model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
        self.model = model
        self.data = mujoco.MjData(self.model)
        self.kin = robot.Kinematics(self.model, self.data)
        self.arm_joint_names = robot.ARM_JOINTS
        self.arm_qpos_adr = self.kin.qpos_adr
        self.arm_dof_adr = self.kin.dof_adr
        self.home_qpos = np.array(task.home_qpos, dtype=float)
        self.reset()

    @property
    def mjcf_root(self):
        """The scene's dm_control mjcf RootElement (composed on first access)."""
        if self._mjcf_root is None:
            self._mjcf_root = compose(self.task, self.obstacles)
        return self._mjcf_root

    @mjcf_root.setter
    def mjcf_root(self, root) -> None:
        """(setter) Replace the composed dm_control mjcf root."""
        self._mjcf_root = root

    def reset(self, qpos=None, hand: str = "open") -> None:
        """Reset the data, put the arm at `qpos` (default the task's home pose) with the hand `hand` (mj_forward run)."""
        mujoco.mj_resetData(self.model, self.data)
        self.kin.set_qpos(self.home_qpos if qpos is None else np.asarray(qpos, float))
        self.kin.set_hand(hand)
        mujoco.mj_forward(self.model, self.data)

    def tool_pose(self, qpos) -> tuple[np.ndarray, np.ndarray]:
        """Tool (pinch site) position and w-x-y-z orientation for arm joint angles qpos."""
        return self.kin.fk(np.asarray(qpos, float))

    def in_collision(self, qpos, hand: str | None = None) -> bool:
        """Whether the arm at joint angles `qpos` touches anything (with the hand set to `hand` first, if given)."""
        if hand is not None:
            self.kin.set_hand(hand)
        return self.kin.in_collision(np.asarray(qpos, float))

    def to_xml(self) -> str:
        """The scene's MJCF (composed by dm_control) as XML text."""
        return self.mjcf_root.to_xml_string()

    def assets(self) -> dict:
        """The MJCF's asset files (meshes) by name, as dm_control gives them with to_xml."""
        return self.mjcf_root.get_assets()

    def __repr__(self) -> str:
        return f"Scene(task={self.task.name!r}, obstacles={len(self.obstacles)})"


_BASE_SPECS: dict[TaskSpec, mujoco.MjSpec] = {}
_BASE_LOCK = threading.Lock()


def _base_spec(task: TaskSpec) -> mujoco.MjSpec:
    """The task's scene without obstacles as an MjSpec, composed once per process."""
    with _BASE_LOCK:
        spec = _BASE_SPECS.get(task)
        if spec is None:
            root = compose(task, ())
            spec = mujoco.MjSpec.from_string(root.to_xml_string(), assets=root.get_assets())
            _BASE_SPECS[task] = spec
        return spec


def _add_object_spec(body, obj: SceneObject, prefix: str = "") -> None:
    """`_add_object` for an MjSpec body (same attributes, so the same compiled geom)."""
    size = [float(x) for x in obj.size] + [0.0] * (3 - len(obj.size))
    g = body.add_geom(name=prefix + obj.name, type=getattr(mujoco.mjtGeom, "mjGEOM_" + obj.kind.upper()),
                      size=size, pos=[float(x) for x in obj.pos], quat=[float(x) for x in obj.quat],
                      rgba=[float(x) for x in obj.rgba])
    g.contype = g.conaffinity = 1 if obj.collides else 0


def scene_spec(task: TaskSpec | str, obstacles: Iterable[SceneObject] = ()) -> mujoco.MjSpec:
    """An MjSpec of `compose(task, obstacles)` (a copy of the cached base spec + obstacles)."""
    task = get_task(task)
    base = _base_spec(task)
    with _BASE_LOCK:
        spec = base.copy()
    body = spec.body("obstacles")
    for obj in obstacles:
        _add_object_spec(body, obj, prefix="obstacle_")
    return spec


def compile_scene_model(task: TaskSpec | str, obstacles: Iterable[SceneObject] = ()) -> mujoco.MjModel:
    """The compiled model of `compose(task, obstacles)`, from the cached base spec (fast)."""
    return scene_spec(task, obstacles).compile()


def build_scene(task: TaskSpec | str, obstacles: Iterable[SceneObject] = ()) -> Scene:
    """The task's scene with these obstacles, compiled from the cached base spec (fast); UnknownTaskError
    for a task that does not exist."""
    task = get_task(task)
    obstacles = tuple(obstacles)
    return Scene(task, obstacles, None, model=compile_scene_model(task, obstacles))
