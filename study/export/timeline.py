"""A session as a typed, time-ordered timeline: what an export draws, decoded once.

The exporters (study/export/foxglove.py) read only these records, never the log's dicts.
`read_timeline(path)` is the one place that reads the session log; it folds
`study.log.read_session` messages into records. (When `study.log.SessionHistory` is merged it
replaces the body of `read_timeline` and nothing else changes.)

Times: `t` is seconds on the session clock (`t_mono`, continuous across resumes); `time_ns` is
the record's place on the session's timeline in nanoseconds since the Unix epoch: wall-clock time
for a person's session, and for a simulated session the session clock from the time the
session started (so a simulated session lasts as long as the simulated session did).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from study.export.errors import ExportError

IDENTITY = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Box:
    """A c-keyframe: box centre, rotation (w-x-y-z), half-extents, hand orientation (w-x-y-z), hand."""

    center: tuple[float, float, float]
    rotation: tuple[float, float, float, float]
    half_extents: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    hand: str


@dataclass(frozen=True)
class Record:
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
    qpos: tuple[float, ...]  # the 6 arm joint angles, rad
    hand: str | None


@dataclass(frozen=True)
class SkillSnapshot(Record):
    stage: str
    reason: str
    boxes: tuple[Box, ...]
    skill_hash: str


@dataclass(frozen=True)
class KeyframeRecorded(Record):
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
    index: int
    position: tuple[float, float, float] | None
    success: bool
    tried: bool
    reason: str


@dataclass(frozen=True)
class PreviewResult(Record):
    stage: str
    success: bool
    qpos: tuple[tuple[float, ...], ...]  # the planned trajectory's arm joint angles
    goals: tuple[PreviewGoal, ...]


@dataclass(frozen=True)
class LogLine(Record):
    """One session event as text: channel, level (info, warning, error) and message."""

    channel: str
    level: str
    text: str


@dataclass
class SessionTimeline:
    path: str
    participant: str
    simulated: bool
    tasks: list[str]
    records: list[Record] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)
    report: str = ""
    salvaged: bool = False

    def of(self, kind: type) -> list:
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


def _box(d: Any) -> Box | None:
    if not isinstance(d, dict):
        return None
    c, h = _vec(d.get("center"), 3), _vec(d.get("half_extents"), 3)
    if c is None or h is None:
        return None
    return Box(c, _quat(d.get("rotation")), tuple(abs(v) for v in h), _quat(d.get("orientation")),
               "closed" if d.get("hand") == "closed" else "open")


def _brief(m: dict, limit: int = 200) -> str:
    s = ", ".join(f"{k}={v!r}" for k, v in m.items() if k not in ("t_mono", "t_wall"))
    return s if len(s) <= limit else s[:limit - 3] + "..."


def _text(channel: str, m: dict) -> tuple[str, str]:
    """A line of text and a level for a message (the event log of the export)."""
    ev = m.get("event")
    where = ", ".join(f"{k} {m[k]}" for k in ("condition", "task") if m.get(k) is not None)
    if channel == "/session":
        if ev == "start":
            a = m.get("assignment") if isinstance(m.get("assignment"), dict) else {}
            order = "-".join(str(x) for x in a.get("order") or [])
            return (f"session start: participant {m.get('participant')}"
                    f"{' (simulated)' if m.get('simulated') else ''}, order {order}"), "info"
        return f"session {ev}" + (f": {m.get('gap')}" if ev == "interrupted" else ""), (
            "warning" if ev in ("interrupted", "resume") else "info")
    if channel == "/phase":
        return f"{ev} {m.get('phase')}" + (f" ({where})" if where else ""), "info"
    if channel == "/timer":
        rem = _num(m.get("remaining_s"))
        return (f"timer {ev}" + (f": {int(rem // 60)}:{int(rem % 60):02d} left" if rem is not None else ""),
                "warning" if ev in ("warning", "locked") else "info")
    if channel == "/skill":
        sk = m.get("skill") if isinstance(m.get("skill"), dict) else {}
        n = len(sk.get("keyframes") or []) if isinstance(sk.get("keyframes"), list) else 0
        return f"skill {m.get('reason')}: {n} c-keyframes (hash {m.get('skill_hash')})", "info"
    if channel == "/preview" and ev == "result":
        plan = m.get("plan") if isinstance(m.get("plan"), dict) else {}
        if plan.get("success"):
            return "preview ok", "info"
        fk = plan.get("failed_keyframe")
        return (f"preview failed at c-keyframe {fk + 1 if isinstance(fk, int) else '?'}: "
                f"{plan.get('reason') or m.get('error') or ''}"), "warning"
    if channel == "/survey":
        return f"{m.get('instrument')} {m.get('question_id')}: {m.get('answer')!r}" + (
            f" ({m.get('condition')})" if m.get("condition") else ""), "info"
    if channel.startswith("/teach/"):
        idx = m.get("index")
        n = f" {idx + 1}" if isinstance(idx, int) and not isinstance(idx, bool) else ""
        d = m.get("demonstration")
        dem = f" (demonstration {d + 1})" if isinstance(d, int) and not isinstance(d, bool) else ""
        return f"{channel.rsplit('/', 1)[-1]} {ev}{n}{dem}" + (f" ({where})" if where else ""), (
            "warning" if ev == "demonstration_discarded" else "info")
    return f"{channel}: {_brief(m)}", "info"


def read_timeline(path: str | Path) -> SessionTimeline:
    """The session at `path` (participant folder or .mcap) as a SessionTimeline; ExportError if unreadable."""
    from study.log import read_session, segment_paths

    path = Path(path)
    if not path.exists():
        raise ExportError(f"{path}: no such session folder or log file. Fix: give a participant folder holding "
                          "session.mcap (e.g. sessions/P01) or an .mcap file")
    if path.is_dir() and not segment_paths(path):
        raise ExportError(f"{path}: no session log in this folder (no session.mcap). Fix: give the participant's "
                          "folder, e.g. sessions/P01, or an .mcap file")
    log = read_session(path)
    if not log.messages:
        raise ExportError(f"{path}: no readable messages in the log.\n{log.report()}\nFix: check that this is the "
                          "right session; an empty or cut-off file cannot be exported")
    start = next((m for ch, m in log.messages if ch == "/session" and m.get("event") == "start"), {})
    simulated = bool(start.get("simulated"))
    first = log.messages[0][1]
    t0 = _num(first.get("t_mono")) or 0.0
    w0 = _num(start.get("t_wall")) if start else None
    if w0 is not None:
        w0 -= (_num(start.get("t_mono")) or 0.0) - t0
    else:
        w0 = _num(first.get("t_wall")) or 0.0
    epoch = w0 - t0  # session clock 0 on the Unix timeline

    assignment = start.get("assignment") if isinstance(start.get("assignment"), dict) else {}
    order, tasks = list(assignment.get("order") or []), list(assignment.get("tasks") or [])
    cond_task: dict[str, tuple[int | None, str]] = {c: (i + 1, t) for i, (c, t) in enumerate(zip(order, tasks))}
    tl = SessionTimeline(str(path), str(start.get("participant") or (path.name if path.is_dir() else path.stem)),
                         simulated, [])
    tl.report, tl.salvaged = log.report(), log.salvaged
    protocol = start.get("protocol") if isinstance(start.get("protocol"), dict) else {}
    tl.metadata = {"participant": tl.participant, "simulated": str(simulated).lower(),
                   "condition_order": ",".join(str(c) for c in order), "tasks": ",".join(str(t) for t in tasks),
                   "protocol_name": str(protocol.get("name", "")),
                   "protocol_sha256": str(start.get("protocol_sha256", "")), "source": str(path)}
    stage: str | None = None
    t_prev, last_ns = t0, None

    def stage_of(m: dict, channel: str, t: float, ns: int) -> str | None:
        nonlocal stage
        cond, task, pos = m.get("condition"), m.get("task"), m.get("position")
        if isinstance(cond, str) and isinstance(task, str):
            if not isinstance(pos, int) and cond in cond_task:
                pos = cond_task[cond][0]
            cond_task[cond] = (pos if isinstance(pos, int) else None, task)
        elif isinstance(cond, str) and cond in cond_task:
            pos, task = cond_task[cond]
        elif not (cond is None and isinstance(task, str)):
            return stage
        if channel == "/phase" and m.get("phase") in ("final_survey", "done", "introduction"):
            return stage
        key = (f"{pos}_{cond}_{task}" if isinstance(pos, int) else f"{cond}_{task}") if isinstance(cond, str) else task
        if key != stage:
            stage = key
            if task not in tl.tasks:
                tl.tasks.append(task)
            tl.records.append(StageEntered(t, ns, key, task, cond if isinstance(cond, str) else None,
                                           pos if isinstance(pos, int) else None))
        return stage

    for channel, m in log.messages:
        t = _num(m.get("t_mono"))
        t = t_prev if t is None else t
        t_prev = t
        wall = _num(m.get("t_wall"))
        if simulated or wall is None:
            ns = int(round((epoch + t) * 1e9))
        else:
            ns = int(round(wall * 1e9))
        if last_ns is not None and ns < last_ns:  # a clock step back: keep the timeline ordered
            ns = last_ns
        last_ns = ns
        st = stage_of(m, channel, t, ns)
        ev = m.get("event")
        if channel == "/robot/state":
            q = _vec(m.get("qpos"), 6)
            if q is not None:
                tl.records.append(RobotState(t, ns, q, m.get("hand") if m.get("hand") in ("open", "closed") else None))
            continue
        text, level = _text(channel, m)
        tl.records.append(LogLine(t, ns, channel, level, text))
        if st is None:
            continue
        if channel == "/skill":
            sk = m.get("skill") if isinstance(m.get("skill"), dict) else {}
            raw = sk.get("keyframes") if isinstance(sk.get("keyframes"), list) else []
            boxes = tuple(b for b in (_box(k) for k in raw) if b is not None)
            tl.records.append(SkillSnapshot(t, ns, st, str(m.get("reason")), boxes, str(m.get("skill_hash") or "")))
        elif channel == "/teach/kinesthetic":
            d = m.get("demonstration")
            d = d if isinstance(d, int) and not isinstance(d, bool) else 0
            if ev in ("demonstration_started", "demonstration_discarded"):
                tl.records.append(DemonstrationCleared(t, ns, st, d))
            elif ev == "keyframe_recorded":
                kf = m.get("keyframe") if isinstance(m.get("keyframe"), dict) else {}
                p = _vec(kf.get("position"), 3)
                if p is not None:
                    hand = kf.get("hand") or m.get("hand")
                    tl.records.append(KeyframeRecorded(t, ns, st, d, p, _quat(kf.get("orientation")),
                                                       "closed" if hand == "closed" else "open"))
        elif channel == "/preview" and ev == "result" and isinstance(m.get("plan"), dict):
            plan = m["plan"]
            try:
                q = np.asarray(plan.get("qpos") or [], dtype=float).reshape(-1, 6)
            except (TypeError, ValueError):
                q = np.zeros((0, 6))
            q = q[np.all(np.isfinite(q), axis=1)]
            fk = plan.get("failed_keyframe")
            goals = []
            for o in plan.get("keyframes") or []:
                if isinstance(o, dict) and isinstance(o.get("index"), int):
                    good = bool(o.get("success"))
                    goals.append(PreviewGoal(o["index"], _vec(o.get("goal_position"), 3), good,
                                             good or (isinstance(fk, int) and o["index"] == fk),
                                             str(o.get("reason") or "")))
            tl.records.append(PreviewResult(t, ns, st, bool(plan.get("success")),
                                            tuple(tuple(float(v) for v in row) for row in q), tuple(goals)))
    return tl
