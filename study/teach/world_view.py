"""The task's moving objects on the page: the cup, its contents, the lid, wherever the physics puts them.

`ObjectsView(scene_api, model, poses)` draws each object of the physical world's MuJoCo model
(`ckf.world`: the geoms of its body) once, under a node posed where the world reports the object; `show(poses)` moves only the bodies whose
pose changed since the last call, all in one atomic message window, sent at once (as the arm's
links are, `world.World.pose`). The poses come from any source: the runner's live world while
teaching (`view["objects"]`), a preview's executed timeline (`Frontend`'s animation).

Bodies that are one geom of one shape, size and colour (the pour cup's balls) are drawn as ONE
batched (instanced) mesh: one draw call and one message for all of them, so 30 balls cost the
browser about what one does.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .handles import remove_all
from .world import STATIC_MATERIAL, _rgb, atomic, flush, geom_node, geom_rgba

ROOT = "/objects"
#: a batched body group needs at least this many members (fewer: one node each)
BATCH_MIN = 4


def sphere_mesh(radius: float, rings: int = 6, segments: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere (vertices, triangle faces): small, for many little balls."""
    th = np.linspace(0.0, np.pi, rings + 1)
    ph = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    verts = [[0.0, 0.0, radius]]
    for t in th[1:-1]:
        verts += [[radius * np.sin(t) * np.cos(p), radius * np.sin(t) * np.sin(p), radius * np.cos(t)] for p in ph]
    verts.append([0.0, 0.0, -radius])
    faces = []
    for j in range(segments):  # top cap
        faces.append([0, 1 + j, 1 + (j + 1) % segments])
    for i in range(rings - 2):
        a, b = 1 + i * segments, 1 + (i + 1) * segments
        for j in range(segments):
            k = (j + 1) % segments
            faces += [[a + j, b + j, b + k], [a + j, b + k, a + k]]
    last = len(verts) - 1
    base = 1 + (rings - 2) * segments
    for j in range(segments):  # bottom cap
        faces.append([last, base + (j + 1) % segments, base + j])
    return np.asarray(verts, np.float32), np.asarray(faces, np.uint32)


def _visible_geoms(m: mujoco.MjModel, b: int) -> list[int]:
    return [g for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b])
            if m.geom_group[g] <= 2 and geom_rgba(m, g)[3] > 0.0]


def _in_site_frame(m: mujoco.MjModel, site: int, g: int) -> tuple[np.ndarray, np.ndarray]:
    """Geom g's pose in the frame of `site` (both fixed in one body): what to draw under a node
    posed at the site, which is where `ckf.world.World.poses()` reports an object."""
    inv = np.empty(4)
    mujoco.mju_negQuat(inv, m.site_quat[site])
    pos = np.empty(3)
    mujoco.mju_rotVecQuat(pos, m.geom_pos[g] - m.site_pos[site], inv)
    quat = np.empty(4)
    mujoco.mju_mulQuat(quat, inv, m.geom_quat[g])
    return pos, quat


class ObjectsView:
    """The physical world's objects drawn on a viser scene (server.scene: every tab)."""

    def __init__(self, scene_api, model: mujoco.MjModel, poses: dict[str, dict]):
        """`model`: the physical world's (`ckf.world.World.model`, an object's pose is its site
        `<name>_center`); `poses`: where to draw them first."""
        self.api, self.model = scene_api, model
        self.frames: dict[str, object] = {}
        self.batches: list[tuple[object, list[str]]] = []  # (batched mesh, its objects in order)
        self.nodes: list = []
        self.updates_sent = 0  # pose messages sent (benchmarks)
        m = model
        parts: dict[str, list[tuple[int, np.ndarray, np.ndarray]]] = {}
        for name in poses:
            try:
                site = m.site(f"{name}_center").id
            except KeyError:
                continue
            body = int(m.site_bodyid[site])
            parts[name] = [(g, *_in_site_frame(m, site, g)) for g in _visible_geoms(m, body)]
        groups: dict[tuple, list[str]] = {}
        for name, gs in parts.items():
            if len(gs) == 1 and int(m.geom_type[gs[0][0]]) == mujoco.mjtGeom.mjGEOM_SPHERE \
                    and np.linalg.norm(gs[0][1]) < 1e-9:
                g = gs[0][0]
                groups.setdefault((round(float(m.geom_size[g][0]), 6), tuple(np.round(geom_rgba(m, g), 4))),
                                  []).append(name)
        batched = {n for names in groups.values() if len(names) >= BATCH_MIN for n in names}
        for name, gs in parts.items():
            if name in batched:
                continue
            f = self.api.add_frame(f"{ROOT}/{name}", show_axes=False, **_pose_kw(poses[name]))
            self.frames[name] = f
            self.nodes.append(f)
            for g, pos, quat in gs:
                rgba = geom_rgba(m, g)
                geom_node(self.api, m, f"{ROOT}/{name}/g{g}", g, _rgb(rgba), float(rgba[3]), pos, quat)
        for i, ((radius, rgba), names) in enumerate(k for k in groups.items() if len(k[1]) >= BATCH_MIN):
            v, fcs = sphere_mesh(radius)
            h = self.api.add_batched_meshes_simple(
                f"{ROOT}/batch{i}", v, fcs, batched_wxyzs=np.array([poses[n]["quat"] for n in names], np.float32),
                batched_positions=np.array([poses[n]["pos"] for n in names], np.float32),
                batched_colors=_rgb(rgba), material=STATIC_MATERIAL, cast_shadow=False, receive_shadow=False,
                lod="off")
            self.batches.append((h, names))
            self.nodes.append(h)
        self._shown = {n: poses[n] for n in parts}

    def show(self, poses: dict[str, dict]) -> int:
        """Move the bodies whose pose changed; returns how many did."""
        changed = [n for n, p in poses.items() if n in self._shown and self._shown[n] is not p
                   and self._shown[n] != p]
        if not changed:
            return 0
        for n in changed:
            self._shown[n] = poses[n]
        ch = set(changed)
        with atomic(self.api):
            for n in changed:
                f = self.frames.get(n)
                if f is not None:
                    f.position = tuple(map(float, poses[n]["pos"]))
                    f.wxyz = tuple(map(float, poses[n]["quat"]))
                    self.updates_sent += 1
            for h, names in self.batches:
                if ch.intersection(names):
                    h.batched_positions = np.array([self._shown[n]["pos"] for n in names], np.float32)
                    h.batched_wxyzs = np.array([self._shown[n]["quat"] for n in names], np.float32)
                    self.updates_sent += 1
        flush(self.api)
        return len(changed)

    def remove(self) -> None:
        """Take the drawn objects off the scene and forget their poses."""
        remove_all(self.nodes)
        self.frames, self.batches, self._shown = {}, [], {}


def _pose_kw(p: dict) -> dict:
    return {"position": tuple(map(float, p["pos"])), "wxyz": tuple(map(float, p["quat"]))}


class TaskObjects:
    """The current task's objects on the page (one per front end): drawn once per task at their start,
    then where the runner's live world has them (`live`, each page step) or where a preview's
    execution has them (`show`, each animation frame)."""

    def __init__(self, scene_api):
        self.api = scene_api
        self.view: ObjectsView | None = None
        self.task: str | None = None
        self.start: dict[str, dict] = {}
        self.error: str | None = None
        self._version: int | None = None

    def set_task(self, task: str) -> frozenset[str]:
        """Draw `task`'s objects at their start; returns the names the static world must not draw
        (an empty set when the task has no physical world: then the static world draws them)."""
        self.remove()
        self.task = task
        try:
            from ckf.world import World

            w = World(task)
        except Exception as e:  # no physics: the objects stay the static world's
            self.error = f"{type(e).__name__}: {e}"
            return frozenset()
        self.start = w.poses()
        self.view = ObjectsView(self.api, w.model, self.start)
        return frozenset(w.objects)

    def live(self, view: dict) -> None:
        """Where the runner's live world has the objects (only what changed is sent)."""
        if self.view is None or view.get("objects_version") == self._version:
            return
        self._version = view.get("objects_version")
        self.view.show({**self.start, **(view.get("objects") or {})})

    def show(self, poses: dict[str, dict]) -> None:
        """A preview frame's poses (objects not in it at their start)."""
        if self.view is not None:
            self._version = None  # the live poses are drawn again after the preview
            self.view.show({**self.start, **poses})

    def remove(self) -> None:
        """Take the current task's objects off the scene; nothing is drawn until the next task is set."""
        if self.view is not None:
            self.view.remove()
        self.view, self.task, self.start, self._version = None, None, {}, None
