"""The task's world drawn in viser: floor, table, task objects and the Jaco from its own meshes.

The geometry is the planner's (`ckf.scenes.build_scene(task).model`): every visible geom of the
compiled MuJoCo model becomes a viser node. Static geoms are placed once; the arm's geoms hang
under one frame per arm body, and `World.pose(qpos, hand)` moves those frames to the bodies'
poses by the project's forward kinematics (`ckf.robot.Kinematics` on that model's MjData), so
the arm drawn is exactly the arm the runner's joint angles describe.
The arm's meshes are drawn simplified (`MESH_CELL_M`, vertex clustering) because the study
machines render in software; the links' poses are still the FK's, so where a link is stays exact.
"""

from __future__ import annotations

import contextlib

import mujoco
import numpy as np

from ckf import robot  # sets MUJOCO_GL before dm_control is imported  # noqa: F401
from ckf import scenes

from . import geometry
from .handles import remove_all

ARM_ROOT = "/arm"
STATIC_ROOT = "/world"
# Drawn arm meshes are clustered on a grid this fine (metres; 0 = the model's own meshes). The
# browser renders in software on the study machines, and the Jaco's 14 mesh geoms (13 000 faces)
# cost about as much of each frame as the rest of the scene; see benchmarks/README.md.
MESH_CELL_M = 0.008
MESH_MATERIAL = "standard"
#: the material of the static scene's boxes, cylinders and spheres (table, legs, objects)
STATIC_MATERIAL = "standard"
# The floor grid is drawn this wide at most (metres, centred under the robot): a software-rendered
# grid shader costs per pixel, and the model's 6 m floor filled the view far past the table.
FLOOR_GRID_M = 2.4


def _rgb(rgba) -> tuple[int, int, int]:
    return tuple(int(round(255 * float(c))) for c in rgba[:3])


def atomic(api):
    """One atomic message window on viser's scene API (the server's or one client's): the browser
    applies every update inside it together (never half an arm)."""
    ws = getattr(api, "_websock_interface", None)
    return ws.atomic() if ws is not None and hasattr(ws, "atomic") else contextlib.nullcontext()


def flush(api) -> None:
    """Send what is queued now rather than at the end of viser's 1/60 s window."""
    ws = getattr(api, "_websock_interface", None)
    if ws is not None and hasattr(ws, "flush"):
        ws.flush()


def geom_rgba(m: mujoco.MjModel, g: int) -> np.ndarray:
    """A geom's drawn colour: its material's, else its own."""
    return m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]


def geom_node(api, m: mujoco.MjModel, name: str, g: int, color, alpha: float, pos, quat):
    """One MuJoCo geom (mesh, box, cylinder, sphere) as a viser node at `pos`/`quat`; None for other
    kinds (planes are the world's floor grid, `World._geom`)."""
    t, size = int(m.geom_type[g]), m.geom_size[g]
    kw = dict(position=tuple(map(float, pos)), wxyz=tuple(map(float, quat)))
    if alpha < 0.999:
        kw["opacity"] = alpha
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        mid = m.geom_dataid[g]
        v0, nv = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
        f0, nf = m.mesh_faceadr[mid], m.mesh_facenum[mid]
        verts, faces = geometry.cluster_mesh(m.mesh_vert[v0:v0 + nv], m.mesh_face[f0:f0 + nf], MESH_CELL_M)
        return api.add_mesh_simple(name, verts, faces, color=color, flat_shading=False, material=MESH_MATERIAL,
                                   cast_shadow=False, receive_shadow=False, **kw)
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return api.add_box(name, color=color, dimensions=tuple(2 * float(s) for s in size), material=STATIC_MATERIAL,
                           cast_shadow=False, receive_shadow=False, **kw)
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        # viser's cylinder runs along its local z, as MuJoCo's does
        return api.add_cylinder(name, radius=float(size[0]), height=2 * float(size[1]), color=color,
                                material=STATIC_MATERIAL, cast_shadow=False, receive_shadow=False, **kw)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return api.add_icosphere(name, radius=float(size[0]), color=color, material=STATIC_MATERIAL,
                                 cast_shadow=False, receive_shadow=False, **kw)
    return None


class World:
    """One task's drawn world on a viser scene (server.scene, shared by every tab)."""

    def __init__(self, scene_api, task: str, hide: frozenset[str] = frozenset()):
        """`hide`: names of static geoms not to draw (the task's objects the physics moves, drawn
        by `world_view.ObjectsView` instead)."""
        self.task = task
        self.hide = hide
        self.scene_obj = scenes.build_scene(task)
        self.model = m = self.scene_obj.model
        self.data = mujoco.MjData(m)
        self.kin = robot.Kinematics(m, self.data)
        self.kin.prepare_ik()  # the compiled IK loaded now, not on the participant's first drag
        self.api = scene_api
        self.arm_bodies: list[int] = []
        self.frames: dict[int, object] = {}
        self._sent: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}  # body -> pose last sent
        self.updates_sent = 0  # link pose updates sent (benchmarks)
        self.nodes: list = []
        self.home = np.array(self.scene_obj.home_qpos, float)
        self.kin.set_qpos(self.home)
        self.kin.set_hand("open")
        mujoco.mj_forward(m, self.data)
        self._draw()
        self.qpos = self.home.copy()
        self.hand = "open"
        self.pose(self.home, "open", force=True)

    # -- drawing -----------------------------------------------------------------------------
    def _is_arm(self, body: int) -> bool:
        return self.model.body(body).name.startswith(robot.ARM_PREFIX)

    def _draw(self) -> None:
        m, d, api = self.model, self.data, self.api
        for b in range(m.nbody):
            if self._is_arm(b):
                self.arm_bodies.append(b)
                self.frames[b] = api.add_frame(f"{ARM_ROOT}/b{b}", show_axes=False)
                self.nodes.append(self.frames[b])
        for g in range(m.ngeom):
            if m.geom_group[g] > 2:
                continue
            rgba = geom_rgba(m, g)
            if rgba[3] <= 0.0 or m.geom(g).name in self.hide:
                continue
            b = int(m.geom_bodyid[g])
            if self._is_arm(b):
                name, pos, quat = f"{ARM_ROOT}/b{b}/g{g}", m.geom_pos[g], m.geom_quat[g]
            else:  # static: world pose once
                quat = np.empty(4)
                mujoco.mju_mat2Quat(quat, d.geom_xmat[g])
                name, pos = f"{STATIC_ROOT}/g{g}", d.geom_xpos[g]
            node = self._geom(name, g, _rgb(rgba), float(rgba[3]), pos, quat)
            if node is not None and not self._is_arm(b):  # arm geoms go with their body's frame
                self.nodes.append(node)

    def _geom(self, name, g, color, alpha, pos, quat):
        if int(self.model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_PLANE:
            w, h = 2 * float(self.model.geom_size[g][0]), 2 * float(self.model.geom_size[g][1])
            pos = np.array(pos, float)
            if w > FLOOR_GRID_M or h > FLOOR_GRID_M:  # a cut floor: under the furniture, not the origin
                w, h = min(w, FLOOR_GRID_M), min(h, FLOOR_GRID_M)
                pos[:2] = self._furniture_xy()
            return self.api.add_grid(name, width=w, height=h, plane="xy", cell_size=0.25, section_size=1.0,
                                     position=tuple(map(float, pos)))
        return geom_node(self.api, self.model, name, g, color, alpha, pos, quat)

    def _furniture_xy(self) -> np.ndarray:
        """Mean x-y of the static geoms that are not planes (table, legs, objects)."""
        m, d = self.model, self.data
        gs = [g for g in range(m.ngeom) if not self._is_arm(int(m.geom_bodyid[g]))
              and m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE and m.geom_group[g] <= 2]
        return d.geom_xpos[gs, :2].mean(axis=0) if gs else np.zeros(2)

    # -- the arm -----------------------------------------------------------------------------
    def fk(self, qpos) -> tuple[np.ndarray, np.ndarray]:
        """Tool (pinch site) position and w-x-y-z orientation at arm joints `qpos`."""
        return self.kin.fk(np.asarray(qpos, float))

    def pose(self, qpos, hand: str, force: bool = False) -> None:
        """Draw the arm at joints `qpos` with the hand `hand` ("open"/"closed")."""
        q = np.asarray(qpos, float)
        if not force and hand == self.hand and np.array_equal(q, self.qpos):
            return
        self.qpos, self.hand = q.copy(), hand
        self.kin.set_qpos(q)
        self.kin.set_hand(hand if hand in robot.HAND_QPOS else "open")
        mujoco.mj_kinematics(self.model, self.data)
        d = self.data
        # only the links whose pose changed (the base never moves; a wrist turn moves three links),
        # all in one atomic message window so the browser never draws half an arm, sent at once
        # rather than at the end of viser's 1/60 s window
        with atomic(self.api):
            for b in self.arm_bodies:
                p, r = tuple(map(float, d.xpos[b])), tuple(map(float, d.xquat[b]))
                if not force and self._sent.get(b) == (p, r):
                    continue
                self._sent[b] = (p, r)
                f = self.frames[b]
                f.position, f.wxyz = p, r
                self.updates_sent += 1
        flush(self.api)

    def remove(self) -> None:
        """Take this world's nodes (the static geoms and the arm's body frames with their geoms) off the scene."""
        remove_all(self.nodes)
