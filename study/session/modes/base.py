"""What a teaching mode is: the events it takes, what the editor starts with, what finishing does.

A mode is one object (`TeachingMode`); the runner asks it instead of comparing mode names, and
the view publishes what it says (`capabilities`) so that front ends, simulated teachers and
fixtures draw and act on capabilities (`can_demonstrate`, `editing`, ...), not on names.
The modes themselves are the modules beside this one, registered by name in `modes/__init__`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Protocol

from ckf.skill import Skill
from study.session.events import GUI_EVENTS, KIN_EVENTS, EventRejected, HandToggled, OpenEditor
from study.session.teaching.editor import Editor


class TeachingState(Protocol):
    """The part of `teaching.state.Teaching` a mode reads (the state itself imports the modes)."""

    editor: Editor | None
    pre_edit: Skill | None

    @property
    def editor_open(self) -> bool: ...


@dataclasses.dataclass(frozen=True)
class Finishing:
    """What a mode may ask of the runner when teaching ends or a preview needs the editor."""

    learn: Callable[[], None]  # learn the skill again from the completed demonstrations
    open_editor: Callable[[], None]  # open the editor on the learned skill (the "pre_edit" snapshot)


class TeachingMode:
    """One way of teaching. Subclasses set the class flags and override what differs.

    - `demonstrates`: the participant gives kinesthetic demonstrations (the skill is learned);
    - `edits`: the participant edits c-keyframes in the GUI editor;
    - `editor_at_start`: the editor is open on the empty skill from the start;
    - `opens_editor`: the editor opens on the learned skill when the participant asks (OpenEditor),
      at the first edit or preview, or when teaching ends; demonstrations are over then, and the
      first edit marks the learned skill as edited (`Skill.edited`: its provenance says so).
    """

    name: str = ""
    label: str = ""  # as the participant's messages say it ("GUI teaching has no demonstrations")
    demonstrates: bool = False
    edits: bool = False
    editor_at_start: bool = False
    opens_editor: bool = False
    #: words a simulated participant may write about this mode in the final comments (study.simulated)
    simulated_comments: tuple[str, ...] = ()

    def start_editor(self, skill: Skill) -> Editor | None:
        """The editor a phase starts with, on its empty `skill` (None: no editor yet)."""
        return Editor(skill) if self.editor_at_start else None

    # -- the events it takes ----------------------------------------------------------------------
    def check(self, event: Any, t: TeachingState) -> None:
        """Refuse (EventRejected, nothing logged) a teaching event this mode does not take now."""
        kind = type(event)
        if kind in KIN_EVENTS or (kind is HandToggled and not t.editor_open):
            self._check_demonstration(t)
        elif kind in GUI_EVENTS or kind is HandToggled:
            if not self.edits:
                raise EventRejected(f"{self.label} teaching has no editor")
        elif kind is OpenEditor:
            if not self.opens_editor:
                raise EventRejected(f"OpenEditor is for a mode whose editor opens on the learned skill "
                                    f"(K-GUI), not {self.label} teaching")
            if t.editor_open:
                raise EventRejected("the editor is already open")

    def _check_demonstration(self, t: TeachingState) -> None:
        if not self.demonstrates:
            raise EventRejected(f"{self.label} teaching has no demonstrations")
        if t.editor_open:
            raise EventRejected(f"the {self.label} editor is open: demonstrations are over")

    # -- what it asks of the runner ---------------------------------------------------------------
    def before_preview(self, t: TeachingState, runner: Finishing) -> None:
        """A preview shows the skill in the editor: a mode that opens it on demand opens it now."""
        if self.opens_editor and not t.editor_open:
            runner.open_editor()

    def finish(self, t: TeachingState, runner: Finishing) -> None:
        """Teaching ends (after the demonstration in progress is ended): make the final skill."""
        if self.opens_editor:
            if not t.editor_open:
                runner.open_editor()
        elif self.demonstrates:
            runner.learn()

    # -- what the view publishes ------------------------------------------------------------------
    def capabilities(self, t: TeachingState | None) -> dict[str, bool]:
        """The view's capability keys: what this mode offers (`demonstrates`, `edits`) and, while
        practising or teaching (`t`), what the participant can do now (`can_demonstrate`,
        `editing`: the editor is open, `can_open_editor`)."""
        return {"demonstrates": self.demonstrates, "edits": self.edits,
                "can_demonstrate": t is not None and self.demonstrates and not t.editor_open,
                "editing": t is not None and t.editor_open,
                "can_open_editor": t is not None and self.opens_editor and not t.editor_open}


#: the capability keys of a step without a condition (introduction, the surveys before and after)
NO_CAPABILITIES = {"demonstrates": False, "edits": False, "can_demonstrate": False, "editing": False,
                   "can_open_editor": False}
