"""Where a participant's log segments live: session.mcap, session.1.mcap, ... (one per resume)."""

from __future__ import annotations

import re
from pathlib import Path

SEGMENT_RE = re.compile(r"^session(?:\.(\d+))?\.mcap$")


def segment_paths(folder: str | Path) -> list[Path]:
    """The folder's log segments in order: session.mcap, session.1.mcap, session.2.mcap, ..."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return []
    for p in entries:
        m = SEGMENT_RE.match(p.name)
        if m and p.is_file():
            found.append((int(m.group(1) or 0), p))
    return [p for _, p in sorted(found)]


def next_segment_path(folder: str | Path) -> tuple[int, Path]:
    """(index, path) of the folder's next log segment: 0 and session.mcap in a new folder, else
    one past the last segment (session.<k>.mcap)."""
    segs = segment_paths(folder)
    if not segs:
        return 0, Path(folder) / "session.mcap"
    m = SEGMENT_RE.match(segs[-1].name)
    k = int(m.group(1) or 0) + 1
    return k, Path(folder) / f"session.{k}.mcap"


def session_files(path: str | Path) -> list[Path]:
    """The log files of a participant folder (in order) or of one .mcap file; FileNotFoundError if none."""
    path = Path(path)
    if path.is_dir():
        files = segment_paths(path)
        if not files:
            raise FileNotFoundError(f"{path}: no session.mcap in this folder")
        return files
    if path.is_file():
        return [path]
    raise FileNotFoundError(f"{path}: no such session folder or log file")
