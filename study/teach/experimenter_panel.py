"""The experimenter's panel: participant, condition, phase, remaining time; Next, Pause, notes.

Always visible at the top left. The remaining time turns amber at the 9-minute warning and
the panel says when teaching is locked (10 minutes). Notes are typed and logged with Enter.
"""

from __future__ import annotations

from mujoco.studio import messages
from mujoco.studio.dear_imgui import dear_imgui as imgui

from study.teach import ui
from study.teach.bridge import ActionSim
from study.teach.kinesthetic import TeachPanelBase
from study.teach.messages import TeachActionEvent

ACTIONS = ("next", "pause", "resume", "note")
CONDITION_NAMES = {"K": "Kinesthetic", "G": "GUI", "KG": "K-GUI"}
PANEL = (10.0, 30.0, 320.0, 212.0)


class ExperimenterSim(ActionSim):
    ACTIONS = ACTIONS

    def act(self, event: TeachActionEvent, s) -> None:
        if event.action == "next":
            s.next()
        elif event.action == "pause":
            s.pause()
        elif event.action == "resume":
            s.resume()
        elif event.action == "note" and event.text.strip():
            s.note(event.text.strip())


class ExperimenterPanel(TeachPanelBase):
    def __init__(self) -> None:
        super().__init__()
        self.note_text = ""

    @messages.handler
    def on_build_gui(self, _: messages.BuildGuiEvent) -> None:
        st = self.st
        io = imgui.GetIO()
        ui.MOUSE[:] = [io.MousePos.x, io.MousePos.y, io.DisplaySize.x, io.DisplaySize.y]
        ui.FRAMES[0] += 1
        if imgui.IsMouseDoubleClicked(imgui.MouseButton.Left):
            ui.FRAMES[1] += 1
        if io.WantCaptureMouse:
            ui.FRAMES[2] += 1
        if ui.begin("Session", "experimenter", *PANEL):
            self.build_session_gui(st)
        imgui.End()
        text = st.get("instructions") or ""
        if text and not st.get("survey"):
            if ui.begin("Your task", "instructions", 350.0, 30.0, 560.0, 110.0):
                imgui.TextWrapped(text)
            imgui.End()

    def build_session_gui(self, st: dict) -> None:
        if not st:
            imgui.TextUnformatted("Connecting to the session...")
            return
        cond = st.get("condition")
        imgui.TextUnformatted(f"Participant {st.get('participant')}   "
                              f"condition {CONDITION_NAMES.get(cond, cond or '-')} ({st.get('position') or '-'})")
        imgui.TextUnformatted(f"Task: {st.get('task')}   phase: {st.get('phase')}")
        rem = float(st.get("remaining_s", 0.0))
        if st.get("locked"):
            ui.colored(ui.RED, "Time is up: teaching is locked.")
        elif st.get("phase") == "teaching":
            text = f"Remaining time {ui.fmt_time(rem)}" + ("  (paused)" if st.get("paused") else "")
            ui.colored(ui.AMBER if st.get("warning") else ui.GREEN, text)
            if st.get("warning"):
                ui.colored(ui.AMBER, "One minute left.")
        w = (PANEL[2] - 30) / 2
        if ui.button("Next", "next", w, enabled=st.get("phase") != "done"):
            self.send("next")
        imgui.SameLine()
        paused = bool(st.get("paused"))
        if ui.button("Resume" if paused else "Pause", "pause", w, enabled=st.get("phase") == "teaching"):
            self.send("resume" if paused else "pause")
        imgui.PushItemWidth(PANEL[2] - 80)
        flags = int(imgui.InputTextFlags.EnterReturnsTrue)
        entered, self.note_text = imgui.InputText("Note##note", self.note_text, flags)
        imgui.PopItemWidth()
        if entered and self.note_text.strip():
            self.send("note", text=self.note_text)
            self.note_text = ""
        imgui.TextUnformatted(f"{st.get('notes', 0)} note(s) logged")
