"""`study session --terminal`: the real command in a subprocess, typed commands on stdin, the log read back."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from study.log import read_session

REPO = Path(__file__).resolve().parent.parent
INTRO = "Thank you for taking part."  # protocols/kurenkov2015.toml, [introduction]


def study_session(root: Path, *extra: str, stdin: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    env = {**os.environ, "HOME": str(root), "PYTHONPATH": str(REPO)}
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
