"""The GUI editor's handles on the selected c-keyframe: a gizmo to move (squares) and turn (rings)
it, and one arrow on each face to resize it (dragging a face moves that face only; the opposite face stays).

The handles live in the controlling tab's own scene. Drag steps only redraw the box where it is
being dragged (`Boxes.preview_box`); the drag's END becomes one edit for the runner, so one drag
is one edit in the log: `on_edit(kind, index, values)` with kind "move" (centre), "rotate" (box
rotation and hand orientation turned together), "orient" (a c-keyframe with several hand
orientations: the rings sit in the selected orientation's frame and turn it alone, the box stays;
issue 27) or "resize" (centre and half-extents).
"""

from __future__ import annotations

import threading

import numpy as np

from study.teach import geometry
from study.teach.handles import remove_all

GIZMO_SCALE = 0.25
FACE_SCALE = 0.1
#: a box axis within this angle of the line of sight "faces" the camera: its edge-on rings and
#: plane squares, which then lie on the face arrows in the picture, are switched off
FACING_DEG = 30.0
#: where the move gizmo's plane squares are, as a fraction of its scale along its two axes
#: (drei's PivotControls, which viser draws: squares of 0.225 scale centred at 1.7/7 scale)
PLANE_OFFSET = 1.7 / 7

# rotation taking the gizmo's local x axis onto each face normal (in the box frame)
_S = float(np.sqrt(0.5))
FACE_LOCAL = {(0, 1): (1.0, 0.0, 0.0, 0.0), (0, -1): (0.0, 0.0, 0.0, 1.0),
              (1, 1): (_S, 0.0, 0.0, _S), (1, -1): (_S, 0.0, 0.0, -_S),
              (2, 1): (_S, 0.0, -_S, 0.0), (2, -1): (_S, 0.0, _S, 0.0)}


class BoxEditor:
    """The selected c-keyframe's handles in the controlling tab's scene (module docstring); a drag's end
    calls `on_edit(kind, index, values)`."""

    def __init__(self, client_scene, boxes, on_edit):
        self.api = client_scene
        self.boxes = boxes
        self.on_edit = on_edit
        self.index: int | None = None
        self.kf: dict | None = None
        self.orientation = 0  # the selected orientation (rings turn it alone when there are several)
        self._lock = threading.Lock()
        self._pending: list = []
        self.gizmo = None
        self.faces: dict = {}
        self.busy = False  # a drag is in progress
        self.view_dir: np.ndarray | None = None  # the tab's line of sight (camera to target)

    # -- placing the handles --------------------------------------------------------------------
    def _several(self) -> bool:
        return self.kf is not None and len(self.kf.get("orientations") or ()) > 1

    def _ring_frame(self) -> tuple:
        """The gizmo's frame: the box's, or the selected orientation's when there are several."""
        if self._several():
            os_ = self.kf["orientations"]
            return tuple(map(float, os_[min(self.orientation, len(os_) - 1)]))
        return tuple(self.kf["rotation"])

    def show(self, index: int | None, kf: dict | None, orientation: int = 0) -> None:
        """Handles on c-keyframe `index` (None: no handles); `orientation`: the selected one."""
        if self.busy:
            return
        same = index == self.index and kf == self.kf and orientation == self.orientation
        if same:
            return
        self.index, self.kf, self.orientation = index, (dict(kf) if kf else None), orientation
        if kf is None:
            self.remove()
            return
        c, r, h = kf["center"], kf["rotation"], kf["half_extents"]
        g = self._ring_frame()
        if self.gizmo is None:
            # squares to move (in the three planes) and rings to turn; no arrows: the arrows on the
            # faces resize, and a move arrow would lie on the same line as a face's arrow
            self.gizmo = self.api.add_transform_controls("/edit/gizmo", scale=GIZMO_SCALE, line_width=3.0,
                                                         disable_axes=True, depth_test=False, position=tuple(c),
                                                         wxyz=g)
            self.gizmo.on_update(self._gizmo_cb)
        else:
            self.gizmo.position, self.gizmo.wxyz = tuple(c), g
            self.gizmo.visible = True
        for axis, sign, pos, _n in geometry.face_centres(c, r, h):
            wxyz = geometry.mul(r, FACE_LOCAL[(axis, sign)])
            f = self.faces.get((axis, sign))
            if f is None:
                f = self.api.add_transform_controls(
                    f"/edit/face_{axis}_{'p' if sign > 0 else 'n'}", scale=FACE_SCALE, line_width=4.0,
                    active_axes=(True, False, False), disable_rotations=True, disable_sliders=True,
                    depth_test=False, position=tuple(pos), wxyz=wxyz)
                f.on_update(self._face_cb(axis, sign))
                self.faces[(axis, sign)] = f
            else:
                f.position, f.wxyz = tuple(map(float, pos)), wxyz
                f.visible = True
        self._fit_view()

    # -- what the camera sees -------------------------------------------------------------------
    def set_view(self, direction) -> None:
        """The tab's camera moved (its line of sight): fit the handles to it (viser's camera thread)."""
        d = np.asarray(direction, float)
        if np.linalg.norm(d) > 1e-9:
            self.view_dir = d / np.linalg.norm(d)
            if not self.busy:
                self._fit_view()

    def facing_axis(self, frame=None) -> int | None:
        """The box axis (or the axis of `frame`, w-x-y-z) that points at the camera (within
        FACING_DEG), if any."""
        if self.view_dir is None or self.kf is None:
            return None
        m = geometry.matrix(self.kf["rotation"] if frame is None else frame)
        dots = np.abs(m.T @ self.view_dir)
        a = int(np.argmax(dots))
        return a if dots[a] >= np.cos(np.radians(FACING_DEG)) else None

    def _fit_view(self) -> None:
        """Seen along a box axis (the top view of an upright box), the two rings about the other
        axes are edge-on lines through the centre, on top of the face arrows: a resize drag grabbed
        a ring and turned the box (issue 22). Then that axis is left out of the gizmo (drei draws
        planes and rings only for pairs of active axes: the face-on square and ring stay), and the
        two face arrows that point at the camera are hidden."""
        if self.gizmo is None:
            return
        a = self.facing_axis()
        g = self.facing_axis(self._ring_frame()) if self._several() else a  # the gizmo's own frame
        try:
            self.gizmo.active_axes = tuple(g != j for j in range(3))
            for (axis, _sign), f in self.faces.items():
                f.visible = a != axis
        except RuntimeError:  # removed meanwhile (another thread)
            pass

    def remove(self) -> None:
        """Remove the gizmo and face arrows; nothing is selected or being dragged afterwards."""
        remove_all([h for h in (self.gizmo, *self.faces.values()) if h is not None])
        self.gizmo, self.faces = None, {}
        self.index = self.kf = None
        self.busy = False

    def face_handle(self, axis: int, sign: int):
        """The resize arrow of face (`axis` 0-2, `sign` +1/-1), or None when it is not shown."""
        return self.faces.get((axis, sign))

    # -- drags ------------------------------------------------------------------------------------
    async def _gizmo_cb(self, ev) -> None:
        if self.kf is None:
            return
        pos, wxyz = np.array(ev.target.position, float), tuple(map(float, ev.target.wxyz))
        if ev.phase == "start":
            self.busy = True
        with self._lock:
            self._pending.append(("gizmo", ev.phase, pos, wxyz))

    def _face_cb(self, axis: int, sign: int):
        async def cb(ev) -> None:
            if self.kf is None:
                return
            if ev.phase == "start":
                self.busy = True
            with self._lock:
                self._pending.append((("face", axis, sign), ev.phase, np.array(ev.target.position, float), None))
        return cb

    def step(self) -> None:
        """Apply the drag steps that arrived (the page's loop calls this)."""
        with self._lock:
            pending, self._pending = self._pending, []
        kf, i = self.kf, self.index
        if kf is None or i is None:
            return
        c0, r0, h0 = np.asarray(kf["center"], float), tuple(kf["rotation"]), np.asarray(kf["half_extents"], float)
        several, g0 = self._several(), self._ring_frame()
        for what, phase, pos, wxyz in pending:
            if what == "gizmo":
                self.boxes.preview_box(i, pos, r0 if several else wxyz, h0)
                for f in self.faces.values():
                    f.visible = phase == "end"
                if phase == "end":
                    self.busy = False
                    self._fit_view()
                    if several and geometry.angle_between(g0, wxyz) > 1e-4:  # the selected orientation alone
                        self.on_edit("orient", i, {"orientation": wxyz, "orientation_index": self.orientation})
                    elif several and np.linalg.norm(pos - c0) > 1e-5:
                        self.on_edit("move", i, {"center": pos.tolist()})
                    elif several:
                        self.kf = None
                    elif geometry.angle_between(r0, wxyz) > 1e-4:
                        turn = geometry.mul(wxyz, geometry.inverse(r0))
                        self.on_edit("rotate", i, {"rotation": wxyz,
                                                   "orientation": geometry.mul(turn, kf["orientation"])})
                    elif np.linalg.norm(pos - c0) > 1e-5:
                        self.on_edit("move", i, {"center": pos.tolist()})
                    else:
                        self.kf = None  # re-place the handles
            else:
                _, axis, sign = what
                c, h = geometry.drag_face(c0, r0, h0, axis, sign, pos)
                self.boxes.preview_box(i, c, r0, h)
                if self.gizmo is not None:
                    self.gizmo.visible = phase == "end"
                if phase == "end":
                    self.busy = False
                    self._fit_view()
                    if np.max(np.abs(h - h0)) > 1e-5:
                        self.on_edit("resize", i, {"center": c.tolist(), "half_extents": h.tolist()})
                    else:
                        self.kf = None
