"""A session as a typed, time-ordered timeline: what an export draws, decoded once.

The exporters (study/export/foxglove.py) read only these records, never the log's dicts.
`read_timeline(path)` is the one place that reads the session log: it takes the typed records of
`study.log.SessionHistory` (C2) and turns them into what is drawn.

Times: `t` is seconds on the session clock (`t_mono`, continuous across resumes); `time_ns` is
the record's place on the session's timeline, exactly the session log's own MCAP log_time:
epoch + t_mono, where the epoch is the wall-clock time at t_mono = 0 for a person's session and
a fixed epoch for a simulated one (the log's "clock" metadata), so a simulated session lasts as
long as the simulated session did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from study.export.errors import ExportError

if TYPE_CHECKING:
    from study.log.stages import Stage

IDENTITY = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Box:
    """A c-keyframe: box centre, rotation (w-x-y-z), half-extents, hand orientation (w-x-y-z), hand."""

    center: tuple[float, float, float]
    rotation: tuple[float, float, float, float]
    half_extents: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    hand: str
    #: every hand orientation, the first `orientation` (issue 27: a c-keyframe may have several)
    orientations: tuple = ()

    @property
    def all_orientations(self) -> tuple:
        """Every hand orientation of the c-keyframe (just `orientation` when `orientations` is empty)."""
        return self.orientations or (self.orientation,)


@dataclass(frozen=True)
class Record:
    """The base of every timeline record: `t`, session seconds, and `time_ns`, its MCAP log time (module docstring)."""

    t: float
    time_ns: int


@dataclass(frozen=True)
class StageEntered(Record):
    """A new stage (practice, or a condition's task): its objects replace the previous ones."""

    key: str
    task: str
    condition: str | None
    position: int | None


@dataclass(frozen=True)
class RobotState(Record):
    """The arm's joint angles (rad) and hand at one /robot/state sample."""

    qpos: tuple[float, ...]  # the 6 arm joint angles, rad
    hand: str | None


@dataclass(frozen=True)
class SkillSnapshot(Record):
    """The skill at one /skill record as boxes to draw, why it was logged and its content hash."""

    stage: str
    reason: str
    boxes: tuple[Box, ...]
    skill_hash: str


@dataclass(frozen=True)
class KeyframeRecorded(Record):
    """One kinesthetic keyframe: its stage and demonstration, tool position (m) and orientation (w-x-y-z)."""

    stage: str
    demonstration: int
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    hand: str


@dataclass(frozen=True)
class DemonstrationCleared(Record):
    """A demonstration started (its keyframes so far are none) or was discarded."""

    stage: str
    demonstration: int


@dataclass(frozen=True)
class PreviewGoal:
    """One c-keyframe's goal in a preview: where it was reached (m; None if never), and whether it was
    reached, tried at all, and why not."""

    index: int
    position: tuple[float, float, float] | None
    success: bool
    tried: bool
    reason: str


@dataclass(frozen=True)
class PreviewResult(Record):
    """A preview's outcome to draw: success, the arm's trajectory (joint angles, times s, hands), each
    keyframe's goal and, when logged, the objects as the physics moved them."""

    stage: str
    success: bool
    qpos: tuple[tuple[float, ...], ...]  # the planned trajectory's arm joint angles
    goals: tuple[PreviewGoal, ...]
    times: tuple[float, ...] = ()  # seconds of the trajectory, one per qpos row (from 0)
    hands: tuple[str, ...] = ()  # the hand ("open"/"closed") at each trajectory sample
    #: the plan's execution in the physics (`/preview` execution), when logged: the qpos/times/hands
    #: above are then the executed arm's, and these the objects at each time: start poses of every
    #: object, and (name, (frames, 7) array of x, y, z, qw, qx, qy, qz) of those that moved
    object_start: tuple[tuple[str, tuple, tuple], ...] = ()
    objects: tuple[tuple[str, Any], ...] = ()
    summary: str = ""  # what happened, in words (the execution's)


@dataclass(frozen=True)
class ObjectPoses(Record):
    """`/world/objects`: the poses of objects (all of them on a reset, else those that moved)."""

    stage: str
    reset: bool
    poses: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float, float]], ...]


@dataclass(frozen=True)
class LogLine(Record):
    """One session event as text: channel, level (info, warning, error) and message."""

    channel: str
    level: str
    text: str


@dataclass(frozen=True)
class FeedbackScore(Record):
    """A live-feedback result (a /feedback "result"): the training score and the failing scenes."""

    condition: str | None
    phase: str | None
    n_ok: int | None
    n_planned: int | None
    n_total: int | None
    failing: tuple[str, ...] = ()      # names of the practice scenes where the skill does not work


@dataclass
class SessionTimeline:
    """A session read for export (`read_timeline`): participant, tasks, the typed records in time
    order, the log's metadata and attachments, and what salvage reported."""

    path: str
    participant: str
    simulated: bool
    tasks: list[str]
    records: list[Record] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)
    report: str = ""
    salvaged: bool = False
    source_metadata: list[tuple[str, dict]] = field(default_factory=list)  # the log's own MCAP metadata
    attachments: list[tuple[str, str, bytes]] = field(default_factory=list)  # (name, media type, data)

    def of(self, kind: type) -> list:
        """The records of one type (e.g. RobotState), in time order."""
        return [r for r in self.records if isinstance(r, kind)]


# -- reading --------------------------------------------------------------------------------
def _num(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def _vec(x: Any, n: int) -> tuple | None:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return None
    return tuple(float(v) for v in a) if a.shape == (n,) and np.all(np.isfinite(a)) else None


def _quat(x: Any) -> tuple:
    q = _vec(x, 4)
    if q is None or np.linalg.norm(q) < 1e-9:
        return IDENTITY
    n = float(np.linalg.norm(q))
    return tuple(v / n for v in q)


def _boxes(skill: Any) -> tuple[Box, ...]:
    """The readable c-keyframes of a logged skill (study.log.payloads) as boxes to draw."""
    from study.log.payloads import skill_boxes

    return tuple(Box(b.center, b.rotation, b.half_extents, b.orientation, b.hand,
                     b.orientations if len(b.orientations) > 1 else ())
                 for b in skill_boxes(skill) or () if b is not None)


def _brief(r) -> str:
    m = r.to_dict()
    s = ", ".join(f"{k}={v!r}" for k, v in m.items() if k not in ("t_mono", "t_wall"))
    return s if len(s) <= 200 else s[:197] + "..."


def _text(r) -> tuple[str, str]:
    """A line of text and a level for a record (the event log of the export)."""
    from study.log import records as R

    ev = getattr(r, "event", None)
    where = ", ".join(f"{k} {getattr(r, k)}" for k in ("condition", "task") if getattr(r, k, None) is not None)
    if isinstance(r, R.SessionRecord):
        if ev == "start":
            a = r.assignment if isinstance(r.assignment, dict) else {}
            order = "-".join(str(x) for x in a.get("order") or [])
            return (f"session start: participant {r.participant}{' (simulated)' if r.simulated else ''}, "
                    f"order {order}"), "info"
        return f"session {ev}" + (f": {r.gap}" if ev == "interrupted" else ""), (
            "warning" if ev in ("interrupted", "resume") else "info")
    if isinstance(r, R.PhaseRecord):
        return f"{ev} {r.phase}" + (f" ({where})" if where else ""), "info"
    if isinstance(r, R.TimerRecord):
        rem = _num(r.remaining_s)
        return (f"timer {ev}" + (f": {int(rem // 60)}:{int(rem % 60):02d} left" if rem is not None else ""),
                "warning" if ev in ("warning", "locked") else "info")
    if isinstance(r, R.SkillRecord):
        sk = r.skill if isinstance(r.skill, dict) else {}
        n = len(sk["keyframes"]) if isinstance(sk.get("keyframes"), list) else 0
        return f"skill {r.reason}: {n} c-keyframes (hash {r.skill_hash})", "info"
    if isinstance(r, R.PreviewRecord):
        if ev != "result":
            return f"preview {ev} (skill {r.skill_hash})", "info"
        plan = _plan(r.plan)
        if plan is not None and plan.success:
            return "preview ok", "info"
        fk = plan.failed_keyframe if plan is not None else None
        return (f"preview failed at c-keyframe {fk + 1 if isinstance(fk, int) else '?'}: "
                f"{(plan.reason if plan is not None else '') or r.error or ''}"), "warning"
    if isinstance(r, R.SurveyRecord):
        return f"{r.instrument} {r.question_id}: {r.answer!r}" + (f" ({r.condition})" if r.condition else ""), "info"
    if isinstance(r, (R.KinestheticRecord, R.GuiRecord)):
        idx = getattr(r, "index", None)
        n = f" {idx + 1}" if isinstance(idx, int) and not isinstance(idx, bool) else ""
        d = getattr(r, "demonstration", None)
        dem = f" (demonstration {d + 1})" if isinstance(d, int) and not isinstance(d, bool) else ""
        return f"{r.channel.rsplit('/', 1)[-1]} {ev}{n}{dem}" + (f" ({where})" if where else ""), (
            "warning" if ev == "demonstration_discarded" else "info")
    if isinstance(r, R.ExperimenterRecord):
        return f"experimenter {ev}" + (f": {r.text}" if r.text else ""), "info"
    return f"{_channel(r)}: {_brief(r)}", "info"


def _channel(r) -> str:
    return r.channel or getattr(r, "channel_name", "") or "?"


def _epoch(h) -> float:
    """Unix seconds at t_mono = 0: the log's own clock (its "clock" metadata), as its log_time uses."""
    from study.log import SIMULATED_EPOCH

    for name, meta in h.metadata:
        if name == "clock" and "epoch_unix_s" in meta:
            try:
                return float(meta["epoch_unix_s"])
            except ValueError:
                break
    start = h.start
    if start is not None and start.simulated:
        return SIMULATED_EPOCH
    for r in h.records:  # a log older than the clock metadata: wall time at t_mono = 0
        if _num(r.t_wall) is not None and _num(r.t_mono) is not None:
            return r.t_wall - r.t_mono
    return SIMULATED_EPOCH


def read_timeline(path: str | Path) -> SessionTimeline:
    """The session at `path` (participant folder or .mcap) as a SessionTimeline; ExportError if unreadable.

    The one place the export reads a log: `study.log.SessionHistory` (C2) decodes and folds it."""
    from study.log import SessionHistory, segment_paths
    from study.log import records as R

    path = Path(path)
    if not path.exists():
        raise ExportError(f"{path}: no such session folder or log file. Fix: give a participant folder holding "
                          "session.mcap (e.g. sessions/P01) or an .mcap file")
    if path.is_dir() and not segment_paths(path):
        raise ExportError(f"{path}: no session log in this folder (no session.mcap). Fix: give the participant's "
                          "folder, e.g. sessions/P01, or an .mcap file")
    h = SessionHistory.read(path)
    if not h.records:
        raise ExportError(f"{path}: no readable messages in the log.\n{h.report()}\nFix: check that this is the "
                          "right session; an empty or cut-off file cannot be exported")
    start = h.start
    simulated = bool(start is not None and start.simulated)
    epoch = _epoch(h)
    assignment = start.assignment if start is not None and isinstance(start.assignment, dict) else {}
    order, tasks = list(assignment.get("order") or []), list(assignment.get("tasks") or [])
    participant = (start.participant if start is not None and start.participant else
                   (path.name if path.is_dir() else path.stem))
    tl = SessionTimeline(str(path), str(participant), simulated, [])
    tl.report, tl.salvaged = h.report(), h.salvaged
    protocol = start.protocol if start is not None and isinstance(start.protocol, dict) else {}
    tl.metadata = {"participant": tl.participant, "simulated": str(simulated).lower(),
                   "condition_order": ",".join(str(c) for c in order), "tasks": ",".join(str(t) for t in tasks),
                   "protocol_name": str(protocol.get("name", "")),
                   "protocol_sha256": str(start.protocol_sha256 or "") if start is not None else "",
                   "epoch_unix_s": repr(epoch), "source": str(path)}
    tl.source_metadata = [(n, dict(m)) for n, m in h.metadata]
    tl.attachments = list(h.attachments)
    t_prev = _num(h.records[0].t_mono) or 0.0
    entered: Stage | None = None
    last_ns = None
    for r, fold in zip(h.records, h.stages()):
        t = _num(r.t_mono)
        t = t_prev if t is None else t
        t_prev = t
        ns = max(0, int(round((epoch + t) * 1e9)))  # the log's own log_time: epoch + t_mono
        if last_ns is not None and ns < last_ns:  # keep the timeline ordered
            ns = last_ns
        last_ns = ns
        if fold is not None and fold is not entered:  # a new stage (SessionHistory.stages: the one fold)
            entered = fold
            if fold.task not in tl.tasks:
                tl.tasks.append(fold.task)
            tl.records.append(StageEntered(t, ns, fold.key, fold.task, fold.condition, fold.position))
        st = fold.key if fold is not None else None
        if isinstance(r, R.RobotStateRecord):
            q = _vec(r.qpos, 6)
            if q is not None:
                tl.records.append(RobotState(t, ns, q, r.hand if r.hand in ("open", "closed") else None))
            continue
        if isinstance(r, R.WorldObjectsRecord):  # like robot states: poses, not events
            if isinstance(r.objects, dict) and st is not None:
                poses = tuple((str(n), _vec(p.get("pos"), 3), _quat(p.get("quat"))) for n, p in r.objects.items()
                              if isinstance(p, dict) and _vec(p.get("pos"), 3) is not None)
                tl.records.append(ObjectPoses(t, ns, st, r.event == "reset", poses))
            continue
        text, level = _text(r)
        tl.records.append(LogLine(t, ns, _channel(r), level, text))
        if isinstance(r, R.FeedbackRecord) and r.event == "result":
            scenes = r.scenes if isinstance(r.scenes, list) else []
            tl.records.append(FeedbackScore(
                t, ns, r.condition, r.phase, r.n_ok, r.n_planned, r.n_total,
                tuple(str(sc.get("environment")) for sc in scenes if isinstance(sc, dict) and not sc.get("task_done"))))
        if st is None:
            continue
        if isinstance(r, R.SkillRecord):
            tl.records.append(SkillSnapshot(t, ns, st, str(r.reason), _boxes(r.skill), str(r.skill_hash or "")))
        elif isinstance(r, R.GuiRecord) and r.event == "undo" and isinstance(r.skill, dict):
            tl.records.append(SkillSnapshot(t, ns, st, "undo", _boxes(r.skill), ""))
        elif isinstance(r, R.KinestheticRecord):
            d = r.demonstration if isinstance(r.demonstration, int) and not isinstance(r.demonstration, bool) else 0
            if r.event in ("demonstration_started", "demonstration_discarded"):
                tl.records.append(DemonstrationCleared(t, ns, st, d))
            elif r.event == "keyframe_recorded":
                from study.log.payloads import KeyframePose

                kp = KeyframePose.from_dict(r.keyframe)
                if kp is not None:
                    hand = kp.hand or r.hand
                    tl.records.append(KeyframeRecorded(t, ns, st, d, kp.position, kp.orientation,
                                                       "closed" if hand == "closed" else "open"))
        elif isinstance(r, R.PreviewRecord) and r.event == "result" and isinstance(r.plan, dict):
            from ckf.planning import hands_at  # lazily: ckf.planning imports MuJoCo

            plan = _plan(r.plan)
            q, times = plan.qpos, plan.times
            if len(times) != len(q) or not np.all(np.isfinite(times)):
                times = np.arange(len(q)) * 0.1  # no usable times: a tenth of a second a sample
            keep = np.all(np.isfinite(q), axis=1)
            q, times = q[keep], times[keep]
            times = times - times[0] if len(times) else times
            hands = hands_at(times, plan.hand_events)
            fk = plan.failed_keyframe
            goals = [PreviewGoal(o.index, _vec(o.goal_position, 3), o.success,
                                 o.success or (isinstance(fk, int) and o.index == fk), o.reason)
                     for o in plan.keyframes]
            ex = _execution(r.execution)
            if ex is not None:  # what the page played: the executed arm, and the objects with it
                q, times, hands = ex["qpos"], ex["times"], ex["hands"]
            tl.records.append(PreviewResult(t, ns, st, plan.success,
                                            tuple(tuple(float(v) for v in row) for row in q), tuple(goals),
                                            tuple(float(x) for x in times), tuple(hands),
                                            ex["start"] if ex else (), ex["objects"] if ex else (),
                                            ex["summary"] if ex else ""))
    return tl


def _plan(d: Any):
    """A /preview result's plan as a ckf.planning.Plan (read tolerantly), or None without one."""
    if not isinstance(d, dict):
        return None
    from ckf.planning import Plan  # lazily: ckf.planning imports MuJoCo

    return Plan.from_dict(d)


def _execution(ex: Any) -> dict | None:
    """A /preview result's `execution` as arrays, or None when it has no usable timeline."""
    if not isinstance(ex, dict):
        return None
    try:
        times = np.asarray(ex.get("times") or [], dtype=float).reshape(-1)
        q = np.asarray(ex.get("qpos") or [], dtype=float).reshape(-1, 6)
    except (TypeError, ValueError):
        return None
    if len(times) < 2 or len(times) != len(q) or not (np.all(np.isfinite(times)) and np.all(np.isfinite(q))):
        return None
    hands = [h if h in ("open", "closed") else "open" for h in (ex.get("hand") or [])]
    hands = (hands + ["open"] * len(times))[:len(times)]
    objects = []
    for name, rows in (ex.get("objects") or {}).items():
        try:
            a = np.asarray(rows, dtype=float).reshape(-1, 7)
        except (TypeError, ValueError):
            continue
        if len(a) == len(times) and np.all(np.isfinite(a)):
            objects.append((str(name), a))
    start = tuple((str(n), _vec(p.get("pos"), 3), _quat(p.get("quat"))) for n, p in (ex.get("start") or {}).items()
                  if isinstance(p, dict) and _vec(p.get("pos"), 3) is not None)
    return {"times": times - times[0], "qpos": q, "hands": hands, "objects": tuple(objects), "start": start,
            "summary": str(ex.get("summary") or "")}
