"""Previews: plan the participant's skill with the real planner, in the background or inline.

One preview at a time. `Previewer.request(...)` returns the /preview "request" record and starts
planning ("thread": a background thread, for the browser; "sync": inline, for simulations).
A preview is an execution: the plan is run in the task's physical world (`ckf.world`, the same
physics as the teaching page and the measure), from the task's start, and the result says what
happened (`execution`: the goal's verdict and summary in words, the events, the timeline of arm
and objects the page animates). `on_planned(request, plan)` is called as soon as the plan exists
(the page starts moving the arm while the physics runs, ~10x faster than the animation plays),
then `on_result(request, result_fields)` (from the thread), which the runner logs and announces.
A planner or physics failure is a result with an error, never an exception.
"""

from __future__ import annotations

import hashlib
import threading
import time
from typing import Callable

from ckf.skill import Skill
from study.session.events import EventRejected

PREVIEW_MODES = ("thread", "sync", "off")


#: Digits kept of an executed preview's timeline in the log (0.1 mm; 1e-4 rad / quaternion)
TIMELINE_DIGITS = 4
#: An object is in the logged timeline if it moved this far (m) at some point of the execution
MOVED_M = 5e-4


def _plan(skill: Skill, task: str, seed: int):
    """(Plan or None, the result fields: plan dict, error, planning time)."""
    t0 = time.perf_counter()
    plan, error = None, None
    if not skill.keyframes:
        error = "the skill has no c-keyframes yet"
    else:
        try:
            from ckf.planning import plan_skill
            plan = plan_skill(skill, task, seed=seed)
        except ImportError as e:
            error = f"planning is not available: {e}"
        except Exception as e:  # a planner failure is reported, never fatal to the session
            error = f"{type(e).__name__}: {e}"
    return plan, {"plan": plan.to_dict() if plan is not None else None, "error": error,
                  "planning_time_s": round(time.perf_counter() - t0, 4)}


def plan_preview(skill: Skill, task: str, seed: int) -> dict:
    """The result fields of a preview's planning: plan (dict or None), error (text or None), planning time."""
    return _plan(skill, task, seed)[1]


def execution_fields(run) -> dict:
    """A `ckf.world.Run` as the /preview result's `execution` (docs/log-format.md): the outcome in
    words, the events, and the timeline the page animated (arm joints, hand, and the objects that
    moved, as [x, y, z, qw, qx, qy, qz] per frame; every object's start pose in `start`)."""
    import numpy as np

    o, tl = run.outcome, run.timeline
    r = TIMELINE_DIGITS
    objects, start = {}, {}
    if len(tl):
        pose = np.concatenate([tl.obj_pos, tl.obj_quat], axis=2)  # (frames, objects, 7)
        moved = np.linalg.norm(tl.obj_pos - tl.obj_pos[:1], axis=2).max(axis=0) > MOVED_M
        moved |= (np.abs(np.abs((tl.obj_quat * tl.obj_quat[:1]).sum(axis=2)) - 1.0).max(axis=0) > 1e-5)
        for k, name in enumerate(tl.objects):
            start[name] = {"pos": np.round(tl.obj_pos[0, k], r).tolist(), "quat": np.round(tl.obj_quat[0, k], r).tolist()}
            if moved[k]:
                objects[name] = np.round(pose[:, k], r).tolist()
    return {"done": bool(o.done), "summary": o.summary, "reason": o.reason, "keyframe": o.keyframe,
            "events": [{"kind": e.kind, "t": round(float(e.t), 3), "keyframe": e.keyframe, "words": e.words}
                       for e in o.events],
            "details": {k: v for k, v in (o.details or {}).items() if isinstance(v, (int, float, str, bool))},
            "settled": bool(run.settled), "duration_s": round(float(run.duration_s), 3),
            "times": np.round(tl.times, 3).tolist(), "qpos": np.round(tl.arm_qpos, r).tolist(),
            "hand": list(tl.hand), "start": start, "objects": objects}


class Previewer:
    """Plans (and executes in physics) one preview at a time for the runner: in a thread, synchronously
    ("sync": tests, simulations) or never ("off"); results come back through the callbacks."""

    def __init__(self, mode: str, participant: str, on_result: Callable[[dict, dict], None],
                 on_planned: Callable[[dict, dict], None] | None = None):
        """`on_planned(request, plan_dict)` hears of the plan before it is executed (the page starts
        moving the arm at once); `on_result(request, fields)` gets the plan and its execution."""
        if mode not in PREVIEW_MODES:
            raise ValueError("preview must be 'thread', 'sync' or 'off'")
        self.mode, self.participant, self.on_result = mode, participant, on_result
        self.on_planned = on_planned
        self.count = 0  # previews requested in this session (request ids; continued on resume)
        self.pending: dict | None = None
        self._thread: threading.Thread | None = None
        self._worlds: dict = {}  # the preview's own physical world per task (used on its thread only)
        #: the protocol's goal parameters (study.analysis_plan.goal_params), set by the session
        self.goal_params: dict = {}

    def check(self) -> None:
        """EventRejected unless a preview can be requested now."""
        if self.mode == "off":
            raise EventRejected("preview is turned off for this session")
        if self.pending is not None:
            raise EventRejected("a preview is already being planned")

    def seed_for(self, request_id: int) -> int:
        """The planning seed of preview `request_id`: a hash of the participant id and the id, so a
        resumed session plans its next preview as the uninterrupted one would have."""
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
        """Plan `request` (already logged): at once in sync mode, else in a background thread."""
        if self.mode == "sync":
            self._run(skill, request)
        else:
            self._thread = threading.Thread(target=self._run, args=(skill, request), daemon=True, name="preview")
            self._thread.start()

    def _run(self, skill: Skill, request: dict) -> None:
        plan, result = _plan(skill, request["task"], request["seed"])
        if plan is not None:
            if self.on_planned is not None:
                self.on_planned(request, result["plan"])
            result["execution"], result["execution_error"] = self._execute(plan, request["task"])
        self.on_result(request, result)

    def prepare(self, task: str) -> None:
        """Build the task's physical world for previews in the background (a teaching phase
        began), so the first preview does not wait for it (~0.2-0.8 s)."""
        if self.mode != "thread" or task in self._worlds:
            return

        def build() -> None:
            try:
                from ckf import world as W

                self._worlds.setdefault(task, W.World(task))
            except Exception:  # reported by the preview that needs it
                pass

        threading.Thread(target=build, name="preview-world", daemon=True).start()

    def _execute(self, plan, task: str) -> tuple[dict | None, str | None]:
        """The plan run in the task's physical world (`ckf.world.execute`): (execution, error)."""
        t0 = time.perf_counter()
        try:
            from ckf import world as W

            if task not in self._worlds:
                self._worlds.setdefault(task, W.World(task))
            world = self._worlds[task]
            world.goal.configure(self.goal_params)
            out = execution_fields(W.execute(plan, world))
        except Exception as e:  # an execution failure is reported, never fatal to the session
            return None, f"{type(e).__name__}: {e}"
        out["execution_time_s"] = round(time.perf_counter() - t0, 4)
        return out, None

    def finish(self) -> None:
        """The preview's result was handled: a new preview may be requested."""
        self.pending = None

    def wait(self, timeout: float | None = None) -> None:
        """Wait (up to `timeout` s) for the preview thread to end (tests, scripted front ends)."""
        th = self._thread
        if th is not None:
            th.join(timeout)
