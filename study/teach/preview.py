"""Preview: turn the runner's plan (`ckf.planning.plan_skill(...).to_dict()`, from the
"preview_result" notice) into an arm animation, and summarise its outcome.

Planning itself is the runner's (`study.runner`, a `PreviewRequest` event): it logs the request
and the result on `/preview`.
"""

from __future__ import annotations

from typing import Any


def summary(plan_dict: dict[str, Any]) -> tuple[int | None, str]:
    """(index of the first failed keyframe or None, a one-line reason)."""
    kfs = plan_dict.get("keyframes") or []
    for i, k in enumerate(kfs):
        if isinstance(k, dict) and not k.get("success", True):
            return int(k.get("index", i)), str(k.get("reason", "failed"))
    if not plan_dict.get("success", False):
        return None, str(plan_dict.get("reason") or "planning failed")
    return None, ""


def playback(plan_dict: dict[str, Any]) -> dict[str, Any] | None:
    times = plan_dict.get("times") or []
    qpos = plan_dict.get("qpos") or []
    if len(times) < 2 or len(qpos) != len(times):
        return None
    hands = plan_dict.get("hands")
    if not hands:  # ckf.planning: hand_events [[t, state], ...] -> the state at each time
        events = sorted((float(t), str(h)) for t, h in plan_dict.get("hand_events") or [])
        state, j, hands = "open", 0, []
        for t in times:
            while j < len(events) and events[j][0] <= t:
                state = events[j][1]
                j += 1
            hands.append(state)
    return {"times": list(times), "qpos": [list(q) for q in qpos], "hands": hands}
