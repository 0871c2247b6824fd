"""K-GUI: teach with demonstrations first, then the learned skill opens in the GUI editor.

In condition KG the kinesthetic panel gets one more button, "Edit the learned skill in the GUI":
the session ends any open demonstration, logs the learned skill as the pre-edit skill
(`/skill` reason "pre_edit") and switches the mode to the GUI editor with that skill.
"""

from __future__ import annotations

from mujoco.studio import messages, plugin
from mujoco.studio.dear_imgui import dear_imgui as imgui

from study.teach import kinesthetic, ui
from study.teach.bridge import TeachContext
from study.teach.messages import TeachActionEvent


class KguiSim(plugin.SimPlugin):
    def __init__(self, ctx: TeachContext):
        self.ctx = ctx

    @messages.handler
    def on_action(self, event: TeachActionEvent) -> bool | None:
        if event.action != "open_in_editor":
            return None
        self.ctx.session.open_in_editor()
        self.ctx.invalidate(action=True)
        return True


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
