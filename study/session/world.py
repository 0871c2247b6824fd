"""The teaching phase's physical world: the task's objects moved by the arm the participant guides.

While a practice or teaching phase runs, `LiveWorld` holds the task's physical world (the same
MuJoCo world the preview and the robustness measure execute plans in, `ckf.world`): every
`RobotState` the runner receives drives the arm there and steps the physics up to that moment
of the session clock, and every runner tick steps it on while anything still moves (a released
cup falling, the lid swinging shut). So in kinesthetic teaching the cup is grasped when the
closed fingers take it, carried, tipped and put down, and falls when let go, as the measure will
count it. The objects' poses are logged on `/world/objects` at the robot state's rate while
anything moves: a full snapshot (`"reset"`) when the world starts or is put back (a phase
begins, a new demonstration starts: the experimenter resets the scene, as with a real robot),
then the objects that moved (`"moved"`). The front end draws `poses` (the runner's view).

Stepping follows the session clock, so a simulated teacher (whose clock jumps) gets the same
physics as a person; a long gap is stepped only until the world is at rest (`SETTLE_CAP_S`).
"""

from __future__ import annotations

import sys
from typing import Any, Callable, Protocol

import numpy as np

from study.log.records import WorldObjectsRecord

#: An object is logged as moved when it moved this far (m) or turned this much (rad) since it was
#: last logged: sub-millimetre jitter of a resting body is not motion.
MOVED_M = 5e-4
TURNED_RAD = 5e-3
#: At most this much physics time (s) is stepped for one gap of the session clock: after a long
#: pause (a simulated teacher's thinking time) the world is stepped until it rests, not for minutes.
SETTLE_CAP_S = 3.0
#: The arm's move to a reported pose takes at most this long (s): after a gap (the teacher held
#: still) the arm does not crawl over the whole gap.
MOVE_S = 0.1
#: After the arm was moved or the hand toggled, the world is stepped on at least this long (s):
#: the arm and the fingers take time to get where they were sent (the fingers ~0.7 s to close).
SETTLE_ARM_S = 1.0
#: The world counts as still (no more stepping until the arm moves) after this many steps in a row
#: in which nothing moved enough to be logged, even if MuJoCo's bodies are not quite at rest
#: (the pour cup's balls jitter for seconds at sub-millimetre speeds).
STILL_STEPS = 6
#: A gap is stepped in pieces this long (s), and ends as soon as the world rests.
SETTLE_STEP_S = 0.1
#: Digits kept in the log (0.01 mm, 1e-5 of a quaternion component).
DIGITS = 5


class Physics(Protocol):
    """What the teaching world uses of a physical world (`ckf.world.World`)."""

    def reset(self, qpos=None, hand: str = "open") -> None: ...

    def move_arm(self, qpos, hand: str | None = None, seconds: float = 0.01) -> dict: ...

    def poses(self) -> dict[str, dict]: ...

    def at_rest(self) -> bool: ...


def physics_for(task: str) -> Physics:
    """The task's physical world: its own `ckf.world.World` (not the process's shared one, which
    a preview or an evaluation may be stepping on another thread)."""
    from ckf.world import World

    return World(task)


def _rounded(poses: dict[str, dict]) -> dict[str, dict]:
    return {n: {"pos": [round(float(x), DIGITS) for x in p["pos"]],
                "quat": [round(float(x), DIGITS) for x in p["quat"]]} for n, p in poses.items()}


def _moved(a: dict, b: dict) -> bool:
    if np.linalg.norm(np.subtract(a["pos"], b["pos"])) > MOVED_M:
        return True
    d = abs(float(np.dot(a["quat"], b["quat"])))
    return 2.0 * np.arccos(min(1.0, d)) > TURNED_RAD


class LiveWorld:
    """The physical world of the phase being taught (None outside practice and teaching)."""

    def __init__(self, log: Callable[[WorldObjectsRecord], Any], factory: Callable[[str], Physics] = physics_for,
                 enabled: bool = True):
        """`log(record)` writes a /world/objects record (the runner's); `factory(task)` builds a world;
        `enabled` False: no world (nothing moves, nothing is logged)."""
        self._log, self._factory, self.enabled = log, factory, enabled
        self.physics: Physics | None = None
        self.task: str | None = None
        self.ctx: dict = {}
        self.t: float | None = None
        self.poses: dict[str, dict] = {}  # as last logged (what the page draws)
        self.version = 0  # changes whenever `poses` does
        self.moving = False
        self.error: str | None = None
        self._arm: tuple[list[float], str] | None = None
        self._still = 0  # steps in a row in which nothing moved enough to be logged
        self._arm_until = -1.0  # session time until which the arm and fingers may still be moving
        self._cache: dict[str, Physics] = {}

    def start(self, task: str, ctx: dict, t: float) -> None:
        """A practice or teaching phase begins: the task's world, objects where the task starts them."""
        self.stop()
        self.task, self.ctx = task, dict(ctx)
        if not self.enabled:
            return
        try:
            if task not in self._cache:
                self._cache[task] = self._factory(task)
            self.physics = self._cache[task]
        except Exception as e:  # no physics for this task: the session goes on without moving objects
            self.physics, self.error = None, f"{type(e).__name__}: {e}"
            print(f"warning: no physical world for task {task!r} ({self.error}); its objects will not move",
                  file=sys.stderr)
            return
        self.reset(t)

    def stop(self) -> None:
        """The phase ended: no world until the next start; the objects' poses are forgotten."""
        self.physics, self.task, self.t, self._arm = None, None, None, None
        self.poses, self.moving = {}, False
        self.version += 1

    def reset(self, t: float) -> None:
        """Objects back where the task starts them (logged in full); the arm stays where it is."""
        if self.physics is None:
            return
        q, hand = self._arm if self._arm is not None else (None, "open")
        self.physics.reset(q, hand)
        self.t = t
        self.poses = _rounded(self.physics.poses())
        self.version += 1
        self.moving = False
        self._log(WorldObjectsRecord.of(event="reset", **self.ctx, objects=self.poses))

    def drive(self, qpos, hand: str | None, t: float) -> None:
        """The arm is at `qpos` with the hand `hand` at session time `t`: the physics moves the arm
        there (over the time since the last step, at most `MOVE_S`), pushing or carrying what it
        meets; before that, objects still moving go on with the arm where it was."""
        if self.physics is None:
            return
        before = self._arm
        self._arm = ([float(x) for x in qpos], hand or (before[1] if before else "open"))
        self._step_to(t, before)
        self._arm_until = t + SETTLE_ARM_S
        self.moving = True  # the arm and fingers are on their way: step on at the next ticks

    def set_hand(self, hand: str, t: float) -> None:
        """The hand opened or closed (the arm where it is)."""
        if self.physics is not None and self._arm is not None:
            self.drive(self._arm[0], hand, t)

    def advance(self, t: float) -> None:
        """A runner tick: step the world on while anything moves."""
        if self.physics is not None and self.moving:
            self._step_to(t, self._arm)

    def _settle(self, arm: tuple[list[float], str], t_end: float, most: float) -> None:
        """Step with the arm held at `arm` until everything rests and the arm and fingers have had
        their time (`SETTLE_ARM_S`), at most `most` seconds of physics ending at `t_end`."""
        p, done = self.physics, 0.0
        while done < most:
            step = min(SETTLE_STEP_S, most - done)
            p.move_arm(arm[0], arm[1], step)
            done += step
            if t_end - most + done >= self._arm_until and (p.at_rest() or self._quiet()):
                return

    def _quiet(self) -> bool:
        """Nothing moved enough to be logged since the last look (a ball jittering in the cup)."""
        now = _rounded(self.physics.poses())
        return not any(n not in self.poses or _moved(q, self.poses[n]) for n, q in now.items())

    def _step_to(self, t: float, before: tuple[list[float], str] | None) -> None:
        p = self.physics
        dt = t - (self.t if self.t is not None else t)
        self.t = max(t, self.t if self.t is not None else t)
        if dt <= 0.0 or self._arm is None:
            return
        move = min(dt, MOVE_S)
        if self.moving and before is not None and dt > move:  # the gap: until the world is at rest
            self._settle(before, t - move, min(dt - move, SETTLE_CAP_S))
        p.move_arm(self._arm[0], self._arm[1], move)
        changed = {n: q for n, q in _rounded(p.poses()).items()
                   if n not in self.poses or _moved(q, self.poses[n])}
        if changed:
            self.poses = {**self.poses, **changed}
            self.version += 1
            self._log(WorldObjectsRecord.of(event="moved", **self.ctx, objects=changed))
        self._still = 0 if changed else self._still + 1
        self.moving = t < self._arm_until or (self._still < STILL_STEPS and not p.at_rest())
