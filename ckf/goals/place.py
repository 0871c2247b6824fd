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
from ckf.tasks import PlaceGoal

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


register("place", Place)
