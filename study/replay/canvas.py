"""What every drawer of the replay draws onto: the recording within --from/--to, the text rows
gathered per entity, the replay's own warnings and counts, and the MuJoCo scene of the session's
first task. One object, so the drawers (status, events, robot, teaching, preview) share one clock
and one set of counts instead of reaching into the converter."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from study.log.history import SessionHistory
from study.replay.geometry import SceneGeometry
from study.replay.layout import SESSION_TIMELINE, WALL_TIMELINE
from study.replay.objects import ObjectPoses
from study.replay.ranged import RangedOutput
from study.replay.source import StudyConstants


def num(x: Any) -> float | None:
    """`x` as a finite float, or None (a bool, a string, NaN or infinity is not a number here)."""
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def vec(x: Any, n: int) -> np.ndarray | None:
    """`x` as an array of `n` finite floats, or None."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return None
    return a if a.shape == (n,) and np.all(np.isfinite(a)) else None


class ReplayStage:
    """One stage of the session (a condition's task, or practice) as drawn under world/<key>: its
    skill's c-keyframes, the selected one, the demonstrations' keyframes and the task's objects."""

    def __init__(self, key: str, condition, position, task):
        self.key, self.condition, self.position, self.task = key, condition, position, task
        self.root = f"world/{key}"
        self.skill: list = []  # teaching.Keyframe
        self.selected: int | None = None
        self.demos: dict[int, list] = {}
        self.objects: ObjectPoses | None = None


class Canvas:
    """The recording `rec` of `history`, logged within t_from..t_to (RangedOutput `out`), with the
    text rows, warnings and counts the drawers add and the scene they pose the arm in."""

    def __init__(self, history: SessionHistory, rec, t_from: float | None, t_to: float | None):
        self.log, self.rec = history, rec
        self.constants = StudyConstants.of(history)
        self.t_from, self.t_to = t_from, t_to
        self.out = RangedOutput(rec, t_from, t_to)
        self.warnings: list[str] = []
        self.counts = {"robot_states": 0, "keyframes": 0, "box_rows": 0, "previews": 0, "text_rows": 0}
        self.text: dict[str, list] = {}
        self._geom: SceneGeometry | None = None
        self._scene = None

    def count(self, kind: str, n: int = 1) -> None:
        """Add `n` to the count of `kind` when the clock is within the range."""
        if self.out.in_range:
            self.counts[kind] = self.counts.get(kind, 0) + n

    def scene(self):
        """The MuJoCo scene of the log's first task (practice when it has none or it cannot be built)."""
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
        """The scene's bodies and meshes, to draw and pose."""
        self.scene()
        return self._geom

    def tasks_in_log(self) -> list[str]:
        """The tasks the log's records name, in order of first appearance."""
        seen = []
        for r in self.log.records:
            t = getattr(r, "task", None)
            if isinstance(t, str) and t not in seen:
                seen.append(t)
        return seen

    def warn(self, text: str) -> None:
        """A warning of the replay itself: kept for the caller and shown on events/replay."""
        self.warnings.append(text)
        self.text_row("events/replay", text, "WARN", force=True)

    def text_row(self, path: str, text: str, level: str = "INFO", force: bool = False) -> None:
        """One TextLog row on `path` at the current time (dropped outside the range unless `force`)."""
        if not (self.out.in_range or force):
            return
        self.text.setdefault(path, []).append((self.out.t, self.out.wall, text, level))
        self.counts["text_rows"] += 1

    def send_text(self) -> None:
        """Send the gathered text rows, one send_columns per entity."""
        import rerun as rr

        for path in sorted(self.text):
            rows = self.text[path]
            idx = [rr.TimeColumn(SESSION_TIMELINE, duration=[r[0] for r in rows]),
                   rr.TimeColumn(WALL_TIMELINE, timestamp=[r[1] for r in rows])]
            self.rec.send_columns(path, indexes=idx, columns=rr.TextLog.columns(text=[r[2] for r in rows],
                                                                                level=[r[3] for r in rows]))
