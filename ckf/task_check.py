"""Does a sequence of tool poses do the task? The kinematic check behind task-valid success.

The study does not simulate grasping, so the held object is modelled simply (issue 16): it
attaches to the hand when the hand closes with the tool point at it (`ckf.tasks.Grasp`), then
moves rigidly with the tool, and detaches when the hand opens. The task's goal
(`TaskSpec.goal`: PlaceGoal, PourGoal or LidGoal, plain data in `ckf.tasks`) is then checked on
the poses: where and how the object was released, whether it was tipped with its lip over the
bowl, whether the lid was pushed past its tipping angle. Between two poses the tool is taken to
move in a straight line (only the lid cares: it is pushed along that line).

`check_poses(task, start, poses)` checks one sequence (e.g. a plan's reached goal poses);
`region_fraction(task, skill, start, rng, n)` checks `n` sequences drawn uniformly from the
skill's boxes (one point per c-keyframe each), so a box larger than the task allows scores
below a well-sized one even when the planner's first goal (the box centre) happens to work.

Goal kinds are an extension point: `GOAL_CHECKERS[kind]` is the class that follows a goal of
that kind through the poses (`register_goal_checker`).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Sequence

import numpy as np

from ckf.skill import Skill
from ckf.tasks import Grasp, LidGoal, PlaceGoal, PourGoal, SceneObject, TaskSpec, get_task

#: Goal samples drawn per c-keyframe and environment for the region fraction.
REGION_SAMPLES = 16
#: An environment counts as "does the task" only if at least this fraction of the goal samples
#: does it too: a c-keyframe region is a promise that ANY point in it will do (Sec. III).
REGION_QUORUM = 0.75
#: Tool line steps (m) when following a pushed lid between two poses.
SWEEP_STEP = 0.005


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


# -- the held object --------------------------------------------------------------------------
def _axis_frame(obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    return np.array(obj.pos, float), quat_matrix(obj.quat)


def _half_height(obj: SceneObject) -> float:
    return obj.size[1] if obj.kind == "cylinder" else obj.size[2]


def _distance_outside(obj: SceneObject, centre: np.ndarray, rot: np.ndarray, p: np.ndarray,
                      reach: float) -> float:
    """How far (m) the point p lies outside the object's body grown by `reach` (0 if inside)."""
    local = rot.T @ (p - centre)
    if obj.kind == "cylinder":
        radial = max(0.0, math.hypot(local[0], local[1]) - obj.size[0] - reach)
        axial = max(0.0, -obj.size[1] - local[2], local[2] - obj.size[1] - reach)
        return math.hypot(radial, axial)
    out = np.maximum(np.abs(local) - np.asarray(obj.size) - reach, 0.0)
    return float(np.linalg.norm(out))


def tilt_deg(rot: np.ndarray) -> float:
    """Angle (degrees) between the object's own z axis and the world's vertical."""
    return math.degrees(math.acos(max(-1.0, min(1.0, float(rot[2, 2])))))


def lip_point(obj: SceneObject, centre: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """The lowest point of a cylinder's top rim (where a tipped cup pours from)."""
    axis = rot[:, 2]
    top = centre + _half_height(obj) * axis
    down = np.array([0.0, 0.0, -1.0])
    perp = down - float(down @ axis) * axis
    n = float(np.linalg.norm(perp))
    if n < 1e-9:  # upside down or upright: every rim point is equally low
        return top
    return top + obj.size[0] * perp / n


# -- goal checkers (one per goal kind) ---------------------------------------------------------
class GoalChecker:
    """Follows one goal through the poses; the World calls the hooks, `verdict` decides."""

    def __init__(self, task: TaskSpec, goal):
        self.task, self.goal = task, goal

    def on_move(self, a: np.ndarray, b: np.ndarray) -> None:
        """The tool moved in a straight line from a to b."""

    def on_keyframe(self, i: int, world: "World") -> None:
        """The tool reached c-keyframe i (hand action not yet applied)."""

    def on_release(self, i: int, world: "World") -> None:
        """The hand opened at c-keyframe i while holding the object."""

    def verdict(self, world: "World") -> TaskVerdict:
        raise NotImplementedError


def _not_held_reason(world: "World") -> str:
    g = world.grasp
    name = g.object if g else "object"
    if world.grasped_at is not None:
        return ""
    if world.close_misses:
        i, dist = min(world.close_misses, key=lambda m: m[1])
        return (f"the hand closed {100 * dist:.0f} cm from the {name} (c-keyframe {i + 1}): "
                f"it never picked the {name} up")
    return f"the hand never closed at the {name}: it never picked it up"


class PlaceChecker(GoalChecker):
    goal: PlaceGoal

    def __init__(self, task, goal):
        super().__init__(task, goal)
        self.last: TaskVerdict | None = None

    def judge(self, obj: SceneObject, centre: np.ndarray, rot: np.ndarray, i: int | None) -> TaskVerdict:
        g = self.goal
        base = centre - _half_height(obj) * rot[:, 2]
        dx, dy = base[0] - g.center[0], base[1] - g.center[1]
        name = obj.name
        if g.radius is not None:
            off = math.hypot(dx, dy) - g.radius
            if off > 0:
                return TaskVerdict(False, f"released the {name} {100 * off:.1f} cm outside {g.target}", i,
                                   f"released the {name} outside {g.target}")
        if g.half is not None:
            off = max(abs(dx) - g.half[0], abs(dy) - g.half[1])
            if off > 0:
                return TaskVerdict(False, f"released the {name} {100 * off:.1f} cm off {g.target}", i,
                                   f"released the {name} off {g.target}")
        tilt = tilt_deg(rot)
        if tilt > g.max_tilt_deg:
            return TaskVerdict(False, f"released the {name} tilted {tilt:.0f} deg (upright is within "
                                      f"{g.max_tilt_deg:.0f} deg): it falls over", i,
                               f"released the {name} tilted: it falls over")
        h = base[2] - g.surface_z
        if h > g.max_drop:
            return TaskVerdict(False, f"released the {name} {100 * h:.1f} cm above {g.target} "
                                      f"(at most {100 * g.max_drop:.0f} cm): it falls over", i,
                               f"released the {name} too high above {g.target}")
        if h < -g.max_sink:
            return TaskVerdict(False, f"released the {name} {100 * -h:.1f} cm below the top of "
                                      f"{g.target}: the hand pushes it into the surface", i,
                               f"released the {name} too low (pushed into {g.target})")
        return TaskVerdict(True, "", i)

    def on_release(self, i, world):
        self.last = self.judge(world.obj, world.obj_pos, world.obj_rot, i)

    def verdict(self, world):
        if world.carried:
            return TaskVerdict(False, f"the {self.goal.object} is still in the hand at the end "
                                      "(the hand never opens after picking it up)", None)
        if self.last is None:
            why = _not_held_reason(world)
            return TaskVerdict(False, why or f"the {self.goal.object} was never released", None,
                               f"never picked the {self.goal.object} up" if why else "")
        return self.last


class PourChecker(GoalChecker):
    goal: PourGoal

    def __init__(self, task, goal):
        super().__init__(task, goal)
        self.decided: TaskVerdict | None = None
        self.max_tilt = 0.0

    def judge(self, obj: SceneObject, centre: np.ndarray, rot: np.ndarray, i: int | None) -> TaskVerdict | None:
        """None while the cup is not tipped past the pouring angle."""
        g = self.goal
        tilt = tilt_deg(rot)
        self.max_tilt = max(self.max_tilt, tilt)
        if tilt < g.min_tilt_deg:
            return None
        lip = lip_point(obj, centre, rot)
        off = math.hypot(lip[0] - g.center[0], lip[1] - g.center[1]) - g.radius
        if off > 0:
            return TaskVerdict(False, f"tipped the {obj.name} {tilt:.0f} deg with its lip "
                                      f"{100 * off:.1f} cm outside {g.target}: spilled", i,
                               f"tipped the {obj.name} with its lip outside {g.target}")
        if lip[2] <= g.top_z:
            return TaskVerdict(False, f"tipped the {obj.name} with its lip below the rim of {g.target}", i)
        return TaskVerdict(True, "", i)

    def on_keyframe(self, i, world):
        if self.decided is None and world.carried:
            self.decided = self.judge(world.obj, world.obj_pos, world.obj_rot, i)

    def verdict(self, world):
        if self.decided is not None:
            return self.decided
        why = _not_held_reason(world)
        if why:
            return TaskVerdict(False, why, None, f"never picked the {self.goal.object} up")
        return TaskVerdict(False, f"never tipped the {self.goal.object} past its pouring angle "
                                  f"({self.goal.min_tilt_deg:.0f} deg; at most {self.max_tilt:.0f} deg)", None,
                           f"never tipped the {self.goal.object} far enough to pour")


class LidChecker(GoalChecker):
    goal: LidGoal

    def __init__(self, task, goal):
        super().__init__(task, goal)
        self.angle = 0.0          # degrees from upright towards closed
        self.closed = False
        self.behind = True
        self.touched = False
        self.closed_at: int | None = None
        self._kf = 0

    def on_keyframe(self, i, world):
        self._kf = i + 1
        if self.closed and self.closed_at is None:
            self.closed_at = i

    def on_move(self, a, b):
        if self.closed:
            return
        g = self.goal
        n = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / SWEEP_STEP)))
        pts = a + np.outer(np.arange(1, n + 1) / n, b - a)
        dx, dz = pts[:, 0] - g.hinge[0], pts[:, 2] - g.hinge[1]
        phi = np.degrees(np.arctan2(dx, dz))
        r = np.hypot(dx, dz)
        near = (np.abs(pts[:, 1] - g.center_y) <= g.half_width + g.tool_radius) & \
               (r <= g.length + g.tool_radius) & (r >= 0.02)
        for k in range(n):
            if near[k] and self.behind and phi[k] > self.angle:
                self.angle = float(phi[k])
                self.touched = True
                if self.angle >= g.falls_shut_deg:
                    self.closed = True
                    self.angle = 90.0
                    return
            self.behind = phi[k] <= self.angle + 1e-9

    def verdict(self, world):
        if self.closed:
            return TaskVerdict(True, "", self.closed_at)
        g = self.goal
        if not self.touched:
            return TaskVerdict(False, f"the hand never pushed the {g.object} from behind (the robot's side)", None)
        return TaskVerdict(False, f"pushed the {g.object} only {self.angle:.0f} deg past upright "
                                  f"(it falls shut past {g.falls_shut_deg:.0f} deg)", None,
                           f"did not push the {g.object} far enough to fall shut")


GOAL_CHECKERS: dict[str, type[GoalChecker]] = {"place": PlaceChecker, "pour": PourChecker,
                                               "close_lid": LidChecker}


def register_goal_checker(kind: str, cls: type[GoalChecker]) -> None:
    """Add a checker for a new goal kind (a goal dataclass whose `kind` is `kind`)."""
    GOAL_CHECKERS[kind] = cls


# -- the world: the held object following the tool -----------------------------------------------
class World:
    """The task's manipulated object and the hand, stepped through tool poses."""

    def __init__(self, task: TaskSpec, start_position: np.ndarray, start_hand: str = "open"):
        self.task = task
        self.grasp: Grasp | None = task.grasp
        self.obj = task.object(self.grasp.object) if self.grasp else None
        if self.obj is not None:
            self.obj_pos, self.obj_rot = _axis_frame(self.obj)
        self.carried = False
        self.rel_pos = self.rel_rot = None
        self.hand = start_hand
        self.tool = np.asarray(start_position, float)
        self.grasped_at: int | None = None
        self.close_misses: list[tuple[int, float]] = []
        if task.goal is None:
            raise ValueError(f"task {task.name!r} states no goal (TaskSpec.goal)")
        self.checker = GOAL_CHECKERS[task.goal.kind](task, task.goal)

    def step(self, i: int, pose: Pose) -> None:
        p, m = np.asarray(pose.position, float), np.asarray(pose.matrix, float)
        self.checker.on_move(self.tool, p)
        self.tool = p
        if self.carried:
            self.obj_pos = p + m @ self.rel_pos
            self.obj_rot = m @ self.rel_rot
        self.checker.on_keyframe(i, self)
        if pose.hand == self.hand:
            return
        if pose.hand == "closed" and self.obj is not None and not self.carried:
            dist = _distance_outside(self.obj, self.obj_pos, self.obj_rot, p, self.grasp.reach)
            if dist <= 0.0:
                self.carried = True
                self.grasped_at = i
                self.rel_pos = m.T @ (self.obj_pos - p)
                self.rel_rot = m.T @ self.obj_rot
            else:
                self.close_misses.append((i, dist))
        elif pose.hand == "open" and self.carried:
            self.carried = False
            self.checker.on_release(i, self)
        self.hand = pose.hand

    def verdict(self) -> TaskVerdict:
        return self.checker.verdict(self)


def check_poses(task: TaskSpec | str, start_position: Sequence[float], poses: Sequence[Pose],
                start_hand: str = "open") -> TaskVerdict:
    """Whether the tool moving from `start_position` through `poses` (in order) does the task."""
    world = World(get_task(task), np.asarray(start_position, float), start_hand)
    for i, pose in enumerate(poses):
        world.step(i, pose)
    return world.verdict()


def plan_poses(plan) -> list[Pose]:
    """The tool poses a plan reached at its c-keyframes (with the hand state after each)."""
    return [Pose(np.asarray(k.goal_position, float), quat_matrix(k.goal_quat), k.hand)
            for k in plan.keyframes if k.success]


def check_plan(task: TaskSpec | str, plan, start_position: Sequence[float]) -> TaskVerdict:
    """Whether a successful plan's reached poses do the task (a failed plan does not)."""
    if not plan.success:
        return TaskVerdict(False, f"did not plan ({plan.reason})", plan.failed_keyframe)
    return check_poses(task, start_position, plan_poses(plan))


def region_fraction(task: TaskSpec | str, skill: Skill, start_position: Sequence[float],
                    rng: np.random.Generator, n: int = REGION_SAMPLES) -> RegionResult:
    """Fraction of `n` goal samples (one uniform point in every c-keyframe's box each, with the
    keyframe's orientation and hand) that do the task."""
    task = get_task(task)
    kfs = skill.keyframes
    if not kfs or n <= 0:
        return RegionResult(0.0, 0, max(n, 0), "the skill has no c-keyframes")
    mats = [quat_matrix(k.orientation) for k in kfs]
    points = [k.sample(n, rng) for k in kfs]
    ok = 0
    reasons: collections.Counter[str] = collections.Counter()
    for j in range(n):
        v = check_poses(task, start_position, [Pose(points[i][j], mats[i], k.hand) for i, k in enumerate(kfs)])
        if v.done:
            ok += 1
        else:
            reasons[v.kind or v.reason] += 1
    reason = ""
    if reasons:
        kind, count = reasons.most_common(1)[0]
        reason = f"{count} of {n} {kind}"
    return RegionResult(ok / n, ok, n, reason)





@dataclasses.dataclass(frozen=True)
class TaskOutcome:
    """Task-valid success in one environment: planned, the plan does the task, and the boxes'
    goal region does it (at least REGION_QUORUM of the samples)."""

    done: bool
    fraction: float
    reason: str = ""


def assess(task: TaskSpec | str, skill: Skill, plan, start_position: Sequence[float],
           rng: np.random.Generator, n: int = REGION_SAMPLES) -> TaskOutcome:
    """The task outcome of a skill's plan in one environment (`rng` draws the goal samples)."""
    region = region_fraction(task, skill, start_position, rng, n)
    if not plan.success:
        return TaskOutcome(False, region.fraction, f"did not plan ({plan.reason})")
    v = check_plan(task, plan, start_position)
    if not v.done:
        at = "" if v.keyframe is None else f" at c-keyframe {v.keyframe + 1}"
        return TaskOutcome(False, region.fraction, f"the planned motion{at}: {v.reason}")
    if region.fraction < REGION_QUORUM:
        return TaskOutcome(False, region.fraction,
                           f"only {region.n_ok} of {region.n} goal samples in the boxes do the task "
                           f"({region.reason})")
    return TaskOutcome(True, region.fraction, "")
