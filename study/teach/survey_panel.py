"""Survey questions answered in the browser (Likert scales as buttons, choices, free text)."""

from __future__ import annotations

from mujoco.studio import messages
from mujoco.studio.dear_imgui import dear_imgui as imgui

from study.teach import ui
from study.teach.bridge import ActionSim
from study.teach.kinesthetic import TeachPanelBase
from study.teach.messages import TeachActionEvent

PANEL = (360.0, 200.0, 560.0, 260.0)


class SurveySim(ActionSim):
    ACTIONS = ("survey_answer",)

    def act(self, event: TeachActionEvent, s) -> None:
        qid, answer = event.values[0], (event.values[1] if len(event.values) > 1 else None)
        s.survey_answer(qid, answer)


class SurveyPanel(TeachPanelBase):
    def __init__(self) -> None:
        super().__init__()
        self.text = ""

    @messages.handler
    def on_build_gui(self, _: messages.BuildGuiEvent) -> None:
        qs = self.st.get("survey") or []
        if not qs:
            return
        if ui.begin("Questionnaire", "survey", *PANEL):
            self.build_question_gui(qs[0], len(qs))
        imgui.End()

    def build_question_gui(self, q: dict, left: int) -> None:
        imgui.TextWrapped(q["text"])
        imgui.Separator()
        if q["kind"] == "likert":
            lo, hi, step = int(q["low"]), int(q["high"]), int(q.get("step", 1))
            labels = q.get("labels") or ["", ""]
            if labels[0]:
                imgui.TextUnformatted(f"{lo} = {labels[0]},  {hi} = {labels[1]}")
            values = list(range(lo, hi + 1, step))
            if len(values) > 11:
                values = list(range(lo, hi + 1, max(step, (hi - lo) // 10)))
            for j, v in enumerate(values):
                if j:
                    imgui.SameLine()
                if ui.button(str(v), f"likert_{v}", 40):
                    self.send("survey_answer", values=(q["id"], v))
        elif q["kind"] == "choice":
            for c in q.get("choices") or []:
                if ui.button(c, f"choice_{c}", 160):
                    self.send("survey_answer", values=(q["id"], c))
        else:
            _, self.text = imgui.InputTextMultiline("##answer", self.text, imgui.Vec2(PANEL[2] - 20, 120))
            if ui.button("Submit", "submit_text", 120):
                self.send("survey_answer", values=(q["id"], self.text))
                self.text = ""
        if ui.button("Skip", "skip", 80):
            self.send("survey_answer", values=(q["id"], None))
        imgui.TextUnformatted(f"{left} question(s) left")
