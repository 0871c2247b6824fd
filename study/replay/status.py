"""The replay's status panel and timer plots: /phase and /timer records become the `status`
TextDocument (phase, condition, task, time left) and the timer/remaining_s, elapsed_s Scalars,
broken at each teaching phase's end so no line joins one condition's last value to the next's."""

from __future__ import annotations

import math

import numpy as np

from study.log.records import PhaseRecord, TimerRecord
from study.replay.canvas import Canvas, num
from study.replay.layout import SESSION_TIMELINE, WALL_TIMELINE


def mmss(s: float) -> str:
    """Seconds as m:ss (negative reads as 0:00)."""
    s = max(0.0, s)
    return f"{int(s // 60)}:{int(s % 60):02d}"


class StatusDrawer:
    """Draws /phase and /timer records: the status text and the timer's columns (sent at the end)."""

    def __init__(self, canvas: Canvas):
        self.canvas, self.out = canvas, canvas.out
        self.status = {"phase": None, "condition": None, "position": None, "task": None, "remaining": None,
                       "timer": None}
        self.timer: list[tuple[float, float, float, float]] = []
        self.timer_breaks: list[tuple[float, float]] = []  # teaching phase ends

    def on_phase(self, m: PhaseRecord, st=None) -> None:
        """A phase entered or left: an events/phase row and the status text."""
        ev, ph = m.event, m.phase
        extra = ""
        if ev == "exit" and ph == "teaching":
            tt = num(m.teaching_time_s)
            extra = (f": taught {tt:.0f} s" if tt is not None else "") + (" (locked at the limit)" if m.locked
                                                                          else "")
        where = ", ".join(f"{k} {v}" for k, v in (("condition", m.condition), ("task", m.task)) if v is not None)
        self.canvas.text_row("events/phase", f"{ev} {ph}" + (f" ({where})" if where else "") + extra)
        if ev == "enter":
            self.status.update(phase=ph, condition=m.condition, position=m.position,
                               task=m.task)
            if ph != "teaching":
                self.status["remaining"] = None
                self.status["timer"] = None
        elif ev == "exit":
            self.status["phase"] = f"{ph} (ended)"
        if ph == "teaching" and ev == "enter":
            self.status["remaining"] = self.canvas.constants.teaching_limit_s
        if ph == "teaching" and ev == "exit" and self.out.in_range:
            # the timer plot breaks here: no line from this phase's last value to the next one's 10:00
            self.timer_breaks.append((self.out.t, self.out.wall))
        self.log_status()

    def on_timer(self, m: TimerRecord, st=None) -> None:
        """A timer tick, warning or lock: a point on the timer plots, a row and the status text."""
        ev = m.event
        rem, el = num(m.remaining_s), num(m.elapsed_s)
        if rem is not None or el is not None:
            if self.out.in_range:
                self.timer.append((self.out.t, self.out.wall, rem if rem is not None else math.nan,
                                   el if el is not None else math.nan))
            self.status["remaining"] = rem
        self.status["timer"] = ev if ev != "tick" else None
        level = "WARN" if ev in ("warning", "locked") else "INFO"
        self.canvas.text_row("events/timer", f"timer {ev}" + (f": {mmss(rem)} left" if rem is not None else ""),
                             level)
        self.log_status()

    def log_status(self) -> None:
        """The status TextDocument as it stands now."""
        import rerun as rr

        s = self.status
        lines = [f"**Phase:** {s['phase'] or '-'}"]
        if s["condition"] or s["task"]:
            n = self.canvas.constants.conditions
            pos = (f" (condition {s['position']}" + (f" of {n})" if n else ")")) if s["position"] else ""
            lines.append(f"**Condition:** {s['condition'] or '-'}{pos}  \n**Task:** {s['task'] or '-'}")
        if s["remaining"] is not None:
            lines.append(f"**Time left:** {mmss(s['remaining'])}" + (f" ({s['timer']})" if s["timer"] else ""))
        self.out.log("status", rr.TextDocument("\n\n".join(lines), media_type=rr.MediaType.MARKDOWN))

    def send(self) -> None:
        """Send the timer's columns, cleared at each teaching phase's end."""
        import rerun as rr

        rec = self.canvas.rec
        if not self.timer:
            return
        a = np.array(self.timer, dtype=float)
        for col, name in ((2, "remaining_s"), (3, "elapsed_s")):
            keep = np.isfinite(a[:, col])
            if keep.any():
                rec.send_columns(f"timer/{name}",
                                 indexes=[rr.TimeColumn(SESSION_TIMELINE, duration=a[keep, 0]),
                                          rr.TimeColumn(WALL_TIMELINE, timestamp=a[keep, 1])],
                                 columns=rr.Scalars.columns(scalars=a[keep, col]))
                for t, w in self.timer_breaks:
                    rec.set_time(SESSION_TIMELINE, duration=t)
                    rec.set_time(WALL_TIMELINE, timestamp=w)
                    rec.log(f"timer/{name}", rr.Clear(recursive=False))
