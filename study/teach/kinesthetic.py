"""Kinesthetic teaching: guide the compliant Jaco with the mouse and record keyframes.

The participant double-clicks the orange ball between the fingers, then holds Ctrl and drags with the
right mouse button (moves) or the left (rotates); the arm follows (see `scene_plugin`). Buttons:
New demonstration, Record keyframe, Open/Close hand, End demonstration, Discard demonstration.
Recorded keyframes are drawn as small markers by `overlay`, from the runner's view.

`KinestheticSim` (sim thread) turns the buttons' `TeachActionEvent`s into session calls, reading
the tool pose from the sim's own data; `KinestheticPanel` (viewer thread) is the panel.
"""

from __future__ import annotations

from mujoco.studio import messages, plugin
from mujoco.studio.dear_imgui import dear_imgui as imgui

from study.teach import ui
from study.teach.bridge import ActionSim
from study.teach.messages import TeachActionEvent, TeachSnapshot

ACTIONS = ("new_demo", "record_keyframe", "toggle_hand", "end_demo", "discard_demo")


class KinestheticSim(ActionSim):
    ACTIONS = ACTIONS

    def act(self, event: TeachActionEvent, s) -> None:
        if event.action == "new_demo":
            s.demonstration_started()
        elif event.action == "record_keyframe":
            tm, d = self.ctx.tm, self.handle.data
            if tm is not None and d is not None:
                pos, quat = tm.tool_pose(d)
                s.keyframe_recorded(pos, quat, d.qpos[tm.arm_qpos_adr])
        elif event.action == "toggle_hand":
            s.hand_toggled()
        elif event.action == "end_demo":
            s.demonstration_ended()
        elif event.action == "discard_demo":
            s.demonstration_discarded()


class TeachPanelBase(plugin.ViewerPlugin):
    """Keeps the latest session state for a panel."""

    def __init__(self) -> None:
        self.st: dict = {}

    @messages.handler
    def on_teach_snapshot(self, snap: TeachSnapshot) -> None:
        self.st = snap.state

    def send(self, action: str, index: int = -1, values: tuple = (), text: str = "") -> None:
        self.viewer.send_to_sim(TeachActionEvent(action, index, tuple(values), text))


PANEL = (10.0, 250.0, 320.0, 420.0)


class KinestheticPanel(TeachPanelBase):
    @messages.handler
    def on_build_gui(self, _: messages.BuildGuiEvent) -> None:
        st = self.st
        if st.get("mode") != "kinesthetic":
            return
        if ui.begin("Kinesthetic teaching", "kinesthetic", *PANEL):
            self.build_panel_gui(st)
        imgui.End()

    def build_panel_gui(self, st: dict) -> None:
        w = PANEL[2] - 20
        imgui.TextWrapped("Move the arm: double-click the orange ball between the fingers, then hold "
                          "Ctrl and drag with the right mouse button (move) or left button (rotate).")
        imgui.Separator()
        demos = st.get("demonstrations", [])
        open_ = st.get("demo_open", False)
        if open_:
            ui.colored(ui.GREEN, f"Demonstration {len(demos)}: {demos[-1] if demos else 0} keyframes")
        else:
            imgui.TextUnformatted(f"{len(demos)} demonstration(s) recorded")
        if ui.button("New demonstration", "new_demo", w):
            self.send("new_demo")
        if ui.button("Record keyframe", "record_keyframe", w):
            self.send("record_keyframe")
        hand = st.get("hand", "open")
        if ui.button("Close hand" if hand == "open" else "Open hand", "toggle_hand", w):
            self.send("toggle_hand")
        if ui.button("End demonstration", "end_demo", w, enabled=open_):
            self.send("end_demo")
        if ui.button("Discard demonstration", "discard_demo", w, enabled=open_):
            self.send("discard_demo")
        imgui.Separator()
        imgui.TextUnformatted(f"Hand: {hand}")
        for i, n in enumerate(demos):
            imgui.TextUnformatted(f"  demo {i + 1}: {n} keyframes")
        n_ckf = len(st.get("keyframes", []))
        if n_ckf:
            imgui.TextUnformatted(f"Skill learned so far: {n_ckf} c-keyframes (blue boxes)")
        pv = st.get("preview") or {}
        if pv.get("status") == "error":
            ui.colored(ui.AMBER, pv.get("message", ""))
