"""The GUI editor: c-keyframes as boxes that can be selected, dragged, typed in and previewed.

Each c-keyframe occupies one mocap slot of the teaching model (`scene`): its body sits at the
box centre with the box's rotation. In the browser: double-click a box to select it (or click it
in the list), then hold Ctrl and drag with the right mouse button to move it, with the left to
rotate it (the hand orientation turns with the box). The panel gives numeric entry of centre
(m), size (cm, full side lengths), box rotation and hand orientation (roll/pitch/yaw, degrees),
and Create, Delete, Move up/down, Open/Close hand and Preview.

`GuiEditorSim` (sim thread): actions -> session calls; keeps the slots on the session's
c-keyframes; turns a finished drag of the selected slot into one "moved"/"rotated" edit; runs
Preview (plan on a worker thread, then the arm animates through the plan).
`GuiEditorPanel` (viewer thread): the panel, the selection by double-click, and the local pick
geoms sized like the boxes.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from mujoco.studio import messages
from mujoco.studio.dear_imgui import dear_imgui as imgui
from scipy.spatial.transform import Rotation

from study.teach import preview, scene, ui
from study.teach.bridge import ActionSim, TeachContext
from study.teach.kinesthetic import TeachPanelBase
from study.teach.messages import TeachActionEvent

ACTIONS = ("gui_create", "gui_select", "gui_set", "gui_delete", "gui_up", "gui_down", "gui_hand", "preview")


def rpy_deg(quat_wxyz) -> list[float]:
    return Rotation.from_quat(np.asarray(quat_wxyz, float), scalar_first=True).as_euler("xyz", degrees=True).tolist()


def quat_from_rpy_deg(rpy) -> np.ndarray:
    q = Rotation.from_euler("xyz", np.asarray(rpy, float), degrees=True).as_quat(scalar_first=True)
    return q if q[0] >= 0 else -q


class GuiEditorSim(ActionSim):
    ACTIONS = ACTIONS

    def __init__(self, ctx: TeachContext):
        super().__init__(ctx)
        self._dragged: set[int] = set()

    # -- actions ----------------------------------------------------------------------------
    def act(self, event: TeachActionEvent, s) -> None:
        i = event.index
        if event.action == "gui_create":
            s.gui_created()
        elif event.action == "gui_select":
            s.gui_selected(i)
        elif event.action == "gui_set":
            self._set(i, event.values)
        elif event.action == "gui_delete":
            s.gui_deleted(i)
        elif event.action == "gui_up":
            s.gui_reordered(i, i - 1)
        elif event.action == "gui_down":
            s.gui_reordered(i, i + 1)
        elif event.action == "gui_hand":
            s.gui_hand_toggled(i)
        elif event.action == "preview":
            self.request_preview()

    def _set(self, i: int, values: tuple) -> None:
        """values = (field, a, b, c): centre in m, size in cm (full sides), rotations in degrees."""
        field, *xyz = values
        v = np.asarray(xyz, float)
        s = self.ctx.session
        if field == "center":
            s.gui_changed(i, "moved", center=v)
        elif field == "size":
            s.gui_changed(i, "resized", half_extents=v / 200.0)
        elif field == "box_rpy":
            s.gui_changed(i, "rotated", rotation=quat_from_rpy_deg(v))
        elif field == "hand_rpy":
            s.gui_changed(i, "rotated", orientation=quat_from_rpy_deg(v))

    def request_preview(self) -> bool:
        self.ctx.playback = None
        return bool(self.ctx.session.request_preview())

    # -- each step --------------------------------------------------------------------------
    @messages.handler(priority=messages.Priority.USER + 1)
    def on_step(self, event: messages.StepEvent) -> None:
        tm = self.ctx.tm
        if tm is None or event.model is not tm.model:
            return
        plan = self.ctx.session.take_plan()
        if plan is not None:
            pb = preview.playback(plan)
            if pb is not None:
                pb["t0"] = time.monotonic()
                self.ctx.playback = pb
        self._slots(tm, event.data)

    def _slots(self, tm: scene.TeachModel, d: mujoco.MjData) -> None:
        st = self.ctx.state()
        kfs = st["keyframes"]
        sel = st["selected"]
        if st["mode"] == "gui" and 0 <= sel < len(kfs) and sel < scene.POOL:
            m = int(tm.slot_mocap[sel])
            if self.ctx.dragging(m):
                self._dragged.add(sel)  # leave it where the viewer drags it
                self._place(tm, d, kfs, [i for i in range(len(kfs)) if i != sel])
                return
            if sel in self._dragged:
                self._dragged.discard(sel)
                self._commit_drag(sel, kfs[sel], d.mocap_pos[m].copy(), d.mocap_quat[m].copy())
                self.ctx.invalidate(action=True)
                st = self.ctx.state()
        else:
            self._dragged.clear()
        self._place(tm, d, st["keyframes"], range(len(st["keyframes"])))

    def _commit_drag(self, sel: int, k: dict, pos: np.ndarray, quat: np.ndarray) -> None:
        """One edit per finished drag: "moved" if the centre changed, "rotated" if the rotation did."""
        if np.linalg.norm(pos - k["center"]) > 1e-6:
            self.ctx.session.gui_changed(sel, "moved", center=pos)
        if 1.0 - abs(float(np.dot(quat, k["rotation"]))) > 1e-9:
            quat = quat / np.linalg.norm(quat)
            turn = Rotation.from_quat(quat, scalar_first=True) * Rotation.from_quat(
                np.asarray(k["rotation"]), scalar_first=True).inv()
            orient = (turn * Rotation.from_quat(np.asarray(k["orientation"]), scalar_first=True)).as_quat(
                scalar_first=True)
            self.ctx.session.gui_changed(sel, "rotated", rotation=quat, orientation=orient)

    @staticmethod
    def _place(tm: scene.TeachModel, d: mujoco.MjData, kfs: list, indices) -> None:
        used = set()
        for i in indices:
            if i >= scene.POOL:
                continue
            m = tm.slot_mocap[i]
            d.mocap_pos[m] = kfs[i]["center"]
            d.mocap_quat[m] = kfs[i]["rotation"]
            used.add(i)
        for i in range(len(kfs), scene.POOL):
            d.mocap_pos[tm.slot_mocap[i]] = scene.PARK_POS - [0, 0, i * 0.1]
            d.mocap_quat[tm.slot_mocap[i]] = [1, 0, 0, 0]


PANEL = (10.0, 250.0, 330.0, 500.0)


class GuiEditorPanel(TeachPanelBase):
    def __init__(self) -> None:
        super().__init__()
        self.slot_bodies: list[int] = []
        self.slot_geoms: list[int] = []
        self._last_pick = 0

    @messages.handler
    def on_post_model(self, event: messages.PostModelEvent) -> None:
        m = event.model
        self.slot_bodies, self.slot_geoms = [], []
        for i in range(scene.POOL):
            try:
                self.slot_bodies.append(m.body(f"teach_ckf_{i}").id)
                self.slot_geoms.append(m.geom(f"teach_ckf_{i}_pick").id)
            except KeyError:
                break
        self._last_pick = 0

    @messages.handler
    def on_update(self, _: messages.UpdateEvent) -> None:
        v = self.viewer
        if v.model is None or not self.slot_geoms:
            return
        kfs = self.st.get("keyframes", [])
        for i, g in enumerate(self.slot_geoms):
            v.model.geom_size[g] = kfs[i]["half_extents"] if i < len(kfs) else (0.005, 0.005, 0.005)
            v.model.geom_rgba[g, 3] = 0.01
        sel_body = int(v.perturb.select)
        if sel_body != self._last_pick:
            self._last_pick = sel_body
            if sel_body in self.slot_bodies and self.st.get("mode") == "gui":
                i = self.slot_bodies.index(sel_body)
                if i < len(kfs) and i != self.st.get("selected"):
                    self.send("gui_select", i)

    @messages.handler
    def on_build_gui(self, _: messages.BuildGuiEvent) -> None:
        st = self.st
        if st.get("mode") != "gui":
            return
        if ui.begin("C-keyframe editor", "gui_editor", *PANEL):
            self.build_editor_gui(st)
        imgui.End()

    def build_editor_gui(self, st: dict) -> None:
        kfs = st.get("keyframes", [])
        sel = st.get("selected", -1)
        has = 0 <= sel < len(kfs)
        bw = (PANEL[2] - 30) / 2
        if ui.button("Create", "gui_create", bw):
            self.send("gui_create")
        imgui.SameLine()
        if ui.button("Delete", "gui_delete", bw, enabled=has):
            self.send("gui_delete", sel)
        if ui.button("Move up", "gui_up", bw, enabled=has and sel > 0):
            self.send("gui_up", sel)
        imgui.SameLine()
        if ui.button("Move down", "gui_down", bw, enabled=has and sel < len(kfs) - 1):
            self.send("gui_down", sel)
        hand = kfs[sel]["hand"] if has else "open"
        if ui.button("Close hand" if hand == "open" else "Open hand", "gui_hand", bw, enabled=has):
            self.send("gui_hand", sel)
        imgui.SameLine()
        pv = st.get("preview") or {}
        planning = pv.get("status") == "planning"
        if ui.button("Planning..." if planning else "Preview", "preview", bw, enabled=bool(kfs) and not planning):
            self.send("preview")
        imgui.Separator()
        for i, k in enumerate(kfs):
            c = k["center"]
            size = " x ".join(f"{200 * h:.0f}" for h in k["half_extents"])
            label = f"{i + 1}. ({c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f}) m  {size} cm  {k['hand']}###kf{i}"
            if imgui.Selectable(label, i == sel):
                self.send("gui_select", i)
        if not kfs:
            imgui.TextWrapped("No c-keyframes yet. Press Create to add one in front of the robot.")
        imgui.Separator()
        if has:
            k = kfs[sel]
            imgui.TextUnformatted(f"C-keyframe {sel + 1} (type a number, then Enter)")
            self._triple("Centre (m)", "center", sel, k["center"], "%.3f")
            self._triple("Size (cm)", "size", sel, [200 * h for h in k["half_extents"]], "%.1f")
            self._triple("Box rotation (deg)", "box_rpy", sel, rpy_deg(k["rotation"]), "%.0f")
            self._triple("Hand orientation (deg)", "hand_rpy", sel, rpy_deg(k["orientation"]), "%.0f")
        self._preview_gui(pv)

    def _triple(self, title: str, field: str, index: int, values, fmt: str) -> None:
        imgui.TextUnformatted(title)
        flags = int(imgui.InputTextFlags.EnterReturnsTrue) | int(imgui.InputTextFlags.AutoSelectAll)
        vals = [float(x) for x in values]
        for j, axis in enumerate("xyz" if field in ("center", "size") else ("roll", "pitch", "yaw")):
            if j:
                imgui.SameLine()
            imgui.PushItemWidth(90)
            changed, new = imgui.InputFloat(f"##{field}_{j}", vals[j], 0.0, 0.0, fmt, flags)
            ui.remember(f"{field}_{j}")
            imgui.PopItemWidth()
            if changed and abs(new - vals[j]) > 1e-9:
                vals[j] = new
                self.send("gui_set", index, (field, *vals))

    def _preview_gui(self, pv: dict) -> None:
        status = pv.get("status")
        if status == "planning":
            ui.colored(ui.AMBER, "Planning the skill...")
        elif status == "error":
            ui.colored(ui.AMBER, pv.get("message", ""))
        elif status == "done":
            outcomes = pv.get("keyframes") or []
            if pv.get("success"):
                ui.colored(ui.GREEN, "Preview: the skill can be executed.")
            else:
                ui.colored(ui.RED, "Preview: the skill fails.")
            for o in outcomes:
                if isinstance(o, dict) and not o.get("success", True):
                    imgui.TextWrapped(f"C-keyframe {int(o.get('index', 0)) + 1}: {o.get('reason', 'failed')}")
