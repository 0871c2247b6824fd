"""The c-keyframe editor (GUI, K-GUI) as a pure state machine.

`apply(state, event, default=..., kgui=...)` returns an `Edit`: the new `Editor` state and the
/teach/gui record to log, or raises EventRejected and changes nothing. Every skill-changing edit
(create, move, rotate, resize, delete, reorder, hand, add or remove an orientation) pushes the
skill it replaced onto the undo history; `GuiUndo` pops it. Selecting (a c-keyframe, or which of
its orientations the rings edit) changes no skill and is not undone.
"""

from __future__ import annotations

import dataclasses
import operator
from typing import Any, Callable

from ckf.skill import CKeyframe, Skill
from study.session.events import (EventRejected, GuiAddOrientation, GuiCreate, GuiDelete, GuiMove,
                                  GuiRemoveOrientation, GuiReorder, GuiResize, GuiRotate, GuiSelect,
                                  GuiSelectOrientation, GuiUndo, HandToggled)


DEFAULT_HALF_EXTENT = 0.025  # the GUI's new c-keyframe: a 5 cm cube
DOWN = (0.0, 1.0, 0.0, 0.0)  # hand pointing down (ckf.tasks.DOWN)


def default_keyframe(task: str | None) -> CKeyframe:
    """The GUI's new c-keyframe: a 5 cm cube at the task area's centre (in front of the robot), hand
    pointing down."""
    center, orientation = (0.45, 0.0, 0.1), DOWN
    try:
        from ckf import tasks as ckf_tasks
        center = tuple(ckf_tasks.get_task(task).area_center)
        orientation = tuple(getattr(ckf_tasks, "DOWN", DOWN))
    except Exception:  # an unknown task (protocol check refuses those) keeps the fallback
        pass
    return CKeyframe(center, (1.0, 0.0, 0.0, 0.0), (DEFAULT_HALF_EXTENT,) * 3, orientation, "open")


@dataclasses.dataclass(frozen=True)
class Editor:
    """The editor's state: the skill being edited, the selected c-keyframe and orientation, whether it was
    edited, and the undo history of (skill, edited) before each skill-changing edit."""

    skill: Skill
    selected: int | None = None
    edited: bool = False  # the skill was changed in the editor (K-GUI: no longer the learned one)
    undo: tuple[tuple[Skill, bool], ...] = ()  # (skill, edited) before each skill-changing edit
    #: which orientation of the selected c-keyframe the rings and typed fields edit (issue 27)
    orientation: int = 0

    @property
    def can_undo(self) -> bool:
        """There is a skill-changing edit to undo."""
        return bool(self.undo)


@dataclasses.dataclass(frozen=True)
class Edit:
    """What an editor event did: the new state and its /teach/gui record."""

    state: Editor
    event: str  # the record's event: "created", "moved", ..., "selected", "undo"
    index: int | None
    keyframe: CKeyframe | None  # the c-keyframe after the change (None: deleted, none selected, undo)
    to_index: int | None = None
    skill_changed: bool = True  # log a /skill "edit" snapshot
    orientation_index: int | None = None  # orientation_added / _removed / _selected, rotated: which one

    def record(self) -> dict:
        """The /teach/gui message of this edit: event, index, the c-keyframe after it (and to_index,
        orientation_index, the restored skill for an undo)."""
        rec: dict[str, Any] = {"event": self.event, "index": self.index,
                               "keyframe": self.keyframe.to_dict() if self.keyframe is not None else None}
        if self.to_index is not None:
            rec["to_index"] = self.to_index
        if self.orientation_index is not None:
            rec["orientation_index"] = self.orientation_index
        if self.event == "undo":
            rec["skill"] = self.state.skill.to_dict()
        return rec


def _int(i: Any) -> int | None:
    """An index as an int (numpy ints too), or None if it is not one."""
    if isinstance(i, bool):
        return None
    try:
        return operator.index(i)
    except TypeError:
        return None


def _index(s: Editor, i: Any) -> int:
    n = len(s.skill.keyframes)
    i = s.selected if i is None else i
    j = _int(i)
    if j is None or not 0 <= j < n:
        raise EventRejected(f"no c-keyframe {i!r} (there are {n}; select one first)")
    return j


def _changed(s: Editor, kfs: list[CKeyframe], kgui: bool, **state: Any) -> Editor:
    """The state after a skill-changing edit; K-GUI's first edit records the skill as edited."""
    skill = s.skill.edited(kfs, source="gui") if kgui and not s.edited else s.skill.replace(keyframes=tuple(kfs))
    return dataclasses.replace(s, skill=skill, edited=True, undo=s.undo + ((s.skill, s.edited),), **state)


def _select(s: Editor, ev: GuiSelect, default: CKeyframe, kgui: bool) -> Edit:
    i = _index(s, ev.index) if ev.index is not None else None
    kf = s.skill.keyframes[i] if i is not None else None
    return Edit(dataclasses.replace(s, selected=i, orientation=0), "selected", i, kf, skill_changed=False)


def _create(s: Editor, ev: GuiCreate, default: CKeyframe, kgui: bool) -> Edit:
    kf = CKeyframe(ev.center if ev.center is not None else default.center,
                   ev.rotation if ev.rotation is not None else default.rotation,
                   ev.half_extents if ev.half_extents is not None else default.half_extents,
                   ev.orientation if ev.orientation is not None else default.orientation,
                   ev.hand or default.hand)
    kfs = list(s.skill.keyframes)
    at = _int(ev.index)
    if ev.index is not None and at is None:
        raise EventRejected(f"GuiCreate index: expected a whole number, got {ev.index!r}")
    i = len(kfs) if at is None else max(0, min(at, len(kfs)))
    kfs.insert(i, kf)
    return Edit(_changed(s, kfs, kgui, selected=i, orientation=0), "created", i, kf)


def _replace_one(s: Editor, index: int | None, kgui: bool, event: str, **change: Any) -> Edit:
    i = _index(s, index)
    kfs = list(s.skill.keyframes)
    kfs[i] = kfs[i].replace(**change)
    return Edit(_changed(s, kfs, kgui), event, i, kfs[i])


def _move(s: Editor, ev: GuiMove, default: CKeyframe, kgui: bool) -> Edit:
    return _replace_one(s, ev.index, kgui, "moved", center=ev.center)


def _orientation_index(s: Editor, i: int, given: Any) -> int:
    """Which orientation of c-keyframe i an event means: the one given, else the selected one (of
    the selected c-keyframe; the first of another)."""
    n = s.skill.keyframes[i].n_orientations
    m = _int(given) if given is not None else (s.orientation if i == s.selected else 0)
    if m is None or not 0 <= m < n:
        raise EventRejected(f"no orientation {given!r} of c-keyframe {i + 1} (it has {n})")
    return m


def _rotate(s: Editor, ev: GuiRotate, default: CKeyframe, kgui: bool) -> Edit:
    i = _index(s, ev.index)
    if ev.rotation is None and ev.orientation is None:
        raise EventRejected("GuiRotate needs a rotation or an orientation")
    kfs = list(s.skill.keyframes)
    kf = kfs[i]
    m = None
    if ev.rotation is not None:
        kf = kf.replace(rotation=ev.rotation)
    if ev.orientation is not None:
        m = _orientation_index(s, i, ev.orientation_index)
        kf = kf.with_orientation(m, ev.orientation)
    kfs[i] = kf
    several = kf.n_orientations > 1
    return Edit(_changed(s, kfs, kgui), "rotated", i, kf, orientation_index=m if several else None)


def _add_orientation(s: Editor, ev: GuiAddOrientation, default: CKeyframe, kgui: bool) -> Edit:
    i = _index(s, ev.index)
    kfs = list(s.skill.keyframes)
    q = ev.orientation if ev.orientation is not None else kfs[i].orientations[_orientation_index(s, i, None)]
    kfs[i] = kfs[i].orientation_added(q)
    m = kfs[i].n_orientations - 1
    return Edit(_changed(s, kfs, kgui, selected=i, orientation=m), "orientation_added", i, kfs[i], orientation_index=m)


def _remove_orientation(s: Editor, ev: GuiRemoveOrientation, default: CKeyframe, kgui: bool) -> Edit:
    i = _index(s, ev.index)
    m = _orientation_index(s, i, ev.orientation_index)
    kfs = list(s.skill.keyframes)
    if kfs[i].n_orientations < 2:
        raise EventRejected(f"c-keyframe {i + 1} has one orientation: a c-keyframe keeps at least one")
    kfs[i] = kfs[i].orientation_removed(m)
    return Edit(_changed(s, kfs, kgui, selected=i, orientation=min(m, kfs[i].n_orientations - 1)),
                "orientation_removed", i, kfs[i], orientation_index=m)


def _select_orientation(s: Editor, ev: GuiSelectOrientation, default: CKeyframe, kgui: bool) -> Edit:
    i = _index(s, ev.index)
    m = _orientation_index(s, i, ev.orientation_index)
    return Edit(dataclasses.replace(s, selected=i, orientation=m), "orientation_selected", i, s.skill.keyframes[i],
                skill_changed=False, orientation_index=m)


def _resize(s: Editor, ev: GuiResize, default: CKeyframe, kgui: bool) -> Edit:
    change = {"half_extents": ev.half_extents}
    if ev.center is not None:  # a face drag: the box grows on one side only
        change["center"] = ev.center
    return _replace_one(s, ev.index, kgui, "resized", **change)


def _hand(s: Editor, ev: HandToggled, default: CKeyframe, kgui: bool) -> Edit:
    i = _index(s, ev.index)
    hand = ev.hand or ("closed" if s.skill.keyframes[i].hand == "open" else "open")
    return _replace_one(s, i, kgui, "hand_toggled", hand=hand)


def _delete(s: Editor, ev: GuiDelete, default: CKeyframe, kgui: bool) -> Edit:
    i = _index(s, ev.index)
    kfs = list(s.skill.keyframes)
    del kfs[i]
    return Edit(_changed(s, kfs, kgui, selected=None), "deleted", i, None)


def _reorder(s: Editor, ev: GuiReorder, default: CKeyframe, kgui: bool) -> Edit:
    i = _index(s, ev.index)
    kfs = list(s.skill.keyframes)
    j = _int(ev.to_index)
    if j is None or not 0 <= j < len(kfs):
        raise EventRejected(f"cannot move c-keyframe to position {ev.to_index!r} (there are {len(kfs)})")
    kfs.insert(j, kfs.pop(i))
    return Edit(_changed(s, kfs, kgui, selected=j), "reordered", i, kfs[j], to_index=j)


def _undo(s: Editor, ev: GuiUndo, default: CKeyframe, kgui: bool) -> Edit:
    if not s.undo:
        raise EventRejected("nothing to undo: no GUI edit of this skill yet")
    (skill, edited), rest = s.undo[-1], s.undo[:-1]
    selected = s.selected if s.selected is not None and s.selected < len(skill.keyframes) else None
    orientation = s.orientation if selected is not None and s.orientation < skill.keyframes[selected].n_orientations \
        else 0
    return Edit(Editor(skill, selected, edited, rest, orientation), "undo", None, None)


#: The rule for each event type.
RULES: dict[type, Callable[[Editor, Any, CKeyframe, bool], Edit]] = {
    GuiSelect: _select, GuiCreate: _create, GuiMove: _move, GuiRotate: _rotate, GuiResize: _resize,
    GuiDelete: _delete, GuiReorder: _reorder, HandToggled: _hand, GuiUndo: _undo,
    GuiAddOrientation: _add_orientation, GuiRemoveOrientation: _remove_orientation,
    GuiSelectOrientation: _select_orientation,
}


def apply(state: Editor, event: Any, *, default: CKeyframe, kgui: bool) -> Edit:
    """Apply one editor event (a Gui* event or HandToggled) to `state`: the Edit, or EventRejected with
    nothing changed (an unknown event, no such c-keyframe, invalid values). `default`: a new c-keyframe's
    fields; `kgui`: the first edit marks a learned skill as edited."""
    rule = RULES.get(type(event))
    if rule is None:
        raise EventRejected(f"unknown GUI event {event!r}")
    try:
        return rule(state, event, default, kgui)
    except EventRejected:
        raise
    except (ValueError, TypeError) as e:  # SkillFormatError from CKeyframe validation, bad numbers
        raise EventRejected(str(e)) from None


def restored(state: Editor, skill: Skill, reason: str, undo: bool) -> Editor:
    """The editor after a logged /skill snapshot, for resume: an "edit" pushes the history (an
    undo pops it); a snapshot equal to the current skill (a resume re-logs its own) is no edit."""
    if reason != "edit":
        return dataclasses.replace(state, skill=skill)
    if undo and state.undo:
        return Editor(skill, None, state.undo[-1][1], state.undo[:-1])
    if skill.content_hash() == state.skill.content_hash():
        return dataclasses.replace(state, skill=skill)
    return Editor(skill, None, True, state.undo + ((state.skill, state.edited),))
