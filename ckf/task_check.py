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

Goal kinds are an extension point: each goal module (`ckf.goals`) owns the class that follows a
goal of its kind through the poses and registers it (`register_goal_checker`; `checker_class(kind)`
gives it): PlaceChecker in ckf.goals.place, PourChecker in ckf.goals.pour, LidChecker in
ckf.goals.lid_check. This module keeps what they share: the held object following the tool
(`World`), the hand's points, the sample bookkeeping (`GoalChecker`) and the checks' drivers.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from ckf import kfgeom
from ckf.skill import Skill
from ckf.tasks import DOWN, Grasp, SceneObject, TaskSpec, get_task

#: Goal samples drawn per c-keyframe and environment for the region fraction.
REGION_SAMPLES = 16
#: An environment counts as "does the task" only if at least this fraction of the goal samples
#: does it too: a c-keyframe region is a promise that ANY point in it will do (Sec. III).
REGION_QUORUM = 0.75
#: Steps (m, the farthest hand point's move) when following a pushed lid between two poses.
SWEEP_STEP = 0.01
#: Moves longer than this (m) are looked at in pieces, to leave out the hand points far from the lid.
SWEEP_CHUNK = 0.03
#: Steps near the lid followed at once (vectorised), at most.
SWEEP_BLOCK = 8
#: Runs of the lid's state for at most this many samples step on Python floats (faster than numpy
#: calls on arrays that small; the same operations, the same results).
FEW_SAMPLES = 2
#: Directions whose support points stand for each of the hand's collision hulls.
HAND_DIRECTIONS = 16


def distance_words(metres: float) -> str:
    """A distance as a reason says it: whole cm, and "less than 1 cm" for what rounds to 0 (the
    page said "the hand closed 0 cm from the cup ... it never picked the cup up")."""
    cm = 100 * float(metres)
    return "less than 1 cm" if cm < 0.5 else f"{cm:.0f} cm"


def _sphere(n: int) -> np.ndarray:
    """n unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    a = math.pi * (1.0 + math.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)

_HAND_POINTS: dict[str, np.ndarray] = {}


def hand_points(hand: str) -> np.ndarray:
    """Points (P, 3) on the hand's collision geometry in the tool frame, with the fingers as
    `hand` ("open"/"closed") sets them; the same P points (same order) for both states.

    From the Jaco model itself (once per process, ~0.3 s): the convex hulls MuJoCo collides
    with, of every collision mesh rigid with the tool (the hand and its fingers), thinned on a
    HAND_VOXEL grid. The arm's links before the last joint are not included."""
    if hand not in _HAND_POINTS:
        import mujoco
        from scipy.spatial import ConvexHull

        from ckf import robot
        from ckf.scenes import compile_scene_model

        m = compile_scene_model("practice")
        d = mujoco.MjData(m)
        kin = robot.Kinematics(m, d)
        hulls = []
        for g in range(m.ngeom):
            body = m.body(m.geom_bodyid[g]).name
            if not (body.startswith(robot.HAND_PREFIX) or body == robot.ARM_PREFIX + "b_6"):
                continue
            if not (m.geom_contype[g] or m.geom_conaffinity[g]) or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
                continue
            mid = m.geom_dataid[g]
            v = np.asarray(m.mesh_vert[m.mesh_vertadr[mid]:m.mesh_vertadr[mid] + m.mesh_vertnum[mid]], float)
            hv = v[ConvexHull(v).vertices]
            # the hull's support points in HAND_DIRECTIONS directions: what a flat face meets
            keep = np.unique(np.argmax(hv @ _sphere(HAND_DIRECTIONS).T, axis=0))
            hulls.append((g, hv[keep]))
        for state in ("open", "closed"):
            kin.set_qpos(np.zeros(6))
            kin.set_hand(state)
            mujoco.mj_forward(m, d)
            sp, sm = d.site_xpos[kin.site_id], d.site_xmat[kin.site_id].reshape(3, 3)
            _HAND_POINTS[state] = np.concatenate(
                [(d.geom_xpos[g] + v @ d.geom_xmat[g].reshape(3, 3).T - sp) @ sm for g, v in hulls])
    return _HAND_POINTS[hand]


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
    """The kinematic check's verdict on one plan: done, or what went wrong in words (`kind`: the same
    without numbers), and the c-keyframe (0-based) that decided."""

    done: bool
    reason: str = ""                 # "" when done; otherwise what went wrong, in words
    keyframe: int | None = None      # the c-keyframe (0-based) that decided, when one did
    kind: str = ""                   # the reason without numbers (failures of one kind count together)


@dataclasses.dataclass(frozen=True)
class RegionResult:
    """How much of the skill's goal region does the task: the fraction (n_ok of n goal samples), the
    commonest failure among the others and the c-keyframe where it is most often decided."""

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

    def on_path(self, seq: np.ndarray) -> None:
        """USES_PATH checkers: the hand points (`hand_points`) of the n samples passed through
        seq (K, n, P, 3) in order, straight between consecutive entries."""

    def on_keyframe(self, i: int, world: "World") -> None:
        """The tools reached c-keyframe i (hand action not yet applied)."""

    def on_release(self, i: int, world: "World", mask: np.ndarray) -> None:
        """The hands of the `mask` samples opened at c-keyframe i while holding the object."""

    def finish(self, world: "World") -> None:
        """The end of the motion: decide every sample's `ok`, or its failure `code`, `value` and `kf`."""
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
            return (f"the hand closed {distance_words(v)} from the {obj} (c-keyframe {k + 1}): it never "
                    f"picked the {obj} up", f"never picked the {obj} up")
        if c == NEVER_RELEASED:
            return f"the {obj} was never released", f"never released the {obj}"
        if c == STILL_HELD:
            return (f"the {obj} is still in the hand at the end (the hand never opens after picking it up)",
                    f"the {obj} is still in the hand at the end")
        full, kind = self.FAILURES[c]
        fmt = dict(obj=obj, target=target, v=v, goal=self.goal)
        return full.format(**fmt), kind.format(**fmt)




#: The checker class of each goal kind: each goal module (ckf.goals.place, .pour, .lid_check)
#: registers its own (`register_goal_checker`); `checker_class` loads them first.
GOAL_CHECKERS: dict[str, type[GoalChecker]] = {}


def register_goal_checker(kind: str, cls: type[GoalChecker]) -> None:
    """Add a checker for a new goal kind (a goal dataclass whose `kind` is `kind`)."""
    GOAL_CHECKERS[kind] = cls


def checker_class(kind: str) -> type[GoalChecker]:
    """The GoalChecker class of goals of `kind` (the goal modules loaded first); KeyError if none."""
    from ckf import goals

    goals._load()
    return GOAL_CHECKERS[kind]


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
        self.tool_rot = np.tile(mat, (n, 1, 1))
        if task.goal is None:
            raise ValueError(f"task {task.name!r} states no goal (TaskSpec.goal)")
        cls = checker_class(task.goal.kind)
        # goals that obstacles can get in the way of take them (the lid's sweep)
        self.checker = cls(task, task.goal, n, obstacles) if cls.USES_OBSTACLES else cls(task, task.goal, n)
        self.path = cls.USES_PATH
        self.time: float | None = 0.0     # when the tools were where they are (s, plans only)
        if self.path:
            self.points = self._points(self.tool, self.tool_rot, start_hand)

    @staticmethod
    def _points(pos: np.ndarray, rot: np.ndarray, hand: str) -> np.ndarray:
        """The hand points (n, P, 3) of tools at pos (n, 3) with rotations rot (n, 3, 3)."""
        return pos[:, None, :] + hand_points(hand) @ np.swapaxes(rot, 1, 2)

    def step(self, i: int, positions: np.ndarray, matrices: np.ndarray, hand: str,
             via: np.ndarray | None = None) -> None:
        """All n tools reach c-keyframe i at positions (n,3), rotations (n,3,3) or one (3,3);
        `via` = (positions (m,3), rotations (m,3,3)[, times (m,)]): the tool poses passed on the
        way, and when (s; n = 1 only; else every hand point moves in a straight line, untimed)."""
        p = np.asarray(positions, float).reshape(self.n, 3)
        m = np.ascontiguousarray(np.broadcast_to(np.asarray(matrices, float), (self.n, 3, 3)))
        if self.path:
            end = self._points(p, m, self.hand)
            seq = [self.points[None]]
            times = None
            if via is not None and self.n == 1 and len(via[0]):
                vp = np.asarray(via[0], float).reshape(-1, 3)
                vr = np.asarray(via[1], float).reshape(-1, 3, 3)
                seq.append(self._points(vp, vr, self.hand)[:, None])
                if len(via) > 2 and via[2] is not None and self.time is not None:
                    vt = np.asarray(via[2], float).reshape(-1)
                    times = np.concatenate([[self.time], vt, vt[-1:]])
            seq.append(end[None])
            self.checker.on_path(np.concatenate(seq), times)
            self.time = None if times is None else float(times[-1])
            self.points = end
        self.tool, self.tool_rot = p, m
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
        if self.path:
            # the fingers open or close where the hand is (they may push a lid too)
            moved = self._points(p, m, hand)
            self.checker.on_path(np.stack([self.points, moved]))
            self.points = moved
        self.hand = hand

    def finish(self) -> GoalChecker:
        """End the motion: the goal checker decides every sample; returns the checker."""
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
    (in a scene with these obstacles); `paths[i]` = (positions, rotations[, times]) of the tool
    on the way to pose i (else the hand moves straight). `start_position`: a Pose or a position."""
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
    return checker_class(get_task(task).goal.kind).USES_PATH


def segment_times(plan) -> list[np.ndarray]:
    """The times (s) of a plan's trajectory samples per keyframe segment: those of
    `ckf.robustness.plan_tool_paths`'s tool poses (a lid pushed fast coasts on)."""
    out, prev = [], -1.0
    times = np.asarray(plan.times, float)
    for tk in plan.keyframe_times:
        out.append(times[(times > prev) & (times <= tk)])
        prev = tk
    return out


def check_plan(task: TaskSpec | str, plan, start_position: Sequence[float],
               obstacles: Sequence[SceneObject] = (), paths: Sequence[np.ndarray] | None = None) -> TaskVerdict:
    """Whether a successful plan's reached poses (and, given, its tool paths, timed by the
    plan) do the task."""
    if not plan.success:
        return TaskVerdict(False, f"did not plan ({plan.reason})", plan.failed_keyframe)
    if paths is not None:
        seg = segment_times(plan)
        paths = [(p[0], p[1], seg[i] if i < len(seg) and len(seg[i]) == len(p[0]) else None)
                 for i, p in enumerate(paths)]
    return check_poses(task, start_position, plan_poses(plan), obstacles=obstacles, paths=paths)


def check_plans(task: TaskSpec | str, plans: Sequence, start_position: Sequence[float],
                obstacles: Sequence[Sequence[SceneObject]] | None = None,
                paths: Sequence[Sequence[np.ndarray] | None] | None = None) -> list[TaskVerdict]:
    """`check_plan` of several plans (one per scene: obstacles[s], paths[s]). Successful plans
    through the same hand actions are followed in one World when the goal depends neither on
    the scene's obstacles nor on the path (as region_fractions: the same verdicts, tested)."""
    task = get_task(task)
    obstacles = [()] * len(plans) if obstacles is None else list(obstacles)
    paths = [None] * len(plans) if paths is None else list(paths)
    cls = checker_class(task.goal.kind)
    out: list[TaskVerdict | None] = [None] * len(plans)
    groups: dict[tuple, list[int]] = {}
    for s, plan in enumerate(plans):
        if not plan.success or cls.USES_OBSTACLES or cls.USES_PATH:
            out[s] = check_plan(task, plan, start_position, obstacles[s], paths[s])
        else:
            groups.setdefault(tuple(k.hand for k in plan.keyframes), []).append(s)
    for hands, members in groups.items():
        if len(members) == 1:
            s = members[0]
            out[s] = check_plan(task, plans[s], start_position, obstacles[s], paths[s])
            continue
        poses = [plan_poses(plans[s]) for s in members]
        world = World(task, start_position, len(members), "open", ())
        for i, hand in enumerate(hands):
            world.step(i, np.array([p[i].position for p in poses]), np.array([p[i].matrix for p in poses]), hand)
        ch = world.finish()
        for j, s in enumerate(members):
            out[s] = _verdict(ch, j)
    return out


def region_fraction(task: TaskSpec | str, skill: Skill, start_position: Sequence[float],
                    rng: np.random.Generator, n: int = REGION_SAMPLES,
                    obstacles: Sequence[SceneObject] = ()) -> RegionResult:
    """Fraction of `n` goal samples (one uniform point in every c-keyframe's box each, with the
    keyframe's orientation (`_sample_orientations`) and hand) that do the task; all n followed
    at once."""
    task = get_task(task)
    kfs = skill.keyframes
    if not kfs or n <= 0:
        return RegionResult(0.0, 0, max(n, 0), "the skill has no c-keyframes")
    world = World(task, start_position, n, "open", obstacles)
    for i, k in enumerate(kfs):
        world.step(i, kfgeom.sample(k, n, rng), _sample_orientations(k, n, 1), k.hand)
    return _region_result(world.finish(), 0, n)


def _sample_orientations(k, n: int, copies: int) -> np.ndarray:
    """The tool orientations of a c-keyframe's n goal samples (`copies` times over): its one
    orientation, or with several (issue 27) sample j takes orientation j mod their count, so each
    is sampled alike and the box's draws are the ones a one-orientation c-keyframe gets. Every
    orientation a c-keyframe allows must do the task: a wrong one fails its samples."""
    ms = kfgeom.orientation_matrices(k)
    if len(ms) == 1:
        return ms[0]
    return np.tile(np.stack([ms[j % len(ms)] for j in range(n)]), (copies, 1, 1))


def region_fractions(task: TaskSpec | str, skill: Skill, start_position: Sequence[float],
                     rngs: Sequence[np.random.Generator], n: int = REGION_SAMPLES,
                     obstacles: Sequence[Sequence[SceneObject]] | None = None) -> list[RegionResult]:
    """`region_fraction` of one skill in several scenes (generator rngs[s], obstacles[s]).

    A goal whose checker does not take the scene's obstacles is the same check in every scene
    (only the draws differ), so all scenes' samples are followed in one World: the numpy work
    of 15 scenes costs about that of one. Every sample's draws and verdict are those of one call
    per scene (each generator draws its keyframes' samples in the same order; the World treats
    samples independently), tested. A checker that takes obstacles runs scene by scene."""
    task = get_task(task)
    obstacles = [()] * len(rngs) if obstacles is None else list(obstacles)
    kfs = skill.keyframes
    if checker_class(task.goal.kind).USES_OBSTACLES or not kfs or n <= 0 or len(rngs) < 2:
        return [region_fraction(task, skill, start_position, r, n, obs) for r, obs in zip(rngs, obstacles)]
    world = World(task, start_position, n * len(rngs), "open", ())
    for i, k in enumerate(kfs):
        world.step(i, np.concatenate([kfgeom.sample(k, n, r) for r in rngs]), _sample_orientations(k, n, len(rngs)),
                   k.hand)
    ch = world.finish()
    return [_region_result(ch, s * n, n) for s in range(len(rngs))]


def _region_result(ch: GoalChecker, lo: int, n: int) -> RegionResult:
    """The RegionResult of samples lo .. lo+n-1 of a finished checker."""
    sl = slice(lo, lo + n)
    ok_s = ch.ok[sl]
    ok = int(ok_s.sum())
    if ok == n:
        return RegionResult(1.0, n, n, "", None)
    fail = ~ok_s
    code_s, kf_s = ch.code[sl], ch.kf[sl]
    codes, counts = np.unique(code_s[fail], return_counts=True)
    top = int(codes[np.argmax(counts)])
    j = lo + int(np.nonzero(fail & (code_s == top))[0][0])
    kfs_top = kf_s[fail & (code_s == top)]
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
           rng: np.random.Generator | None, n: int = REGION_SAMPLES,
           obstacles: Sequence[SceneObject] = (), paths: Sequence[np.ndarray] | None = None,
           region: RegionResult | None = None, verdict: TaskVerdict | None = None) -> TaskOutcome:
    """The task outcome of a skill's plan in one environment (`rng` draws the goal samples;
    or `region` / `verdict`, the goal region's result and the plan's check computed already,
    by region_fractions / check_plans)."""
    if region is None:
        region = region_fraction(task, skill, start_position, rng, n, obstacles)
    if not plan.success:
        return TaskOutcome(False, region.fraction, f"did not plan ({plan.reason})", plan.failed_keyframe)
    v = verdict if verdict is not None else check_plan(task, plan, start_position, obstacles, paths)
    if not v.done:
        at = "" if v.keyframe is None else f" at c-keyframe {v.keyframe + 1}"
        return TaskOutcome(False, region.fraction, f"the planned motion{at}: {v.reason}", v.keyframe)
    if region.fraction < REGION_QUORUM:
        return TaskOutcome(False, region.fraction,
                           f"only {region.n_ok} of {region.n} goal samples in the boxes do the task "
                           f"({region.reason})", region.keyframe)
    return TaskOutcome(True, region.fraction, "")
