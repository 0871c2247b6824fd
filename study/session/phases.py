"""The phase machine: the session's steps in order, each event dispatched from a table.

`Runner` owns the order of phases (study.session.steps), enters and exits them, logs every
change (docs/log-format.md) and routes each event through `HANDLERS` (one entry per event
type) to the part whose job it is: the timer (study.session.timer), the kinesthetic and editor
controllers (study.session.teaching), previews (study.session.preview), surveys. Resume reads
the log through study.session.resume; the view is built by study.session.view.
"""

from __future__ import annotations

import contextlib
import functools
import platform
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from ckf.skill import CKeyframe, Skill
from study import survey
from study.counterbalance import Assignment, protocol_assign, run_tasks, scan_sessions
from study.ids import validate_participant_id
from study.log import SegmentLocked, SessionWriter, export_skill
from study.log.records import (ExperimenterRecord, GuiRecord, KinestheticRecord, PhaseRecord, PreviewRecord, Record,
                                RobotStateRecord, SessionRecord, SkillRecord, SurveyRecord, TimerRecord)
from study.protocol import Protocol, load_protocol
from study.session import modes as M
from study.session import view as V
from study.session.events import (GUI_EVENTS, KIN_EVENTS, PAUSED_MESSAGE, DemonstrationEnded, EventRejected,
                                  GuiSelect, GuiUndo, HandToggled, Next, Note, Notice, OpenEditor, Pause, PreviewRequest,
                                  Resume, RobotState, SessionExists, SessionInUse, SurveyAnswer, finite)
from study.session.feedback import HANDLERS as FEEDBACK_HANDLERS
from study.session.feedback import FeedbackMonitor
from study.session.ports import SessionPort
from study.session.preview import Previewer
from study.session.signals import critical
from study.session.resume import ResumePoint, read_resume_point
from study.session.steps import SURVEY_PHASES, TEACHING_PHASES, Step, build_steps, mode_of, questions_for
from study.session.teaching import editor as E
from study.session.teaching import kinesthetic as K
from study.session.teaching.state import Teaching, new_teaching
from study.session.timer import TeachingTimer, time_phrase
from study.session.world import LiveWorld

#: Teaching events that still work while the timer is paused (they change nothing that is timed).
ALLOWED_WHILE_PAUSED = frozenset({GuiSelect})
DEFAULT_HALF_EXTENT, DOWN = E.DEFAULT_HALF_EXTENT, E.DOWN


def software_versions() -> dict:
    """The versions a session records (a copy: read from package metadata once per process)."""
    return dict(_software_versions())


@functools.lru_cache(maxsize=1)
def _software_versions() -> dict:
    out = {"python": platform.python_version()}
    for mod in ("ckf_study", "mujoco", "mcap", "numpy", "sklearn", "ompl"):
        try:
            from importlib.metadata import version
            out[mod] = version({"ckf_study": "ckf-study", "sklearn": "scikit-learn"}.get(mod, mod))
        except Exception:
            pass
    return out


class Runner:
    """One participant's session: the protocol's phases in the counterbalanced order, every event
    checked and logged; the public API is described in study/runner.py (contract C1)."""

    def __init__(self, protocol: Protocol | str | Path | None, participant: str, root: str | Path = "sessions", *,
                 resume: bool = False, clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.time, preview: str = "thread",
                 simulated: dict | None = None, order: Sequence[str] | None = None,
                 learn_method: str = "paper", background_flush: bool = True, feedback_mode: str | None = None,
                 level: str | None = None, physics: bool = True, assignment: Assignment | None = None):
        """`physics`: keep the task's physical world while practising and teaching (the objects move
        with the arm, /world/objects is logged: study.session.world); off, the objects stay put.
        `assignment`: the participant's level and order decided beforehand (`study.schedule.
        assign_in_turn`, for participants simulated in parallel), used and recorded as given
        instead of counterbalancing against the sessions in the folder now."""
        self.participant = validate_participant_id(participant)
        self.root = Path(root)
        self.folder = self.root / self.participant
        self._clock, self._wall = clock, wall
        self.previewer = Previewer(preview, self.participant, self._preview_done, self._preview_planned)
        self.preview_mode = preview
        self.learn_method = learn_method
        self._lock = threading.RLock()
        self._listeners: list[Callable[[Notice], None]] = []
        self._notices: list[Notice] = []
        self.done = False
        self._closed = False
        self.answers: dict[str, Any] = {}
        self.teaching: Teaching | None = None
        # the task's physical objects while practising or teaching (study.session.world)
        self.world = LiveWorld(lambda rec: self._log(rec), enabled=physics)
        # live robustness feedback in conditions that ask for it (study.session.feedback); it follows
        # the preview mode unless told: inline in simulations, in the background for a browser
        self.feedback = FeedbackMonitor(self, SessionPort(log=self._log, notify=self._notify, lock=self._lock,
                                                          closed=lambda: self._closed),
                                        feedback_mode or ("sync" if preview == "sync" else "thread"))
        with critical():  # the session's first records are written whole
            if resume:
                self._init_resume(protocol, background_flush)
            else:
                self._init_start(protocol, simulated, order, background_flush, level, assignment)
        # a preview is judged as the measure judges (the protocol's [analysis] pour_fraction, ...)
        from study.analysis_plan import goal_params

        self.previewer.goal_params = goal_params(self.protocol.raw)
        self._warm_up()

    def _warm_up(self) -> None:
        """Import the learner (scikit-learn) and the planner in the background, so the first
        demonstration or preview does not freeze the session for seconds."""
        mods = []
        if any(M.get(c.mode).demonstrates for c in self.protocol.conditions):
            mods.append("ckf.learn")
        if self.preview_mode != "off":
            mods.append("ckf.planning")

        def load() -> None:
            import importlib
            for m in mods:
                try:
                    importlib.import_module(m)
                except Exception:
                    pass

        if mods:
            threading.Thread(target=load, name="warm-up", daemon=True).start()

    # -- session clock ------------------------------------------------------------------------
    def now(self) -> float:
        """Seconds on the session's monotonic clock (continues across resumes)."""
        return self._t_offset + (self._clock() - self._clock0)

    # -- start / resume -----------------------------------------------------------------------
    def _init_start(self, protocol, simulated, order, background_flush, level=None, assignment=None) -> None:
        if self.folder.exists() and any(self.folder.iterdir()):
            what = ", ".join(sorted(p.name for p in self.folder.iterdir())[:4])
            raise SessionExists(
                f"participant {self.participant} already has data in {self.folder} ({what}); nothing was "
                f"changed. To continue that session use --resume; to start a new one choose another id.")
        self.protocol = protocol if isinstance(protocol, Protocol) else load_protocol(protocol)
        p = self.protocol
        bt = p.between
        if level is not None and bt is None:
            raise ValueError(f"--level {level}: the protocol {p.name!r} declares no between-subjects factor "
                             "([between]); leave --level out")
        if bt is not None and level is not None and level not in bt.level_ids:
            raise ValueError(f"--level {level}: not a level of the factor {bt.factor!r}. Fix: use one of "
                             f"{', '.join(bt.level_ids)}")
        if bt is not None and bt.measured and level is None and simulated is None:
            raise ValueError(f"the protocol's factor {bt.factor!r} is measured (the experimenter records it): "
                             f"give --level (one of {', '.join(bt.level_ids)})")
        if assignment is not None and (order is not None or level is not None):
            raise ValueError("give an assignment, or an order and a level, not both")
        if assignment is not None:
            allowed = p.conditions_for(assignment.group)
            if sorted(assignment.order) != sorted(allowed) or (bt is not None) != (assignment.group is not None):
                raise ValueError(f"assignment {assignment.order} (level {assignment.group}) does not fit the "
                                 f"protocol {p.name!r}: its order must be a permutation of {allowed}")
        sessions = (scan_sessions(self.root, exclude=self.participant)
                    if assignment is None and (order is None or bt) else [])
        if assignment is not None:
            self.assignment = assignment
        elif order is not None:  # a fixed order still gets its balanced between-subjects level
            order = tuple(order)
            group = protocol_assign(p, sessions, level).group if bt else None
            allowed = p.conditions_for(group)
            if sorted(order) != sorted(allowed):
                raise ValueError(f"order {order} is not a permutation of {allowed}")
            if p.task_crossed:  # a fixed condition order teaches the tasks in the protocol's order
                self.assignment = Assignment(order, -1, run_tasks(order, p.tasks, p.task_assignment), "fixed", 0,
                                             (), group, p.task_assignment, p.tasks, -1)
            else:
                self.assignment = Assignment(order, -1, p.tasks[:len(order)], "fixed", 0, (), group)
        else:
            self.assignment = protocol_assign(p, sessions, level)
        self.steps = build_steps(p, self.assignment)
        self.timer = TeachingTimer(p.teaching_limit_s, p.warning_s, p.tick_s)
        self._t_offset, self._clock0 = 0.0, self._clock()
        self.simulated = simulated
        self._writer = self._open_writer(background_flush)
        self._log(SessionRecord.of(event="start", participant=self.participant, **self._session_fields(),
                                   segment=0))
        self.step_i = 0
        self._enter()

    def _session_fields(self) -> dict:
        p = self.protocol
        return {"protocol": p.to_dict(), "protocol_path": p.path, "protocol_sha256": p.sha256,
                "assignment": self.assignment.to_dict(), "software": software_versions(),
                "simulated": self.simulated if self.simulated else False,
                **({"group": self.assignment.group} if self.assignment.group is not None else {})}

    def _open_writer(self, background_flush: bool) -> SessionWriter:
        try:
            return SessionWriter(self.folder, mono=self.now, wall=self._wall, background_flush=background_flush)
        except SegmentLocked as e:
            raise SessionInUse(f"participant {self.participant}'s session is open in another process ({e}); "
                               "nothing was changed. End that session (or wait until it ends), then continue "
                               "it with --resume.") from None

    def _init_resume(self, protocol, background_flush) -> None:
        point: ResumePoint = read_resume_point(self.folder, self.participant)
        self.protocol = point.protocol
        if isinstance(protocol, Protocol) and protocol.sha256 and protocol.sha256 != self.protocol.sha256:
            print(f"note: resuming with the protocol stored in the log, not {protocol.path}", file=sys.stderr)
        self.assignment, self.simulated, self.steps = point.assignment, point.simulated, point.steps
        self.step_i = point.step_index
        p = self.protocol
        self.timer = TeachingTimer(p.teaching_limit_s, p.warning_s, p.tick_s)
        self.previewer.count = point.preview_count
        self.answers = dict(point.answers)
        self._t_offset, self._clock0 = point.last_t_mono, self._clock()
        self._writer = self._open_writer(background_flush)
        step = self.step
        self._log(SessionRecord.of(event="resume", participant=self.participant, **self._session_fields(),
                                   segment=self._writer.segment))
        now_wall = self._wall()
        self._log(SessionRecord.of(event="interrupted", participant=self.participant,
                                   segment=self._writer.segment,
                                   gap={"last_t_mono": point.last_t_mono, "last_t_wall": point.last_t_wall,
                                        "resumed_t_wall": now_wall, "gap_s": max(0.0, now_wall - point.last_t_wall),
                                        "phase": step.phase, "condition": step.condition, "position": step.position,
                                        "salvaged": point.salvaged, "log_report": point.log_report,
                                        **point.restored}))
        self._enter(resumed=point)

    # -- plumbing -------------------------------------------------------------------------------
    def subscribe(self, fn: Callable[[Notice], None]) -> None:
        """Call `fn(notice)` for every Notice from now on (from whichever thread caused it); a listener
        that raises is reported on stderr and never stops the session."""
        self._listeners.append(fn)

    def _notify(self, kind: str, data: dict | None = None) -> None:
        n = Notice(kind, data or {})
        self._notices.append(n)
        for fn in self._listeners:
            try:
                fn(n)
            except Exception as e:  # a front end's bug must not stop the session
                print(f"warning: notice listener failed: {e!r}", file=sys.stderr)

    def _log(self, record: Record) -> dict:
        """Write one record of study.log.records; returns the message as written."""
        return self._writer.write(record)

    @property
    def step(self) -> Step:
        """The session step the participant is at (phase, condition, position, task)."""
        return self.steps[self.step_i]

    @property
    def segment(self) -> int:
        """Index of the log segment this run writes (0: session.mcap, k: session.k.mcap)."""
        return self._writer.segment

    @property
    def phase(self) -> str:
        """The current phase: introduction, practice, teaching, a survey, or done."""
        return self.step.phase

    @property
    def skill(self) -> Skill | None:
        """The skill being taught now (None outside practice and teaching, or before there is one)."""
        return self.teaching.skill if self.teaching else None

    def mode(self, step: Step | None = None) -> str | None:
        """The teaching mode of `step`'s condition (default the current step): kinesthetic, gui, kgui; None
        for a step without a condition."""
        return mode_of(self.protocol, step or self.step)

    def _ctx(self) -> dict:
        s = self.step
        return {"condition": s.condition, "position": s.position, "task": s.task}

    # -- phases ---------------------------------------------------------------------------------
    def _enter(self, resumed: ResumePoint | None = None) -> None:
        step = self.step
        extra: dict[str, Any] = {"resumed": True} if resumed else {}
        if step.phase in TEACHING_PHASES:
            self.teaching = resumed.teaching if (resumed and resumed.teaching is not None and step.phase == "teaching") \
                else new_teaching(self.participant, step, self.mode(step))
        else:
            self.teaching = None
        if not resumed:
            self.answers = {}
        # the lock, the warning and a pause belong to the teaching phase they happened in: never
        # carried into the next phase (a locked or paused condition must not lock the next practice)
        self.timer.stop()
        if step.phase == "teaching":
            if resumed:
                self.timer.start(self.now(), resumed.elapsed_s, resumed.warned)
            else:
                self.timer.start(self.now())
            extra["teaching_time_s"] = self.timer.elapsed_before
        self._log(PhaseRecord.of(event="enter", phase=step.phase, **self._ctx(), **extra))
        if step.phase in TEACHING_PHASES:
            self.previewer.prepare(step.task)
            self.world.start(step.task, {"condition": step.condition, "task": step.task, "phase": step.phase},
                             self.now())
        else:
            self.world.stop()
        if resumed and step.phase == "teaching" and self.teaching.skill.keyframes:
            # the restored snapshot again, so the new segment is complete; "edit" only if the GUI changed it
            self._log_skill("edit" if self.teaching.editor and self.teaching.editor.edited else "learned")
        if resumed and step.phase == "teaching" and resumed.paused:
            # interrupted while paused: come back paused; the experimenter resumes when ready
            self._pause("the session was interrupted while paused; it resumes paused")
        self._writer.flush(sync=True)
        if step.phase == "done":
            self._log(SessionRecord.of(event="end", participant=self.participant))
            self.done = True
            self._notify("phase", self.view())
            self._notify("done", {"folder": str(self.folder)})
            self.close()
            return
        self._notify("phase", self.view())

    def _exit_and_advance(self) -> None:
        step = self.step
        extra: dict[str, Any] = {}
        if step.phase == "teaching":
            self._finish_teaching()
            extra = {"teaching_time_s": round(self.elapsed(), 3), "locked": self.timer.locked}
        elif step.phase in SURVEY_PHASES:
            for inst, q in questions_for(self.protocol, step):
                if q.id not in self.answers:  # blank answers are logged as null
                    self._log_answer(inst, q, None)
        elif step.phase == "practice" and self.teaching and self.teaching.demos.current is not None:
            self._kinesthetic(DemonstrationEnded())
        self._log(PhaseRecord.of(event="exit", phase=step.phase, **self._ctx(), **extra))
        self.step_i += 1
        self._enter()

    def _finish_teaching(self) -> None:
        t = self.teaching
        if t.demos.current is not None:
            self._kinesthetic(DemonstrationEnded())
        t.teaching_mode.finish(t, self._finishing())
        pos, cond, task = self.step.position, self.step.condition, self.step.task
        self._log_skill("final")
        export_skill(self.folder, pos, cond, task, t.skill.to_dict())
        if t.pre_edit is not None:  # the learned skill as the editor opened on it (K-GUI)
            export_skill(self.folder, pos, cond, task, t.pre_edit.to_dict(), pre_edit=True)

    # -- timer ------------------------------------------------------------------------------------
    def elapsed(self, at: float | None = None) -> float:
        """Teaching time spent in the current condition (pauses excluded)."""
        if self.phase != "teaching":
            return self.timer.elapsed_before
        return self.timer.elapsed(self.now() if at is None else at)

    @contextlib.contextmanager
    def unless_busy(self):
        """Hold the runner and yield True, or yield False at once if another thread holds it (it
        is learning after a demonstration, say): a front end's drawing loop then goes on without it."""
        got = self._lock.acquire(blocking=False)
        try:
            yield got
        finally:
            if got:
                self._lock.release()

    def tick(self) -> list[Notice]:
        """Advance the clocks: the physical world, the teaching timer (ticks, the warning, the lock, which
        ends the condition); returns the notices this caused. Front ends call it every frame."""
        with critical(), self._lock:
            start = len(self._notices)
            self._advance()
            return self._notices[start:]

    def _advance(self) -> None:
        if not self.done:
            self.world.advance(self.now())
        if self.done or self.phase != "teaching":
            return
        c = self.step.condition
        for rec in self.timer.advance(self.now()):
            self._log(TimerRecord.of(t_mono=rec.t_mono, event=rec.event, condition=c, elapsed_s=rec.elapsed_s,
                                     remaining_s=rec.remaining_s))
            if rec.event == "warning":
                left = rec.remaining_s
                self._notify("warning", {"remaining_s": left,
                                         "text": f"{time_phrase(left)} left: please finish teaching"})
            elif rec.event == "locked":
                self._notify("locked", {"condition": c})
                self._exit_and_advance()

    def _pause(self, text: str) -> None:
        if self.phase != "teaching" or self.timer.paused:
            raise EventRejected("pause is for the teaching timer (and it is not already paused)")
        el = self.timer.pause(self.now())
        self._log(ExperimenterRecord.of(event="pause", text=text))
        self._log(TimerRecord.of(event="paused", condition=self.step.condition, elapsed_s=el,
                                 remaining_s=self.timer.remaining(el)))
        self._notify("paused", {"elapsed_s": el})

    def _resume(self, text: str) -> None:
        if self.phase != "teaching" or not self.timer.paused:
            raise EventRejected("the teaching timer is not paused")
        self.timer.resume(self.now())
        el = self.timer.elapsed_before
        self._log(ExperimenterRecord.of(event="resume", text=text))
        self._log(TimerRecord.of(event="resumed", condition=self.step.condition, elapsed_s=el,
                                 remaining_s=self.timer.remaining(el)))
        self._notify("resumed", {"elapsed_s": el})

    # -- events -----------------------------------------------------------------------------------
    def handle(self, event: Any) -> list[Notice]:
        """Apply one participant or experimenter event (study.session.events): log it and return the
        notices it caused, or raise EventRejected (nothing logged) when it is not allowed now."""
        with critical(), self._lock:
            if self.done:
                raise EventRejected("the session is over")
            start = len(self._notices)
            step_before = self.step_i
            self._advance()
            if self.done:
                raise EventRejected("the session is over")
            if self.step_i != step_before and isinstance(event, Next):
                # the time limit ended teaching just before this Next arrived: it was meant for the
                # teaching phase, and must not also skip the survey that follows
                raise EventRejected(f"teaching time is over: teaching ended on its own; now {self.phase}")
            handler = HANDLERS.get(type(event))
            if handler is None:
                raise EventRejected(f"unknown event {event!r}")
            handler(self, event)
            return self._notices[start:]

    def _on_next(self, ev: Next) -> None:
        self._log(ExperimenterRecord.of(event="next", text=self.phase))
        self._exit_and_advance()

    def _on_note(self, ev: Note) -> None:
        self._log(ExperimenterRecord.of(event="note", text=str(ev.text)))

    def _on_pause(self, ev: Pause) -> None:
        self._pause(ev.text)

    def _on_resume(self, ev: Resume) -> None:
        self._resume(ev.text)

    def _on_robot_state(self, ev: RobotState) -> None:
        if self.phase not in TEACHING_PHASES:
            raise EventRejected(f"robot state outside teaching (phase {self.phase})")
        self._log(RobotStateRecord.of(condition=self.step.condition, qpos=finite(ev.qpos, "qpos"),
                                      hand=ev.hand, phase=self.phase))
        self.world.drive(ev.qpos, ev.hand or (self.teaching.demos.hand if self.teaching else None), self.now())

    def _teaching_allowed(self, ev: Any) -> Teaching:
        """The teaching state, if a teaching action is allowed now (else EventRejected)."""
        if self.phase not in TEACHING_PHASES:
            raise EventRejected(f"{type(ev).__name__} is only possible while teaching or practising "
                                f"(phase: {self.phase})")
        if self.timer.locked:
            raise EventRejected(f"teaching time is over ({self.protocol.teaching_limit_s / 60:g} minutes)")
        if self.timer.paused and not (type(ev) in ALLOWED_WHILE_PAUSED and self.teaching.editor_open):
            # the pause stops the clock; teaching while it is stopped would be untimed teaching
            raise EventRejected(PAUSED_MESSAGE)
        return self.teaching

    def _on_kinesthetic(self, ev: Any) -> None:
        t = self._teaching_allowed(ev)
        t.teaching_mode.check(ev, t)  # the mode says whether it takes demonstrations now
        self._kinesthetic(ev)

    def _on_editor(self, ev: Any) -> None:
        t = self._teaching_allowed(ev)
        t.teaching_mode.check(ev, t)
        self._edit(ev)

    def _on_hand(self, ev: HandToggled) -> None:
        t = self._teaching_allowed(ev)
        t.teaching_mode.check(ev, t)  # the editor's hand when it is open, else the demonstration's
        if t.editor_open:
            self._edit(ev)
        else:
            self._kinesthetic(ev)

    def _on_open_editor(self, ev: OpenEditor) -> None:
        t = self._teaching_allowed(ev)
        t.teaching_mode.check(ev, t)
        self._open_editor()

    def _on_preview(self, ev: PreviewRequest) -> None:
        t = self._teaching_allowed(ev)
        self.previewer.check()
        t.teaching_mode.before_preview(t, self._finishing())
        skill = t.skill
        req = self.previewer.request(skill, {**self._ctx(), "phase": self.phase}, ev.seed)
        self._log(PreviewRecord.of(**req))
        self._notify("preview_started", {"request_id": req["request_id"], "skill_hash": req["skill_hash"]})
        self.previewer.start(skill, req)

    def _on_survey_answer(self, ev: SurveyAnswer) -> None:
        if self.phase not in SURVEY_PHASES:
            raise EventRejected(f"no survey now (phase: {self.phase})")
        questions = questions_for(self.protocol, self.step)
        found = [(inst, q) for inst, q in questions if q.id == ev.question_id]
        if not found:
            ids = ", ".join(q.id for _, q in questions)
            raise EventRejected(f"no question {ev.question_id!r} in this survey (questions: {ids})")
        inst, q = found[0]
        try:
            answer = survey.validate_answer(q, ev.answer)
        except ValueError as e:
            raise EventRejected(str(e)) from None
        self._log_answer(inst, q, answer)

    def _log_answer(self, inst: str, q: survey.Question, answer: Any) -> None:
        self.answers[q.id] = answer
        self._log(SurveyRecord.of(instrument=inst, condition=self.step.condition if self.phase == "survey" else None,
                                  position=self.step.position, question_id=q.id, question=q.text,
                                  answer=answer, phase=self.phase))

    # -- teaching: applying the controllers' outcomes ----------------------------------------------
    def _kinesthetic(self, ev: Any) -> None:
        t = self.teaching
        out = K.apply(t.demos, ev)
        t.demos = out.state
        for rec in out.records:
            self._log(KinestheticRecord.of(event=rec.event, condition=self.step.condition,
                                           task=self.step.task, demonstration=rec.demonstration,
                                           phase=self.phase, **rec.fields))
            if rec.event == "demonstration_started":  # the scene is put back for each demonstration
                self.world.reset(self.now())
            elif rec.event == "hand":
                self.world.set_hand(t.demos.hand, self.now())
        if out.ended:
            self._learn()

    def _learn_method(self) -> str:
        """The condition's learn_method where the protocol sets one, else the runner's."""
        try:
            method = self.protocol.condition(self.step.condition).learn_method if self.step.condition else "paper"
        except KeyError:
            method = "paper"
        return method if method != "paper" else self.learn_method

    def _learn(self) -> None:
        t = self.teaching
        if not t.demos.done:
            return
        try:
            skill = K.learn(t.demos.done, method=self._learn_method(), name=t.skill.name, task=self.step.task)
        except ValueError as e:
            self._log(ExperimenterRecord.of(event="note", text=f"learning failed: {e}"))
            return
        if skill.content_hash() != t.learned.content_hash() or not t.learned.keyframes:
            t.learned = skill
            self._log_skill("learned")

    def _finishing(self) -> M.Finishing:
        """What a mode may ask of this runner (learn, open the editor): study.session.modes."""
        return M.Finishing(learn=self._learn, open_editor=self._open_editor)

    def _open_editor(self) -> None:
        t = self.teaching
        if t.demos.current is not None:
            self._kinesthetic(DemonstrationEnded())
        else:
            self._learn()
        t.editor, t.pre_edit = E.Editor(t.learned), t.learned
        self._log_skill("pre_edit")

    def default_keyframe(self) -> CKeyframe:
        """The GUI's new c-keyframe for this step's task (see teaching.editor.default_keyframe)."""
        return E.default_keyframe(self.step.task)

    def _edit(self, ev: Any) -> None:
        t = self.teaching
        if not t.editor_open:
            if type(ev) is GuiUndo:  # K-GUI before the editor: nothing was edited
                raise EventRejected("nothing to undo: no GUI edit of this skill yet")
            self._open_editor()  # K-GUI: the first edit opens the editor
        out = E.apply(t.editor, ev, default=self.default_keyframe(), kgui=t.teaching_mode.opens_editor)
        t.editor = out.state
        self._log(GuiRecord.of(condition=self.step.condition, task=self.step.task, phase=self.phase,
                               **out.record()))
        if out.skill_changed:
            self._log_skill("edit")

    def _log_skill(self, reason: str) -> None:
        skill = self.teaching.skill
        d = skill.to_dict()
        self._log(SkillRecord.of(reason=reason, **self._ctx(), skill=d, skill_hash=skill.content_hash(),
                                 phase=self.phase))
        self._notify("skill", {"reason": reason, "skill": d})

    # -- previews ---------------------------------------------------------------------------------
    def _preview_planned(self, req: dict, plan: dict) -> None:
        """The plan exists and is being executed: a front end may start moving the arm (not logged:
        the result record holds the plan and its execution)."""
        if not self._closed:
            self._notify("preview_planned", {"request_id": req["request_id"], "plan": plan})

    def _preview_done(self, req: dict, result: dict) -> None:
        with self._lock:
            self.previewer.finish()
            if self._closed:
                return
            msg = {"event": "result", "condition": req["condition"], "position": req["position"],
                   "task": req["task"], "skill_hash": req["skill_hash"], "request_id": req["request_id"],
                   **result, "phase": req["phase"]}
            self._log(PreviewRecord.of(**msg))
            self._notify("preview_result", dict(msg))

    def wait_preview(self, timeout: float | None = None) -> None:
        """Block until a background preview finishes (tests and scripted front ends)."""
        self.previewer.wait(timeout)

    # -- views ------------------------------------------------------------------------------------
    def instructions(self) -> str:
        """The text the participant reads in the current phase (from the protocol)."""
        return V.instructions(self)

    def view(self) -> V.View:
        """Everything a front end draws, as a frozen View that reads as a dict too (study.session.view):
        phase, mode, skill, timer, editor, the mode's capabilities."""
        return V.build_view(self)

    def close(self) -> None:
        """Stop live feedback and close the log segment (idempotent); an unfinished session resumes later."""
        with critical(), self._lock:
            if self._closed:
                return
            self._closed = True
            self.feedback.close()
            self._writer.close()

    def __enter__(self) -> "Runner":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: The handler of each event type (no isinstance chains: a new event type is one entry here).
HANDLERS: dict[type, Callable[[Runner, Any], None]] = {
    Next: Runner._on_next, Note: Runner._on_note, Pause: Runner._on_pause, Resume: Runner._on_resume,
    SurveyAnswer: Runner._on_survey_answer, RobotState: Runner._on_robot_state,
    **{t: Runner._on_kinesthetic for t in KIN_EVENTS}, **{t: Runner._on_editor for t in GUI_EVENTS},
    HandToggled: Runner._on_hand, OpenEditor: Runner._on_open_editor, PreviewRequest: Runner._on_preview,
    **FEEDBACK_HANDLERS,
}
