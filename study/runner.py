"""The session runner (facade): the study's state machine, its timers, its log and its checkpoints.

The parts live in study/session/ (one job each): steps.py (the phases of a participant),
phases.py (the phase machine: `Runner`, events dispatched from a table), timer.py, teaching/
kinesthetic.py and teaching/editor.py (pure controllers), preview.py, resume.py, view.py,
events.py (the vocabulary below). This module keeps the public names (contract C1).

Front ends (the browser, `study.simulated`, `study.terminal`) drive it with typed events; the
runner decides what is allowed, logs everything (docs/log-format.md) and says what changed.

Phases, in order::

    introduction
    for each condition in the participant's counterbalanced order (position 1, 2, 3):
        practice   (the practice task, this condition's mode, untimed)
        teaching   (this position's task, timed: warning at timing.warning_s, lock at timing.teaching_limit_s)
        survey     (the protocol's after-condition instruments, e.g. difficulty)
    final_survey   (e.g. preference and comments)
    done

Public API (everything a front end needs)::

    runner = Runner(protocol, "P01", root="sessions", resume=False,
                    clock=time.monotonic, wall=time.time,
                    preview="thread",          # "thread" (background planning), "sync", or "off"
                    simulated=None,            # teacher parameters (dict) for simulated sessions
                    order=None,                # force a condition order (else counterbalanced)
                    assignment=None,           # a level and order decided beforehand (study.schedule.
                                               #   assign_in_turn), recorded as given
                    learn_method="paper",      # ckf.learn method for K and K-GUI
                    background_flush=True)     # the log's 0.5 s flusher thread
    # protocol: a study.protocol.Protocol, a path to a TOML file, or None (protocols/kurenkov2015.toml)
    # Raises SessionExists if the participant already has data (and resume=False), SessionInUse
    # (a SessionExists) if another process has the participant's session open,
    # NothingToResume if resume=True but there is no log / the session is complete,
    # study.ids.InvalidParticipantId for a bad id.

    notices = runner.handle(event)   # apply one event; returns [Notice]; raises EventRejected
    notices = runner.tick()          # advance timers (call a few times a second; events do it too)
    runner.view()                    # View (study.session.view: frozen, attributes, and read as a
                                     #   dict: v["phase"], v.get(...), dict(v)): phase, condition,
                                     #   mode, position, task, instructions,
                                     #   elapsed_s, remaining_s, warned, locked, paused, skill (dict),
                                     #   selected, demonstrations (count), demonstration_keyframes (the
                                     #   completed ones: [[{position, orientation, hand}]]),
                                     #   current_demonstration (its keyframes, or None), editor_open,
                                     #   questions (list of dicts), answers, preview_pending, done,
                                     #   can_undo (GuiUndo would restore an earlier skill), and the
                                     #   mode's capabilities: demonstrates, edits, can_demonstrate,
                                     #   editing, can_open_editor (study.session.modes)
    runner.subscribe(fn)             # fn(notice) for every notice, incl. background preview results
    runner.phase, runner.done, runner.folder, runner.assignment, runner.skill, runner.segment,
    runner.participant, runner.protocol, runner.step (Step(phase, position, condition, task)), runner.steps
    runner.elapsed()                 # teaching seconds spent (pauses excluded); runner.now(): session clock
    runner.instructions()            # the text to show/read for the current phase
    runner.default_keyframe()        # the CKeyframe a GuiCreate without values makes
    runner.wait_preview(timeout)     # block until a background preview is done (tests, scripts)
    with runner.unless_busy() as free:  # hold the runner, or free=False at once if another thread
        ...                          #   does (learning): a drawing loop goes on without it
    runner.close()                   # flush and close the log (also done on reaching "done")

Events (dataclasses below): Next, KeyframeRecorded(position, orientation, hand=None, qpos=None),
DemonstrationStarted, DemonstrationEnded, DemonstrationDiscarded, HandToggled(hand=None, index=None),
GuiCreate(center=None, half_extents=None, rotation=None, orientation=None, hand=None, index=None),
GuiMove(center, index=None), GuiRotate(rotation=None, orientation=None, index=None),
GuiResize(half_extents, index=None, center=None), GuiDelete(index=None), GuiReorder(index, to_index),
GuiSelect(index), GuiUndo, GuiAddOrientation(index=None, orientation=None),
GuiRemoveOrientation(index=None, orientation_index=None), GuiSelectOrientation(orientation_index, index=None),
OpenEditor, PreviewRequest(seed=None), SurveyAnswer(question_id, answer),
Pause, Resume, Note(text), RobotState(qpos, hand=None).
Gui* events with index=None act on the selected c-keyframe. Events that make no sense in the
current phase or mode raise `EventRejected` (a ValueError) with the reason; nothing is logged.
While the experimenter has paused the teaching timer, teaching actions (kinesthetic, editor
changes, OpenEditor, PreviewRequest) are rejected too (`PAUSED_MESSAGE`): the pause stops the
clock, so teaching during it would be untimed. GuiSelect (in an open editor), RobotState, Note
and Next still work.
A Next that arrives just after the lock ended teaching is rejected, so it cannot also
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

from study.session.events import (GUI_EVENTS, KIN_EVENTS, PAUSED_MESSAGE, DemonstrationDiscarded,
                                  DemonstrationEnded, DemonstrationStarted, EventRejected, GuiAddOrientation,
                                  GuiCreate, GuiDelete, GuiRemoveOrientation, GuiSelectOrientation,
                                  GuiMove, GuiReorder, GuiResize, GuiRotate, GuiSelect, GuiUndo, HandToggled,
                                  KeyframeRecorded, Next, Note, Notice, NothingToResume, OpenEditor, Pause,
                                  PreviewRequest, Resume, RobotState, SessionExists, SessionInUse, SurveyAnswer)
from study.session.phases import DEFAULT_HALF_EXTENT, DOWN, HANDLERS, Runner, software_versions
from study.session.steps import Step, build_steps

__all__ = [
    "Runner", "Next", "KeyframeRecorded", "DemonstrationStarted", "DemonstrationEnded", "DemonstrationDiscarded",
    "HandToggled", "GuiCreate", "GuiMove", "GuiRotate", "GuiResize", "GuiDelete", "GuiReorder", "GuiSelect",
    "GuiUndo", "GuiAddOrientation", "GuiRemoveOrientation", "GuiSelectOrientation", "OpenEditor", "PreviewRequest", "SurveyAnswer", "Pause", "Resume", "Note", "RobotState", "Notice",
    "EventRejected", "SessionExists", "SessionInUse", "NothingToResume", "PAUSED_MESSAGE", "GUI_EVENTS",
    "KIN_EVENTS", "HANDLERS", "DEFAULT_HALF_EXTENT", "DOWN", "Step", "build_steps", "software_versions",
]
