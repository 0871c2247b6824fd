"""Foxglove messages built from a session timeline's records (study.export.timeline): poses,
colours, the arm's and the task objects' primitives, the c-keyframe boxes and their orientation
arrows, demonstrations' keyframes, a preview's path and goals, frame transforms, log lines and the
live feedback's JSON. Each builder returns one message of foxglove-sdk's own classes, so
`foxglove` (the file: what goes on which topic when) never builds a shape itself."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from study.export.timeline import Box, FeedbackScore, KeyframeRecorded, LogLine, PreviewResult

WORLD = "world"
BALL_PREFIX = "ball_"
BALL_RADIUS = 0.005  # ckf.goals.pour.BALL_RADIUS (the export of a log needs no physics)
BALL_RGBA = (0.25, 0.45, 0.95, 1.0)
PREVIEW_ALPHA = 0.35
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
