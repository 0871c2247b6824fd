"""MuJoCo scene -> Rerun geometry: static primitives/meshes per body, batched forward kinematics.

Conventions: MuJoCo quaternions are w-x-y-z, Rerun's are x-y-z-w (`wxyz_to_xyzw`). The robot is
logged flat: one entity per moving body, `world/robot/<body>`, whose Transform3D is the body's
pose in the world frame; the body's geoms hang under it as static children, in the body frame.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: A geom colour MuJoCo uses when only the material sets the colour.
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)
FLOOR_RGBA = (0.28, 0.3, 0.33, 1.0)


def wxyz_to_xyzw(q: Any) -> np.ndarray:
    """Quaternions from MuJoCo's w-x-y-z order to Rerun's and Foxglove's x-y-z-w (any leading shape)."""
    q = np.asarray(q, dtype=float)
    return q[..., [1, 2, 3, 0]]


def slug(name: str) -> str:
    """An entity path part from a MuJoCo name (`jaco_arm/b_1` -> `jaco_arm_b_1`)."""
    s = re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_")
    return s or "unnamed"


def rgba8(rgba: Any) -> np.ndarray:
    """An RGBA colour in 0..1 as four uint8 values (clipped)."""
    a = np.clip(np.asarray(rgba, dtype=float), 0.0, 1.0)
    return np.round(a * 255).astype(np.uint8)


def quat_matrix(q_wxyz: Any) -> np.ndarray:
    """The 3x3 rotation matrix of a w-x-y-z quaternion (normalised first)."""
    w, x, y, z = np.asarray(q_wxyz, dtype=float) / np.linalg.norm(q_wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@dataclass
class Primitive:
    """One geom as a Rerun primitive, in its parent's frame (body frame or world)."""

    name: str
    kind: str  # box, cylinder, capsule, ellipsoid
    size: np.ndarray  # box/ellipsoid: half sizes (3); cylinder/capsule: radius, half length
    pos: np.ndarray
    quat_wxyz: np.ndarray
    rgba: np.ndarray  # uint8

    def archetype(self, *, fill: str = "solid", alpha: int | None = None):
        """The geom as a Rerun archetype (Boxes3D, Cylinders3D, Capsules3D or Ellipsoids3D); `alpha`
        (0-255) replaces its colour's."""
        import rerun as rr

        color = self.rgba.copy()
        if alpha is not None:
            color[3] = alpha
        q = rr.Quaternion(xyzw=wxyz_to_xyzw(self.quat_wxyz))
        if self.kind == "box":
            return rr.Boxes3D(centers=[self.pos], half_sizes=[self.size], quaternions=[q], colors=[color],
                              fill_mode=fill)
        if self.kind == "cylinder":
            return rr.Cylinders3D(centers=[self.pos], lengths=[2 * self.size[1]], radii=[self.size[0]],
                                  quaternions=[q], colors=[color], fill_mode=fill)
        if self.kind == "capsule":
            # Rerun's capsule runs from its origin to (0, 0, length); MuJoCo's is centred
            start = self.pos - quat_matrix(self.quat_wxyz) @ np.array([0.0, 0.0, self.size[1]])
            return rr.Capsules3D(translations=[start], lengths=[2 * self.size[1]], radii=[self.size[0]],
                                 quaternions=[q], colors=[color], fill_mode=fill)
        return rr.Ellipsoids3D(centers=[self.pos], half_sizes=[self.size], quaternions=[q], colors=[color],
                               fill_mode=fill)


@dataclass
class BodyGeometry:
    """One robot body's shapes in its own frame: primitives and its meshes merged into one (vertices,
    normals, triangles, colours), and the entity path part it is drawn under."""

    body_id: int
    name: str  # MuJoCo body name
    entity: str  # path part under world/robot
    primitives: list[Primitive] = field(default_factory=list)
    mesh_vertices: np.ndarray | None = None  # (n, 3) body frame
    mesh_normals: np.ndarray | None = None
    mesh_triangles: np.ndarray | None = None  # (m, 3) uint32
    mesh_colors: np.ndarray | None = None  # (n, 4) uint8

    def log_static(self, rec, root: str, *, static: bool = True, alpha: int | None = None) -> None:
        """Log this body's geoms under `root/<entity>/...` (static by default)."""
        import rerun as rr

        base = f"{root}/{self.entity}"
        if self.mesh_vertices is not None:
            colors = self.mesh_colors
            if alpha is not None:
                colors = colors.copy()
                colors[:, 3] = alpha
            rec.log(f"{base}/mesh", rr.Mesh3D(vertex_positions=self.mesh_vertices, vertex_normals=self.mesh_normals,
                                              triangle_indices=self.mesh_triangles, vertex_colors=colors),
                    static=static)
        for p in self.primitives:
            rec.log(f"{base}/{slug(p.name)}", p.archetype(alpha=alpha), static=static)


def _geom_rgba(model, g: int) -> tuple:
    rgba = tuple(float(x) for x in model.geom_rgba[g])
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = tuple(float(x) for x in model.mat_rgba[mat])
    return rgba


def _primitive(model, g: int, pos, quat) -> Primitive | None:
    import mujoco

    t = int(model.geom_type[g])
    size = np.array(model.geom_size[g], dtype=float)
    name = model.geom(g).name or f"geom_{g}"
    rgba = rgba8(_geom_rgba(model, g))
    pos = np.array(pos, dtype=float)
    quat = np.array(quat, dtype=float)
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return Primitive(name, "box", size[:3], pos, quat, rgba)
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return Primitive(name, "cylinder", size[:2], pos, quat, rgba)
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return Primitive(name, "capsule", size[:2], pos, quat, rgba)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return Primitive(name, "ellipsoid", np.full(3, size[0]), pos, quat, rgba)
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return Primitive(name, "ellipsoid", size[:3], pos, quat, rgba)
    if t == mujoco.mjtGeom.mjGEOM_PLANE:
        # a finite slab just below the plane (MuJoCo's plane size: half extents x, y)
        hx, hy = (size[0] or 3.0), (size[1] or 3.0)
        R = quat_matrix(quat)
        return Primitive(name, "box", np.array([hx, hy, 0.001]), pos - R @ np.array([0, 0, 0.001]), quat,
                         rgba8(FLOOR_RGBA))
    return None


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    norm[norm == 0] = 1.0
    return n / norm


class SceneGeometry:
    """The geometry of a compiled task scene split into the fixed world and the robot's bodies."""

    def __init__(self, model, data, *, robot_prefix: str = "jaco_arm"):
        import mujoco

        self.model, self.data = model, data
        mujoco.mj_kinematics(model, data)
        self.world: list[Primitive] = []  # geoms of bodies without joints: table, floor, task objects
        self.world_bodies: dict[int, str] = {}
        self.bodies: list[BodyGeometry] = []
        robot_ids = [b for b in range(model.nbody) if model.body(b).name.startswith(robot_prefix)]
        by_body: dict[int, BodyGeometry] = {}
        for b in robot_ids:
            by_body[b] = BodyGeometry(b, model.body(b).name, slug(model.body(b).name.removeprefix(robot_prefix)))
        meshes: dict[int, list] = {}
        for g in range(model.ngeom):
            if model.geom_group[g] > 2:  # MuJoCo shows groups 0-2 by default; others are collision proxies
                continue
            b = int(model.geom_bodyid[g])
            if b in by_body:
                if int(model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_MESH:
                    meshes.setdefault(b, []).append(g)
                else:
                    p = _primitive(model, g, model.geom_pos[g], model.geom_quat[g])
                    if p is not None:
                        by_body[b].primitives.append(p)
            else:
                q = np.empty(4)
                mujoco.mju_mat2Quat(q, data.geom_xmat[g])
                p = _primitive(model, g, data.geom_xpos[g], q)
                if p is not None:
                    self.world.append(p)
                    self.world_bodies[len(self.world) - 1] = model.body(b).name
        for b, geoms in meshes.items():
            vs, fs, cs, ns, off = [], [], [], [], 0
            for g in geoms:
                m = int(model.geom_dataid[g])
                va, vn = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
                fa, fnum = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
                v = np.array(model.mesh_vert[va:va + vn], dtype=float)
                f = np.array(model.mesh_face[fa:fa + fnum], dtype=np.int64)
                R = quat_matrix(model.geom_quat[g])
                v = v @ R.T + model.geom_pos[g]
                vs.append(v)
                ns.append(_vertex_normals(v, f))
                fs.append(f + off)
                cs.append(np.tile(rgba8(_geom_rgba(model, g)), (vn, 1)))
                off += vn
            bg = by_body[b]
            bg.mesh_vertices = np.concatenate(vs).astype(np.float32)
            bg.mesh_normals = np.concatenate(ns).astype(np.float32)
            bg.mesh_triangles = np.concatenate(fs).astype(np.uint32)
            bg.mesh_colors = np.concatenate(cs)
        self.bodies = [bg for bg in by_body.values() if bg.primitives or bg.mesh_vertices is not None]
        self._body_ids = np.array([bg.body_id for bg in self.bodies], dtype=int)

    def fixed_world(self, exclude_bodies: tuple[str, ...] = ()) -> list[Primitive]:
        """The world's fixed geoms (table, floor, ...) except those of the bodies in `exclude_bodies`."""
        return [p for i, p in enumerate(self.world) if self.world_bodies[i] not in exclude_bodies]

    def body_poses(self, kin, qpos: np.ndarray, hand: list | None = None) -> tuple[np.ndarray, np.ndarray]:
        """World poses of the robot's bodies for each row of qpos (n, 6).

        Returns translations (n, nbodies, 3) and x-y-z-w quaternions (n, nbodies, 4)."""
        import mujoco

        qpos = np.asarray(qpos, dtype=float).reshape(-1, len(kin.qpos_adr))
        n, nb = len(qpos), len(self._body_ids)
        pos = np.empty((n, nb, 3))
        quat = np.empty((n, nb, 4))
        model, data = self.model, self.data
        last_hand = None
        for i in range(n):
            h = hand[i] if hand is not None else None
            if h is not None and h != last_hand and h in ("open", "closed"):
                kin.set_hand(h)
                last_hand = h
            data.qpos[kin.qpos_adr] = qpos[i]
            mujoco.mj_kinematics(model, data)
            pos[i] = data.xpos[self._body_ids]
            quat[i] = data.xquat[self._body_ids]
        return pos, quat[..., [1, 2, 3, 0]]

    def tool_positions(self, kin, qpos: np.ndarray) -> np.ndarray:
        """The tool point's world position (m) for each row of qpos (n, 6): (n, 3)."""
        import mujoco

        qpos = np.asarray(qpos, dtype=float).reshape(-1, len(kin.qpos_adr))
        out = np.empty((len(qpos), 3))
        for i, q in enumerate(qpos):
            self.data.qpos[kin.qpos_adr] = q
            mujoco.mj_kinematics(self.model, self.data)
            out[i] = self.data.site_xpos[kin.site_id]
        return out
