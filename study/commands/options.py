"""Flags every long `study` command shares, and the one progress-bar factory they all use.

Why one module: `--jobs` has one default everywhere, `--no-progress` means the same thing on
every command, and a bar never writes carriage-return frames into a log file or a pipe (when
stderr is not a terminal the progress is a plain line now and then instead, or nothing).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any, Iterable, TextIO


def available_cores() -> int:
    """The CPU cores this process may run on (its affinity mask, not the machine's total)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


#: The one default for `--jobs`: every core this process may use.
DEFAULT_JOBS = available_cores()


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of processes; give e.g. --jobs 2") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{n} processes: give at least 1 (default: all {DEFAULT_JOBS} cores)")
    return n


def add_jobs(parser: argparse.ArgumentParser, what: str = "worker processes") -> None:
    """`--jobs N`: the same flag, type and default on every command that runs work in parallel."""
    parser.add_argument("--jobs", type=_jobs, default=DEFAULT_JOBS, metavar="N",
                        help=f"{what} (default: all {DEFAULT_JOBS} cores this process may use)")


def input_path(command: str, text: str) -> "Path | None":
    """The folder or file a command reads; None after saying so when it is not there (exit 2)."""
    from pathlib import Path

    path = Path(text)
    if not path.exists():
        print(f"study {command}: {path}: no such folder or file", file=sys.stderr)
        return None
    return path


def add_progress(parser: argparse.ArgumentParser) -> None:
    """`--no-progress`: no progress output at all (a bar is never drawn when stderr is not a terminal)."""
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress output (no bar is drawn anyway when stderr is not a terminal)")


def is_terminal(stream: TextIO | None = None) -> bool:
    """Whether `stream` (default stderr) is a terminal; False for files, pipes and closed streams."""
    stream = stream if stream is not None else sys.stderr
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def show_bar(args: argparse.Namespace, stream: TextIO | None = None) -> bool:
    """True when a live bar (carriage-return frames) may be drawn: asked for, and stderr is a terminal.

    Pass this as `progress=` to library code that draws its own tqdm bar."""
    return not getattr(args, "no_progress", False) and is_terminal(stream)


class LineProgress:
    """Progress for a log file or pipe: one plain line at most every `interval_s`, and one at the end."""

    def __init__(self, iterable: Iterable | None, total: int | None, desc: str, unit: str, stream: TextIO,
                 interval_s: float = 10.0):
        self.iterable, self.total, self.desc, self.unit = iterable, total, desc, unit
        self.stream, self.interval_s = stream, interval_s
        self.n = 0
        self.postfix = ""
        self._last = time.monotonic()
        self._closed = False

    def __iter__(self):
        for item in self.iterable:
            yield item
            self.update(1)

    def __enter__(self) -> "LineProgress":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _line(self) -> str:
        of = f"/{self.total}" if self.total is not None else ""
        units = self.unit if self.unit.endswith("s") else self.unit + "s"
        return f"{self.desc}: {self.n}{of} {units}" + (f" ({self.postfix})" if self.postfix else "")

    def update(self, n: int = 1) -> None:
        """Count `n` more done; print a line if `interval_s` has passed since the last one."""
        self.n += n
        now = time.monotonic()
        if now - self._last >= self.interval_s:
            self._last = now
            print(self._line(), file=self.stream, flush=True)

    def set_postfix_str(self, text: str, refresh: bool = True) -> None:
        """Text shown after the count in the next line (tqdm's signature; `refresh` is ignored)."""
        self.postfix = text

    def set_description(self, desc: str, refresh: bool = True) -> None:
        """Change the line's label (tqdm's signature; `refresh` is ignored)."""
        self.desc = desc

    def close(self) -> None:
        """Print the final line (if anything was counted) once; later calls do nothing."""
        if not self._closed:
            self._closed = True
            self.postfix = ""
            if self.n:
                print(self._line(), file=self.stream, flush=True)


class NoProgress(LineProgress):
    """--no-progress: counts, prints nothing."""

    def _line(self) -> str:  # pragma: no cover - never printed
        return ""

    def update(self, n: int = 1) -> None:
        """Count `n` more done, silently."""
        self.n += n

    def close(self) -> None:
        """Mark closed; prints nothing."""
        self._closed = True


def progress(iterable: Iterable | None = None, *, total: int | None = None, desc: str, unit: str,
             enabled: bool = True, stream: TextIO | None = None):
    """The progress bar every command uses. `unit` names what one step counts (participant, env, ...).

    A tqdm bar on a terminal; plain lines now and then on a log file or pipe; nothing when disabled.
    All three have `update(n)`, `set_postfix_str`, `close()` and iterate over `iterable`."""
    stream = stream if stream is not None else sys.stderr
    if total is None and iterable is not None:
        try:
            total = len(iterable)  # type: ignore[arg-type]
        except TypeError:
            total = None
    if not enabled:
        return NoProgress(iterable, total, desc, unit, stream)
    if not is_terminal(stream):
        return LineProgress(iterable, total, desc, unit, stream)
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, file=stream, dynamic_ncols=True)
