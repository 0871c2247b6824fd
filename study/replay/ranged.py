"""Logging into a Rerun stream within a time range (--from/--to) without losing the state before it."""

from __future__ import annotations

from typing import Any

from study.replay.layout import SESSION_TIMELINE, WALL_TIMELINE


class RangedOutput:
    """rec.log with a time range: before `t_from` only the latest value per entity is kept, and
    logged at t_from when the range starts; after `t_to` nothing is logged."""

    def __init__(self, rec, t_from: float | None, t_to: float | None):
        self.rec = rec
        self.t_from, self.t_to = t_from, t_to
        self.t = 0.0
        self.wall = 0.0
        self.pending: dict[tuple[str, str], Any] = {}
        self.started = t_from is None
        self.rows: dict[str, int] = {}

    def at(self, t: float, wall: float) -> None:
        """Set the time of what is logged next (session seconds `t`, wall-clock `wall`); crossing `t_from`
        starts the range."""
        self.t, self.wall = t, wall
        if not self.started and self.t_from is not None and t >= self.t_from:
            self.start(self.t_from, wall - (t - self.t_from))

    def start(self, t: float, wall: float) -> None:
        """Begin the range at (`t`, `wall`): log the kept latest values there, then go on at the current time."""
        self.started = True
        self._set_time(t, wall)
        for (path, _), arch in self.pending.items():
            self._log(path, arch)
        self.pending.clear()
        self._set_time(self.t, self.wall)

    @property
    def in_range(self) -> bool:
        """What is logged now is written (the range has started and `t_to` is not passed)."""
        return self.started and (self.t_to is None or self.t <= self.t_to)

    def _set_time(self, t: float, wall: float) -> None:
        self.rec.set_time(SESSION_TIMELINE, duration=t)
        self.rec.set_time(WALL_TIMELINE, timestamp=wall)

    def _log(self, path: str, arch) -> None:
        self.rec.log(path, arch)
        kind = type(arch).__name__
        self.rows[kind] = self.rows.get(kind, 0) + 1

    def log(self, path: str, arch) -> None:
        """rec.log(path, arch) at the current time inside the range; before it, keep only the latest
        value per (entity, archetype); after it, nothing."""
        if self.in_range:
            self._set_time(self.t, self.wall)
            self._log(path, arch)
        elif not self.started:
            key = (path, type(arch).__name__)
            self.pending.pop(key, None)
            self.pending[key] = arch

    def clear(self, path: str) -> None:
        """Clear `path` and everything under it (in the range), or drop what was kept for it (before)."""
        import rerun as rr

        if self.in_range:
            self._set_time(self.t, self.wall)
            self.rec.log(path, rr.Clear(recursive=True))
        elif not self.started:
            for key in [k for k in self.pending if k[0] == path or k[0].startswith(path + "/")]:
                del self.pending[key]
