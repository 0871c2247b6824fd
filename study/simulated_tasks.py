"""What a simulated teacher knows of a task: its scene, where the hand grasps, which natural
keyframes tip the held object, and the task's other way of holding the hand (issue 27; the model
is in study.simulated's docstring). Read from the task's data (ckf.tasks), never per protocol."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

_SCENES: dict = {}


def task_scene(task: str):
    """One scene per task per process: building it compiles a MuJoCo model."""
    if task not in _SCENES:
        from ckf.scenes import build_scene
        _SCENES[task] = build_scene(task)
    return _SCENES[task]


def angle_deg(a, b) -> float:
    """Angle (degrees) between two w-x-y-z orientations."""
    qa, qb = np.asarray(a, float), np.asarray(b, float)
    d = abs(float(qa @ qb)) / (np.linalg.norm(qa) * np.linalg.norm(qb))
    return float(np.degrees(2 * np.arccos(min(1.0, d))))


def grasp_keyframe(task: str) -> int | None:
    """The natural keyframe at which the hand closes on the object the task moves (None: none)."""
    from ckf.tasks import get_task

    t = get_task(task)
    if t.grasp is None:
        return None
    return next((j for j, k in enumerate(t.natural_keyframes) if k.hand == "closed"), None)


def tipping_keyframes(task: str) -> set[int]:
    """Natural keyframes that tip the held object (a pour goal: the hand stays closed and turns
    more than 45 degrees further from how it grasped than at the keyframe before)."""
    from ckf.tasks import get_task

    t = get_task(task)
    g = grasp_keyframe(task)
    if getattr(t.goal, "kind", "") != "pour" or g is None:
        return set()
    nks = t.natural_keyframes
    away = [angle_deg(k.orientation, nks[g].orientation) for k in nks]
    return {j for j in range(g + 1, len(nks)) if nks[j].hand == nks[j - 1].hand == "closed"
            and away[j] > away[j - 1] + 45}


def other_way(task: str) -> dict[int, tuple]:
    """The task's other way of holding the hand (issue 27), per natural keyframe index: (the
    orientation to show, the one before it for a tipping keyframe, else None); {} when the task
    allows one way. See the module docstring for the model."""
    from ckf.tasks import DOWN, get_task

    t = get_task(task)
    nks = t.natural_keyframes
    kind = getattr(t.goal, "kind", "")
    turn = Rotation.from_euler("z", 90, degrees=True)
    if kind == "place" and t.grasp is not None and all(angle_deg(k.orientation, DOWN) < 30 for k in nks):
        return {j: ((turn * Rotation.from_quat(k.orientation, scalar_first=True)).as_quat(scalar_first=True), None)
                for j, k in enumerate(nks)}
    tips = tipping_keyframes(task)
    if not tips:
        return {}
    out = {}
    for j in tips:
        before = Rotation.from_quat(np.asarray(nks[j - 1].orientation, float), scalar_first=True)
        tip = Rotation.from_quat(np.asarray(nks[j].orientation, float), scalar_first=True) * before.inv()
        out[j] = ((tip.inv() * before).as_quat(scalar_first=True), nks[j - 1].orientation)
    return out
