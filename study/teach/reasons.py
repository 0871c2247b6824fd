"""What a failed preview tells the participant: the planner's reason codes as sentences with a hint.

One table (`SENTENCES`) from `ckf.planning`'s reason codes to what a novice reads; a code not in
the table (a new planner reason) still gets a plain sentence, never the bare code. A plan that
reached every keyframe is a success only if its execution in the physics did the task
(`execution_outcome`: the goal module's own words of what happened).
"""

from __future__ import annotations

#: reason code -> (what went wrong, what to try)
SENTENCES: dict[str, tuple[str, str]] = {
    "outside_workspace": (
        "The robot's hand cannot reach keyframe {n}: the box is out of the arm's reach.",
        "Move the box closer to the robot, or make it larger towards the robot."),
    "no_collision_free_ik": (
        "The hand cannot reach keyframe {n} with this orientation without hitting something.",
        "Turn the hand (roll, pitch, yaw), move the box away from the table and objects, or make it larger."),
    "planner_timeout": (
        "The robot found no way to move to keyframe {n} in time.",
        "Move keyframe {n} closer to the keyframe before it, or add a keyframe in between."),
    "start_in_collision": (
        "The robot is touching something at its start, so it cannot move.",
        "Tell the experimenter."),
    "not_attempted": (
        "Keyframe {n} was not tried because an earlier keyframe failed.",
        "Fix the earlier keyframe first."),
    "no_keyframes": (
        "There is nothing to preview yet.",
        "Create a keyframe first."),
}


def explain(reason: str, index: int | None) -> tuple[str, str]:
    """(sentence, hint) for the planner's `reason` at c-keyframe `index` (0-based; None: the skill)."""
    n = "?" if index is None else str(index + 1)
    sentence, hint = SENTENCES.get(reason, (
        "The robot could not plan a motion through keyframe {n}.",
        "Try moving, turning or enlarging that keyframe."))
    return sentence.format(n=n), hint.format(n=n)


def preview_outcome(result: dict) -> tuple[bool, int | None, str]:
    """From a runner "preview_result" notice: (success, failing c-keyframe index, text to show)."""
    plan = result.get("plan")
    if plan is None:
        err = str(result.get("error") or "")
        if "no c-keyframes" in err:
            s, h = explain("no_keyframes", None)
            return False, None, f"{s} {h}"
        return False, None, ("The preview could not be planned (a problem on the robot's side, not yours). "
                             "Try again; if it happens again, tell the experimenter.")
    from ckf.planning import Plan

    plan = Plan.from_dict(plan)
    if plan.success:
        n = len(plan.keyframes)
        ex = result.get("execution")
        if not isinstance(ex, dict):  # planned, but not executed (no physics): never called a success
            return False, None, ("The robot reached every keyframe, but the motion could not be tried in the "
                                 "simulation, so whether it does the task is unknown. Tell the experimenter.")
        return execution_outcome(ex, n)
    idx = plan.failed_keyframe  # the first c-keyframe that failed, and why
    s, h = explain(plan.reason, idx)
    return False, idx, f"{s} {h}"


def execution_outcome(ex: dict, n_keyframes: int) -> tuple[bool, int | None, str]:
    """A planned skill's execution in the physics (`/preview` result `execution`): success only if
    the task was done; otherwise what happened, at which keyframe, and what to try."""
    summary = sentence(ex.get("summary") or "")
    every = f"all {n_keyframes} keyframe{'s' if n_keyframes != 1 else ''}"
    if ex.get("done"):
        return True, None, (summary or "The robot did the task.") + f" (It reached {every}.)"
    idx = ex.get("keyframe") if isinstance(ex.get("keyframe"), int) else None
    why = sentence(ex.get("reason") or "")
    text = f"The robot reached {every}, but the task was not done. {summary}"
    if why and why.lower() not in summary.lower():
        text += f" {why}"
    if idx is not None:
        text += f" Look at keyframe {idx + 1}: move, turn or resize it, or check its hand."
    return False, idx, text.strip()


def sentence(text: str) -> str:
    """Text as a sentence: a capital first letter and a full stop."""
    text = str(text).strip()
    if not text:
        return ""
    text = text[0].upper() + text[1:]
    return text if text.endswith((".", "!", "?")) else text + "."
