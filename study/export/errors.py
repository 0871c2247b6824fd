"""The export's error: bad input or output for `study export`, naming the path and the fix."""

from __future__ import annotations

from study.errors import StudyError


class ExportError(StudyError):
    """A session that cannot be exported, or an output that cannot be written. The CLI exits 2."""
