"""The experimenter's page: a second page, on its own port, that needs the token printed in the
terminal (`?token=...`; the request filter in `security` refuses it without).

It shows the participant, the condition order (by name), the phase, the condition and task, the
teaching time left (amber from the warning, red when locked), whether the participant's tab is
connected; and has the controls the participant's page must not: Start / Next (during teaching
Next asks for confirmation first), Pause / Resume of the teaching timer, and notes for the log.
"""

from __future__ import annotations

import html
from study import runner as R
from study.teach.host import ExperimenterHost
from study.teach.page import fmt_time

NEXT_LABELS = {"introduction": "Start: go to the first practice", "practice": "Next: start the timed teaching",
               "teaching": "Next: end teaching now…", "before_survey": "Next: go to the first practice",
               "survey": "Next: go on", "final_survey": "Next: finish the session",
               "done": "The session is complete"}


class ExperimenterPage:
    """The experimenter's controls and status on the token-guarded page (module docstring)."""

    def __init__(self, server, fe: ExperimenterHost):
        self.fe = fe
        gui = server.gui
        self.gui = gui
        self._status = ""
        self.status = gui.add_html("")
        self.b_next = gui.add_button(NEXT_LABELS["introduction"], color="blue", icon="player-track-next")
        self.b_pause = gui.add_button("Pause the teaching timer", icon="player-pause")
        self.b_resume = gui.add_button("Resume the teaching timer", icon="player-play", visible=False)
        self.note = gui.add_text("Note for the log", "")
        self.b_note = gui.add_button("Log this note", icon="pencil")
        self.feedback = gui.add_markdown("")
        self.b_next.on_click(lambda ev: self._next())
        self.b_pause.on_click(lambda ev: self._do(R.Pause()))
        self.b_resume.on_click(lambda ev: self._do(R.Resume()))
        self.b_note.on_click(lambda ev: self._note())
        self.modal = None

    def _do(self, ev) -> bool:
        ok, why = self.fe.act_experimenter(ev)
        self.feedback.content = "" if ok else f"Refused: {why}"
        return ok

    def _next(self) -> None:
        v = self.fe.view
        if v["phase"] != "teaching":
            self._do(R.Next())
            return
        if self.modal is not None:
            return
        name = self.fe.condition_name(v.get("condition"))
        with self.gui.add_modal("End teaching now?") as modal:
            self.modal = modal
            self.gui.add_markdown(f"The participant still has **{fmt_time(v.get('remaining_s'))}** of teaching "
                                  f"time for **{html.escape(name)}** ({v.get('task')}). Ending it now cannot be "
                                  "undone; their skill is saved as it is.")
            yes = self.gui.add_button("Yes, end teaching now", color="red")
            no = self.gui.add_button("Cancel")

        def close() -> None:
            modal.close()
            self.modal = None

        def confirm(_ev) -> None:
            close()
            self._do(R.Next())

        yes.on_click(confirm)
        no.on_click(lambda _ev: close())

    def _note(self) -> None:
        text = self.note.value.strip()
        if text and self._do(R.Note(text)):
            self.note.value = ""
            self.feedback.content = "Note logged."

    def update(self, v: dict) -> None:
        """Redraw the status (participant, order, phase, condition, time left, the tab) and the
        controls' labels and states from view `v`."""
        phase = v["phase"]
        names = [f"{i + 1}. {html.escape(self.fe.condition_name(c))}" for i, c in enumerate(v.get("order") or [])]
        rows = [("Participant", html.escape(str(v.get("participant")))), ("Order", " → ".join(names)),
                ("Phase", html.escape(phase))]
        if v.get("condition"):
            rows.append(("Condition", f"{html.escape(self.fe.condition_name(v['condition']))} "
                                      f"(position {v.get('position')})"))
            rows.append(("Task", html.escape(str(v.get("task")))))
        color = "#e8f0fe"
        if phase == "teaching":
            state = "paused" if v.get("paused") else ("locked" if v.get("locked") else "running")
            rows.append(("Time left", f"<b>{fmt_time(v.get('remaining_s'))}</b> ({state})"))
            if v.get("warned"):
                color = "#fff3cd"
        if v.get("locked"):
            color = "#f8d7da"
        if phase in ("before_survey", "survey", "final_survey"):
            qs = v.get("questions") or []
            answered = sum(1 for q in qs if (v.get("answers") or {}).get(q["id"]) is not None)
            rows.append(("Answers", f"{answered} of {len(qs)} questions"))
        fb = v.get("feedback_result") if v.get("feedback") == "robustness" else None
        if fb:  # live robustness feedback: the participant's current training score
            rows.append(("Feedback", f"works in {fb.get('n_ok')} of {fb.get('n_total')} practice scenes"
                                     + (" (checking a change)" if fb.get("pending") or not fb.get("current") else "")))
        rows.append(("Participant page", "connected" if self.fe.controller_connected() else
                     "<b>not connected</b>: open " + html.escape(self.fe.url or "")))
        body = "".join(f"<tr><td style='padding-right:10px;color:#555'>{k}</td><td>{val}</td></tr>" for k, val in rows)
        content = f"<div style='background:{color};padding:8px;border-radius:6px'><table>{body}</table></div>"
        if content != self._status:
            self._status = content
            self.status.content = content
        label = NEXT_LABELS.get(phase, "Next")
        if phase == "introduction" and self.fe.runner.protocol.surveys_before:
            label = "Start: go to the first questions"
        self.b_next.label = label
        self.b_next.disabled = phase == "done"
        paused = bool(v.get("paused"))
        self.b_pause.visible = not paused
        self.b_resume.visible = paused
        self.b_pause.disabled = phase != "teaching" or bool(v.get("locked"))
