"""SIGTERM and SIGHUP close the session log as Ctrl-C does: real `study` processes, real signals, and
the MCAP read back with its footer (a complete file), then resumed to the end."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from study.log import read_session


def start(*args, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "study.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


def wait_for_log(folder: Path, proc: subprocess.Popen, min_bytes: int = 2000, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        log = folder / "session.mcap"
        if log.exists() and log.stat().st_size >= min_bytes:
            return
        if proc.poll() is not None:
            pytest.fail(f"study ended before its log grew: {proc.stderr.read()}")
        time.sleep(0.1)
    proc.kill()
    pytest.fail("the session log never appeared")


def assert_complete(path: Path) -> None:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()  # seeks to the footer: fails on a file without one
    assert summary is not None and summary.statistics.message_count > 0
    assert all(seg.ok for seg in read_session(path.parent).segments)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_signal_closes_a_simulated_session_and_resume_finishes_it(tmp_path, sig):
    out = tmp_path / "sim"
    p = start("simulate", "--participants", "1", "--out", str(out), "--wall-delay", "0.02", "--no-preview")
    wait_for_log(out / "S01", p)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + sig, err
    assert "Traceback" not in err and f"stopped by {signal.Signals(sig).name}" in err and "--resume" in err
    assert_complete(out / "S01" / "session.mcap")
    log = read_session(out / "S01")
    assert not any(ch == "/phase" and m.get("phase") == "done" for ch, m in log.messages)  # really cut short
    r = subprocess.run([sys.executable, "-m", "study.cli", "simulate", "--participants", "1", "--out", str(out),
                        "--resume", "--no-preview", "--no-progress"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    log = read_session(out / "S01")
    assert any(ch == "/phase" and m.get("phase") == "done" for ch, m in log.messages)


def test_sigterm_closes_a_terminal_session(tmp_path):
    p = start("session", "--participant", "P01", "--terminal", "--root", str(tmp_path), stdin=subprocess.PIPE)
    wait_for_log(tmp_path / "P01", p, min_bytes=1)
    time.sleep(1.0)  # let it reach the prompt (it waits for a command on stdin)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    assert_complete(tmp_path / "P01" / "session.mcap")


@pytest.mark.slow
def test_sigterm_right_as_the_log_opens_still_leaves_a_complete_file(tmp_path):
    # the narrowest window: the writer is open but the runner is still being built (no try/finally yet)
    for k in range(4):
        out = tmp_path / f"sim{k}"
        p = start("simulate", "--participants", "1", "--out", str(out), "--wall-delay", "0.02", "--no-preview")
        wait_for_log(out / "S01", p, min_bytes=1)
        time.sleep(0.05 * k)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
        assert p.returncode == 128 + signal.SIGTERM and "Traceback" not in err, err
        assert_complete(out / "S01" / "session.mcap")


def test_sighup_closes_a_browser_session(tmp_path):
    # the browser front end catches the interrupt itself; the exit code still says which signal
    p = start("session", "--participant", "P01", "--root", str(tmp_path))
    t0 = time.monotonic()
    line = ""
    while "participant's page:" not in line:  # the URL line the browser session prints
        line = p.stdout.readline()
        if not line and p.poll() is not None:
            pytest.fail(f"the browser session did not start: {p.stderr.read()}")
        if time.monotonic() - t0 > 90:
            p.kill()
            pytest.fail("the browser session never printed its URL")
    p.send_signal(signal.SIGHUP)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGHUP, err
    assert "Traceback" not in err
    assert_complete(tmp_path / "P01" / "session.mcap")


def test_a_stop_the_cli_handler_defers_is_not_raised_by_the_session_layer():
    # SIGTERM inside an import: the CLI's handler defers it (asks again in a moment) rather than let
    # a C extension turn it into "ImportError: initialization failed"; the session layer must wait too
    from study.session import signals

    calls = []
    before = signal.signal(signal.SIGTERM, lambda signum, frame: calls.append(signum))
    try:
        with signals.stopping_on_signals():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # the handler runs at the next bytecode boundary; nothing may be raised
        assert calls == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, before)


def test_a_stop_a_library_wrapped_in_its_own_error_still_exits_as_the_signal(capsys):
    from study import cli
    from study.session.signals import Stopped

    try:
        try:
            raise Stopped(signal.SIGTERM)
        except Stopped as inner:
            raise ImportError("initialization failed") from inner
    except ImportError as e:
        cli._STOP.clear()
        assert cli._ended_by(e, None) == 128 + signal.SIGTERM
    assert "stopped by SIGTERM" in capsys.readouterr().err


def test_a_stop_arriving_in_a_finalizer_waits_instead_of_being_lost():
    """Python prints an exception raised in __del__ as "Exception ignored" and goes on: a SIGTERM
    landing in llvmlite's ObjectRef.__del__ was lost that way (the CLI printed a traceback). The
    CLI's handler defers a stop whose frame is inside a finalizer or numba's/llvmlite's code."""
    import inspect

    from study import cli

    seen = {}

    class Finalized:
        def __del__(self):
            seen["del"] = cli.in_critical_section(inspect.currentframe())

    def plain():
        return cli.in_critical_section(inspect.currentframe())

    Finalized()
    assert seen["del"] is True and plain() is False
    import numba.core.dispatcher as nd

    assert any(part in nd.__file__.replace("\\", "/") for part in cli.CRITICAL_CODE)


def test_a_stop_a_library_re_raised_under_its_own_message_keeps_its_signal_name():
    """dm_control re-raises an exception as type(e)(its message): a Stopped(SIGHUP) became
    Stopped("...") and `study simulate` said "stopped by Ctrl-C" while exiting 129."""
    from study.session.signals import Stopped, exit_code, signal_name

    try:
        try:
            raise Stopped(signal.SIGHUP)
        except Stopped:
            raise Stopped("while composing the scene")  # noqa: B904 - as the library does it
    except Stopped as e:
        assert signal_name(e) == "SIGHUP" and exit_code(e) == 128 + signal.SIGHUP
    assert signal_name(KeyboardInterrupt()) == "Ctrl-C" and exit_code(KeyboardInterrupt()) == 130


def test_ctrl_c_in_a_browser_session_waits_out_a_finalizer():
    """The page's Ctrl-C handler (study.commands.session._ctrl_c) raises KeyboardInterrupt as
    Python's does, but not inside a finalizer, where it would be lost: it asks again instead."""
    import inspect

    from study.commands.session import _ctrl_c

    with pytest.raises(KeyboardInterrupt):
        _ctrl_c(signal.SIGINT, inspect.currentframe())
    calls = []
    before = signal.signal(signal.SIGINT, lambda signum, frame: calls.append(signum))
    try:
        class Finalized:
            def __del__(self):
                _ctrl_c(signal.SIGINT, inspect.currentframe())  # must not raise

        Finalized()
        time.sleep(0.3)  # the retry arrives (RETRY_S later) at the stand-in handler
        assert calls == [signal.SIGINT]
    finally:
        signal.signal(signal.SIGINT, before)
