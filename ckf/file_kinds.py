"""What kind of file a path is: commands read and write regular files only, and never write
through a symbolic link.

Reading: `not_regular(path)` says why a path given as an input (a protocol, a results CSV) is not
a file to read; a FIFO would block the reader forever, a device never end.

Every command that writes a file (an export, a recording, a report, a skill, stored environments)
asks `refusal(path, overwrite)` before it starts and `replace_checked(tmp, path, overwrite)` when it
moves the finished file into place: a device node (`/dev/full`), a FIFO, a socket or a folder at the
path is refused even with --overwrite (replacing `/dev/null` with a regular file breaks the machine;
writing into a FIFO blocks forever), and so is a symbolic link (a write would land wherever it
points, outside the folder the command was given). `write_atomic` does both for a small file.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from ckf.errors import CkfError

_KINDS = ((stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"), (stat.S_ISFIFO, "FIFO (named pipe)"),
          (stat.S_ISSOCK, "socket"), (stat.S_ISDIR, "folder"))


class OutputRefused(CkfError, ValueError):
    """A path a command must not write to; the message names it, why, and the fix."""


def kind_of(mode: int) -> str:
    """'regular file', 'symbolic link', 'character device', ... for an lstat mode."""
    if stat.S_ISREG(mode):
        return "regular file"
    if stat.S_ISLNK(mode):
        return "symbolic link"
    return next((name for test, name in _KINDS if test(mode)), "special file")


def not_regular(path: str | Path, what: str = "file") -> str | None:
    """Why `path` (followed, if a link) is not a regular file to read, or None when it is one."""
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError:
        return None  # the reader's own open names a missing or unreadable file
    if stat.S_ISREG(st.st_mode):
        return None
    return (f"{path}: is a {kind_of(st.st_mode)}, not a regular file; not read. Fix: give the path of the "
            f"{what} itself")


def refusal(path: str | Path, overwrite: bool) -> str | None:
    """Why `path` must not be written ("exists" when only --overwrite is missing), or None."""
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as e:
        return f"{path}: cannot be checked ({e.strerror or e}). Fix: check the path"
    if stat.S_ISLNK(st.st_mode):
        try:
            target = os.readlink(path)
        except OSError:
            target = "?"
        return (f"{path}: is a symbolic link (to {target}); writing would follow it out of this folder, so nothing "
                "was written. Fix: give the path of a real file, or a new name")
    if not stat.S_ISREG(st.st_mode):
        return (f"{path}: is a {kind_of(st.st_mode)}, not a regular file; nothing was written (not even with "
                "--overwrite). Fix: give the path of a file to write, e.g. in your home folder")
    return None if overwrite else "exists"


def check_output(path: str | Path, overwrite: bool, exists_message: str | None = None) -> None:
    """Raise OutputRefused unless `path` may be written (`exists_message` for a file without --overwrite)."""
    why = refusal(path, overwrite)
    if why == "exists":
        raise OutputRefused(exists_message or f"{path}: exists; nothing was changed. Fix: choose another path, "
                                              "or pass --overwrite")
    if why is not None:
        raise OutputRefused(why)


def temporary_beside(path: str | Path) -> Path:
    """A new, empty regular file in `path`'s folder for the output to be written into (created
    exclusively: never an existing file or link)."""
    path = Path(path)
    flags = os.O_CREAT | os.O_EXCL | os.O_WRONLY | getattr(os, "O_NOFOLLOW", 0)
    for _ in range(100):
        name = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
        try:
            os.close(os.open(name, flags, 0o666))  # 0o666 less the umask, as a plain open() would make it
            return name
        except FileExistsError:
            continue
    raise FileExistsError(f"{path.parent}: no free temporary name for {path.name}")


def replace_checked(tmp: str | Path, path: str | Path, overwrite: bool, exists_message: str | None = None) -> None:
    """Move the finished `tmp` to `path`, checking `path` again first; `tmp` is removed if refused."""
    try:
        check_output(path, overwrite, exists_message)
    except OutputRefused:
        Path(tmp).unlink(missing_ok=True)
        raise
    os.replace(tmp, path)


def write_atomic(path: str | Path, data: str | bytes, overwrite: bool = True,
                 exists_message: str | None = None) -> Path:
    """Write `data` to `path` through a temporary file beside it: a reader never sees half a file,
    and nothing but a regular file (or no file) at `path` is ever replaced."""
    path = Path(path)
    check_output(path, overwrite, exists_message)
    tmp = temporary_beside(path)
    try:
        with open(tmp, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        replace_checked(tmp, path, overwrite, exists_message)
    finally:
        tmp.unlink(missing_ok=True)
    return path
