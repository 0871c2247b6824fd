"""The runner's event vocabulary: what a front end can ask for, what it hears back, and the errors.

Every participant or experimenter action is one frozen event; `Runner.handle(event)` applies
it or raises `EventRejected` (nothing logged). Notices tell front ends what changed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

from study.errors import StudyError

PAUSED_MESSAGE = "Teaching is paused: the experimenter resumes it with Resume."


# -- the session's flow (experimenter, surveys) ------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Next:
    """Go on: leave the current phase (teaching: finish the condition)."""


@dataclasses.dataclass(frozen=True)
class Pause:
    """Experimenter: stop the teaching timer (teaching only; `text` is logged). Teaching waits for Resume."""

    text: str = ""


@dataclasses.dataclass(frozen=True)
class Resume:
    """Experimenter: restart the paused teaching timer; `text` goes to the log."""

    text: str = ""


@dataclasses.dataclass(frozen=True)
class Note:
    """Experimenter: a free-text note, logged on /experimenter at the current session time."""

    text: str


@dataclasses.dataclass(frozen=True)
class SurveyAnswer:
    """An answer to one question of the current survey; refused if the survey has no such question
    or the answer does not fit it (study.survey.validate_answer)."""

    question_id: str
    answer: Any


@dataclasses.dataclass(frozen=True)
class RobotState:
    """Where the arm is now (joint positions `qpos`, optional hand 'open'/'closed'): logged on /robot/state
    and driven in the physical world; teaching and practice only."""

    qpos: Sequence[float]
    hand: str | None = None


# -- kinesthetic teaching ----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class KeyframeRecorded:
    """Kinesthetic: one keyframe of the current demonstration (the first one starts a demonstration):
    end-effector position (m, world), orientation (w-x-y-z), hand, and optionally the arm's qpos."""

    position: Sequence[float]
    orientation: Sequence[float]  # w-x-y-z
    hand: str | None = None  # default: the current hand state
    qpos: Sequence[float] | None = None


@dataclasses.dataclass(frozen=True)
class DemonstrationStarted:
    """Kinesthetic: begin a new demonstration (refused while one is in progress)."""
    pass


@dataclasses.dataclass(frozen=True)
class DemonstrationEnded:
    """Kinesthetic: end the demonstration in progress; the skill is learned again from all completed ones."""
    pass


@dataclasses.dataclass(frozen=True)
class DemonstrationDiscarded:
    """Kinesthetic: drop the demonstration in progress (its index is not reused; nothing is learned from it)."""
    pass


@dataclasses.dataclass(frozen=True)
class HandToggled:
    """Kinesthetic: the gripper; editor: the hand of a c-keyframe."""

    hand: str | None = None  # set this state; None toggles
    index: int | None = None  # editor: which c-keyframe (default: selected)


# -- the c-keyframe editor (GUI, K-GUI) --------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class GuiCreate:
    """Editor: add a c-keyframe; every field left None takes the task's default c-keyframe's value.
    Centre (m, world), half-extents (m), box rotation and hand orientation (w-x-y-z quaternions)."""

    center: Sequence[float] | None = None
    half_extents: Sequence[float] | None = None
    rotation: Sequence[float] | None = None
    orientation: Sequence[float] | None = None
    hand: str | None = None
    index: int | None = None  # insert before this index; default append


@dataclasses.dataclass(frozen=True)
class GuiMove:
    """Editor: move a c-keyframe's box to `center` (m, world); `index` defaults to the selected one."""

    center: Sequence[float]
    index: int | None = None


@dataclasses.dataclass(frozen=True)
class GuiRotate:
    """Editor: turn a c-keyframe's box (`rotation`) and/or one of its hand orientations (`orientation`),
    both w-x-y-z quaternions; refused when neither is given."""

    rotation: Sequence[float] | None = None  # the box's rotation
    orientation: Sequence[float] | None = None  # the hand's orientation
    index: int | None = None
    #: which of the c-keyframe's orientations `orientation` sets (default: the selected one)
    orientation_index: int | None = None


@dataclasses.dataclass(frozen=True)
class GuiAddOrientation:
    """Give the c-keyframe another orientation (default: a copy of the selected one, for the
    rings to turn); it becomes the selected orientation."""

    index: int | None = None
    orientation: Sequence[float] | None = None


@dataclasses.dataclass(frozen=True)
class GuiRemoveOrientation:
    """Remove one of the c-keyframe's orientations (default: the selected one); one always stays."""

    index: int | None = None
    orientation_index: int | None = None


@dataclasses.dataclass(frozen=True)
class GuiSelectOrientation:
    """Choose which of the selected c-keyframe's orientations the rings and typed fields edit."""

    orientation_index: int
    index: int | None = None


@dataclasses.dataclass(frozen=True)
class GuiResize:
    """New half-extents; with `center` too when one face was dragged (the opposite face stays put):
    one drag, one edit."""

    half_extents: Sequence[float]
    index: int | None = None
    center: Sequence[float] | None = None


@dataclasses.dataclass(frozen=True)
class GuiDelete:
    """Editor: delete a c-keyframe (default: the selected one); nothing is selected afterwards."""

    index: int | None = None


@dataclasses.dataclass(frozen=True)
class GuiReorder:
    """Editor: move the c-keyframe at `index` to position `to_index` of the skill's order (0-based)."""

    index: int
    to_index: int


@dataclasses.dataclass(frozen=True)
class GuiSelect:
    """Editor: select a c-keyframe by index (None: none); changes no skill (allowed while paused)."""

    index: int | None


@dataclasses.dataclass(frozen=True)
class GuiUndo:
    """Restore the skill as it was before the last skill-changing GUI edit of this condition."""


@dataclasses.dataclass(frozen=True)
class OpenEditor:
    """K-GUI: learn from the demonstrations so far and open the skill in the editor."""


@dataclasses.dataclass(frozen=True)
class PreviewRequest:
    """Plan the current skill in the task's scene and show it (`seed`: the planner's; default one per
    request from the participant id). In K-GUI it first opens the editor."""

    seed: int | None = None


GUI_EVENTS = (GuiCreate, GuiMove, GuiRotate, GuiResize, GuiDelete, GuiReorder, GuiSelect, GuiUndo, GuiAddOrientation,
              GuiRemoveOrientation, GuiSelectOrientation)
KIN_EVENTS = (KeyframeRecorded, DemonstrationStarted, DemonstrationEnded, DemonstrationDiscarded)


# -- what comes back ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Notice:
    """What the runner tells its front ends changed: `kind` (e.g. 'phase', 'skill', 'preview_result',
    'locked') and its data."""

    kind: str
    data: dict = dataclasses.field(default_factory=dict)


class EventRejected(StudyError, ValueError):
    """An event not allowed now (wrong phase or mode, teaching locked, bad values)."""


class SessionExists(StudyError, RuntimeError):
    """The participant already has data; the message offers --resume."""


class SessionInUse(SessionExists):
    """The participant's session is open in another process (its log segment is locked)."""


class NothingToResume(StudyError, RuntimeError):
    """--resume found no session to continue (no log, no start record, already complete, or an
    unreadable recorded protocol); the message says which."""
    pass


def finite(values: Any, what: str, n: int | None = None) -> list[float]:
    """`values` as a list of finite floats, else EventRejected (checked before any state changes)."""
    try:
        out = [float(x) for x in values]
    except (TypeError, ValueError, OverflowError):
        raise EventRejected(f"{what}: expected numbers, got {values!r}") from None
    if n is not None and len(out) != n:
        raise EventRejected(f"{what}: expected {n} numbers, got {len(out)}")
    if not all(math.isfinite(x) for x in out):
        raise EventRejected(f"{what}: contains NaN or infinity: {out}")
    return out
