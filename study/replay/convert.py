"""Convert a session's MCAP log (docs/log-format.md) into a Rerun recording (docs/replay.md).

`convert(session, save=..., spawn=..., t_from=..., t_to=...)` reads the log once as a
`study.log.SessionHistory` (all resume segments, salvaging a truncated file), takes every study
constant (the teaching limit, the number of conditions) from the protocol the session recorded,
and logs the history's typed records, on the timelines `session` (t_mono, a duration) and
`wall_clock` (t_wall, a timestamp):

  world/table/...                  the fixed scene (table, floor), static
  world/robot/<body>               robot links: Transform3D per /robot/state sample (forward
                                   kinematics), the body's meshes/primitives static underneath
  world/<stage>/objects/<name>     the task's objects; <stage> is `<position>_<condition>_<task>`
                                   (or the task, e.g. `practice`); cleared when the stage changes
  world/<stage>/demos/<d>/...      recorded keyframes (Points3D), orientation arrows, demo path
  world/<stage>/skill/boxes        the c-keyframe boxes (Boxes3D, one row per /skill snapshot or
                   /orientation    /teach/gui event) and the hand orientation arrows
  world/<stage>/preview/path       planned tool path (LineStrips3D), .../keyframes goals marked
                                   green (reached) / red (failed)
  world/preview_robot/<body>       the preview's arm, moving along the plan trajectory
  status                           TextDocument: phase, condition, task, time left
  timer/remaining_s, elapsed_s     Scalars
  feedback/training_score          Scalars: practice scenes where the skill plans and does the task
                                   (live feedback conditions, one point per evaluation shown)
  feedback/planned                 Scalars: practice scenes where it plans
  feedback/failing_scenes          TextLog: the failing practice scenes' names and why
  events/<channel>                 one TextLog row per message (except /robot/state)
  events/replay                    warnings of the replay itself (salvaged log, bad messages)

The recording id is fixed per session (participant + the start message), log_time/log_tick are
off and the batcher flushes only on size, so converting twice gives recordings that
`rerun rrd compare` finds equal.

The converter reads the records in order and hands each to the drawer of its channel family,
all drawing onto one `canvas.Canvas` (the ranged recording, text rows, warnings, counts, scene):
`status` (/phase, /timer), `events` (/session, /feedback, /survey, /experimenter), `robot` (the
recorded arm and the preview's arm), `teaching` (/teach/kinesthetic, /teach/gui, /skill) and
`preview` (/preview); the stage changes and the task's objects (/world/objects) stay here.
Beside them: `source` (reading the session, the study constants, the user's times; ReplayError),
`layout` (blueprint, timelines, the reproducible stream), `ranged` (logging within --from/--to),
`geometry` (the MuJoCo scene's bodies and meshes), `objects` (the task's objects).
"""

from __future__ import annotations

import hashlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from study.log.history import SessionHistory
from study.log.stages import Stage
from study.log.records import (ExperimenterRecord, FeedbackRecord, GuiRecord, KinestheticRecord, PhaseRecord,
                               PreviewRecord, Record, RobotStateRecord, SessionRecord, SkillRecord, SurveyRecord,
                               TimerRecord, WorldObjectsRecord)
from study.replay.canvas import Canvas, ReplayStage, num
from study.replay.events import EventsDrawer
from study.replay.geometry import slug
from study.replay.objects import ObjectPoses
from study.replay.layout import (APPLICATION_ID, EYE_POSITION, EYE_TARGET, SESSION_TIMELINE, WALL_TIMELINE,
                                 blueprint, make_recording)
from study.replay.preview import PreviewDrawer
from study.replay.robot import PreviewArm, RobotTrack
from study.replay.source import (ReplayError, StudyConstants, check_writable, has_display, load_session,
                                 parse_time)
from study.replay.status import StatusDrawer
from study.replay.teaching import TeachingDrawer

__all__ = ["APPLICATION_ID", "EYE_POSITION", "EYE_TARGET", "SESSION_TIMELINE", "WALL_TIMELINE", "ReplayError",
           "ReplayResult", "StudyConstants", "blueprint", "convert", "load_session", "log_ends_salvaged",
           "make_recording", "parse_time", "recording_id_for"]

#: records drawn without looking up their stage (they belong to no stage of their own)
_STAGELESS = (SessionRecord, SurveyRecord, ExperimenterRecord)


@dataclass
class ReplayResult:
    """What `study replay` did: the log, the recording id, where it was saved (None: the viewer), messages
    read and replayed, the session-time range, salvage, per-kind counts and the seconds it took."""

    path: str
    recording_id: str
    saved_to: str | None
    messages_read: int
    messages_replayed: int
    t_range: tuple[float, float] | None
    salvaged: bool
    report: str
    warnings: list[str] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    ends_salvaged: bool = False  # the last segment is damaged: the recording ends early

    def summary(self) -> str:
        """One line: the log, where it went, messages replayed, time range, counts and seconds."""
        rng = (f", t_mono {self.t_range[0]:.1f}-{self.t_range[1]:.1f} s" if self.t_range else "")
        where = f" -> {self.saved_to}" if self.saved_to else " -> viewer"
        c = self.counts
        return (f"{self.path}{where}: {self.messages_replayed} of {self.messages_read} messages replayed{rng} "
                f"in {self.seconds:.1f} s ({c.get('robot_states', 0)} robot states, "
                f"{c.get('keyframes', 0)} keyframes, {c.get('box_rows', 0)} c-keyframe box updates, "
                f"{c.get('previews', 0)} previews); recording id {self.recording_id}")


def recording_id_for(history: SessionHistory, folder: Path) -> str:
    """A recording id fixed by the session: participant and the log's start record."""
    start = history.start
    first = start or (history.records[0] if history.records else None)
    participant = str((start.participant if start else None) or folder.name)
    key = "|".join(str(getattr(first, k, None)) for k in ("participant", "t_wall", "t_mono", "protocol_sha256"))
    h = hashlib.sha256(f"{participant}|{key}".encode()).hexdigest()[:16]
    return f"{slug(participant)}-{h}"




# -- the converter ----------------------------------------------------------------------------
class _Converter:
    """Reads `history` once, in order, and draws each record with its channel's drawer."""

    def __init__(self, history: SessionHistory, folder: Path, rec, t_from, t_to, say: Callable[[str], None]):
        self.log, self.folder, self.rec, self.say = history, folder, rec, say
        self.canvas = c = Canvas(history, rec, t_from, t_to)
        self.t_from, self.t_to, self.out = t_from, t_to, c.out
        self.stage: ReplayStage | None = None
        self.stages: dict[str, ReplayStage] = {}
        self._fold_record: Record | None = None  # the record being drawn and its stage (SessionHistory.stages)
        self._fold_stage: Stage | None = None
        self.status, self.events = StatusDrawer(c), EventsDrawer(c)
        self.robot, self.arm = RobotTrack(c), PreviewArm(c)
        self.teaching, self.preview = TeachingDrawer(c), PreviewDrawer(c, self.arm)
        self.handlers: dict[type, Callable] = {
            SessionRecord: self.events.on_session, PhaseRecord: self.status.on_phase,
            TimerRecord: self.status.on_timer, RobotStateRecord: self.robot.on_robot_state,
            KinestheticRecord: self.teaching.on_kinesthetic, GuiRecord: self.teaching.on_gui,
            SkillRecord: self.teaching.on_skill, PreviewRecord: self.preview.on_preview,
            WorldObjectsRecord: self.on_world_objects, SurveyRecord: self.events.on_survey,
            ExperimenterRecord: self.events.on_experimenter, FeedbackRecord: self.events.on_feedback}
        self.replayed = 0
        self.t_first: float | None = None
        self.t_last: float | None = None

    @property
    def warnings(self) -> list[str]:
        return self.canvas.warnings

    @property
    def counts(self) -> dict[str, int]:
        return self.canvas.counts

    def log_static(self) -> None:
        """The fixed scene, the arm's bodies and the log's report, static."""
        import rerun as rr

        rec, geom = self.rec, self.canvas.geom
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for p in geom.fixed_world(exclude_bodies=("objects", "obstacles")):
            rec.log(f"world/table/{slug(p.name)}", p.archetype(), static=True)
        for bg in geom.bodies:
            bg.log_static(rec, "world/robot")
        rec.log("replay", rr.TextDocument(self.log.report(), media_type="text/plain"), static=True)

    # stages -------------------------------------------------------------------------------
    def stage_for(self, m: Record) -> ReplayStage | None:
        """The stage `m` belongs to (SessionHistory.stages(), the one stage fold); entering a new one
        clears the previous one's boxes and preview and draws its objects."""
        fold = self._fold_stage if m is self._fold_record else None
        if fold is None:
            return self.stage
        key = slug(fold.key)
        if self.stage is not None and self.stage.key == key:
            return self.stage
        if self.stage is not None:
            self.out.clear(self.stage.root)
            self.arm.cut()
        st = self.stages.get(key)
        if st is None:
            st = self.stages[key] = ReplayStage(key, fold.condition, fold.position, fold.task)
        self.stage = st
        self.log_objects(st)
        if st.skill:  # a stage seen before (e.g. messages after a resume): show its boxes again
            self.teaching.draw_skill(st, count=False)
        return st

    def log_objects(self, st: ReplayStage) -> None:
        """The stage's task objects at their start poses (a warning when the task is unknown)."""
        from ckf.tasks import UnknownTaskError, get_task

        try:
            spec = get_task(st.task)
        except UnknownTaskError as e:
            self.canvas.warn(f"stage {st.key}: {e}; its objects are not shown")
            return
        st.objects = ObjectPoses(f"{st.root}/objects", spec)
        st.objects.start(self.out)

    def on_world_objects(self, m: WorldObjectsRecord, st: ReplayStage | None) -> None:
        """The task objects where the physics has them (a reset puts them back at the start)."""
        if st is None or st.objects is None or not isinstance(m.objects, dict):
            return
        if m.event == "reset":
            st.objects.start(self.out)
        self.canvas.count("object_poses", st.objects.update(self.out, m.objects))

    def handle(self, m: Record) -> None:
        """Draw `m` with its channel's drawer, in its stage; an unknown channel is one events/other row."""
        h = self.handlers.get(type(m))
        if h is None:
            self.canvas.text_row("events/other", f"{getattr(m, 'channel_name', '') or m.channel}: "
                                                 f"{_brief(getattr(m, 'extra', {}))}")
            return
        h(m, self.stage if isinstance(m, _STAGELESS) else self.stage_for(m))

    # run ----------------------------------------------------------------------------------
    def run(self) -> None:
        """Draw every record, then the replay's own warnings, then send the gathered columns."""
        self.log_static()
        last_wall = None
        for m, fold in zip(self.log.records, self.log.stages()):
            self._fold_record, self._fold_stage = m, fold
            t = num(m.t_mono)
            w = num(m.t_wall)
            if t is None:
                t = self.out.t
            if w is None:
                w = (last_wall if last_wall is not None else 0.0) + (t - self.out.t)
            last_wall = w
            if self.t_to is not None and t > self.t_to:
                break
            if self.t_first is None:
                self.t_first = t
            self.out.at(t, w)
            self.t_last = t
            if self.out.in_range:
                self.replayed += 1
            try:
                self.handle(m)
            except Exception as e:  # a message this replay cannot draw must not end the replay
                self.canvas.warn(f"{getattr(m, 'channel_name', '') or m.channel} message at t_mono {t:.1f} s could not be shown: {type(e).__name__}: {e}")
        if not self.out.started:
            if self.t_from is not None and self.t_last is not None and self.t_from > self.t_last:
                self.canvas.warn(f"--from {self.t_from:g} s is after the log's last message (t_mono {self.t_last:.1f} s): "
                          "nothing in range")
            self.out.start(self.t_from if self.t_from is not None else 0.0,
                           self.out.wall + ((self.t_from or 0.0) - self.out.t))
        if self.robot.bad:
            self.canvas.warn(f"{self.robot.bad} /robot/state message(s) without 6 finite joint angles skipped")
        if self.log.missing:
            self.canvas.warn(f"{len(self.log.missing)} message(s) lack required fields (e.g. {self.log.missing[0][1]} "
                      f"missing {', '.join(self.log.missing[0][2])})")
        if self.log.salvaged:
            # an earlier segment cut by an interruption the session was resumed from: say so where
            # it was cut; only a damaged LAST segment is where the replay ends
            for seg in self.log.segments[:-1]:
                if not seg.ok:
                    self.out.t = seg.last_t_mono if seg.last_t_mono is not None else (self.t_first or 0.0)
                    self.canvas.warn(f"{Path(seg.path).name} was cut here (the session was interrupted, then resumed "
                              f"in the next segment): {seg.describe()}")
            if not self.log.segments[-1].ok:
                self.out.t = self.t_last if self.t_last is not None else 0.0
                text = ("the log ends here: it was salvaged (a truncated or damaged file); the replay shows "
                        "what could be read.\n" + self.log.report())
                self.canvas.warn(text)
        self.robot.send(self.t_first)
        self.arm.send()
        self.canvas.send_text()
        self.status.send()


def _brief(m: dict, limit: int = 160) -> str:
    s = ", ".join(f"{k}={v!r}" for k, v in m.items() if k not in ("t_mono", "t_wall"))
    return s if len(s) <= limit else s[:limit - 3] + "..."


# -- entry point ------------------------------------------------------------------------------
def convert(session: str | Path, *, save: str | Path | None = None, spawn: bool = False,
            t_from: float | None = None, t_to: float | None = None, recording=None,
            say: Callable[[str], None] | None = None) -> ReplayResult:
    """Convert a session log (participant folder or .mcap file) into a Rerun recording.

    save: write an .rrd file (no viewer); spawn: start the viewer and stream to it; recording:
    log into an existing `rr.RecordingStream` instead (the caller sets its sinks). t_from/t_to:
    t_mono seconds bounding the replay (the state at t_from, e.g. the boxes so far, is shown at
    t_from). `say` receives warnings (default: stderr)."""
    started = time.perf_counter()
    say = say or (lambda s: print(s, file=sys.stderr))
    if t_from is not None and t_to is not None and t_to < t_from:
        raise ReplayError(f"--to {t_to:g} is before --from {t_from:g}. Fix: give --from T1 --to T2 with T1 <= T2")
    if save is not None:
        save = Path(save)
        if save.is_dir():
            raise ReplayError(f"{save}: is a folder. Fix: give a file name, e.g. {save / 'P01.rrd'}")
        if not save.parent.exists():
            raise ReplayError(f"{save.parent}: no such folder for the recording. Fix: create it or choose "
                              "another --save path")
        check_writable(save)
    path = Path(session)
    log = load_session(path)
    if save is None and recording is None and spawn and not has_display():
        raise ReplayError("no display to open the Rerun viewer on (DISPLAY and WAYLAND_DISPLAY are unset). "
                          f"Fix: write the recording with --save {(path.name if path.is_dir() else path.stem) or 'session'}.rrd and open it "
                          "where there is a display: rerun FILE.rrd")
    if log.salvaged:
        say(("warning: the log was salvaged; replaying up to where it ends.\n" if log_ends_salvaged(log) else
             "warning: an interrupted segment of this resumed session was salvaged; the replay continues "
             "with the segments after it.\n") + log.report())
    folder = path if path.is_dir() else path.parent
    rid = recording_id_for(log, folder)
    rec = recording or make_recording(rid)
    layout = blueprint(StudyConstants.of(log).teaching_limit_s,
                       feedback=any(isinstance(r, FeedbackRecord) for r in log.records))
    if recording is None:
        if save is not None:
            rec.save(str(save), default_blueprint=layout)
        elif spawn:
            rec.spawn(default_blueprint=layout)
    conv = _Converter(log, folder, rec, t_from, t_to, say)
    conv.run()
    rec.flush(timeout_sec=120.0) if (spawn and save is None) else rec.flush()
    if recording is None:
        rec.disconnect()
    for wtext in conv.warnings:
        if not wtext.startswith("the log ends here"):
            say("warning: " + wtext)
    if conv.t_first is not None:
        lo = max(conv.t_first, t_from) if t_from is not None else conv.t_first
        hi = conv.t_last if conv.t_last is not None else lo
        t_range = (lo, hi)
    else:
        t_range = None
    return ReplayResult(path=str(path), recording_id=rid, saved_to=str(save) if save is not None else None,
                        messages_read=len(log.records), messages_replayed=conv.replayed, t_range=t_range,
                        salvaged=log.salvaged, report=log.report(), warnings=conv.warnings,
                        counts=dict(conv.counts), seconds=time.perf_counter() - started,
                        ends_salvaged=log_ends_salvaged(log))


def log_ends_salvaged(log) -> bool:
    """True when the LAST segment is truncated or damaged (the replay ends early), not just an earlier
    segment that a resume continued."""
    return bool(log.segments) and not log.segments[-1].ok


