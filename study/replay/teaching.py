"""The replay's teaching drawings: /teach/kinesthetic keyframes become each demonstration's points,
orientation arrows and path (world/<stage>/demos/<d>); /teach/gui edits and /skill snapshots keep
the stage's c-keyframes, drawn as boxes with one set of hand-orientation arrows per orientation
(world/<stage>/skill). A bad edit (an index out of range) is a warning, not the end of the replay."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from study.log.payloads import BoxPayload, KeyframePose, skill_boxes
from study.log.records import GuiRecord, KinestheticRecord, SkillRecord
from study.replay.canvas import Canvas, ReplayStage
from study.replay.geometry import quat_matrix, rgba8, wxyz_to_xyzw

OPEN_RGBA = rgba8((0.25, 0.6, 0.95, 1.0))
CLOSED_RGBA = rgba8((0.95, 0.55, 0.15, 1.0))
AXIS_RGBA = np.array([rgba8((0.9, 0.2, 0.2, 1)), rgba8((0.2, 0.8, 0.2, 1)), rgba8((0.2, 0.4, 0.95, 1))])
DEMO_PALETTE = [rgba8(c) for c in ((0.9, 0.3, 0.6, 1), (0.3, 0.75, 0.75, 1), (0.75, 0.7, 0.2, 1),
                                   (0.55, 0.4, 0.9, 1), (0.4, 0.8, 0.4, 1), (0.9, 0.5, 0.3, 1))]
ARROW_LEN = 0.06
KEYFRAME_ARROW_LEN = 0.03


@dataclass
class Keyframe:
    """A logged c-keyframe as arrays to draw."""

    center: np.ndarray
    rotation: np.ndarray  # wxyz
    half: np.ndarray
    orientation: np.ndarray  # wxyz
    hand: str
    #: every hand orientation, the first `orientation` (issue 27: a c-keyframe may have several)
    orientations: tuple = ()

    @classmethod
    def of(cls, b: BoxPayload | None) -> "Keyframe | None":
        """The c-keyframe of a logged one (study.log.payloads), as arrays to draw; None stays None."""
        if b is None:
            return None
        return cls(np.array(b.center), np.array(b.rotation), np.array(b.half_extents), np.array(b.orientation),
                   b.hand, tuple(np.array(o) for o in b.orientations))

    @classmethod
    def parse(cls, d: Any) -> "Keyframe | None":
        """The c-keyframe of a `CKeyframe.to_dict()` as logged, or None when it cannot be read."""
        return cls.of(BoxPayload.from_dict(d))


def axes(origins: np.ndarray, quats: Iterable, length: float):
    """Arrows along the x, y, z axes of each orientation (w-x-y-z), coloured red/green/blue."""
    origins = np.asarray(origins, dtype=float).reshape(-1, 3)
    o, v, c = [], [], []
    for p, q in zip(origins, quats):
        R = quat_matrix(q)
        for a in range(3):
            o.append(p)
            v.append(R[:, a] * length * (1.0 if a == 2 else 0.6))
            c.append(AXIS_RGBA[a])
    return (np.array(o).reshape(-1, 3), np.array(v).reshape(-1, 3), np.array(c, dtype=np.uint8).reshape(-1, 4))


class TeachingDrawer:
    """Draws the demonstrations and the skill's c-keyframes of each stage."""

    def __init__(self, canvas: Canvas):
        self.canvas, self.out = canvas, canvas.out

    def on_kinesthetic(self, m: KinestheticRecord, st: ReplayStage | None) -> None:
        """A demonstration started, discarded, a keyframe recorded or the hand toggled."""
        import rerun as rr

        c = self.canvas
        ev = m.event
        d = m.demonstration
        d = int(d) if isinstance(d, int) else 0
        c.text_row("events/teach/kinesthetic", f"{ev.replace('_', ' ') if isinstance(ev, str) else ev}"
                                               f" (demonstration {d + 1})"
                   + (f", hand {m.hand}" if ev == "hand" else ""),
                   "WARN" if ev == "demonstration_discarded" else "INFO")
        if st is None:
            return
        root = f"{st.root}/demos/{d}"
        if ev == "demonstration_started":
            st.demos[d] = []
            self.out.clear(root)
        elif ev == "demonstration_discarded":
            st.demos.pop(d, None)
            self.out.clear(root)
        elif ev == "keyframe_recorded":
            kp = KeyframePose.from_dict(m.keyframe)
            if kp is None:
                c.warn(f"keyframe_recorded at t_mono {self.out.t:.1f} s has no position; skipped")
                return
            st.demos.setdefault(d, []).append((np.array(kp.position), np.array(kp.orientation), kp.hand or m.hand))
            kfs = st.demos[d]
            c.count("keyframes")
            color = DEMO_PALETTE[d % len(DEMO_PALETTE)]
            pts = np.array([k[0] for k in kfs])
            self.out.log(f"{root}/keyframes", rr.Points3D(
                pts, radii=0.008, colors=[color] * len(kfs),
                labels=[f"d{d + 1} k{i + 1} {k[2] or ''}".strip() for i, k in enumerate(kfs)], show_labels=False))
            origins, vectors, colors = axes(pts, [k[1] for k in kfs], KEYFRAME_ARROW_LEN)
            self.out.log(f"{root}/orientation", rr.Arrows3D(origins=origins, vectors=vectors, colors=colors,
                                                             radii=0.002))
            if len(kfs) > 1:
                self.out.log(f"{root}/path", rr.LineStrips3D([pts], colors=[color], radii=0.0015))

    def on_gui(self, m: GuiRecord, st: ReplayStage | None) -> None:
        """A GUI edit of the skill: created, deleted, reordered, selected, moved/rotated/resized, undo."""
        c = self.canvas
        ev = m.event
        idx = m.index
        idx = int(idx) if isinstance(idx, int) and not isinstance(idx, bool) else None
        c.text_row("events/teach/gui", "undo" if ev == "undo" else f"c-keyframe {idx + 1 if idx is not None else '?'} {ev}"
                                       + (f" to {m.to_index + 1}" if ev == "reordered"
                                          and isinstance(m.to_index, int) else ""))
        if st is None:
            return
        if ev == "undo":  # the skill as it was before the undone edit
            boxes = skill_boxes(m.skill)
            if boxes is not None:
                st.skill = [k for k in map(Keyframe.of, boxes) if k is not None]
            st.selected = None
            self.draw_skill(st)
            return
        kf = Keyframe.parse(m.keyframe)
        sk = st.skill
        ok_idx = idx is not None and 0 <= idx < len(sk)
        if ev == "created":
            if kf is None:
                c.warn(f"gui created at t_mono {self.out.t:.1f} s without a valid keyframe")
            elif idx is None or not 0 <= idx <= len(sk):
                sk.append(kf)
            else:
                sk.insert(idx, kf)
            st.selected = idx if idx is not None else len(sk) - 1
        elif ev == "deleted":
            if ok_idx:
                sk.pop(idx)
            else:
                c.warn(f"gui deleted c-keyframe {idx} at t_mono {self.out.t:.1f} s: no such c-keyframe "
                       f"(the skill has {len(sk)})")
            st.selected = None
        elif ev == "reordered":
            to = m.to_index
            if ok_idx and isinstance(to, int) and 0 <= to < len(sk):
                sk.insert(to, sk.pop(idx))
                st.selected = to
            else:
                c.warn(f"gui reordered {idx} -> {to} at t_mono {self.out.t:.1f} s: index out of range")
        elif ev == "selected":
            st.selected = idx
        elif kf is not None:  # moved, rotated, resized, hand_toggled
            if ok_idx:
                sk[idx] = kf
            else:
                c.warn(f"gui {ev} c-keyframe {idx} at t_mono {self.out.t:.1f} s: no such c-keyframe "
                       f"(the skill has {len(sk)})")
            st.selected = idx
        self.draw_skill(st)

    def on_skill(self, m: SkillRecord, st: ReplayStage | None) -> None:
        """A snapshot of the whole skill: the stage's c-keyframes become it."""
        c = self.canvas
        reason = m.reason
        kfs = [Keyframe.of(b) for b in skill_boxes(m.skill) or []]
        bad = sum(k is None for k in kfs)
        if bad:
            c.warn(f"/skill ({reason}) at t_mono {self.out.t:.1f} s: {bad} unreadable c-keyframe(s) skipped")
        c.text_row("events/skill", f"skill {reason}: {len(kfs)} c-keyframes (hash {m.skill_hash})")
        if st is None:
            return
        st.skill = [k for k in kfs if k is not None]
        st.selected = None
        self.draw_skill(st)

    def draw_skill(self, st: ReplayStage, count: bool = True) -> None:
        """The stage's c-keyframes as boxes (the selected one thicker) and their orientation arrows."""
        import rerun as rr

        sk = st.skill
        n = len(sk)
        centers = np.array([k.center for k in sk]).reshape(n, 3)
        halves = np.array([k.half for k in sk]).reshape(n, 3)
        quats = [rr.Quaternion(xyzw=wxyz_to_xyzw(k.rotation)) for k in sk]
        colors = [CLOSED_RGBA if k.hand == "closed" else OPEN_RGBA for k in sk]
        radii = [0.004 if i == st.selected else 0.0015 for i in range(n)]
        labels = [f"{i + 1} ({k.hand})" for i, k in enumerate(sk)]
        self.out.log(f"{st.root}/skill/boxes", rr.Boxes3D(centers=centers, half_sizes=halves, quaternions=quats,
                                                           colors=colors, radii=radii, labels=labels,
                                                           fill_mode="majorwireframe"))
        # one set of axes per orientation (a c-keyframe may have several)
        origins, vectors, acolors = axes(np.array([k.center for k in sk for _ in k.orientations]).reshape(-1, 3),
                                         [o for k in sk for o in k.orientations], ARROW_LEN)
        self.out.log(f"{st.root}/skill/orientation", rr.Arrows3D(origins=origins.reshape(-1, 3),
                                                                  vectors=vectors.reshape(-1, 3),
                                                                  colors=acolors.reshape(-1, 4), radii=0.003))
        if count:
            self.canvas.count("box_rows")
