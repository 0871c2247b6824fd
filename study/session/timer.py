"""The teaching timer: time spent teaching (pauses excluded), the protocol's ticks, warning and lock.

Pure bookkeeping on the session clock: `advance(now)` returns the /timer records that became
due since the last call, each stamped at the exact moment it fell due (a clock that jumps past
the limit still gets its ticks, its warning and a lock at exactly the limit). The limit, the
warning and the tick interval are the protocol's (`Protocol.timing`), never constants here.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class TimerRecord:
    """One /timer record: event ("tick", "warning", "locked"), when and how much time was left."""

    event: str
    t_mono: float
    elapsed_s: float
    remaining_s: float


class TeachingTimer:
    """The teaching clock of one condition, on session time (s): elapsed time with pauses excluded, the
    ticks, the warning at `warning_s` and the lock at `limit_s`. Pure: the runner logs what it returns."""

    def __init__(self, limit_s: float, warning_s: float, tick_s: float):
        self.limit_s, self.warning_s, self.tick_s = float(limit_s), float(warning_s), float(tick_s)
        self.elapsed_before = 0.0  # teaching seconds before the current run (pause/resume/restart)
        self.run_start: float | None = None  # session time the current run started (None: stopped)
        self.paused = self.warned = self.locked = False
        self.next_tick = tick_s

    def start(self, now: float, elapsed_s: float = 0.0, warned: bool = False) -> None:
        """Start (or, after a resume, continue) a teaching phase with `elapsed_s` already spent."""
        self.elapsed_before, self.warned = min(float(elapsed_s), self.limit_s), warned
        self.paused = self.locked = False
        self.run_start = now
        self.next_tick = (int(self.elapsed_before / self.tick_s) + 1) * self.tick_s

    def stop(self) -> None:
        """The teaching phase is over: the time spent stays readable; lock, warning, pause end here."""
        self.run_start = None
        self.paused = self.warned = self.locked = False

    def elapsed(self, now: float) -> float:
        """Teaching seconds spent at session time `now` (frozen while paused, locked or stopped)."""
        if self.run_start is None or self.paused or self.locked:
            return self.elapsed_before
        return self.elapsed_before + (now - self.run_start)

    @property
    def running(self) -> bool:
        """The clock is counting: started, not paused, not locked."""
        return self.run_start is not None and not self.paused and not self.locked

    def remaining(self, elapsed: float) -> float:
        """Seconds left before the limit at `elapsed` teaching seconds (negative past it)."""
        return self.limit_s - elapsed

    def pause(self, now: float) -> float:
        """Stop counting at session time `now`; returns the teaching seconds spent."""
        self.elapsed_before, self.run_start, self.paused = self.elapsed(now), now, True
        return self.elapsed_before

    def resume(self, now: float) -> None:
        """Count on from session time `now`."""
        self.paused, self.run_start = False, now

    def advance(self, now: float) -> list[TimerRecord]:
        """The records due by `now`, in order; the last is "locked" when the limit was reached."""
        if not self.running:
            return []
        out: list[TimerRecord] = []
        el = self.elapsed(now)
        base = self.run_start - self.elapsed_before  # session time at which elapsed was 0

        def warning() -> None:
            self.warned = True
            out.append(TimerRecord("warning", base + self.warning_s, self.warning_s, self.limit_s - self.warning_s))

        while self.next_tick <= min(el, self.limit_s):
            e = self.next_tick
            if not self.warned and e >= self.warning_s:
                warning()
            out.append(TimerRecord("tick", base + e, round(e, 3), round(self.limit_s - e, 3)))
            self.next_tick += self.tick_s
        if not self.warned and el >= self.warning_s:
            warning()
        if el >= self.limit_s:
            self.locked = True
            self.elapsed_before, self.run_start = self.limit_s, base + self.limit_s
            out.append(TimerRecord("locked", base + self.limit_s, self.limit_s, 0.0))
        return out


def time_phrase(s: float | None) -> str:
    """Seconds in words, as the protocol's warning gives them: "1 minute", "90 seconds" -> "1 minute
    30 seconds", "20 seconds"."""
    s = max(0, int(round(float(s or 0))))
    m, sec = divmod(s, 60)
    parts = ([f"{m} minute{'s' if m != 1 else ''}"] if m else []) + \
        ([f"{sec} second{'s' if sec != 1 else ''}"] if sec or not m else [])
    return " ".join(parts)
