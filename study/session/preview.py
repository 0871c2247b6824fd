"""Previews: plan the participant's skill with the real planner, in the background or inline.

One preview at a time. `Previewer.request(...)` returns the /preview "request" record and starts
planning ("thread": a background thread, for the browser; "sync": inline, for simulations);
when the plan is done `on_result(request, result_fields)` is called (from the thread), and the
runner logs and announces it. A planner failure is a result with an error, never an exception.
"""

from __future__ import annotations

import hashlib
import threading
import time
from typing import Callable

from ckf.skill import Skill
from study.session.events import EventRejected

PREVIEW_MODES = ("thread", "sync", "off")


def plan_preview(skill: Skill, task: str, seed: int) -> dict:
    """The result fields of a preview: plan (dict or None), error (text or None), planning time."""
    t0 = time.perf_counter()
    plan_dict, error = None, None
    if not skill.keyframes:
        error = "the skill has no c-keyframes yet"
    else:
        try:
            from ckf.planning import plan_skill
            plan_dict = plan_skill(skill, task, seed=seed).to_dict()
        except ImportError as e:
            error = f"planning is not available: {e}"
        except Exception as e:  # a planner failure is reported, never fatal to the session
            error = f"{type(e).__name__}: {e}"
    return {"plan": plan_dict, "error": error, "planning_time_s": round(time.perf_counter() - t0, 4)}


class Previewer:
    def __init__(self, mode: str, participant: str, on_result: Callable[[dict, dict], None]):
        if mode not in PREVIEW_MODES:
            raise ValueError("preview must be 'thread', 'sync' or 'off'")
        self.mode, self.participant, self.on_result = mode, participant, on_result
        self.count = 0  # previews requested in this session (request ids; continued on resume)
        self.pending: dict | None = None
        self._thread: threading.Thread | None = None

    def check(self) -> None:
        """EventRejected unless a preview can be requested now."""
        if self.mode == "off":
            raise EventRejected("preview is turned off for this session")
        if self.pending is not None:
            raise EventRejected("a preview is already being planned")

    def seed_for(self, request_id: int) -> int:
        return int(hashlib.sha256(f"{self.participant}:{request_id}".encode()).hexdigest()[:8], 16)

    def request(self, skill: Skill, context: dict, seed: int | None) -> dict:
        """The "request" record (condition, position, task, phase from `context`); planning starts
        with `start(skill, request)` once the runner has logged it."""
        self.check()
        self.count += 1
        seed = seed if seed is not None else self.seed_for(self.count)
        self.pending = {"event": "request", **{k: v for k, v in context.items() if k != "phase"},
                        "skill_hash": skill.content_hash(), "request_id": self.count, "seed": seed,
                        "phase": context.get("phase")}
        return self.pending

    def start(self, skill: Skill, request: dict) -> None:
        if self.mode == "sync":
            self._run(skill, request)
        else:
            self._thread = threading.Thread(target=self._run, args=(skill, request), daemon=True, name="preview")
            self._thread.start()

    def _run(self, skill: Skill, request: dict) -> None:
        result = plan_preview(skill, request["task"], request["seed"])
        self.on_result(request, result)

    def finish(self) -> None:
        self.pending = None

    def wait(self, timeout: float | None = None) -> None:
        th = self._thread
        if th is not None:
            th.join(timeout)
