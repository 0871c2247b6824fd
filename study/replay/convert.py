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

Beside it: `source` (reading the session, the study constants, the user's times; ReplayError),
`layout` (blueprint, timelines, the reproducible stream), `ranged` (logging within --from/--to),
`geometry` (the MuJoCo scene's bodies and meshes).
"""

from __future__ import annotations

import hashlib
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from study.log.history import SessionHistory
from study.log.payloads import BoxPayload, KeyframePose, skill_boxes
from study.log.stages import Stage
from study.log.records import (ExperimenterRecord, FeedbackRecord, GuiRecord, KinestheticRecord, PhaseRecord, PreviewRecord, Record,
                               RobotStateRecord, SessionRecord, SkillRecord, SurveyRecord, TimerRecord,
                               WorldObjectsRecord)
from study.replay.geometry import SceneGeometry, rgba8, slug, wxyz_to_xyzw
from study.replay.objects import ObjectPoses, PreviewObjects
from study.replay.layout import (APPLICATION_ID, EYE_POSITION, EYE_TARGET, SESSION_TIMELINE, WALL_TIMELINE,
                                 blueprint, make_recording)
from study.replay.ranged import RangedOutput
from study.replay.source import (ReplayError, StudyConstants, check_writable, has_display, load_session,
                                 parse_time)

__all__ = ["APPLICATION_ID", "EYE_POSITION", "EYE_TARGET", "SESSION_TIMELINE", "WALL_TIMELINE", "ReplayError",
           "ReplayResult", "StudyConstants", "blueprint", "convert", "load_session", "log_ends_salvaged",
           "make_recording", "parse_time", "recording_id_for"]


OPEN_RGBA = rgba8((0.25, 0.6, 0.95, 1.0))
CLOSED_RGBA = rgba8((0.95, 0.55, 0.15, 1.0))
OK_RGBA = rgba8((0.2, 0.8, 0.3, 1.0))
FAIL_RGBA = rgba8((0.9, 0.15, 0.15, 1.0))
UNTRIED_RGBA = rgba8((0.6, 0.6, 0.6, 1.0))
AXIS_RGBA = np.array([rgba8((0.9, 0.2, 0.2, 1)), rgba8((0.2, 0.8, 0.2, 1)), rgba8((0.2, 0.4, 0.95, 1))])
DEMO_PALETTE = [rgba8(c) for c in ((0.9, 0.3, 0.6, 1), (0.3, 0.75, 0.75, 1), (0.75, 0.7, 0.2, 1),
                                   (0.55, 0.4, 0.9, 1), (0.4, 0.8, 0.4, 1), (0.9, 0.5, 0.3, 1))]
ARROW_LEN = 0.06
KEYFRAME_ARROW_LEN = 0.03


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


# -- helpers ----------------------------------------------------------------------------------
def _num(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def _vec(x: Any, n: int) -> np.ndarray | None:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return None
    return a if a.shape == (n,) and np.all(np.isfinite(a)) else None


def _rotmat(q_wxyz: np.ndarray) -> np.ndarray:
    from study.replay.geometry import quat_matrix

    return quat_matrix(q_wxyz)


def _mmss(s: float) -> str:
    s = max(0.0, s)
    return f"{int(s // 60)}:{int(s % 60):02d}"


def recording_id_for(history: SessionHistory, folder: Path) -> str:
    """A recording id fixed by the session: participant and the log's start record."""
    start = history.start
    first = start or (history.records[0] if history.records else None)
    participant = str((start.participant if start else None) or folder.name)
    key = "|".join(str(getattr(first, k, None)) for k in ("participant", "t_wall", "t_mono", "protocol_sha256"))
    h = hashlib.sha256(f"{participant}|{key}".encode()).hexdigest()[:16]
    return f"{slug(participant)}-{h}"


@dataclass
class _Keyframe:
    center: np.ndarray
    rotation: np.ndarray  # wxyz
    half: np.ndarray
    orientation: np.ndarray  # wxyz
    hand: str
    #: every hand orientation, the first `orientation` (issue 27: a c-keyframe may have several)
    orientations: tuple = ()

    @classmethod
    def of(cls, b: BoxPayload | None) -> "_Keyframe | None":
        """The c-keyframe of a logged one (study.log.payloads), as arrays to draw; None stays None."""
        if b is None:
            return None
        return cls(np.array(b.center), np.array(b.rotation), np.array(b.half_extents), np.array(b.orientation),
                   b.hand, tuple(np.array(o) for o in b.orientations))

    @classmethod
    def parse(cls, d: Any) -> "_Keyframe | None":
        """The c-keyframe of a `CKeyframe.to_dict()` as logged, or None when it cannot be read."""
        return cls.of(BoxPayload.from_dict(d))


class _Stage:
    def __init__(self, key: str, condition, position, task):
        self.key, self.condition, self.position, self.task = key, condition, position, task
        self.root = f"world/{key}"
        self.skill: list[_Keyframe] = []
        self.selected: int | None = None
        self.demos: dict[int, list] = {}
        self.objects: ObjectPoses | None = None


# -- the converter ----------------------------------------------------------------------------
class _Converter:
    def __init__(self, history: SessionHistory, folder: Path, rec, t_from, t_to, say: Callable[[str], None]):
        self.log, self.folder, self.rec, self.say = history, folder, rec, say
        self.constants = StudyConstants.of(history)
        self.t_from, self.t_to = t_from, t_to
        self.out = RangedOutput(rec, t_from, t_to)
        self.warnings: list[str] = []
        self.counts = {"robot_states": 0, "keyframes": 0, "box_rows": 0, "previews": 0, "text_rows": 0}
        self.stage: _Stage | None = None
        self.stages: dict[str, _Stage] = {}
        self._fold_record: Record | None = None  # the record being drawn and its stage (SessionHistory.stages)
        self._fold_stage: Stage | None = None
        self.status = {"phase": None, "condition": None, "position": None, "task": None, "remaining": None,
                       "timer": None}
        # columns gathered for send_columns
        self.robot_t: list[float] = []
        self.robot_w: list[float] = []
        self.robot_q: list[list[float]] = []
        self.robot_hand: list = []
        self.robot_before: tuple | None = None  # latest sample before t_from
        self.text: dict[str, list] = {}
        self.timer: list[tuple[float, float, float, float]] = []
        self.timer_breaks: list[tuple[float, float]] = []  # teaching phase ends
        self.ghost: list[tuple[np.ndarray, np.ndarray, np.ndarray, list]] = []  # (t, wall, qpos, hand)
        self.ghost_clears: list[tuple[float, float]] = []
        self.preview_objects = PreviewObjects("world/preview_objects")
        self.replayed = 0
        self.bad_robot = 0
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.wall_offset = 0.0
        self._geom: SceneGeometry | None = None
        self._scene = None

    # scene --------------------------------------------------------------------------------
    def scene(self):
        if self._scene is None:
            from ckf.scenes import build_scene

            tasks = [t for t in self.tasks_in_log() if t] or ["practice"]
            try:
                self._scene = build_scene(tasks[0])
            except Exception:
                self._scene = build_scene("practice")
            self._geom = SceneGeometry(self._scene.model, self._scene.data)
        return self._scene

    @property
    def geom(self) -> SceneGeometry:
        self.scene()
        return self._geom

    def tasks_in_log(self) -> list[str]:
        seen = []
        for r in self.log.records:
            t = getattr(r, "task", None)
            if isinstance(t, str) and t not in seen:
                seen.append(t)
        return seen

    def warn(self, text: str) -> None:
        self.warnings.append(text)
        self.text_row("events/replay", text, "WARN", force=True)

    def text_row(self, path: str, text: str, level: str = "INFO", force: bool = False) -> None:
        if not (self.out.in_range or force):
            return
        self.text.setdefault(path, []).append((self.out.t, self.out.wall, text, level))
        self.counts["text_rows"] += 1

    # static parts -------------------------------------------------------------------------
    def log_static(self) -> None:
        import rerun as rr

        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for p in self.geom.fixed_world(exclude_bodies=("objects", "obstacles")):
            rec.log(f"world/table/{slug(p.name)}", p.archetype(), static=True)
        for bg in self.geom.bodies:
            bg.log_static(rec, "world/robot")
        rec.log("replay", rr.TextDocument(self.log.report(), media_type="text/plain"), static=True)

    # stages -------------------------------------------------------------------------------
    def stage_for(self, m: Record) -> _Stage | None:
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
            self.clear_ghost()
        st = self.stages.get(key)
        if st is None:
            st = self.stages[key] = _Stage(key, fold.condition, fold.position, fold.task)
        self.stage = st
        self.log_objects(st)
        if st.skill:  # a stage seen before (e.g. messages after a resume): show its boxes again
            self.log_skill(st, count=False)
        return st

    def log_objects(self, st: _Stage) -> None:
        from ckf.tasks import UnknownTaskError, get_task

        try:
            spec = get_task(st.task)
        except UnknownTaskError as e:
            self.warn(f"stage {st.key}: {e}; its objects are not shown")
            return
        st.objects = ObjectPoses(f"{st.root}/objects", spec)
        st.objects.start(self.out)

    def on_world_objects(self, m: WorldObjectsRecord) -> None:
        st = self.stage_for(m)
        if st is None or st.objects is None or not isinstance(m.objects, dict):
            return
        if m.event == "reset":
            st.objects.start(self.out)
        n = st.objects.update(self.out, m.objects)
        if self.out.in_range:
            self.counts["object_poses"] = self.counts.get("object_poses", 0) + n

    # channel handlers ---------------------------------------------------------------------
    def handle(self, m: Record) -> None:
        h = _HANDLERS.get(type(m))
        if h is None:
            self.text_row("events/other", f"{getattr(m, 'channel_name', '') or m.channel}: "
                                          f"{_brief(getattr(m, 'extra', {}))}")
            return
        h(self, m)

    def on_session(self, m: SessionRecord) -> None:
        ev = m.event
        if ev == "start":
            a = m.assignment or {}
            order, tasks = a.get("order") or [], a.get("tasks") or []
            sim = " (simulated)" if m.simulated else ""
            self.text_row("events/session", f"session start: participant {m.participant}{sim}, "
                                            f"order {'-'.join(order)}, tasks {', '.join(tasks)}")
        elif ev == "interrupted":
            gap = m.gap
            self.text_row("events/session", f"session interrupted (the log resumes after a gap): {gap}", "WARN")
        elif ev == "resume":
            self.text_row("events/session", f"session resumed (segment {m.segment})", "WARN")
        else:
            self.text_row("events/session", f"session {ev}")

    def on_phase(self, m: PhaseRecord) -> None:
        self.stage_for(m)
        ev, ph = m.event, m.phase
        extra = ""
        if ev == "exit" and ph == "teaching":
            tt = _num(m.teaching_time_s)
            extra = (f": taught {tt:.0f} s" if tt is not None else "") + (" (locked at the limit)" if m.locked
                                                                          else "")
        where = ", ".join(f"{k} {v}" for k, v in (("condition", m.condition), ("task", m.task)) if v is not None)
        self.text_row("events/phase", f"{ev} {ph}" + (f" ({where})" if where else "") + extra)
        if ev == "enter":
            self.status.update(phase=ph, condition=m.condition, position=m.position,
                               task=m.task)
            if ph != "teaching":
                self.status["remaining"] = None
                self.status["timer"] = None
        elif ev == "exit":
            self.status["phase"] = f"{ph} (ended)"
        if ph == "teaching" and ev == "enter":
            self.status["remaining"] = self.constants.teaching_limit_s
        if ph == "teaching" and ev == "exit" and self.out.in_range:
            # the timer plot breaks here: no line from this phase's last value to the next one's 10:00
            self.timer_breaks.append((self.out.t, self.out.wall))
        self.log_status()

    def on_feedback(self, m: FeedbackRecord) -> None:
        """Live feedback as plots: the training score over the teaching time, and which practice
        scenes fail (their names) beside the sentence the participant saw."""
        import rerun as rr

        self.stage_for(m)
        if m.event == "result":
            for path, v in (("feedback/training_score", m.n_ok), ("feedback/planned", m.n_planned)):
                if isinstance(v, (int, float)):
                    self.out.log(path, rr.Scalars([float(v)]))
            failing = [sc for sc in (m.scenes or []) if isinstance(sc, dict) and not sc.get("task_done")]
            names = "; ".join(f"{sc.get('environment', '?')}"
                              + (f" (c-keyframe {sc['keyframe'] + 1})" if isinstance(sc.get("keyframe"), int) else "")
                              + (f": {sc['reason']}" if sc.get("reason") else "") for sc in failing)
            self.text_row("feedback/failing_scenes",
                          f"{m.n_ok}/{m.n_total} practice scenes work" + (f"; failing: {names}" if names else ""),
                          "WARN" if failing else "INFO")
            self.text_row("events/feedback", m.message or f"training score {m.n_ok}/{m.n_total}")
        elif m.event == "look":
            self.text_row("events/feedback", f"looked at practice scene {m.environment}")
        elif m.event == "error":
            self.text_row("events/feedback", f"feedback failed: {m.error}", "WARN")
        else:
            self.text_row("events/feedback", f"feedback {m.event}" + (f": {m.why}" if m.why else ""))

    def on_timer(self, m: TimerRecord) -> None:
        self.stage_for(m)
        ev = m.event
        rem, el = _num(m.remaining_s), _num(m.elapsed_s)
        if rem is not None or el is not None:
            if self.out.in_range:
                self.timer.append((self.out.t, self.out.wall, rem if rem is not None else math.nan,
                                   el if el is not None else math.nan))
            self.status["remaining"] = rem
        self.status["timer"] = ev if ev != "tick" else None
        level = "WARN" if ev in ("warning", "locked") else "INFO"
        self.text_row("events/timer", f"timer {ev}" + (f": {_mmss(rem)} left" if rem is not None else ""), level)
        self.log_status()

    def log_status(self) -> None:
        import rerun as rr

        s = self.status
        lines = [f"**Phase:** {s['phase'] or '-'}"]
        if s["condition"] or s["task"]:
            n = self.constants.conditions
            pos = (f" (condition {s['position']}" + (f" of {n})" if n else ")")) if s["position"] else ""
            lines.append(f"**Condition:** {s['condition'] or '-'}{pos}  \n**Task:** {s['task'] or '-'}")
        if s["remaining"] is not None:
            lines.append(f"**Time left:** {_mmss(s['remaining'])}" + (f" ({s['timer']})" if s["timer"] else ""))
        self.out.log("status", rr.TextDocument("\n\n".join(lines), media_type=rr.MediaType.MARKDOWN))

    def on_robot_state(self, m: RobotStateRecord) -> None:
        self.stage_for(m)
        q = m.qpos
        try:
            qa = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            qa = None
        if qa is None or qa.shape != (6,) or not np.all(np.isfinite(qa)):
            self.bad_robot += 1
            return
        if self.out.in_range:
            self.robot_t.append(self.out.t)
            self.robot_w.append(self.out.wall)
            self.robot_q.append(qa)
            self.robot_hand.append(m.hand)
        elif not self.out.started:
            self.robot_before = (qa, m.hand)

    def on_teach_kinesthetic(self, m: KinestheticRecord) -> None:
        import rerun as rr

        st = self.stage_for(m)
        ev = m.event
        d = m.demonstration
        d = int(d) if isinstance(d, int) else 0
        self.text_row("events/teach/kinesthetic", f"{ev.replace('_', ' ') if isinstance(ev, str) else ev}"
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
                self.warn(f"keyframe_recorded at t_mono {self.out.t:.1f} s has no position; skipped")
                return
            st.demos.setdefault(d, []).append((np.array(kp.position), np.array(kp.orientation), kp.hand or m.hand))
            kfs = st.demos[d]
            if self.out.in_range:
                self.counts["keyframes"] += 1
            color = DEMO_PALETTE[d % len(DEMO_PALETTE)]
            pts = np.array([k[0] for k in kfs])
            self.out.log(f"{root}/keyframes", rr.Points3D(
                pts, radii=0.008, colors=[color] * len(kfs),
                labels=[f"d{d + 1} k{i + 1} {k[2] or ''}".strip() for i, k in enumerate(kfs)], show_labels=False))
            origins, vectors, colors = _axes(pts, [k[1] for k in kfs], KEYFRAME_ARROW_LEN)
            self.out.log(f"{root}/orientation", rr.Arrows3D(origins=origins, vectors=vectors, colors=colors,
                                                             radii=0.002))
            if len(kfs) > 1:
                self.out.log(f"{root}/path", rr.LineStrips3D([pts], colors=[color], radii=0.0015))

    def on_teach_gui(self, m: GuiRecord) -> None:
        st = self.stage_for(m)
        ev = m.event
        idx = m.index
        idx = int(idx) if isinstance(idx, int) and not isinstance(idx, bool) else None
        self.text_row("events/teach/gui", "undo" if ev == "undo" else f"c-keyframe {idx + 1 if idx is not None else '?'} {ev}"
                                          + (f" to {m.to_index + 1}" if ev == "reordered"
                                             and isinstance(m.to_index, int) else ""))
        if st is None:
            return
        if ev == "undo":  # the skill as it was before the undone edit
            boxes = skill_boxes(m.skill)
            if boxes is not None:
                st.skill = [k for k in map(_Keyframe.of, boxes) if k is not None]
            st.selected = None
            self.log_skill(st)
            return
        kf = _Keyframe.parse(m.keyframe)
        sk = st.skill
        ok_idx = idx is not None and 0 <= idx < len(sk)
        if ev == "created":
            if kf is None:
                self.warn(f"gui created at t_mono {self.out.t:.1f} s without a valid keyframe")
            elif idx is None or not 0 <= idx <= len(sk):
                sk.append(kf)
            else:
                sk.insert(idx, kf)
            st.selected = idx if idx is not None else len(sk) - 1
        elif ev == "deleted":
            if ok_idx:
                sk.pop(idx)
            else:
                self.warn(f"gui deleted c-keyframe {idx} at t_mono {self.out.t:.1f} s: no such c-keyframe "
                          f"(the skill has {len(sk)})")
            st.selected = None
        elif ev == "reordered":
            to = m.to_index
            if ok_idx and isinstance(to, int) and 0 <= to < len(sk):
                sk.insert(to, sk.pop(idx))
                st.selected = to
            else:
                self.warn(f"gui reordered {idx} -> {to} at t_mono {self.out.t:.1f} s: index out of range")
        elif ev == "selected":
            st.selected = idx
        elif kf is not None:  # moved, rotated, resized, hand_toggled
            if ok_idx:
                sk[idx] = kf
            else:
                self.warn(f"gui {ev} c-keyframe {idx} at t_mono {self.out.t:.1f} s: no such c-keyframe "
                          f"(the skill has {len(sk)})")
            st.selected = idx
        self.log_skill(st)

    def on_skill(self, m: SkillRecord) -> None:
        st = self.stage_for(m)
        reason = m.reason
        kfs = [_Keyframe.of(b) for b in skill_boxes(m.skill) or []]
        bad = sum(k is None for k in kfs)
        if bad:
            self.warn(f"/skill ({reason}) at t_mono {self.out.t:.1f} s: {bad} unreadable c-keyframe(s) skipped")
        self.text_row("events/skill", f"skill {reason}: {len(kfs)} c-keyframes (hash {m.skill_hash})")
        if st is None:
            return
        st.skill = [k for k in kfs if k is not None]
        st.selected = None
        self.log_skill(st)

    def log_skill(self, st: _Stage, count: bool = True) -> None:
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
        origins, vectors, acolors = _axes(np.array([k.center for k in sk for _ in k.orientations]).reshape(-1, 3),
                                          [o for k in sk for o in k.orientations], ARROW_LEN)
        self.out.log(f"{st.root}/skill/orientation", rr.Arrows3D(origins=origins.reshape(-1, 3),
                                                                  vectors=vectors.reshape(-1, 3),
                                                                  colors=acolors.reshape(-1, 4), radii=0.003))
        if self.out.in_range and count:
            self.counts["box_rows"] += 1

    def on_preview(self, m: PreviewRecord) -> None:
        import rerun as rr

        st = self.stage_for(m)
        ev = m.event
        if ev != "result":
            self.text_row("events/preview", f"preview {ev} (skill {m.skill_hash})")
            return
        if not isinstance(m.plan, dict):
            self.text_row("events/preview", f"preview result without a plan: {m.error or 'no plan'}", "WARN")
            return
        from ckf.planning import Plan, hands_at  # lazily: ckf.planning imports MuJoCo

        plan = Plan.from_dict(m.plan)
        ok, fk = plan.success, plan.failed_keyframe
        msg = ("preview ok" if ok else
               f"preview failed at c-keyframe {fk + 1 if isinstance(fk, int) else '?'}: {plan.reason}")
        self.text_row("events/preview", msg, "INFO" if ok else "WARN")
        if st is None:
            return
        q, times = plan.qpos, plan.times
        if len(times) != len(q):
            times = np.arange(len(q)) * 0.1
        root = f"{st.root}/preview"
        if len(q):
            path = self.geom.tool_positions(self.scene().kin, q)
            self.out.log(f"{root}/path", rr.LineStrips3D([path], colors=[OK_RGBA if ok else FAIL_RGBA], radii=0.003))
        else:
            self.out.clear(f"{root}/path")
        pts, colors, labels = [], [], []
        for o in plan.keyframes:
            i = o.index
            g = _vec(o.goal_position, 3)
            if g is None and 0 <= i < len(st.skill):
                g = st.skill[i].center
            if g is None:
                continue
            good = o.success
            tried = good or (isinstance(fk, int) and i == fk)
            pts.append(g)
            colors.append(OK_RGBA if good else FAIL_RGBA if tried else UNTRIED_RGBA)
            labels.append(f"{i + 1}: " + ("ok" if good else (o.reason or "failed")))
        self.out.log(f"{root}/keyframes", rr.Points3D(np.array(pts).reshape(-1, 3), colors=colors, labels=labels,
                                                      radii=0.012))
        ex = m.execution if isinstance(m.execution, dict) else {}
        if ex:
            self.text_row("events/preview", f"executed: {ex.get('summary') or ex.get('reason') or ''} "
                                            f"(task {'done' if ex.get('done') else 'not done'})",
                          "INFO" if ex.get("done") else "WARN")
        if self.out.in_range:
            self.counts["previews"] += 1
            try:
                ex_q = np.asarray(ex.get("qpos") or [], dtype=float).reshape(-1, 6)
                ex_t = np.asarray(ex.get("times") or [], dtype=float).reshape(-1)
            except (TypeError, ValueError):
                ex_q, ex_t = np.zeros((0, 6)), np.zeros(0)
            if len(ex_t) >= 2 and len(ex_t) == len(ex_q):  # what the page played: the executed arm
                q, times = ex_q, ex_t
            if len(q):
                self.clear_ghost()
                t0 = times[0]
                if len(ex_t) >= 2 and times is ex_t:
                    hands = [h if h in ("open", "closed") else "open" for h in (ex.get("hand") or [])]
                    hands = (hands + ["open"] * len(times))[:len(times)]
                else:
                    hands = hands_at(times, plan.hand_events)
                self.ghost.append((self.out.t + (times - t0), self.out.wall + (times - t0), q, hands))
                end = self.out.t + float(times[-1] - t0) + 1.0
                self.ghost_clears.append((end, self.out.wall + (end - self.out.t)))
                if ex and st.objects is not None:
                    self.preview_objects.add(st.objects.spec, self.out.t, self.out.wall, ex, end)

    def clear_ghost(self) -> None:
        # a new preview or a stage change ends the previous preview's animation now
        self.preview_objects.cut(self.out.t, self.out.wall)
        if self.ghost_clears and self.ghost_clears[-1][0] > self.out.t:
            self.ghost_clears[-1] = (self.out.t, self.out.wall)
            t, w, q, h = self.ghost[-1]
            keep = t < self.out.t
            self.ghost[-1] = (t[keep], w[keep], q[keep], [x for x, k in zip(h, keep) if k])

    def on_survey(self, m: SurveyRecord) -> None:
        self.text_row("events/survey", f"{m.instrument} {m.question_id}: {m.answer!r}"
                                       + (f" ({m.condition})" if m.condition else ""))

    def on_experimenter(self, m: ExperimenterRecord) -> None:
        text = m.text
        self.text_row("events/experimenter", f"experimenter {m.event}" + (f": {text}" if text else ""))

    # run ----------------------------------------------------------------------------------
    def run(self) -> None:
        self.log_static()
        last_wall = None
        for m, fold in zip(self.log.records, self.log.stages()):
            self._fold_record, self._fold_stage = m, fold
            t = _num(m.t_mono)
            w = _num(m.t_wall)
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
                self.warn(f"{getattr(m, 'channel_name', '') or m.channel} message at t_mono {t:.1f} s could not be shown: {type(e).__name__}: {e}")
        if not self.out.started:
            if self.t_from is not None and self.t_last is not None and self.t_from > self.t_last:
                self.warn(f"--from {self.t_from:g} s is after the log's last message (t_mono {self.t_last:.1f} s): "
                          "nothing in range")
            self.out.start(self.t_from if self.t_from is not None else 0.0,
                           self.out.wall + ((self.t_from or 0.0) - self.out.t))
        if self.bad_robot:
            self.warn(f"{self.bad_robot} /robot/state message(s) without 6 finite joint angles skipped")
        if self.log.missing:
            self.warn(f"{len(self.log.missing)} message(s) lack required fields (e.g. {self.log.missing[0][1]} "
                      f"missing {', '.join(self.log.missing[0][2])})")
        if self.log.salvaged:
            # an earlier segment cut by an interruption the session was resumed from: say so where
            # it was cut; only a damaged LAST segment is where the replay ends
            for seg in self.log.segments[:-1]:
                if not seg.ok:
                    self.out.t = seg.last_t_mono if seg.last_t_mono is not None else (self.t_first or 0.0)
                    self.warn(f"{Path(seg.path).name} was cut here (the session was interrupted, then resumed "
                              f"in the next segment): {seg.describe()}")
            if not self.log.segments[-1].ok:
                self.out.t = self.t_last if self.t_last is not None else 0.0
                text = ("the log ends here: it was salvaged (a truncated or damaged file); the replay shows "
                        "what could be read.\n" + self.log.report())
                self.warn(text)
        self.send_robot()
        self.send_ghost()
        self.preview_objects.send(self.rec, self.t_to)
        self.send_columns_text()
        self.send_timer()

    def send_robot(self) -> None:
        import rerun as rr

        t, w, q, hand = list(self.robot_t), list(self.robot_w), list(self.robot_q), list(self.robot_hand)
        t_start = self.t_from if self.t_from is not None else (self.t_first or 0.0)
        w_start = (self.robot_w[0] - (self.robot_t[0] - t_start)) if self.robot_t else None
        if not t or t[0] > t_start:
            q0, h0 = self.robot_before or (np.array(self.scene().home_qpos, float), "open")
            if w_start is None:
                w_start = self.out.wall - (self.out.t - t_start)
            t.insert(0, t_start)
            w.insert(0, w_start)
            q.insert(0, q0)
            hand.insert(0, h0)
        self.counts["robot_states"] = len(self.robot_t)
        pos, quat = self.geom.body_poses(self.scene().kin, np.array(q), hand)
        idx = [rr.TimeColumn(SESSION_TIMELINE, duration=np.array(t)),
               rr.TimeColumn(WALL_TIMELINE, timestamp=np.array(w))]
        for b, bg in enumerate(self.geom.bodies):
            self.rec.send_columns(f"world/robot/{bg.entity}", indexes=idx,
                                  columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=quat[:, b]))

    def send_ghost(self) -> None:
        import rerun as rr

        for (t, w, q, hands), (tc, wc) in zip(self.ghost, self.ghost_clears):
            if not len(t) or (self.t_to is not None and t[0] > self.t_to):
                continue
            if self.t_to is not None:
                keep = t <= self.t_to
                t, w, q, hands = t[keep], w[keep], q[keep], [h for h, k in zip(hands, keep) if k]
            self.rec.set_time(SESSION_TIMELINE, duration=float(t[0]))
            self.rec.set_time(WALL_TIMELINE, timestamp=float(w[0]))
            for bg in self.geom.bodies:
                bg.log_static(self.rec, "world/preview_robot", static=False, alpha=110)
            pos, quat = self.geom.body_poses(self.scene().kin, q, hands)
            idx = [rr.TimeColumn(SESSION_TIMELINE, duration=t), rr.TimeColumn(WALL_TIMELINE, timestamp=w)]
            for b, bg in enumerate(self.geom.bodies):
                self.rec.send_columns(f"world/preview_robot/{bg.entity}", indexes=idx,
                                      columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=quat[:, b]))
            if self.t_to is None or tc <= self.t_to:
                self.rec.set_time(SESSION_TIMELINE, duration=tc)
                self.rec.set_time(WALL_TIMELINE, timestamp=wc)
                self.rec.log("world/preview_robot", rr.Clear(recursive=True))

    def send_columns_text(self) -> None:
        import rerun as rr

        for path in sorted(self.text):
            rows = self.text[path]
            idx = [rr.TimeColumn(SESSION_TIMELINE, duration=[r[0] for r in rows]),
                   rr.TimeColumn(WALL_TIMELINE, timestamp=[r[1] for r in rows])]
            self.rec.send_columns(path, indexes=idx, columns=rr.TextLog.columns(text=[r[2] for r in rows],
                                                                                level=[r[3] for r in rows]))

    def send_timer(self) -> None:
        import rerun as rr

        if not self.timer:
            return
        a = np.array(self.timer, dtype=float)
        for col, name in ((2, "remaining_s"), (3, "elapsed_s")):
            keep = np.isfinite(a[:, col])
            if keep.any():
                self.rec.send_columns(f"timer/{name}",
                                      indexes=[rr.TimeColumn(SESSION_TIMELINE, duration=a[keep, 0]),
                                               rr.TimeColumn(WALL_TIMELINE, timestamp=a[keep, 1])],
                                      columns=rr.Scalars.columns(scalars=a[keep, col]))
                for t, w in self.timer_breaks:
                    self.rec.set_time(SESSION_TIMELINE, duration=t)
                    self.rec.set_time(WALL_TIMELINE, timestamp=w)
                    self.rec.log(f"timer/{name}", rr.Clear(recursive=False))


def _axes(origins: np.ndarray, quats: Iterable, length: float):
    """Arrows along the x, y, z axes of each orientation (w-x-y-z), coloured red/green/blue."""
    origins = np.asarray(origins, dtype=float).reshape(-1, 3)
    o, v, c = [], [], []
    for p, q in zip(origins, quats):
        R = _rotmat(q)
        for a in range(3):
            o.append(p)
            v.append(R[:, a] * length * (1.0 if a == 2 else 0.6))
            c.append(AXIS_RGBA[a])
    return (np.array(o).reshape(-1, 3), np.array(v).reshape(-1, 3), np.array(c, dtype=np.uint8).reshape(-1, 4))


_HANDLERS: dict[type, Callable] = {
    SessionRecord: _Converter.on_session, PhaseRecord: _Converter.on_phase, TimerRecord: _Converter.on_timer,
    RobotStateRecord: _Converter.on_robot_state, KinestheticRecord: _Converter.on_teach_kinesthetic,
    GuiRecord: _Converter.on_teach_gui, SkillRecord: _Converter.on_skill, PreviewRecord: _Converter.on_preview,
    WorldObjectsRecord: _Converter.on_world_objects,
    SurveyRecord: _Converter.on_survey, ExperimenterRecord: _Converter.on_experimenter,
    FeedbackRecord: _Converter.on_feedback}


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


