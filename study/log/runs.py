"""What SessionHistory folds a session into: per condition its practice and teaching runs (phase
times, demonstrations, skill snapshots, GUI edits, previews, timer, pauses) and its survey answers.
Plain data with the derived measures readers ask for; built only by study.log.history."""

from __future__ import annotations

import dataclasses
from typing import Any

from study.log.records import FeedbackRecord, GuiRecord, PhaseRecord, PreviewRecord, SurveyRecord, TimerRecord


@dataclasses.dataclass
class Demonstration:
    """One kinesthetic demonstration: its keyframes ({position, orientation, hand}) and how it ended."""

    index: int | None
    t_start: float | None
    keyframes: list[dict] = dataclasses.field(default_factory=list)
    qpos: list = dataclasses.field(default_factory=list)  # per keyframe, or None
    t_end: float | None = None
    status: str = "in_progress"  # "ended", "discarded", "in_progress" or "lost" (interrupted by a resume)

    @property
    def completed(self) -> bool:
        """Ended with at least one keyframe: one the learner used."""
        return self.status == "ended" and bool(self.keyframes)


@dataclasses.dataclass(frozen=True)
class SkillSnapshot:
    """One skill as a /skill record (or a GUI undo) carried it: session time (s), why it was logged, the skill dict."""

    t_mono: float | None
    reason: str | None
    skill: dict
    skill_hash: str | None
    phase: str | None
    undo: bool = False  # the skill a /teach/gui "undo" record carries (reason "edit", no hash)

    def load(self):
        """The snapshot as a ckf.skill.Skill (raises ckf.skill's error for a malformed one)."""
        from ckf.skill import Skill

        return Skill.from_dict(self.skill, "log")


@dataclasses.dataclass(frozen=True)
class Pause:
    """One pause of a teaching run: session times (s) of the pause and the resume, the timer's elapsed seconds."""

    t_paused: float | None
    t_resumed: float | None  # None: still paused where the log ends
    elapsed_s: float | None


@dataclasses.dataclass
class PhaseRun:
    """One practice or teaching phase of one condition, as the log tells it."""

    phase: str
    position: int | None
    condition: str | None
    task: str | None = None
    enters: list[PhaseRecord] = dataclasses.field(default_factory=list)
    exit: PhaseRecord | None = None
    demonstrations: list[Demonstration] = dataclasses.field(default_factory=list)
    hand: str = "open"
    gui: list[GuiRecord] = dataclasses.field(default_factory=list)
    skills: list[SkillSnapshot] = dataclasses.field(default_factory=list)
    previews: list[PreviewRecord] = dataclasses.field(default_factory=list)
    preview_results: list[PreviewRecord] = dataclasses.field(default_factory=list)
    feedback: list[FeedbackRecord] = dataclasses.field(default_factory=list)  # /feedback, all events
    robot_states: int = 0
    timer: list[TimerRecord] = dataclasses.field(default_factory=list)
    pauses: list[Pause] = dataclasses.field(default_factory=list)
    last_activity: float | None = None  # t_mono of the last teaching message (not the timer)
    earlier_attempts: list["PhaseRun"] = dataclasses.field(default_factory=list)  # a restarted practice

    # -- phase times ------------------------------------------------------------------------------
    @property
    def entered(self) -> bool:
        """The log has an enter record for this run."""
        return bool(self.enters)

    @property
    def exited(self) -> bool:
        """The log has the exit record of this run (False for a run the log ends inside)."""
        return self.exit is not None

    @property
    def t_enter(self) -> float | None:
        """Session time (s, t_mono) of the first enter; None if never entered."""
        return self.enters[0].t_mono if self.enters else None

    @property
    def t_exit(self) -> float | None:
        """Session time (s, t_mono) of the exit; None if the run did not end."""
        return self.exit.t_mono if self.exit else None

    @property
    def resumed(self) -> bool:
        """Some enter of this run was written by a resumed session."""
        return any(e.resumed for e in self.enters)

    # -- demonstrations ---------------------------------------------------------------------------
    @property
    def current(self) -> Demonstration | None:
        """The demonstration still in progress where the log ends, or None."""
        d = self.demonstrations[-1] if self.demonstrations else None
        return d if d is not None and d.status == "in_progress" else None

    @property
    def completed_demonstrations(self) -> list[Demonstration]:
        """The demonstrations that ended with keyframes (the ones the learner used), in order."""
        return [d for d in self.demonstrations if d.completed]

    @property
    def kept_keyframes(self) -> list[list[dict]]:
        """The completed demonstrations' keyframes, as the learner takes them (what resume rebuilds)."""
        return [list(d.keyframes) for d in self.completed_demonstrations]

    @property
    def keyframes(self) -> int:
        """Keyframes recorded in this run (in every demonstration, kept or not)."""
        return sum(len(d.keyframes) for d in self.demonstrations)

    @property
    def next_demonstration_index(self) -> int:
        """The index the next demonstration gets (indices are never reused within a teaching run)."""
        idx = [d.index for d in self.demonstrations if isinstance(d.index, int)]
        return max(idx) + 1 if idx else 0

    # -- skill ------------------------------------------------------------------------------------
    @property
    def skill(self) -> SkillSnapshot | None:
        """The latest snapshot (the state to rebuild on resume)."""
        return self.skills[-1] if self.skills else None

    def loadable_skill(self):
        """The latest snapshot that loads as a ckf.skill.Skill (a damaged one is passed over), or None."""
        for snap in reversed(self.skills):
            try:
                return snap.load()
            except Exception:
                continue
        return None

    def snapshot(self, reason: str) -> SkillSnapshot | None:
        """The last snapshot with this reason ("learned", "edit", "pre_edit", "final")."""
        return next((s for s in reversed(self.skills) if s.reason == reason), None)

    @property
    def final_skill(self) -> SkillSnapshot | None:
        """The snapshot logged as the condition's final skill, or None."""
        return self.snapshot("final")

    @property
    def pre_edit_skill(self) -> SkillSnapshot | None:
        """The learned skill as the editor opened on it (K-GUI), or None."""
        return self.snapshot("pre_edit")

    @property
    def editor_opened(self) -> bool:
        """The GUI editor was opened on a learned skill (a pre_edit snapshot exists)."""
        return self.pre_edit_skill is not None

    @property
    def edited(self) -> bool:
        """The skill was changed in the GUI at least once (an edit snapshot exists)."""
        return any(s.reason == "edit" for s in self.skills)

    @property
    def gui_edits(self) -> list[GuiRecord]:
        """Skill-changing GUI events (all but selections)."""
        return [g for g in self.gui if g.event not in ("selected", None)]

    # -- live feedback (/feedback) ------------------------------------------------------------------
    @property
    def feedback_results(self) -> list[FeedbackRecord]:
        """The evaluations shown to the participant, in order (conditions with feedback only)."""
        return [f for f in self.feedback if f.event == "result"]

    @property
    def feedback_looks(self) -> list[FeedbackRecord]:
        """The practice scenes the participant opened."""
        return [f for f in self.feedback if f.event == "look"]

    def teaching_time_at(self, t_mono: float | None) -> float | None:
        """Teaching seconds spent at session time `t_mono` (pauses excluded), from the enter before it
        (a resumed enter carries the time already spent); None before the first enter."""
        if t_mono is None:
            return None
        enters = [e for e in self.enters if e.t_mono is not None and e.t_mono <= t_mono]
        if not enters:
            return None
        e = enters[-1]
        spent = float(e.teaching_time_s or 0.0) + (t_mono - e.t_mono)
        for p in self.pauses:
            if p.t_paused is None or p.t_paused >= t_mono or p.t_paused < e.t_mono:
                continue
            spent -= min(t_mono, p.t_resumed if p.t_resumed is not None else t_mono) - p.t_paused
        return max(0.0, spent)

    # -- timer ------------------------------------------------------------------------------------
    @property
    def warned(self) -> bool:
        """The timer's time warning was given in this run."""
        return any(t.event == "warning" for t in self.timer)

    @property
    def locked(self) -> bool:
        """The teaching limit ended this run (the exit says so, or the timer locked)."""
        if self.exit is not None and self.exit.locked is not None:
            return bool(self.exit.locked)
        return any(t.event == "locked" for t in self.timer)

    @property
    def paused(self) -> bool:
        """Paused where the log ends (the last pause has no resume)."""
        return bool(self.pauses) and self.pauses[-1].t_resumed is None

    @property
    def elapsed_s(self) -> float:
        """The largest elapsed time the timer logged (0 before the first tick)."""
        return max((t.elapsed_s for t in self.timer if t.elapsed_s is not None), default=0.0)

    def time_spent(self, limit_s: float | None = None) -> float:
        """Teaching time, pauses excluded: the exit's figure when the run ended; otherwise (an interrupted
        run) the last timer value plus the activity after the last tick unless paused, capped at the limit."""
        if self.exit is not None and self.exit.teaching_time_s is not None:
            return self.exit.teaching_time_s
        spent = self.elapsed_s
        if self.timer and not self.paused and self.last_activity is not None:
            t_tick = self.timer[-1].t_mono
            if t_tick is not None and self.last_activity > t_tick:
                spent += self.last_activity - t_tick
        return min(spent, limit_s) if limit_s is not None else spent

    @property
    def teaching_time_s(self) -> float | None:
        """The time the exit recorded (None when the run did not end)."""
        return self.exit.teaching_time_s if self.exit is not None else None


@dataclasses.dataclass
class SurveyAnswers:
    """Answers of one survey (a condition's, or the final one), every instrument."""

    records: list[SurveyRecord] = dataclasses.field(default_factory=list)

    def add(self, r: SurveyRecord) -> None:
        """Append one answer record (history.py builds these; readers do not call it)."""
        self.records.append(r)

    @property
    def by_instrument(self) -> dict[str, dict[str, Any]]:
        """{instrument: {question_id: answer}}; a question answered twice (a resumed survey) keeps the last."""
        out: dict[str, dict[str, Any]] = {}
        for r in self.records:
            out.setdefault(r.instrument or "", {})[r.question_id or ""] = r.answer
        return out

    @property
    def by_question(self) -> dict[str, Any]:
        """{question_id: answer} over all instruments (the last answer)."""
        return {r.question_id or "": r.answer for r in self.records}

    def answer(self, instrument: str, question_id: str | None = None, default: Any = None) -> Any:
        """The last answer to a question of an instrument (to its only or last question when no id is given)."""
        got = [r for r in self.records if r.instrument == instrument
               and (question_id is None or r.question_id == question_id)]
        return got[-1].answer if got else default

    def answered(self, instrument: str) -> bool:
        """Some question of `instrument` was answered."""
        return any(r.instrument == instrument for r in self.records)

    @property
    def instruments(self) -> list[str]:
        """The instruments answered, in the order of their first answer."""
        return list(dict.fromkeys(r.instrument or "" for r in self.records))


@dataclasses.dataclass
class ConditionHistory:
    """One condition of the participant's order: its practice, its teaching and its survey."""

    position: int
    condition: str
    task: str | None
    practice: PhaseRun
    teaching: PhaseRun
    survey: SurveyAnswers = dataclasses.field(default_factory=SurveyAnswers)
    survey_enters: list[PhaseRecord] = dataclasses.field(default_factory=list)
    survey_exit: PhaseRecord | None = None
    mode: str | None = None  # from the recorded protocol

    def run(self, phase: str) -> PhaseRun:
        """The practice run for phase "practice", the teaching run for any other phase."""
        return self.practice if phase == "practice" else self.teaching

    # the measures the analysis takes, named as it names them
    @property
    def reached(self) -> bool:
        """The participant got as far as teaching this condition."""
        return self.teaching.entered

    @property
    def teaching_time_s(self) -> float | None:
        """Seconds spent teaching (pauses excluded) as the teaching exit recorded; None if it never ended."""
        return self.teaching.teaching_time_s

    @property
    def locked(self) -> bool:
        """The teaching limit ended this condition's teaching."""
        return self.teaching.locked

    @property
    def final_skill(self) -> SkillSnapshot | None:
        """The condition's final skill snapshot (what the analysis evaluates), or None."""
        return self.teaching.final_skill

    @property
    def pre_edit_skill(self) -> SkillSnapshot | None:
        """The learned skill before the GUI edits (K-GUI conditions), or None."""
        return self.teaching.pre_edit_skill

    @property
    def demonstrations(self) -> list[Demonstration]:
        """The teaching run's completed demonstrations."""
        return self.teaching.completed_demonstrations

    @property
    def previews(self) -> int:
        """How many previews the participant asked for while teaching."""
        return len(self.teaching.previews)
