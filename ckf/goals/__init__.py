"""Goals as objects (issue 21): one module per goal kind, one protocol (`Goal`).

A task's goal (`ckf.tasks.TaskSpec.goal`: PlaceGoal, PourGoal, LidGoal - plain data) is given
its behaviour by the goal module of its `kind`:

- the physics model it needs (`add_physics`: the cup as a free body with its grasp weld, the
  pour's contents and hollow bowl, the lid's hinge), added to the scene's MjSpec by
  `ckf.world.World`;
- the success rule, judged on the executed world over the whole motion (`observe` every
  control tick, `judge` at the end, when the world is at rest) with the words of each failure;
- the regions obstacles must keep clear (`keep_clear()`: the cup where it stands, the pour's
  column over the bowl; `in_the_way(point)`: a keyframe there gets no blocker, as the lid's
  closing sweep): a test environment's obstacle there would make the task impossible, or not
  the task, for every skill;
- while it is carried, how far a held object with contents may tilt (`carry_tilt_deg`, ckf.held);
- the fast kinematic check (`kinematic_checker`: the class, in the goal's own module, that follows the
  goal through tool poses), used where speed matters (live feedback, `--measure kinematic`).

A new task kind (a drawer to open) is one new module here registered with `register`, plus
its data in `ckf.tasks`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from ckf.world import Outcome, World

from ckf.tasks import TaskSpec


@dataclasses.dataclass(frozen=True)
class Clear:
    """A region no obstacle may enter (`Goal.keep_clear`): the upright cylinder of `radius`
    around (x, y), from z_lo to z_hi (world, m)."""

    x: float
    y: float
    radius: float
    z_lo: float
    z_hi: float

    def contains(self, point) -> bool:
        """Whether a point lies in the region."""
        return (math.hypot(point[0] - self.x, point[1] - self.y) <= self.radius
                and self.z_lo <= point[2] <= self.z_hi)

    def meets_box(self, center, half) -> bool:
        """Whether an axis-aligned box (centre, half-extents) reaches into the region."""
        dx = max(abs(center[0] - self.x) - half[0], 0.0)
        dy = max(abs(center[1] - self.y) - half[1], 0.0)
        return (math.hypot(dx, dy) < self.radius and center[2] - half[2] < self.z_hi
                and center[2] + half[2] > self.z_lo)


class Goal:
    """The protocol every goal module implements (the base does nothing and judges nothing).

    A World makes one Goal instance for itself (`goal_for`), so an instance may keep what it
    observes during one execution; `reset` and `begin` clear it."""

    kind = ""
    #: set by ckf.world.execute before each tick: the c-keyframe (0-based) the arm is moving to
    keyframe: int | None = None

    def __init__(self, task: TaskSpec):
        self.task = task
        self.spec = task.goal

    # -- the physics model ----------------------------------------------------------------------
    def add_physics(self, spec, task: TaskSpec) -> None:
        """Make the goal's objects physical in the scene's MjSpec (before it is compiled)."""

    def object_sites(self, task: TaskSpec) -> list[str]:
        """Names of the objects World.poses() reports (a site '<name>_center' each)."""
        return []

    def initial_state(self, world: "World") -> Any:
        """qpos of the world at rest before anything moves (None: the model's own)."""
        return None

    # -- following one execution ----------------------------------------------------------------
    def reset(self, world: "World") -> None:
        """The world was reset (World.reset): forget what was observed."""

    def begin(self, world: "World", plan) -> None:
        """An execution of `plan` starts."""

    def observe(self, world: "World") -> None:
        """After every control tick of an execution."""

    def on_grasp(self, world: "World") -> None:
        """The weld took hold of the object."""

    def on_slip(self, world: "World") -> None:
        """The held object was forced out of the hand."""

    def judge(self, world: "World", plan, settled: bool) -> "Outcome":
        """The verdict on one execution of `plan` (`settled`: the world came to rest): an Outcome, its
        reason in words. Every goal module implements it."""
        raise NotImplementedError

    # -- the protocol's parameters ---------------------------------------------------------------
    #: the goal parameters (GOAL_PARAMS) this kind reads; others are ignored
    params: tuple[str, ...] = ()

    def configure(self, params: dict | None) -> None:
        """Set the protocol's goal parameters (`[analysis]`, e.g. {"pour_fraction": 0.8}); a
        parameter not given takes the task data's value. Called before each execution."""

    # -- planning, environments and the kinematic check -------------------------------------------
    #: a held object with contents is carried within this tilt (deg) of upright until the
    #: c-keyframe that tips it further (the pour; ckf.held); None: no contents to keep in
    carry_tilt_deg: float | None = None

    def keep_clear(self) -> tuple[Clear, ...]:
        """The regions no obstacle of a test environment may enter: an obstacle there would
        make the task impossible, or not the task, for every skill (ckf.environment_generator)."""
        return ()

    def in_the_way(self, point) -> bool:
        """Whether an obstacle at `point` would stand where the goal must move (a keyframe there
        gets no blocker): inside a `keep_clear` region."""
        return any(r.contains(point) for r in self.keep_clear())

    @property
    def kinematic_checker(self):
        """The checker class of this goal kind (the fast kinematic measure, driven by
        ckf.task_check): defined and registered by the goal's own module."""
        from ckf import task_check

        return task_check.checker_class(self.kind)


GOALS: dict[str, type[Goal]] = {}

#: The goal parameters a protocol may set in `[analysis]` (study.analysis_plan), each with the
#: range it must lie in and what it means.
GOAL_PARAMS: dict[str, tuple[float, float, str]] = {
    "pour_fraction": (0.0, 1.0, "the fraction of the cup's contents that must end in the bowl (pour)"),
}


def check_params(params: dict | None) -> dict:
    """`params` validated: known names, numbers in range; ValueError naming the field and the fix."""
    out = {}
    for k, v in (params or {}).items():
        if k not in GOAL_PARAMS:
            raise ValueError(f"unknown goal parameter {k!r}. Fix: use one of {', '.join(GOAL_PARAMS)}")
        lo, hi, what = GOAL_PARAMS[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo < float(v) <= hi:
            raise ValueError(f"{k} ({what}) must be a number above {lo:g} and at most {hi:g}, got {v!r}")
        out[k] = float(v)
    return out


def register(kind: str, cls: type[Goal]) -> None:
    """Add a goal module's class for goals of `kind`."""
    cls.kind = kind
    GOALS[kind] = cls


def goal_for(task: TaskSpec | str) -> Goal:
    """A fresh Goal instance for the task's goal."""
    from ckf.tasks import get_task

    task = get_task(task)
    if task.goal is None:
        raise ValueError(f"task {task.name!r} has no goal")
    _load()
    try:
        cls = GOALS[task.goal.kind]
    except KeyError:
        raise ValueError(f"task {task.name!r}: no goal module for goal kind {task.goal.kind!r} "
                         f"(known: {', '.join(sorted(GOALS))})") from None
    return cls(task)


def _load() -> None:
    # always the import (Python's import lock makes another thread wait until the modules have
    # registered): testing `if not GOALS` let a second thread through while the first had
    # registered only the lid (the page and the preview build worlds on two threads at once)
    from ckf.goals import lid, lid_check, place, pour  # noqa: F401  (they register themselves)
