"""Plan a c-keyframe skill with OMPL and MuJoCo collision checks; replay it in MuJoCo.

For each c-keyframe in order (Kurenkov et al., Sec. IV):
  1. fast geometric test: can the wrist reach any point of the box with this orientation at all?
     If not -> OUTSIDE_WORKSPACE, without a single IK call. A c-keyframe with several
     orientations (issue 27) runs steps 1-2 once per orientation, with the same draws, and
     pools the goals: the hand may reach the box at any one of them, and the plan's
     KeyframeOutcome.orientation_index says which it used;
  2. sample positions in the oriented box, IK (DLS, ckf.robot) to the keyframe's orientation
     (0.02 rad tolerance), keep the solutions that are collision-free with the hand both as it
     travels and as it will be after the keyframe's hand action -> a few goal configurations,
     else NO_COLLISION_FREE_IK (bounded: at most `max_ik_attempts` IK calls);
  3. if the straight joint-space motion to one of the goals is collision-free (checked at the
     planner's resolution), that line is the segment: most segments (lift, place) are;
     otherwise OMPL RRTConnect from the current configuration to `ob.GoalStates` of the goals,
     MuJoCo collision checking (arm vs world and itself) in one reused MjData; the budget is a
     number of collision checks (deterministic), with a wall-clock cap -> PLANNER_TIMEOUT;
  4. shorten the path (greedy straight-line shortcuts, then OMPL's rope shortcut), time it,
     apply the hand action, continue.

Deterministic for a given seed: position samples and IK seeds come from numpy generators seeded
by (seed, keyframe index), OMPL's global seed is set before each query and a fresh planner and
simplifier are allocated for it, and budgets are counted in collision checks, not seconds.
"""

from __future__ import annotations

import dataclasses
import math
import time
import weakref
from typing import Any, Sequence

import numpy as np

from ckf import robot
from ckf.kfgeom import matrices as _matrices
from ckf.kfgeom import orientation_matrices as _orientation_matrices
from ckf.scenes import Scene, build_scene
from ckf.skill import CKeyframe, Skill
from ckf.tasks import TaskSpec

OUTSIDE_WORKSPACE = "outside_workspace"
NO_COLLISION_FREE_IK = "no_collision_free_ik"
PLANNER_TIMEOUT = "planner_timeout"
START_IN_COLLISION = "start_in_collision"
NOT_ATTEMPTED = "not_attempted"
#: a skill without c-keyframes: it would "plan" vacuously everywhere (a simulated K-GUI teacher
#: left one; it scored 15/15), so it fails instead
NO_KEYFRAMES = "no_keyframes"
FAILURE_REASONS = (OUTSIDE_WORKSPACE, NO_COLLISION_FREE_IK, PLANNER_TIMEOUT, START_IN_COLLISION, NO_KEYFRAMES)
#: times a plan may go back to try another orientation of an earlier c-keyframe (plan_with)
MAX_BACKTRACKS = 4

#: Joint speed limits used to time trajectories (rad/s): large joints 36 deg/s, small 48 deg/s,
#: the Jaco's actuator limits in dm_control.
JOINT_SPEED = np.deg2rad([36.0, 36.0, 36.0, 48.0, 48.0, 48.0])
#: Trajectories are timed at this fraction of the limits, leaving the controller room to correct.
SPEED_FRACTION = 0.6
HAND_ACTION_S = 0.5
MIN_SEGMENT_S = 0.05

_ompl = None
#: Planner.box_distance's results: (id of the c-keyframe, arm mount) -> (weak reference, distance)
_BOX_DISTANCE: dict[tuple, tuple] = {}
#: Planner._goal_constants' results, keyed alike
_GOAL_CONSTANTS: dict[tuple, tuple] = {}
#: _goal_draws' results: (seed, c-keyframe index, sizes, joint bounds) -> the two draws
_GOAL_DRAWS: dict[tuple, tuple] = {}


def _ompl_modules():
    global _ompl
    if _ompl is None:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        ou.setLogLevel(ou.LOG_NONE)
        _ompl = (ob, og, ou)
    return _ompl


@dataclasses.dataclass
class KeyframeOutcome:
    """How planning to one c-keyframe went: success or the reason (and detail) it failed, the goal
    reached (position m, w-x-y-z orientation, which orientation, hand), IK solutions found, seconds spent."""

    index: int
    success: bool
    reason: str = ""
    reason_detail: str = ""
    goal_position: list[float] | None = None
    ik_solutions: int = 0
    planning_time_s: float = 0.0
    #: reached tool orientation (w-x-y-z) and the hand state after the keyframe (reached ones)
    goal_quat: list[float] | None = None
    hand: str = ""
    #: which of the c-keyframe's orientations the plan reached it with (0: the first, the only
    #: one of a one-orientation c-keyframe)
    orientation_index: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (floats, lists) of every field, as plans are logged."""
        return {"index": self.index, "success": self.success, "reason": self.reason,
                "reason_detail": self.reason_detail,
                "goal_position": None if self.goal_position is None else [float(x) for x in self.goal_position],
                "ik_solutions": int(self.ik_solutions), "planning_time_s": float(self.planning_time_s),
                "goal_quat": None if self.goal_quat is None else [float(x) for x in self.goal_quat],
                "hand": self.hand, "orientation_index": int(self.orientation_index)}

    @classmethod
    def from_dict(cls, d: Any) -> "KeyframeOutcome | None":
        """The outcome of `to_dict()` as logged, read tolerantly (a damaged log still replays): None
        without an integer index; a field of the wrong type reads as its default."""
        if not isinstance(d, dict) or not _is_int(d.get("index")):
            return None
        return cls(index=d["index"], success=bool(d.get("success")), reason=_text(d.get("reason")),
                   reason_detail=_text(d.get("reason_detail")), goal_position=_floats(d.get("goal_position"), 3),
                   ik_solutions=d["ik_solutions"] if _is_int(d.get("ik_solutions")) else 0,
                   planning_time_s=_finite(d.get("planning_time_s")), goal_quat=_floats(d.get("goal_quat"), 4),
                   hand=_text(d.get("hand")),
                   orientation_index=d["orientation_index"] if _is_int(d.get("orientation_index")) else 0)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _text(v: Any) -> str:
    return v if isinstance(v, str) else ""


def _finite(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else 0.0


def _floats(v: Any, n: int) -> list[float] | None:
    """`n` finite numbers as floats, or None."""
    if not isinstance(v, (list, tuple)) or len(v) != n:
        return None
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v):
        return None
    return [float(x) for x in v]


def _array(v: Any, shape: tuple[int, ...]) -> np.ndarray:
    """`v` as a float array reshaped to `shape` (-1 for the free axis), or an empty one if it is not one."""
    try:
        return np.asarray(v or [], dtype=float).reshape(shape)
    except (TypeError, ValueError):
        return np.zeros(tuple(0 if s == -1 else s for s in shape))


def hands_at(times: Sequence[float], hand_events: Any) -> list[str]:
    """The hand ("open"/"closed") at each time of a plan, from its hand events as a plan's dict
    (and the log) writes them, `[[t, "open"|"closed"], ...]`; a plan starts from home with the hand
    open. Malformed events (from a damaged log) are skipped, so replays and previews still draw."""
    ev = []
    if isinstance(hand_events, (list, tuple)):
        for e in hand_events:
            if (isinstance(e, (list, tuple)) and len(e) == 2 and isinstance(e[0], (int, float))
                    and not isinstance(e[0], bool) and math.isfinite(e[0]) and e[1] in ("open", "closed")):
                ev.append((float(e[0]), e[1]))
    ev.sort(key=lambda x: x[0])
    out, j, cur = [], 0, "open"
    for t in times:
        while j < len(ev) and ev[j][0] <= t:
            cur = ev[j][1]
            j += 1
        out.append(cur)
    return out


@dataclasses.dataclass
class Plan:
    """A planned motion through a skill's c-keyframes: per keyframe outcome, the joint trajectory (`times` s
    from 0, `qpos` one row per time), the hand events [(t, "open"|"closed")] and when each keyframe is reached.
    A failed plan ends at the c-keyframe that failed: its outcomes and its trajectory stop there."""

    success: bool
    keyframes: list[KeyframeOutcome]
    times: np.ndarray
    qpos: np.ndarray
    hand_events: list[tuple[float, str]]
    planning_time_s: float
    start_qpos: np.ndarray | None = None
    task: str = ""
    seed: int = 0
    keyframe_times: list[float] = dataclasses.field(default_factory=list)

    @property
    def failed_keyframe(self) -> int | None:
        """Index (0-based) of the first c-keyframe that failed, or None for a successful plan."""
        for k in self.keyframes:
            if not k.success:
                return k.index
        return None

    @property
    def reason(self) -> str:
        """Why the first failing c-keyframe failed (one of the planner's reason codes), or ""."""
        for k in self.keyframes:
            if not k.success:
                return k.reason
        return ""

    @property
    def duration_s(self) -> float:
        """Seconds of motion the plan lasts (0 for an empty one)."""
        return float(self.times[-1]) if len(self.times) else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict of the plan (as /preview records and robustness results carry it);
        `planning_time_s` is wall-clock."""
        return {
            "success": bool(self.success),
            "task": self.task,
            "seed": int(self.seed),
            "failed_keyframe": self.failed_keyframe,
            "reason": self.reason,
            "keyframes": [k.to_dict() for k in self.keyframes],
            "times": [float(t) for t in self.times],
            "qpos": [[float(x) for x in q] for q in self.qpos],
            "hand_events": [[float(t), s] for t, s in self.hand_events],
            "keyframe_times": [float(t) for t in self.keyframe_times],
            "planning_time_s": float(self.planning_time_s),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Plan":
        """The plan of `to_dict()` as a /preview record or a robustness result carries it, read
        tolerantly, as a log reader must (docs/log-format.md): a trajectory that is not rows of 6
        numbers reads as empty, a malformed hand event or keyframe outcome is skipped, so a damaged
        log still replays. `failed_keyframe` and `reason` follow from the outcomes, as when planned."""
        if not isinstance(d, dict):
            raise TypeError(f"a plan is a dict (Plan.to_dict()), not {type(d).__name__}")
        outcomes = [KeyframeOutcome.from_dict(o) for o in d.get("keyframes") or [] if isinstance(o, dict)]
        events = [(float(e[0]), e[1]) for e in d.get("hand_events") or []
                  if isinstance(e, (list, tuple)) and len(e) == 2 and _floats([e[0]], 1) and e[1] in ("open", "closed")]
        kt = d.get("keyframe_times")
        return cls(success=bool(d.get("success")), keyframes=[o for o in outcomes if o is not None],
                   times=_array(d.get("times"), (-1,)), qpos=_array(d.get("qpos"), (-1, 6)), hand_events=events,
                   planning_time_s=_finite(d.get("planning_time_s")), task=_text(d.get("task")),
                   seed=d["seed"] if _is_int(d.get("seed")) else 0,
                   keyframe_times=[float(t) for t in kt] if _floats(kt, len(kt) if isinstance(kt, list) else -1)
                   else [])

    def summary(self) -> str:
        """One line for people: keyframes, seconds of motion and planning time, or where and why it failed."""
        if self.success:
            return (f"plan ok: {len(self.keyframes)} keyframes, {self.duration_s:.1f} s of motion, "
                    f"planned in {1e3 * self.planning_time_s:.0f} ms")
        k = self.keyframes[self.failed_keyframe]
        return f"plan failed at keyframe {k.index + 1}: {k.reason} ({k.reason_detail})"


@dataclasses.dataclass
class PlannerConfig:
    """The planner's budgets and tolerances (counts, metres, radians, seconds); the defaults are the study's.
    Collision-check budgets, not the clock, decide outcomes, so results do not depend on the machine's load."""

    n_goals: int = 3                 # collision-free IK solutions to collect per keyframe
    max_ik_attempts: int = 40        # IK calls before giving up (NO_COLLISION_FREE_IK)
    ik_max_iter: int = 60
    pos_tol: float = 2e-3
    rot_tol: float = 0.02            # the "small tolerance" on the keyframe's orientation (rad)
    max_checks: int = 12000          # collision-check budget of one RRTConnect query
    #: wall-clock cap on one query, a safety net against a hung query only: the check budget
    #: decides (12000 checks take ~0.2 s on an idle core). At 1 s a loaded machine (load 10+ on
    #: 2 cores is common in CI) cut queries the budget would have let succeed: results depended
    #: on the load. A query the clock stops says so in its reason_detail.
    max_time_s: float = 60.0
    simplify_checks: int = 1500      # collision-check budget of OMPL's simplifier (simplifier="ompl")
    #: "shortcut": greedy straight-line shortcuts, then OMPL's ropeShortcutPath (deterministic;
    #: measured on 162 RRT segments of the pour table: 2.8x fewer checks than "ompl", whose
    #: simplify() overruns its budget, and 5 % shorter motions); "ompl": PathSimplifier.simplify
    simplifier: str = "shortcut"
    resolution: float = 0.002        # motion-check resolution, fraction of the space's extent
    reach_margin: float = 0.01       # metres added to the arm's reach bound
    direct_first: int = 3            # try straight motions to the first N goals before RRTConnect
    #: IK seed of a keyframe's first attempt: "current" (the configuration the arm arrives from;
    #: the paper measure's planner) or "home" (the start pose: a keyframe's goals then do not
    #: depend on the keyframes before it, so after an edit the incremental evaluator replans
    #: only the segments that touch the edited keyframe; see ckf.incremental)
    ik_start: str = "current"
    #: seed of the goals' position samples and IK seeds: None = the plan's seed (which differs
    #: per environment: the paper measure's planner); a number = the same in every scene
    goal_seed: int | None = None


class Planner:
    """OMPL set-up bound to one Scene (its model, its one MjData)."""

    def __init__(self, scene: Scene, config: PlannerConfig | None = None):
        ob, og, ou = _ompl_modules()
        self.scene = scene
        self.config = config or PlannerConfig()
        self.kin = scene.kin
        kin = self.kin
        space = ob.RealVectorStateSpace(6)
        bounds = ob.RealVectorBounds(6)
        for i in range(6):
            bounds.setLow(i, float(kin.lower[i]))
            bounds.setHigh(i, float(kin.upper[i]))
        space.setBounds(bounds)
        self.space = space
        self.ss = og.SimpleSetup(space)
        self.si = self.ss.getSpaceInformation()
        self._budget = 0
        data, model = scene.data, scene.model
        adr = [int(a) for a in kin.qpos_adr]
        contiguous = adr == list(range(adr[0], adr[0] + 6))
        a0 = adr[0]
        qpos = data.qpos
        import mujoco
        kinematics, collision = mujoco.mj_kinematics, mujoco.mj_collision
        counter = self

        free = kin.clearance_test()  # ckf.clearance: proves most poses free without MuJoCo
        proof = contiguous and free is not None
        arm = slice(a0, a0 + 6) if contiguous else adr  # (the Jaco's joints are contiguous in every scene)
        qb = np.empty(6)

        def contact(q) -> bool:  # MuJoCo's check at arm angles q
            qpos[arm] = q
            kinematics(model, data)
            collision(model, data)
            return data.ncon > 0

        # the cup the hand holds (ckf.held): clear of the scene too, while held
        from ckf.held import held_check

        self.held = held = held_check(scene)

        def held_free(q) -> bool:  # counted in the check budget: a failing query ends as soon
            if held is None:  # (held cups make RRTConnect's checks dearer)
                return True
            if held.offset is None:  # the cup still standing: in the arm's way (not counted)
                return held.standing_free(q)
            counter.n_checks += 1
            return held.free(q)
        self._held_free = held_free

        def upright(q) -> bool:  # a full held cup within its tilt limit (forward kinematics only: first)
            return held is None or held.upright(q)
        if proof:
            def valid_arm(q) -> bool:  # a numpy row (motion checks) or a tuple
                counter.n_checks += 1
                qb[:] = q
                return free(qb) or not contact(qb)

            def valid_q(q) -> bool:
                return upright(q) and valid_arm(q) and held_free(qb)
        else:
            def valid_arm(q) -> bool:
                counter.n_checks += 1
                return not contact(q)

            def valid_q(q) -> bool:
                return upright(q) and valid_arm(q) and held_free(q)

        def valid(s) -> bool:  # an OMPL state
            return valid_q((s[0], s[1], s[2], s[3], s[4], s[5]))
        self._valid = valid
        self._valid_q = valid_q
        self._valid_arm = valid_arm
        self._motion = None  # (a, b) -> (free, checks) with ckf.clearance's proof; else None
        self.n_checks = 0
        self.last_query_checks = 0
        self.last_stopped_by_clock = False
        self.ss.setStateValidityChecker(valid)
        self.si.setStateValidityCheckingResolution(self.config.resolution)
        self._segment = self.config.resolution * space.getMaximumExtent()
        if proof:
            self._motion = kin.certified_motion(self._segment, contact)
            # OMPL's own motion checks (RRTConnect's edges, the simplifier's shortcuts) through it;
            # set before si.setup(): setMotionValidator un-sets the set-up, and a later set-up
            # draws from OMPL's seed generator (see below)
            self._validator = _certified_validator(self)
            self.si.setMotionValidator(self._validator)
        # Set the space up now, not in the first query's ss.setup(): that first setup draws from
        # OMPL's seed generator after RNG.setSeed, so the first query of every Planner sampled
        # differently from all later ones, and a robustness result depended on whether its
        # skill was the first planned in that environment's scene (worker count, chunking,
        # what the analysis cache already held).
        self.si.setup()
        # (no ss.setup() here: SimpleSetup.setup() without a goal crashes)
        self._init_reach()

    # -- geometry ------------------------------------------------------------------------------
    def _init_reach(self) -> None:
        """Wrist point (origin of the last arm link) and a provable upper bound on its reach."""
        import mujoco
        m, d = self.scene.model, self.scene.data
        kin = self.kin
        kin.fk(self.scene.home_qpos)
        b6 = m.body("jaco_arm/b_6").id
        b2 = m.body("jaco_arm/b_2").id
        site_mat = d.site_xmat[kin.site_id].reshape(3, 3)
        # offset of the wrist point from the tool point, in the tool frame (constant)
        self.wrist_offset_tool = site_mat.T @ (d.xpos[b6] - d.site_xpos[kin.site_id])
        # shoulder: joint 2 lies on joint 1's axis (up to 2 mm); chain lengths b_2 -> b_6
        self.shoulder = np.array([d.xpos[m.body("jaco_arm/b_1").id][0],
                                  d.xpos[m.body("jaco_arm/b_1").id][1], d.xpos[b2][2]])
        length = 0.0
        for name in ("jaco_arm/b_3", "jaco_arm/b_4", "jaco_arm/b_5", "jaco_arm/b_6"):
            length += float(np.linalg.norm(m.body_pos[m.body(name).id]))
        off_axis = float(np.linalg.norm(d.xpos[b2][:2] - self.shoulder[:2]))
        self.reach = length + off_axis + self.config.reach_margin
        mujoco.mj_forward(m, d)

    def wrist_points(self, kf: CKeyframe, points: np.ndarray, orientation: int = 0) -> np.ndarray:
        """The wrist point (m, world) for each tool point in `points`, with the c-keyframe's orientation."""
        return points + _orientation_matrices(kf)[orientation] @ self.wrist_offset_tool

    def box_distance(self, kf: CKeyframe, orientation: int = 0) -> float:
        """Distance from the shoulder to the nearest wrist point the box allows with the
        c-keyframe's orientation `orientation` (computed once per c-keyframe, orientation and arm
        mount: every scene of a task mounts the arm alike)."""
        key = (id(kf), self.shoulder.tobytes(), self.wrist_offset_tool.tobytes()) + ((orientation,) if orientation else ())
        hit = _BOX_DISTANCE.get(key)
        if hit is not None and hit[0]() is kf:
            return hit[1]
        rot, ori = _matrices(kf)[0], _orientation_matrices(kf)[orientation]
        centre = kf.center + ori @ self.wrist_offset_tool
        local = (self.shoulder - centre) @ rot
        nearest = np.clip(local, -kf.half_extents, kf.half_extents)
        dist = float(np.linalg.norm(local - nearest))
        if len(_BOX_DISTANCE) > 4096:
            _BOX_DISTANCE.clear()
        _BOX_DISTANCE[key] = (weakref.ref(kf), dist)
        return dist

    def reachable_mask(self, kf: CKeyframe, points: np.ndarray, orientation: int = 0) -> np.ndarray:
        """For each tool point in `points`: is its wrist point within the arm's reach from the shoulder."""
        w = self.wrist_points(kf, points, orientation)
        return np.linalg.norm(w - self.shoulder, axis=1) <= self.reach

    # -- one keyframe ---------------------------------------------------------------------------
    def goal_configurations(self, kf: CKeyframe, current: np.ndarray, travel_hand: str,
                            draws: tuple[np.ndarray, np.ndarray], orientation: int = 0,
                            n_goals: int | None = None) -> tuple[list[np.ndarray], str, list[float] | None]:
        """Collision-free IK solutions inside the keyframe's box with its orientation `orientation`;
        (solutions, detail, a goal point). draws: _goal_draws(...) (the box's sample points in
        [-1, 1]^3, the random IK seeds); n_goals: solutions to stop at (default the config's)."""
        kin = self.kin
        kin.set_hand(travel_hand)
        quat, pos_tol, rot, box, wrist_shift = self._goal_constants(kf, orientation)
        unit, seeds_random = draws
        # = kf.sample(batch, rng), the centre first, and kf.contains(p) with the box rotation computed once
        points = np.empty((len(unit) + 1, 3))
        points[0] = kf.center
        points[1:] = kf.center + (unit * kf.half_extents) @ rot.T
        # = reachable_mask(kf, points)
        d = (points + wrist_shift) - self.shoulder
        points = points[np.sqrt((d * d).sum(axis=1)) <= self.reach]
        search = self._goal_search_compiled if kin.clearance_test() is not None else self._goal_search_python
        args = (kf, points, np.array(current, float), travel_hand, quat, pos_tol, box, seeds_random,
                self.config.n_goals if n_goals is None else n_goals)
        solutions, first, converged, outside, attempts = search(*args)
        if self.holding and not all(self._held_free(q) for q in solutions):
            # the arm's goals put the held cup in a solid: the search again with the cup checked
            # too (when they all clear it, that search would find exactly these, so it is skipped)
            kin.set_hand(travel_hand)
            solutions, first, converged, outside, attempts = self._goal_search_python(*args, held=True)
        first_point = None if first is None else [float(x) for x in points[first]]
        if len(points) == 0:
            detail = "no sampled point of the box is within the arm's reach"
        elif converged == 0:
            detail = f"IK did not converge in {attempts} attempts (position or orientation unreachable)"
        else:
            detail = f"{converged} of {attempts} IK solutions, {len(solutions)} collision-free"
            if outside:
                detail += f" ({outside} left the box by less than the IK tolerance: not used)"
        return solutions, detail, first_point

    def _goal_search_python(self, kf: CKeyframe, points: np.ndarray, current: np.ndarray, travel_hand: str,
                            quat: np.ndarray, pos_tol: float, box: np.ndarray, seeds_random: np.ndarray,
                            n_goals: int, held: bool = False) -> tuple:
        """The goal search's loop in Python, through Kinematics.in_collision (the reference of
        _goal_search_compiled, used when ckf.clearance's proof is off): (solutions, index of the
        first solution's point or None, IK calls converged, converged outside the box, attempts).
        `held`: a solution must also leave the held cup clear (ckf.held)."""
        cfg = self.config
        kin = self.kin
        solutions: list[np.ndarray] = []
        first = None
        converged = outside = attempts = 0
        for j, p in enumerate(points):
            if attempts >= cfg.max_ik_attempts or len(solutions) >= n_goals:
                break
            # seeds: the current configuration first; once a solution exists, warm-start from it
            # (nearby box points converge in a few steps) alternating with random seeds
            if j == 0:
                sq = current
            elif solutions and j % 2 == 1:
                sq = solutions[-1]
            else:
                sq = seeds_random[attempts % len(seeds_random)]
            attempts += 1
            q, ok, inside = _ik_in_box(kin, p, quat, sq, box, cfg.ik_max_iter, pos_tol, cfg.rot_tol)
            if not ok:
                continue
            converged += 1
            if not inside:
                outside += 1
                continue
            # collision-free with the hand as it travels (set above) and as it will be after the
            # keyframe's hand action (one check when the hand does not change)
            free = not kin.in_collision(q) and (not held or self._held_free(q))
            if free and kf.hand != travel_hand:
                kin.set_hand(kf.hand)
                free = not kin.in_collision(q)
                kin.set_hand(travel_hand)
            if free and (not solutions or bool((np.abs(np.asarray(solutions) - q).max(axis=1) > 1e-2).all())):
                solutions.append(q)
                if first is None:
                    first = j
        return solutions, first, converged, outside, attempts

    def _goal_search_compiled(self, kf: CKeyframe, points: np.ndarray, current: np.ndarray, travel_hand: str,
                              quat: np.ndarray, pos_tol: float, box: np.ndarray, seeds_random: np.ndarray,
                              n_goals: int) -> tuple:
        """_goal_search_python in one compiled call (ckf._goal_kernel), with ckf.clearance's proof
        for the collision checks; MuJoCo decides those it cannot prove free. The same results."""
        from ckf import _goal_kernel as gk

        cfg = self.config
        kin = self.kin
        travel = kin.proof_tables(travel_hand)
        differs = kf.hand != travel_hand
        hand = kin.proof_tables(kf.hand) if differs else travel
        qpos, proof_chain, ikc = kin.data.qpos, kin.proof_chain(), kin.chain.arrays
        d = robot.IK_DEFAULTS
        state = np.zeros(gk.STATE_SIZE, np.int64)
        state[gk._FIRST] = -1
        solutions = np.empty((max(n_goals, 1), 6))
        pending = np.empty(6)
        answer = -1
        while True:
            code = gk.goal_search(points, seeds_random, current, quat, box, int(cfg.ik_max_iter), float(pos_tol),
                                  float(cfg.rot_tol), d["damping"], d["rot_weight"], d["stall_window"],
                                  d["stall_ratio"], ikc, qpos, proof_chain, travel, hand, differs, int(n_goals),
                                  int(cfg.max_ik_attempts), state, solutions, pending, answer)
            if code == gk.DONE:
                break
            if code == gk.CHECK_HAND:
                kin.set_hand(kf.hand)
                answer = int(kin.mujoco_contact(pending))
                kin.set_hand(travel_hand)
            else:
                answer = int(kin.mujoco_contact(pending))
        kin.n_checks += int(state[gk._CHECKS])
        first = int(state[gk._FIRST])
        return ([solutions[i].copy() for i in range(int(state[gk._NSOL]))], None if first < 0 else first,
                int(state[gk._CONVERGED]), int(state[gk._OUTSIDE]), int(state[gk._ATTEMPTS]))

    def _goal_constants(self, kf: CKeyframe, orientation: int = 0) -> tuple:
        """What goal_configurations derives from a c-keyframe alone (and the arm's mount): once per
        c-keyframe object and orientation, shared by every scene of a task. (orientation, IK
        position tolerance, box rotation, the box as the compiled IK checks it, the tool-to-wrist
        offset in the world)"""
        cfg = self.config
        key = (id(kf), cfg.pos_tol, cfg.rot_tol, self.wrist_offset_tool.tobytes()) + ((orientation,) if orientation else ())
        hit = _GOAL_CONSTANTS.get(key)
        if hit is not None and hit[0]() is kf:
            return hit[1]
        rot, ori = _matrices(kf)[0], _orientation_matrices(kf)[orientation]
        # IK stops within pos_tol of the target point, so a target near a face can leave the
        # tool just outside the box: every solution is checked against the box (and the
        # orientation against rot_tol) before it counts. A box thinner than pos_tol gets a
        # tighter IK tolerance so its centre can be reached inside it.
        pos_tol = min(cfg.pos_tol, 0.9 * float(np.min(kf.half_extents)))
        half_tol = kf.half_extents + 1e-9
        # what the compiled IK checks a solution against: in the box, orientation within tolerance
        box = np.concatenate([kf.center, rot.ravel(), half_tol, [cfg.rot_tol + 1e-9]])
        # (a writeable copy: numba compiles read-only arrays, as a frozen keyframe's, separately)
        out = (np.array(kf.orientations[orientation], float), pos_tol, rot, box, ori @ self.wrist_offset_tool)
        if len(_GOAL_CONSTANTS) > 4096:
            _GOAL_CONSTANTS.clear()
        _GOAL_CONSTANTS[key] = (weakref.ref(kf), out)
        return out

    def motion_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the straight joint-space motion a -> b is collision-free (current hand state).

        Like OMPL's DiscreteMotionValidator at the planner's resolution: b, then the interior
        points in bisection order (a collision is usually found after a few checks); a is assumed
        valid."""
        if self.holding and not self.held.motion_upright(np.asarray(a, float), b):
            return False  # (a tipped full cup: found by forward kinematics, before any collision check)
        if self._motion is not None:
            ok, checks = self._motion(np.ascontiguousarray(a, float), np.ascontiguousarray(b, float))
            self.n_checks += checks
        else:
            ok = self._points_free(a, b, self._valid_arm)
        # the arm is free: then a held cup, at points close enough that it cannot pass a solid
        # between two of them (ckf.held.HeldCheck.step; counted in the budget, as the arm's are,
        # with the proof and without alike)
        if not ok or self.held is None:
            return ok
        if not self.holding:  # the cup still standing is in the arm's way (not counted: ckf.held)
            return self.held.standing_motion_free(a, b)
        return self.held.motion_free(np.asarray(a, float), b, self._count)

    def _count(self) -> None:
        self.n_checks += 1

    def _points_free(self, a: np.ndarray, b: np.ndarray, valid) -> bool:
        a = np.asarray(a, float)
        delta = np.asarray(b, float) - a
        n = int(math.ceil(float(np.linalg.norm(delta)) / self._segment))
        if not valid(b):
            return False
        if n < 2:
            return True
        order = _bisection_order(n)
        pts = a + np.outer(order / n, delta)
        for q in pts:
            if not valid(q):
                return False
        return True

    @property
    def holding(self) -> bool:
        """Whether the hand holds the task's object now (ckf.held): checks then include it."""
        return self.held is not None and self.held.offset is not None

    def held_key(self) -> bytes | None:
        """What the validity check depends on besides the scene and the hand (caches key on it)."""
        return None if self.held is None else self.held.key()

    def _state(self, q):
        s = self.space.allocState()
        for i in range(6):
            s[i] = float(q[i])
        return s

    def plan_segment(self, start: np.ndarray, goals: Sequence[np.ndarray], seed: int) -> np.ndarray | None:
        """RRTConnect start -> any goal, simplified; waypoints (n, 6) or None on budget exhaustion."""
        ob, og, ou = _ompl_modules()
        cfg = self.config
        if self.held is not None and self.held.offset is None and self.held.standing:
            # goals in the standing cup are unreachable: left out here, or OMPL would wait for a
            # valid goal until the wall-clock cap (these checks are not counted in the budget)
            goals = [g for g in goals if self.held.standing_free(g)]
            if not goals:
                return None
        if cfg.direct_first:
            # a straight joint-space motion to one of the goals is often free (lift, place):
            # one motion check (a few dozen collision checks) instead of an RRTConnect query
            for g in goals[:cfg.direct_first]:
                if self.motion_free(start, g):
                    return np.vstack([np.asarray(start, float), np.asarray(g, float)])
        ou.RNG.setSeed(int(seed) % (2**31 - 2) + 1)
        ss = self.ss
        ss.clear()
        ss.clearStartStates()
        ss.setStartState(self._state(start))
        gs = ob.GoalStates(self.si)
        for g in goals:
            gs.addState(self._state(g))
        ss.setGoal(gs)
        planner = og.RRTConnect(self.si)
        ss.setPlanner(planner)
        ss.setup()
        start_checks = self.n_checks
        deadline = time.perf_counter() + cfg.max_time_s

        def stop() -> bool:
            return self.n_checks - start_checks > cfg.max_checks or time.perf_counter() > deadline

        ss.solve(ob.PlannerTerminationCondition(stop))
        self.last_query_checks = self.n_checks - start_checks
        self.last_stopped_by_clock = (time.perf_counter() > deadline
                                      and self.last_query_checks <= cfg.max_checks)
        if not ss.haveExactSolutionPath():
            return None
        out = self._states_to_array(ss.getSolutionPath())
        if len(out) > 2 and cfg.simplifier == "ompl":
            path = ss.getSolutionPath()
            simp = og.PathSimplifier(self.si)
            sc = self.n_checks
            sdeadline = time.perf_counter() + cfg.max_time_s / 4

            def stop_s() -> bool:
                return self.n_checks - sc > cfg.simplify_checks or time.perf_counter() > sdeadline

            simp.simplify(path, ob.PlannerTerminationCondition(stop_s))
            out = self._states_to_array(path)
        elif len(out) > 2:
            out = self.shortcut(out)
            if len(out) > 2:  # then OMPL's rope shortcut (deterministic, no sampling)
                path = og.PathGeometric(self.si)
                for q in out:
                    path.append(self._state(q))
                og.PathSimplifier(self.si).ropeShortcutPath(path)
                out = self._states_to_array(path)
        return out

    @staticmethod
    def _states_to_array(path) -> np.ndarray:
        n = path.getStateCount()
        out = np.empty((n, 6))
        for i in range(n):
            s = path.getState(i)
            out[i] = [s[j] for j in range(6)]
        return out

    def shortcut(self, waypoints: np.ndarray) -> np.ndarray:
        """Greedy shortcut: from each kept waypoint jump to the farthest one with a free straight
        motion (blocked motions are usually rejected after a few checks, bisection order)."""
        n = len(waypoints)
        keep = [0]
        i = 0
        while i < n - 1:
            j = n - 1
            while j > i + 1 and not self.motion_free(waypoints[i], waypoints[j]):
                j -= 1
            keep.append(j)
            i = j
        return waypoints[keep]


def _certified_validator(planner: Planner):
    """An ob.MotionValidator doing what OMPL's DiscreteMotionValidator does (the same points in the
    same order, the same answers, the same number of checks), through Planner.motion_free: one
    compiled call per motion instead of one Python call per point."""
    ob, _, _ = _ompl_modules()
    a, b = np.empty(6), np.empty(6)
    # weak: the SpaceInformation (held by the planner) holds the validator in C++, where Python's
    # collector cannot see a cycle back to the planner; nanobind would report it leaked at exit
    motion_free = weakref.WeakMethod(planner.motion_free)

    class CertifiedMotionValidator(ob.MotionValidator):
        def checkMotion(self, s1, s2) -> bool:
            a[:] = (s1[0], s1[1], s1[2], s1[3], s1[4], s1[5])
            b[:] = (s2[0], s2[1], s2[2], s2[3], s2[4], s2[5])
            return motion_free()(a, b)

    return CertifiedMotionValidator(planner.si)


_IK_MEMO: dict[tuple, tuple] = {}
_IK_MEMO_MAX = 50_000  # ~30 MB at most


def _ik_in_box(kin: robot.Kinematics, p: np.ndarray, quat: np.ndarray, seed_q: np.ndarray, box: np.ndarray,
               max_iter: int, pos_tol: float, rot_tol: float) -> tuple[np.ndarray, bool, bool]:
    """kin.ik_in_box, memoised process-wide on its exact inputs. IK depends only on the arm's
    kinematics, identical in every scene of the study (obstacles are geoms of a fixed body; the
    finger joints do not move the tool site), so a call repeated in another scene or another
    evaluation is answered from the memo with the same bits (tested)."""
    key = (p.tobytes(), quat.tobytes(), np.asarray(seed_q, float).tobytes(), box.tobytes(), max_iter, pos_tol,
           rot_tol)
    hit = _IK_MEMO.get(key)
    if hit is not None:
        return hit[0].copy(), hit[1], hit[2]
    q, ok, inside = kin.ik_in_box(p, quat, seed_q, box, max_iter=max_iter, pos_tol=pos_tol, rot_tol=rot_tol)
    if len(_IK_MEMO) >= _IK_MEMO_MAX:
        _IK_MEMO.clear()
    _IK_MEMO[key] = (q.copy(), ok, inside)
    return q, ok, inside


def clear_ik_memo() -> None:
    """Forget memoised IK results (benchmarks measuring a cold evaluation call this)."""
    _IK_MEMO.clear()


_BISECTION: dict[int, np.ndarray] = {}


def _bisection_order(n: int) -> np.ndarray:
    """Interior indices 1..n-1 of a segment split in n, midpoints first (as OMPL checks them; the
    order ckf._clearance_kernel.motion checks them in), as floats."""
    order = _BISECTION.get(n)
    if order is None:
        from ckf._clearance_kernel import motion_order

        order = motion_order(n)[1:].astype(float)
        if len(_BISECTION) < 4096:
            _BISECTION[n] = order
    return order


def _path_samples(waypoints: np.ndarray) -> tuple[tuple[float, ...], tuple[np.ndarray, ...], np.ndarray]:
    """The path interpolated at most 0.05 rad apart per joint, at joint speed limits, without
    its start time: (each motion's duration, its sample fractions, all samples (n, 6) from the
    first waypoint on). Kept with a Segment, so a cached segment is not sampled again."""
    durs, fracs = [], []
    qs = [np.asarray(waypoints[0], float)[None, :]]
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        delta = b - a
        step = np.abs(delta)
        durs.append(max(float((step / _SPEED).max()), MIN_SEGMENT_S))
        n = max(1, int(math.ceil(step.max() / 0.05)))
        f = _FRACTIONS.get(n)
        if f is None:
            f = np.arange(1, n + 1) / n  # the same doubles as k / n, so the same samples as a loop
            if len(_FRACTIONS) < 4096:
                _FRACTIONS[n] = f
        qs.append(a + delta * f[:, None])
        fracs.append(f)
    return tuple(durs), tuple(fracs), np.concatenate(qs)


_SPEED = SPEED_FRACTION * JOINT_SPEED
_FRACTIONS: dict[int, np.ndarray] = {}


def _sample_times(samples, t0: float) -> np.ndarray:
    """The samples' times for a path that starts at t0 (each motion's start accumulated in order)."""
    durs, fracs, _ = samples
    times = [np.array([t0])]
    t = t0
    for dur, f in zip(durs, fracs):
        times.append(t + dur * f)
        t += dur
    return np.concatenate(times)


def _as_scene(scene_or_task) -> Scene:
    if isinstance(scene_or_task, Scene):
        return scene_or_task
    return build_scene(scene_or_task)


_PLANNERS: dict[int, Planner] = {}


def get_planner(scene: Scene, config: PlannerConfig | None = None) -> Planner:
    """One Planner per Scene (cached on the scene), rebuilt if the config changes. No config is
    the default one, not whichever the scene's cached planner had (a robustness evaluation after
    one with another config in the same process got that config's planner)."""
    config = PlannerConfig() if config is None else config
    p = getattr(scene, "_planner", None)
    if p is None or p.config != config:
        p = Planner(scene, config)
        scene._planner = p
    return p


@dataclasses.dataclass(frozen=True)
class GoalSet:
    """The goal configurations of one c-keyframe, or why there are none (reason != "")."""

    goals: tuple[np.ndarray, ...]
    reason: str
    detail: str
    point: list[float] | None
    #: the c-keyframe orientation each goal holds the hand in (empty: all the first)
    orientations: tuple[int, ...] = ()

    def orientation_of(self, q: np.ndarray) -> int:
        """The orientation index of the goal configuration q (a path's end is one of the goals)."""
        for g, m in zip(self.goals, self.orientations):
            if np.array_equal(g, q):
                return m
        return 0


@dataclasses.dataclass(frozen=True)
class Segment:
    """The motion from a start configuration to the nearest reachable goal (path None: why)."""

    path: np.ndarray | None
    why: str
    n_goals: int
    #: _path_samples(path), and the tool's (position, quaternion) at the path's end: computed
    #: with the segment, so that a cached one is neither sampled nor forward-solved again
    samples: tuple | None = None
    end_pose: tuple | None = None
    #: _sample_times(samples, t0) by t0 (a cached segment usually starts when it started before)
    times: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def times_from(self, t0: float) -> np.ndarray:
        """The segment's sample times (s) when it starts at time `t0` (cached for a few start times)."""
        out = self.times.get(t0)
        if out is None:
            if len(self.times) >= 4:
                self.times.clear()
            out = self.times[t0] = _sample_times(self.samples, t0)
        return out


def _goal_draws(base: int, index: int, batch: int, attempts: int, lower: np.ndarray,
                upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The random numbers of a keyframe's goal search: `batch` box points in [-1, 1]^3 and
    `attempts` IK seeds within the joint bounds, from a generator seeded by (base, index). They do
    not depend on the c-keyframe's box, so an edit reuses them (default_rng and the two draws cost
    ~60 us); not to be written."""
    key = (base, index, batch, attempts, lower.tobytes(), upper.tobytes())
    hit = _GOAL_DRAWS.get(key)
    if hit is None:
        rng = np.random.default_rng([base, index])
        unit = rng.uniform(-1.0, 1.0, size=(batch, 3))
        seeds = rng.uniform(lower, upper, size=(attempts, 6))
        if len(_GOAL_DRAWS) > 2048:
            _GOAL_DRAWS.clear()
        hit = _GOAL_DRAWS[key] = (unit, seeds)
    return hit


def keyframe_goals(planner: "Planner", kf: CKeyframe, index: int, seed: int, ik_start: np.ndarray,
                   travel_hand: str) -> GoalSet:
    """Step 1-2 for c-keyframe `index`: the reach test, then collision-free IK goals in its box.

    A pure function of its arguments and the scene (numpy generator seeded by (seed, index)),
    so results can be cached per (c-keyframe, scene) and reused (ckf.incremental)."""
    # goal_seed set: the goals' draws do not depend on the environment's planning seed, so the
    # same IK calls recur in every scene and the IK memo (_ik) answers them after the first
    base = int(seed) if planner.config.goal_seed is None else int(planner.config.goal_seed)
    if len(kf.orientations) > 1:
        return _goals_of_orientations(planner, kf, index, base, ik_start, travel_hand)
    centre = [float(x) for x in kf.center]
    dist = planner.box_distance(kf)
    if dist > planner.reach:
        return GoalSet((), OUTSIDE_WORKSPACE,
                       f"the nearest point of the box is {dist - planner.reach + planner.config.reach_margin:.2f} m "
                       f"beyond the arm's reach with this hand orientation", centre)
    draws = _goal_draws(base, index, max(planner.config.max_ik_attempts, 8), planner.config.max_ik_attempts,
                        planner.kin.lower, planner.kin.upper)
    goals, detail, goal_point = planner.goal_configurations(kf, ik_start, travel_hand, draws)  # (sets the hand)
    if not goals:
        return GoalSet((), OUTSIDE_WORKSPACE if "reach" in detail else NO_COLLISION_FREE_IK, detail, centre)
    return GoalSet(tuple(goals), "", detail, goal_point)


def _goals_of_orientations(planner: "Planner", kf: CKeyframe, index: int, base: int, ik_start: np.ndarray,
                           travel_hand: str) -> GoalSet:
    """keyframe_goals of a c-keyframe with several orientations: the reach test and the goal
    search of each orientation in turn, with the draws and the IK budget a one-orientation
    c-keyframe gets (the same (seed, index) draws: deterministic), each stopping at its share of
    the goals (config.n_goals / orientations, rounded up: 2 each of 2), so each orientation's
    goals are the first ones a c-keyframe with only that orientation finds, and the search costs
    at most the sum of theirs; the goals are pooled in orientation order. It fails only when
    every orientation does: OUTSIDE_WORKSPACE if none can reach the box, else
    NO_COLLISION_FREE_IK."""
    centre = [float(x) for x in kf.center]
    draws = None
    goals: list[np.ndarray] = []
    which: list[int] = []
    details: list[str] = []
    point = None
    reachable = False
    share = -(-planner.config.n_goals // len(kf.orientations))
    for m in range(len(kf.orientations)):
        dist = planner.box_distance(kf, m)
        if dist > planner.reach:
            details.append(f"orientation {m + 1}: the nearest point of the box is "
                           f"{dist - planner.reach + planner.config.reach_margin:.2f} m beyond the arm's reach")
            continue
        if draws is None:
            draws = _goal_draws(base, index, max(planner.config.max_ik_attempts, 8), planner.config.max_ik_attempts,
                                planner.kin.lower, planner.kin.upper)
        found, detail, p = planner.goal_configurations(kf, ik_start, travel_hand, draws, m, share)
        reachable = reachable or "reach" not in detail
        details.append(f"orientation {m + 1}: {detail}")
        goals.extend(found)
        which.extend([m] * len(found))
        if point is None and p is not None:
            point = p
    detail = "; ".join(details)
    if not goals:
        return GoalSet((), NO_COLLISION_FREE_IK if reachable else OUTSIDE_WORKSPACE, detail, centre)
    return GoalSet(tuple(goals), "", detail, point, tuple(which))


def keyframe_segment(planner: "Planner", goal_set: GoalSet, current: np.ndarray, index: int, seed: int,
                     hand: str) -> Segment:
    """Step 3-5: straight motion or RRTConnect from `current` to the goals (nearest first)."""
    # order goals by joint distance from the current configuration (short motions first)
    goals = sorted(goal_set.goals, key=lambda g: float(np.max(np.abs(g - current) / JOINT_SPEED)))
    planner.kin.set_hand(hand)
    path = planner.plan_segment(current, goals, seed * 1000 + index)
    if path is not None:
        return Segment(path, "", len(goals), _path_samples(path), planner.kin.fk(path[-1]))
    if getattr(planner, "last_stopped_by_clock", False):
        why = (f"RRTConnect stopped by the {planner.config.max_time_s:g} s wall-clock cap after "
               f"{planner.last_query_checks} of {planner.config.max_checks} collision checks "
               f"(machine too slow: this outcome depends on the load)")
    else:
        why = (f"RRTConnect found no path within {planner.config.max_checks} collision checks "
               f"to {len(goals)} goal configurations")
    return Segment(None, why, len(goals))


GoalsFn = Any    # (planner, kf, index, seed, ik_start, travel_hand) -> GoalSet
SegmentFn = Any  # (planner, goal_set, current, index, seed, hand) -> Segment


def plan_skill(skill: Skill, scene_or_task: Scene | TaskSpec | str | None = None, *,
               start_qpos: Sequence[float] | None = None, seed: int = 0,
               config: PlannerConfig | None = None, start_hand: str = "open") -> Plan:
    """Plan through the skill's c-keyframes in order; stops at the first that fails."""
    return plan_with(skill, scene_or_task, keyframe_goals, keyframe_segment, start_qpos=start_qpos,
                     seed=seed, config=config, start_hand=start_hand)


def plan_with(skill: Skill, scene_or_task, goals_fn: GoalsFn, segment_fn: SegmentFn, *,
              start_qpos: Sequence[float] | None = None, seed: int = 0,
              config: PlannerConfig | None = None, start_hand: str = "open") -> Plan:
    """plan_skill with the two per-keyframe steps given (the incremental evaluator passes cached
    ones); with keyframe_goals / keyframe_segment this IS plan_skill.

    The held cup (ckf.held): a c-keyframe that closes the hand with the tool point at the cup
    takes hold of it, one that opens the hand lets it go where it is; the keyframes in between
    are planned with the cup in the validity check (`Planner.holding`)."""
    t_start = time.perf_counter()
    scene = _as_scene(scene_or_task if scene_or_task is not None else skill.task)
    planner = get_planner(scene, config)
    held = planner.held
    if held is None:
        return _plan_with(skill, scene, planner, goals_fn, segment_fn, start_qpos, seed, start_hand, t_start)
    held.begin()
    try:
        return _plan_with(skill, scene, planner, goals_fn, segment_fn, start_qpos, seed, start_hand, t_start)
    finally:
        held.release()


def _held_after(held, cup: tuple, kf_hand: str, hand: str, gpos: np.ndarray, gquat: np.ndarray) -> tuple:
    """The cup's pose after a c-keyframe reached at tool pose (gpos, gquat) whose hand goes from
    `hand` to `kf_hand` (taking hold of it or letting it go, on `held`)."""
    from ckf.task_check import quat_matrix

    if held is None or kf_hand == hand:
        return cup
    rot = quat_matrix(gquat)
    if kf_hand == "closed" and held.offset is None and held.attaches(gpos, cup[0], cup[1]):
        held.hold(gpos, rot, cup[0], cup[1])
    elif kf_hand == "open" and held.offset is not None:
        cup = held.cup_pose(gpos, rot)  # let go there (the kinematic model: where it was let go)
        held.release()
    return cup


def _plan_with(skill, scene, planner, goals_fn, segment_fn, start_qpos, seed, start_hand, t_start) -> Plan:
    held = planner.held
    cup = None
    if held is not None:
        from ckf.task_check import quat_matrix

        cup = (np.array(held.obj.pos, float), quat_matrix(np.array(held.obj.quat, float)))
    kin = scene.kin
    current = kin.wrap(np.asarray(scene.home_qpos if start_qpos is None else start_qpos, float))
    home = current
    hand = start_hand
    outcomes: list[KeyframeOutcome] = []
    time_chunks = [np.array([0.0])]
    qpos_chunks = [current[None, :].copy()]
    hand_events: list[tuple[float, str]] = []
    keyframe_times: list[float] = []
    t_now = 0.0
    kin.set_hand(hand)
    if kin.in_collision(current):
        pairs = sorted({f"{a}-{b}" for a, b in kin.contacts(current)})[:3]
        outcomes.append(KeyframeOutcome(0, False, START_IN_COLLISION,
                                        "start configuration collides: " + ", ".join(pairs)))
        return _finish(scene, outcomes, time_chunks[0], qpos_chunks[0], hand_events, keyframe_times, t_start,
                       current, seed, False)

    if not skill.keyframes:
        outcomes.append(KeyframeOutcome(0, False, NO_KEYFRAMES, "the skill has no c-keyframes: nothing to plan"))
        return _finish(scene, outcomes, time_chunks[0], qpos_chunks[0], hand_events, keyframe_times, t_start,
                       current, seed, False)
    from_home = planner.config.ik_start == "home"
    start = np.asarray(scene.home_qpos if start_qpos is None else start_qpos, float)
    kfs = skill.keyframes
    n = len(kfs)
    # several orientations (issue 27): the orientation keyframe i is planned with is the nearest
    # goal's; should a later keyframe then fail, the plan goes back to the latest c-keyframe before
    # it that has an orientation not yet tried there and plans on from it without the ones tried
    # (at most MAX_BACKTRACKS times a plan). One-orientation skills never go back.
    ways: list[tuple[int, ...] | None] = [None] * n  # orientations keyframe i may use now (None: all)
    tried: list[set] = [set() for _ in range(n)]     # orientations keyframe i was reached with
    snaps: list[tuple] = [()] * n                     # the plan's state before keyframe i
    backtracks = 0
    best: Plan | None = None
    i = 0
    while i < n:
        snaps[i] = (current, hand, t_now, len(time_chunks), len(qpos_chunks), len(hand_events), len(keyframe_times),
                    len(outcomes), cup, None if held is None else held.snapshot())
        kf = kfs[i] if ways[i] is None else kfs[i].replace(orientations=tuple(kfs[i].orientations[m] for m in ways[i]))
        t_kf = time.perf_counter()
        if held is not None:  # a full cup is carried upright until the pour (ckf.held)
            held.limit_tilt(_orientation_matrices(kf), current, planner.config.rot_tol)
        gs = goals_fn(planner, kf, i, seed, home if from_home else current, hand)
        seg = segment_fn(planner, gs, current, i, seed, hand) if gs.goals else None
        if seg is None or seg.path is None:
            if seg is None:
                outcomes.append(KeyframeOutcome(i, False, gs.reason, gs.detail, gs.point, 0,
                                                time.perf_counter() - t_kf))
            else:
                outcomes.append(KeyframeOutcome(i, False, PLANNER_TIMEOUT, seg.why, gs.point, seg.n_goals,
                                                time.perf_counter() - t_kf))
            failed = _finish(scene, list(outcomes), np.concatenate(time_chunks), np.vstack(qpos_chunks),
                             list(hand_events), list(keyframe_times), t_start, start, seed, False)
            if best is None or sum(o.success for o in failed.keyframes) > sum(o.success for o in best.keyframes):
                best = failed
            j = next((j for j in range(i - 1, -1, -1) if len(tried[j]) < len(kfs[j].orientations)), None)
            if j is None or backtracks >= MAX_BACKTRACKS:
                best.planning_time_s = time.perf_counter() - t_start
                return best
            backtracks += 1
            ways[j] = tuple(m for m in range(len(kfs[j].orientations)) if m not in tried[j])
            for later in range(j + 1, n):
                ways[later], tried[later] = None, set()
            current, hand, t_now, nt, nq, nh, nk, no, cup, held_snap = snaps[j]
            if held is not None:
                held.restore(held_snap)
            del time_chunks[nt:], qpos_chunks[nq:], hand_events[nh:], keyframe_times[nk:], outcomes[no:]
            i = j
            continue
        path = seg.path
        if seg.samples is not None:
            samples, seg_t = seg.samples, seg.times_from(t_now)
        else:
            samples = _path_samples(path)
            seg_t = _sample_times(samples, t_now)
        time_chunks.append(seg_t[1:])
        qpos_chunks.append(samples[2][1:])
        t_now = float(seg_t[-1])
        current = path[-1].copy()
        keyframe_times.append(t_now)
        gpos, gquat = seg.end_pose if seg.end_pose is not None else kin.fk(current)
        if held is not None:
            held.reached()
        cup = _held_after(held, cup, kf.hand, hand, gpos, gquat)
        if kf.hand != hand:
            hand_events.append((t_now, kf.hand))
            hand = kf.hand
            t_now += HAND_ACTION_S
            time_chunks.append(np.array([t_now]))
            qpos_chunks.append(current[None, :])
        used = gs.orientation_of(current) if gs.orientations else 0
        used = used if ways[i] is None else ways[i][used]
        tried[i].add(used)
        outcomes.append(KeyframeOutcome(i, True, "", "", [float(x) for x in gpos], seg.n_goals,
                                        time.perf_counter() - t_kf, [float(x) for x in gquat], kf.hand, used))
        i += 1
    times, qpos = np.concatenate(time_chunks), np.vstack(qpos_chunks)
    return _finish(scene, outcomes, times, qpos, hand_events, keyframe_times, t_start, start, seed, True)


def _finish(scene, outcomes, times, qpos, hand_events, keyframe_times, t_start, start, seed, success) -> Plan:
    return Plan(success=success, keyframes=outcomes, times=np.asarray(times, float),
                qpos=np.asarray(qpos, float), hand_events=hand_events,
                planning_time_s=time.perf_counter() - t_start, start_qpos=np.asarray(start, float),
                task=scene.task.name, seed=int(seed), keyframe_times=keyframe_times)


# -- execution ----------------------------------------------------------------------------------
@dataclasses.dataclass
class Execution:
    """A plan replayed in MuJoCo (`execute`): the tool's path (m) and hand state at recorded times (s),
    the final qpos, the largest joint tracking error (rad), the tool position at each keyframe time,
    and how many recorded steps had any contact."""

    times: np.ndarray
    tool_positions: np.ndarray
    hand_states: list[str]
    final_qpos: np.ndarray
    max_tracking_error: float
    keyframe_tool_positions: list[list[float]]
    collisions: int

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict of every field."""
        return {"times": self.times.tolist(), "tool_positions": self.tool_positions.tolist(),
                "hand_states": self.hand_states, "final_qpos": self.final_qpos.tolist(),
                "max_tracking_error": self.max_tracking_error,
                "keyframe_tool_positions": self.keyframe_tool_positions, "collisions": self.collisions}


def execute(plan: Plan, scene: Scene, *, record_every: int = 10, settle_s: float = 0.5,
            step_hook: Any = None) -> Execution:
    """Replay the plan in MuJoCo through the arm's velocity actuators (and the fingers').

    A joint-space tracking controller: ctrl = reference velocity + 5 * position error, clipped
    to the actuator limits. Returns the tool path, the hand state over time, the final qpos.
    `step_hook(t, hand)`, if given, runs before every physics step (after the controls are set):
    a caller may observe or act on the world there (ckf.world has its own loop).
    """
    import mujoco

    m, d = scene.model, scene.data
    kin = scene.kin
    arm_act = [m.actuator(n).id for n in robot.ARM_JOINTS]
    finger_act = [m.actuator(n).id for n in robot.FINGER_JOINTS]
    mujoco.mj_resetData(m, d)
    start = plan.qpos[0] if len(plan.qpos) else scene.home_qpos
    kin.set_qpos(start)
    hand = "open"
    kin.set_hand(hand)
    mujoco.mj_forward(m, d)
    dt = m.opt.timestep
    t_end = plan.duration_s + settle_s
    n_steps = int(math.ceil(t_end / dt))
    events = list(plan.hand_events)
    rec_t, rec_p, rec_h = [], [], []
    kf_pos: list[list[float]] = []
    kf_times = list(plan.keyframe_times)
    max_err = 0.0
    collisions = 0
    lo = m.actuator_ctrlrange[arm_act, 0]
    hi = m.actuator_ctrlrange[arm_act, 1]
    flo = m.actuator_ctrlrange[finger_act, 0]
    fhi = m.actuator_ctrlrange[finger_act, 1]
    for step in range(n_steps):
        t = step * dt
        while events and events[0][0] <= t:
            hand = events.pop(0)[1]
        q_ref = np.array([np.interp(t, plan.times, plan.qpos[:, j]) for j in range(6)])
        q_next = np.array([np.interp(t + dt, plan.times, plan.qpos[:, j]) for j in range(6)])
        q = d.qpos[kin.qpos_adr]
        err = q_ref - q
        max_err = max(max_err, float(np.abs(err).max()))
        d.ctrl[arm_act] = np.clip((q_next - q_ref) / dt + 20.0 * err, lo, hi)
        d.qfrc_applied[kin.dof_adr] = d.qfrc_bias[kin.dof_adr]  # gravity compensation
        target = robot.HAND_QPOS[hand]
        d.ctrl[finger_act] = np.clip(5.0 * (target - d.qpos[kin.finger_adr]), flo, fhi)
        if step_hook is not None:
            step_hook(t, hand)
        mujoco.mj_step(m, d)
        while kf_times and t >= kf_times[0]:
            kf_times.pop(0)
            kf_pos.append([float(x) for x in d.site_xpos[kin.site_id]])
        if step % record_every == 0:
            rec_t.append(t)
            rec_p.append(d.site_xpos[kin.site_id].copy())
            rec_h.append(hand)
            if d.ncon:
                collisions += 1
    return Execution(np.array(rec_t), np.array(rec_p), rec_h, d.qpos[kin.qpos_adr].copy(), max_err, kf_pos,
                     collisions)


def skill_from_natural(task: TaskSpec | str, *, scale: float = 1.0, name: str | None = None) -> Skill:
    """A skill through the task's natural keyframes, boxes = their spread times `scale`."""
    from ckf.skill import Provenance
    from ckf.tasks import get_task

    task = get_task(task)
    kfs = [CKeyframe(center=np.array(k.position), rotation=np.array([1.0, 0, 0, 0]),
                     half_extents=np.maximum(np.array(k.spread) * scale, 1e-4),
                     orientation=np.array(k.orientation), hand=k.hand)
           for k in task.natural_keyframes]
    return Skill(name or f"{task.name}-natural", task.name, tuple(kfs),
                 Provenance(kind="created", source="ckf.planning.skill_from_natural", method=f"scale={scale}"))
