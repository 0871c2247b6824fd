"""A folder that cannot be written (read-only, full disk, a file in the path) gives one clear
message naming the folder, for `study simulate` and `study session --terminal`; nothing written
before is lost, and --resume finishes once there is space (issue 15 item 9). SIGTERM and SIGHUP
close the log as Ctrl-C does (item 11)."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys

import pytest

from study.cli import main
from study.log import read_session

CLI = [sys.executable, "-m", "study.cli"]


@contextlib.contextmanager
def tmpfs(path, options):
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or 'not root'}): needs root in a container "
                    "that allows mounts")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_a_file_in_the_path(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert main(["simulate", "--participants", "1", "--out", str(f / "sim"), "--no-preview"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and str(f / "sim" / "S01") in err and "not a folder" in err
    assert main(["simulate", "--participants", "1", "--out", str(f), "--no-preview"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    from study.terminal import run_session
    out = []
    assert run_session("P01", root=str(f), input_fn=lambda p: "quit", print_fn=out.append) == 2
    err = capsys.readouterr().err
    assert str(f / "P01") in err and "nothing was written" in err


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tmpfs needs root")
def test_read_only_folder(tmp_path, capsys):
    with tmpfs(tmp_path / "ro", "ro,size=1m") as ro:
        assert main(["simulate", "--participants", "1", "--out", str(ro / "sim"), "--no-preview"]) == 1
        err = capsys.readouterr().err
        assert "read-only" in err and str(ro / "sim" / "S01") in err and "Traceback" not in err
        from study.terminal import run_session
        assert run_session("P01", root=str(ro), input_fn=lambda p: "quit", print_fn=lambda *a: None) == 2
        err = capsys.readouterr().err
        assert "read-only" in err and str(ro / "P01") in err


@pytest.mark.slow
@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tmpfs needs root")
def test_full_disk_keeps_what_was_written_and_resumes(tmp_path, capsys):
    with tmpfs(tmp_path / "full", "size=200k") as full:
        out = full / "sim"
        # separate processes, as an experimenter runs them (a writer that failed on a full disk keeps
        # its segment locked until its process exits)
        r = subprocess.run(CLI + ["simulate", "--participants", "2", "--out", str(out), "--no-preview"],
                           capture_output=True, text=True)
        assert r.returncode == 1
        err = r.stderr
        assert "disk is full" in err and str(out / "S01") in err and "--resume" in err and "Traceback" not in err
        before = read_session(out / "S01")
        assert before.where("/session", event="start")  # what was written stayed readable
        subprocess.run(["mount", "-o", "remount,size=20m", str(full)], check=True)
        r = subprocess.run(CLI + ["simulate", "--participants", "2", "--out", str(out),
                            "--no-preview", "--resume"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        after = read_session(out / "S01")
        assert after.where("/phase", event="enter", phase="done")
        n = len(before.messages)
        assert [m for _, m in after.messages[:n]] == [m for _, m in before.messages]  # nothing lost


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP"])
def test_sigterm_and_sighup_close_the_log_like_ctrl_c(tmp_path, sig):
    """Issue 15 item 11: a plain kill left the log without its footer."""
    import signal
    import time

    out = tmp_path / "sim"
    proc = subprocess.Popen(CLI + ["simulate", "--participants", "1", "--out", str(out), "--no-preview",
                                   "--wall-delay", "0.02"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not list(out.glob("S01/session*.mcap")):
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + getattr(signal, sig) and f"stopped by {sig}" in err and "Traceback" not in err
    log = read_session(out / "S01")
    assert log.complete and not log.salvaged  # closed with its footer, nothing to salvage
    r = subprocess.run(CLI + ["simulate", "--participants", "1", "--out", str(out), "--no-preview", "--resume"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "1 resumed" in r.stdout, r.stderr


@pytest.mark.slow
def test_terminal_session_closes_its_log_on_sigterm(tmp_path):
    import signal
    import time

    proc = subprocess.Popen(CLI + ["session", "--terminal", "--participant", "P01", "--root", str(tmp_path)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdin.write("next\n")
    proc.stdin.flush()
    deadline = time.time() + 60
    while time.time() < deadline and not list(tmp_path.glob("P01/session*.mcap")):
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    # the terminal front end says so on stdout; a signal that lands before it runs is told by the CLI on stderr
    assert proc.returncode == 128 + signal.SIGTERM and "stopped by SIGTERM" in out + err
    log = read_session(tmp_path / "P01")
    assert log.complete and log.where("/phase", event="enter", phase="practice")
