"""Resume: where an interrupted session stands, from its log (the log is the checkpoint).

`read_resume_point(folder, participant)` reads the session once as a `SessionHistory` (every
segment, a truncated last one salvaged; study.log.history is the one reading of the log) and
returns a `ResumePoint`: the protocol and assignment the session recorded, the first step without
an exit, and that step's state: in teaching the completed demonstrations, the last skill
snapshot, the editor's undo history, the teaching time spent (last tick plus activity after it),
the warning and the pause; in a survey the answers already given.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ckf.skill import Skill
from study.counterbalance import Assignment
from study.log import SessionHistory, segment_paths
from study.log.history import PhaseRun, SkillSnapshot
from study.protocol import Protocol
from study.recorded import recorded_design
from study.session.events import NothingToResume
from study.session.steps import Step, build_steps, mode_of, questions_for
from study.session.teaching import editor as E
from study.session.teaching.kinesthetic import Demonstrations
from study.session.teaching.state import Teaching, new_teaching


@dataclasses.dataclass
class ResumePoint:
    """Where an interrupted session continues, as its log says: the recorded protocol and assignment,
    the steps and the one to resume, the last session and wall times, the teaching state, timer and
    survey answers to restore, and what salvage found."""

    protocol: Protocol
    assignment: Assignment
    simulated: dict | None
    steps: list[Step]
    step_index: int
    last_t_mono: float
    last_t_wall: float
    salvaged: bool
    log_report: str
    preview_count: int = 0
    teaching: Teaching | None = None  # the interrupted teaching phase's state (no demonstration in progress)
    elapsed_s: float = 0.0
    warned: bool = False
    paused: bool = False
    answers: dict = dataclasses.field(default_factory=dict)
    restored: dict = dataclasses.field(default_factory=dict)  # what was restored, for the "interrupted" record

    @property
    def step(self) -> Step:
        """The step the resumed session continues at."""
        return self.steps[self.step_index]


def read_resume_point(folder: Path, participant: str) -> ResumePoint:
    """The ResumePoint of `participant`'s session in `folder`; NothingToResume (with the fix) when
    there is no log, no start record, the session is complete, or its recorded protocol is unreadable."""
    if not segment_paths(folder):
        raise NothingToResume(f"participant {participant} has no session log in {folder}; "
                              "start it without --resume")
    h = SessionHistory.read(folder)
    design = recorded_design(h)
    if h.design_record is None or design.assignment is None:
        raise NothingToResume(f"{folder}: the log has no session start record (the session was "
                              "interrupted before its first record was saved), so there is nothing to "
                              f"resume. Fix: move the folder aside (e.g. to {folder.name}.unusable) and "
                              f"start the participant again without --resume. ({h.report()})")
    if h.done:
        raise NothingToResume(f"participant {participant}'s session is already complete")
    if design.protocol is None:
        raise NothingToResume(f"{folder}: the protocol recorded in the log cannot be read ({design.protocol_error}); "
                              "the session cannot be resumed with it. Fix: keep the folder as it is (its data "
                              "is intact) and start the participant under a new id.")
    protocol, assignment = design.protocol, design.assignment
    steps = build_steps(protocol, assignment)
    exited = h.exited
    index = next(i for i, s in enumerate(steps) if (s.phase, s.position) not in exited)
    simulated = h.simulated if isinstance(h.simulated, dict) else None
    point = ResumePoint(protocol, assignment, simulated, steps, index, h.t_last or 0.0, h.last_t_wall or 0.0,
                        h.salvaged, h.report(), preview_count=_preview_count(h))
    step = point.step
    if step.phase == "teaching":
        c = h.condition(step.position)
        run = c.teaching if c is not None else PhaseRun("teaching", step.position, step.condition, step.task)
        _restore_teaching(point, participant, run)
    elif step.phase in ("before_survey", "survey", "final_survey"):
        qids = {q.id for _, q in questions_for(protocol, step)}
        given = h.survey_answers(step.phase, step.position).by_question
        point.answers = {q: a for q, a in given.items() if q in qids}
        point.restored["answers_kept"] = sorted(point.answers)
    return point


def _preview_count(h: SessionHistory) -> int:
    """Previews requested so far, so request ids (and default seeds) continue after a resume."""
    ids = [p.request_id for c in h.conditions for run in (c.practice, *c.practice.earlier_attempts, c.teaching)
           for p in (*run.previews, *run.preview_results) if isinstance(p.request_id, int)]
    return max(ids, default=0)


def _restore_teaching(point: ResumePoint, participant: str, run: PhaseRun) -> None:
    step = point.step
    t = new_teaching(participant, step, mode_of(point.protocol, step))
    _replay_skills(t, run.skills)
    t.demos = Demonstrations(tuple(tuple(d) for d in run.kept_keyframes), None, run.next_demonstration_index,
                             run.hand)
    point.teaching = t
    point.elapsed_s = run.time_spent(point.protocol.teaching_limit_s)
    point.warned, point.paused = run.warned, run.paused
    point.restored.update(teaching_time_s=point.elapsed_s, paused=point.paused, demonstrations=len(t.demos.done),
                          demonstration_in_progress_lost=run.current is not None,
                          skill_hash=t.skill.content_hash(), editor_open=t.editor_open)


def _is_undo(s: SkillSnapshot) -> bool:
    """The snapshot a /teach/gui "undo" record carries; the /skill "edit" snapshot that follows it
    is the undo's, not a new edit."""
    return bool(getattr(s, "undo", False))


def _replay_skills(t: Teaching, snapshots: list[SkillSnapshot]) -> None:
    """The skill, the editor and its undo history after the run's snapshots, in log order."""
    undoing = False
    for s in snapshots:
        if _is_undo(s):
            undoing = True
            continue
        try:
            skill = Skill.from_dict(s.skill, "log")
        except Exception:  # a damaged snapshot is passed over (the previous one stands)
            continue
        if s.reason == "pre_edit":
            t.pre_edit, t.editor = skill, E.Editor(skill)
        elif s.reason == "edit":
            t.editor = E.restored(t.editor or E.Editor(t.learned), skill, "edit", undoing)
        elif t.editor is not None:
            t.editor = E.restored(t.editor, skill, str(s.reason), False)
        else:
            t.learned = skill
        undoing = False
