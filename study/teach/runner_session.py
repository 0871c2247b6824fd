"""Adapts `study.runner.Runner` to what the teaching plugins call (`bridge.TeachSessionProtocol`).

Every action becomes one of the runner's typed events (`runner.handle(...)`); the runner decides
whether it is allowed, logs it and owns the state. A rejected event (`EventRejected`) is shown to
the participant as a message, never raised into the viewer. The panels' state is computed from
`runner.view()` on every call (the recorded keyframes of each demonstration, drawn as markers,
come from the view too); the only thing kept here is derived from the runner's notices: the
latest preview result (for the animation and the failure message), which the log also has.

While the experimenter has paused the teaching timer, the runner refuses teaching actions
(`runner.PAUSED_MESSAGE`), for every front end alike; the refusal becomes the panel's message.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from study import runner as R

#: the runner's mode names -> the panel shown
_MODES = {"kinesthetic": "kinesthetic", "gui": "gui", "kgui": "kinesthetic"}
PAUSED_MESSAGE = R.PAUSED_MESSAGE


class RunnerSession:
    def __init__(self, runner: R.Runner):
        self.runner = runner
        self._lock = threading.Lock()
        self.message = ""
        self._message_t = 0.0
        self._phase_key: tuple = ()
        self._preview: dict | None = None
        self._new_plan: dict | None = None
        runner.subscribe(self._on_notice)

    # -- plumbing -------------------------------------------------------------------------
    def _on_notice(self, notice: R.Notice) -> None:
        with self._lock:
            if notice.kind == "preview_started":
                self._preview = {"status": "planning", **notice.data}
            elif notice.kind == "preview_result":
                plan = notice.data.get("plan")
                if plan is None:
                    self._preview = {"status": "error", "message": notice.data.get("error") or "preview failed"}
                else:
                    self._preview = {"status": "done", "success": plan.get("success"),
                                     "keyframes": plan.get("keyframes"), "reason": plan.get("reason")}
                    self._new_plan = plan
            elif notice.kind == "skill":
                self._preview = None if (self._preview or {}).get("status") != "planning" else self._preview

    def _do(self, event: Any) -> bool:
        try:
            self.runner.handle(event)
            return True
        except R.EventRejected as e:
            self.message, self._message_t = str(e), time.monotonic()
            return False

    def _teach(self, event: Any) -> bool:
        """A teaching action (kinesthetic, editor, preview); the runner refuses it while paused."""
        return self._do(event)

    def close(self) -> None:
        self.runner.close()

    # -- timers and state -----------------------------------------------------------------
    def tick(self) -> None:
        if not self.runner.done:
            self.runner.tick()

    def state(self) -> dict[str, Any]:
        v = self.runner.view()
        key = (v["phase"], v["position"], v["condition"])
        if key != self._phase_key:
            self._phase_key = key
            with self._lock:
                self._preview = None
        teaching = v["phase"] in ("practice", "teaching") and not v["locked"] and not v["done"]
        mode = ""
        if teaching and v["mode"]:
            mode = "gui" if (v["mode"] == "gui" or v["editor_open"]) else _MODES.get(v["mode"], "")
        skill = v.get("skill") or {}
        completed = v.get("demonstration_keyframes") or []
        current = v.get("current_demonstration")
        demos = [len(d) for d in completed] + ([len(current)] if current is not None else [])
        recorded = [{**k, "demo": i, "current": False} for i, d in enumerate(completed) for k in d]
        recorded += [{**k, "demo": len(completed), "current": True} for k in current or []]
        answered = set(v.get("answers") or {})
        msg = self.message if time.monotonic() - self._message_t < 8.0 else ""
        with self._lock:
            preview = dict(self._preview) if self._preview else None
        if msg and (preview is None or preview.get("status") != "planning"):
            preview = {"status": "error", "message": msg}
        rem = v.get("remaining_s")
        return {
            "participant": v["participant"], "condition": v["condition"], "task": v["task"] or "practice",
            "position": v["position"], "phase": v["phase"], "mode": mode,
            "kgui": v["mode"] == "kgui", "instructions": v.get("instructions", ""),
            "elapsed_s": v.get("elapsed_s") or 0.0, "remaining_s": rem if rem is not None else 0.0,
            "timed": v["phase"] == "teaching",
            "warning": v["warned"], "locked": v["locked"], "paused": v["paused"],
            "demonstrations": demos, "demo_open": current is not None,
            "recorded": recorded, "hand": v.get("hand") or "open",
            "keyframes": skill.get("keyframes", []),
            "selected": v["selected"] if v["selected"] is not None else -1,
            "preview": preview, "notes": 0,
            "survey": [q for q in v.get("questions", []) if q["id"] not in answered],
            "done": v["done"],
        }

    # -- kinesthetic ----------------------------------------------------------------------
    def demonstration_started(self) -> bool:
        return self._teach(R.DemonstrationStarted())

    def keyframe_recorded(self, position, orientation, qpos) -> bool:
        return self._teach(R.KeyframeRecorded([float(x) for x in position], [float(x) for x in orientation],
                                              qpos=[float(x) for x in qpos]))

    def demonstration_ended(self) -> bool:
        return self._teach(R.DemonstrationEnded())

    def demonstration_discarded(self) -> bool:
        return self._teach(R.DemonstrationDiscarded())

    def hand_toggled(self) -> str:
        self._teach(R.HandToggled())
        return self.runner.view().get("hand") or "open"

    def open_in_editor(self) -> bool:
        return self._teach(R.OpenEditor())

    # -- GUI ------------------------------------------------------------------------------
    def gui_created(self, keyframe=None) -> int:
        ok = self._teach(R.GuiCreate() if keyframe is None else R.GuiCreate(
            center=list(keyframe.center), half_extents=list(keyframe.half_extents),
            rotation=list(keyframe.rotation), orientation=list(keyframe.orientation), hand=keyframe.hand))
        return int(self.runner.view()["selected"] or 0) if ok else -1

    def gui_selected(self, index: int) -> bool:
        return self._do(R.GuiSelect(index))  # selecting changes nothing

    def gui_changed(self, index: int, event: str, **changes: Any) -> bool:
        lst = {k: [float(x) for x in v] for k, v in changes.items()}
        if event == "moved":
            return self._teach(R.GuiMove(lst["center"], index=index))
        if event == "resized":
            return self._teach(R.GuiResize(lst["half_extents"], index=index))
        if event == "rotated":
            return self._teach(R.GuiRotate(rotation=lst.get("rotation"), orientation=lst.get("orientation"),
                                           index=index))
        raise ValueError(f"unknown change {event!r}")

    def gui_deleted(self, index: int) -> bool:
        return self._teach(R.GuiDelete(index))

    def gui_reordered(self, index: int, to_index: int) -> bool:
        return self._teach(R.GuiReorder(index, to_index))

    def gui_hand_toggled(self, index: int) -> bool:
        return self._teach(R.HandToggled(index=index))

    # -- preview --------------------------------------------------------------------------
    def request_preview(self) -> bool:
        return self._teach(R.PreviewRequest())

    def take_plan(self) -> dict | None:
        with self._lock:
            plan, self._new_plan = self._new_plan, None
            return plan

    def wait_preview(self, timeout: float = 60.0) -> None:
        self.runner.wait_preview(timeout)

    def robot_state(self, qpos, hand: str) -> None:
        try:
            self.runner.handle(R.RobotState([float(x) for x in qpos], hand))
        except R.EventRejected:
            pass

    # -- experimenter and survey ----------------------------------------------------------
    def next(self) -> None:
        self._do(R.Next())

    def pause(self) -> None:
        self._do(R.Pause())

    def resume(self) -> None:
        self._do(R.Resume())

    def note(self, text: str) -> None:
        self._do(R.Note(text))

    def survey_answer(self, question_id: str, answer: Any) -> None:
        self._do(R.SurveyAnswer(question_id, answer))
