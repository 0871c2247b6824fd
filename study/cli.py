"""The `study` command: one subcommand per module in `study.commands`.

Each command module defines `register(subparsers)`, which adds its parser and sets
`func=run` (a function of the parsed arguments returning an exit code). Modules import their
heavy dependencies inside `run`, so `study --help` stays fast. Shared flags (--jobs,
--no-progress) and the progress bar come from `study.commands.options`.

`main` is the one guard between the user and a traceback: a known error (a `CkfError` or `StudyError`) prints its
message (exit 2; 1 for a disk that cannot be written), an OSError names the folder and what to do
(exit 1), SIGTERM and SIGHUP end the command like Ctrl-C with every session log closed (exit
128 + N). Only an unknown exception, a bug of ours, shows its traceback.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys

from study.session.signals import Stopped  # the one stop exception (SIGTERM/SIGHUP as Ctrl-C)

#: Subcommand modules, in the order `study --help` lists them.
COMMANDS = ("demo", "session", "simulate", "analyze", "power", "evaluate", "environments", "replay",
            "export", "protocol", "plan", "schedule")

#: Signals that end a session the way Ctrl-C does: the log is closed, then the process exits.
STOP_SIGNALS = ("SIGTERM", "SIGHUP")


class _VersionAction(argparse.Action):
    """`study --version`: ckf-study, Python, the platform and every library that makes a result."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from study.versions import version_text

        print(version_text())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The `study` argument parser with every subcommand registered (study.commands.*)."""
    parser = argparse.ArgumentParser(
        prog="study",
        description="ckf-study: teach c-keyframe skills, run counterbalanced studies, analyse them.")
    parser.add_argument("--version", action=_VersionAction,
                        help="show the platform and the library versions, and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"study.commands.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"study.commands.{name}":
                continue  # command not built yet
            raise
        module.register(sub)
    return parser


def user_errors() -> tuple[type[BaseException], ...]:
    """The bases of the errors raised on purpose, whose message names the file and the fix: every
    kind of `ckf` derives from `CkfError`, every kind of `study` and `analysis` from `StudyError`."""
    from ckf.errors import CkfError
    from study.errors import StudyError

    return (CkfError, StudyError)


#: Attributes of a command's arguments that name where it writes.
OUTPUT_ARGS = ("out", "root", "save", "output")


def as_os_error(e: BaseException) -> OSError | None:
    """An OSError from an error whose text carries Rust's "(os error N)", with the "path: P" it names."""
    import re

    text = str(e)
    m = re.search(r"\(os error (\d+)\)", text)
    if m is None:
        return None
    code = int(m.group(1))
    path = re.search(r"path: (\S.*?)\s*$", text)
    import os

    return OSError(code, os.strerror(code), path.group(1) if path else None)


def describe_os_error(e: OSError, args) -> str:
    """One message for a failed read or write: which folder or file, what happened, what to do."""
    from pathlib import Path

    path = e.filename
    if path is None:  # a write() on a full disk names no file: name the command's output instead
        path = next((getattr(args, a) for a in OUTPUT_ARGS if getattr(args, a, None)), None)
    where = str(path) if path is not None else "the output folder"
    folder = str(Path(where).parent) if path is not None and not Path(where).is_dir() else where
    code = e.errno
    if code is None:
        parsed = as_os_error(e)
        code = parsed.errno if parsed is not None else None
        e = parsed or e
    if code == errno.ENOSPC or code == getattr(errno, "EDQUOT", -1):
        return (f"{where}: no space left on the disk holding {folder}. Everything written before is kept; "
                "free some space, then run the same command again (with --resume for a session)")
    if code in (errno.EACCES, errno.EPERM, errno.EROFS):
        return (f"{where}: cannot write here ({e.strerror or 'permission denied'}). Fix: choose a folder you "
                f"can write to (e.g. another --out/--root), or change the permissions of {folder}")
    if code == errno.ENOENT:
        return f"{where}: no such file or folder. Fix: check the path, or create the folder {folder}"
    if code == errno.ENOTDIR:
        return f"{where}: a part of this path is a file, not a folder. Fix: choose another path"
    if code == errno.EISDIR:
        return f"{where}: is a folder, not a file. Fix: give a file name inside it"
    return f"{where}: {e.strerror or e}. Fix: check the disk and the path, then run the command again"


#: Code a stop signal must not interrupt: the log writer mid-record, the MCAP library, an import.
#: Code a stop must not raise into: the log's writers, imports (a C extension turns the interrupt
#: into "ImportError: initialization failed") and numba's compiler and cache (llvmlite).
CRITICAL_CODE = ("/study/log/", "/mcap/", "importlib", "/study/log.py", "/numba/", "/llvmlite/")
RETRY_S = 0.05
#: The stop signal received during this `main` call, if any.
_STOP: dict[str, int] = {}


def in_critical_section(frame) -> bool:
    """Whether a signal handler called with `frame` must not raise now (see CRITICAL_CODE)."""
    while frame is not None:
        name = frame.f_code.co_filename.replace("\\", "/")
        # ... nor into a finalizer: Python prints an exception raised in __del__ as "Exception
        # ignored" and goes on, so the stop would be lost (seen in llvmlite's ObjectRef.__del__)
        if frame.f_code.co_name == "__del__" or any(part in name for part in CRITICAL_CODE):
            return True
        frame = frame.f_back
    return False


def _close_open_logs() -> None:
    """Finish every session log still open. A stop can land between a writer's opening and the
    `try/finally` that closes it (inside `Runner(...)`, or just after it): without this the file
    would end without its footer. SessionWriter.close is idempotent, so closed ones are untouched."""
    cls = getattr(sys.modules.get("study.log.writer"), "SessionWriter", None)
    if cls is None:
        return
    import gc

    for obj in gc.get_objects():
        if issubclass(type(obj), cls):  # type(), not isinstance: a dead weak proxy raises on the latter
            try:
                obj.close()
            except Exception as e:  # a full disk, say: the data before it stays readable
                print(f"note: could not finish a session log: {e}", file=sys.stderr)


def _install_stop_handlers() -> dict:
    """Turn SIGTERM/SIGHUP into `Stopped` (a KeyboardInterrupt). Returns the previous handlers."""
    import os
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}

    def stop(signum, frame):
        if in_critical_section(frame):
            # raising now could cut a log record in half (or an import): ask again in a moment
            retry = threading.Timer(RETRY_S, os.kill, (os.getpid(), signum))
            retry.daemon = True
            retry.start()
            return
        # remembered: a library may catch the KeyboardInterrupt and raise its own error instead. A
        # second signal is handled the same way; the log's own close is critical code, so it waits.
        _STOP.setdefault("signum", signum)
        raise Stopped(signum)

    previous = {}
    for name in STOP_SIGNALS:
        if hasattr(signal, name):
            sig = getattr(signal, name)
            previous[sig] = signal.signal(sig, stop)
    return previous


def _restore_handlers(previous: dict) -> None:
    import signal

    for sig, handler in previous.items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def main(argv: list[str] | None = None) -> int:
    """Run `study` with `argv` (default sys.argv[1:]); returns the exit status: the command's, 2 without a
    command or for a user error (its message names the file and the fix), 1 for a disk or OS error,
    128 + the signal when stopped (logs closed, resumable), 130 on Ctrl-C."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    previous = _install_stop_handlers()
    _STOP.clear()
    try:
        code = int(args.func(args) or 0)
        if "signum" in _STOP:  # the command caught the stop itself (the browser session does) and returned
            _close_open_logs()
            return 128 + _STOP["signum"]
        return code
    except BaseException as e:
        return _ended_by(e, args)
    finally:
        _restore_handlers(previous)
        _silence_nanobind_exit_noise()


def _ended_by(e: BaseException, args) -> int:
    """The exit code and one message for what ended a command; unknown errors (our bugs) re-raised."""
    import signal

    if isinstance(e, SystemExit):
        raise e
    signum = _STOP.get("signum")
    cause, seen = e, set()
    while signum is None and cause is not None and id(cause) not in seen:  # a library's error wrapping it
        seen.add(id(cause))
        if isinstance(cause, Stopped) and isinstance(cause.signum, int):
            signum = cause.signum
        cause = cause.__cause__ or cause.__context__
    if signum is not None:
        # a stop signal, or whatever a library turned it into (dm_control wraps it in its own error)
        _close_open_logs()
        print(f"stopped by {signal.Signals(signum).name}: what was logged is kept and closed; continue a "
              "session with --resume", file=sys.stderr)
        return 128 + signum
    if isinstance(e, KeyboardInterrupt):
        _close_open_logs()
        print("interrupted", file=sys.stderr)
        return 130
    if isinstance(e, BrokenPipeError):  # `study environments | head`: the reader left; not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    if isinstance(e, user_errors()):  # its message names the file and the fix already
        text = e.strerror if isinstance(e, OSError) and e.strerror else e  # no "[Errno 28]" prefix
        if isinstance(e, KeyError) and e.args:  # str(KeyError) would quote the message
            text = e.args[0]
        print(f"study {args.command}: {text}", file=sys.stderr)
        return 1 if isinstance(e, OSError) else 2  # a log that cannot be written is a disk problem: 1
    if isinstance(e, OSError):
        print(f"study {args.command}: {describe_os_error(e, args)}", file=sys.stderr)
        return 1
    os_error = as_os_error(e) if isinstance(e, RuntimeError) else None
    if os_error is not None:  # Rust-backed writers (rerun, foxglove) report OS errors as RuntimeError
        print(f"study {args.command}: {describe_os_error(os_error, args)}", file=sys.stderr)
        return 1
    raise e


def _silence_nanobind_exit_noise() -> None:
    """OMPL's nanobind bindings print 'leaked' lines at interpreter exit; users should not see them."""
    if "ompl" in sys.modules:
        import atexit
        import os

        def _close_stderr() -> None:
            sys.stderr.flush()
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)

        atexit.register(_close_stderr)


if __name__ == "__main__":
    sys.exit(main())
