"""A session timeline -> an MCAP file of Foxglove's well-known messages, for Foxglove's 3D panel.

The message classes and their schemas are the official ones in `foxglove-sdk`
(`foxglove.messages`, protobuf), written with the sdk's own MCAP writer; nothing here copies a
schema. Topics (docs/foxglove.md):

  /robot/model       SceneUpdate      the arm's link meshes, one entity per link in frame robot/<link>
  /robot/transforms  FrameTransforms  world -> robot/<link> per /robot/state sample (forward
                                      kinematics of the logged joint angles, study.replay.geometry)
  /scene/world       SceneUpdate      table and floor, and the current stage's task objects
  /skill/boxes       SceneUpdate      the c-keyframe boxes and their hand-orientation arrows
  /demos/keyframes   SceneUpdate      recorded keyframes of the current stage, per demonstration
  /preview/plan      SceneUpdate      the last preview's tool path and its keyframe goals
  /events            Log              one line per session event (everything but /robot/state)
  /feedback/score    JSON             live feedback (only in logs that have it): training_score,
                                      planned, total, condition, phase, failing_scenes; plot
                                      `/feedback/score.training_score` in Foxglove's Plot panel

Every SceneUpdate carries the whole current state of its topic (a delete-all, then the
entities), so a player that seeks and shows only the last message per topic shows the truth.
Here: what goes on which topic when, and writing the file safely; the messages themselves are
built in `foxglove_messages`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from study.export.errors import ExportError
from study.export.foxglove_messages import (BALL_PREFIX, FEEDBACK_SCHEMA, FEEDBACK_TOPIC, PREVIEW_ALPHA, WORLD,
                                            balls_scene, demo_keyframes, feedback_message, frame_transforms,
                                            link_frame, log_line, object_transforms, preview_objects_scene,
                                            preview_plan, robot_model, scene_update, skill_boxes, world_scene)
from study.export.timeline import (DemonstrationCleared, FeedbackScore, KeyframeRecorded, LogLine, ObjectPoses,
                                   PreviewResult, RobotState, SessionTimeline, SkillSnapshot, StageEntered)

#: The sdk logger that reports a failed message write (e.g. a full disk).
SINK_LOGGER = "foxglove.log_sink_set"
TOPICS = ("/robot/model", "/robot/transforms", "/scene/world", "/skill/boxes", "/demos/keyframes",
          "/preview/plan", "/preview/robot", "/preview/transforms", "/events", "/world/objects", "/world/balls",
          "/preview/objects")
TRANSFORM_TOPICS = ("/robot/transforms", "/preview/transforms", "/world/objects")
#: The preview's arm stays this long at the plan's last pose, then disappears.
PREVIEW_HOLD_S = 1.0


@dataclass
class ExportResult:
    """What an export wrote: the file, messages per topic, the first and last session times (s) and log times (ns)."""

    path: str
    messages: dict[str, int] = field(default_factory=dict)
    t_range: tuple[float, float] | None = None
    time_ns: tuple[int, int] | None = None

    def summary(self) -> str:
        """One line: the file, how many Foxglove messages, the seconds of session time and per-topic counts."""
        n = sum(self.messages.values())
        span = (f", {self.t_range[1] - self.t_range[0]:.1f} s of session time" if self.t_range else "")
        per = ", ".join(f"{k} {v}" for k, v in self.messages.items() if v)
        return f"{self.path}: {n} Foxglove messages{span} ({per})"


def _scene_for(tasks: list[str]):
    from ckf.scenes import build_scene
    from study.replay.geometry import SceneGeometry

    for t in [*tasks, "practice"]:
        try:
            scene = build_scene(t)
            return scene, SceneGeometry(scene.model, scene.data)
        except (KeyError, ValueError):
            continue
    raise ExportError("no task scene could be built for this session. Fix: check that ckf-study is installed whole")


def check_output(out: Path, overwrite: bool) -> None:
    """Refuse an export path that cannot be written safely: a folder, a missing folder, an existing file
    (unless `overwrite`), a device, pipe or link, or a session log's own name (ExportError with the fix)."""
    if out.is_dir():
        raise ExportError(f"{out}: is a folder. Fix: give a file name, e.g. {out / 'session.foxglove.mcap'}")
    if not out.parent.is_dir():
        raise ExportError(f"{out.parent}: no such folder for the export. Fix: create it or choose another OUT path")
    from ckf.file_kinds import refusal

    why = refusal(out, overwrite)  # a device node, FIFO, socket or symlink: never, not with --overwrite
    if why == "exists":
        raise ExportError(f"{out}: exists; nothing was changed. Fix: choose another OUT path, or pass --overwrite")
    if why is not None:
        raise ExportError(why)
    from study.log import SEGMENT_RE

    if SEGMENT_RE.match(out.name):
        raise ExportError(f"{out}: that is a session log's own name; an export there would become a log segment. "
                              "Fix: choose another name, e.g. session.foxglove.mcap")


class _SinkFailures(logging.Filter):
    """The sdk logs (not raises) a failed message write, once per message: keep the first, silence the rest."""

    def __init__(self) -> None:
        super().__init__()
        self.first: str | None = None

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        if "error logging message" in text:
            self.first = self.first or text
            return False
        return True

    def check(self) -> None:
        if self.first is not None:
            raise RuntimeError(f"McapError: {self.first}")


def _write_failure(out: Path, e: BaseException) -> str:
    """The sdk's writer reports I/O failures without an errno: say what most likely happened."""
    import shutil

    try:
        free = shutil.disk_usage(out.parent).free
    except OSError:
        free = None
    if free is not None and free < 16 * 1024 * 1024:
        return (f"{out}: no space left on the disk holding {out.parent} (only {free // 1024} KiB free); nothing was "
                "written and the session log is untouched. Fix: free some space or choose another OUT path")
    return (f"{out}: could not be written ({e}); nothing was written and the session log is untouched. "
            f"Fix: check that {out.parent} is writable and has free space")


def export_foxglove(timeline: SessionTimeline, out: str | Path, *, overwrite: bool = False,
                    progress: Callable[[int], None] | None = None) -> ExportResult:
    """Write `timeline` to `out` as Foxglove messages. The file appears only when complete."""
    import foxglove

    out = Path(out)
    check_output(out, overwrite)
    scene, geom = _scene_for(timeline.tasks)
    from ckf.file_kinds import OutputRefused, replace_checked, temporary_beside

    tmp = temporary_beside(out)  # created here, exclusively: the writer never opens a file it did not make
    result = ExportResult(str(out), {t: 0 for t in TOPICS})
    ctx = foxglove.Context()
    failures = _SinkFailures()
    logging.getLogger(SINK_LOGGER).addFilter(failures)
    writer = foxglove.open_mcap(tmp, allow_overwrite=True, context=ctx)
    try:
        _write(timeline, scene, geom, ctx, writer, result, failures, progress)
        writer.close()
        failures.check()
        try:
            replace_checked(tmp, out, overwrite)  # checked again: the path may have changed meanwhile
        except OutputRefused as e:
            raise ExportError(str(e)) from None
    except BaseException as e:
        try:
            writer.close()
        except RuntimeError:
            pass  # the first error is the one to report
        finally:
            tmp.unlink(missing_ok=True)
        if isinstance(e, RuntimeError) and ("FoxgloveError" in str(e) or "McapError" in str(e)):
            raise ExportError(_write_failure(out, e)) from None
        raise
    finally:
        logging.getLogger(SINK_LOGGER).removeFilter(failures)
    records = timeline.records
    if records:
        result.t_range = (records[0].t, records[-1].t)
        result.time_ns = (records[0].time_ns, records[-1].time_ns)
    return result


def _write(timeline: SessionTimeline, scene, geom, ctx, writer, result: ExportResult, failures: "_SinkFailures",
           progress: Callable[[int], None] | None) -> None:
    """Every message in log_time order: the records, and between them the preview arm's animation."""
    import heapq

    from foxglove.channels import FrameTransformsChannel, LogChannel, SceneUpdateChannel

    entities = [bg.entity for bg in geom.bodies]
    records = timeline.records
    robot = [r for r in records if isinstance(r, RobotState)]
    if robot:  # forward kinematics of every logged joint state at once (study.replay.geometry)
        pos, quat = geom.body_poses(scene.kin, np.array([r.qpos for r in robot]), [r.hand for r in robot])
    home_pos, home_quat = geom.body_poses(scene.kin, np.array([scene.home_qpos], float), ["open"])
    ch = {t: (FrameTransformsChannel if t in TRANSFORM_TOPICS else LogChannel if t == "/events"
              else SceneUpdateChannel)(t, context=ctx) for t in TOPICS}

    def put(topic: str, msg, ns: int) -> None:
        if topic not in ch:     # a topic only some logs have (live feedback): made when first used
            from foxglove import Channel
            ch[topic] = Channel(topic, schema=FEEDBACK_SCHEMA, message_encoding="json", context=ctx)
        ch[topic].log(msg, log_time=ns)
        result.messages[topic] = result.messages.get(topic, 0) + 1

    # the preview arm: (ns, seq, topic, make-message) queued ahead and written when the records reach ns
    pending: list = []
    seq = [0]
    ghost_model: list = []  # built once, on the first preview

    def queue(ns: int, topic: str, make) -> None:
        seq[0] += 1
        heapq.heappush(pending, (ns, seq[0], topic, make))

    def drain(until_ns: int | None) -> None:
        while pending and (until_ns is None or pending[0][0] <= until_ns):
            ns, _, topic, make = heapq.heappop(pending)
            put(topic, make(ns), ns)

    def end_preview(ns: int) -> None:
        if pending or result.messages["/preview/robot"]:
            pending.clear()  # a new preview or stage ends the previous animation now
            put("/preview/robot", scene_update(ns, []), ns)
            if result.messages["/preview/objects"]:
                put("/preview/objects", scene_update(ns, []), ns)

    specs: dict = {}
    stage_task: dict[str, str] = {}

    def spec_of(stage: str):
        """The task spec of a stage (None for an unknown task)."""
        from ckf.tasks import UnknownTaskError, get_task

        task = stage_task.get(stage)
        if task not in specs:
            try:
                specs[task] = get_task(task)
            except (UnknownTaskError, TypeError):
                specs[task] = None
        return specs[task]

    def by_task_name(r) -> set:
        """The task's objects that the preview's world moves (those with a start pose in it)."""
        sp = spec_of(r.stage)
        return {o.name for o in sp.objects} if sp is not None else set()

    balls: dict[str, tuple] = {}

    def play_preview_objects(r: PreviewResult, ns: int) -> None:
        """The execution's objects at each of its frames, with the preview's arm."""
        if not (r.objects or r.object_start) or not r.times:
            return
        start = {n: (p, q) for n, p, q in r.object_start}
        moving = {n for n, _ in r.objects}
        shown = {n: v for n, v in start.items() if n in moving or n in by_task_name(r)}
        for i, t in enumerate(r.times):
            frame = dict(shown)
            for n, a in r.objects:
                frame[n] = (a[i, :3], a[i, 3:])
            queue(ns + int(round(t * 1e9)), "/preview/objects",
                  lambda n, frame=frame: preview_objects_scene(n, spec_of(r.stage), frame))
        gone = ns + int(round((r.times[-1] + PREVIEW_HOLD_S) * 1e9))
        queue(gone, "/preview/objects", lambda n: scene_update(n, []))

    def play_preview(r: PreviewResult, ns: int) -> None:
        if not r.qpos:
            return
        play_preview_objects(r, ns)
        ppos, pquat = geom.body_poses(scene.kin, np.array(r.qpos), list(r.hands) or None)
        if not ghost_model:
            ghost_model.append(robot_model(geom, ns, root="preview", alpha=PREVIEW_ALPHA))
        put("/preview/robot", ghost_model[0], ns)  # the same entities each time: only their ids matter
        for i, t in enumerate(r.times):
            queue(ns + int(round(t * 1e9)), "/preview/transforms",
                  lambda n, i=i: frame_transforms(n, entities, ppos[i], pquat[i], root="preview"))
        gone = ns + int(round(((r.times[-1] if r.times else 0.0) + PREVIEW_HOLD_S) * 1e9))
        queue(gone, "/preview/robot", lambda n: scene_update(n, []))

    ns0 = records[0].time_ns if records else 0
    # the log's own records of who, what protocol and which clock, then the export's
    for name, meta in timeline.source_metadata:
        if name != "export" and meta:
            writer.write_metadata(name, {str(k): str(v) for k, v in meta.items()})
    writer.write_metadata("export_source", {k: v for k, v in timeline.metadata.items() if v})
    for name, media_type, data in timeline.attachments:  # e.g. the protocol TOML the session ran
        writer.attach(log_time=ns0, create_time=ns0, name=name, media_type=media_type, data=data)
    writer.write_metadata("export", {"exporter": "study export foxglove", "frames": f"{WORLD}, " + ", ".join(
        link_frame(e) for e in entities), "time": "log_time = the session's timeline (docs/foxglove.md)"})
    put("/robot/model", robot_model(geom, ns0), ns0)
    put("/scene/world", world_scene(geom, None, ns0), ns0)
    if not robot or robot[0].time_ns > ns0:
        put("/robot/transforms", frame_transforms(ns0, entities, home_pos[0], home_quat[0]), ns0)
    demos: dict[int, list[KeyframeRecorded]] = {}
    ri = 0
    for n, r in enumerate(records):
        ns = r.time_ns
        drain(ns)
        if isinstance(r, RobotState):
            put("/robot/transforms", frame_transforms(ns, entities, pos[ri], quat[ri]), ns)
            ri += 1
        elif isinstance(r, LogLine):
            put("/events", log_line(r), ns)
        elif isinstance(r, FeedbackScore):
            put(FEEDBACK_TOPIC, feedback_message(r), ns)
        elif isinstance(r, StageEntered):
            demos = {}
            end_preview(ns)
            stage_task[r.key] = r.task
            put("/scene/world", world_scene(geom, r.task, ns), ns)
            sp = spec_of(r.key)
            if sp is not None:
                put("/world/objects", object_transforms(ns, [(o.name, o.pos, o.quat) for o in sp.objects]), ns)
            if balls:
                balls.clear()
                put("/world/balls", scene_update(ns, []), ns)
        elif isinstance(r, ObjectPoses):
            if r.reset and balls:
                balls.clear()
            named = [(n, p, q) for n, p, q in r.poses if not n.startswith(BALL_PREFIX)]
            if named:
                put("/world/objects", object_transforms(ns, named), ns)
            moved = {n: p for n, p, _ in r.poses if n.startswith(BALL_PREFIX)}
            if moved:
                balls.update(moved)
                put("/world/balls", balls_scene(ns, balls), ns)
            put("/skill/boxes", scene_update(ns, []), ns)
            put("/demos/keyframes", scene_update(ns, []), ns)
            put("/preview/plan", scene_update(ns, []), ns)
        elif isinstance(r, SkillSnapshot):
            put("/skill/boxes", skill_boxes(r.boxes, ns, r.stage), ns)
        elif isinstance(r, DemonstrationCleared):
            demos.pop(r.demonstration, None)
            put("/demos/keyframes", demo_keyframes(demos, ns, r.stage), ns)
        elif isinstance(r, KeyframeRecorded):
            demos.setdefault(r.demonstration, []).append(r)
            put("/demos/keyframes", demo_keyframes(demos, ns, r.stage), ns)
        elif isinstance(r, PreviewResult):
            path = geom.tool_positions(scene.kin, np.array(r.qpos)) if r.qpos else None
            end_preview(ns)
            put("/preview/plan", preview_plan(r, path, ns), ns)
            play_preview(r, ns)
        if progress is not None:
            progress(1)
        if n % 1000 == 999:  # a failed write (a full disk) shows here, not thousands of records later
            writer.flush()
            failures.check()
    if records:  # the export ends where the session does: a preview still playing is cut there
        drain(records[-1].time_ns)
        if pending:
            end_preview(records[-1].time_ns)
