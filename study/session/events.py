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
    text: str = ""


@dataclasses.dataclass(frozen=True)
class Resume:
    text: str = ""


@dataclasses.dataclass(frozen=True)
class Note:
    text: str


@dataclasses.dataclass(frozen=True)
class SurveyAnswer:
    question_id: str
    answer: Any


@dataclasses.dataclass(frozen=True)
class RobotState:
    qpos: Sequence[float]
    hand: str | None = None


# -- kinesthetic teaching ----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class KeyframeRecorded:
    position: Sequence[float]
    orientation: Sequence[float]  # w-x-y-z
    hand: str | None = None  # default: the current hand state
    qpos: Sequence[float] | None = None


@dataclasses.dataclass(frozen=True)
class DemonstrationStarted:
    pass


@dataclasses.dataclass(frozen=True)
class DemonstrationEnded:
    pass


@dataclasses.dataclass(frozen=True)
class DemonstrationDiscarded:
    pass


@dataclasses.dataclass(frozen=True)
class HandToggled:
    """Kinesthetic: the gripper; editor: the hand of a c-keyframe."""

    hand: str | None = None  # set this state; None toggles
    index: int | None = None  # editor: which c-keyframe (default: selected)


# -- the c-keyframe editor (GUI, K-GUI) --------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class GuiCreate:
    center: Sequence[float] | None = None
    half_extents: Sequence[float] | None = None
    rotation: Sequence[float] | None = None
    orientation: Sequence[float] | None = None
    hand: str | None = None
    index: int | None = None  # insert before this index; default append


@dataclasses.dataclass(frozen=True)
class GuiMove:
    center: Sequence[float]
    index: int | None = None


@dataclasses.dataclass(frozen=True)
class GuiRotate:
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
    index: int | None = None


@dataclasses.dataclass(frozen=True)
class GuiReorder:
    index: int
    to_index: int


@dataclasses.dataclass(frozen=True)
class GuiSelect:
    index: int | None


@dataclasses.dataclass(frozen=True)
class GuiUndo:
    """Restore the skill as it was before the last skill-changing GUI edit of this condition."""


@dataclasses.dataclass(frozen=True)
class OpenEditor:
    """K-GUI: learn from the demonstrations so far and open the skill in the editor."""


@dataclasses.dataclass(frozen=True)
class PreviewRequest:
    seed: int | None = None


GUI_EVENTS = (GuiCreate, GuiMove, GuiRotate, GuiResize, GuiDelete, GuiReorder, GuiSelect, GuiUndo, GuiAddOrientation,
              GuiRemoveOrientation, GuiSelectOrientation)
KIN_EVENTS = (KeyframeRecorded, DemonstrationStarted, DemonstrationEnded, DemonstrationDiscarded)


# -- what comes back ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Notice:
    kind: str
    data: dict = dataclasses.field(default_factory=dict)


class EventRejected(StudyError, ValueError):
    """An event not allowed now (wrong phase or mode, teaching locked, bad values)."""


class SessionExists(StudyError, RuntimeError):
    """The participant already has data; the message offers --resume."""


class SessionInUse(SessionExists):
    """The participant's session is open in another process (its log segment is locked)."""


class NothingToResume(StudyError, RuntimeError):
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
