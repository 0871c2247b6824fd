"""The pour goal (`ckf.tasks.PourGoal`): the cup's contents end in the bowl.

Physics: the cup is hollow and holds `N_BALLS` small spheres (free bodies, BALL_RADIUS,
BALL_MASS) that settle in it before anything moves; the bowl is hollow (a floor and a ring of
walls, the task's bowl shape), so what lands in it stays. Judged when the world is at rest:
at least the protocol's `pour_fraction` (`[analysis]`; else the goal's `fraction`) of the balls
lie in the bowl (inside its wall, between its
floor and its rim). Balls poured before the cup is over the bowl, or shaken out on the way,
are on the table, not in the bowl: the pour is judged over the whole motion by the balls
themselves. The cup must also have been grasped and never forced into a solid.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ckf.goals import register
from ckf.goals.cup import WALL, HeldCup, add_ring
from ckf.task_check import GoalChecker, TaskVerdict, lip_point, register_goal_checker
from ckf.tasks import PourGoal, TaskSpec

N_BALLS = 24
BALL_RADIUS = 0.005
BALL_MASS = 0.002
BALL_DAMPING = 0.0005
#: The bowl's inside is this deep (m) below its rim: a floor fills the rest of the task's bowl.
BOWL_DEPTH = 0.035
BOWL_WALL = 0.005
SETTLE_CONTENTS_S = 0.6
#: The planner carries the full cup within this tilt (deg) of upright until the pour keyframe
#: (`Goal.carry_tilt_deg`, ckf.held). The balls lie about 1 cm deep in a cup 9.6 cm deep inside
#: and 3.1 cm in radius, so at rest they stay in it up to ~70 deg (the level reaches the lip); a
#: moving cup shakes them, so half that margin again: the natural pour's carried cup tilts up to
#: 40 deg on its planned way to the bowl with every ball kept (pour-06).
CARRY_TILT_DEG = 45.0
#: An obstacle this far (m) beyond the cup's bounding sphere cannot touch the cup or its
#: contents while they settle (contacts start at a few mm).
SETTLE_REACH = 0.02

_INITIAL: dict[tuple, np.ndarray] = {}


def ball_names(n: int = N_BALLS) -> list[str]:
    """The names of the pour's n balls (ball_00, ball_01, ...): their bodies, geoms and sites."""
    return [f"ball_{i:02d}" for i in range(n)]


def _ball_start(cup_pos, r_in: float, bottom: float, n: int) -> list[tuple[float, float, float]]:
    """n ball centres stacked in layers inside the cup (settled by physics afterwards)."""
    pts = []
    step = 2.2 * BALL_RADIUS
    layer = 0
    while len(pts) < n:
        z = bottom + BALL_RADIUS + 0.001 + layer * step
        off = (layer % 2) * step / 2
        for ix in range(-3, 4):
            for iy in range(-3, 4):
                x, y = ix * step + off, iy * step + off
                if math.hypot(x, y) <= r_in - BALL_RADIUS - 0.001 and len(pts) < n:
                    pts.append((cup_pos[0] + x, cup_pos[1] + y, z))
        layer += 1
    return pts


class Pour(HeldCup):
    """The pour goal: a hollow cup of N_BALLS balls carried to the bowl and tipped; judged on the balls in it."""

    hollow = True
    params = ("pour_fraction",)
    carry_tilt_deg = CARRY_TILT_DEG

    def __init__(self, task: TaskSpec):
        super().__init__(task)
        self.fraction = float(self.spec.fraction)

    def configure(self, params: dict | None) -> None:
        """`pour_fraction` from the protocol ([analysis]); the task data's `PourGoal.fraction`
        when the protocol does not give one."""
        from ckf.goals import check_params

        self.fraction = check_params(params).get("pour_fraction", float(self.spec.fraction))

    def add_physics(self, spec, task: TaskSpec) -> None:
        """The cup (hollow), the bowl as a floor and a wall ring, and the balls as free bodies in the cup."""
        super().add_physics(spec, task)
        g: PourGoal = self.spec
        bowl = _bowl_object(task, g)
        geom = spec.geom(bowl.name)
        rgba = list(geom.rgba)
        spec.delete(geom)
        r, h = bowl.size
        body = spec.worldbody.add_body(name=bowl.name, pos=list(bowl.pos))
        kw = dict(rgba=rgba, contype=1, conaffinity=1)
        floor_h = 2 * h - BOWL_DEPTH
        body.add_geom(name=f"{bowl.name}_floor", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, floor_h / 2, 0],
                      pos=[0, 0, -h + floor_h / 2], **kw)
        add_ring(body, f"{bowl.name}_wall", r, BOWL_WALL, -h + floor_h, h, 16, **kw)
        cup = self.cup
        bottom = cup.pos[2] - cup.size[1] + WALL
        for name, p in zip(ball_names(), _ball_start(cup.pos, cup.size[0] - WALL, bottom, N_BALLS)):
            b = spec.worldbody.add_body(name=name, pos=list(p))
            j = b.add_freejoint(name=f"{name}_free")
            # like grains more than marbles: they slide and stop instead of rolling for ever
            # (the damping brakes spinning hard; on falling it costs < 1 % over 10 cm)
            j.damping = [BALL_DAMPING, 0.0, 0.0]
            b.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BALL_RADIUS, 0, 0], mass=BALL_MASS,
                       rgba=[0.95, 0.8, 0.2, 1.0], contype=1, conaffinity=1, friction=[0.5, 0.005, 0.0001])
            b.add_site(name=f"{name}_center", size=[0.002, 0, 0])
        self._bowl = bowl
        self._floor_z = bowl.pos[2] - h + floor_h

    def keep_clear(self):
        """The cup where it stands (`HeldCup.keep_clear`) and the goal's own region over the bowl:
        within `radius` of its axis, above its top `top_z` (unbounded above), where the lip must
        be and the contents fall. An obstacle there catches the balls or leaves the full cup no
        room to tip over the bowl; a keyframe there (over the bowl, the pour) gets no blocker."""
        from ckf.goals import Clear

        g: PourGoal = self.spec
        return super().keep_clear() + (Clear(g.center[0], g.center[1], g.radius, g.top_z, math.inf),)

    def object_sites(self, task: TaskSpec) -> list[str]:
        """The cup and every ball (their centre sites are what World.poses() reports)."""
        return [self.cup.name] + ball_names()

    def initial_state(self, world):
        """The balls settled in the standing cup: computed once per process for each task and set
        of obstacles near the cup (`settle_key`: an obstacle that reaches the cup or its contents
        changes how they settle; one farther away does not touch them)."""
        key = self.settle_key(world.obstacles)
        q = _INITIAL.get(key)
        if q is None:
            m, d = world.model, world.data
            mujoco.mj_resetData(m, d)
            home = np.asarray(self.task.home_qpos, float)
            world.kin.set_qpos(home)
            world.kin.set_hand("open")
            mujoco.mj_forward(m, d)
            for _ in range(int(SETTLE_CONTENTS_S / 0.01)):
                world.tick(home)
            q = _INITIAL[key] = d.qpos.copy()
            q.setflags(write=False)
        return q

    def settle_key(self, obstacles) -> tuple:
        """What the settled contents depend on: the task and the obstacles within SETTLE_REACH of
        the cup's bounding sphere (which holds the balls)."""
        c = np.asarray(self.cup.pos, float)
        reach = self.cup.bounding_radius() + SETTLE_REACH
        near = [repr(o.to_dict()) for o in obstacles
                if float(np.linalg.norm(np.asarray(o.pos, float) - c)) <= o.bounding_radius() + reach]
        return (self.task.name, tuple(near))

    def _bind(self, world) -> None:
        super()._bind(world)
        m = world.model
        self._ball_bodies = np.array([m.body(n).id for n in ball_names()])

    def counts(self, world) -> dict[str, int]:
        """Where the balls are now: in the bowl, in the cup, elsewhere."""
        d = world.data
        p = d.xpos[self._ball_bodies]
        g: PourGoal = self.spec
        r = np.hypot(p[:, 0] - g.center[0], p[:, 1] - g.center[1])
        in_bowl = (r <= g.radius) & (p[:, 2] >= self._floor_z - 0.002) & (p[:, 2] <= g.top_z + BALL_RADIUS)
        c, rot = self.cup_state(world)
        local = (p - c) @ rot
        in_cup = (np.hypot(local[:, 0], local[:, 1]) <= self.cup.size[0]) & (np.abs(local[:, 2]) <= self.cup.size[1])
        in_cup &= ~in_bowl
        return {"in_bowl": int(in_bowl.sum()), "in_cup": int(in_cup.sum()),
                "spilled": int(len(p) - in_bowl.sum() - in_cup.sum()), "balls": int(len(p))}

    def judge(self, world, plan, settled: bool):
        """Done when the plan succeeded, the cup was held without a shared failure (dropped, forced through),
        at least the goal's fraction of the balls lie in the bowl, and the world is at rest; else why not."""
        from ckf.world import Outcome

        g: PourGoal = self.spec
        events = tuple(self.events)
        counts = self.counts(world) if self._bound is world else {}

        def fail(reason: str, k, **extra) -> Outcome:
            return Outcome(False, reason, k, reason, events, {**counts, **extra})

        if not plan.success:
            return fail(f"The skill did not plan ({plan.reason}).", plan.failed_keyframe)
        common = self.common_failure(world, max_drop=0.03)
        if common is not None:
            return fail(*common)
        need = math.ceil(self.fraction * counts["balls"] - 1e-9)
        n, total = counts["in_bowl"], counts["balls"]
        if n < need:
            rest = []
            if counts["spilled"]:
                rest.append(f"{counts['spilled']} spilled")
            if counts["in_cup"]:
                rest.append(f"{counts['in_cup']} stayed in the {self.cup.name}")
            more = f" ({', '.join(rest)}; {need} needed)" if rest else f" ({need} needed)"
            return fail(f"Only {n} of {total} balls reached {g.target}{more}.", None)
        if not settled:
            return fail("The balls were still moving at the end.", None)
        return Outcome(True, "", None, f"{n} of {total} balls were poured into {g.target}.", events, counts)


def _bowl_object(task: TaskSpec, g: PourGoal):
    """The scene object under the pour goal's centre (the bowl)."""
    for o in task.objects:
        if o.collides and abs(o.pos[0] - g.center[0]) < 1e-6 and abs(o.pos[1] - g.center[1]) < 1e-6:
            return o
    raise ValueError(f"task {task.name!r}: no object stands at the pour goal's centre {g.center}")


# -- the fast kinematic check (ckf.task_check, `--measure kinematic`) -------------------------------
class PourChecker(GoalChecker):
    """The pour goal: the held object tipped past its pouring angle with its lip over the target and
    above its rim; decided at the first keyframe where it is tipped far enough."""

    goal: PourGoal
    FAILURES = {
        1: ("tipped the {obj} with its lip {v:.1f} cm outside {target}: spilled",
            "tipped the {obj} with its lip outside {target}"),
        2: ("tipped the {obj} with its lip {v:.1f} cm below the rim of {target}",
            "tipped the {obj} with its lip below the rim of {target}"),
        3: ("never tipped the {obj} past its pouring angle ({goal.min_tilt_deg:.0f} deg; at most {v:.0f} deg)",
            "never tipped the {obj} far enough to pour"),
    }

    def __init__(self, task, goal, n=1):
        super().__init__(task, goal, n)
        self.decided = np.zeros(n, bool)
        self.max_tilt = np.zeros(n)

    def judge_many(self, obj, centre, rot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tipped past the pouring angle, failure code (0 = poured), number) per object."""
        g = self.goal
        tilt = np.degrees(np.arccos(np.clip(rot[:, 2, 2], -1.0, 1.0)))
        tipped = tilt >= g.min_tilt_deg
        lip = lip_point(obj, centre, rot)
        off = np.hypot(lip[:, 0] - g.center[0], lip[:, 1] - g.center[1]) - g.radius
        code = np.where(off > 0, 1, np.where(lip[:, 2] <= g.top_z, 2, 0))
        value = np.where(code == 1, 100 * off, 100 * (g.top_z - lip[:, 2]))
        return tipped, code, value

    def judge(self, obj, centre, rot, i) -> TaskVerdict | None:
        """The verdict on one held object at keyframe i; None while it is not tipped far enough."""
        tipped, code, value = self.judge_many(obj, np.atleast_2d(centre), np.asarray(rot).reshape(1, 3, 3))
        if not tipped[0]:
            return None
        if code[0] == 0:
            return TaskVerdict(True, "", i)
        self.code[:1], self.value[:1], self.kf[:1] = code[0], value[0], i
        full, kind = self.text(0)
        return TaskVerdict(False, full, i, kind)

    def on_keyframe(self, i, world):
        """Judge each carried, undecided sample whose object is tipped past the pouring angle now."""
        m = world.carried & ~self.decided
        if not m.any():
            return
        idx = np.nonzero(m)[0]
        tilt = np.degrees(np.arccos(np.clip(world.obj_rot[idx, 2, 2], -1.0, 1.0)))
        self.max_tilt[idx] = np.maximum(self.max_tilt[idx], tilt)
        tipped, code, value = self.judge_many(world.obj, world.obj_pos[idx], world.obj_rot[idx])
        t = idx[tipped]
        self.decided[t] = True
        self.code[t], self.value[t], self.kf[t] = code[tipped], value[tipped], i
        self.ok[t] = code[tipped] == 0

    def finish(self, world):
        """Samples never decided fail: never picked up, or never tipped far enough (their largest tilt)."""
        und = ~self.decided
        self._not_held(world, und)
        m = und & world.grasped
        self.code[m], self.value[m], self.kf[m] = 3, self.max_tilt[m], -1


register("pour", Pour)
register_goal_checker("pour", PourChecker)
