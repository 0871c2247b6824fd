"""Nothing is lost: resume from the log's checkpoints, and a real process killed with SIGKILL."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from study.log import read_session, segment_paths
from study.runner import (DemonstrationStarted, GuiCreate, GuiResize, KeyframeRecorded, Next, NothingToResume,
                          Runner, SurveyAnswer)
from tests.test_runner import Clock, demo

ROOT = Path(__file__).resolve().parent.parent


def crash(runner, src_root, dst_root):
    """What a kill -9 leaves: the files as flushed, the writer never finished."""
    runner._writer.flush()
    shutil.copytree(src_root, dst_root)


def test_resume_teaching_keeps_demonstrations_skill_and_time(tmp_path):
    clock = Clock()
    r = Runner(None, "P01", tmp_path / "a", clock=clock, preview="off", order=("K", "G", "KG"))
    r.handle(Next())
    r.handle(Next())
    demo(r, clock)
    demo(r, clock, 0.03)
    r.handle(DemonstrationStarted())
    r.handle(KeyframeRecorded([0.4, 0, 0.2], [0, 1, 0, 0]))  # in progress at the crash: lost
    clock.t += 140
    r.tick()
    skill_hash = r.skill.content_hash()
    spent = r.elapsed()
    crash(r, tmp_path / "a", tmp_path / "b")

    clock2 = Clock()
    clock2.t = 5.0  # a new process: its own monotonic clock
    r2 = Runner(None, "P01", tmp_path / "b", resume=True, clock=clock2, preview="off")
    v = r2.view()
    assert v["phase"] == "teaching" and v["condition"] == "K" and v["demonstrations"] == 2
    assert v["current_demonstration"] is None
    assert r2.skill.content_hash() == skill_hash
    assert spent - 1.0 <= r2.elapsed() <= spent
    assert r2.now() >= r.now() - 1e-6  # the session clock continues
    demo(r2, clock2, -0.03)
    r2.handle(Next())
    r2.close()
    r.close()
    log = read_session(tmp_path / "b" / "P01")
    assert [p.name for p in segment_paths(tmp_path / "b" / "P01")] == ["session.mcap", "session.1.mcap"]
    events = [m["event"] for m in log.channel("/session")]
    assert events == ["start", "resume", "interrupted"]
    gap = log.where("/session", event="interrupted")[0]["gap"]
    assert gap["phase"] == "teaching" and gap["demonstrations"] == 2 and gap["demonstration_in_progress_lost"]
    entered = log.where("/phase", event="enter", phase="teaching")
    assert entered[-1]["resumed"] is True and entered[-1]["teaching_time_s"] == pytest.approx(r2.elapsed(), abs=31)
    (exit_,) = log.where("/phase", event="exit", phase="teaching")
    assert exit_["teaching_time_s"] >= spent - 1.0 + 30
    t = [m["t_mono"] for _, m in log.messages]
    assert t == sorted(t)  # monotonic across segments


def test_resume_gui_survey_and_practice(tmp_path):
    clock = Clock()
    r = Runner(None, "P01", tmp_path / "a", clock=clock, preview="off", order=("G", "K", "KG"))
    r.handle(Next())
    r.handle(Next())
    r.handle(GuiCreate())
    r.handle(GuiResize([0.1, 0.1, 0.02]))
    crash(r, tmp_path / "a", tmp_path / "b")
    r2 = Runner(None, "P01", tmp_path / "b", resume=True, clock=Clock(), preview="off")
    assert len(r2.skill) == 1 and np.allclose(r2.skill.keyframes[0].half_extents, [0.1, 0.1, 0.02])
    r2.handle(Next())
    assert r2.phase == "survey"
    r2.handle(SurveyAnswer("difficulty", 5))
    crash(r2, tmp_path / "b", tmp_path / "c")
    r3 = Runner(None, "P01", tmp_path / "c", resume=True, clock=Clock(), preview="off")
    assert r3.phase == "survey" and r3.view()["answers"] == {"difficulty": 5}
    r3.handle(Next())
    assert r3.phase == "practice"
    crash(r3, tmp_path / "c", tmp_path / "d")
    r4 = Runner(None, "P01", tmp_path / "d", resume=True, clock=Clock(), preview="off")
    assert r4.phase == "practice" and r4.view()["condition"] == "K"  # practice restarts
    for x in (r, r2, r3, r4):
        x.close()
    log = read_session(tmp_path / "d" / "P01")
    assert [m["answer"] for m in log.channel("/survey")] == [5]  # not asked twice, no blank logged
    assert (tmp_path / "d" / "P01" / "1_G_platter.json").exists()


def test_nothing_to_resume(tmp_path):
    with pytest.raises(NothingToResume, match="without --resume"):
        Runner(None, "P09", tmp_path, resume=True, clock=Clock())
    from study.log import SessionWriter
    SessionWriter(tmp_path / "P10").close()  # killed before the start record was saved
    with pytest.raises(NothingToResume, match="Fix: move the folder aside"):
        Runner(None, "P10", tmp_path, resume=True, clock=Clock())


def _active_segment(out: Path) -> Path | None:
    files = list(out.glob("*/session*.mcap"))
    return max(files, key=lambda p: p.stat().st_mtime) if files else None


def _state(out: Path) -> dict:
    """Per participant folder: (done, segments, max teaching elapsed per condition)."""
    state = {}
    for folder in sorted(p for p in out.iterdir() if p.is_dir()):
        log = read_session(folder)
        elapsed = {}
        for m in log.channel("/timer"):
            elapsed[m["condition"]] = max(elapsed.get(m["condition"], 0.0), m["elapsed_s"])
        done = bool(log.where("/phase", event="enter", phase="done"))
        state[folder.name] = (done, len(log.segments), elapsed, log)
    return state


@pytest.mark.slow
def test_kill_minus_nine_at_random_moments(tmp_path):
    out = tmp_path / "sim"
    rng = np.random.default_rng(20150)
    cmd = [sys.executable, "-m", "study.cli", "simulate", "--participants", "3", "--out", str(out), "--seed", "3",
           "--no-preview", "--wall-delay", "0.01", "--jobs", "1"]  # one process: the kill cuts its writer
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    kills = []
    for k in range(3):
        proc = subprocess.Popen(cmd + (["--resume"] if k else []), cwd=ROOT, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.time() + 60
            before = {p: p.stat().st_size for p in out.glob("*/session*.mcap")} if out.exists() else {}
            while time.time() < deadline:  # wait until this run is writing
                seg = _active_segment(out) if out.exists() else None
                if seg and seg.stat().st_size != before.get(seg, -1) and seg.stat().st_size > 0:
                    break
                time.sleep(0.02)
            time.sleep(float(rng.uniform(0.1, 1.2)))
            for _ in range(2000):  # kill while it is writing (not while it imports or starts up)
                seg = _active_segment(out)
                if time.time() - seg.stat().st_mtime < 0.15:
                    break
                time.sleep(0.005)
            if proc.poll() is not None:  # this run finished first: nothing left to interrupt
                break
            t_kill = time.time()
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
        state = _state(out)
        # at most the last second is lost: the newest recovered message is from just before the kill
        last_wall = max(m["t_wall"] for s in state.values() for _, m in s[3].messages)
        assert last_wall >= t_kill - 1.0, f"kill {k}: newest message {t_kill - last_wall:.2f} s before the kill"
        interrupted = [pid for pid, s in state.items() if not s[0]]
        assert len(interrupted) <= 1  # 0 only if killed between two participants
        for pid in interrupted:
            kills.append((pid, state[pid][1], state[pid][2]))
            assert state[pid][3].salvaged and state[pid][3].segments[-1].truncated
    assert len(kills) >= 2

    done = subprocess.run(cmd + ["--resume"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    state = _state(out)
    assert sorted(state) == ["S01", "S02", "S03"] and all(s[0] for s in state.values())
    for pid, segments, elapsed in kills:
        log = state[pid][3]
        # the interruption is recorded in the segment written after it
        gaps = log.where("/session", event="interrupted")
        assert len(gaps) >= 1 and all(g["gap"]["gap_s"] >= 0 for g in gaps)
        # teaching time already spent is preserved: never less than the last tick before the kill
        for cond, spent in elapsed.items():
            exits = log.where("/phase", event="exit", phase="teaching", condition=cond)
            assert exits and exits[-1]["teaching_time_s"] >= spent - 1e-6
        # a complete session: 3 conditions with final skills, surveys, done
        assert len(log.where("/skill", reason="final")) == 3
        assert {m["condition"] for m in log.where("/survey", instrument="difficulty")} == {"K", "G", "KG"}
        t = [m["t_mono"] for _, m in log.messages]
        assert t == sorted(t)
    assert "already complete" in done.stdout


def test_resume_refused_while_the_session_is_open_elsewhere(tmp_path):
    """A second run (e.g. --resume in another terminal) must not write beside a live one."""
    from study.runner import SessionInUse

    r = Runner(None, "P01", tmp_path, clock=Clock(), preview="off", order=("K", "G", "KG"), background_flush=False)
    r.handle(Next())
    with pytest.raises(SessionInUse, match="open in another process"):
        Runner(None, "P01", tmp_path, resume=True, clock=Clock(), preview="off")
    assert [p.name for p in segment_paths(tmp_path / "P01")] == ["session.mcap"]  # nothing was written
    r.close()  # once it has ended (or died), the session can be resumed
    r2 = Runner(None, "P01", tmp_path, resume=True, clock=Clock(), preview="off", background_flush=False)
    assert r2.phase == "practice" and r2.segment == 1
    r2.close()


def test_resumed_kgui_snapshot_keeps_its_reason(tmp_path):
    """K-GUI before the editor opened: the restored skill was learned, not edited in the GUI."""
    clock = Clock()
    r = Runner(None, "P01", tmp_path / "a", clock=clock, preview="off", order=("KG", "G", "K"))
    r.handle(Next())
    r.handle(Next())
    demo(r, clock)
    crash(r, tmp_path / "a", tmp_path / "b")
    r.close()
    r2 = Runner(None, "P01", tmp_path / "b", resume=True, clock=Clock(), preview="off", background_flush=False)
    assert not r2.view()["editor_open"] and len(r2.skill) > 0
    r2.handle(GuiCreate())  # the first GUI event opens the editor: pre_edit, then the edit
    r2.close()
    reasons = [m["reason"] for m in read_session(tmp_path / "b" / "P01").channel("/skill")]
    assert reasons == ["learned", "learned", "pre_edit", "edit"]


def test_interrupted_while_paused_resumes_paused(tmp_path):
    from study.runner import EventRejected, Pause, Resume

    clock = Clock()
    r = Runner(None, "P01", tmp_path / "a", clock=clock, preview="off", order=("K", "G", "KG"))
    r.handle(Next())
    r.handle(Next())
    demo(r, clock)
    clock.t += 30
    r.handle(Pause("participant left the room"))
    spent = r.elapsed()
    clock.t += 500  # the crash comes during the pause
    crash(r, tmp_path / "a", tmp_path / "b")

    clock2 = Clock()
    r2 = Runner(None, "P01", tmp_path / "b", resume=True, clock=clock2, preview="off")
    assert r2.view()["paused"] is True and r2.elapsed() == pytest.approx(spent)
    clock2.t += 300  # nobody there yet: the timer must not run
    r2.tick()
    assert r2.elapsed() == pytest.approx(spent)
    with pytest.raises(EventRejected):
        r2.handle(DemonstrationStarted())
    r2.handle(Resume("back"))
    clock2.t += 20
    assert r2.elapsed() == pytest.approx(spent + 20)
    r2.close()
    r.close()
    timer = [m["event"] for m in read_session(tmp_path / "b" / "P01").channel("/timer") if m["event"] != "tick"]
    assert timer[-2:] == ["paused", "resumed"] and timer.count("paused") == 2


def test_gui_undo_stack_survives_a_resume(tmp_path):
    from study.runner import GuiMove, GuiUndo
    clock = Clock()
    r = Runner(None, "P01", tmp_path / "a", clock=clock, preview="off", order=("G", "K", "KG"))
    r.handle(Next())
    r.handle(Next())
    r.handle(GuiCreate(center=[0.4, 0.0, 0.1]))
    r.handle(GuiMove([0.5, 0.1, 0.1], index=0))
    r.handle(GuiMove([0.6, 0.1, 0.1], index=0))
    r.handle(GuiUndo())
    crash(r, tmp_path / "a", tmp_path / "b")
    r.close()
    for _ in range(2):  # resumed twice: the re-logged snapshot of a resume is not an edit to undo
        r2 = Runner(None, "P01", tmp_path / "b", clock=clock, preview="off", resume=True)
        assert r2.phase == "teaching" and r2.view()["can_undo"] is True
        assert r2.view()["skill"]["keyframes"][0]["center"] == [0.5, 0.1, 0.1]
        r2.close()
    r2 = Runner(None, "P01", tmp_path / "b", clock=clock, preview="off", resume=True)
    r2.handle(GuiUndo())
    assert r2.view()["skill"]["keyframes"][0]["center"] == [0.4, 0.0, 0.1]
    r2.handle(GuiUndo())
    assert r2.view()["skill"]["keyframes"] == [] and not r2.view()["can_undo"]
    r2.close()


def test_resume_keeps_the_recorded_protocols_limit_and_warning(tmp_path):
    """Another study's limits (5 minutes, warning at 4) survive a crash, even if the TOML changes."""
    from study.protocol import load_protocol

    src = ROOT / "protocols" / "two-mode.toml"
    mine = tmp_path / "two-mode.toml"
    mine.write_text(src.read_text())
    clock = Clock()
    r = Runner(load_protocol(mine), "P01", tmp_path / "a", clock=clock, preview="off", order=("G", "K"))
    r.handle(Next())
    r.handle(Next())
    r.handle(GuiCreate())
    clock.t += 250  # past the 4-minute warning
    r.tick()
    assert r.view()["warned"] and r.view()["limit_s"] == 300
    crash(r, tmp_path / "a", tmp_path / "b")
    r.close()
    mine.write_text(src.read_text().replace("teaching_limit_s = 300", "teaching_limit_s = 900"))  # edited later

    clock2 = Clock()
    r2 = Runner(load_protocol(mine), "P01", tmp_path / "b", resume=True, clock=clock2, preview="off")
    assert r2.protocol.teaching_limit_s == 300 and r2.view()["warned"]
    assert 249 <= r2.elapsed() <= 250
    clock2.t += 60
    kinds = [n.kind for n in r2.tick()]
    assert "locked" in kinds and "warning" not in kinds and r2.phase == "survey"
    r2.close()
    log = read_session(tmp_path / "b" / "P01")
    assert [m["elapsed_s"] for m in log.where("/timer", event="warning")] == [240]
    (lock,) = log.where("/timer", event="locked")
    assert lock["elapsed_s"] == 300
    (exit_,) = log.where("/phase", event="exit", phase="teaching")
    assert exit_["teaching_time_s"] == 300 and exit_["locked"] is True
