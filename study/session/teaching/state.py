"""What is being taught in one practice or teaching phase: the demonstrations, the editor, the skill.

What the editor starts with and when it opens is the mode's (study.session.modes): K keeps
demonstrations and the skill learned from them; G starts with the editor open on an empty skill;
K-GUI takes demonstrations until the editor opens on the learned skill (`pre_edit`). `skill` is
the skill as it is now, whatever the mode.
"""

from __future__ import annotations

import dataclasses

from ckf.skill import Provenance, Skill
from study.session import modes
from study.session.steps import Step
from study.session.teaching.editor import Editor
from study.session.teaching.kinesthetic import Demonstrations


@dataclasses.dataclass
class Teaching:
    """What is being taught in one practice or teaching phase (see the module docstring)."""

    mode: str  # a registered mode's name (study.session.modes): the protocol's Condition.mode
    learned: Skill  # the skill before the editor (empty, or learned from the demonstrations)
    demos: Demonstrations = dataclasses.field(default_factory=Demonstrations)
    editor: Editor | None = None  # None until the editor is open (G: from the start)
    pre_edit: Skill | None = None  # K-GUI: the learned skill as the editor opened

    @property
    def skill(self) -> Skill:
        """The skill as it is now: the editor's when it is open, else the learned one."""
        return self.editor.skill if self.editor is not None else self.learned

    @property
    def teaching_mode(self) -> modes.TeachingMode:
        """The mode object: what this phase takes and does (study.session.modes)."""
        return modes.get(self.mode)

    @property
    def editor_open(self) -> bool:
        """The editor is open (GUI from the start, K-GUI once the participant opens it)."""
        return self.editor is not None


def new_teaching(participant: str, step: Step, mode: str) -> Teaching:
    """The empty start of a phase: a skill named <participant>_<position>_<condition>_<task>, and
    the editor the mode starts with (GUI: open on it)."""
    name = f"{participant}_{step.position}_{step.condition}_{step.task}"
    skill = Skill(name, step.task, (), Provenance(kind="created", source=mode, created=Provenance.now()))
    return Teaching(mode=mode, learned=skill, editor=modes.get(mode).start_editor(skill))
