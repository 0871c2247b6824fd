"""The replay's two arms: the recorded arm (world/robot, one Transform3D column per body from the
/robot/state samples, posed by forward kinematics) and the preview's arm (world/preview_robot,
moving along each preview's executed or planned trajectory until the next preview or stage cuts
it short). Both gather their samples while the log is read and send them as columns at the end."""

from __future__ import annotations

import numpy as np

from study.log.records import RobotStateRecord
from study.replay.canvas import Canvas
from study.replay.layout import SESSION_TIMELINE, WALL_TIMELINE
from study.replay.objects import PreviewObjects


class RobotTrack:
    """The recorded arm: the /robot/state samples within range (and the latest one before it)."""

    def __init__(self, canvas: Canvas):
        self.canvas, self.out = canvas, canvas.out
        self.t: list[float] = []
        self.w: list[float] = []
        self.q: list[list[float]] = []
        self.hand: list = []
        self.before: tuple | None = None  # latest sample before t_from
        self.bad = 0  # samples without 6 finite joint angles

    def on_robot_state(self, m: RobotStateRecord, st=None) -> None:
        """Keep one joint-state sample (a bad one is counted, not drawn)."""
        q = m.qpos
        try:
            qa = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            qa = None
        if qa is None or qa.shape != (6,) or not np.all(np.isfinite(qa)):
            self.bad += 1
            return
        if self.out.in_range:
            self.t.append(self.out.t)
            self.w.append(self.out.wall)
            self.q.append(qa)
            self.hand.append(m.hand)
        elif not self.out.started:
            self.before = (qa, m.hand)

    def send(self, t_first: float | None) -> None:
        """Send the arm's body poses, starting at the range's start (home pose when nothing came before)."""
        import rerun as rr

        c = self.canvas
        t, w, q, hand = list(self.t), list(self.w), list(self.q), list(self.hand)
        t_start = c.t_from if c.t_from is not None else (t_first or 0.0)
        w_start = (self.w[0] - (self.t[0] - t_start)) if self.t else None
        if not t or t[0] > t_start:
            q0, h0 = self.before or (np.array(c.scene().home_qpos, float), "open")
            if w_start is None:
                w_start = self.out.wall - (self.out.t - t_start)
            t.insert(0, t_start)
            w.insert(0, w_start)
            q.insert(0, q0)
            hand.insert(0, h0)
        c.counts["robot_states"] = len(self.t)
        pos, quat = c.geom.body_poses(c.scene().kin, np.array(q), hand)
        idx = [rr.TimeColumn(SESSION_TIMELINE, duration=np.array(t)),
               rr.TimeColumn(WALL_TIMELINE, timestamp=np.array(w))]
        for b, bg in enumerate(c.geom.bodies):
            c.rec.send_columns(f"world/robot/{bg.entity}", indexes=idx,
                               columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=quat[:, b]))


class PreviewArm:
    """The preview's arm and the objects its execution moved: one animation per preview, each
    cleared a second after it ends or when the next preview or stage starts."""

    def __init__(self, canvas: Canvas):
        self.canvas, self.out = canvas, canvas.out
        self.ghost: list[tuple[np.ndarray, np.ndarray, np.ndarray, list]] = []  # (t, wall, qpos, hand)
        self.ghost_clears: list[tuple[float, float]] = []
        self.objects = PreviewObjects("world/preview_objects")

    def play(self, times: np.ndarray, q: np.ndarray, hands: list) -> float:
        """Animate trajectory `q` at `times` (shifted to start now); returns the session time it is cleared."""
        self.cut()
        t0 = times[0]
        self.ghost.append((self.out.t + (times - t0), self.out.wall + (times - t0), q, hands))
        end = self.out.t + float(times[-1] - t0) + 1.0
        self.ghost_clears.append((end, self.out.wall + (end - self.out.t)))
        return end

    def cut(self) -> None:
        """End the running animation now (a new preview or a stage change)."""
        self.objects.cut(self.out.t, self.out.wall)
        if self.ghost_clears and self.ghost_clears[-1][0] > self.out.t:
            self.ghost_clears[-1] = (self.out.t, self.out.wall)
            t, w, q, h = self.ghost[-1]
            keep = t < self.out.t
            self.ghost[-1] = (t[keep], w[keep], q[keep], [x for x, k in zip(h, keep) if k])

    def send(self) -> None:
        """Send every animation within the range (arm poses, then its clear), then the moved objects."""
        import rerun as rr

        c = self.canvas
        rec, t_to = c.rec, c.t_to
        for (t, w, q, hands), (tc, wc) in zip(self.ghost, self.ghost_clears):
            if not len(t) or (t_to is not None and t[0] > t_to):
                continue
            if t_to is not None:
                keep = t <= t_to
                t, w, q, hands = t[keep], w[keep], q[keep], [h for h, k in zip(hands, keep) if k]
            rec.set_time(SESSION_TIMELINE, duration=float(t[0]))
            rec.set_time(WALL_TIMELINE, timestamp=float(w[0]))
            for bg in c.geom.bodies:
                bg.log_static(rec, "world/preview_robot", static=False, alpha=110)
            pos, quat = c.geom.body_poses(c.scene().kin, q, hands)
            idx = [rr.TimeColumn(SESSION_TIMELINE, duration=t), rr.TimeColumn(WALL_TIMELINE, timestamp=w)]
            for b, bg in enumerate(c.geom.bodies):
                rec.send_columns(f"world/preview_robot/{bg.entity}", indexes=idx,
                                 columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=quat[:, b]))
            if t_to is None or tc <= t_to:
                rec.set_time(SESSION_TIMELINE, duration=tc)
                rec.set_time(WALL_TIMELINE, timestamp=wc)
                rec.log("world/preview_robot", rr.Clear(recursive=True))
        self.objects.send(rec, t_to)
