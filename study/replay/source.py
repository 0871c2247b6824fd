"""What the replay reads: the session (as a SessionHistory), the study's constants from its recorded
protocol, the times the user typed; every bad input is a ReplayError naming the path and the fix."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

from study.log.history import SessionHistory
from study.errors import StudyError


class ReplayError(StudyError):
    """Bad input for the replay: names the path and the fix. The CLI exits with code 2."""


@dataclass(frozen=True)
class StudyConstants:
    """What the replay shows that the study defines, from the protocol the session recorded."""

    teaching_limit_s: float | None  # None: neither the protocol nor the timer says
    conditions: int | None
    source: str  # "protocol", "timer" (the log's own timer records) or "unknown"

    @classmethod
    def of(cls, history: SessionHistory) -> "StudyConstants":
        """The constants of `history`'s session: from its recorded protocol, else the teaching limit a
        timer record implies (elapsed + remaining), else unknown."""
        from study.recorded import recorded_design

        p = recorded_design(history).protocol
        if p is not None:
            return cls(float(p.teaching_limit_s), len(p.conditions), "protocol")
        n = len(history.order) or None
        for c in history.conditions:  # the limit a timer record implies: elapsed + remaining
            for t in c.teaching.timer:
                if t.elapsed_s is not None and t.remaining_s is not None:
                    return cls(t.elapsed_s + t.remaining_s, n, "timer")
        return cls(None, n, "unknown")


def load_session(path: str | Path) -> SessionHistory:
    """The session's history, with errors that name the path and the fix (ReplayError)."""
    from study.log import LogError, segment_paths

    path = Path(path)
    if not path.exists():
        raise ReplayError(f"{path}: no such session folder or log file. Fix: give a participant folder "
                          "holding session.mcap (e.g. sessions/P01) or an .mcap file")
    if path.is_dir() and not segment_paths(path):
        others = sorted(p.name for p in path.glob("*.mcap"))
        hint = f" (it has {', '.join(others)}: pass that file directly)" if others else ""
        raise ReplayError(f"{path}: no session log in this folder: no session.mcap{hint}. Fix: give the "
                          "participant's folder, e.g. sessions/P01, or an .mcap file")
    try:
        log = SessionHistory.read(path)
    except (LogError, OSError) as e:
        raise ReplayError(f"{e}") from None
    if not log.records:
        notmcap = [s for s in log.segments if any("magic" in e for e in s.errors)]
        if notmcap:
            raise ReplayError(f"{notmcap[0].path}: not an MCAP file (it does not start with the MCAP magic "
                              "bytes). Fix: give a session log written by `study session` (session.mcap)")
        raise ReplayError(f"{path}: no readable messages in the log.\n{log.report()}\nFix: check that this is "
                          "the right session; an empty or cut-off file cannot be replayed")
    return log


def check_writable(save: Path) -> None:
    """Refuse, before reading anything, a --save path that cannot be written (read-only folder, full disk)."""
    from ckf.file_kinds import refusal

    why = refusal(save, overwrite=True)  # an existing .rrd is replaced; a device, FIFO or symlink never
    if why is not None:
        raise ReplayError(why)
    existed = save.exists()
    try:
        with open(save, "ab"):
            pass
    except OSError as e:
        raise ReplayError(f"{save.parent}: cannot write the recording {save.name} there ({e.strerror or e}). "
                          "Fix: choose a writable --save path") from None
    if not existed:
        save.unlink(missing_ok=True)


def has_display() -> bool:
    """Whether a viewer window can open here (macOS, Windows, or a DISPLAY / WAYLAND_DISPLAY set)."""
    import os

    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def parse_time(text: str) -> float:
    """Seconds from '95', '95.5', '1:35' or '0:01:35'."""
    s = str(text).strip()
    try:
        if ":" in s:
            parts = [float(p) for p in s.split(":")]
            if (len(parts) > 3 or any(not math.isfinite(p) or p < 0 for p in parts)
                    or any(p >= 60 for p in parts[1:])):  # '1:75' is a typo, not 135 s
                raise ValueError
            v = 0.0
            for p in parts:
                v = v * 60 + p
            return v
        v = float(s)
        if not math.isfinite(v) or v < 0:  # the session clock starts at 0
            raise ValueError
        return v
    except ValueError:
        raise ReplayError(f"{text!r} is not a time. Fix: give seconds on the session clock (t_mono), e.g. 95, "
                          "95.5 or 1:35") from None
