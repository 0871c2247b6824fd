"""The replay's event rows and feedback plots: /session, /survey and /experimenter records become
TextLog rows; /feedback results become the feedback/training_score and feedback/planned Scalars and
a row naming the failing practice scenes, beside the sentence the participant saw."""

from __future__ import annotations

from study.log.records import ExperimenterRecord, FeedbackRecord, SessionRecord, SurveyRecord
from study.replay.canvas import Canvas


class EventsDrawer:
    """Draws the records that are words (and the feedback's two numbers) rather than geometry."""

    def __init__(self, canvas: Canvas):
        self.canvas, self.out = canvas, canvas.out

    def on_session(self, m: SessionRecord, st=None) -> None:
        """The session's start (participant, order, tasks), interruption, resume or end."""
        ev = m.event
        row = self.canvas.text_row
        if ev == "start":
            a = m.assignment or {}
            order, tasks = a.get("order") or [], a.get("tasks") or []
            sim = " (simulated)" if m.simulated else ""
            row("events/session", f"session start: participant {m.participant}{sim}, "
                                  f"order {'-'.join(order)}, tasks {', '.join(tasks)}")
        elif ev == "interrupted":
            gap = m.gap
            row("events/session", f"session interrupted (the log resumes after a gap): {gap}", "WARN")
        elif ev == "resume":
            row("events/session", f"session resumed (segment {m.segment})", "WARN")
        else:
            row("events/session", f"session {ev}")

    def on_feedback(self, m: FeedbackRecord, st=None) -> None:
        """Live feedback as plots: the training score over the teaching time, and which practice
        scenes fail (their names) beside the sentence the participant saw."""
        import rerun as rr

        row = self.canvas.text_row
        if m.event == "result":
            for path, v in (("feedback/training_score", m.n_ok), ("feedback/planned", m.n_planned)):
                if isinstance(v, (int, float)):
                    self.out.log(path, rr.Scalars([float(v)]))
            failing = [sc for sc in (m.scenes or []) if isinstance(sc, dict) and not sc.get("task_done")]
            names = "; ".join(f"{sc.get('environment', '?')}"
                              + (f" (c-keyframe {sc['keyframe'] + 1})" if isinstance(sc.get("keyframe"), int) else "")
                              + (f": {sc['reason']}" if sc.get("reason") else "") for sc in failing)
            row("feedback/failing_scenes",
                f"{m.n_ok}/{m.n_total} practice scenes work" + (f"; failing: {names}" if names else ""),
                "WARN" if failing else "INFO")
            row("events/feedback", m.message or f"training score {m.n_ok}/{m.n_total}")
        elif m.event == "look":
            row("events/feedback", f"looked at practice scene {m.environment}")
        elif m.event == "error":
            row("events/feedback", f"feedback failed: {m.error}", "WARN")
        else:
            row("events/feedback", f"feedback {m.event}" + (f": {m.why}" if m.why else ""))

    def on_survey(self, m: SurveyRecord, st=None) -> None:
        """One survey answer."""
        self.canvas.text_row("events/survey", f"{m.instrument} {m.question_id}: {m.answer!r}"
                                              + (f" ({m.condition})" if m.condition else ""))

    def on_experimenter(self, m: ExperimenterRecord, st=None) -> None:
        """An experimenter's action or note."""
        text = m.text
        self.canvas.text_row("events/experimenter", f"experimenter {m.event}" + (f": {text}" if text else ""))
