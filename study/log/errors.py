"""The log's one error base class and its kinds; every message names the file or folder and the fix."""

from __future__ import annotations

from study.errors import StudyError


class LogError(StudyError):
    """Base of the session log's errors."""


class SegmentLocked(LogError, RuntimeError):
    """Another open SessionWriter (usually another process) is writing a segment of this folder."""


class LogWriteError(LogError, OSError):
    """The log cannot be written (read-only folder, full disk, ...). Everything written before it stays
    readable; the message names the folder and what to do. Also an OSError, for callers that catch those."""


class LogReadError(LogError, OSError):
    """A log file cannot be opened or is too large to read; names the file."""
