"""Live robustness feedback in the runner (issue 13): runs and shows only in conditions whose protocol
asks for it, after each edit or finished demonstration; every evaluation is logged on /feedback and
read back by SessionHistory; a background evaluation never blocks, and a newer skill supersedes it."""

import numpy as np
import pytest

from ckf.environments import load_environments
from ckf.planning import skill_from_natural
from study.log import SessionHistory, read_session
from study.runner import (DemonstrationEnded, DemonstrationStarted, EventRejected, GuiCreate, GuiResize, GuiSelect,
                          GuiUndo, KeyframeRecorded, Next, Runner)
from study.session.feedback import FeedbackLook

PROTOCOL = "protocols/robustness-feedback.toml"
ORDER = ("GF", "G", "KGF", "KG")  # tasks by position: platter, pour, box, practice


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def to_teaching(r):
    r.handle(Next())
    if r.phase == "practice":
        r.handle(Next())
    assert r.phase == "teaching"


def create_natural(r, clock, scale):
    """The task's natural c-keyframes with boxes `scale` times their spread, made in the GUI."""
    notices = []
    for k in skill_from_natural(r.step.task, scale=scale).keyframes:
        clock.t += 5
        notices += r.handle(GuiCreate(center=k.center.tolist(), half_extents=k.half_extents.tolist(),
                                      orientation=k.orientation.tolist(), hand=k.hand))
    return notices


def results(notices):
    return [n.data for n in notices if n.kind == "feedback_result"]


def test_feedback_after_each_gui_edit_and_an_enlarged_box_raises_the_score(tmp_path):
    clock = Clock()
    r = Runner(PROTOCOL, "F01", tmp_path, clock=clock, preview="sync", order=ORDER)
    to_teaching(r)
    v = r.view()
    assert v["condition"] == "GF" and v["feedback"] == "robustness" and v["feedback_result"] is None
    notices = create_natural(r, clock, 0.05)
    got = results(notices)
    assert len(got) == 3  # one per edit (each changed the skill)
    fb = r.view()["feedback_result"]
    assert fb["n_total"] == 15 and fb["current"] and not fb["pending"]
    assert fb["message"].startswith(f"Your skill works in {fb['n_ok']} of 15 practice scenes")
    assert fb["n_ok"] < 15 and fb["worst_keyframe"] in (1, 2, 3) and fb["reason"]
    assert len(fb["failing"]) == 15 - fb["n_ok"]
    before = fb["n_ok"]
    big = skill_from_natural("platter").keyframes[1]
    r.handle(GuiSelect(1))
    after = results(r.handle(GuiResize(big.half_extents.tolist())))
    assert len(after) == 1 and after[0]["n_ok"] > before
    assert r.view()["feedback_result"]["n_ok"] == after[0]["n_ok"]
    # undo: the earlier skill again, the same result (from the memo)
    back = results(r.handle(GuiUndo()))
    assert back[0]["n_ok"] == before and back[0]["cached"] is True
    # a failing scene can be opened; its obstacles come with it; an unknown one is rejected
    name = r.view()["feedback_result"]["failing"][0]
    seen = [n for n in r.handle(FeedbackLook(name)) if n.kind == "feedback_scene"]
    assert seen and seen[0].data["scene"]["name"] == name and seen[0].data["scene"]["obstacles"]
    with pytest.raises(EventRejected, match="no practice scene"):
        r.handle(FeedbackLook("nowhere"))
    r.close()

    h = SessionHistory.read(tmp_path / "F01")
    run = h.condition(1).teaching
    shown = run.feedback_results
    assert [f.n_ok for f in shown] == [g["n_ok"] for g in got] + [after[0]["n_ok"], before]
    assert all(f.n_total == 15 and len(f.scenes) == 15 and f.task == "platter" and f.condition == "GF"
               for f in shown)
    assert [f.trigger for f in shown] == ["edit"] * 5
    skill_hashes = [s.skill_hash for s in run.skills if s.reason == "edit"]
    assert [f.skill_hash for f in shown] == skill_hashes[:4] + [shown[2].skill_hash]
    first = shown[0]
    fails = [s for s in first.scenes if not s["task_done"]]
    assert all(s["reason"] for s in fails) and all(isinstance(s["keyframe"], (int, type(None))) for s in fails)
    assert run.feedback_looks[0].environment == name
    assert all(f.latency_s is not None and f.wall_s is not None for f in shown)
    assert run.teaching_time_at(shown[-1].t_mono) == pytest.approx(shown[-1].t_mono - run.t_enter)
    assert not h.problems


def test_no_feedback_without_the_option(tmp_path):
    clock = Clock()
    r = Runner(PROTOCOL, "F02", tmp_path, clock=clock, preview="sync", order=("G", "GF", "KG", "KGF"))
    r.handle(Next())
    assert r.phase == "practice" and r.view()["feedback"] == "none"
    notices = create_natural(r, clock, 1.0)
    r.handle(Next())
    notices += create_natural(r, clock, 0.05)
    assert r.view()["condition"] == "G"
    assert not results(notices) and not [n for n in notices if n.kind.startswith("feedback")]
    assert r.view()["feedback_result"] is None and r.view()["feedback_pending"] is False
    with pytest.raises(EventRejected, match="no practice-scene feedback"):
        r.handle(FeedbackLook("training-01"))
    r.close()
    msgs = read_session(tmp_path / "F02").messages
    assert not [m for ch, m in msgs if ch == "/feedback"]
    assert SessionHistory.read(tmp_path / "F02").condition(1).teaching.feedback == []


def test_kgui_feedback_after_each_finished_demonstration(tmp_path):
    clock = Clock()
    r = Runner(PROTOCOL, "F03", tmp_path, clock=clock, preview="sync", order=("KGF", "G", "GF", "KG"))
    to_teaching(r)
    assert r.view()["mode"] == "kgui" and r.step.task == "platter"
    got = []
    for shift in (0.0, 0.03):
        r.handle(DemonstrationStarted())
        for k in skill_from_natural("platter").keyframes:
            clock.t += 10
            got += results(r.handle(KeyframeRecorded((k.center + [shift, 0, 0]).tolist(), k.orientation.tolist(),
                                                     hand=k.hand, qpos=[0.0] * 6)))
        assert not got or len(got) == 1  # nothing while demonstrating, one after each
        got += results(r.handle(DemonstrationEnded()))
    assert len(got) == 2 and all(g["trigger"] == "learned" and g["n_total"] == 15 for g in got)
    r.close()
    run = SessionHistory.read(tmp_path / "F03").condition(1).teaching
    assert [f.trigger for f in run.feedback_results] == ["learned", "learned"]


def test_background_feedback_never_blocks_and_the_newest_skill_wins(tmp_path):
    clock = Clock()
    r = Runner(PROTOCOL, "F04", tmp_path, clock=clock, preview="off", order=ORDER)  # thread mode
    assert r.feedback.mode == "thread"
    to_teaching(r)
    create_natural(r, clock, 0.05)
    big = skill_from_natural("platter").keyframes
    for i in range(3):
        r.handle(GuiSelect(i))
        r.handle(GuiResize(big[i].half_extents.tolist()))
    assert r.feedback.wait(60)
    fb = r.view()["feedback_result"]
    assert fb["current"] and fb["skill_hash"] == r.skill.content_hash()
    # the same skill evaluated inline gives the same result (fixed seed)
    sync = Runner(PROTOCOL, "F05", tmp_path, clock=Clock(), preview="sync", order=ORDER)
    to_teaching(sync)
    for k in r.skill.keyframes:
        sync.handle(GuiCreate(center=k.center.tolist(), half_extents=k.half_extents.tolist(),
                              orientation=k.orientation.tolist(), hand=k.hand))
    assert sync.skill.content_hash() == r.skill.content_hash()
    assert {k: sync.view()["feedback_result"][k] for k in ("n_ok", "failing", "worst_keyframe", "reason")} == \
        {k: fb[k] for k in ("n_ok", "failing", "worst_keyframe", "reason")}
    r.close()
    sync.close()
    recs = SessionHistory.read(tmp_path / "F04").condition(1).teaching.feedback
    events = [f.event for f in recs]
    assert events.count("result") >= 1 and set(events) <= {"result", "superseded"}
    # every skill change was either scored or superseded, and the last one was scored
    assert len(recs) == 6 and recs[-1].event == "result"
    assert len({f.skill_hash for f in recs}) == 6


def test_the_result_notice_is_not_pending_when_nothing_newer_waits(tmp_path):
    """The page draws the score from the result notice's moment on: it must not still say
    "checking" (pending) because the worker had not yet left the finished request."""
    r = Runner(PROTOCOL, "F06", tmp_path, clock=Clock(), preview="off", order=ORDER)  # thread mode
    to_teaching(r)
    seen = []
    r.subscribe(lambda n: seen.append((n.data["view"], r.view()["feedback_pending"]))
                if n.kind == "feedback_result" else None)
    k = skill_from_natural("platter", scale=0.3).keyframes[0]
    r.handle(GuiCreate(center=k.center.tolist(), half_extents=k.half_extents.tolist(),
                       orientation=k.orientation.tolist(), hand=k.hand))
    assert r.feedback.wait(60)
    r.close()
    assert len(seen) == 1
    entry, pending = seen[0]
    assert entry["current"] and not entry["pending"] and not pending


def test_result_fields_round_trip_through_the_record():
    from study.log.records import FeedbackRecord, decode
    problems: list[str] = []
    rec = decode("/feedback", {"t_mono": 1.0, "t_wall": 2.0, "event": "result", "condition": "GF", "n_ok": 3,
                               "n_total": 15, "scenes": [{"environment": "e", "planned": True, "task_done": False,
                                                          "keyframe": 1, "reason": "x"}]}, problems)
    assert isinstance(rec, FeedbackRecord) and rec.n_ok == 3 and rec.scenes[0]["keyframe"] == 1 and not problems
    assert np.isfinite(rec.t_mono)


def test_a_resumed_feedback_condition_shows_the_meter_again(tmp_path):
    clock = Clock()
    r = Runner(PROTOCOL, "F06", tmp_path, clock=clock, preview="sync", order=ORDER)
    to_teaching(r)
    create_natural(r, clock, 0.05)
    shown = r.view()["feedback_result"]
    r.close()  # interrupted
    clock.t += 60
    again = Runner(PROTOCOL, "F06", tmp_path, clock=clock, preview="sync", resume=True)
    assert again.phase == "teaching" and again.view()["condition"] == "GF"
    fb = again.view()["feedback_result"]
    assert fb is not None and fb["current"] and fb["n_ok"] == shown["n_ok"] and fb["failing"] == shown["failing"]
    again.close()
    run = SessionHistory.read(tmp_path / "F06").condition(1).teaching
    assert len(run.feedback_results) == 4  # three edits, and the restored skill once more


def test_terminal_front_end_prints_the_feedback_score(tmp_path):
    """The terminal shows "feedback: works in N of M practice scenes" after each evaluation in a
    feedback condition, and in its status; not in a condition without feedback."""
    from study.terminal import run_terminal

    clock = Clock()
    r = Runner(PROTOCOL, "F09", tmp_path, clock=clock, preview="sync", order=ORDER)
    k = skill_from_natural("platter", scale=0.3).keyframes[0]
    c = " ".join(f"{x:.4f}" for x in k.center)
    script = iter(["n", "n", f"new {c}", "s", "quit"])
    out: list[str] = []
    run_terminal(r, input_fn=lambda prompt: next(script), print_fn=lambda *a: out.append(" ".join(map(str, a))),
                 tick_interval=0.05)
    lines = [ln.strip() for chunk in out for ln in chunk.splitlines() if "feedback: works in" in ln]
    assert len(lines) == 2 and lines[0] == lines[1]  # the result, then the status line
    logged = read_session(tmp_path / "F09").where("/feedback", event="result")
    assert lines[0] == f"feedback: works in {logged[-1]['n_ok']} of 15 practice scenes"

    r2 = Runner(PROTOCOL, "F10", tmp_path, clock=clock, preview="sync", order=("G", "GF", "KG", "KGF"))
    script = iter(["n", "n", f"new {c}", "s", "quit"])
    out = []
    run_terminal(r2, input_fn=lambda prompt: next(script), print_fn=lambda *a: out.append(" ".join(map(str, a))),
                 tick_interval=0.05)
    assert not any("feedback:" in ln for ln in out)


@pytest.mark.slow
def test_feedback_worker_processes_give_the_in_process_results(tmp_path, monkeypatch):
    """ckf.feedback_pool: the practice scenes evaluated on two worker processes give exactly the
    in-process evaluator's results, also after a superseded (cancelled) request; the runner's
    monitor uses the workers once they are ready."""
    import time

    from ckf.feedback import FeedbackEvaluator
    from ckf.feedback_pool import FeedbackPool, Superseded
    from ckf.skill import Skill

    envs = load_environments("platter", which="training")[:5]
    fb = FeedbackEvaluator("platter", envs)
    pool = FeedbackPool("platter", envs, seed=0, config=fb.evaluator.config, workers=2)
    try:
        t_end = time.monotonic() + 120
        while not pool.ready():
            assert time.monotonic() < t_end and not pool.broken
            time.sleep(0.05)
        s = skill_from_natural("platter", scale=0.2)
        big = skill_from_natural("platter").keyframes
        for i in range(4):
            kfs = list(s.keyframes)
            kfs[i % 3] = kfs[i % 3].replace(half_extents=big[i % 3].half_extents * (1.0 - 0.1 * i))
            s = Skill(s.name, s.task, tuple(kfs))
            if i == 1:
                with pytest.raises(Superseded):
                    pool.evaluate(s, superseded=lambda: True)
            rows = [r.to_dict() for r in pool.evaluate(s)]
            ref = [r.to_dict() for r in fb.evaluator.evaluate(s).results]
            for d in rows + ref:
                d.pop("planning_time_s")
            assert rows == ref
    finally:
        pool.close()
    assert pool.broken and not pool.ready()

    monkeypatch.setenv("CKF_FEEDBACK_WORKERS", "2")
    r = Runner(PROTOCOL, "F11", tmp_path, clock=Clock(), preview="off", order=ORDER)  # thread mode
    to_teaching(r)
    t_end = time.monotonic() + 120
    while not (r.feedback._pools.get("platter") and r.feedback._pools["platter"].ready()):
        assert time.monotonic() < t_end
        time.sleep(0.05)
    create_natural(r, Clock(), 0.3)
    assert r.feedback.wait(60)
    fb_view = r.view()["feedback_result"]
    assert r.feedback.pool_evaluations >= 1 and fb_view["current"]
    sync = Runner(PROTOCOL, "F12", tmp_path, clock=Clock(), preview="sync", order=ORDER)
    to_teaching(sync)
    create_natural(sync, Clock(), 0.3)
    assert {k: sync.view()["feedback_result"][k] for k in ("n_ok", "failing", "worst_keyframe", "reason")} == \
        {k: fb_view[k] for k in ("n_ok", "failing", "worst_keyframe", "reason")}
    pools = list(r.feedback._pools.values())
    r.close()
    sync.close()
    assert all(p.broken for p in pools)  # the workers were stopped with the runner
    monkeypatch.setenv("CKF_FEEDBACK_WORKERS", "many")
    from ckf.feedback_pool import default_workers
    with pytest.raises(ValueError, match="CKF_FEEDBACK_WORKERS"):
        default_workers()
