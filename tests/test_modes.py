"""Teaching modes as objects (study/session/modes): each registered mode's events, editor and
finishing, and the capabilities the view publishes for front ends (no mode names compared)."""

import pytest

from study import runner as R
from study.protocol import MODES
from study.session import modes as M
from study.session.events import EventRejected


def test_the_registry_holds_the_protocols_modes():
    assert tuple(M.REGISTRY) == MODES
    with pytest.raises(KeyError, match="unknown teaching mode 'speech'.*kinesthetic"):
        M.get("speech")


def _teaching_at(r: R.Runner) -> None:
    while r.phase != "practice":
        r.handle(R.Next())
    r.handle(R.Next())  # to the timed teaching


def _next_teaching(r: R.Runner) -> None:
    r.handle(R.Next())
    while r.phase != "teaching":
        r.handle(R.Next())


def _caps(v: dict) -> dict:
    return {k: v[k] for k in ("demonstrates", "edits", "can_demonstrate", "editing", "can_open_editor")}


@pytest.mark.parametrize("order", [("K", "G", "KG")])
def test_each_mode_takes_its_own_events_and_publishes_what_it_allows(tmp_path, order):
    r = R.Runner(None, "P01", tmp_path, preview="off", background_flush=False, order=order)
    assert _caps(r.view()) == M.NO_CAPABILITIES  # the introduction has no condition
    _teaching_at(r)
    # K: demonstrations, no editor; the skill is learned again when teaching ends
    assert r.view()["mode"] == "kinesthetic"
    assert _caps(r.view()) == {"demonstrates": True, "edits": False, "can_demonstrate": True, "editing": False,
                               "can_open_editor": False}
    with pytest.raises(EventRejected, match="kinesthetic teaching has no editor"):
        r.handle(R.GuiCreate())
    with pytest.raises(EventRejected, match="OpenEditor is for"):
        r.handle(R.OpenEditor())
    r.handle(R.KeyframeRecorded([0.4, 0.0, 0.2], [0, 1, 0, 0]))
    r.handle(R.KeyframeRecorded([0.45, 0.0, 0.15], [0, 1, 0, 0]))
    r.handle(R.DemonstrationEnded())
    assert r.view()["demonstrations"] == 1
    _next_teaching(r)
    # G: the editor is open on the empty skill from the start; no demonstrations
    assert _caps(r.view()) == {"demonstrates": False, "edits": True, "can_demonstrate": False, "editing": True,
                               "can_open_editor": False}
    assert r.view()["editor_open"] and r.view()["skill"]["keyframes"] == []
    with pytest.raises(EventRejected, match="GUI teaching has no demonstrations"):
        r.handle(R.DemonstrationStarted())
    r.handle(R.GuiCreate())
    assert len(r.view()["skill"]["keyframes"]) == 1
    _next_teaching(r)
    # K-GUI: demonstrations until the editor opens (asked for, or at the first edit), then edits only
    v = r.view()
    assert _caps(v) == {"demonstrates": True, "edits": True, "can_demonstrate": True, "editing": False,
                        "can_open_editor": True}
    r.handle(R.KeyframeRecorded([0.4, 0.0, 0.2], [0, 1, 0, 0]))
    r.handle(R.DemonstrationEnded())
    r.handle(R.OpenEditor())
    assert _caps(r.view()) == {"demonstrates": True, "edits": True, "can_demonstrate": False, "editing": True,
                               "can_open_editor": False}
    with pytest.raises(EventRejected, match="the K-GUI editor is open: demonstrations are over"):
        r.handle(R.DemonstrationStarted())
    with pytest.raises(EventRejected, match="the editor is already open"):
        r.handle(R.OpenEditor())
    assert r.teaching.pre_edit is not None
    r.handle(R.GuiCreate())
    assert r.skill.provenance.kind == "edited"  # K-GUI's first edit marks the learned skill as edited
    r.handle(R.Next())
    # finishing exported the final skill and, for K-GUI, the learned one as the editor opened on it
    names = sorted(p.name for p in (tmp_path / "P01").glob("*.json"))
    assert any("pre_edit" in n for n in names) and len(names) == 4, names
    r.close()


def test_finishing_opens_a_k_gui_editor_left_closed(tmp_path):
    """A K-GUI condition ended before the editor opened: finishing opens it on the learned skill."""
    r = R.Runner(None, "P01", tmp_path, preview="off", background_flush=False, order=("KG", "K", "G"))
    _teaching_at(r)
    r.handle(R.KeyframeRecorded([0.4, 0.0, 0.2], [0, 1, 0, 0]))
    r.handle(R.DemonstrationEnded())
    t = r.teaching
    r.handle(R.Next())
    assert t.editor_open and t.pre_edit is not None and t.pre_edit.keyframes
    r.close()
