"""Draws the c-keyframes (paper Fig. 2) and the recorded keyframes as the viewer's extra geoms.

A c-keyframe: a translucent box (blue; orange when selected; red when Preview found it fails)
and two arrows from its centre for the hand orientation: yellow along the tool's approach axis
(z), green along its x axis. The box follows its slot body in the viewer's data, so it moves with
a drag. A recorded kinesthetic keyframe: a small magenta sphere at the recorded tool position,
for every keyframe of the phase's demonstrations as the runner's view lists them
(`recorded` in the state); those of the demonstration in progress are larger and opaque.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco.studio import messages

from study.teach import scene
from study.teach.kinesthetic import TeachPanelBase

BOX_RGBA = np.array([0.2, 0.5, 1.0, 0.22], np.float32)
SELECTED_RGBA = np.array([1.0, 0.6, 0.1, 0.35], np.float32)
FAILED_RGBA = np.array([0.95, 0.15, 0.1, 0.45], np.float32)
YELLOW = np.array([1.0, 0.9, 0.1, 1.0], np.float32)
GREEN = np.array([0.2, 0.85, 0.2, 1.0], np.float32)
MARKER_RGBA = np.array([0.9, 0.2, 0.8, 0.95], np.float32)
DONE_MARKER_RGBA = np.array([0.9, 0.2, 0.8, 0.55], np.float32)
ARROW_LEN = 0.09


def _geom(kind: int, size, pos, mat, rgba) -> mujoco.MjvGeom:
    g = mujoco.MjvGeom()
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float),
                        np.asarray(mat, float).reshape(9), np.asarray(rgba, np.float32))
    return g


def _arrow(start, direction, rgba) -> mujoco.MjvGeom:
    g = _geom(int(mujoco.mjtGeom.mjGEOM_ARROW), np.zeros(3), np.zeros(3), np.eye(3), rgba)
    mujoco.mjv_connector(g, int(mujoco.mjtGeom.mjGEOM_ARROW), 0.008, np.asarray(start, float),
                         np.asarray(start, float) + ARROW_LEN * np.asarray(direction, float))
    return g


def quat_mat(q) -> np.ndarray:
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, float))
    return m.reshape(3, 3)


def ckeyframe_geoms(center, rot_mat, half, orient_mat, rgba) -> list[mujoco.MjvGeom]:
    return [_geom(int(mujoco.mjtGeom.mjGEOM_BOX), half, center, rot_mat, rgba),
            _arrow(center, orient_mat[:, 2], YELLOW),
            _arrow(center, orient_mat[:, 0], GREEN)]


class Overlay(TeachPanelBase):
    def __init__(self) -> None:
        super().__init__()
        self.slot_bodies: list[int] = []

    @messages.handler
    def on_post_model(self, event: messages.PostModelEvent) -> None:
        self.slot_bodies = []
        for i in range(scene.POOL):
            try:
                self.slot_bodies.append(event.model.body(f"teach_ckf_{i}").id)
            except KeyError:
                break

    @messages.handler
    def on_update(self, _: messages.UpdateEvent) -> None:
        v = self.viewer
        v.extra_geoms.clear()
        st = self.st
        if v.data is None or not st or not st.get("mode"):
            return
        failed = set()
        pv = st.get("preview") or {}
        for o in pv.get("keyframes") or []:
            if isinstance(o, dict) and not o.get("success", True) and "not tried" not in str(o.get("reason")):
                failed.add(int(o.get("index", -1)))
        sel = st.get("selected", -1) if st.get("mode") == "gui" else -1
        for i, k in enumerate(st.get("keyframes", [])):
            if i < len(self.slot_bodies):
                b = self.slot_bodies[i]
                center = v.data.xpos[b].copy()
                rot = v.data.xmat[b].reshape(3, 3).copy()
            else:
                center, rot = np.asarray(k["center"]), quat_mat(k["rotation"])
            # the hand orientation turns with the box while it is dragged
            turn = rot @ quat_mat(k["rotation"]).T
            rgba = FAILED_RGBA if i in failed else SELECTED_RGBA if i == sel else BOX_RGBA
            v.extra_geoms.extend(ckeyframe_geoms(center, rot, k["half_extents"], turn @ quat_mat(k["orientation"]),
                                                 rgba))
        v.extra_geoms.extend(marker_geoms(st.get("recorded", [])))


def marker_geoms(recorded) -> list[mujoco.MjvGeom]:
    """Spheres at the recorded keyframes (dicts with "position" and "current")."""
    out = []
    for k in recorded:
        current = bool(k.get("current"))
        out.append(_geom(int(mujoco.mjtGeom.mjGEOM_SPHERE), [0.014 if current else 0.011, 0, 0], k["position"],
                         np.eye(3), MARKER_RGBA if current else DONE_MARKER_RGBA))
    return out
