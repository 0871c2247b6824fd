"""A session's two ends, read without the records between: its start record and whether it ended.

For counting the orders in use (study.counterbalance, study simulate): O(1) records per session
through the last segment's summary, however long the sessions are; a last segment without a
summary (its writer was killed) is read in full.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from study.log.peek import SegmentEnds, read_ends
from study.log.records import PhaseRecord, SessionRecord, decode


@dataclasses.dataclass(frozen=True)
class SessionEnds:
    """A session's start and whether it ended, read without the records between (`read_ends`)."""

    path: str
    participant: str | None
    start: SessionRecord | None
    order: tuple[str, ...] | None
    completed: bool
    records_read: int
    group: str | None = None  # the between-subjects level the start recorded


def read_session_ends(path: str | Path) -> SessionEnds:
    """The start record and whether the session completed, reading O(1) records per session; falls
    back to reading the last segment in full when it has no summary (its writer was killed)."""
    ends: SegmentEnds = read_ends(path)
    completed = ends.ended
    if completed is None:
        from study.log.paths import segment_paths
        from study.log.reader import read_segment

        p = Path(path)
        files = segment_paths(p) if p.is_dir() else [p]
        msgs, _, _ = read_segment(files[-1])
        ends.records_read += len(msgs)
        recs = [decode(ch, m) for ch, m in msgs]
        completed = any((isinstance(r, SessionRecord) and r.event == "end")
                        or (isinstance(r, PhaseRecord) and r.event == "enter" and r.phase == "done")
                        for r in recs)
    start = decode("/session", ends.start) if ends.start is not None else None
    order = None
    if isinstance(start, SessionRecord) and isinstance(start.assignment, dict):
        order = tuple(str(c) for c in start.assignment.get("order") or ()) or None
    group = recorded_group(start) if isinstance(start, SessionRecord) else None
    return SessionEnds(str(path), start.participant if isinstance(start, SessionRecord) else None,
                       start if isinstance(start, SessionRecord) else None, order, bool(completed),
                       ends.records_read, group)


def recorded_group(r: SessionRecord) -> str | None:
    """The level a start (or resume) record names: its `group` field, else its assignment's."""
    if r.group is not None:
        return str(r.group)
    a = r.assignment if isinstance(r.assignment, dict) else {}
    return str(a["group"]) if a.get("group") is not None else None
