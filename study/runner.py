"""The session runner: the study's state machine, its timers, its log and its checkpoints.

Front ends (the browser, `study.simulated`, `study.terminal`) drive it with typed events; the
runner decides what is allowed, logs everything (docs/log-format.md) and says what changed.

Phases, in order::

    introduction
    for each condition in the participant's counterbalanced order (position 1, 2, 3):
        practice   (the practice task, this condition's mode, untimed)
        teaching   (this position's task, timed: warning at 9 min, locked at 10 min)
        survey     (the protocol's after-condition instruments, e.g. difficulty)
    final_survey   (e.g. preference and comments)
    done

Public API (everything a front end needs)::

    runner = Runner(protocol, "P01", root="sessions", resume=False,
                    clock=time.monotonic, wall=time.time,
                    preview="thread",          # "thread" (background planning), "sync", or "off"
                    simulated=None,            # teacher parameters (dict) for simulated sessions
                    order=None,                # force a condition order (else counterbalanced)
                    learn_method="paper",      # ckf.learn method for K and K-GUI
                    background_flush=True)     # the log's 0.5 s flusher thread
    # protocol: a study.protocol.Protocol, a path to a TOML file, or None (protocols/kurenkov2015.toml)
    # Raises SessionExists if the participant already has data (and resume=False), SessionInUse
    # (a SessionExists) if another process has the participant's session open,
    # NothingToResume if resume=True but there is no log / the session is complete,
    # study.ids.InvalidParticipantId for a bad id.

    notices = runner.handle(event)   # apply one event; returns [Notice]; raises EventRejected
    notices = runner.tick()          # advance timers (call a few times a second; events do it too)
    runner.view()                    # dict: phase, condition, mode, position, task, instructions,
                                     #   elapsed_s, remaining_s, warned, locked, paused, skill (dict),
                                     #   selected, demonstrations (count), demonstration_keyframes (the
                                     #   completed ones: [[{position, orientation, hand}]]),
                                     #   current_demonstration (its keyframes, or None), editor_open,
                                     #   questions (list of dicts), answers, preview_pending, done,
                                     #   can_undo (GuiUndo would restore an earlier skill)
    runner.subscribe(fn)             # fn(notice) for every notice, incl. background preview results
    runner.phase, runner.done, runner.folder, runner.assignment, runner.skill, runner.segment,
    runner.participant, runner.protocol, runner.step (Step(phase, position, condition, task)), runner.steps
    runner.elapsed()                 # teaching seconds spent (pauses excluded); runner.now(): session clock
    runner.instructions()            # the text to show/read for the current phase
    runner.default_keyframe()        # the CKeyframe a GuiCreate without values makes
    runner.wait_preview(timeout)     # block until a background preview is done (tests, scripts)
    runner.close()                   # flush and close the log (also done on reaching "done")

Events (dataclasses below): Next, KeyframeRecorded(position, orientation, hand=None, qpos=None),
DemonstrationStarted, DemonstrationEnded, DemonstrationDiscarded, HandToggled(hand=None, index=None),
GuiCreate(center=None, half_extents=None, rotation=None, orientation=None, hand=None, index=None),
GuiMove(center, index=None), GuiRotate(rotation=None, orientation=None, index=None),
GuiResize(half_extents, index=None), GuiDelete(index=None), GuiReorder(index, to_index),
GuiSelect(index), GuiUndo, OpenEditor, PreviewRequest(seed=None), SurveyAnswer(question_id, answer),
Pause, Resume, Note(text), RobotState(qpos, hand=None).
Gui* events with index=None act on the selected c-keyframe. Events that make no sense in the
current phase or mode raise `EventRejected` (a ValueError) with the reason; nothing is logged.
While the experimenter has paused the teaching timer, teaching actions (kinesthetic, editor
changes, OpenEditor, PreviewRequest) are rejected too (`PAUSED_MESSAGE`): the pause stops the
clock, so teaching during it would be untimed. GuiSelect (in an open editor), RobotState, Note
and Next still work.
A Next that arrives just after the 10-minute lock ended teaching is rejected, so it cannot also
skip the survey.

Notice kinds: "phase" (data: the view after entering), "warning", "locked", "skill" (skill dict),
"preview_started", "preview_result" (plan dict or error), "paused", "resumed", "done".

Modes: kinesthetic (K) learns the skill with `ckf.learn.learn_skill` after every completed
demonstration and at the end; gui (G) edits c-keyframes from an empty skill; kgui (KG) takes
demonstrations, then OpenEditor (or the first Gui* event) learns the skill, logs it as
"pre_edit" and opens it for editing. New c-keyframes default to a 5 cm cube at the task area's
centre (in front of the robot) with the hand pointing down.

Checkpoints and resume (see docs/study-runner.md): the log is the checkpoint. `resume=True`
reads every segment, finds the first phase without an exit, and continues there: practice,
introduction and final phases restart; teaching continues with the completed demonstrations,
the last skill snapshot and the teaching time already spent (last /timer tick plus activity
after it); a survey keeps the answers already given. The new segment records "resume" and
"interrupted" (the gap) on /session.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import platform
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from ckf.skill import CKeyframe, Provenance, Skill
from study import survey
from study.counterbalance import Assignment, assign, scan_sessions
from study.ids import validate_participant_id
from study.log import SegmentLocked, SessionWriter, export_skill, read_session, segment_paths
from study.protocol import Protocol, load_protocol, protocol_from_dict

DEFAULT_HALF_EXTENT = 0.025  # the GUI's new c-keyframe: a 5 cm cube
DOWN = (0.0, 1.0, 0.0, 0.0)  # hand pointing down (ckf.tasks.DOWN)
PAUSED_MESSAGE = "Teaching is paused: the experimenter resumes it with Resume."


# -- events ------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Next:
    """Go on: leave the current phase (teaching: finish the condition)."""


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
    hand: str | None = None  # set this state; None toggles
    index: int | None = None  # editor: which c-keyframe (default: selected)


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


@dataclasses.dataclass(frozen=True)
class GuiResize:
    half_extents: Sequence[float]
    index: int | None = None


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


@dataclasses.dataclass(frozen=True)
class SurveyAnswer:
    question_id: str
    answer: Any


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
class RobotState:
    qpos: Sequence[float]
    hand: str | None = None


GUI_EVENTS = (GuiCreate, GuiMove, GuiRotate, GuiResize, GuiDelete, GuiReorder, GuiSelect, GuiUndo)
KIN_EVENTS = (KeyframeRecorded, DemonstrationStarted, DemonstrationEnded, DemonstrationDiscarded)


@dataclasses.dataclass(frozen=True)
class Notice:
    kind: str
    data: dict = dataclasses.field(default_factory=dict)


class EventRejected(ValueError):
    """An event not allowed now (wrong phase or mode, teaching locked, bad values)."""


class SessionExists(RuntimeError):
    """The participant already has data; the message offers --resume."""


class SessionInUse(SessionExists):
    """The participant's session is open in another process (its log segment is locked)."""


class NothingToResume(RuntimeError):
    pass


@dataclasses.dataclass(frozen=True)
class Step:
    phase: str
    position: int | None = None
    condition: str | None = None
    task: str | None = None


def build_steps(protocol: Protocol, order: Sequence[str]) -> list[Step]:
    steps = [Step("introduction")]
    for i, cid in enumerate(order):
        task = protocol.tasks[i]
        steps += [Step("practice", i + 1, cid, protocol.practice_task), Step("teaching", i + 1, cid, task),
                  Step("survey", i + 1, cid, task)]
    return steps + [Step("final_survey"), Step("done")]


def software_versions() -> dict:
    out = {"python": platform.python_version()}
    for mod in ("ckf_study", "mujoco", "mcap", "numpy", "sklearn", "ompl"):
        try:
            from importlib.metadata import version
            out[mod] = version({"ckf_study": "ckf-study", "sklearn": "scikit-learn"}.get(mod, mod))
        except Exception:
            pass
    return out


@dataclasses.dataclass
class _Teach:
    """What is being taught in a practice or teaching phase."""

    mode: str
    skill: Skill
    demonstrations: list = dataclasses.field(default_factory=list)  # completed: [[keyframe dict]]
    current: list | None = None
    demo_counter: int = 0
    hand: str = "open"
    editor_open: bool = False
    pre_edit: Skill | None = None
    edited: bool = False
    selected: int | None = None
    undo: list = dataclasses.field(default_factory=list)  # (skill, edited) before each GUI edit


def _finite(values: Any, what: str, n: int | None = None) -> list[float]:
    """`values` as a list of finite floats, else EventRejected (checked before any state changes)."""
    try:
        out = [float(x) for x in values]
    except (TypeError, ValueError):
        raise EventRejected(f"{what}: expected numbers, got {values!r}") from None
    if n is not None and len(out) != n:
        raise EventRejected(f"{what}: expected {n} numbers, got {len(out)}")
    if not all(math.isfinite(x) for x in out):
        raise EventRejected(f"{what}: contains NaN or infinity: {out}")
    return out


def _kf_copy(k: dict) -> dict:
    """A recorded keyframe for `Runner.view()`: a copy, so a front end cannot change the runner's."""
    return {"position": list(k.get("position") or []), "orientation": list(k.get("orientation") or []),
            "hand": k.get("hand")}


class Runner:
    def __init__(self, protocol: Protocol | str | Path | None, participant: str, root: str | Path = "sessions", *,
                 resume: bool = False, clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.time, preview: str = "thread",
                 simulated: dict | None = None, order: Sequence[str] | None = None,
                 learn_method: str = "paper", background_flush: bool = True):
        self.participant = validate_participant_id(participant)
        self.root = Path(root)
        self.folder = self.root / self.participant
        self._clock, self._wall = clock, wall
        if preview not in ("thread", "sync", "off"):
            raise ValueError("preview must be 'thread', 'sync' or 'off'")
        self.preview_mode = preview
        self.learn_method = learn_method
        self._lock = threading.RLock()
        self._listeners: list[Callable[[Notice], None]] = []
        self._notices: list[Notice] = []
        self._preview_thread: threading.Thread | None = None
        self._preview_pending: dict | None = None
        self._preview_count = 0
        self.done = False
        self._closed = False
        # timers (teaching elapsed in session-clock seconds)
        self._elapsed_before = 0.0
        self._run_start: float | None = None
        self._paused = False
        self._resume_paused = False  # set by _restore: the interrupted teaching phase was paused
        self._warned = False
        self._locked = False
        self._next_tick = 0.0
        self._answers: dict[str, Any] = {}
        self._teach: _Teach | None = None

        if resume:
            self._init_resume(protocol, background_flush)
        else:
            self._init_start(protocol, simulated, order, background_flush)
        self._warm_up()

    def _warm_up(self) -> None:
        """Import the learner (scikit-learn) and the planner in the background, so the first
        demonstration or preview does not freeze the session for seconds."""
        mods = []
        if any(c.mode in ("kinesthetic", "kgui") for c in self.protocol.conditions):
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
    def _init_start(self, protocol, simulated, order, background_flush) -> None:
        if self.folder.exists() and any(self.folder.iterdir()):
            what = ", ".join(sorted(p.name for p in self.folder.iterdir())[:4])
            raise SessionExists(
                f"participant {self.participant} already has data in {self.folder} ({what}); nothing was "
                f"changed. To continue that session use --resume; to start a new one choose another id.")
        self.protocol = protocol if isinstance(protocol, Protocol) else load_protocol(protocol)
        p = self.protocol
        if order is not None:
            order = tuple(order)
            if sorted(order) != sorted(p.condition_ids):
                raise ValueError(f"order {order} is not a permutation of {p.condition_ids}")
            self.assignment = Assignment(order, -1, p.tasks, "fixed", 0, ())
        else:
            sessions = scan_sessions(self.root, exclude=self.participant)
            self.assignment = assign(p.condition_ids, p.tasks, sessions, p.counterbalance_method,
                                     p.counterbalance_seed)
        self.steps = build_steps(p, self.assignment.order)
        self._t_offset, self._clock0 = 0.0, self._clock()
        self.simulated = simulated
        self._writer = self._open_writer(background_flush)
        self._log("/session", {"event": "start", "participant": self.participant, "protocol": p.to_dict(),
                               "protocol_path": p.path, "protocol_sha256": p.sha256,
                               "assignment": self.assignment.to_dict(), "software": software_versions(),
                               "simulated": simulated if simulated else False, "segment": 0})
        self.step_i = 0
        self._enter()

    def _open_writer(self, background_flush: bool) -> SessionWriter:
        try:
            return SessionWriter(self.folder, mono=self.now, wall=self._wall, background_flush=background_flush)
        except SegmentLocked as e:
            raise SessionInUse(f"participant {self.participant}'s session is open in another process ({e}); "
                               "nothing was changed. End that session (or wait until it ends), then continue "
                               "it with --resume.") from None

    def _init_resume(self, protocol, background_flush) -> None:
        if not segment_paths(self.folder):
            raise NothingToResume(f"participant {self.participant} has no session log in {self.folder}; "
                                  "start it without --resume")
        log = read_session(self.folder)
        msgs = log.messages
        start = next((m for ch, m in msgs if ch == "/session" and m.get("event") == "start"), None)
        if start is None:
            raise NothingToResume(f"{self.folder}: the log has no session start record (the session was "
                                  "interrupted before its first record was saved), so there is nothing to "
                                  f"resume. Fix: move the folder aside (e.g. to {self.folder.name}.unusable) and "
                                  f"start the participant again without --resume. ({log.report()})")
        if any(ch == "/phase" and m.get("phase") == "done" for ch, m in msgs):
            raise NothingToResume(f"participant {self.participant}'s session is already complete")
        self.protocol = protocol_from_dict(start["protocol"], start.get("protocol_path", ""),
                                           start.get("protocol_sha256", ""))
        if isinstance(protocol, Protocol) and protocol.sha256 and protocol.sha256 != self.protocol.sha256:
            print(f"note: resuming with the protocol stored in the log, not {protocol.path}", file=sys.stderr)
        self.assignment = Assignment.from_dict(start["assignment"])
        self.simulated = start.get("simulated") or None
        self.steps = build_steps(self.protocol, self.assignment.order)
        last_mono = max((float(m["t_mono"]) for _, m in msgs if isinstance(m.get("t_mono"), (int, float))),
                        default=0.0)
        last_wall = max((float(m["t_wall"]) for _, m in msgs if isinstance(m.get("t_wall"), (int, float))),
                        default=0.0)
        exited = {(m.get("phase"), m.get("position")) for ch, m in msgs if ch == "/phase" and m.get("event") == "exit"}
        self.step_i = next(i for i, s in enumerate(self.steps) if (s.phase, s.position) not in exited)
        step = self.steps[self.step_i]
        self._t_offset, self._clock0 = last_mono, self._clock()
        self._writer = self._open_writer(background_flush)
        restored = self._restore(step, msgs)
        self._log("/session", {"event": "resume", "participant": self.participant,
                               "protocol": self.protocol.to_dict(), "protocol_path": self.protocol.path,
                               "protocol_sha256": self.protocol.sha256, "assignment": self.assignment.to_dict(),
                               "software": software_versions(), "simulated": self.simulated or False,
                               "segment": self._writer.segment})
        now_wall = self._wall()
        self._log("/session", {"event": "interrupted", "participant": self.participant,
                               "segment": self._writer.segment,
                               "gap": {"last_t_mono": last_mono, "last_t_wall": last_wall, "resumed_t_wall": now_wall,
                                       "gap_s": max(0.0, now_wall - last_wall), "phase": step.phase,
                                       "condition": step.condition, "position": step.position,
                                       "salvaged": log.salvaged, "log_report": log.report(), **restored}})
        self._enter(resumed=True)

    def _restore(self, step: Step, msgs: list) -> dict:
        """State of the interrupted phase from the log; returns what was restored (for the log)."""
        info: dict[str, Any] = {}
        if step.phase == "teaching":
            c = step.condition
            self._resume_teach = self._replay_teach(step, msgs)
            ticks = [m for ch, m in msgs if ch == "/timer" and m.get("condition") == c]
            elapsed = max((float(m.get("elapsed_s", 0.0)) for m in ticks), default=0.0)
            paused = bool(ticks) and ticks[-1].get("event") == "paused"
            if ticks and not paused:  # activity after the last tick counts as teaching time
                t_last_tick = float(ticks[-1]["t_mono"])
                in_phase = [float(m["t_mono"]) for ch, m in msgs if m.get("condition") == c and ch.startswith(("/teach", "/skill", "/robot", "/preview"))]
                after = [t for t in in_phase if t > t_last_tick]
                if after:
                    elapsed += max(after) - t_last_tick
            self._elapsed_before = min(elapsed, self.protocol.teaching_limit_s)
            self._warned = any(m.get("event") == "warning" for m in ticks)
            t = self._resume_teach
            self._resume_paused = paused
            info.update(teaching_time_s=self._elapsed_before, paused=paused, demonstrations=len(t.demonstrations),
                        demonstration_in_progress_lost=t.current is not None,
                        skill_hash=t.skill.content_hash(), editor_open=t.editor_open)
            t.current = None
        elif step.phase in ("survey", "final_survey"):
            qids = {q.id for _, q in self._questions_for(step)}
            for ch, m in msgs:
                if ch == "/survey" and m.get("condition") == step.condition and m.get("question_id") in qids:
                    self._answers[m["question_id"]] = m.get("answer")
            info["answers_kept"] = sorted(self._answers)
        return info

    def _replay_teach(self, step: Step, msgs: list) -> _Teach:
        t = self._new_teach(step)
        c = step.condition
        started = undoing = False
        for ch, m in msgs:
            if ch == "/phase" and m.get("phase") == "teaching" and m.get("position") == step.position and m.get("event") == "enter":
                started = True
            if not started or m.get("condition") != c or m.get("phase", "teaching") != "teaching":
                continue
            if ch == "/teach/kinesthetic":
                ev = m.get("event")
                if ev == "demonstration_started":
                    t.current = []
                elif ev == "keyframe_recorded" and isinstance(m.get("keyframe"), dict):
                    if t.current is None:
                        t.current = []
                    t.current.append(m["keyframe"])
                elif ev == "demonstration_ended" and t.current is not None:
                    t.demonstrations.append(t.current)
                    t.current = None
                elif ev == "demonstration_discarded":
                    t.current = None
                elif ev == "hand" and m.get("hand") in ("open", "closed"):
                    t.hand = m["hand"]
                if isinstance(m.get("demonstration"), int):
                    t.demo_counter = max(t.demo_counter, m["demonstration"] + 1)
            elif ch == "/teach/gui" and m.get("event") == "undo":
                undoing = True
            elif ch == "/skill" and isinstance(m.get("skill"), dict):
                try:
                    sk = Skill.from_dict(m["skill"], "log")
                except Exception:
                    continue
                if m.get("reason") == "pre_edit":
                    t.pre_edit, t.editor_open = sk, True
                elif m.get("reason") == "edit":
                    if undoing and t.undo:
                        _, t.edited = t.undo.pop()
                    elif sk.content_hash() != t.skill.content_hash():  # (a resume re-logs its snapshot)
                        t.undo.append((t.skill, t.edited))
                        t.edited = True
                    undoing = False
                t.skill = sk
        return t

    # -- plumbing -------------------------------------------------------------------------------
    def subscribe(self, fn: Callable[[Notice], None]) -> None:
        self._listeners.append(fn)

    def _notify(self, kind: str, data: dict | None = None) -> None:
        n = Notice(kind, data or {})
        self._notices.append(n)
        for fn in self._listeners:
            try:
                fn(n)
            except Exception as e:  # a front end's bug must not stop the session
                print(f"warning: notice listener failed: {e!r}", file=sys.stderr)

    def _log(self, channel: str, msg: dict, t_mono: float | None = None) -> dict:
        if t_mono is not None:
            msg = {"t_mono": t_mono, **msg}
        return self._writer.write(channel, msg)

    @property
    def step(self) -> Step:
        return self.steps[self.step_i]

    @property
    def segment(self) -> int:
        """Index of the log segment this run writes (0: session.mcap, k: session.k.mcap)."""
        return self._writer.segment

    @property
    def phase(self) -> str:
        return self.step.phase

    @property
    def skill(self) -> Skill | None:
        return self._teach.skill if self._teach else None

    def _mode(self, step: Step | None = None) -> str | None:
        step = step or self.step
        return self.protocol.condition(step.condition).mode if step.condition else None

    def _ctx(self) -> dict:
        s = self.step
        return {"condition": s.condition, "position": s.position, "task": s.task}

    # -- phases ---------------------------------------------------------------------------------
    def _new_teach(self, step: Step) -> _Teach:
        mode = self._mode(step)
        name = f"{self.participant}_{step.position}_{step.condition}_{step.task}"
        skill = Skill(name, step.task, (), Provenance(kind="created", source=mode, created=Provenance.now()))
        return _Teach(mode=mode, skill=skill, editor_open=(mode == "gui"))

    def _questions_for(self, step: Step) -> list[tuple[str, survey.Question]]:
        scope = "condition" if step.phase == "survey" else "final"
        return [(inst.name, q) for inst in self.protocol.instruments(scope) for q in inst.questions]

    def _enter(self, resumed: bool = False) -> None:
        step = self.step
        extra: dict[str, Any] = {"resumed": True} if resumed else {}
        if step.phase in ("practice", "teaching"):
            resume_teach = getattr(self, "_resume_teach", None)
            self._teach = resume_teach if (resumed and resume_teach is not None and step.phase == "teaching") \
                else self._new_teach(step)
            self._resume_teach = None
        else:
            self._teach = None
        if not resumed:
            self._answers = {}
        # the lock, the warning and a pause belong to the teaching phase they happened in: never
        # carried into the next phase (a locked or paused condition must not lock the next practice)
        self._locked, self._paused = False, False
        if step.phase != "teaching":
            self._warned = False
        if step.phase == "teaching":
            if not resumed:
                self._elapsed_before, self._warned = 0.0, False
            self._run_start = self.now()
            self._next_tick = (int(self._elapsed_before / self.protocol.tick_s) + 1) * self.protocol.tick_s
            extra["teaching_time_s"] = self._elapsed_before
        self._log("/phase", {"event": "enter", "phase": step.phase, **self._ctx(), **extra})
        if resumed and step.phase == "teaching" and self._teach.skill.keyframes:
            # the restored snapshot again, so the new segment is complete; "edit" only if the GUI changed it
            self._log_skill("edit" if self._teach.edited else "learned")
        if resumed and step.phase == "teaching" and self._resume_paused:
            # interrupted while paused: come back paused; the experimenter resumes when ready
            self._pause("the session was interrupted while paused; it resumes paused")
        self._writer.flush(sync=True)
        if step.phase == "done":
            self._log("/session", {"event": "end", "participant": self.participant})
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
            extra = {"teaching_time_s": round(self.elapsed(), 3), "locked": self._locked}
        elif step.phase in ("survey", "final_survey"):
            for inst, q in self._questions_for(step):
                if q.id not in self._answers:  # blank answers are logged as null
                    self._log_answer(inst, q, None)
        elif step.phase == "practice" and self._teach and self._teach.current is not None:
            self._end_demo()
        self._log("/phase", {"event": "exit", "phase": step.phase, **self._ctx(), **extra})
        self.step_i += 1
        self._enter()

    def _finish_teaching(self) -> None:
        t = self._teach
        if t.current is not None:
            self._end_demo()
        if t.mode == "kinesthetic":
            self._learn()
        elif t.mode == "kgui" and not t.editor_open:
            self._open_editor()
        pos, cond, task = self.step.position, self.step.condition, self.step.task
        self._log_skill("final")
        export_skill(self.folder, pos, cond, task, t.skill.to_dict())
        if t.mode == "kgui" and t.pre_edit is not None:
            export_skill(self.folder, pos, cond, task, t.pre_edit.to_dict(), pre_edit=True)

    # -- timers ---------------------------------------------------------------------------------
    def elapsed(self, at: float | None = None) -> float:
        """Teaching time spent in the current condition (pauses excluded)."""
        if self.phase != "teaching":
            return self._elapsed_before
        if self._run_start is None or self._paused or self._locked:
            return self._elapsed_before
        return self._elapsed_before + ((self.now() if at is None else at) - self._run_start)

    def tick(self) -> list[Notice]:
        with self._lock:
            start = len(self._notices)
            self._advance()
            return self._notices[start:]

    def _advance(self) -> None:
        if self.done or self.phase != "teaching" or self._paused or self._locked:
            return
        p = self.protocol
        now = self.now()
        el = self.elapsed(now)
        base = self._run_start - self._elapsed_before  # session time at which elapsed was 0

        def at(e: float) -> float:
            return base + e

        # ticks (one per tick_s boundary, stamped when it was crossed), warning, lock
        while self._next_tick <= min(el, p.teaching_limit_s):
            e = self._next_tick
            if not self._warned and e >= p.warning_s:
                self._warning(at(p.warning_s))
            self._log("/timer", {"event": "tick", "condition": self.step.condition, "elapsed_s": round(e, 3),
                                 "remaining_s": round(p.teaching_limit_s - e, 3)}, t_mono=at(e))
            self._next_tick += p.tick_s
        if not self._warned and el >= p.warning_s:
            self._warning(at(p.warning_s))
        if el >= p.teaching_limit_s:
            self._locked = True
            self._elapsed_before, self._run_start = p.teaching_limit_s, at(p.teaching_limit_s)
            self._log("/timer", {"event": "locked", "condition": self.step.condition,
                                 "elapsed_s": p.teaching_limit_s, "remaining_s": 0.0}, t_mono=at(p.teaching_limit_s))
            self._notify("locked", {"condition": self.step.condition})
            self._exit_and_advance()

    def _warning(self, t: float) -> None:
        self._warned = True
        p = self.protocol
        self._log("/timer", {"event": "warning", "condition": self.step.condition, "elapsed_s": p.warning_s,
                             "remaining_s": p.teaching_limit_s - p.warning_s}, t_mono=t)
        self._notify("warning", {"remaining_s": p.teaching_limit_s - p.warning_s,
                                 "text": f"{(p.teaching_limit_s - p.warning_s) / 60:g} minute(s) left: please finish "
                                         "teaching"})

    # -- events ---------------------------------------------------------------------------------
    def handle(self, event: Any) -> list[Notice]:
        with self._lock:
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
            self._dispatch(event)
            return self._notices[start:]

    def _dispatch(self, ev: Any) -> None:
        phase = self.phase
        if isinstance(ev, Next):
            self._log("/experimenter", {"event": "next", "text": phase})
            self._exit_and_advance()
        elif isinstance(ev, Note):
            self._log("/experimenter", {"event": "note", "text": str(ev.text)})
        elif isinstance(ev, Pause):
            self._pause(ev.text)
        elif isinstance(ev, Resume):
            self._resume(ev.text)
        elif isinstance(ev, SurveyAnswer):
            self._survey_answer(ev)
        elif isinstance(ev, RobotState):
            if phase not in ("practice", "teaching"):
                raise EventRejected(f"robot state outside teaching (phase {phase})")
            self._log("/robot/state", {"condition": self.step.condition, "qpos": _finite(ev.qpos, "qpos"),
                                       "hand": ev.hand, "phase": phase})
        elif isinstance(ev, (*KIN_EVENTS, *GUI_EVENTS, HandToggled, OpenEditor, PreviewRequest)):
            if phase not in ("practice", "teaching"):
                raise EventRejected(f"{type(ev).__name__} is only possible while teaching or practising "
                                    f"(phase: {phase})")
            if self._locked:
                raise EventRejected(f"teaching time is over ({self.protocol.teaching_limit_s / 60:g} minutes)")
            if self._paused and not (isinstance(ev, GuiSelect) and self._teach.editor_open):
                # the pause stops the clock; teaching while it is stopped would be untimed teaching
                raise EventRejected(PAUSED_MESSAGE)
            if isinstance(ev, PreviewRequest):
                self._preview(ev)
            elif isinstance(ev, OpenEditor):
                if self._teach.mode != "kgui":
                    raise EventRejected("OpenEditor is for K-GUI teaching")
                if self._teach.editor_open:
                    raise EventRejected("the editor is already open")
                self._open_editor()
            elif isinstance(ev, HandToggled):
                if self._teach.editor_open:
                    self._gui(ev)
                else:
                    self._kin(ev)
            elif isinstance(ev, KIN_EVENTS):
                self._kin(ev)
            else:
                self._gui(ev)
        else:
            raise EventRejected(f"unknown event {ev!r}")

    def _pause(self, text: str) -> None:
        if self.phase != "teaching" or self._paused:
            raise EventRejected("pause is for the teaching timer (and it is not already paused)")
        now = self.now()
        self._elapsed_before, self._run_start, self._paused = self.elapsed(now), now, True
        self._log("/experimenter", {"event": "pause", "text": text})
        self._log("/timer", {"event": "paused", "condition": self.step.condition, "elapsed_s": self._elapsed_before,
                             "remaining_s": self.protocol.teaching_limit_s - self._elapsed_before})
        self._notify("paused", {"elapsed_s": self._elapsed_before})

    def _resume(self, text: str) -> None:
        if self.phase != "teaching" or not self._paused:
            raise EventRejected("the teaching timer is not paused")
        self._paused, self._run_start = False, self.now()
        self._log("/experimenter", {"event": "resume", "text": text})
        self._log("/timer", {"event": "resumed", "condition": self.step.condition, "elapsed_s": self._elapsed_before,
                             "remaining_s": self.protocol.teaching_limit_s - self._elapsed_before})
        self._notify("resumed", {"elapsed_s": self._elapsed_before})

    # -- surveys --------------------------------------------------------------------------------
    def _survey_answer(self, ev: SurveyAnswer) -> None:
        if self.phase not in ("survey", "final_survey"):
            raise EventRejected(f"no survey now (phase: {self.phase})")
        found = [(inst, q) for inst, q in self._questions_for(self.step) if q.id == ev.question_id]
        if not found:
            ids = ", ".join(q.id for _, q in self._questions_for(self.step))
            raise EventRejected(f"no question {ev.question_id!r} in this survey (questions: {ids})")
        inst, q = found[0]
        try:
            answer = survey.validate_answer(q, ev.answer)
        except ValueError as e:
            raise EventRejected(str(e)) from None
        self._log_answer(inst, q, answer)

    def _log_answer(self, inst: str, q: survey.Question, answer: Any) -> None:
        self._answers[q.id] = answer
        self._log("/survey", {"instrument": inst, "condition": self.step.condition if self.phase == "survey" else None,
                              "position": self.step.position, "question_id": q.id, "question": q.text,
                              "answer": answer})

    # -- kinesthetic ----------------------------------------------------------------------------
    def _kin_log(self, event: str, **fields: Any) -> None:
        t = self._teach
        self._log("/teach/kinesthetic", {"event": event, "condition": self.step.condition, "task": self.step.task,
                                         "demonstration": t.demo_counter - 1 if t.current is not None else None,
                                         "phase": self.phase, **fields})

    def _kin(self, ev: Any) -> None:
        t = self._teach
        if t.mode == "gui":
            raise EventRejected("GUI teaching has no demonstrations")
        if t.editor_open:
            raise EventRejected("the K-GUI editor is open: demonstrations are over")
        if isinstance(ev, DemonstrationStarted):
            if t.current is not None:
                raise EventRejected("a demonstration is already in progress")
            self._start_demo()
        elif isinstance(ev, KeyframeRecorded):
            hand = ev.hand or t.hand
            if hand not in ("open", "closed"):
                raise EventRejected(f"hand must be 'open' or 'closed', got {hand!r}")
            kf = {"position": _finite(ev.position, "keyframe position", 3),
                  "orientation": _finite(ev.orientation, "keyframe orientation (w-x-y-z)", 4), "hand": hand}
            qpos = _finite(ev.qpos, "qpos") if ev.qpos is not None else None
            if t.current is None:  # only once the keyframe is known to be good
                self._start_demo()
            t.current.append(kf)
            self._kin_log("keyframe_recorded", keyframe=kf, qpos=qpos, hand=hand)
        elif isinstance(ev, DemonstrationEnded):
            if t.current is None:
                raise EventRejected("no demonstration in progress")
            self._end_demo()
        elif isinstance(ev, DemonstrationDiscarded):
            if t.current is None:
                raise EventRejected("no demonstration in progress")
            self._kin_log("demonstration_discarded", keyframes=len(t.current))
            t.current = None
        elif isinstance(ev, HandToggled):
            hand = ev.hand or ("closed" if t.hand == "open" else "open")
            if hand not in ("open", "closed"):
                raise EventRejected(f"hand must be 'open' or 'closed', got {hand!r}")
            t.hand = hand
            self._kin_log("hand", hand=t.hand)

    def _start_demo(self) -> None:
        t = self._teach
        t.current = []
        t.demo_counter += 1
        self._kin_log("demonstration_started")

    def _end_demo(self) -> None:
        t = self._teach
        self._kin_log("demonstration_ended", keyframes=len(t.current))
        if t.current:
            t.demonstrations.append(t.current)
        t.current = None
        self._learn()

    def _learn(self) -> None:
        t = self._teach
        if not t.demonstrations:
            return
        from ckf.learn import learn_skill
        try:
            skill = learn_skill(t.demonstrations, method=self.learn_method, name=t.skill.name, task=self.step.task)
        except ValueError as e:
            self._log("/experimenter", {"event": "note", "text": f"learning failed: {e}"})
            return
        if skill.content_hash() != t.skill.content_hash() or not t.skill.keyframes:
            t.skill = skill
            self._log_skill("learned")

    def _open_editor(self) -> None:
        t = self._teach
        if t.current is not None:
            self._end_demo()
        else:
            self._learn()
        t.editor_open, t.pre_edit = True, t.skill
        self._log_skill("pre_edit")

    def _log_skill(self, reason: str) -> None:
        t = self._teach
        d = t.skill.to_dict()
        self._log("/skill", {"reason": reason, **self._ctx(), "skill": d, "skill_hash": t.skill.content_hash(),
                             "phase": self.phase})
        self._notify("skill", {"reason": reason, "skill": d})

    # -- GUI editor -----------------------------------------------------------------------------
    def default_keyframe(self) -> CKeyframe:
        """The GUI's new c-keyframe: a 5 cm cube in front of the robot, hand pointing down."""
        center, orientation = (0.45, 0.0, 0.1), DOWN
        try:
            from ckf import tasks as ckf_tasks
            spec = ckf_tasks.get_task(self.step.task)
            center = tuple(spec.area_center)
            orientation = tuple(getattr(ckf_tasks, "DOWN", DOWN))
        except Exception:
            pass
        return CKeyframe(center, (1.0, 0.0, 0.0, 0.0), (DEFAULT_HALF_EXTENT,) * 3, orientation, "open")

    def _gui(self, ev: Any) -> None:
        t = self._teach
        if t.mode == "kinesthetic":
            raise EventRejected("kinesthetic teaching has no editor")
        if isinstance(ev, GuiUndo):
            self._undo()
            return
        if not t.editor_open:  # K-GUI: the first edit opens the editor
            self._open_editor()
        kfs = list(t.skill.keyframes)

        def idx(i: int | None) -> int:
            i = t.selected if i is None else i
            if i is None or not 0 <= i < len(kfs):
                raise EventRejected(f"no c-keyframe {i!r} (there are {len(kfs)}; select one first)")
            return i

        try:
            if isinstance(ev, GuiSelect):
                if ev.index is not None:
                    idx(ev.index)
                t.selected = ev.index
                self._gui_log("selected", ev.index, kfs[ev.index] if ev.index is not None else None)
                return
            if isinstance(ev, GuiCreate):
                d = self.default_keyframe()
                kf = CKeyframe(ev.center if ev.center is not None else d.center,
                               ev.rotation if ev.rotation is not None else d.rotation,
                               ev.half_extents if ev.half_extents is not None else d.half_extents,
                               ev.orientation if ev.orientation is not None else d.orientation,
                               ev.hand or d.hand)
                i = len(kfs) if ev.index is None else max(0, min(ev.index, len(kfs)))
                kfs.insert(i, kf)
                t.selected, event = i, "created"
            elif isinstance(ev, GuiMove):
                i = idx(ev.index)
                kfs[i], event = kfs[i].replace(center=ev.center), "moved"
            elif isinstance(ev, GuiRotate):
                i = idx(ev.index)
                ch = {}
                if ev.rotation is not None:
                    ch["rotation"] = ev.rotation
                if ev.orientation is not None:
                    ch["orientation"] = ev.orientation
                if not ch:
                    raise EventRejected("GuiRotate needs a rotation or an orientation")
                kfs[i], event = kfs[i].replace(**ch), "rotated"
            elif isinstance(ev, GuiResize):
                i = idx(ev.index)
                kfs[i], event = kfs[i].replace(half_extents=ev.half_extents), "resized"
            elif isinstance(ev, GuiDelete):
                i = idx(ev.index)
                del kfs[i]
                t.selected, event = None, "deleted"
            elif isinstance(ev, GuiReorder):
                i = idx(ev.index)
                j = ev.to_index
                if not 0 <= j < len(kfs):
                    raise EventRejected(f"cannot move c-keyframe to position {j} (there are {len(kfs)})")
                kfs.insert(j, kfs.pop(i))
                t.selected, event = j, "reordered"
            elif isinstance(ev, HandToggled):
                i = idx(ev.index)
                hand = ev.hand or ("closed" if kfs[i].hand == "open" else "open")
                kfs[i], event = kfs[i].replace(hand=hand), "hand_toggled"
            else:
                raise EventRejected(f"unknown GUI event {ev!r}")
        except ValueError as e:  # SkillFormatError from CKeyframe validation
            if isinstance(e, EventRejected):
                raise
            raise EventRejected(str(e)) from None
        t.undo.append((t.skill, t.edited))
        if t.mode == "kgui" and not t.edited:
            t.skill = t.skill.edited(kfs, source="gui")
        else:
            t.skill = t.skill.replace(keyframes=tuple(kfs))
        t.edited = True
        shown = i if event != "deleted" else None
        self._gui_log(event, i, kfs[shown] if shown is not None else None,
                      to_index=ev.to_index if isinstance(ev, GuiReorder) else None)
        self._log_skill("edit")

    def _undo(self) -> None:
        t = self._teach
        if not t.undo:
            raise EventRejected("nothing to undo: no GUI edit of this skill yet")
        t.skill, t.edited = t.undo.pop()
        if t.selected is not None and t.selected >= len(t.skill.keyframes):
            t.selected = None
        self._gui_log("undo", None, None, skill=t.skill.to_dict())
        self._log_skill("edit")

    def _gui_log(self, event: str, index: int | None, kf: CKeyframe | None, to_index: int | None = None,
                 **extra: Any) -> None:
        msg = {"event": event, "condition": self.step.condition, "task": self.step.task, "index": index,
               "keyframe": kf.to_dict() if kf is not None else None, "phase": self.phase, **extra}
        if to_index is not None:
            msg["to_index"] = to_index
        self._log("/teach/gui", msg)

    # -- preview ----------------------------------------------------------------------------------
    def _preview(self, ev: PreviewRequest) -> None:
        if self.preview_mode == "off":
            raise EventRejected("preview is turned off for this session")
        if self._preview_pending is not None:
            raise EventRejected("a preview is already being planned")
        t = self._teach
        if t.mode == "kgui" and not t.editor_open:
            self._open_editor()
        skill = t.skill
        self._preview_count += 1
        seed = ev.seed if ev.seed is not None else int(
            hashlib.sha256(f"{self.participant}:{self._preview_count}".encode()).hexdigest()[:8], 16)
        req = {"event": "request", **self._ctx(), "skill_hash": skill.content_hash(),
               "request_id": self._preview_count, "seed": seed, "phase": self.phase}
        self._log("/preview", req)
        self._preview_pending = req
        self._notify("preview_started", {"request_id": self._preview_count, "skill_hash": req["skill_hash"]})
        if self.preview_mode == "sync":
            self._run_preview(skill, req)
        else:
            self._preview_thread = threading.Thread(target=self._run_preview, args=(skill, req), daemon=True,
                                                    name="preview")
            self._preview_thread.start()

    def _run_preview(self, skill: Skill, req: dict) -> None:
        t0 = time.perf_counter()
        plan_dict, error = None, None
        if not skill.keyframes:
            error = "the skill has no c-keyframes yet"
        else:
            try:
                from ckf.planning import plan_skill
                plan = plan_skill(skill, req["task"], seed=req["seed"])
                plan_dict = plan.to_dict()
            except ImportError as e:
                error = f"planning is not available: {e}"
            except Exception as e:  # a planner failure is reported, never fatal to the session
                error = f"{type(e).__name__}: {e}"
        with self._lock:
            self._preview_pending = None
            if self._closed:
                return
            msg = {"event": "result", "condition": req["condition"], "position": req["position"],
                   "task": req["task"], "skill_hash": req["skill_hash"], "request_id": req["request_id"],
                   "plan": plan_dict, "error": error, "planning_time_s": round(time.perf_counter() - t0, 4),
                   "phase": req["phase"]}
            self._log("/preview", msg)
            self._notify("preview_result", {k: v for k, v in msg.items() if k not in ("t_mono", "t_wall")})

    def wait_preview(self, timeout: float | None = None) -> None:
        """Block until a background preview finishes (tests and scripted front ends)."""
        th = self._preview_thread
        if th is not None:
            th.join(timeout)

    # -- views ------------------------------------------------------------------------------------
    def instructions(self) -> str:
        s, p = self.step, self.protocol
        if s.phase == "introduction":
            return p.introduction
        if s.phase == "practice":
            return f"{p.practice_description}\n\n{p.practice_instructions.get(self._mode(), '')}".strip()
        if s.phase == "teaching":
            c = p.condition(s.condition)
            return f"{p.task_descriptions.get(s.task, s.task)}\n\n{c.instructions}".strip()
        if s.phase in ("survey", "final_survey"):
            return "Please answer the questions."
        return "Thank you: the session is complete."

    def view(self) -> dict:
        s, t = self.step, self._teach
        lim = self.protocol.teaching_limit_s
        el = self.elapsed() if s.phase == "teaching" else 0.0
        return {
            "participant": self.participant, "phase": s.phase, "condition": s.condition, "mode": self._mode(),
            "position": s.position, "task": s.task, "order": list(self.assignment.order),
            "instructions": self.instructions(),
            "elapsed_s": el, "remaining_s": max(0.0, lim - el) if s.phase == "teaching" else None,
            "warned": self._warned, "locked": self._locked, "paused": self._paused,
            "skill": t.skill.to_dict() if t else None, "selected": t.selected if t else None,
            "editor_open": t.editor_open if t else False, "can_undo": bool(t and t.undo),
            "demonstrations": len(t.demonstrations) if t else 0,
            "demonstration_keyframes": [[_kf_copy(k) for k in d] for d in t.demonstrations] if t else [],
            "current_demonstration": [_kf_copy(k) for k in t.current] if t and t.current is not None else None,
            "hand": t.hand if t else None,
            "questions": [{"instrument": inst, **q.to_dict()} for inst, q in self._questions_for(s)]
            if s.phase in ("survey", "final_survey") else [],
            "answers": dict(self._answers), "preview_pending": self._preview_pending is not None,
            "done": self.done,
        }

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.close()

    def __enter__(self) -> "Runner":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
