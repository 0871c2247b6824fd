"""Does a sequence of tool poses do the task? The kinematic check behind task-valid success.

The study does not simulate grasping, so the held object is modelled simply (issue 16): it
attaches to the hand when the hand closes with the tool point at it (`ckf.tasks.Grasp`), then
moves rigidly with the tool, and detaches when the hand opens. The task's goal
(`TaskSpec.goal`: PlaceGoal, PourGoal or LidGoal, plain data in `ckf.tasks`) is then checked on
the poses: where and how the object was released, whether it was tipped with its lip over the
bowl, whether the lid was pushed past its tipping angle. Between two poses the tool is taken to
move in a straight line, or along the plan's own tool path when it is given (only the lid
cares: it is pushed along the path; the plan check uses the real path, the goal samples of the
region check a straight line).

`check_poses(task, start, poses)` checks one sequence (e.g. a plan's reached goal poses);
`region_fraction(task, skill, start, rng, n)` checks `n` sequences drawn uniformly from the
skill's boxes (one point per c-keyframe each), so a box larger than the task allows scores
below a well-sized one even when the planner's first goal (the box centre) happens to work.

Goal kinds are an extension point: `GOAL_CHECKERS[kind]` is the class that follows a goal of
that kind through the poses (`register_goal_checker`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from ckf import kfgeom
from ckf.skill import Skill
from ckf.tasks import (DOWN, TOOL_TO_WRIST, Grasp, LidGoal, PlaceGoal, PourGoal, SceneObject, TaskSpec,
                       get_task)

#: Goal samples drawn per c-keyframe and environment for the region fraction.
REGION_SAMPLES = 16
#: An environment counts as "does the task" only if at least this fraction of the goal samples
#: does it too: a c-keyframe region is a promise that ANY point in it will do (Sec. III).
REGION_QUORUM = 0.75
#: Tool line steps (m) when following a pushed lid between two poses.
SWEEP_STEP = 0.005
#: Points of the hand, in the tool frame, from the finger tips to the wrist (they push a lid).
HAND_POINTS = np.outer(np.linspace(0.0, 1.0, 5), TOOL_TO_WRIST)


def quat_matrix(q: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix of a w-x-y-z quaternion (normalised here)."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@dataclasses.dataclass(frozen=True)
class Pose:
    """A tool pose reached at a c-keyframe and the hand state after it."""

    position: np.ndarray
    matrix: np.ndarray
    hand: str


@dataclasses.dataclass(frozen=True)
class TaskVerdict:
    done: bool
    reason: str = ""                 # "" when done; otherwise what went wrong, in words
    keyframe: int | None = None      # the c-keyframe (0-based) that decided, when one did
    kind: str = ""                   # the reason without numbers (failures of one kind count together)


@dataclasses.dataclass(frozen=True)
class RegionResult:
    fraction: float
    n_ok: int
    n: int
    reason: str = ""                 # the commonest failure among the samples ("" if none failed)
    keyframe: int | None = None      # the c-keyframe where that failure is most often decided


# -- the held object --------------------------------------------------------------------------
def _half_height(obj: SceneObject) -> float:
    return obj.size[1] if obj.kind == "cylinder" else obj.size[2]


def _distance_outside(obj: SceneObject, centre: np.ndarray, rot: np.ndarray, p: np.ndarray,
                      reach: float) -> np.ndarray:
    """How far (m) each point p[j] lies outside object j's body grown by `reach` (0 if inside);
    centre/p (n, 3), rot (n, 3, 3)."""
    local = np.einsum("nji,nj->ni", rot, p - centre)
    if obj.kind == "cylinder":
        radial = np.maximum(0.0, np.hypot(local[:, 0], local[:, 1]) - obj.size[0] - reach)
        axial = np.maximum(0.0, np.maximum(-obj.size[1] - local[:, 2], local[:, 2] - obj.size[1] - reach))
        return np.hypot(radial, axial)
    out = np.maximum(np.abs(local) - np.asarray(obj.size) - reach, 0.0)
    return np.linalg.norm(out, axis=1)


def tilt_deg(rot: np.ndarray) -> np.ndarray | float:
    """Angle (degrees) between the object's own z axis and the world's vertical ((3,3) or (n,3,3))."""
    t = np.degrees(np.arccos(np.clip(np.asarray(rot)[..., 2, 2], -1.0, 1.0)))
    return float(t) if np.ndim(t) == 0 else t


def lip_point(obj: SceneObject, centre: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """The lowest point of a cylinder's top rim (where a tipped cup pours from); centre (3,) or
    (n, 3), rot (3, 3) or (n, 3, 3)."""
    single = np.ndim(centre) == 1
    c = np.atleast_2d(np.asarray(centre, float))
    r = np.asarray(rot, float).reshape(-1, 3, 3)
    axis = r[:, :, 2]
    top = c + _half_height(obj) * axis
    perp = np.array([0.0, 0.0, -1.0]) + axis[:, 2:3] * axis  # -z minus its component along the axis
    n = np.linalg.norm(perp, axis=1, keepdims=True)
    # upright or upside down: every rim point is equally low, the top centre stands for them
    lip = np.where(n > 1e-9, top + obj.size[0] * perp / np.maximum(n, 1e-12), top)
    return lip[0] if single else lip


# -- goal checkers (one per goal kind) ---------------------------------------------------------
NOT_HELD, NEVER_RELEASED, STILL_HELD = 90, 91, 92


class GoalChecker:
    """Follows one goal through the poses of n samples at once; the World calls the hooks.

    Each sample ends with `ok[j]`, or a failure `code[j]` (a key of FAILURES: the reason with
    its number `value[j]`, and the same without numbers) decided at c-keyframe `kf[j]`."""

    FAILURES: dict[int, tuple[str, str]] = {}
    #: whether the constructor takes the scene's obstacles (4th argument)
    USES_OBSTACLES = False
    #: whether the path between poses matters (on_move), not only the poses
    USES_PATH = False

    def __init__(self, task: TaskSpec, goal, n: int = 1):
        self.task, self.goal, self.n = task, goal, n
        self.ok = np.zeros(n, bool)
        self.code = np.zeros(n, int)
        self.value = np.zeros(n)
        self.kf = np.full(n, -1)

    def on_move(self, a: np.ndarray, b: np.ndarray) -> None:
        """The tools moved in straight lines from a[j] to b[j]."""

    def on_keyframe(self, i: int, world: "World") -> None:
        """The tools reached c-keyframe i (hand action not yet applied)."""

    def on_release(self, i: int, world: "World", mask: np.ndarray) -> None:
        """The hands of the `mask` samples opened at c-keyframe i while holding the object."""

    def finish(self, world: "World") -> None:
        raise NotImplementedError

    def _not_held(self, world: "World", mask: np.ndarray) -> None:
        m = mask & ~world.grasped
        self.code[m] = NOT_HELD
        self.value[m] = world.miss_dist[m]
        self.kf[m] = world.miss_kf[m]

    def text(self, j: int) -> tuple[str, str]:
        """(reason with numbers, reason without) of sample j's failure."""
        obj = self.goal.object
        target = getattr(self.goal, "target", "")
        c, v, k = int(self.code[j]), float(self.value[j]), int(self.kf[j])
        if c == NOT_HELD:
            if k < 0:
                return (f"the hand never closed at the {obj}: it never picked it up", f"never picked the {obj} up")
            return (f"the hand closed {100 * v:.0f} cm from the {obj} (c-keyframe {k + 1}): it never "
                    f"picked the {obj} up", f"never picked the {obj} up")
        if c == NEVER_RELEASED:
            return f"the {obj} was never released", f"never released the {obj}"
        if c == STILL_HELD:
            return (f"the {obj} is still in the hand at the end (the hand never opens after picking it up)",
                    f"the {obj} is still in the hand at the end")
        full, kind = self.FAILURES[c]
        fmt = dict(obj=obj, target=target, v=v, goal=self.goal)
        return full.format(**fmt), kind.format(**fmt)


class PlaceChecker(GoalChecker):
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
        code, value = self.judge_many(world.obj, world.obj_pos[mask], world.obj_rot[mask])
        self.released[mask] = True
        self.rel_code[mask], self.rel_value[mask], self.rel_kf[mask] = code, value, i

    def finish(self, world):
        still = world.carried
        self.code[still], self.kf[still] = STILL_HELD, -1
        never = ~still & ~self.released
        self._not_held(world, never)
        self.code[never & world.grasped] = NEVER_RELEASED
        rel = ~still & self.released
        self.code[rel], self.value[rel], self.kf[rel] = self.rel_code[rel], self.rel_value[rel], self.rel_kf[rel]
        self.ok = rel & (self.rel_code == 0)


class PourChecker(GoalChecker):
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
        und = ~self.decided
        self._not_held(world, und)
        m = und & world.grasped
        self.code[m], self.value[m], self.kf[m] = 3, self.max_tilt[m], -1


class LidChecker(GoalChecker):
    goal: LidGoal
    USES_OBSTACLES = True
    USES_PATH = True
    FAILURES = {
        1: ("the hand never pushed the {obj} from behind (the robot's side)",
            "the hand never pushed the {obj} from behind"),
        2: ("pushed the {obj} only {v:.0f} deg past upright (it falls shut past {goal.falls_shut_deg:.0f} deg)",
            "did not push the {obj} far enough to fall shut"),
        3: ("an obstacle stops the {obj} {v:.0f} deg past upright (closed is {goal.closed_deg:.0f}+): "
            "it cannot close in this scene", "an obstacle stops the {obj} before it is closed"),
    }

    def __init__(self, task, goal, n=1, obstacles=()):
        super().__init__(task, goal, n)
        self.limit = lid_limit_deg(goal, obstacles)  # where an obstacle stops the turning lid
        self.angle = np.zeros(n)          # degrees from upright towards closed
        self.closed = np.zeros(n, bool)
        self.behind = np.ones(n, bool)
        self.touched = np.zeros(n, bool)
        self.closed_at = np.full(n, -1)

    def on_keyframe(self, i, world):
        new = self.closed & (self.closed_at < 0)
        self.closed_at[new] = i

    def on_move(self, a, b):
        """a, b: hand points (n, P, 3) before and after the move (each moving straight)."""
        if self.closed.all():
            return
        g = self.goal
        if self.behind.ndim == 1:
            self.behind = np.ones(a.shape[:2], bool)
        steps = int(math.ceil(float(np.max(np.linalg.norm(b - a, axis=2))) / SWEEP_STEP)) or 1
        for k in range(1, steps + 1):
            p = a + (k / steps) * (b - a)
            dx, dz = p[..., 0] - g.hinge[0], p[..., 2] - g.hinge[1]
            phi = np.degrees(np.arctan2(dx, dz))
            r = np.hypot(dx, dz)
            near = (np.abs(p[..., 1] - g.center_y) <= g.half_width + g.tool_radius) & \
                   (r <= g.length + g.tool_radius) & (r >= 0.02)
            push = near & self.behind & (phi > self.angle[:, None]) & ~self.closed[:, None]
            if push.any():
                reach = np.where(push, np.minimum(phi, self.limit), -np.inf).max(axis=1)
                self.angle = np.maximum(self.angle, reach)
                self.touched |= push.any(axis=1)
                shut = ~self.closed & (self.angle >= g.falls_shut_deg)
                self.closed |= shut
                self.angle[shut] = min(90.0, self.limit)
            self.behind = np.where(self.closed[:, None], self.behind, phi <= self.angle[:, None] + 1e-9)

    def finish(self, world):
        shut = self.closed & (self.angle >= self.goal.closed_deg)
        self.ok = shut
        self.kf = np.where(self.closed, self.closed_at, -1)
        self.code[~self.closed & ~self.touched] = 1
        m = ~self.closed & self.touched
        self.code[m], self.value[m] = 2, self.angle[m]
        m = self.closed & ~shut
        self.code[m], self.value[m] = 3, self.angle[m]


def obstacle_aabb(o: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-extents of an axis-aligned box around a (rotated) box or cylinder."""
    rot = quat_matrix(o.quat)
    local = np.array(o.size if o.kind == "box" else (o.size[0], o.size[0], o.size[1]), float)
    return np.array(o.pos, float), np.abs(rot) @ local


def lid_limit_deg(goal: LidGoal, obstacles: Sequence[SceneObject], grid: int = 9) -> float:
    """The angle (degrees past upright) at which the turning lid first meets an obstacle, 90 if
    none is in its way: the smallest angle of an obstacle point (a grid over each obstacle's
    bounding box in the x-z plane) within the lid's reach and width on its closing side."""
    limit = 90.0
    hx, hz = goal.hinge
    for o in obstacles:
        if not o.collides:
            continue
        c, h = obstacle_aabb(o)
        if abs(c[1] - goal.center_y) > h[1] + goal.half_width:
            continue
        xs = np.linspace(c[0] - h[0], c[0] + h[0], grid) - hx
        zs = np.linspace(c[2] - h[2], c[2] + h[2], grid) - hz
        dx, dz = np.meshgrid(xs, zs)
        inside = (dx >= 0) & (dz >= 0) & (np.hypot(dx, dz) <= goal.length)
        if inside.any():
            limit = min(limit, float(np.degrees(np.arctan2(dx[inside], dz[inside])).min()))
    return limit


GOAL_CHECKERS: dict[str, type[GoalChecker]] = {"place": PlaceChecker, "pour": PourChecker,
                                               "close_lid": LidChecker}


def register_goal_checker(kind: str, cls: type[GoalChecker]) -> None:
    """Add a checker for a new goal kind (a goal dataclass whose `kind` is `kind`)."""
    GOAL_CHECKERS[kind] = cls


# -- the world: the held object following the tool -----------------------------------------------
class World:
    """n copies of the task's manipulated object and the hand, stepped through tool poses."""

    def __init__(self, task: TaskSpec, start_position: np.ndarray, n: int = 1, start_hand: str = "open",
                 obstacles: Sequence[SceneObject] = ()):
        self.task, self.n = task, n
        self.grasp: Grasp | None = task.grasp
        self.obj = task.object(self.grasp.object) if self.grasp else None
        if self.obj is not None:
            self.obj_pos = np.tile(np.array(self.obj.pos, float), (n, 1))
            self.obj_rot = np.tile(quat_matrix(self.obj.quat), (n, 1, 1))
            self.rel_pos = np.zeros((n, 3))
            self.rel_rot = np.tile(np.eye(3), (n, 1, 1))
        self.carried = np.zeros(n, bool)
        self.grasped = np.zeros(n, bool)
        self.miss_dist = np.full(n, np.inf)
        self.miss_kf = np.full(n, -1)
        self.hand = start_hand
        pos, mat = _start(start_position)
        self.tool = np.tile(pos, (n, 1))
        self.points = self.tool[:, None, :] + (mat @ HAND_POINTS.T).T[None]
        if task.goal is None:
            raise ValueError(f"task {task.name!r} states no goal (TaskSpec.goal)")
        cls = GOAL_CHECKERS[task.goal.kind]
        # goals that obstacles can get in the way of take them (the lid's sweep)
        self.checker = cls(task, task.goal, n, obstacles) if cls.USES_OBSTACLES else cls(task, task.goal, n)

    def step(self, i: int, positions: np.ndarray, matrices: np.ndarray, hand: str,
             via: np.ndarray | None = None) -> None:
        """All n tools reach c-keyframe i at positions (n,3), rotations (n,3,3) or one (3,3);
        `via` = (positions (m,3), rotations (m,3,3)): the tool poses passed on the way (n = 1 only;
    else every hand point moves in a straight line)."""
        p = np.asarray(positions, float).reshape(self.n, 3)
        m = np.broadcast_to(np.asarray(matrices, float), (self.n, 3, 3))
        if via is not None and self.n == 1 and len(via[0]):
            for q, r in zip(np.asarray(via[0], float).reshape(-1, 3), np.asarray(via[1], float).reshape(-1, 3, 3)):
                pts = q[None, None, :] + (r @ HAND_POINTS.T).T[None]
                self.checker.on_move(self.points, pts)
                self.points = pts
        pts = p[:, None, :] + np.einsum("nij,pj->npi", m, HAND_POINTS)
        self.checker.on_move(self.points, pts)
        self.points = pts
        self.tool = p
        c = self.carried
        if c.any():
            self.obj_pos[c] = p[c] + np.einsum("nij,nj->ni", m[c], self.rel_pos[c])
            self.obj_rot[c] = m[c] @ self.rel_rot[c]
        self.checker.on_keyframe(i, self)
        if hand == self.hand:
            return
        if hand == "closed" and self.obj is not None:
            free = ~c
            dist = _distance_outside(self.obj, self.obj_pos, self.obj_rot, p, self.grasp.reach)
            take = free & (dist <= 0.0)
            miss = free & ~take & (dist < self.miss_dist)
            self.miss_dist[miss], self.miss_kf[miss] = dist[miss], i
            if take.any():
                self.carried |= take
                self.grasped |= take
                mt = np.swapaxes(m[take], 1, 2)
                self.rel_pos[take] = np.einsum("nij,nj->ni", mt, self.obj_pos[take] - p[take])
                self.rel_rot[take] = mt @ self.obj_rot[take]
        elif hand == "open" and c.any():
            self.carried = np.zeros(self.n, bool)
            self.checker.on_release(i, self, c)
        self.hand = hand

    def finish(self) -> GoalChecker:
        self.checker.finish(self)
        return self.checker


def _start(start) -> tuple[np.ndarray, np.ndarray]:
    """(position, rotation) of a start given as a Pose or a position (then pointing down)."""
    if isinstance(start, Pose):
        return np.asarray(start.position, float), np.asarray(start.matrix, float)
    return np.asarray(start, float), quat_matrix(DOWN)


def _verdict(checker: GoalChecker, j: int) -> TaskVerdict:
    k = int(checker.kf[j])
    kf = None if k < 0 else k
    if checker.ok[j]:
        return TaskVerdict(True, "", kf)
    full, kind = checker.text(j)
    return TaskVerdict(False, full, kf, kind)


def check_poses(task: TaskSpec | str, start_position: Sequence[float], poses: Sequence[Pose],
                start_hand: str = "open", obstacles: Sequence[SceneObject] = (),
                paths: Sequence[np.ndarray] | None = None) -> TaskVerdict:
    """Whether the tool moving from `start_position` through `poses` (in order) does the task
    (in a scene with these obstacles); `paths[i]` = (positions, rotations) of the tool on the
    way to pose i (else the hand moves straight). `start_position`: a Pose or a position."""
    world = World(get_task(task), start_position, 1, start_hand, obstacles)
    for i, pose in enumerate(poses):
        via = paths[i] if paths is not None and i < len(paths) else None
        world.step(i, np.asarray(pose.position, float)[None], np.asarray(pose.matrix, float)[None], pose.hand,
                   via)
    return _verdict(world.finish(), 0)


def plan_poses(plan) -> list[Pose]:
    """The tool poses a plan reached at its c-keyframes (with the hand state after each)."""
    return [Pose(np.asarray(k.goal_position, float), quat_matrix(k.goal_quat), k.hand)
            for k in plan.keyframes if k.success]


def needs_paths(task: TaskSpec | str) -> bool:
    """Whether the task's goal depends on the path between poses (a pushed lid), not only on
    the poses: then check_plan should get the plan's tool paths."""
    return GOAL_CHECKERS[get_task(task).goal.kind].USES_PATH


def check_plan(task: TaskSpec | str, plan, start_position: Sequence[float],
               obstacles: Sequence[SceneObject] = (), paths: Sequence[np.ndarray] | None = None) -> TaskVerdict:
    """Whether a successful plan's reached poses (and, given, its tool paths) do the task."""
    if not plan.success:
        return TaskVerdict(False, f"did not plan ({plan.reason})", plan.failed_keyframe)
    return check_poses(task, start_position, plan_poses(plan), obstacles=obstacles, paths=paths)


def region_fraction(task: TaskSpec | str, skill: Skill, start_position: Sequence[float],
                    rng: np.random.Generator, n: int = REGION_SAMPLES,
                    obstacles: Sequence[SceneObject] = ()) -> RegionResult:
    """Fraction of `n` goal samples (one uniform point in every c-keyframe's box each, with the
    keyframe's orientation and hand) that do the task; all n followed at once."""
    task = get_task(task)
    kfs = skill.keyframes
    if not kfs or n <= 0:
        return RegionResult(0.0, 0, max(n, 0), "the skill has no c-keyframes")
    world = World(task, start_position, n, "open", obstacles)
    for i, k in enumerate(kfs):
        world.step(i, kfgeom.sample(k, n, rng), kfgeom.matrices(k)[1], k.hand)
    ch = world.finish()
    ok = int(ch.ok.sum())
    if ok == n:
        return RegionResult(1.0, n, n, "", None)
    fail = ~ch.ok
    codes, counts = np.unique(ch.code[fail], return_counts=True)
    top = int(codes[np.argmax(counts)])
    j = int(np.nonzero(fail & (ch.code == top))[0][0])
    kfs_top = ch.kf[fail & (ch.code == top)]
    kfs_top = kfs_top[kfs_top >= 0]
    worst = int(np.bincount(kfs_top).argmax()) if len(kfs_top) else None
    _, kind = ch.text(j)
    return RegionResult(ok / n, ok, n, f"{int(counts.max())} of {n} {kind}", worst)


@dataclasses.dataclass(frozen=True)
class TaskOutcome:
    """Task-valid success in one environment: planned, the plan does the task, and the boxes'
    goal region does it (at least REGION_QUORUM of the samples)."""

    done: bool
    fraction: float
    reason: str = ""
    keyframe: int | None = None      # the c-keyframe that failed (0-based), when one did


def assess(task: TaskSpec | str, skill: Skill, plan, start_position: Sequence[float],
           rng: np.random.Generator, n: int = REGION_SAMPLES,
           obstacles: Sequence[SceneObject] = (), paths: Sequence[np.ndarray] | None = None) -> TaskOutcome:
    """The task outcome of a skill's plan in one environment (`rng` draws the goal samples)."""
    region = region_fraction(task, skill, start_position, rng, n, obstacles)
    if not plan.success:
        return TaskOutcome(False, region.fraction, f"did not plan ({plan.reason})", plan.failed_keyframe)
    v = check_plan(task, plan, start_position, obstacles, paths)
    if not v.done:
        at = "" if v.keyframe is None else f" at c-keyframe {v.keyframe + 1}"
        return TaskOutcome(False, region.fraction, f"the planned motion{at}: {v.reason}", v.keyframe)
    if region.fraction < REGION_QUORUM:
        return TaskOutcome(False, region.fraction,
                           f"only {region.n_ok} of {region.n} goal samples in the boxes do the task "
                           f"({region.reason})", region.keyframe)
    return TaskOutcome(True, region.fraction, "")
