"""The one message for a session folder that cannot be written (read-only, full disk, not a folder).

Front-end commands catch the OSError a write raises and print this instead of a traceback: it
names the folder, what went wrong, and that what was written before stays readable (the log is
flushed as it goes), so the fix is to free space or choose another folder and --resume.
"""

from __future__ import annotations

import errno
from pathlib import Path

_WHY = {errno.ENOSPC: "the disk is full", errno.EROFS: "the file system is read-only",
        errno.EACCES: "permission denied", errno.EPERM: "permission denied",
        errno.ENOTDIR: "a part of the path is a file, not a folder", errno.EDQUOT: "the disk quota is used up"}


def storage_problem(folder: str | Path, err: OSError, resume_hint: str = "--resume") -> str:
    """The message for a session log that cannot be written in `folder`: why, whether what was written
    is kept, and the fix (continue with `resume_hint`, or start again when nothing was written)."""
    from study.log import segment_paths

    why = _WHY.get(err.errno or -1, err.strerror or str(err))
    where = f" ({err.filename})" if getattr(err, "filename", None) and str(err.filename) != str(folder) else ""
    try:
        started = bool(segment_paths(folder))
    except OSError:
        started = False
    if started:
        return (f"error: cannot write the session log in {folder}: {why}{where}. Everything written before "
                f"this is kept and readable. Fix: free space or make the folder writable, then continue "
                f"with {resume_hint}.")
    return (f"error: cannot write the session log in {folder}: {why}{where}; nothing was written. Fix: free "
            f"space, make the folder writable or choose another one, then start again.")
