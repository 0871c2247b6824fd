"""Preview: plan the skill and turn the plan into an arm animation.

Uses `ckf.planning.plan_skill` (OMPL through the c-keyframes) when it is installed; without it,
a stand-in checks each c-keyframe by IK at its box centre (collision-free, with the keyframe's
orientation) and interpolates joint angles between the solutions, reporting the first keyframe
that fails and why. Runs on a worker thread with its own scene (own MjModel/MjData).
"""

from __future__ import annotations

import threading
from typing import Any, Callable

import numpy as np

from ckf.skill import Skill


def plan(skill: Skill, task: str, seed: int = 0) -> dict[str, Any]:
    try:
        from ckf import planning
    except ImportError:
        planning = None
    if planning is not None and hasattr(planning, "plan_skill"):
        p = planning.plan_skill(skill, task, seed=seed)
        d = p.to_dict()
        d.setdefault("planner", "ckf.planning")
        return d
    return _ik_preview(skill, task, seed)


def _ik_preview(skill: Skill, task: str, seed: int) -> dict[str, Any]:
    from ckf.scenes import build_scene

    sc = build_scene(task)
    kin = sc.kin
    rng = np.random.default_rng(seed)
    q = np.array(sc.home_qpos, float)
    waypoints, hands, outcomes = [q.copy()], ["open"], []
    ok = True
    for i, k in enumerate(skill.keyframes):
        if not ok:
            outcomes.append({"index": i, "success": False, "reason": "not tried (an earlier keyframe failed)"})
            continue
        kin.set_hand(k.hand)
        seeds = [q] + [kin.lower + rng.random(6) * (kin.upper - kin.lower) for _ in range(6)]
        goals = [k.center] + list(k.sample(4, rng))
        found, reason = None, "unreachable: no IK solution in the box with this hand orientation"
        for g in goals:
            r = kin.ik_multi(np.asarray(g), k.orientation, seeds)
            if r is None:
                continue
            if kin.in_collision(r.qpos):
                reason = "no collision-free IK: every solution found touches the table, an object or the robot"
                continue
            found = r.qpos
            break
        if found is None:
            ok = False
            outcomes.append({"index": i, "success": False, "reason": reason})
            continue
        found = q + (np.asarray(found) - q + np.pi) % (2 * np.pi) - np.pi  # shortest way round
        outcomes.append({"index": i, "success": True, "reason": ""})
        waypoints.append(found)
        hands.append(k.hand)
        q = found
    times, qpos, hand_track = [0.0], [waypoints[0].tolist()], [hands[0]]
    t = 0.0
    for a, b, h in zip(waypoints[:-1], waypoints[1:], hands[1:]):
        seg = max(0.6, float(np.max(np.abs(b - a))) / 1.0)
        for s in np.linspace(0, 1, 16)[1:]:
            times.append(t + s * seg)
            qpos.append((a + s * (b - a)).tolist())
            hand_track.append(hand_track[-1])
        t += seg
        times.append(t + 0.3)
        qpos.append(b.tolist())
        hand_track.append(h)
        t += 0.3
    failed = next((o for o in outcomes if not o["success"]), None)
    return {"success": ok and bool(skill.keyframes), "planner": "ik-preview (ckf.planning not installed)",
            "keyframes": outcomes, "failed_index": None if failed is None else failed["index"],
            "reason": "" if failed is None else failed["reason"] if skill.keyframes else "the skill is empty",
            "times": times, "qpos": qpos, "hands": hand_track}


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


def start(skill: Skill, task: str, done: Callable[[dict], None]) -> threading.Thread:
    def run() -> None:
        try:
            result = plan(skill, task)
        except Exception as e:  # noqa: BLE001 - report, never kill the viewer
            result = {"success": False, "reason": f"planner error: {type(e).__name__}: {e}", "keyframes": [],
                      "times": [], "qpos": []}
        done(result)

    t = threading.Thread(target=run, name="ckf-preview", daemon=True)
    t.start()
    return t
