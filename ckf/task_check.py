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
from ckf.tasks import (DOWN, Grasp, LidGoal, PlaceGoal, PourGoal, SceneObject, TaskSpec,
                       get_task)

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


def _norm3(d: np.ndarray) -> np.ndarray:
    """np.linalg.norm(d, axis=-1) of 3-vectors, the same values (the same sum order), ~5x faster."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.sqrt(x * x + y * y + z * z)


class LidChecker(GoalChecker):
    """A hinged lid pushed by the hand's collision geometry (`hand_points`), calibrated against
    the physics measure (ckf.world; agreement in benchmarks/README.md).

    The lid is a slab turning about its hinge, its angle (degrees past upright) `angle[j]`.
    Every hand point on the lid's robot side and within its length and width is behind it and
    pushes it (the slab's back face stays past the point); every such point in front of it
    holds it (the front face stays short of it). A point keeps its side while it is within the
    lid's reach (it cannot pass through the slab) and takes the side its angle gives once it
    is out of reach (it went round the lid's top or past its edges). After every step the lid
    falls, quasi-statically (it falls in ~0.3 s, the planned hand moves a few cm/s): past its
    balance angle forward until the hand, an obstacle or the box (90 degrees) stops it, short
    of it back until the hand or its stop (`rest_deg`) does. Its end angle is judged."""

    goal: LidGoal
    USES_OBSTACLES = True
    USES_PATH = True
    FAILURES = {
        1: ("the hand never pushed the {obj} from behind (the robot's side)",
            "the hand never pushed the {obj} from behind"),
        2: ("pushed the {obj} only {v:.0f} deg past upright: short of its balance ({goal.falls_shut_deg:.0f} deg) "
            "it falls back open", "did not push the {obj} far enough to fall shut"),
        3: ("an obstacle stops the {obj} {v:.0f} deg past upright (closed is {goal.closed_deg:.0f}+): "
            "it cannot close in this scene", "an obstacle stops the {obj} before it is closed"),
        4: ("the {obj} ends resting on the hand {v:.0f} deg past upright (closed is {goal.closed_deg:.0f}+): "
            "the hand stays in its way", "the hand stays in the {obj}'s way (it rests on the hand)"),
    }

    def __init__(self, task, goal, n=1, obstacles=()):
        super().__init__(task, goal, n)
        # where an obstacle, or the box, stops the turning lid
        self.limit = min(90.0, lid_limit_deg(goal, obstacles))
        self.angle = np.full(n, float(goal.rest_deg))
        self.max_angle = self.angle.copy()
        self.behind: np.ndarray | None = None   # (n, P): each hand point in reach on the robot's side
        self.in_reach: np.ndarray | None = None  # (n, P): each hand point within the lid's reach
        self.touched = np.zeros(n, bool)         # pushed from behind at all
        self.held = np.zeros(n, bool)            # resting on the hand after the last step
        self.coast = np.zeros(n)                 # degrees the lid coasts on if let go now
        #: the lid's natural frequency about its hinge (rad/s): sqrt(g d / (I/m)) for a slab
        #: turning about its edge (d: hinge to centre of mass; I/m = (length^2 + thickness^2) / 3)
        self.omega0 = math.sqrt(9.81 * math.hypot(goal.length, goal.thickness) / 2
                                / ((goal.length ** 2 + goal.thickness ** 2) / 3))
        self.closed_at = np.full(n, -1)
        self.contact_at = np.full(n, -1)
        self._contact = np.zeros(n, bool)        # the hand touched the lid since the last keyframe

    def on_keyframe(self, i, world):
        """Note at c-keyframe i whether each lid is closed (from when) and which the hand touched."""
        closed = self.angle >= self.goal.closed_deg
        self.closed_at[closed & (self.closed_at < 0)] = i
        self.closed_at[~closed] = -1
        self.contact_at[self._contact] = i
        self._contact[:] = False

    # -- geometry of hand points relative to the lid --------------------------------------------
    def _reach(self, p: np.ndarray) -> np.ndarray:
        """Whether points p (..., 3) are within the lid's reach (its length about the hinge,
        its width)."""
        g = self.goal
        r = np.hypot(p[..., 0] - g.hinge[0], p[..., 2] - g.hinge[1])
        return (r <= g.length) & (r > 1e-3) & (np.abs(p[..., 1] - g.center_y) <= g.half_width)

    def _polar(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(angle of each point about the hinge, angle at which the slab's back face meets it),
        degrees, for points p (..., 3)."""
        g = self.goal
        dx, dz = p[..., 0] - g.hinge[0], p[..., 2] - g.hinge[1]
        return self._polar_of(dx, dz, np.hypot(dx, dz))

    def _polar_of(self, dx: np.ndarray, dz: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`_polar` from the points' offsets from the hinge (dx, dz) and their distance r."""
        phi = np.degrees(np.arctan2(dx, dz))
        # thickness / r > 0: only the upper clip bound can bite
        return phi, phi + np.degrees(np.arcsin(np.minimum(self.goal.thickness / np.maximum(r, 1e-9), 1.0)))

    def _side(self, p: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Whether points p (m, 3) lie behind lids at `angle` (m,): the slab's middle past them."""
        phi, back = self._polar(p)
        return 0.5 * (phi + back) < angle

    def _outside(self, p: np.ndarray) -> np.ndarray:
        """A lower bound on each point's distance (m) from the lid's reach (cheap: no angles)."""
        g = self.goal
        r = np.hypot(p[..., 0] - g.hinge[0], p[..., 2] - g.hinge[1])
        return np.maximum(np.abs(p[..., 1] - g.center_y) - g.half_width, r - g.length)

    def _fall(self) -> None:
        """Nothing touches the lid: past its balance it falls shut (or onto an obstacle), else it
        falls back open, unless the hand let it go turning fast enough to coast over its balance."""
        g = self.goal
        over = (self.angle > g.falls_shut_deg) | (g.falls_shut_deg - self.angle < self.coast)
        self.angle = np.where(over, self.limit, float(g.rest_deg))
        self.coast[:] = 0.0
        self.held[:] = False

    def _fall_rows(self, rows: np.ndarray) -> None:
        """Samples `rows` step through a run near the lid with no hand point in its reach: what
        `_chunk` gives them (the lid falls as in `_fall`, its largest angle counts that)"""
        g = self.goal
        a = self.angle[rows]
        over = (a > g.falls_shut_deg) | (g.falls_shut_deg - a < self.coast[rows])
        new = np.where(over, self.limit, float(g.rest_deg))
        self.angle[rows] = new
        self.max_angle[rows] = np.maximum(self.max_angle[rows], new)
        self.coast[rows] = 0.0
        self.held[rows] = False
        self.in_reach[rows] = False

    def _settle(self, rows, lo, hi, new, over, out_max, side_last, reach_last, cols) -> None:
        """Write the state of samples `rows` after steps whose bounds were lo, hi (..., m)."""
        rest, limit = float(self.goal.rest_deg), self.limit
        self.touched[rows] |= np.atleast_2d(lo > rest + 0.5).any(axis=0)
        self._contact[rows] |= np.atleast_2d((lo > rest + 0.5) | (hi < limit)).any(axis=0)
        self.held[rows] = over
        self.angle[rows] = new
        self.max_angle[rows] = np.maximum(self.max_angle[rows], out_max)
        ix = np.ix_(rows, cols)
        self.behind[ix] = side_last
        self.in_reach[ix] = reach_last

    def _step(self, p: np.ndarray, prev: np.ndarray, reach: np.ndarray, cols: np.ndarray,
              dt: float | None, rows: np.ndarray) -> None:
        """Samples `rows`: their hand points `cols` moved (a small step, taking dt seconds if
        known) from prev to p (m, Q, 3); `reach` (m, Q): which are now within the lid's reach
        (the other points are out of it). A point keeps its side while in reach; one coming
        into reach takes the side its last position out of reach gives."""
        g = self.goal
        rest, limit = float(g.rest_deg), self.limit
        ix = np.ix_(rows, cols)
        angle, n = self.angle[rows], len(rows)
        behind = self.behind[ix]
        enter = reach & ~self.in_reach[ix]
        if enter.any():
            behind[enter] = self._side(prev[enter], angle[np.nonzero(enter)[0]])
        rr, cc = np.nonzero(reach)
        phi_r, back_r = self._polar(p[rr, cc])
        b_r = behind[rr, cc]

        def bounds():
            lo, hi = np.full(n, rest), np.full(n, limit)
            np.maximum.at(lo, rr[b_r], back_r[b_r])
            np.minimum.at(hi, rr[~b_r], phi_r[~b_r])
            return np.minimum(lo, limit), hi

        lo, hi = bounds()
        jam = lo > hi
        if jam.any():
            # the hand is on both sides of the slab (it came in over its edge, or round its
            # top): it cannot turn the lid (in MuJoCo the lid stays, the hand slips past it);
            # the points take the sides their angles give
            jr = jam[rr]
            b_r[jr] = 0.5 * (phi_r[jr] + back_r[jr]) < angle[rr[jr]]
            behind[rr[jr], cc[jr]] = b_r[jr]
            lo, hi = bounds()
            lo[jam] = np.minimum(lo[jam], angle[jam])
            hi[jam] = np.maximum(hi[jam], angle[jam])
        hi = np.maximum(hi, lo)
        pushed = lo > angle + 1e-9
        # a lid the hand lets go of keeps turning: it coasts `coast` degrees further towards
        # its balance (its kinetic energy against the rise of its centre of mass there)
        coast = np.degrees(np.radians(lo - angle) / dt / self.omega0) if dt else np.zeros(n)
        now = np.clip(angle, lo, hi)
        over = (now > g.falls_shut_deg) | (~pushed & (g.falls_shut_deg - now < self.coast[rows]))
        new = np.where(over, hi, np.maximum(lo, rest))
        self.coast[rows] = np.where(pushed, coast, 0.0)
        self._settle(rows, lo, hi, new, over & (hi < limit), new, behind, reach, cols)

    def _chunk(self, polar: tuple, reach: np.ndarray, cols: np.ndarray, dts: np.ndarray | None,
               rows: np.ndarray) -> np.ndarray:
        """See `_rounds` (which of `rows` it did)."""
        return self._rounds(polar, reach, cols, dts, rows)[0]

    def _rounds(self, polar: tuple, reach: np.ndarray, cols: np.ndarray, dts: np.ndarray | None,
                rows: np.ndarray, start: tuple | None = None) -> tuple[np.ndarray, bool]:
        """`_step` over k steps at once for samples `rows` (polar: the points' (phi, back)
        (k, m, Q) and the middle angle (m, Q) of where they were before; reach (k, m, Q);
        durations dts (k,) if known), the same result: the sides of the points (hence what
        pushes and what holds) taken from the lid's angle before the steps, then checked
        against the angles the steps give. Returns which of `rows` it did; the others (where
        that check fails, or where the hand is on both sides of the slab) the caller steps.

        The rows consistent after a round are done: only the others go on (`start`: their
        angles and straddles from the round before, the rounds left), as they would among all.
        Returns (which rows it did, whether the last round had a straddle in any row: the sides
        of a row's points that no event in the steps decides depend on it)."""
        g = self.goal
        rest, limit, fb = float(g.rest_deg), self.limit, g.falls_shut_deg
        k, m = reach.shape[:2]
        ix = np.ix_(rows, cols)
        phi, back, prev_mid0 = polar
        mid = 0.5 * (phi + back)
        prev_mid = np.concatenate([prev_mid0[None], mid[:-1]])
        prev_reach = np.concatenate([self.in_reach[ix][None], reach[:-1]])
        entry = reach & ~prev_reach
        stay = self.behind[ix][None]
        steps = np.arange(k)[:, None, None]
        has_entry = bool(entry.any())
        last_entry = np.maximum.accumulate(np.where(entry, steps, -1), axis=0) if has_entry else None
        none = np.full((1, m, reach.shape[2]), -1)
        row_ix, col_ix = np.arange(m)[None, :, None], np.arange(reach.shape[2])[None, None, :]

        def pick(idx, vals):
            # np.take_along_axis(vals, max(idx, 0), axis=0), without its per-call set-up
            return vals[np.maximum(idx, 0), row_ix, col_ix]

        if has_entry:
            le_ok, le_ix = last_entry >= 0, np.maximum(last_entry, 0)

        def sides(e_val, j_val, jam_at, jam_any):
            """The points' sides before (pre) and after (post) each step's straddle handling:
            each side is the one its latest event gave: entering reach (its angle before the
            step, e_val: its middle short of the lid's angle then), or a straddle (its angle at
            the step, j_val), against the lid's angle then."""
            by_entry = np.where(le_ok, e_val[le_ix, row_ix, col_ix], stay) if has_entry else \
                np.broadcast_to(stay, reach.shape)
            if not jam_any:
                return by_entry, by_entry
            last_jam = np.maximum.accumulate(np.where(jam_at[:, :, None] & reach, steps, -1), axis=0)
            strict = np.concatenate([none, last_jam[:-1]])
            le = last_entry if has_entry else np.full(reach.shape, -1)
            pre = np.where(le >= strict, by_entry, pick(strict, j_val))
            return pre, np.where(last_jam >= le, pick(last_jam, j_val), by_entry)

        back_in = np.where(reach, back, -np.inf)     # the points out of reach neither push nor hold
        phi_in = np.where(reach, phi, np.inf)

        def bounds(side):
            lo = np.minimum(np.maximum(rest, np.where(side, back_in, -np.inf).max(axis=2)), limit)
            hi = np.minimum(limit, np.where(side, np.inf, phi_in).min(axis=2))
            return lo, hi

        angle0 = self.angle[rows]
        coast0 = self.coast[rows]

        zeros = np.zeros(m)
        omega0 = self.omega0

        def run_few(lo, hi, jam_at):
            """`run` for one or two samples: the same operations on Python floats."""
            before, out = np.empty((k, m)), np.empty((k, m))
            los, his, jams = lo.T.tolist(), hi.T.tolist(), jam_at.T.tolist()
            dl = [None] * k if dts is None else dts.tolist()
            angs, coasts = [], []
            for r in range(m):
                ang, coast = float(angle0[r]), float(coast0[r])
                lr, hr, jr = los[r], his[r], jams[r]
                b, o = [], []
                for t in range(k):
                    b.append(ang)
                    lt, ht = lr[t], hr[t]
                    if jr[t]:
                        lt, ht = min(lt, ang), max(ht, ang)
                    ht = max(ht, lt)
                    pushed = lt > ang + 1e-9
                    now = min(max(ang, lt), ht)
                    over = (now > fb) or (not pushed and (fb - now < coast))
                    dt = dl[t]
                    coast = (math.degrees(math.radians(lt - ang) / dt / omega0) if pushed else 0.0) if dt else 0.0
                    ang = ht if over else max(lt, rest)
                    lr[t], hr[t] = lt, ht
                    o.append(ang)
                before[:, r], out[:, r] = b, o
                lo[:, r], hi[:, r] = lr, hr
                angs.append(ang)
                coasts.append(coast)
            return before, out, np.array(angs), np.array(coasts)

        def run(lo, hi, jam_at):
            if m <= FEW_SAMPLES:
                return run_few(lo, hi, jam_at)
            ang, coast = angle0, coast0
            before, out = np.empty((k, m)), np.empty((k, m))
            jam_any = jam_at.any(axis=1)
            for t in range(k):                   # the lid's own state: a few (m,) operations a step
                before[t] = ang
                lt, ht = lo[t], hi[t]
                if jam_any[t]:                   # straddled: the lid stays where it is
                    lt = np.where(jam_at[t], np.minimum(lt, ang), lt)
                    ht = np.where(jam_at[t], np.maximum(ht, ang), ht)
                ht = np.maximum(ht, lt)
                pushed = lt > ang + 1e-9
                now = np.minimum(np.maximum(ang, lt), ht)     # np.clip(ang, lt, ht): lt <= ht
                over = (now > fb) | (~pushed & (fb - now < coast))
                dt = None if dts is None else dts[t]
                coast = np.where(pushed, np.degrees(np.radians(lt - ang) / dt / omega0), 0.0) if dt else zeros
                ang = np.where(over, ht, np.maximum(lt, rest))
                lo[t], hi[t] = lt, ht
                out[t] = ang
            return before, out, ang, coast

        # the sides depend on the angles the steps give and those on the sides: iterate to the
        # one consistent answer (the steps' own order makes it unique)
        if start is None:
            before, jam_at, rounds = np.broadcast_to(angle0, (k, m)), np.zeros((k, m), bool), 6
        else:
            before, jam_at, rounds = start
        jam_any = bool(jam_at.any())
        # the sides the events give under the lid's angles `before` (kept for the next round)
        e_val = (prev_mid < before[:, :, None]) if has_entry else None
        j_val = None
        ok = np.zeros(m, bool)
        for it in range(rounds):
            if jam_any and j_val is None:
                j_val = mid < before[:, :, None]
            pre, post = sides(e_val, j_val, jam_at, jam_any)
            lo, hi = bounds(pre)
            jam_new = lo > hi
            if jam_any:
                lo_j, hi_j = bounds(post)
                lo, hi = np.where(jam_at, lo_j, lo), np.where(jam_at, hi_j, hi)
            before2, out, ang, coast = run(lo, hi, jam_at)
            # consistent where every event (entering reach, straddle) gives the same side under
            # the angles the steps gave
            ok = (jam_new == jam_at).all(axis=0)
            e_val2 = j_val2 = None
            if has_entry:
                e_val2 = prev_mid < before2[:, :, None]
                ok &= ~(entry & (e_val != e_val2)).any(axis=(0, 2))
            if jam_any:
                j_val2 = mid < before2[:, :, None]
                ok &= ~(jam_at[:, :, None] & reach & (j_val != j_val2)).any(axis=(0, 2))
            if ok.all():
                break
            if ok.any() and it < rounds - 1:
                # the consistent rows keep this round's answer in the rounds to come; the others
                # go on alone (from where they are)
                bad = ~ok
                sub_ok, sub_jam = self._rounds((phi[:, bad], back[:, bad], prev_mid0[bad]), reach[:, bad],
                                               cols, dts, rows[bad],
                                               (before2[:, bad], jam_new[:, bad], rounds - it - 1))
                jam_any = bool(jam_at[:, ok].any()) or sub_jam
                # the consistent rows' sides as the last round (among all rows) gives them
                if jam_any and j_val2 is None:
                    j_val2 = mid < before2[:, :, None]
                post = sides(e_val2, j_val2, jam_at, jam_any)[1]
                self._done(rows, ok, lo, hi, ang, out, coast, post, reach, cols)
                ok = ok.copy()
                ok[bad] = sub_ok
                return ok, jam_any
            before, jam_at, e_val, j_val = before2, jam_new, e_val2, j_val2
            jam_any = bool(jam_at.any())
        if ok.any():
            self._done(rows, ok, lo, hi, ang, out, coast, post, reach, cols)
        return ok, jam_any

    def _done(self, rows, ok, lo, hi, ang, out, coast, side, reach, cols) -> None:
        """Write the state of the `ok` ones of samples `rows` after a `_rounds` run."""
        fb, limit = self.goal.falls_shut_deg, self.limit
        r = rows[ok]
        self.coast[r] = coast[ok]
        self._settle(r, lo[:, ok], hi[:, ok], ang[ok], (ang[ok] > fb) & (hi[-1, ok] < limit),
                     out[:, ok].max(axis=0), side[-1][ok], reach[-1][ok], cols)

    def _follow(self, pts, prev, reach, cols, dts, rows=None, polar=None) -> None:
        """Samples `rows` step through pts (k, m, Q, 3) from prev (m, Q, 3): all at once where
        `_chunk` can, else in halves, one by one at the end."""
        if rows is None:
            rows = np.arange(pts.shape[1])
        if polar is None:
            phi, back = self._polar(pts)
            p0, b0 = self._polar(prev)
            polar = (phi, back, 0.5 * (p0 + b0))
        ok = self._chunk(polar, reach, cols, dts, rows)
        if ok.all():
            return
        bad = ~ok
        pts, prev, reach, rows = pts[:, bad], prev[bad], reach[:, bad], rows[bad]
        phi, back, mid0 = polar[0][:, bad], polar[1][:, bad], polar[2][bad]
        k = len(pts)
        if k <= 2:
            for t in range(k):
                self._step(pts[t], pts[t - 1] if t else prev, reach[t], cols,
                           None if dts is None else dts[t], rows)
            return
        h = k // 2
        self._follow(pts[:h], prev, reach[:h], cols, None if dts is None else dts[:h], rows,
                     (phi[:h], back[:h], mid0))
        self._follow(pts[h:], pts[h - 1], reach[h:], cols, None if dts is None else dts[h:], rows,
                     (phi[h:], back[h:], 0.5 * (phi[h - 1] + back[h - 1])))

    def on_path(self, seq: np.ndarray, times: np.ndarray | None = None) -> None:
        """The hand points passed through seq (K, n, P, 3) in order, each point moving straight
        between consecutive entries (seq[0]: where they are now), at `times` (K,) if known."""
        if self.behind is None:
            self.in_reach = self._reach(seq[0])
            phi, back = self._polar(seq[0])
            self.behind = 0.5 * (phi + back) < self.angle[:, None]
        if len(seq) < 2:
            return
        d = seq[1:] - seq[:-1]
        move = _norm3(d)                                                       # (K-1, n, P)
        longest = move.max(axis=(1, 2))
        if longest.max() > SWEEP_CHUNK:
            # long moves in chunks, so that the test below leaves out the points that stay away
            c = np.maximum(1, np.ceil(longest / SWEEP_CHUNK).astype(int))
            pair = np.repeat(np.arange(len(c)), c)
            frac = np.concatenate([np.arange(m) / m for m in c])[:, None, None, None]
            seq = np.concatenate([seq[pair] + frac * d[pair], seq[-1:]])
            if times is not None:
                times = np.concatenate([times[pair] + frac[:, 0, 0, 0] * (times[pair + 1] - times[pair]),
                                        times[-1:]])
            move = _norm3(seq[1:] - seq[:-1])
        out = self._outside(seq)                                               # (K, n, P)
        # a point may enter the lid's reach between two entries only if it is no farther
        # from it than it moves; only those points are followed in small steps
        close = (out[:-1] <= move + 1e-9) | (out[1:] <= move + 1e-9)           # (K-1, n, P)
        near = close.any(axis=1)                                               # (K-1, P)
        busy = near.any(axis=1)
        j, m = 0, len(busy)
        while j < m:
            if not busy[j]:
                j += 1
                continue
            if j > 0 and not busy[j - 1]:   # the hand was away from the lid in between
                self._fall()
                self.in_reach[:] = False
            end = j + int(np.argmin(busy[j:])) if not busy[j:].all() else m
            # the run of moves j..end-1 near the lid, in steps of at most SWEEP_STEP
            cols = np.nonzero(near[j:end].any(axis=0))[0]
            # the step count comes from every sample's moves; the samples none of whose points
            # come near the lid on the way are left out of the following (they only fall)
            ks = np.maximum(1, np.ceil(move[j:end][:, :, cols].max(axis=(1, 2)) / SWEEP_STEP).astype(int))
            rows = np.nonzero(close[j:end][:, :, cols].any(axis=(0, 2)))[0]
            sub = seq[j:end + 1][:, rows][:, :, cols]
            pair = np.repeat(np.arange(end - j), ks)
            frac = np.concatenate([np.arange(1, q + 1) / q for q in ks])[:, None, None, None]
            pts = sub[pair] + frac * (sub[1:] - sub[:-1])[pair]                 # (steps, n, Q, 3)
            dts = None if times is None else np.repeat(np.diff(times[j:end + 1]) / ks, ks)
            g = self.goal
            dx, dz = pts[..., 0] - g.hinge[0], pts[..., 2] - g.hinge[1]
            r = np.hypot(dx, dz)
            reach = (r <= g.length) & (r > 1e-3) & (np.abs(pts[..., 1] - g.center_y) <= g.half_width)
            # the points never within reach on the way need no following (their sides are
            # taken on entering it)
            inside = reach.any(axis=(0, 1))
            if not inside.any():            # the hand passes by the lid without touching
                self._fall()
                self.in_reach[:] = False
                j = end
                continue
            if not inside.all():
                self.in_reach[:, cols[~inside]] = False
                cols, pts, reach, prev0 = cols[inside], pts[:, :, inside], reach[:, :, inside], sub[0][:, inside]
                dx, dz, r = dx[:, :, inside], dz[:, :, inside], r[:, :, inside]
            else:
                prev0 = sub[0]
            if len(rows) < self.n:
                self._fall_rows(np.setdiff1d(np.arange(self.n), rows))
            # the points' angles about the hinge, once for the whole run
            phi, back = self._polar_of(dx, dz, r)
            p0, q0 = self._polar(prev0)
            mid = 0.5 * (phi + back)
            mid0 = 0.5 * (p0 + q0)
            for b0 in range(0, len(pts), SWEEP_BLOCK):
                b1 = min(len(pts), b0 + SWEEP_BLOCK)
                prev, pmid = (prev0, mid0) if b0 == 0 else (pts[b0 - 1], mid[b0 - 1])
                # the samples with no point in reach during the block only fall in it
                hit = reach[b0:b1].any(axis=(0, 2))
                if hit.all():
                    self._follow(pts[b0:b1], prev, reach[b0:b1], cols, None if dts is None else dts[b0:b1],
                                 rows, (phi[b0:b1], back[b0:b1], pmid))
                    continue
                self._fall_rows(rows[~hit])
                if hit.any():
                    self._follow(pts[b0:b1, hit], prev[hit], reach[b0:b1, hit], cols,
                                 None if dts is None else dts[b0:b1], rows[hit],
                                 (phi[b0:b1, hit], back[b0:b1, hit], pmid[hit]))
            self.in_reach[:, np.setdiff1d(np.arange(self.in_reach.shape[1]), cols)] = False
            j = end
        if not busy[-1]:
            self._fall()
            self.in_reach[:] = False

    def finish(self, world):
        """Judge each lid's end angle: closed, or never pushed, short of its balance, stopped by an
        obstacle, or resting on the hand."""
        g = self.goal
        a = self.angle
        self.ok = a >= g.closed_deg
        self.kf = np.where(self.ok, self.closed_at, self.contact_at)
        self.value = a.copy()
        never = ~self.ok & ~self.touched
        self.code[never] = 1
        short = ~self.ok & self.touched & (a <= g.falls_shut_deg)
        self.code[short], self.value[short] = 2, self.max_angle[short]
        stopped = ~self.ok & self.touched & (a > g.falls_shut_deg) & ~self.held
        self.code[stopped] = 3
        held = ~self.ok & self.touched & (a > g.falls_shut_deg) & self.held
        self.code[held] = 4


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
        self.tool_rot = np.tile(mat, (n, 1, 1))
        if task.goal is None:
            raise ValueError(f"task {task.name!r} states no goal (TaskSpec.goal)")
        cls = GOAL_CHECKERS[task.goal.kind]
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
    return GOAL_CHECKERS[get_task(task).goal.kind].USES_PATH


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
    cls = GOAL_CHECKERS[task.goal.kind]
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
    if GOAL_CHECKERS[task.goal.kind].USES_OBSTACLES or not kfs or n <= 0 or len(rngs) < 2:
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
