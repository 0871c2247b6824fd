"""The place goal (`ckf.tasks.PlaceGoal`): the cup ends standing at rest on a region.

Judged on the executed world: the cup was grasped (two closed fingers touched it), never
forced into a solid, not dropped from higher than the goal's `max_drop`, let go, and when the
world is at rest it stands upright (within `UPRIGHT_DEG`) with its base on the surface
(within `ON_SURFACE` of `surface_z`) and its base centre in the region. Knocked over after
the place, pushed off, dropped and re-grasped in mid-air: the world shows it, so the verdict
does too.
"""

from __future__ import annotations

import math

import numpy as np

from ckf.goals import register
from ckf.goals.cup import HeldCup
from ckf.task_check import NEVER_RELEASED, STILL_HELD, GoalChecker, TaskVerdict, _half_height, register_goal_checker
from ckf.tasks import PlaceGoal, SceneObject

#: A cup at rest on a flat surface stands (tilt ~0) or lies (~90 degrees); this tells them apart.
UPRIGHT_DEG = 10.0
#: Its base's height above the surface top, at rest on it (m).
ON_SURFACE = 0.01


def in_region(goal: PlaceGoal, x: float, y: float) -> bool:
    """Whether (x, y) (m, world) lies in the place goal's target: its circle, else its rectangle."""
    dx, dy = x - goal.center[0], y - goal.center[1]
    if goal.radius is not None:
        return math.hypot(dx, dy) <= goal.radius
    return abs(dx) <= goal.half[0] and abs(dy) <= goal.half[1]


class Place(HeldCup):
    """The place goal: the cup picked up, carried and put down upright on the target."""

    def judge(self, world, plan, settled: bool):
        """Done when the plan succeeded, no shared cup failure, the cup was let go, stands upright at rest
        in the target region on its surface; else the first of these that failed, in words."""
        from ckf.world import Outcome

        g: PlaceGoal = self.spec
        cup = self.cup.name
        events = tuple(self.events)

        def fail(reason: str, k: int | None, **details) -> Outcome:
            return Outcome(False, reason, k, reason, events, details)

        if not plan.success:
            return fail(f"The skill did not plan ({plan.reason}).", plan.failed_keyframe)
        common = self.common_failure(world, g.max_drop)
        if common is not None:
            return fail(*common)
        if world.held:
            return fail(f"The {cup} is still in the hand at the end.", None)
        c, rot = self.cup_state(world)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(rot[2, 2])))))
        base = c - rot[:, 2] * self.cup.size[1]
        details = {"tilt_deg": tilt, "base": [float(x) for x in base]}
        cause = [e for e in events if e.kind in ("slipped", "knocked")]
        if tilt > UPRIGHT_DEG:
            why = ""
            if cause:
                why = (f" after it slipped out of the hand{self._at(cause[0].keyframe)}" if cause[0].kind == "slipped"
                       else f": the arm knocked it{self._at(cause[0].keyframe)}")
            return fail(f"The {cup} fell over{why} (it lies tilted {tilt:.0f} deg).", cause[0].keyframe if cause else None,
                        **details)
        if not settled:
            return fail(f"The {cup} was still moving at the end.", None, **details)
        if cause and cause[-1].kind == "slipped" and not any(e.kind == "released" and e.t > cause[-1].t for e in events):
            return fail(f"The {cup} was not put down: it slipped out of the hand{self._at(cause[-1].keyframe)}.",
                        cause[-1].keyframe, **details)
        if not in_region(g, float(base[0]), float(base[1])):
            where = np.hypot(base[0] - g.center[0], base[1] - g.center[1])
            return fail(f"The {cup} stands {100 * where:.0f} cm from the centre of {g.target}, not on it.",
                        None, **details)
        if abs(float(base[2]) - g.surface_z) > ON_SURFACE:
            return fail(f"The {cup} does not rest on {g.target} (its base is {100 * (base[2] - g.surface_z):.1f} cm "
                        "above it).", None, **details)
        return Outcome(True, "", None, f"The {cup} was carried to {g.target} and stands on it.", events, details)


# -- the fast kinematic check (ckf.task_check, `--measure kinematic`) -------------------------------
class PlaceChecker(GoalChecker):
    """The place goal: the object released upright, inside the target, neither dropped from too high nor
    pushed into the surface."""

    goal: PlaceGoal
    FAILURES = {
        1: ("released the {obj} {v:.1f} cm outside {target}", "released the {obj} outside {target}"),
        2: ("released the {obj} {v:.1f} cm off {target}", "released the {obj} off {target}"),
        3: ("released the {obj} tilted {v:.0f} deg (upright is within {goal.max_tilt_deg:.0f} deg): it falls over",
            "released the {obj} tilted: it falls over"),
        4: ("released the {obj} {v:.1f} cm above {target} (at most {goal.max_drop:.2f} m): it falls over",
            "released the {obj} too high above {target}"),
        5: ("released the {obj} {v:.1f} cm below the top of {target}: the hand pushes it into the surface",
            "released the {obj} too low (pushed into {target})"),
    }

    def __init__(self, task, goal, n=1):
        super().__init__(task, goal, n)
        self.released = np.zeros(n, bool)
        self.rel_code = np.zeros(n, int)
        self.rel_value = np.zeros(n)
        self.rel_kf = np.full(n, -1)

    def judge_many(self, obj: SceneObject, centre: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(failure code, its number) of objects released at centre (n,3) with rot (n,3,3); code 0 = ok."""
        g = self.goal
        base = centre - _half_height(obj) * rot[:, :, 2]
        dx, dy = base[:, 0] - g.center[0], base[:, 1] - g.center[1]
        code = np.zeros(len(centre), int)
        value = np.zeros(len(centre))

        def put(mask, c, v):
            m = mask & (code == 0)
            code[m] = c
            value[m] = v[m] if np.ndim(v) else v

        if g.radius is not None:
            off = np.hypot(dx, dy) - g.radius
            put(off > 0, 1, 100 * off)
        if g.half is not None:
            off = np.maximum(np.abs(dx) - g.half[0], np.abs(dy) - g.half[1])
            put(off > 0, 2, 100 * off)
        tilt = np.degrees(np.arccos(np.clip(rot[:, 2, 2], -1.0, 1.0)))
        put(tilt > g.max_tilt_deg, 3, tilt)
        h = base[:, 2] - g.surface_z
        put(h > g.max_drop, 4, 100 * h)
        put(h < -g.max_sink, 5, -100 * h)
        return code, value

    def judge(self, obj: SceneObject, centre, rot, i: int | None) -> TaskVerdict:
        """The verdict on one object released at `centre` with rotation `rot` at keyframe i."""
        code, value = self.judge_many(obj, np.atleast_2d(centre), np.asarray(rot).reshape(1, 3, 3))
        self.code[:1], self.value[:1], self.kf[:1] = code[0], value[0], -1 if i is None else i
        if code[0] == 0:
            return TaskVerdict(True, "", i)
        full, kind = self.text(0)
        return TaskVerdict(False, full, i, kind)

    def on_release(self, i, world, mask):
        """Judge the released objects of the `mask` samples where the hands opened at c-keyframe i."""
        code, value = self.judge_many(world.obj, world.obj_pos[mask], world.obj_rot[mask])
        self.released[mask] = True
        self.rel_code[mask], self.rel_value[mask], self.rel_kf[mask] = code, value, i

    def finish(self, world):
        """Samples still holding, never holding or never releasing the object fail; the others keep
        their release's verdict."""
        still = world.carried
        self.code[still], self.kf[still] = STILL_HELD, -1
        never = ~still & ~self.released
        self._not_held(world, never)
        self.code[never & world.grasped] = NEVER_RELEASED
        rel = ~still & self.released
        self.code[rel], self.value[rel], self.kf[rel] = self.rel_code[rel], self.rel_value[rel], self.rel_kf[rel]
        self.ok = rel & (self.rel_code == 0)


register("place", Place)
register_goal_checker("place", PlaceChecker)
