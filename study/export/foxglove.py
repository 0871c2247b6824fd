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
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from study.export.errors import ExportError
from study.export.timeline import (Box, DemonstrationCleared, FeedbackScore, KeyframeRecorded, LogLine, ObjectPoses, PreviewResult,
                                   RobotState, SessionTimeline, SkillSnapshot, StageEntered)

WORLD = "world"
#: The sdk logger that reports a failed message write (e.g. a full disk).
SINK_LOGGER = "foxglove.log_sink_set"
TOPICS = ("/robot/model", "/robot/transforms", "/scene/world", "/skill/boxes", "/demos/keyframes",
          "/preview/plan", "/preview/robot", "/preview/transforms", "/events", "/world/objects", "/world/balls",
          "/preview/objects")
TRANSFORM_TOPICS = ("/robot/transforms", "/preview/transforms", "/world/objects")
BALL_PREFIX = "ball_"
BALL_RADIUS = 0.005  # ckf.goals.pour.BALL_RADIUS (the export of a log needs no physics)
BALL_RGBA = (0.25, 0.45, 0.95, 1.0)
PREVIEW_ALPHA = 0.35
#: The preview's arm stays this long at the plan's last pose, then disappears.
PREVIEW_HOLD_S = 1.0
OPEN_RGBA = (0.25, 0.6, 0.95, 1.0)
CLOSED_RGBA = (0.95, 0.55, 0.15, 1.0)
OK_RGBA = (0.2, 0.8, 0.3, 1.0)
FAIL_RGBA = (0.9, 0.15, 0.15, 1.0)
UNTRIED_RGBA = (0.6, 0.6, 0.6, 1.0)
AXIS_RGBA = ((0.9, 0.2, 0.2, 1.0), (0.2, 0.8, 0.2, 1.0), (0.2, 0.4, 0.95, 1.0))
DEMO_PALETTE = ((0.9, 0.3, 0.6, 1), (0.3, 0.75, 0.75, 1), (0.75, 0.7, 0.2, 1), (0.55, 0.4, 0.9, 1),
                (0.4, 0.8, 0.4, 1), (0.9, 0.5, 0.3, 1))
BOX_ALPHA = 0.3
ARROW_LEN = 0.06
KEYFRAME_ARROW_LEN = 0.03
#: An arrow points along its pose's +x: these turn +x onto the x, y and z axes of an orientation.
_TO_AXIS = (Rotation.identity(), Rotation.from_euler("z", 90, degrees=True),
            Rotation.from_euler("y", -90, degrees=True))


def link_frame(entity: str, root: str = "robot") -> str:
    """The Foxglove frame id of a robot link (its FrameTransform child and its entity's frame_id);
    root "preview" for the arm that plays a preview's plan."""
    return f"{root}/{entity}"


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


# -- message builders -------------------------------------------------------------------------
def _fx():
    import foxglove.messages as fm

    return fm


def timestamp(ns: int):
    """A Foxglove Timestamp from nanoseconds."""
    return _fx().Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def color(rgba, alpha: float | None = None):
    """A Foxglove Color from (r, g, b, a) in 0..1; `alpha` replaces a."""
    r, g, b, a = (float(x) for x in rgba)
    return _fx().Color(r=r, g=g, b=b, a=a if alpha is None else alpha)


def pose(position, quat_wxyz=(1.0, 0.0, 0.0, 0.0)):
    """A Foxglove Pose at `position` (m) with a w-x-y-z quaternion (Foxglove's own order is x-y-z-w)."""
    fm = _fx()
    w, x, y, z = (float(v) for v in quat_wxyz)
    px, py, pz = (float(v) for v in position)
    return fm.Pose(position=fm.Vector3(x=px, y=py, z=pz), orientation=fm.Quaternion(x=x, y=y, z=z, w=w))


def _vec3(v):
    x, y, z = (float(a) for a in v)
    return _fx().Vector3(x=x, y=y, z=z)


def axis_arrows(origin, quat_wxyz, length: float, diameter: float) -> list:
    """Three arrows along the x (red), y (green), z (blue, longer) axes of an orientation."""
    fm = _fx()
    base = Rotation.from_quat(quat_wxyz, scalar_first=True)
    out = []
    for a in range(3):
        q = (base * _TO_AXIS[a]).as_quat(scalar_first=True)
        ln = length * (1.0 if a == 2 else 0.6)
        out.append(fm.ArrowPrimitive(pose=pose(origin, q), shaft_length=ln * 0.75, shaft_diameter=diameter,
                                     head_length=ln * 0.25, head_diameter=diameter * 2.5, color=color(AXIS_RGBA[a])))
    return out


def primitive_shapes(p, alpha: float | None = None) -> dict[str, list]:
    """A study.replay.geometry.Primitive as Foxglove primitives (a capsule: a cylinder and two spheres)."""
    fm = _fx()
    rgba = tuple(float(c) / 255.0 for c in p.rgba)
    if alpha is not None:
        rgba = (*rgba[:3], alpha)
    if p.kind == "box":
        return {"cubes": [fm.CubePrimitive(pose=pose(p.pos, p.quat_wxyz), size=_vec3(2 * p.size), color=color(rgba))]}
    if p.kind == "ellipsoid":
        return {"spheres": [fm.SpherePrimitive(pose=pose(p.pos, p.quat_wxyz), size=_vec3(2 * p.size),
                                               color=color(rgba))]}
    r, half = float(p.size[0]), float(p.size[1])
    cyl = fm.CylinderPrimitive(pose=pose(p.pos, p.quat_wxyz), size=_vec3((2 * r, 2 * r, 2 * half)), bottom_scale=1.0,
                               top_scale=1.0, color=color(rgba))
    if p.kind == "cylinder":
        return {"cylinders": [cyl]}
    R = Rotation.from_quat(p.quat_wxyz, scalar_first=True).as_matrix()
    ends = [np.asarray(p.pos) + s * R[:, 2] * half for s in (-1.0, 1.0)]
    return {"cylinders": [cyl], "spheres": [fm.SpherePrimitive(pose=pose(e), size=_vec3((2 * r,) * 3), color=color(rgba))
                                            for e in ends]}


def _merge(into: dict[str, list], more: dict[str, list]) -> None:
    for k, v in more.items():
        into.setdefault(k, []).extend(v)


def entity(ns: int, eid: str, frame: str = WORLD, *, frame_locked: bool = False, metadata: dict | None = None,
           **prims):
    """A SceneEntity `eid` at time `ns` in `frame`, with its primitives (`cubes=[...]`, `arrows=[...]`, ...)
    and metadata shown as key-value pairs."""
    fm = _fx()
    kv = [fm.KeyValuePair(key=str(k), value=str(v)) for k, v in (metadata or {}).items()]
    return fm.SceneEntity(timestamp=timestamp(ns), frame_id=frame, id=eid, frame_locked=frame_locked, metadata=kv,
                          **prims)


def scene_update(ns: int, entities: list, replace_all: bool = True):
    """A SceneUpdate holding a topic's whole state: delete everything on the topic, then the entities."""
    fm = _fx()
    deletions = [fm.SceneEntityDeletion(timestamp=timestamp(ns), type=fm.SceneEntityDeletionType.All)] if replace_all else []
    return fm.SceneUpdate(deletions=deletions, entities=entities)


def robot_model(geom, ns: int, root: str = "robot", alpha: float | None = None):
    """One entity per robot link, in the link's frame: its meshes as triangle lists, its primitives."""
    fm = _fx()
    ents = []
    for bg in geom.bodies:
        prims: dict[str, list] = {}
        if bg.mesh_vertices is not None:
            v = bg.mesh_vertices.astype(float)
            rgba = tuple(float(c) / 255.0 for c in bg.mesh_colors[0])
            prims["triangles"] = [fm.TriangleListPrimitive(
                pose=pose((0, 0, 0)), points=[fm.Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in v],
                color=color(rgba, alpha), indices=[int(i) for i in bg.mesh_triangles.reshape(-1)])]
        for p in bg.primitives:
            _merge(prims, primitive_shapes(p, alpha))
        ents.append(entity(ns, f"link/{bg.entity}", link_frame(bg.entity, root), frame_locked=True,
                           metadata={"mujoco_body": bg.name}, **prims))
    return scene_update(ns, ents)


def object_primitives(o, position=(0.0, 0.0, 0.0), quat_wxyz=(1.0, 0.0, 0.0, 0.0), alpha: float | None = None) -> dict:
    """A task object's shape (`ckf.tasks.SceneObject`) at a pose."""
    fm = _fx()
    if o.kind == "box":
        return {"cubes": [fm.CubePrimitive(pose=pose(position, quat_wxyz), size=_vec3(2 * np.asarray(o.size)),
                                           color=color(o.rgba, alpha))]}
    r, half = float(o.size[0]), float(o.size[1])
    return {"cylinders": [fm.CylinderPrimitive(pose=pose(position, quat_wxyz), size=_vec3((2 * r, 2 * r, 2 * half)),
                                               bottom_scale=1.0, top_scale=1.0, color=color(o.rgba, alpha))]}


def object_frame(name: str) -> str:
    """The Foxglove frame id of a task object: object/<name>."""
    return f"object/{name}"


def world_scene(geom, task: str | None, ns: int):
    """The fixed world (table, floor) and the task's objects, each in its own frame `object/<name>`
    (posed by `/world/objects`: the task's start, then the physics' poses as logged)."""
    from ckf.tasks import UnknownTaskError, get_task

    fixed: dict[str, list] = {}
    for p in geom.fixed_world(exclude_bodies=("objects", "obstacles")):
        _merge(fixed, primitive_shapes(p))
    ents = [entity(ns, "table", **fixed)]
    if task is not None:
        try:
            spec = get_task(task)
        except UnknownTaskError:
            spec = None
        for o in spec.objects if spec is not None else ():
            ents.append(entity(ns, f"object/{o.name}", object_frame(o.name), frame_locked=True,
                               metadata={"task": task, "object": o.name}, **object_primitives(o)))
    return scene_update(ns, ents)


def object_transforms(ns: int, poses):
    """`world` -> `object/<name>` for each (name, pos, quat wxyz)."""
    fm = _fx()
    return fm.FrameTransforms(transforms=[
        fm.FrameTransform(timestamp=timestamp(ns), parent_frame_id=WORLD, child_frame_id=object_frame(n),
                          translation=_vec3(p), rotation=fm.Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3])))
        for n, p, q in poses])


def balls_scene(ns: int, balls: dict, eid: str = "balls", alpha: float | None = None):
    """The pour cup's balls (name -> position) as spheres, in the world frame."""
    fm = _fx()
    d = 2 * BALL_RADIUS
    spheres = [fm.SpherePrimitive(pose=pose(balls[n]), size=_vec3((d, d, d)), color=color(BALL_RGBA, alpha))
               for n in sorted(balls)]
    return scene_update(ns, [entity(ns, eid, spheres=spheres)] if spheres else [])


def preview_objects_scene(ns: int, spec, frame: dict, alpha: float = PREVIEW_ALPHA):
    """A preview's objects at one frame of its execution (name -> (pos, quat)): the task's moving
    objects and the balls, translucent like the preview's arm."""
    by_name = {o.name: o for o in spec.objects} if spec is not None else {}
    ents, balls = [], {}
    for n, (p, q) in frame.items():
        if n.startswith(BALL_PREFIX):
            balls[n] = p
        elif n in by_name:
            ents.append(entity(ns, f"preview_object/{n}", **object_primitives(by_name[n], p, q, alpha)))
    if balls:
        ents += list(balls_scene(ns, balls, "preview_balls", alpha).entities)
    return scene_update(ns, ents)


def skill_boxes(boxes: tuple[Box, ...], ns: int, stage: str):
    """Each c-keyframe: its box (blue open hand, orange closed), the hand's axes at its centre (one set per
    orientation: a c-keyframe may have several), a label."""
    fm = _fx()
    ents = []
    for i, b in enumerate(boxes):
        rgba = CLOSED_RGBA if b.hand == "closed" else OPEN_RGBA
        cube = fm.CubePrimitive(pose=pose(b.center, b.rotation), size=_vec3(2 * np.asarray(b.half_extents)),
                                color=color(rgba, BOX_ALPHA))
        label = fm.TextPrimitive(pose=pose(np.asarray(b.center) + [0, 0, b.half_extents[2] + 0.02]), billboard=True,
                                 font_size=14.0, scale_invariant=True, color=color(rgba), text=f"{i + 1} ({b.hand})")
        arrows = [a for o in b.all_orientations for a in axis_arrows(b.center, o, ARROW_LEN, 0.006)]
        ents.append(entity(ns, f"ckf/{i}", cubes=[cube], arrows=arrows,
                           texts=[label], metadata={"stage": stage, "index": i, "hand": b.hand}))
    return scene_update(ns, ents)


def demo_keyframes(demos: dict[int, list[KeyframeRecorded]], ns: int, stage: str):
    """The recorded keyframes of each demonstration as spheres, axis arrows and a connecting line,
    one colour per demonstration: the whole /demos/keyframes state at `ns`."""
    fm = _fx()
    ents = []
    for d, kfs in sorted(demos.items()):
        if not kfs:
            continue
        rgba = DEMO_PALETTE[d % len(DEMO_PALETTE)]
        spheres = [fm.SpherePrimitive(pose=pose(k.position), size=_vec3((0.016,) * 3), color=color(rgba)) for k in kfs]
        arrows = [a for k in kfs for a in axis_arrows(k.position, k.orientation, KEYFRAME_ARROW_LEN, 0.003)]
        lines = ([fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, pose=pose((0, 0, 0)), thickness=0.003,
                                   points=[fm.Point3(x=k.position[0], y=k.position[1], z=k.position[2]) for k in kfs],
                                   color=color(rgba))] if len(kfs) > 1 else [])
        ents.append(entity(ns, f"demo/{d}", spheres=spheres, arrows=arrows, lines=lines,
                           metadata={"stage": stage, "demonstration": d, "keyframes": len(kfs)}))
    return scene_update(ns, ents)


def preview_plan(pr: PreviewResult | None, path: np.ndarray | None, ns: int):
    """The last preview's tool path (green planned, red failed) and its keyframe goals (green reached,
    red failed, grey not tried): the whole /preview/plan state; empty without a preview."""
    fm = _fx()
    if pr is None:
        return scene_update(ns, [])
    ents = []
    if path is not None and len(path) > 1:
        ents.append(entity(ns, "preview/path", lines=[fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip, pose=pose((0, 0, 0)), thickness=0.004,
            points=[fm.Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in path],
            color=color(OK_RGBA if pr.success else FAIL_RGBA))], metadata={"success": pr.success}))
    goals = [g for g in pr.goals if g.position is not None]
    if goals:
        ents.append(entity(ns, "preview/goals", spheres=[
            fm.SpherePrimitive(pose=pose(g.position), size=_vec3((0.024,) * 3),
                               color=color(OK_RGBA if g.success else FAIL_RGBA if g.tried else UNTRIED_RGBA))
            for g in goals], metadata={"goals": ";".join(f"{g.index + 1}:{'ok' if g.success else g.reason or 'failed'}"
                                                          for g in goals)}))
    return scene_update(ns, ents)


def frame_transforms(ns: int, entities: list[str], pos: np.ndarray, quat_xyzw: np.ndarray, root: str = "robot"):
    """world -> <root>/<link> for each link entity, from positions (m) and x-y-z-w quaternions."""
    fm = _fx()
    ts = timestamp(ns)
    return fm.FrameTransforms(transforms=[
        fm.FrameTransform(timestamp=ts, parent_frame_id=WORLD, child_frame_id=link_frame(e, root), translation=_vec3(p),
                          rotation=fm.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
        for e, p, q in zip(entities, pos, quat_xyzw)])


LEVELS = {"info": "Info", "warning": "Warning", "error": "Error"}


def log_line(r: LogLine):
    """A session event as a Foxglove Log message (its level, text and channel)."""
    fm = _fx()
    return fm.Log(timestamp=timestamp(r.time_ns), level=getattr(fm.LogLevel, LEVELS.get(r.level, "Info")),
                  message=r.text, name=r.channel)


# -- the export -------------------------------------------------------------------------------
#: the JSON schema of /feedback/score (a plain JSON topic: Foxglove's Plot panel plots its numbers)
FEEDBACK_TOPIC = "/feedback/score"
FEEDBACK_SCHEMA = {
    "title": "study.FeedbackScore", "type": "object",
    "properties": {
        "training_score": {"type": "integer", "description": "practice scenes where the skill plans and does the task"},
        "planned": {"type": "integer", "description": "practice scenes where the skill plans"},
        "total": {"type": "integer", "description": "practice scenes of the task"},
        "condition": {"type": ["string", "null"]}, "phase": {"type": ["string", "null"]},
        "failing_scenes": {"type": "array", "items": {"type": "string"},
                           "description": "names of the practice scenes where the skill does not work"}}}


def feedback_message(r: FeedbackScore) -> dict:
    """The /feedback/score JSON message of one live-feedback result (see FEEDBACK_SCHEMA)."""
    return {"training_score": r.n_ok, "planned": r.n_planned, "total": r.n_total, "condition": r.condition,
            "phase": r.phase, "failing_scenes": list(r.failing)}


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
