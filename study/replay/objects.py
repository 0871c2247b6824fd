"""The task's objects in a Rerun recording: drawn at their start, moved as `/world/objects` says.

Each of the task's objects (`ckf.tasks`: cup, platter, bowl, box, lid) is an entity
`<root>/<name>` whose shape is logged in its own frame and whose pose is a Transform3D: the
task's start pose when the stage begins, then each logged pose (`/world/objects`: a reset lists
every object, a "moved" message those that moved). The pour cup's balls (`ball_NN`, not task
objects) are one Points3D entity `<root>/balls`, every ball's last pose in each row. A preview's
executed objects are drawn the same way under `world/preview_objects` (`convert`), at the times
the page played them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from study.replay.geometry import rgba8, slug, wxyz_to_xyzw

BALL_PREFIX = "ball_"
BALL_RGBA = rgba8((0.25, 0.45, 0.95, 1.0))
#: ckf.goals.pour.BALL_RADIUS (not imported: the replay of a log needs no physics)
BALL_RADIUS = 0.005


def shape(o) -> Any:
    """A task object's shape in its own frame (a box or a cylinder, as `ckf.tasks` sizes it)."""
    import rerun as rr

    color = rgba8(o.rgba)
    if o.kind == "box":
        return rr.Boxes3D(centers=[[0.0, 0.0, 0.0]], half_sizes=[o.size], colors=[color], fill_mode="solid",
                          labels=[o.name], show_labels=False)
    return rr.Cylinders3D(centers=[[0.0, 0.0, 0.0]], lengths=[2 * o.size[1]], radii=[o.size[0]], colors=[color],
                          fill_mode="solid", labels=[o.name], show_labels=False)


def transform(pose: dict) -> Any:
    """A Rerun Transform3D from a logged pose {"pos": [x, y, z], "quat": [w, x, y, z]}."""
    import rerun as rr

    return rr.Transform3D(translation=[float(x) for x in pose["pos"]],
                          quaternion=rr.Quaternion(xyzw=wxyz_to_xyzw(pose["quat"])))


def valid(pose: Any) -> bool:
    """A pose with a finite 3-vector `pos` and a finite non-zero 4-vector `quat` (damaged logs have others)."""
    try:
        p, q = np.asarray(pose["pos"], float), np.asarray(pose["quat"], float)
    except (KeyError, TypeError, ValueError):
        return False
    return p.shape == (3,) and q.shape == (4,) and bool(np.all(np.isfinite(p)) and np.all(np.isfinite(q))) \
        and np.linalg.norm(q) > 1e-9


class ObjectPoses:
    """One stage's objects: the last pose of each, and what to log when some move."""

    def __init__(self, root: str, spec):
        self.root, self.spec = root, spec
        self.balls: dict[str, list[float]] = {}

    def start(self, out) -> None:
        """Every task object at its start pose (the stage begins)."""
        self.balls = {}
        for o in self.spec.objects:
            path = f"{self.root}/{slug(o.name)}"
            out.log(path, shape(o))
            out.log(path, transform({"pos": o.pos, "quat": o.quat}))

    def update(self, out, objects: dict) -> int:
        """Log the poses in one `/world/objects` message; returns how many poses were drawn."""
        known = {o.name for o in self.spec.objects}
        n, balls = 0, False
        for name, pose in objects.items():
            if not valid(pose):
                continue
            if name.startswith(BALL_PREFIX):
                self.balls[name] = [float(x) for x in pose["pos"]]
                balls = True
            elif name in known:
                out.log(f"{self.root}/{slug(name)}", transform(pose))
            else:
                continue
            n += 1
        if balls:
            self.log_balls(out)
        return n

    def log_balls(self, out) -> None:
        """Log the pour's balls at their last positions as one Points3D."""
        import rerun as rr

        pts = np.array([self.balls[k] for k in sorted(self.balls)]).reshape(-1, 3)
        out.log(f"{self.root}/balls", rr.Points3D(pts, radii=BALL_RADIUS, colors=[BALL_RGBA] * len(pts)))


class PreviewObjects:
    """The objects of each preview's execution, played from the moment its result was logged (as
    the page played them), then cleared; a newer preview or a stage change cuts the older one."""

    def __init__(self, root: str):
        self.root = root
        self.items: list[dict] = []

    def add(self, spec, t: float, wall: float, ex: dict, end: float) -> None:
        """Queue the objects of one preview's execution `ex` (logged at session time `t`, wall time `wall`),
        to play until `end`; an execution without usable times or objects is skipped."""
        try:
            times = np.asarray(ex.get("times") or [], float).reshape(-1)
        except (TypeError, ValueError):
            return
        objects = {}
        for name, rows in (ex.get("objects") or {}).items():
            try:
                a = np.asarray(rows, float).reshape(-1, 7)
            except (TypeError, ValueError):
                continue
            if len(a) == len(times) and np.all(np.isfinite(a)):
                objects[name] = a
        start = {n: p for n, p in (ex.get("start") or {}).items() if valid(p)}
        if len(times) < 2 or not (objects or start):
            return
        self.items.append({"spec": spec, "t": t + (times - times[0]), "w": wall + (times - times[0]),
                           "objects": objects, "start": start, "end": (end, wall + (end - t))})

    def cut(self, t: float, wall: float) -> None:
        """End the last queued preview's objects at `t` (a newer preview or a new stage began)."""
        if self.items and self.items[-1]["end"][0] > t:
            self.items[-1]["end"] = (t, wall)

    def send(self, rec, t_to: float | None) -> None:
        """Log every queued preview's object poses on the session and wall timelines, up to `t_to`."""
        import rerun as rr

        from study.replay.layout import SESSION_TIMELINE, WALL_TIMELINE

        for it in self.items:
            end = it["end"][0] if t_to is None else min(it["end"][0], t_to)
            keep = it["t"] <= end
            if not keep.any():
                continue
            t, w = it["t"][keep], it["w"][keep]
            rec.set_time(SESSION_TIMELINE, duration=float(t[0]))
            rec.set_time(WALL_TIMELINE, timestamp=float(w[0]))
            by_name = {o.name: o for o in it["spec"].objects}
            for name, o in by_name.items():  # the task's movable objects, at their start
                if name in it["start"]:
                    rec.log(f"{self.root}/{slug(name)}", shape(o))
                    rec.log(f"{self.root}/{slug(name)}", transform(it["start"][name]))
            idx = [rr.TimeColumn(SESSION_TIMELINE, duration=t), rr.TimeColumn(WALL_TIMELINE, timestamp=w)]
            balls = sorted(n for n in it["objects"] if n.startswith(BALL_PREFIX))
            for name, a in it["objects"].items():
                if name in by_name:
                    a = a[keep]
                    rec.send_columns(f"{self.root}/{slug(name)}", indexes=idx, columns=rr.Transform3D.columns(
                        translation=a[:, :3], quaternion=wxyz_to_xyzw(a[:, 3:])))
            if balls:
                pts = np.stack([it["objects"][n][keep, :3] for n in balls], axis=1)  # (frames, balls, 3)
                rec.send_columns(f"{self.root}/balls", indexes=idx,
                                 columns=rr.Points3D.columns(positions=pts.reshape(-1, 3)).partition(
                                     [len(balls)] * len(t)))
                rec.set_time(SESSION_TIMELINE, duration=float(t[0]))
                rec.set_time(WALL_TIMELINE, timestamp=float(w[0]))
                rec.log(f"{self.root}/balls", rr.Points3D.from_fields(radii=BALL_RADIUS, colors=BALL_RGBA))
            if t_to is None or it["end"][0] <= t_to:
                rec.set_time(SESSION_TIMELINE, duration=float(it["end"][0]))
                rec.set_time(WALL_TIMELINE, timestamp=float(it["end"][1]))
                rec.log(self.root, rr.Clear(recursive=True))
