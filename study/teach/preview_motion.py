"""A preview as the page plays it: the arm and the objects together, then what happened in words.

The runner announces a preview twice (`study.session.preview`): `preview_planned` as soon as the
plan exists, `preview_result` when it has also been executed in the physics (~10x faster than it
plays). `PreviewMotion` starts playing the planned arm at the first, so the arm moves within a
frame of the plan; when the execution arrives, the arm and the objects follow the executed
timeline from the moment the animation has reached (the arm tracks the plan closely; where the
physics made it differ, the executed arm is what is shown from then on). If the end is reached
before the execution arrived, the last pose is held until it does. `words` (the outcome) are
shown when the motion has been played (`finished`), so the participant first sees what happens.
"""

from __future__ import annotations

import numpy as np

from ckf.planning import Plan, hands_at

#: the end pose is held this long (s) before the page goes back to the participant's arm
HOLD_S = 1.5


class PreviewMotion:
    """One preview being played on the page: the planned arm motion from clock time `t0`, replaced by
    the executed one (and the objects it moved) once the result is attached."""

    def __init__(self, request_id: int | None, plan: dict, t0: float):
        self.request_id = request_id
        p = Plan.from_dict(plan)  # the plan as the runner's notice carries it (Plan.to_dict())
        self.times = p.times
        self.qpos = p.qpos if len(p.times) else np.zeros((0, 6))
        self.hands = hands_at(p.times, p.hand_events) if len(p.times) else []
        self.t0 = t0
        self.result: dict | None = None  # the /preview result (plan + execution) once it is here
        self.words: tuple[bool, int | None, str] | None = None
        self.objects: dict[str, np.ndarray] = {}  # executed: object -> (frames, 7)
        self.obj_times = np.zeros(0)
        self.first_frame_shown = False

    @property
    def moves(self) -> bool:
        """There is motion to play (at least two samples)."""
        return len(self.times) >= 2

    def attach(self, result: dict, words: tuple[bool, int | None, str]) -> None:
        """The executed preview: the timeline to play from now on, and its outcome in words."""
        self.result, self.words = result, words
        ex = result.get("execution") or {}
        times = np.asarray(ex.get("times") or [], float)
        q = np.asarray(ex.get("qpos") or [], float)
        if len(times) >= 2 and q.shape == (len(times), self.qpos.shape[1] if len(self.qpos) else 6):
            # play the executed arm; its hand is the commanded one at each frame
            self.times, self.qpos = times, q
            self.hands = [h if h in ("open", "closed") else "open" for h in (ex.get("hand") or [])] or self.hands
            if len(self.hands) != len(times):
                self.hands = (list(self.hands) + ["open"] * len(times))[:len(times)]
        self.obj_times = times
        self.objects = {n: np.asarray(v, float) for n, v in (ex.get("objects") or {}).items()
                        if len(v) == len(times)}

    def end_s(self) -> float:
        """Seconds of motion to play (0 for none)."""
        return float(self.times[-1]) if len(self.times) else 0.0

    def at(self, now: float) -> tuple[np.ndarray, str, dict[str, dict] | None]:
        """(arm joints, hand, object poses or None before the execution is here) at clock time `now`."""
        t = min(max(now - self.t0, 0.0), self.end_s())
        times = self.times
        q = np.array([np.interp(t, times, self.qpos[:, j]) for j in range(self.qpos.shape[1])])
        i = max(0, min(int(np.searchsorted(times, t, side="right")) - 1, len(self.hands) - 1))
        hand = self.hands[i] if self.hands else "open"
        poses = None
        if self.result is not None:
            k = max(0, min(int(np.searchsorted(self.obj_times, t, side="right")) - 1, len(self.obj_times) - 1))
            poses = {n: {"pos": v[k, :3].tolist(), "quat": v[k, 3:].tolist()} for n, v in self.objects.items()}
        return q, hand, poses

    def finished(self, now: float) -> bool:
        """The whole motion has been played and its result is here: time for the words."""
        return self.result is not None and now - self.t0 >= self.end_s()

    def over(self, now: float) -> bool:
        """Played, held, and the result is here: the page goes back to the participant's arm."""
        return self.result is not None and now - self.t0 >= self.end_s() + HOLD_S
