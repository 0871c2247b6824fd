"""`study session`: the real command in a subprocess. --terminal with typed commands on stdin; the
browser mode's pages served, a killed server, --resume, Ctrl+C; the log read back."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from study.log import read_session

REPO = Path(__file__).resolve().parent.parent
INTRO = "Thank you for taking part."  # protocols/kurenkov2015.toml, [introduction]


def study_session(root: Path, *extra: str, stdin: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    # PYTHONFAULTHANDLER: a server that hangs is made to print every thread's stack (SIGABRT below)
    env = {**os.environ, "HOME": str(root), "PYTHONPATH": str(REPO), "PYTHONFAULTHANDLER": "1"}
    return subprocess.run([sys.executable, "-m", "study.cli", "session", "--participant", "T9", "--terminal",
                           "--root", str(root / "sessions"), *extra],
                          input=stdin, capture_output=True, text=True, timeout=timeout, cwd=root, env=env)


def test_terminal_session_start_stop_resume_to_the_end(tmp_path):
    # 1. introduction -> practice, then the input ends: the session is kept for --resume
    r = study_session(tmp_path, stdin="n\n")
    assert r.returncode == 1, r.stderr
    assert INTRO in r.stdout and "== introduction" in r.stdout and "== practice: condition" in r.stdout
    assert "--resume" in r.stdout
    log = read_session(tmp_path / "sessions" / "T9")
    phases = [(m["event"], m["phase"]) for m in log.channel("/phase")]
    assert phases == [("enter", "introduction"), ("exit", "introduction"), ("enter", "practice")]
    assert log.where("/experimenter", event="next") and log.where("/session", event="start")
    order = log.where("/session", event="start")[0]["assignment"]["order"]
    assert sorted(order) == ["G", "K", "KG"]

    # 2. the same participant again without --resume: refused, nothing changed
    r = study_session(tmp_path, stdin="n\n")
    assert r.returncode == 2 and "already has data" in r.stderr and "--resume" in r.stderr
    assert len(read_session(tmp_path / "sessions" / "T9").messages) == len(log.messages)

    # 3. --resume: practice restarts; teach the first condition, then go through to the end
    first = ["demo", "k 0.35 -0.25 0.08", "hand closed", "k 0.5 0.2 0.1", "end",  # K and KG
             "new 0.45 0 0.1", "size 0.05 0.05 0.02",  # G (and KG: opens the editor)
             "n", "a difficulty 3", "n"]
    script = ["n", *first, "n", "n", "a difficulty 5", "n", "n", "n", "n",
              f"a preference {order[0]}", "a comments typing numbers is slow", "n"]
    r = study_session(tmp_path, "--resume", stdin="\n".join(script) + "\n")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr
    assert "session complete" in r.stdout
    log = read_session(tmp_path / "sessions" / "T9")
    assert len(log.segments) == 2
    assert [m["event"] for m in log.channel("/session")] == ["start", "resume", "interrupted", "end"]
    entered = [(m["phase"], m.get("condition")) for m in log.where("/phase", event="enter")]
    assert entered[-1] == ("done", None)
    teaching = [c for p, c in entered if p == "teaching"]
    assert teaching == list(order)
    # what the first condition's teaching logged
    c0 = order[0]
    kin = [m for m in log.channel("/teach/kinesthetic") if m["condition"] == c0]
    gui = [m for m in log.channel("/teach/gui") if m["condition"] == c0]
    if c0 in ("K", "KG"):
        rec = [m for m in kin if m["event"] == "keyframe_recorded"]
        assert [m["keyframe"]["position"] for m in rec] == [[0.35, -0.25, 0.08], [0.5, 0.2, 0.1]]
        assert [m["keyframe"]["hand"] for m in rec] == ["open", "closed"]
    else:
        assert kin == [] and "GUI teaching has no demonstrations" in r.stdout
    if c0 in ("G", "KG"):
        assert [m["event"] for m in gui] == ["created", "resized"]
        assert gui[1]["keyframe"]["half_extents"] == [0.05, 0.05, 0.02]
    else:
        assert gui == [] and "kinesthetic teaching has no editor" in r.stdout
    final = log.where("/skill", reason="final", condition=c0)
    assert final and final[0]["skill"]["keyframes"]
    # surveys: answers as typed, the skipped one blank
    diff = [m["answer"] for m in log.where("/survey", instrument="difficulty")]
    assert diff == [3, 5, None]
    assert log.where("/survey", question_id="preference")[0]["answer"] == c0
    assert log.where("/survey", question_id="comments")[0]["answer"] == "typing numbers is slow"
    exits = log.where("/phase", event="exit", phase="teaching")
    assert len(exits) == 3 and not any(m["locked"] for m in exits)


def _ctrl_c_default() -> None:
    """In the server's process before it starts: Ctrl-C (SIGINT) as a terminal delivers it. A
    suite run as a background job (`make test &`, a CI runner without job control) has SIGINT
    ignored, and the server would inherit that and never see the test's Ctrl-C."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _serve(root: Path, *extra: str) -> tuple[subprocess.Popen, str, str]:
    """`study session` in the browser mode; returns the process and its two URLs."""
    import queue
    import threading

    # PYTHONFAULTHANDLER: a server that hangs is made to print every thread's stack (SIGABRT below)
    env = {**os.environ, "HOME": str(root), "PYTHONPATH": str(REPO), "PYTHONFAULTHANDLER": "1"}
    p = subprocess.Popen([sys.executable, "-m", "study.cli", "session", "--participant", "W1", "--root",
                          str(root / "sessions"), "--port", "0", "--experimenter-port", "0", *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=root, env=env,
                         preexec_fn=_ctrl_c_default)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in p.stdout], daemon=True).start()
    p.lines = lines  # what it prints later (_stopped reads it)
    urls, out, t_end = {}, [], time.monotonic() + 120
    while len(urls) < 2 and time.monotonic() < t_end:
        try:
            line = lines.get(timeout=1.0)
        except queue.Empty:
            continue
        out.append(line)
        for key in ("participant's page:", "experimenter's page:"):
            if key in line:
                urls[key] = line.split(key)[1].strip()
    assert len(urls) == 2, "".join(out)
    return p, urls["participant's page:"], urls["experimenter's page:"]


def test_browser_session_serves_survives_a_kill_and_resumes(tmp_path):
    import signal
    import urllib.request

    p, url, exp_url = _serve(tmp_path)
    try:
        assert url.startswith("http://127.0.0.1:") and "?token=" in exp_url
        page = urllib.request.urlopen(url, timeout=20)
        assert page.status == 200
        assert "searchParams.set('fixedDpr','0.5')" in page.read().decode()   # the default render scale
        assert urllib.request.urlopen(exp_url, timeout=20).status == 200
        try:
            urllib.request.urlopen(exp_url.split("?")[0], timeout=20)
            raise AssertionError("the experimenter's page opened without its token")
        except urllib.error.HTTPError as e:
            assert e.code == 403
        time.sleep(1.0)  # the log's start is flushed
    finally:
        p.kill()  # a killed server: the log is kept
        p.wait(30)
    assert read_session(tmp_path / "sessions" / "W1").where("/session", event="start")

    p, url, _ = _serve(tmp_path, "--resume", "--render-scale", "1")
    try:
        page = urllib.request.urlopen(url, timeout=20)
        assert page.status == 200 and "searchParams.set('fixedDpr','1')" in page.read().decode()
        time.sleep(1.0)
    finally:
        p.send_signal(signal.SIGINT)
        _stopped(p)
    assert p.returncode == 0
    log = read_session(tmp_path / "sessions" / "W1")
    assert len(log.segments) == 2 and log.where("/session", event="resume")


def _stopped(p: subprocess.Popen, timeout: float = 30.0) -> None:
    """Wait for a server told to stop; one that hangs prints its threads' stacks into the failure."""
    import queue
    import signal

    try:
        p.wait(timeout)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGABRT)  # faulthandler (PYTHONFAULTHANDLER) dumps every thread
        p.wait(30)
        out = []
        time.sleep(0.5)
        while True:
            try:
                out.append(p.lines.get_nowait())
            except queue.Empty:
                break
        raise AssertionError(f"the server did not stop within {timeout:g} s of Ctrl-C:\n" + "".join(out)) from None


def test_a_render_scale_out_of_range_is_refused_before_anything_is_written(tmp_path, capsys):
    import pytest

    from study.cli import main

    with pytest.raises(SystemExit) as e:
        main(["session", "--participant", "W2", "--root", str(tmp_path), "--render-scale", "7"])
    assert e.value.code == 2 and "give a scale from 0.1 to 2" in capsys.readouterr().err
    assert not (tmp_path / "W2").exists()
