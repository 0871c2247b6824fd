"""Editing a c-keyframe's orientations in the GUI (issue 27): the runner's events, their log
records, undo, and what the replay and the Foxglove export draw."""

from pathlib import Path

import pytest

from study.log import read_session
from study.runner import (EventRejected, GuiAddOrientation, GuiCreate, GuiRemoveOrientation, GuiRotate,
                          GuiSelect, GuiSelectOrientation, GuiUndo, Next, Runner)

PROTOCOL = Path(__file__).resolve().parent.parent / "protocols" / "two-mode.toml"
TURNED = [0.0, 0.7071067811865476, 0.7071067811865476, 0.0]  # DOWN turned 90 degrees about the vertical


class Clock:
    t = 100.0

    def __call__(self):
        return self.t


@pytest.fixture
def editing(tmp_path):
    r = Runner(str(PROTOCOL), "P01", tmp_path, clock=Clock(), preview="off", order=["G", "K"])
    r.handle(Next())
    r.handle(Next())
    assert r.phase == "teaching" and r.mode() == "gui"
    r.handle(GuiCreate(center=[0.5, 0.0, 0.1]))
    yield r
    r.close()


def kf(r, i=0):
    return r.view()["skill"]["keyframes"][i]


def test_add_turn_select_remove_and_undo(editing):
    r = editing
    first = list(kf(r)["orientation"])
    r.handle(GuiAddOrientation())  # a copy of the selected one, selected for the rings
    assert kf(r)["orientations"] == [first, first] and r.view()["selected_orientation"] == 1
    r.handle(GuiRotate(orientation=TURNED))  # the selected orientation
    assert kf(r)["orientations"][1] == TURNED and kf(r)["orientation"] == first
    r.handle(GuiSelectOrientation(0))
    assert r.view()["selected_orientation"] == 0
    r.handle(GuiRemoveOrientation())  # the selected one: the turned one stays, first now
    assert "orientations" not in kf(r) and kf(r)["orientation"] == TURNED
    with pytest.raises(EventRejected, match="at least one"):
        r.handle(GuiRemoveOrientation())
    with pytest.raises(EventRejected, match="no orientation 3"):
        r.handle(GuiSelectOrientation(3))
    r.handle(GuiUndo())  # the removal undone
    assert kf(r)["orientations"] == [first, TURNED]
    r.handle(GuiUndo())
    r.handle(GuiUndo())  # the turn, then the addition undone
    assert "orientations" not in kf(r) and kf(r)["orientation"] == first
    r.handle(GuiSelect(0))
    assert r.view()["selected_orientation"] == 0


def test_the_log_says_which_orientation(editing):
    r = editing
    r.handle(GuiAddOrientation(orientation=TURNED))
    r.handle(GuiRotate(orientation=[1.0, 0.0, 0.0, 0.0], orientation_index=0))
    r.handle(GuiRemoveOrientation(orientation_index=1))
    r.handle(GuiRotate(rotation=[1.0, 0.0, 0.0, 0.0]))
    r.close()
    session = read_session(Path(r.root) / "P01")
    gui = [m for ch, m in session.messages if ch == "/teach/gui"]
    events = [(m["event"], m.get("index"), m.get("orientation_index")) for m in gui]
    assert events[-4:] == [("orientation_added", 0, 1), ("rotated", 0, 0), ("orientation_removed", 0, 1),
                           ("rotated", 0, None)]  # one orientation left: logged as before
    assert len(gui[-4]["keyframe"]["orientations"]) == 2
    skills = [m["skill"] for ch, m in session.messages if ch == "/skill"]
    assert skills[-3]["version"] == 2 and skills[-1]["version"] == 1


def test_replay_and_export_draw_every_orientation():
    from study.export.timeline import _boxes
    from study.replay.teaching import Keyframe

    d = {"center": [0.5, 0, 0.1], "rotation": [1, 0, 0, 0], "half_extents": [0.02] * 3, "orientation": [0, 1, 0, 0],
         "orientations": [[0, 1, 0, 0], TURNED], "hand": "open"}
    assert len(_boxes({"keyframes": [d]})[0].all_orientations) == 2 and len(Keyframe.parse(d).orientations) == 2
    one = dict(d)
    del one["orientations"]
    assert len(_boxes({"keyframes": [one]})[0].all_orientations) == 1 and len(Keyframe.parse(one).orientations) == 1
