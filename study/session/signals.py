"""SIGTERM and SIGHUP end a session command as Ctrl-C does, so the log is closed (with its footer).

A plain `kill`, `timeout` or a closed terminal otherwise ends Python without running `finally`
blocks, and the log is left without its summary (readable only by salvage). Inside
`stopping_on_signals()` both signals raise `Stopped` (a KeyboardInterrupt), which the commands
already handle: the runner's `close()` runs and the session can be resumed. A stop handler that
was installed before (a CLI-wide one) is kept and called to stop; what this module adds is that
the runner marks each event as `critical()`, so a signal never cuts one event's records in half:
it takes effect right after.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator

SIGNALS = tuple(s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s is not None)


class Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread so the same clean-up as Ctrl-C runs."""

    def __init__(self, signum: int | str):
        super().__init__(signum)
        # a library may re-raise it as Stopped("its message"): then the number is in the CLI's record
        self.signum = signum if isinstance(signum, int) else None

    @property
    def name(self) -> str:
        """"SIGTERM" (or the signal's name) for a stop by a signal, else "Ctrl-C"."""
        return signal_name(self)


_state = {"depth": 0, "pending": None}


@contextlib.contextmanager
def critical() -> Iterator[None]:
    """A stretch (one runner event, its log records) a signal must not cut in half: a signal that
    arrives inside it stops the command right after it instead."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["depth"] += 1
    try:
        yield
    finally:
        _state["depth"] -= 1
        if _state["depth"] == 0 and _state["pending"] is not None:
            signum, _state["pending"] = _state["pending"], None
            _stop(signum, None)


@contextlib.contextmanager
def stopping_on_signals() -> Iterator[None]:
    """Within it, SIGTERM and SIGHUP stop the command (through the handler set before, e.g. the CLI's, else
    by raising Stopped), after a running `critical` stretch ends; the old handlers return afterwards.
    A no-op off the main thread."""
    if threading.current_thread() is not threading.main_thread():  # handlers can only be set there
        yield
        return

    def handler(signum, frame):
        if _state["depth"] > 0:
            _state["pending"] = signum
            return
        _stop(signum, frame)

    old = {s: signal.signal(s, handler) for s in SIGNALS}
    _previous.update(old)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
            _previous.pop(s, None)


_previous: dict = {}


def _stop(signum: int, frame) -> None:
    """Stop now: through the handler that was there before (the CLI's own stop handler), else with
    `Stopped`. The CLI's handler either raises its KeyboardInterrupt or, inside code a stop must not
    cut (an import: a C extension turns the interrupt into "ImportError: initialization failed"),
    returns having asked for the signal again in a moment; then this stop waits too."""
    prev = _previous.get(signum)
    if callable(prev):
        prev(signum, frame)
        return
    raise Stopped(signum)


def _signum(e: BaseException) -> int | None:
    """The signal number of a stop, also when a library re-raised it as its own exception (or
    as Stopped("its message")): the chain of causes is walked to the first one that has it."""
    seen = set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        signum = getattr(e, "signum", None)
        if isinstance(signum, int):
            return signum
        e = e.__cause__ or e.__context__
    return None


def signal_name(e: BaseException) -> str:
    """"SIGTERM" for a stop by that signal (any KeyboardInterrupt with a `signum`, or caused by
    one), else "Ctrl-C"."""
    signum = _signum(e)
    try:
        return signal.Signals(signum).name if isinstance(signum, int) else "Ctrl-C"
    except ValueError:
        return "Ctrl-C"


def exit_code(e: BaseException) -> int:
    """The shell's convention for a command a signal ended: 128 + N (143 for SIGTERM, 129 for
    SIGHUP); 130 for Ctrl-C (SIGINT)."""
    signum = _signum(e)
    return 128 + signum if isinstance(signum, int) else 130
