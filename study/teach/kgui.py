"""K-GUI: teach with demonstrations first, then the learned skill opens in the GUI editor.

In condition KG the kinesthetic panel gets one more button, "Edit the learned skill in the GUI":
the session ends any open demonstration, logs the learned skill as the pre-edit skill
(`/skill` reason "pre_edit") and switches the mode to the GUI editor with that skill.
"""

from __future__ import annotations

from mujoco.studio import messages
from mujoco.studio.dear_imgui import dear_imgui as imgui

from study.teach import kinesthetic, ui
from study.teach.bridge import ActionSim
from study.teach.messages import TeachActionEvent


class KguiSim(ActionSim):
    ACTIONS = ("open_in_editor",)

    def act(self, event: TeachActionEvent, s) -> None:
        s.open_in_editor()


class KguiPanel(kinesthetic.TeachPanelBase):
    @messages.handler
    def on_build_gui(self, _: messages.BuildGuiEvent) -> None:
        st = self.st
        if st.get("condition") != "KG" or st.get("mode") != "kinesthetic":
            return
        x, y, w, h = kinesthetic.PANEL
        if ui.begin("K-GUI", "kgui", x, y + h + 8, w, 90):
            imgui.TextWrapped("When your demonstrations are done, correct the learned skill in the GUI.")
            if ui.button("Edit the learned skill in the GUI", "open_in_editor", w - 20,
                         enabled=bool(st.get("demonstrations"))):
                self.send("open_in_editor")
        imgui.End()
