"""The session runner: phases, 9-minute warning and 10-minute lock on a fake clock, teaching modes."""

import json

import numpy as np
import pytest

from study.ids import InvalidParticipantId, validate_participant_id
from study.log import read_session
from study.runner import (DemonstrationDiscarded, DemonstrationEnded, DemonstrationStarted, EventRejected,
                          GuiCreate, GuiDelete, GuiMove, GuiReorder, GuiResize, GuiRotate, GuiSelect, GuiUndo, HandToggled,
                          KeyframeRecorded, Next, Note, OpenEditor, Pause, PreviewRequest, Resume, RobotState,
                          Runner, SessionExists, SurveyAnswer)


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


DEMO = [((0.35, -0.25, 0.08), "closed"), ((0.42, -0.02, 0.22), "closed"), ((0.5, 0.2, 0.105), "open")]


def demo(r, clock, shift=0.0):
    r.handle(DemonstrationStarted())
    for pos, hand in DEMO:
        clock.t += 10
        r.handle(KeyframeRecorded([pos[0] + shift, pos[1], pos[2]], [0, 1, 0, 0], hand=hand, qpos=[0.0] * 6))
    r.handle(DemonstrationEnded())


def to_teaching(r, clock, condition=None):
    r.handle(Next())  # introduction -> practice
    assert r.phase == "practice"
    r.handle(Next())
    assert r.phase == "teaching"


@pytest.fixture
def clock():
    return Clock()


def test_warning_at_9_and_lock_at_10_minutes(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("K", "G", "KG"))
    to_teaching(r, clock)
    t0 = r.now()
    clock.t += 539
    assert [n.kind for n in r.tick()] == []
    clock.t += 1.5
    assert [n.kind for n in r.tick()] == ["warning"]
    assert r.phase == "teaching" and r.view()["warned"]
    clock.t += 59
    r.tick()
    assert r.phase == "teaching"
    clock.t += 5  # past 10 minutes: locked, moved on to the survey
    kinds = [n.kind for n in r.tick()]
    assert "locked" in kinds and r.phase == "survey"
    with pytest.raises(EventRejected):
        r.handle(KeyframeRecorded([0, 0, 0.2], [1, 0, 0, 0]))
    r.close()
    log = read_session(tmp_path / "P01")
    (warn,) = log.where("/timer", event="warning")
    (lock,) = log.where("/timer", event="locked")
    assert warn["t_mono"] == pytest.approx(t0 + 540) and lock["t_mono"] == pytest.approx(t0 + 600)
    ticks = log.where("/timer", event="tick")
    assert len(ticks) == 600 and max(b["t_mono"] - a["t_mono"] for a, b in zip(ticks, ticks[1:])) <= 5
    (exit_,) = log.where("/phase", event="exit", phase="teaching")
    assert exit_["locked"] is True and exit_["teaching_time_s"] == 600


def test_one_jump_past_the_limit(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("G", "K", "KG"))
    to_teaching(r, clock)
    clock.t += 3600
    with pytest.raises(EventRejected):  # the event comes too late: time was up
        r.handle(GuiCreate())
    assert r.phase == "survey"
    r.close()
    log = read_session(tmp_path / "P01")
    assert [m["event"] for m in log.channel("/timer") if m["event"] != "tick"] == ["warning", "locked"]


def test_pause_excludes_time(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("K", "G", "KG"))
    to_teaching(r, clock)
    clock.t += 100
    r.handle(Pause("fire alarm"))
    clock.t += 1000
    r.tick()
    assert r.phase == "teaching" and r.elapsed() == pytest.approx(100)
    r.handle(Resume())
    clock.t += 50
    demo(r, clock)
    r.handle(Next())
    r.close()
    (exit_,) = read_session(tmp_path / "P01").where("/phase", event="exit", phase="teaching")
    assert exit_["teaching_time_s"] == pytest.approx(180) and exit_["locked"] is False


def test_full_session_all_modes(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("K", "G", "KG"))
    seen = []
    r.subscribe(lambda n: seen.append(n.kind))
    assert r.phase == "introduction" and "teach a simulated robot" in r.view()["instructions"]
    r.handle(Next())
    assert r.phase == "practice" and "range of demonstrations" in r.view()["instructions"]
    demo(r, clock)  # practice is logged but not kept
    r.handle(Next())
    # K
    assert r.view()["task"] == "platter" and r.view()["mode"] == "kinesthetic"
    with pytest.raises(EventRejected):
        r.handle(GuiCreate())
    for s in (0.0, 0.03, -0.03):
        demo(r, clock, s)
    r.handle(DemonstrationStarted())
    r.handle(KeyframeRecorded([0.9, 0.9, 0.5], [1, 0, 0, 0]))
    r.handle(DemonstrationDiscarded())
    r.handle(HandToggled())
    r.handle(RobotState([0.1] * 6, "open"))
    assert r.view()["demonstrations"] == 3 and len(r.skill) == 3
    r.handle(Next())
    with pytest.raises(EventRejected):
        r.handle(SurveyAnswer("difficulty", 9))
    r.handle(SurveyAnswer("difficulty", 2))
    r.handle(Next())
    # G
    assert r.phase == "practice" and "entire edge" in r.view()["instructions"]
    r.handle(Next())
    assert r.view()["mode"] == "gui" and r.view()["editor_open"]
    with pytest.raises(EventRejected):
        r.handle(DemonstrationStarted())
    r.handle(GuiCreate())
    kf = r.skill.keyframes[0]
    assert np.allclose(kf.half_extents, 0.025) and np.allclose(kf.orientation, [0, 1, 0, 0])
    r.handle(GuiMove([0.4, 0.1, 0.1]))
    r.handle(GuiResize([0.1, 0.1, 0.02]))
    r.handle(GuiRotate(rotation=[0.9238795, 0, 0, 0.3826834]))
    r.handle(HandToggled())
    r.handle(GuiCreate(center=[0.3, 0.0, 0.2]))
    r.handle(GuiReorder(1, 0))
    r.handle(GuiSelect(1))
    r.handle(GuiCreate())
    r.handle(GuiDelete(2))
    with pytest.raises(EventRejected):
        r.handle(GuiResize([-1, 0.1, 0.1], index=0))
    with pytest.raises(EventRejected):
        r.handle(GuiMove([0, 0, 0], index=7))
    assert [k.hand for k in r.skill] == ["open", "closed"]
    r.handle(Note("participant asked about the camera"))
    r.handle(Next())
    r.handle(Next())  # blank difficulty is logged as null
    # KG
    r.handle(Next())
    assert r.view()["mode"] == "kgui"
    demo(r, clock)
    demo(r, clock, 0.04)
    r.handle(OpenEditor())
    assert r.view()["editor_open"]
    with pytest.raises(EventRejected):
        r.handle(DemonstrationStarted())
    r.handle(GuiResize([0.08, 0.08, 0.01], index=2))
    r.handle(Next())
    r.handle(SurveyAnswer("difficulty", 4))
    r.handle(Next())
    assert r.phase == "final_survey"
    with pytest.raises(EventRejected):
        r.handle(SurveyAnswer("preference", "X"))
    r.handle(SurveyAnswer("preference", "KG"))
    r.handle(SurveyAnswer("comments", "K-GUI was best"))
    r.handle(Next())
    assert r.done and "done" in seen and "skill" in seen
    with pytest.raises(EventRejected):
        r.handle(Next())

    folder = tmp_path / "P01"
    log = read_session(folder)
    assert log.complete and not log.missing
    phases = [(m["event"], m["phase"]) for m in log.channel("/phase")]
    assert phases[:2] == [("enter", "introduction"), ("exit", "introduction")]
    assert phases[-1] == ("enter", "done")
    assert [m["event"] for m in log.channel("/session")] == ["start", "end"]
    assert log.channel("/session")[0]["assignment"]["order"] == ["K", "G", "KG"]
    finals = log.where("/skill", reason="final")
    assert [(m["condition"], m["position"], m["task"]) for m in finals] == [
        ("K", 1, "platter"), ("G", 2, "pour"), ("KG", 3, "box")]
    (pre,) = log.where("/skill", reason="pre_edit")
    assert pre["skill_hash"] != finals[2]["skill_hash"]
    assert finals[2]["skill"]["provenance"]["kind"] == "edited"
    assert finals[2]["skill"]["provenance"]["parent"] == pre["skill_hash"]
    gui = [m["event"] for m in log.channel("/teach/gui") if m["condition"] == "G"]
    assert gui == ["created", "moved", "resized", "rotated", "hand_toggled", "created", "reordered", "selected",
                   "created", "deleted"]
    kin = log.where("/teach/kinesthetic", condition="K", phase="teaching")
    assert sum(m["event"] == "keyframe_recorded" for m in kin) == 10
    assert {m["answer"] for m in log.where("/survey", condition="G")} == {None}
    assert len(log.channel("/robot/state")) == 1
    for name in ("1_K_platter", "2_G_pour", "3_KG_box", "3_KG_box_pre_edit"):
        d = json.loads((folder / f"{name}.json").read_text())
        assert d["schema"] == "ckf.skill"
    assert json.loads((folder / "3_KG_box.json").read_text()) == finals[2]["skill"]


def test_refuses_existing_participant_and_bad_ids(tmp_path, clock):
    Runner(None, "P01", tmp_path, clock=clock, preview="off").close()
    with pytest.raises(SessionExists, match="--resume"):
        Runner(None, "P01", tmp_path, clock=clock, preview="off")
    for bad in ("../x", "a/b", "..", "", "P 1", "x" * 65, "-P1", "P1\\"):
        with pytest.raises(InvalidParticipantId):
            validate_participant_id(bad)
    with pytest.raises(InvalidParticipantId, match="path separator"):
        Runner(None, "../P02", tmp_path, clock=clock)
    assert validate_participant_id("P01_b-2") == "P01_b-2"


def test_preview_through_the_planner(tmp_path, clock):
    pytest.importorskip("ckf.planning", reason="ckf.planning (issue 3) is not importable yet")
    r = Runner(None, "P01", tmp_path, clock=clock, preview="thread", order=("G", "K", "KG"))
    to_teaching(r, clock)
    results = []
    r.subscribe(lambda n: results.append(n) if n.kind == "preview_result" else None)
    r.handle(GuiCreate(center=[0.42, -0.02, 0.22], hand="open"))
    r.handle(GuiResize([0.05, 0.05, 0.03]))
    r.handle(PreviewRequest(seed=1))
    with pytest.raises(EventRejected):
        r.handle(PreviewRequest())
    r.wait_preview(60)
    assert results and results[0].data["plan"] is not None
    assert isinstance(results[0].data["plan"]["success"], bool)
    r.close()
    log = read_session(tmp_path / "P01")
    req, res = log.channel("/preview")
    assert req["event"] == "request" and res["event"] == "result" and req["skill_hash"] == res["skill_hash"]
    assert res["plan"]["keyframes"][0]["index"] == 0


def test_preview_off_and_empty_skill(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("G", "K", "KG"))
    to_teaching(r, clock)
    with pytest.raises(EventRejected, match="off"):
        r.handle(PreviewRequest())
    r.close()
    r = Runner(None, "P02", tmp_path, clock=clock, preview="sync", order=("G", "K", "KG"))
    to_teaching(r, clock)
    (res,) = [n for n in r.handle(PreviewRequest()) if n.kind == "preview_result"]
    assert "no c-keyframes" in res.data["error"]
    r.close()


def test_terminal_front_end_runs_a_session(tmp_path, clock):
    from study.terminal import run_terminal

    r = Runner(None, "T01", tmp_path, clock=clock, preview="off", order=("K", "G", "KG"))
    script = iter(["help", "n", "n",  # introduction, practice
                   "demo", "k 0.35 -0.25 0.08", "hand closed", "k 0.5 0.2 0.1", "end", "bogus", "s", "n",
                   "a difficulty 2", "n",
                   "n", "new", "size 0.1 0.1 0.02", "n", "a difficulty 9", "a difficulty 5", "n",
                   "n", "k 0.4 0 0.2", "k 0.5 0.2 0.1", "end", "edit", "n", "n",
                   "a preference KG", "a comments K-GUI is flexible", "n"])
    out = []
    assert run_terminal(r, input_fn=lambda prompt: next(script), print_fn=lambda *a: out.append(" ".join(map(str, a))),
                        tick_interval=0.05) == 0
    text = "\n".join(out)
    assert "unknown command" in text and "session complete" in text and "expected a whole number" in text
    log = read_session(tmp_path / "T01")
    assert [m["answer"] for m in log.where("/survey", instrument="difficulty")] == [2, 5, None]
    assert log.where("/survey", instrument="comments")[0]["answer"] == "K-GUI is flexible"


def test_view_has_the_recorded_keyframes_of_each_demonstration(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("K", "G", "KG"))
    to_teaching(r, clock)
    v = r.view()
    assert v["demonstration_keyframes"] == [] and v["current_demonstration"] is None
    demo(r, clock)
    r.handle(DemonstrationStarted())
    r.handle(KeyframeRecorded([0.4, 0.1, 0.2], [0, 1, 0, 0], hand="open"))
    v = r.view()
    assert v["demonstrations"] == 1
    (done,) = v["demonstration_keyframes"]
    assert [k["position"] for k in done] == [list(p) for p, _ in DEMO]
    assert [k["hand"] for k in done] == [h for _, h in DEMO]
    assert all(k["orientation"] == [0, 1, 0, 0] for k in done)
    assert v["current_demonstration"] == [{"position": [0.4, 0.1, 0.2], "orientation": [0, 1, 0, 0], "hand": "open"}]
    # a copy: changing the view does not change the runner
    done[0]["position"][0] = 9.0
    v["current_demonstration"][0]["hand"] = "closed"
    v2 = r.view()
    assert v2["demonstration_keyframes"][0][0]["position"][0] == DEMO[0][0][0]
    assert v2["current_demonstration"][0]["hand"] == "open"
    r.handle(DemonstrationDiscarded())
    v3 = r.view()
    assert v3["current_demonstration"] is None and len(v3["demonstration_keyframes"]) == 1
    r.handle(Next())  # teaching -> survey: no teaching, no keyframes
    assert r.view()["demonstration_keyframes"] == []
    r.close()
    # the same keyframes are in the log
    log = read_session(tmp_path / "P01")
    rec = [m["keyframe"] for m in log.where("/teach/kinesthetic", event="keyframe_recorded")]
    assert [k["position"] for k in rec[:3]] == [k["position"] for k in v2["demonstration_keyframes"][0]]


def test_paused_timer_refuses_teaching_in_the_runner(tmp_path, clock):
    """The pause rule lives in the runner, so the browser, the terminal and scripts agree."""
    from study.terminal import run_terminal

    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("KG", "G", "K"))
    to_teaching(r, clock)
    r.handle(Pause())
    for ev in (DemonstrationStarted(), KeyframeRecorded([0.4, 0, 0.2], [0, 1, 0, 0]), HandToggled(), OpenEditor(),
               GuiCreate(), PreviewRequest()):
        with pytest.raises(EventRejected, match="paused"):
            r.handle(ev)
    with pytest.raises(EventRejected, match="paused"):
        r.handle(GuiSelect(None))  # K-GUI: the first editor event would open the editor
    r.handle(Note("still paused"))
    r.handle(RobotState([0.0] * 6))
    v = r.view()
    assert v["current_demonstration"] is None and not v["editor_open"] and v["skill"]["keyframes"] == []
    out = []
    script = iter(["demo", "k 0.4 0 0.2", "new", "quit"])  # the terminal front end gets the same answer
    run_terminal(r, input_fn=lambda prompt: next(script), print_fn=lambda *a: out.append(" ".join(map(str, a))),
                 tick_interval=10)
    assert sum("! Teaching is paused" in line for line in out) == 3
    log = read_session(tmp_path / "P01")
    assert not log.channel("/teach/kinesthetic") and not log.channel("/teach/gui") and not log.channel("/skill")


def test_next_just_after_the_lock_does_not_skip_the_survey(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("K", "G", "KG"))
    to_teaching(r, clock)
    clock.t += 600.2  # the limit passed between two ticks; the experimenter presses Next now
    with pytest.raises(EventRejected, match="time is over"):
        r.handle(Next())
    assert r.phase == "survey"
    r.handle(SurveyAnswer("difficulty", 4))
    r.handle(Next())
    r.close()
    log = read_session(tmp_path / "P01")
    assert [m["answer"] for m in log.channel("/survey")] == [4]


def test_bad_keyframes_change_nothing_and_log_nothing(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("K", "G", "KG"))
    to_teaching(r, clock)
    nan, inf = float("nan"), float("inf")
    for ev in (KeyframeRecorded([nan, 0, 0.2], [0, 1, 0, 0]), KeyframeRecorded([0.4, 0, 0.2], [0, 1, 0, 0], qpos=[inf] * 6),
               KeyframeRecorded([0.4, 0], [0, 1, 0, 0]), KeyframeRecorded([0.4, 0, 0.2], [0, 1, 0, 0], hand="half"),
               HandToggled(hand="half"), RobotState([nan] * 6), RobotState(["x"] * 6)):
        with pytest.raises(EventRejected):
            r.handle(ev)
    v = r.view()
    assert v["current_demonstration"] is None and v["hand"] == "open"
    r.handle(HandToggled())
    assert r.view()["hand"] == "closed"
    r.close()
    log = read_session(tmp_path / "P01")
    assert [m["event"] for m in log.channel("/teach/kinesthetic")] == ["hand"]
    assert not log.channel("/robot/state")


def test_gui_undo_restores_the_skill_before_the_last_edit(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("G", "K", "KG"))
    to_teaching(r, clock)
    assert r.view()["can_undo"] is False
    with pytest.raises(EventRejected, match="nothing to undo"):
        r.handle(GuiUndo())
    r.handle(GuiCreate(center=[0.4, 0.0, 0.1]))
    r.handle(GuiSelect(0))  # selecting is not an edit
    r.handle(GuiMove([0.5, 0.1, 0.1]))
    r.handle(GuiResize([0.05, 0.05, 0.05]))
    r.handle(HandToggled())
    r.handle(GuiCreate())
    assert r.view()["can_undo"] is True
    states = []
    for _ in range(5):
        r.handle(GuiUndo())
        states.append([(k["center"], k["half_extents"], k["hand"]) for k in r.view()["skill"]["keyframes"]])
    assert states[0] == [([0.5, 0.1, 0.1], [0.05] * 3, "closed")]
    assert states[1] == [([0.5, 0.1, 0.1], [0.05] * 3, "open")]
    assert states[2] == [([0.5, 0.1, 0.1], [0.025] * 3, "open")]
    assert states[3] == [([0.4, 0.0, 0.1], [0.025] * 3, "open")]
    assert states[4] == [] and r.view()["can_undo"] is False and r.view()["selected"] is None
    with pytest.raises(EventRejected):
        r.handle(GuiUndo())
    r.handle(GuiCreate())
    r.handle(Next())
    r.close()
    log = read_session(tmp_path / "P01")
    undos = log.where("/teach/gui", event="undo")
    assert len(undos) == 5 and undos[0]["skill"]["keyframes"][0]["hand"] == "closed" and undos[-1]["skill"]["keyframes"] == []
    assert len(log.where("/skill", reason="final")[0]["skill"]["keyframes"]) == 1


def test_gui_undo_is_per_condition_and_not_in_kinesthetic(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("KG", "K", "G"))
    to_teaching(r, clock)
    demo(r, clock)
    with pytest.raises(EventRejected):  # K-GUI: nothing edited yet (the editor is not even open)
        r.handle(GuiUndo())
    assert not r.view()["editor_open"]
    learned = r.view()["skill"]
    r.handle(GuiResize([0.1, 0.1, 0.1], index=0))
    r.handle(GuiUndo())
    assert r.view()["skill"]["keyframes"] == learned["keyframes"]
    r.handle(GuiResize([0.1, 0.1, 0.1], index=0))
    r.handle(Next())
    r.handle(SurveyAnswer("difficulty", 3))
    r.handle(Next())
    assert r.phase == "practice" and r.view()["can_undo"] is False
    r.handle(Next())
    with pytest.raises(EventRejected, match="no editor"):
        r.handle(GuiUndo())
    r.close()


def test_a_locked_condition_leaves_the_next_practice_usable(tmp_path, clock):
    """Issue 10: after the lock, the next condition's practice said 'teaching is locked'."""
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("G", "K", "KG"))
    to_teaching(r, clock)
    r.handle(GuiCreate())
    clock.t += 601
    kinds = [n.kind for n in r.tick()]
    assert "locked" in kinds and r.phase == "survey"
    assert r.view()["locked"] is False and r.view()["warned"] is False
    r.handle(SurveyAnswer("difficulty", 5))
    r.handle(Next())
    assert r.phase == "practice" and r.view()["mode"] == "kinesthetic"
    v = r.view()
    assert v["locked"] is False and v["warned"] is False and "locked" not in v["instructions"].lower()
    demo(r, clock)  # practice works
    assert r.view()["demonstrations"] == 1
    r.handle(Next())
    assert r.phase == "teaching" and not r.view()["locked"]
    demo(r, clock)
    r.close()


def test_next_while_paused_leaves_the_next_practice_usable(tmp_path, clock):
    r = Runner(None, "P01", tmp_path, clock=clock, preview="off", order=("G", "K", "KG"))
    to_teaching(r, clock)
    r.handle(Pause())
    r.handle(Next())
    assert r.phase == "survey" and r.view()["paused"] is False
    r.handle(Next())
    assert r.phase == "practice"
    demo(r, clock)
    r.close()


def test_terminal_runs_the_two_mode_protocol_with_its_limit_and_instruments(tmp_path, clock):
    """Another study's protocol (K vs G, 5 minutes, NASA-TLX) at the terminal, undo included."""
    from pathlib import Path

    from study.protocol import load_protocol
    from study.terminal import run_terminal

    p = load_protocol(Path(__file__).resolve().parent.parent / "protocols" / "two-mode.toml")
    r = Runner(p, "T02", tmp_path, clock=clock, preview="off", order=("G", "K"))
    tlx = [f"a tlx_{k} 50" for k in ("mental", "physical", "temporal", "performance", "effort", "frustration")]

    def later(cmd, dt):
        def f():
            clock.t += dt
            return cmd
        return f

    script = iter([lambda: "n", lambda: "n",  # introduction, practice
                   lambda: "new", lambda: "move 0.5 0 0.1", lambda: "undo", lambda: "s",
                   later("s", 301),  # past the 5-minute limit: locked, on to the survey
                   lambda: "a difficulty 3", *[lambda c=c: c for c in tlx], lambda: "n",
                   lambda: "n", lambda: "demo", lambda: "k 0.4 0 0.2", lambda: "end", lambda: "n",
                   lambda: "a difficulty 2", lambda: "n", lambda: "a preference K", lambda: "n"])
    out = []
    assert run_terminal(r, input_fn=lambda prompt: next(script)(), print_fn=lambda *a: out.append(" ".join(map(str, a))),
                        tick_interval=0.01) == 0
    text = "\n".join(out)
    assert "K = Kinesthetic" in text and "session complete" in text
    log = read_session(tmp_path / "T02")
    (lock,) = log.where("/timer", event="locked")
    assert lock["condition"] == "G" and lock["elapsed_s"] == 300
    assert [m["elapsed_s"] for m in log.where("/timer", event="warning")] == [240]
    assert len(log.where("/survey", instrument="nasa_tlx", condition="G")) == 6
    assert log.where("/teach/gui", event="undo")
    assert log.where("/survey", instrument="preference")[0]["answer"] == "K"
