"""The held object shared by the place and pour goals: a cup the hand picks up and carries.

Physics: a free body (CUP_MASS) with a site at its centre, a weld equality '<cup>_grasp' from
the hand to it (inactive; ckf.world switches it on when two closed fingers touch the cup), and
geoms that collide with everything (table, furniture, obstacles, the arm). Solid for a place
task, hollow (a base and a ring of walls) when it holds contents.

Over an execution `HeldCup` records what a judge needs: whether and when it was grasped, each
release and slip (with the c-keyframe), the deepest penetration of the held cup into anything
(MuJoCo's contacts; `PENETRATION_LIMIT`: the weld forcing it into a solid; a free cup's impact
on landing is a soft contact's, not counted), and the fastest fall while free (a drop height,
v^2 / 2g).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ckf.goals import Goal
from ckf.tasks import SceneObject, TaskSpec

CUP_MASS = 0.2
#: Wall thickness of a hollow cup, and how many wall boxes make its ring.
WALL = 0.004
RING = 12
#: Deeper than this (m) in a solid, the motion forced the cup through it: not a real place.
PENETRATION_LIMIT = 0.005
GRAVITY = 9.81


def add_ring(body, name: str, radius: float, thickness: float, z_lo: float, z_hi: float, n: int, **geom) -> None:
    """A ring of `n` wall boxes (outer radius `radius`) from z_lo to z_hi in `body`'s frame."""
    half_w = radius * math.tan(math.pi / n) + 0.001
    r_mid = radius - thickness / 2
    for i in range(n):
        a = 2 * math.pi * i / n
        body.add_geom(name=f"{name}_{i:02d}", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[thickness / 2, half_w, (z_hi - z_lo) / 2],
                      pos=[r_mid * math.cos(a), r_mid * math.sin(a), (z_lo + z_hi) / 2],
                      quat=[math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)], **geom)


def add_cup(spec, obj: SceneObject, hollow: bool) -> None:
    """Replace the scene's static cup geom by a free body `obj.name` and its grasp weld."""
    from ckf import robot

    g = spec.geom(obj.name)
    rgba = list(g.rgba)
    spec.delete(g)
    body = spec.worldbody.add_body(name=obj.name, pos=list(obj.pos), quat=list(obj.quat))
    body.add_freejoint(name=f"{obj.name}_free")
    r, h = obj.size
    kw = dict(rgba=rgba, contype=1, conaffinity=1, condim=4, friction=[1.0, 0.02, 0.001])
    if hollow:
        n_geoms = RING + 1
        m_each = CUP_MASS / n_geoms
        body.add_geom(name=f"{obj.name}_base", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, WALL / 2, 0],
                      pos=[0, 0, -h + WALL / 2], mass=m_each, **kw)
        add_ring(body, f"{obj.name}_wall", r, WALL, -h + WALL, h, RING, mass=m_each, **kw)
    else:
        body.add_geom(name=f"{obj.name}_body", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, h, 0],
                      mass=CUP_MASS, **kw)
    body.add_site(name=f"{obj.name}_center", pos=[0, 0, 0], size=[0.005, 0, 0])
    eq = spec.add_equality(name=f"{obj.name}_grasp", type=mujoco.mjtEq.mjEQ_WELD,
                           objtype=mujoco.mjtObj.mjOBJ_BODY, name1=f"{robot.HAND_PREFIX}hand", name2=obj.name)
    eq.active = False
    eq.solref = [0.01, 1.0]


class HeldCup(Goal):
    """A goal whose object is a cup the hand must pick up (PlaceGoal, PourGoal)."""

    hollow = False

    def __init__(self, task: TaskSpec):
        super().__init__(task)
        self.cup = task.object(task.grasp.object)
        self.reset(None)

    def add_physics(self, spec, task: TaskSpec) -> None:
        """Make the cup a free body (hollow for pouring) with a weld to the hand that a grasp switches on."""
        add_cup(spec, self.cup, self.hollow)

    def object_sites(self, task: TaskSpec) -> list[str]:
        """The cup's name: its centre site is what World.poses() reports."""
        return [self.cup.name]

    def keep_clear(self):
        """The cup where it stands, grown by the grasp's reach (`Grasp.reach`): an obstacle there
        stands in or against the cup, and no hand could take it or carry it away."""
        from ckf.goals import Clear

        reach = self.task.grasp.reach
        (x, y, z), (r, h) = self.cup.pos, self.cup.size
        return (Clear(x, y, r + reach, z - h - reach, z + h + reach),)

    def reset(self, world) -> None:
        """Forget the execution's events, grasp, deepest penetration and fastest fall."""
        self.events: list = []
        self.grasped_at: int | None = None
        self.max_penetration = 0.0
        self.penetration_with = ""
        self.penetration_keyframe: int | None = None
        self.max_fall_speed = 0.0
        self.fall_keyframe: int | None = None
        self._was_held = False
        self._knocked = False
        self._rested = False
        self._bound = None
        self.keyframe = None

    def _bind(self, world) -> None:
        m = world.model
        self._cup_body = m.body(self.cup.name).id
        self._cup_geoms = np.flatnonzero(m.geom_bodyid == self._cup_body)
        self._is_cup = m.geom_bodyid == self._cup_body
        self._free_v = int(m.jnt_dofadr[m.joint(f"{self.cup.name}_free").id])
        # contents in the cup do not count as something it is pushed into
        self._ignore = np.zeros(m.ngeom, bool)
        for g in range(m.ngeom):
            if m.geom(g).name.startswith("ball_"):
                self._ignore[g] = True
        self._ignore[self._cup_geoms] = True
        from ckf import robot

        self._arm_geom = np.array([m.body(m.geom_bodyid[g]).name.startswith(robot.ARM_PREFIX)
                                   for g in range(m.ngeom)])
        self._v_vel = world.data.qvel[self._free_v:self._free_v + 3]  # (a view: the cup's linear velocity)
        self._bound = world

    def begin(self, world, plan) -> None:
        """An execution starts: reset and bind to this world's model (cup body, geoms, free joint)."""
        self.reset(world)
        self._bind(world)

    def _event(self, world, kind: str, words: str) -> None:
        from ckf.world import Event

        self.events.append(Event(kind, float(world.time), self.keyframe, words))

    def on_grasp(self, world) -> None:
        """Record the grasp (the first one's keyframe) as an event."""
        if self.grasped_at is None:
            self.grasped_at = self.keyframe
        self._event(world, "grasped", f"The hand took hold of the {self.cup.name}{self._at()}.")

    def on_slip(self, world) -> None:
        """Record that the cup was forced out of the hand."""
        self._event(world, "slipped", f"The {self.cup.name} slipped out of the hand{self._at()}.")

    def _at(self, k: int | None = None) -> str:
        k = self.keyframe if k is None else k
        return "" if k is None else f" at keyframe {k + 1}"

    def observe(self, world) -> None:
        """Per control tick: releases, the deepest push of the held cup into something, a knock after it
        came to rest, and the fastest free fall."""
        if self._bound is not world:
            self._bind(world)
        d = world.data
        held = world.held
        if self._was_held and not held and world.hand == "open":
            self._event(world, "released", f"The hand let go of the {self.cup.name}{self._at()}.")
        self._was_held = held
        ncon = d.ncon
        # (cheap first: only a contact deeper than the deepest so far can change the record)
        if held and ncon:
            c = d.contact
            dist_all = c.dist
            if -float(dist_all.min()) > self.max_penetration:
                g = c.geom
                mine = self._is_cup[g]
                hit = (mine[:, 0] & ~self._ignore[g[:, 1]]) | (mine[:, 1] & ~self._ignore[g[:, 0]])
                if hit.any():
                    dist = dist_all[hit]
                    i = int(np.argmin(dist))
                    if -dist[i] > self.max_penetration:
                        self.max_penetration = float(-dist[i])
                        pair = g[hit][i]
                        other = pair[1] if mine[hit][i, 0] else pair[0]
                        self.penetration_with = self._geom_words(world, int(other))
                        self.penetration_keyframe = self.keyframe
        v = self._v_vel
        speed = math.sqrt(float(v @ v))
        if held:
            self._rested = False
            return
        if speed < 0.02:
            self._rested = True
        if self._rested and self.grasped_at is not None and not self._knocked and ncon:
            # the arm touches the cup it let go of (and that had come to rest), and it moves: knocked
            g = d.contact.geom
            mine = self._is_cup[g]
            arm = self._arm_geom[g]
            if ((mine[:, 0] & arm[:, 1]) | (mine[:, 1] & arm[:, 0])).any() and speed > 0.05:
                self._knocked = True
                self._event(world, "knocked", f"The arm knocked the {self.cup.name}{self._at()}.")
        vz = -float(v[2])
        if vz > self.max_fall_speed:
            self.max_fall_speed = vz
            self.fall_keyframe = self.keyframe

    @staticmethod
    def _geom_words(world, g: int) -> str:
        from ckf import robot

        m = world.model
        name = m.geom(g).name or m.body(m.geom_bodyid[g]).name
        if name.startswith(robot.ARM_PREFIX) or m.body(m.geom_bodyid[g]).name.startswith(robot.ARM_PREFIX):
            return "the arm"
        if name.startswith("obstacle_"):
            return "an obstacle"
        for base in ("bowl", "platter", "table", "box", "floor"):
            if name.startswith(base):
                return f"the {base}"
        return name

    # -- shared parts of a judgement ------------------------------------------------------------------
    def drop_height(self) -> float:
        """How far the cup fell freely at most (m), from its fastest downward speed."""
        return self.max_fall_speed ** 2 / (2 * GRAVITY)

    def cup_state(self, world) -> tuple[np.ndarray, np.ndarray]:
        """The cup's position (m, world) and rotation matrix now."""
        d = world.data
        return d.xpos[self._cup_body].copy(), d.xmat[self._cup_body].reshape(3, 3).copy()

    def common_failure(self, world, max_drop: float) -> tuple[str, int | None] | None:
        """The failure every cup goal shares, in words, or None: never grasped, forced through a
        solid, dropped from too high."""
        if self.grasped_at is None:
            moved = float(np.linalg.norm(self.cup_state(world)[0] - np.asarray(self.cup.pos)))
            if moved > 0.01:
                return (f"The hand pushed the {self.cup.name} {100 * moved:.0f} cm away and never took hold of it.",
                        0)
            return (f"The hand never took hold of the {self.cup.name} (no two closed fingers touched it).", None)
        if self.max_penetration > PENETRATION_LIMIT:
            return (f"The {self.cup.name} was pushed {100 * self.max_penetration:.1f} cm into "
                    f"{self.penetration_with}{self._at(self.penetration_keyframe)}: it cannot go through solids.",
                    self.penetration_keyframe)
        h = self.drop_height()
        if h > max_drop:
            return (f"The {self.cup.name} was dropped: it fell {100 * h:.0f} cm{self._at(self.fall_keyframe)} "
                    f"(at most {100 * max_drop:.0f} cm is a place).", self.fall_keyframe)
        return None
