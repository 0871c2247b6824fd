"""SessionHistory: the one fold of a session's records, which every reader of a log takes.

``h = SessionHistory.read(folder_or_file)`` reads every segment (salvaging damage), decodes each
message once into its typed record (study.log.records) and folds them, in log order, into:
the participant, the recorded protocol and assignment as the start record wrote them (raw: the
log imports nothing of the study design; `study.recorded.recorded_design(h)` builds the
Protocol and the Assignment), the order, the simulated flag; per condition (by position) its
practice and teaching runs (phase times, demonstrations with their keyframes, skill snapshots
with reasons, GUI edits, previews, live feedback evaluations (/feedback), the timer, locks,
pauses, resumes) and its survey answers; the final survey; the resumes and the segments'
salvage reports; and the time-ordered list of records for replays and exports, with the stage
(practice, or a teaching run) each belongs to (`stages()`, study.log.stages).

`SessionHistory.read_ends(folder)` reads only a session's start and end (study.log.ends: for
counting the orders in use, O(1) records per session, however long the sessions are).

Demonstration indices (docs/log-format.md): numbered from 0 within one phase of one condition
(practice and teaching count separately). A teaching phase never reuses an index, also across a
resume (the demonstration in progress at the interruption is "lost"); a practice phase that a
resume restarts starts again from 0, and the history keeps the earlier attempt apart.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Iterable

from study.log.ends import SessionEnds, read_session_ends, recorded_group
from study.log.reader import SessionLog, read_session
from study.log.records import (ExperimenterRecord, FeedbackRecord, GuiRecord, KinestheticRecord, PhaseRecord, PreviewRecord,
                               Record, RobotStateRecord, SessionRecord, SkillRecord, SurveyRecord, TimerRecord,
                               decode)
from study.log.runs import ConditionHistory, Demonstration, Pause, PhaseRun, SkillSnapshot, SurveyAnswers
from study.log.stages import Stage, fold_stages

__all__ = ["ConditionHistory", "Demonstration", "Pause", "PhaseRun", "Resume", "SessionEnds", "SessionHistory",
           "SkillSnapshot", "Stage", "SurveyAnswers"]

TEACHING_CHANNELS = ("/teach/kinesthetic", "/teach/gui", "/skill", "/robot/state", "/preview", "/feedback")


@dataclasses.dataclass(frozen=True)
class Resume:
    """A resumed run: its segment, when it started, and the gap it found (the /session interrupted record)."""

    segment: int | None
    t_mono: float | None
    t_wall: float | None
    gap: dict


class SessionHistory:
    """The folded history of one session (see the module docstring). Build it with `read` or `fold`."""

    def __init__(self, path: str = "") -> None:
        self.path = path
        self.log: SessionLog | None = None
        self.records: list[Record] = []
        self.problems: list[str] = []
        self.start: SessionRecord | None = None
        self.end: SessionRecord | None = None
        self.resumes: list[Resume] = []
        self.phases: list[PhaseRecord] = []
        self.conditions: list[ConditionHistory] = []
        self.final_survey = SurveyAnswers()
        self.before_survey = SurveyAnswers()  # surveys.before (e.g. demographics), before the first condition
        self.final_survey_enters: list[PhaseRecord] = []
        self.notes: list[ExperimenterRecord] = []
        self.experimenter: list[ExperimenterRecord] = []
        #: the recorded assignment as the design record wrote it (a dict; None when unreadable): the log
        #: reads it raw; a caller that needs the Assignment or the Protocol builds them (study.recorded)
        self.assignment_record: dict | None = None
        self._current: PhaseRecord | None = None
        self._by_position: dict[int, ConditionHistory] = {}
        self._stages: list[Stage | None] | None = None

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def read(cls, path: str | Path) -> "SessionHistory":
        """Read and fold a participant folder (all segments) or one .mcap file; FileNotFoundError if none."""
        log = read_session(path)
        h = cls.fold(log.messages, str(path))
        h.log = log
        return h

    @classmethod
    def fold(cls, messages: Iterable[tuple[str, dict]], path: str = "") -> "SessionHistory":
        """Fold raw (channel, message) pairs in log order (no file needed: for tests and live views)."""
        h = cls(path)
        for channel, m in messages:
            h._add(decode(channel, m, h.problems))
        h._finish()
        return h

    #: the start record and whether the session completed, reading O(1) records (study.log.ends)
    read_ends = staticmethod(read_session_ends)

    # -- the fold ---------------------------------------------------------------------------------
    def _add(self, r: Record) -> None:
        self.records.append(r)
        handler = _HANDLERS.get(type(r))
        if handler is not None:
            handler(self, r)

    def _on_session(self, r: SessionRecord) -> None:
        if r.event == "start" and self.start is None:
            self.start = r
            self._set_design(r)
        elif r.event == "resume":
            if self.start is None:  # the start was lost: the resume carries the same fields
                self._set_design(r)
            for c in self.conditions:  # the demonstration in progress at the interruption is lost
                for run in (c.practice, c.teaching):
                    if run.current is not None:
                        run.current.status = "lost"
            self.resumes.append(Resume(r.segment, r.t_mono, r.t_wall, {}))
        elif r.event == "interrupted":
            gap = r.gap if isinstance(r.gap, dict) else {}
            if self.resumes and not self.resumes[-1].gap:
                last = self.resumes[-1]
                self.resumes[-1] = Resume(last.segment, last.t_mono, last.t_wall, gap)
            else:
                self.resumes.append(Resume(r.segment, r.t_mono, r.t_wall, gap))
        elif r.event == "end":
            self.end = r

    def _set_design(self, r: SessionRecord) -> None:
        if not isinstance(r.assignment, dict) or self.assignment_record is not None:
            return
        try:
            runs = recorded_runs(r.assignment)
        except (KeyError, TypeError, ValueError) as e:
            self.problems.append(f"/session assignment unreadable ({type(e).__name__}: {e})")
            return
        self.assignment_record = r.assignment
        for i, (cid, task) in enumerate(runs):  # one entry per teaching run (crossed: several per condition)
            self._condition(i + 1, cid, task)

    def _condition(self, position: int | None, cid: str | None, task: str | None = None) -> ConditionHistory | None:
        if position is None and cid is not None:
            found = [c for c in self.conditions if c.condition == cid]
            if len(found) == 1:
                return found[0]
            if self._current is not None and self._current.condition == cid:
                position = self._current.position
        if not isinstance(position, int) or cid is None:
            return None
        c = self._by_position.get(position)
        if c is None:
            c = ConditionHistory(position, cid, task, PhaseRun("practice", position, cid),
                                 PhaseRun("teaching", position, cid, task))
            self._by_position[position] = c
            self.conditions = [self._by_position[k] for k in sorted(self._by_position)]
        if task and c.teaching.task is None:
            c.task = c.teaching.task = task
        return c

    def _on_phase(self, r: PhaseRecord) -> None:
        self.phases.append(r)
        if r.event == "enter":
            self._current = r
        if r.phase in ("practice", "teaching", "survey"):
            c = self._condition(r.position, r.condition, r.task if r.phase != "practice" else None)
            if c is None:
                return
            if r.phase == "survey":
                (c.survey_enters.append(r) if r.event == "enter" else setattr(c, "survey_exit", r))
                return
            run = c.run(r.phase)
            if r.event == "enter":
                if r.phase == "practice" and run.enters:  # a resume restarts the practice
                    fresh = PhaseRun("practice", run.position, run.condition, r.task,
                                     earlier_attempts=[*run.earlier_attempts, run])
                    fresh.earlier_attempts[-1].earlier_attempts = []
                    c.practice = run = fresh
                run.task = run.task or r.task
                run.enters.append(r)
            elif r.event == "exit":
                run.exit = r
        elif r.phase == "final_survey" and r.event == "enter":
            self.final_survey_enters.append(r)

    def _run_for(self, r: Record, phase: str | None, position: int | None = None) -> PhaseRun | None:
        cur = self._current
        if phase not in ("practice", "teaching"):
            phase = cur.phase if cur is not None and cur.phase in ("practice", "teaching") else "teaching"
        cond = getattr(r, "condition", None)
        if position is None and cur is not None and cur.condition == cond:
            position = cur.position
        c = self._condition(position, cond)
        return c.run(phase) if c is not None else None

    def _activity(self, run: PhaseRun, r: Record) -> None:
        if r.t_mono is not None:
            run.last_activity = r.t_mono if run.last_activity is None else max(run.last_activity, r.t_mono)

    def _on_kinesthetic(self, r: KinestheticRecord) -> None:
        run = self._run_for(r, r.phase)
        if run is None:
            return
        self._activity(run, r)
        cur = run.current
        if r.event == "demonstration_started":
            if cur is not None:
                cur.status = "lost"
            run.demonstrations.append(Demonstration(r.demonstration, r.t_mono))
        elif r.event == "keyframe_recorded":
            if cur is None:
                cur = Demonstration(r.demonstration, r.t_mono)
                run.demonstrations.append(cur)
            if isinstance(r.keyframe, dict):
                cur.keyframes.append(r.keyframe)
                cur.qpos.append(r.qpos)
        elif r.event in ("demonstration_ended", "demonstration_discarded"):
            if cur is not None:
                cur.status = "ended" if r.event == "demonstration_ended" else "discarded"
                cur.t_end = r.t_mono
        elif r.event == "hand" and r.hand in ("open", "closed"):
            run.hand = r.hand

    def _on_gui(self, r: GuiRecord) -> None:
        run = self._run_for(r, r.phase)
        if run is None:
            return
        self._activity(run, r)
        run.gui.append(r)
        if r.event == "undo" and isinstance(r.skill, dict):
            run.skills.append(SkillSnapshot(r.t_mono, "edit", r.skill, None, r.phase, undo=True))

    def _on_skill(self, r: SkillRecord) -> None:
        run = self._run_for(r, r.phase, r.position)
        if run is None:
            return
        self._activity(run, r)
        if isinstance(r.skill, dict):
            run.skills.append(SkillSnapshot(r.t_mono, r.reason, r.skill, r.skill_hash, r.phase))

    def _on_preview(self, r: PreviewRecord) -> None:
        run = self._run_for(r, r.phase, r.position)
        if run is None:
            return
        self._activity(run, r)
        (run.previews if r.event == "request" else run.preview_results).append(r)

    def _on_feedback(self, r: FeedbackRecord) -> None:
        run = self._run_for(r, r.phase, r.position)
        if run is not None:  # not teaching activity: a background result may land after the last edit
            run.feedback.append(r)

    def _on_robot(self, r: RobotStateRecord) -> None:
        run = self._run_for(r, r.phase)
        if run is None:
            return
        self._activity(run, r)
        run.robot_states += 1

    def _on_timer(self, r: TimerRecord) -> None:
        run = self._run_for(r, "teaching")
        if run is None:
            return
        run.timer.append(r)
        if r.event == "paused":
            run.pauses.append(Pause(r.t_mono, None, r.elapsed_s))
        elif r.event == "resumed" and run.pauses and run.pauses[-1].t_resumed is None:
            p = run.pauses[-1]
            run.pauses[-1] = Pause(p.t_paused, r.t_mono, p.elapsed_s)

    def _on_survey(self, r: SurveyRecord) -> None:
        cur = self._current.phase if self._current is not None else None
        if r.phase == "before_survey" or (r.phase is None and r.condition is None and cur == "before_survey"):
            self.before_survey.add(r)
            return
        if r.condition is None:
            self.final_survey.add(r)
            return
        c = self._condition(r.position, r.condition)
        if c is not None:
            c.survey.add(r)

    def _on_experimenter(self, r: ExperimenterRecord) -> None:
        self.experimenter.append(r)
        if r.event == "note":
            self.notes.append(r)

    def _finish(self) -> None:
        modes = recorded_modes(self.design_record)
        for c in self.conditions:
            c.mode = modes.get(c.condition)

    # -- what readers ask -------------------------------------------------------------------------
    @property
    def participant(self) -> str | None:
        """The participant id from the start record (or a resume's when the start was lost); None if neither has one."""
        for r in (self.start, *(self._resume_records())):
            if r is not None and r.participant:
                return str(r.participant)
        return None

    def _resume_records(self) -> list[SessionRecord]:
        return [r for r in self.records if isinstance(r, SessionRecord) and r.event == "resume"]

    @property
    def design_record(self) -> SessionRecord | None:
        """The start record, or the first resume's when the start was lost."""
        return self.start or next(iter(self._resume_records()), None)

    @property
    def order(self) -> tuple[str, ...]:
        """The condition ids in the participant's order: the recorded assignment's, else as the log met them."""
        if self.assignment_record is not None:
            return tuple(self.assignment_record["order"])
        return tuple(c.condition for c in self.conditions)

    @property
    def tasks(self) -> tuple[str, ...]:
        """The task of each position in the order: the recorded assignment's, else as the log met them."""
        if self.assignment_record is not None:
            return tuple(self.assignment_record.get("tasks") or ())
        return tuple(c.task or "" for c in self.conditions)

    @property
    def group(self) -> str | None:
        """The between-subjects level the session was assigned (None when the protocol declares none)."""
        r = self.design_record
        return recorded_group(r) if r is not None else None

    @property
    def simulated(self) -> bool | dict:
        """False for a person's session; for a simulated one the teacher's parameters and seed (a dict)."""
        r = self.design_record
        return (r.simulated or False) if r is not None else False

    @property
    def software(self) -> dict:
        """The versions of Python and the libraries that wrote the log ({} when not recorded)."""
        r = self.design_record
        return dict(r.software or {}) if r is not None else {}

    @property
    def protocol_sha256(self) -> str | None:
        """SHA-256 (hex) of the protocol file's text the session ran, or None."""
        r = self.design_record
        return r.protocol_sha256 if r is not None else None

    @property
    def done(self) -> bool:
        """The session reached its 'done' phase."""
        return any(p.phase == "done" and p.event == "enter" for p in self.phases)

    @property
    def completed(self) -> bool:
        """The session reached 'done' or wrote its end record."""
        return self.done or self.end is not None

    @property
    def last_phase(self) -> PhaseRecord | None:
        """The last phase entered."""
        return self._current

    @property
    def exited(self) -> set[tuple[str, int | None]]:
        """(phase, position) of every phase left: the runner resumes at the first step not in it."""
        return {(p.phase, p.position) for p in self.phases if p.event == "exit"}

    def condition(self, key: str | int) -> ConditionHistory | None:
        """A condition by position (int) or id (str)."""
        if isinstance(key, int):
            return self._by_position.get(key)
        return next((c for c in self.conditions if c.condition == key), None)

    def condition_survey(self, position: int) -> SurveyAnswers:
        """The survey answers of the condition at `position` (empty answers when none)."""
        c = self._by_position.get(position)
        return c.survey if c is not None else SurveyAnswers()

    def survey_answers(self, phase: str, position: int | None = None) -> SurveyAnswers:
        """The answers of a survey phase: "before_survey", "final_survey", or a condition's at `position`."""
        if phase == "before_survey":
            return self.before_survey
        return self.final_survey if phase == "final_survey" else self.condition_survey(position or 0)

    # time
    def _times(self, attr: str) -> list[float]:
        return [getattr(r, attr) for r in self.records if getattr(r, attr) is not None]

    @property
    def t_first(self) -> float | None:
        """The first t_mono (session clock, s) in the log, or None."""
        return next((r.t_mono for r in self.records if r.t_mono is not None), None)

    @property
    def t_last(self) -> float | None:
        """The latest t_mono in the log (resume continues from here)."""
        return max(self._times("t_mono"), default=None)

    @property
    def last_t_wall(self) -> float | None:
        """The latest wall-clock time (Unix seconds) in the log, or None."""
        return max(self._times("t_wall"), default=None)

    def timeline(self) -> list[Record]:
        """The records in session-clock order (stable: log order among equal times)."""
        last = 0.0
        keyed = []
        for i, r in enumerate(self.records):
            t = r.t_mono if r.t_mono is not None else last
            last = t
            keyed.append((t, i, r))
        return [r for _, _, r in sorted(keyed, key=lambda k: (k[0], k[1]))]

    # salvage
    @property
    def segments(self) -> list:
        """The reader's SegmentReport of each log file, in order (empty when built from records)."""
        return self.log.segments if self.log is not None else []

    @property
    def salvaged(self) -> bool:
        """Some segment was damaged, truncated or incomplete (what it salvaged is in `segments`)."""
        return self.log.salvaged if self.log is not None else False

    @property
    def missing(self) -> list:
        """The messages lacking required fields: [(index, channel, [field names])]."""
        return self.log.missing if self.log is not None else []

    @property
    def metadata(self) -> list:
        """The log files' MCAP metadata records: [(name, dict)]."""
        return self.log.metadata if self.log is not None else []

    @property
    def attachments(self) -> list:
        """The log files' attachments (e.g. the protocol): [(name, media_type, bytes)]."""
        return self.log.attachments if self.log is not None else []

    def stages(self) -> list[Stage | None]:
        """The stage (practice, or a teaching run) of each of `records`, in order: the one stage fold
        that replays and exports draw by (study.log.stages)."""
        if self._stages is None or len(self._stages) != len(self.records):
            self._stages = fold_stages(self.records, self.start)
        return self._stages

    def report(self) -> str:
        """A few lines on what was read: messages and segments, damage, missing fields."""
        return self.log.report() if self.log is not None else f"{self.path}: {len(self.records)} records"


_HANDLERS = {SessionRecord: SessionHistory._on_session, PhaseRecord: SessionHistory._on_phase,
             KinestheticRecord: SessionHistory._on_kinesthetic, GuiRecord: SessionHistory._on_gui,
             SkillRecord: SessionHistory._on_skill, PreviewRecord: SessionHistory._on_preview,
             RobotStateRecord: SessionHistory._on_robot, TimerRecord: SessionHistory._on_timer,
             SurveyRecord: SessionHistory._on_survey, ExperimenterRecord: SessionHistory._on_experimenter,
             FeedbackRecord: SessionHistory._on_feedback}


def recorded_runs(assignment: dict) -> list[tuple[str, str | None]]:
    """(condition, task) of each teaching run a start record's raw `assignment` names, in session
    order, as study.counterbalance.Assignment.runs computes them (the log reads the record raw and
    imports nothing of the study design); KeyError without `order`, TypeError if it is no list."""
    order = assignment["order"]
    if not isinstance(order, list):
        raise TypeError(f"order is {type(order).__name__}, not a list")
    if assignment.get("task_assignment") == "crossed":
        return [(c, t) for c in order for t in assignment.get("task_order") or ()]
    tasks = assignment.get("tasks") or ()
    return [(c, tasks[i] if i < len(tasks) else None) for i, c in enumerate(order)]


def recorded_modes(r: SessionRecord | None) -> dict[str, str]:
    """condition id -> teaching mode, from the protocol table a start (or resume) record carries."""
    protocol = r.protocol if r is not None and isinstance(r.protocol, dict) else {}
    conditions = protocol.get("conditions")
    return {c["id"]: c["mode"] for c in conditions if isinstance(c, dict) and isinstance(c.get("id"), str)
            and isinstance(c.get("mode"), str)} if isinstance(conditions, list) else {}
