"""The lid goal (`ckf.tasks.LidGoal`): the lid ends closed and at rest.

Physics: the lid is a slab (LID_MASS) on a hinge along the box's near top edge, leaning
`rest_deg` back against its stop; every geom of the arm collides with it, so any part of the
arm pushes it (and holds it, or lets it fall). Judged when the world is at rest: the hinge at
least `closed_deg` past upright.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ckf.goals import Goal, register
from ckf.tasks import LidGoal, TaskSpec

LID_MASS = 0.3


class Lid(Goal):
    """The lid goal's physics and judgement: a hinged slab the arm must push shut; judged on the hinge angle at rest."""

    def add_physics(self, spec, task: TaskSpec) -> None:
        """Replace the lid's static geom by a slab (LID_MASS) on a limited hinge at the box's top edge."""
        g: LidGoal = self.spec
        lid = task.object(g.object)
        geom = spec.geom(lid.name)
        rgba = list(geom.rgba)
        spec.delete(geom)
        body = spec.worldbody.add_body(name=lid.name, pos=[g.hinge[0], g.center_y, g.hinge[1]])
        j = body.add_joint(name=f"{lid.name}_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0],
                           range=[math.radians(g.rest_deg), math.pi / 2], damping=0.02)
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        # the hinge runs along the lid's far face (the box's top edge): turning, the lid never
        # cuts into the box, and closed it lies on top of it
        centre = [-lid.size[0], 0.0, g.length / 2]
        lg = body.add_geom(name=lid.name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(lid.size), pos=centre,
                           mass=LID_MASS, rgba=rgba)
        lg.contype, lg.conaffinity = 3, 1  # pushed by the arm (contype 3), rests on the box
        body.add_site(name=f"{lid.name}_center", pos=centre, size=[0.005, 0, 0])

    def object_sites(self, task: TaskSpec) -> list[str]:
        """The lid's name: its centre site is what World.poses() reports."""
        return [self.spec.object]

    def initial_state(self, world):
        """The model's qpos with the lid leaning back `rest_deg` against its stop."""
        m = world.model
        q = m.qpos0.copy()
        q[m.jnt_qposadr[m.joint(f"{self.spec.object}_hinge").id]] = math.radians(self.spec.rest_deg)
        return q

    def angle_deg(self, world) -> float:
        """The lid's hinge angle now, degrees (rest_deg leaning back; closed from closed_deg on)."""
        m = world.model
        return math.degrees(float(world.data.qpos[m.jnt_qposadr[m.joint(f"{self.spec.object}_hinge").id]]))

    def reset(self, world) -> None:
        """Forget the largest angle seen: from the world's current angle (rest_deg without a world)."""
        self.max_angle = self.spec.rest_deg if world is None else self.angle_deg(world)

    def observe(self, world) -> None:
        """Keep the largest hinge angle seen so far (to tell 'closed, then opened again' from 'never pushed')."""
        self.max_angle = max(self.max_angle, self.angle_deg(world))

    def judge(self, world, plan, settled: bool):
        """Done when the plan succeeded and the lid ends at least closed_deg and at rest; else why not, in words."""
        from ckf.world import Outcome

        g: LidGoal = self.spec
        angle = self.angle_deg(world)
        details = {"angle_deg": angle, "max_angle_deg": self.max_angle}
        if not plan.success:
            r = f"The skill did not plan ({plan.reason})."
            return Outcome(False, r, plan.failed_keyframe, r, (), details)
        if angle < g.closed_deg:
            if self.max_angle >= g.closed_deg:
                r = f"The {g.object} was closed but opened again: it ended {angle:.0f} deg from upright."
            elif self.max_angle > g.falls_shut_deg + 1:
                r = (f"The {g.object} was pushed to {self.max_angle:.0f} deg but ended {angle:.0f} deg from upright "
                     f"(closed is {g.closed_deg:.0f}+).")
            else:
                r = f"The {g.object} was never pushed over: it ended {angle:.0f} deg from upright."
            return Outcome(False, r, None, r, (), details)
        if not settled:
            r = f"The {g.object} was still moving at the end."
            return Outcome(False, r, None, r, (), details)
        return Outcome(True, "", None, f"The {g.object} was pushed over and lies closed on the box.", (), details)

    def in_the_way(self, point) -> bool:
        """Inside the lid's closing sweep (with 5 cm to spare)."""
        g: LidGoal = self.spec
        dx, dz = point[0] - g.hinge[0], point[2] - g.hinge[1]
        return (dx >= -0.02 and dz >= 0 and float(np.hypot(dx, dz)) <= g.length + 0.05
                and abs(point[1] - g.center_y) <= g.half_width + 0.05)


register("close_lid", Lid)
