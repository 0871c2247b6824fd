"""The runner's parts on their own: the pure teaching controllers, the timer, the dispatch table."""

import dataclasses
import inspect

import pytest

from ckf.skill import CKeyframe, Provenance, Skill
from study.session import events
from study.session.phases import HANDLERS
from study.session.teaching import editor as E
from study.session.teaching import kinesthetic as K
from study.session.timer import TeachingTimer

DEFAULT = CKeyframe((0.4, 0.0, 0.1), (1, 0, 0, 0), (0.025,) * 3, (0, 1, 0, 0), "open")


def empty_skill():
    return Skill("s", "pour", (), Provenance(kind="created", source="gui", created="2026-01-01T00:00:00"))


def test_every_event_type_has_a_handler():
    types = [c for _, c in inspect.getmembers(events, inspect.isclass)
             if dataclasses.is_dataclass(c) and c.__module__ == events.__name__ and c is not events.Notice]
    assert types and all(t in HANDLERS for t in types)


def test_kinesthetic_is_pure_and_counts_demonstrations():
    s0 = K.Demonstrations()
    out = K.apply(s0, events.KeyframeRecorded([0.4, 0, 0.2], [0, 1, 0, 0]))
    assert s0 == K.Demonstrations()  # unchanged
    assert [r.event for r in out.records] == ["demonstration_started", "keyframe_recorded"]
    assert out.state.current_index == 0
    ended = K.apply(out.state, events.DemonstrationEnded())
    assert ended.ended and len(ended.state.done) == 1 and ended.records[0].fields == {"keyframes": 1}
    s = K.apply(ended.state, events.DemonstrationStarted()).state
    s = K.apply(s, events.DemonstrationDiscarded()).state
    s = K.apply(s, events.DemonstrationStarted()).state
    assert s.current_index == 2 and len(s.done) == 1  # a discarded demonstration's index is not reused
    for bad in (events.DemonstrationEnded(), events.KeyframeRecorded([float("nan"), 0, 0], [1, 0, 0, 0]),
                events.HandToggled(hand="half")):
        with pytest.raises(events.EventRejected):
            K.apply(ended.state, bad)


def test_editor_is_pure_and_undo_walks_back():
    s0 = E.Editor(empty_skill())
    a = E.apply(s0, events.GuiCreate(), default=DEFAULT, kgui=False)
    assert s0.skill.keyframes == () and not s0.can_undo
    b = E.apply(a.state, events.GuiResize([0.1, 0.1, 0.1]), default=DEFAULT, kgui=False)
    c = E.apply(b.state, events.GuiSelect(None), default=DEFAULT, kgui=False)
    assert not c.skill_changed and c.state.undo == b.state.undo
    d = E.apply(c.state, events.GuiUndo(), default=DEFAULT, kgui=False)
    assert d.state.skill == a.state.skill and d.record()["skill"] == a.state.skill.to_dict()
    e = E.apply(d.state, events.GuiUndo(), default=DEFAULT, kgui=False)
    assert e.state.skill.keyframes == () and not e.state.can_undo
    with pytest.raises(events.EventRejected, match="nothing to undo"):
        E.apply(e.state, events.GuiUndo(), default=DEFAULT, kgui=False)
    for bad in (events.GuiMove([0, 0, 0], index=5), events.GuiResize([-1, 0, 0], index=0),
                events.GuiReorder(0, 3), events.GuiRotate(index=0), events.GuiSelect("x")):
        with pytest.raises(events.EventRejected):
            E.apply(b.state, bad, default=DEFAULT, kgui=False)


def test_editor_kgui_first_edit_marks_the_skill_edited():
    s0 = E.Editor(empty_skill())
    a = E.apply(s0, events.GuiCreate(), default=DEFAULT, kgui=True)
    assert a.state.edited and a.state.skill.provenance != s0.skill.provenance
    assert E.apply(a.state, events.GuiUndo(), default=DEFAULT, kgui=True).state.edited is False


def test_timer_from_the_protocol_and_a_jump_past_the_limit():
    t = TeachingTimer(limit_s=300, warning_s=240, tick_s=2)
    t.start(now=10.0)
    recs = t.advance(10.0 + 1000)
    kinds = [r.event for r in recs]
    assert kinds.count("tick") == 150 and kinds.count("warning") == 1 and kinds[-1] == "locked"
    (warn,) = [r for r in recs if r.event == "warning"]
    assert warn.t_mono == 250.0 and warn.remaining_s == 60
    assert recs[-1].t_mono == 310.0 and t.locked and t.elapsed(2000) == 300
    assert t.advance(5000) == []
    t.stop()
    assert not t.locked and not t.warned and t.elapsed_before == 300


def test_timer_pause_excludes_time_and_resume_continues_ticks():
    t = TeachingTimer(600, 540, 1)
    t.start(0.0, elapsed_s=100.5, warned=False)
    assert t.next_tick == 101
    assert len(t.advance(10.0)) == 10  # 101..110
    t.pause(10.0)
    assert t.advance(500.0) == [] and t.elapsed(500.0) == pytest.approx(110.5)
    t.resume(500.0)
    assert [r.elapsed_s for r in t.advance(502.0)] == [111, 112]


def test_the_view_has_exactly_the_typed_keys(tmp_path):
    from study.runner import Next, Runner
    from study.session.view import View

    r = Runner(None, "P01", tmp_path, preview="off", background_flush=False, order=("G", "K", "KG"))
    for _ in range(3):
        assert set(r.view()) == set(View.__annotations__)
        r.handle(Next())
    r.close()


def test_a_face_drag_is_one_resize_with_its_centre():
    s = E.apply(E.Editor(empty_skill()), events.GuiCreate(), default=DEFAULT, kgui=False).state
    out = E.apply(s, events.GuiResize([0.05, 0.025, 0.025], center=[0.425, 0.0, 0.1]), default=DEFAULT, kgui=False)
    kf = out.state.skill.keyframes[0]
    assert out.event == "resized" and list(kf.center) == [0.425, 0.0, 0.1] and list(kf.half_extents)[0] == 0.05
    assert len(out.state.undo) == len(s.undo) + 1  # one drag, one undo step
    back = E.apply(out.state, events.GuiUndo(), default=DEFAULT, kgui=False).state
    assert back.skill == s.skill


def test_a_signal_inside_one_event_stops_right_after_it():
    import os
    import signal

    from study.session.signals import Stopped, critical, stopping_on_signals

    done = []
    with pytest.raises(Stopped) as e:
        with stopping_on_signals():
            with critical():
                os.kill(os.getpid(), signal.SIGTERM)
                done.append("the whole event")  # not cut short
    assert done == ["the whole event"] and e.value.name == "SIGTERM"
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # restored


def test_a_choice_among_conditions_carries_their_names(tmp_path):
    from study.runner import Next, Runner, SurveyAnswer
    from study.terminal import describe

    r = Runner(None, "P01", tmp_path, preview="off", background_flush=False, order=("G", "K", "KG"))
    while r.phase != "final_survey":
        if r.phase == "survey":
            r.handle(SurveyAnswer("difficulty", 3))
        r.handle(Next())
    (q,) = [q for q in r.view()["questions"] if q["kind"] == "choice"]
    assert q["choice_labels"] == {"K": "Kinesthetic", "G": "GUI", "KG": "K-GUI"}
    assert "K = Kinesthetic" in describe(r.view())
    r.close()


def test_an_earlier_stop_handler_is_kept_and_called():
    import os
    import signal

    from study.session.signals import critical, signal_name, stopping_on_signals

    class TheirStop(KeyboardInterrupt):
        def __init__(self, signum):
            super().__init__(signum)
            self.signum = signum

    def theirs(signum, frame):
        raise TheirStop(signum)

    old = signal.signal(signal.SIGHUP, theirs)
    try:
        with pytest.raises(TheirStop) as e:
            with stopping_on_signals(), critical():
                os.kill(os.getpid(), signal.SIGHUP)
        assert signal_name(e.value) == "SIGHUP" and signal.getsignal(signal.SIGHUP) is theirs
    finally:
        signal.signal(signal.SIGHUP, old)
