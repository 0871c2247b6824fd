"""The teaching plugins on the sim side, driven by Studio messages directly (no browser).

Every test runs the plugins on the real session runner (`study.runner.Runner`) through
`RunnerSession`, and checks the runner's MCAP log read back with `study.log.read_session`.
Most use a one-condition protocol whose teaching task is the practice task, so the scene
stays the same from practice to teaching.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
import pytest

pytest.importorskip("mujoco.studio")

from mujoco.studio import launch_thread, messages, viewer_handle  # noqa: E402

from study.log import read_session  # noqa: E402
from study.protocol import load_protocol  # noqa: E402
from study.runner import Next, Runner  # noqa: E402
from study.teach import app, scene  # noqa: E402
from study.teach.bridge import TeachContext  # noqa: E402
from study.teach.messages import TeachActionEvent, TeachSnapshot  # noqa: E402
from study.teach.runner_session import RunnerSession  # noqa: E402

MODES = {"K": "kinesthetic", "G": "gui", "KG": "kgui"}


def one_condition_protocol(folder, condition: str):
    """A protocol with one condition; its teaching task is the practice task (one scene)."""
    path = folder / f"one_{condition}.toml"
    path.write_text(f"""
[study]
name = "one_{condition}"
title = "one condition"

[introduction]
text = "Welcome."

[[conditions]]
id = "{condition}"
name = "{MODES[condition]}"
mode = "{MODES[condition]}"
instructions = "Teach it."

[tasks]
order = ["practice"]

[practice]
task = "practice"
description = "Place the cup on the edge of the table."

[practice.instructions]
{MODES[condition]} = "Practise it."

[timing]
teaching_limit_s = 600
warning_s = 540
tick_s = 1

[surveys]
after_condition = ["difficulty"]
final = ["comments"]
""")
    return load_protocol(path)


def runner_at(tmp_path, condition: str, phase: str = "teaching", participant: str = "T01", **kw) -> Runner:
    """A runner for one condition, brought to `phase` ("practice" or "teaching") with Next."""
    r = Runner(one_condition_protocol(tmp_path, condition), participant, root=tmp_path / "sessions",
               background_flush=False, **kw)
    while r.phase != phase:
        r.handle(Next())
    assert r.step.condition == condition and r.step.task == "practice"
    return r


class Rig:
    """The sim plugins on a ViewerHandle with thread endpoints, on the real runner."""

    def __init__(self, tmp_path, condition=None, *, runner: Runner | None = None, phase="teaching"):
        self.runner = runner if runner is not None else runner_at(tmp_path, condition, phase)
        self.session = RunnerSession(self.runner)
        self.ctx = TeachContext(self.session)
        self.viewer_ep, sim_ep = launch_thread.make_thread_endpoints()
        self.sims = app.sim_plugins(self.ctx)
        self.handle = viewer_handle.ViewerHandle(sim_ep, sim_plugins=self.sims)
        self.handle.dispatch(messages.LoadModelEvent(path=""))
        self.sync()

    @property
    def tm(self) -> scene.TeachModel:
        return self.ctx.tm

    @property
    def keyframes(self):
        """The runner's c-keyframes (ckf.skill.CKeyframe)."""
        return list(self.runner.skill.keyframes)

    def act(self, action, index=-1, values=(), text="", syncs=1):
        self.viewer_ep.send_to_sim(TeachActionEvent(action, index, tuple(values), text))
        self.sync(syncs)

    def sync(self, n=1):
        for _ in range(n):
            self.handle.sync()

    def drag_mocap(self, mocap_id, pos, quat=None):
        """What the viewer sends while a mocap body is dragged: a StateEvent with mocap poses."""
        d = mujoco.MjData(self.handle.model)
        d.mocap_pos[:] = self.handle.data.mocap_pos
        d.mocap_quat[:] = self.handle.data.mocap_quat
        d.mocap_pos[mocap_id] = pos
        if quat is not None:
            d.mocap_quat[mocap_id] = quat
        sig = int(mujoco.mjtState.mjSTATE_MOCAP_POS) | int(mujoco.mjtState.mjSTATE_MOCAP_QUAT)
        self.viewer_ep.send_to_sim(messages.StateEvent.from_data(self.handle.model, d, sig))
        self.sync()

    def snapshots(self):
        return [s for s in self.viewer_ep.get_sim_snapshots() if isinstance(s, TeachSnapshot)]

    def close(self):
        """Close the viewer handle and the runner; the log as [(channel, message)]."""
        self.handle.close()
        self.session.close()
        return read_session(self.runner.folder).messages


def test_kinesthetic_drag_record_hand_end(tmp_path):
    rig = Rig(tmp_path, "K")
    tm, d = rig.tm, rig.handle.data
    wrist = tm.model.body(scene.WRIST_BODY).id
    start = d.xpos[wrist].copy()
    rig.act("new_demo")
    for i in range(1, 16):  # drag the handle 12 cm along +y, as the mouse would
        rig.drag_mocap(tm.handle_mocap, start + [0, 0.008 * i, 0])
    rig.sync(20)
    moved = d.xpos[wrist] - start
    assert moved[1] > 0.08, moved
    tool, tool_quat = tm.tool_pose(d)
    rig.act("record_keyframe")
    st = rig.session.state()  # the marker comes from the runner's view
    assert st["demonstrations"] == [1] and st["demo_open"]
    assert len(st["recorded"]) == 1 and st["recorded"][0]["current"]
    assert np.allclose(st["recorded"][0]["position"], tool, atol=1e-9)
    rig.act("toggle_hand", syncs=5)
    assert d.qpos[tm.finger_qpos_adr].mean() > 0.8  # fingers closing
    rig.act("record_keyframe")
    rig.act("end_demo")
    st = rig.session.state()
    assert st["demonstrations"] == [2] and not st["demo_open"] and st["hand"] == "closed"
    assert [k["hand"] for k in st["recorded"]] == ["open", "closed"]
    assert not any(k["current"] for k in st["recorded"])
    assert rig.runner.view()["demonstrations"] == 1
    log = rig.close()
    kin = [m for t, m in log if t == "/teach/kinesthetic"]
    events = [m["event"] for m in kin]
    assert events == ["demonstration_started", "keyframe_recorded", "hand", "keyframe_recorded",
                      "demonstration_ended"]
    rec = kin[1]
    assert np.allclose(rec["keyframe"]["position"], tool, atol=0.01)
    assert np.allclose(np.abs(np.dot(rec["keyframe"]["orientation"], tool_quat)), 1.0, atol=1e-6)
    assert rec["keyframe"]["position"] == st["recorded"][0]["position"]  # markers = log
    assert rec["keyframe"]["hand"] == "open" and kin[3]["keyframe"]["hand"] == "closed"
    assert len(rec["qpos"]) == 6 and rec["condition"] == "K" and rec["demonstration"] == 0
    assert rec["phase"] == "teaching"
    assert any(t == "/robot/state" for t, _ in log)


def test_gui_create_move_resize_rotate_reorder_delete_hand(tmp_path):
    rig = Rig(tmp_path, "G")
    rig.act("gui_create")
    rig.act("gui_create")
    st = rig.session.state()
    assert len(st["keyframes"]) == 2 and st["selected"] == 1
    rig.act("gui_select", 0)
    assert rig.session.state()["selected"] == 0
    rig.act("gui_set", 0, ("size", 12.0, 8.0, 4.0))
    assert np.allclose(rig.keyframes[0].half_extents, [0.06, 0.04, 0.02])
    rig.act("gui_set", 0, ("center", 0.4, -0.2, 0.1))
    assert np.allclose(rig.keyframes[0].center, [0.4, -0.2, 0.1])
    rig.sync()
    # the slot follows the runner's c-keyframe
    assert np.allclose(rig.handle.data.mocap_pos[rig.tm.slot_mocap[0]], [0.4, -0.2, 0.1])
    # a drag of the selected box: several StateEvents, then a pause -> one "moved" edit
    for i in range(1, 6):
        rig.drag_mocap(rig.tm.slot_mocap[0], [0.4 + 0.01 * i, -0.2, 0.1])
    assert np.allclose(rig.keyframes[0].center, [0.4, -0.2, 0.1])  # still dragging
    time.sleep(0.4)
    rig.sync(2)
    assert np.allclose(rig.keyframes[0].center, [0.45, -0.2, 0.1], atol=1e-6)
    # rotate by drag: 90 degrees about z, the hand orientation turns with the box
    before = rig.keyframes[0].orientation
    q = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    rig.drag_mocap(rig.tm.slot_mocap[0], [0.45, -0.2, 0.1], q)
    time.sleep(0.4)
    rig.sync(2)
    k = rig.keyframes[0]
    assert np.allclose(k.rotation, q, atol=1e-6)
    assert not np.allclose(k.orientation, [0, 1, 0, 0], atol=1e-3)
    assert not np.allclose(np.abs(np.dot(k.orientation, before)), 1.0, atol=1e-3)
    rig.act("gui_hand", 0)
    assert rig.keyframes[0].hand == "closed"
    rig.act("gui_down", 0)
    assert rig.keyframes[1].hand == "closed" and rig.session.state()["selected"] == 1
    rig.act("gui_delete", 0)
    assert len(rig.keyframes) == 1
    rig.sync()
    snaps = rig.snapshots()
    assert snaps and len(snaps[-1].state["keyframes"]) == 1
    log = rig.close()
    gui = [m["event"] for t, m in log if t == "/teach/gui"]
    assert gui == ["created", "created", "selected", "resized", "moved", "moved", "rotated", "hand_toggled",
                   "reordered", "deleted"]
    resized = next(m for t, m in log if t == "/teach/gui" and m["event"] == "resized")
    assert np.allclose(resized["keyframe"]["half_extents"], [0.06, 0.04, 0.02])
    moved = [m for t, m in log if t == "/teach/gui" and m["event"] == "moved"]
    assert np.allclose(moved[-1]["keyframe"]["center"], [0.45, -0.2, 0.1], atol=1e-6)
    rotated = next(m for t, m in log if t == "/teach/gui" and m["event"] == "rotated")
    assert np.allclose(rotated["keyframe"]["rotation"], q, atol=1e-6)
    edits = [m for t, m in log if t == "/skill" and m["reason"] == "edit"]
    assert len(edits) == len(gui) - 1  # every edit but the selection
    assert len(edits[-1]["skill"]["keyframes"]) == 1


def test_preview_plans_and_animates(tmp_path):
    rig = Rig(tmp_path, "G")
    started = []
    rig.runner.subscribe(lambda n: started.append(n) if n.kind == "preview_started" else None)
    rig.act("gui_create")
    rig.act("gui_set", 0, ("center", 0.4, 0.0, 0.2))
    rig.act("gui_create")
    rig.act("gui_set", 1, ("center", 3.0, 0.0, 0.2))  # out of reach
    rig.act("preview")
    assert started  # the runner took the request
    assert rig.session.state()["preview"]["status"] in ("planning", "done")
    rig.session.wait_preview(60)
    home = rig.handle.data.qpos[rig.tm.arm_qpos_adr].copy()
    rig.sync(30)
    pv = rig.session.state()["preview"]
    assert pv["status"] == "done" and pv["success"] is False
    failed = [o for o in pv["keyframes"] if not o["success"]]
    assert failed[0]["index"] == 1 and failed[0]["reason"]
    assert rig.ctx.playback is not None  # the arm is animating through the plan
    assert not np.allclose(rig.handle.data.qpos[rig.tm.arm_qpos_adr], home)
    log = rig.close()
    pre = [m for t, m in log if t == "/preview"]
    assert [m["event"] for m in pre] == ["request", "result"]
    assert pre[0]["skill_hash"] == pre[1]["skill_hash"]
    assert pre[1]["plan"]["keyframes"][1]["success"] is False
    assert pre[1]["plan"]["keyframes"][1]["reason"] == failed[0]["reason"]


def test_kgui_learns_then_opens_editor(tmp_path):
    rig = Rig(tmp_path, "KG")
    tm = rig.tm
    for demo in range(2):
        rig.act("new_demo")
        for target in ([0.0, 0.0, 0.0], [0.0, 0.08, -0.05]):
            wrist = rig.handle.data.xpos[tm.model.body(scene.WRIST_BODY).id].copy()
            rig.drag_mocap(tm.handle_mocap, wrist + target)
            rig.sync(30)
            rig.act("record_keyframe")
        rig.act("end_demo")
    st = rig.session.state()
    assert st["mode"] == "kinesthetic" and st["kgui"] and st["demonstrations"] == [2, 2]
    assert len(st["recorded"]) == 4 and [k["demo"] for k in st["recorded"]] == [0, 0, 1, 1]
    assert len(rig.keyframes) >= 1
    learned = [k.to_dict() for k in rig.keyframes]
    rig.act("open_in_editor")
    st = rig.session.state()
    assert st["mode"] == "gui" and len(st["keyframes"]) >= 1
    assert rig.runner.view()["editor_open"]
    log = rig.close()
    reasons = [m["reason"] for t, m in log if t == "/skill"]
    assert "learned" in reasons and "pre_edit" in reasons
    pre_edit = next(m for t, m in log if t == "/skill" and m["reason"] == "pre_edit")
    assert pre_edit["skill"]["keyframes"] == learned == st["keyframes"]


def test_experimenter_and_survey(tmp_path):
    rig = Rig(tmp_path, "G")
    rig.act("note", text="participant asks about the arrows")
    rig.act("pause")
    assert rig.session.state()["paused"]
    rig.act("gui_create")
    st = rig.session.state()
    assert st["keyframes"] == []  # paused: no teaching
    assert "paused" in st["preview"]["message"]
    rig.act("resume")
    assert not rig.session.state()["paused"]
    rig.act("next")
    st = rig.session.state()
    assert st["phase"] == "survey" and st["survey"] and st["mode"] == ""
    q = st["survey"][0]
    rig.act("survey_answer", values=(q["id"], 3))
    assert rig.session.state()["survey"] == []
    log = rig.close()
    ex = [(m["event"], m["text"]) for t, m in log if t == "/experimenter"]
    assert ex == [("next", "introduction"), ("next", "practice"), ("note", "participant asks about the arrows"),
                  ("pause", ""), ("resume", ""), ("next", "teaching")]
    assert [m["event"] for t, m in log if t == "/timer" and m["event"] in ("paused", "resumed")] == \
        ["paused", "resumed"]
    assert not any(t == "/teach/gui" for t, _ in log)
    sv = [m for t, m in log if t == "/survey"]
    assert sv[0]["answer"] == 3 and sv[0]["instrument"] == "difficulty" and sv[0]["question_id"] == q["id"]
    assert sv[0]["condition"] == "G"
    assert any(t == "/phase" and m["event"] == "exit" and m["phase"] == "teaching" for t, m in log)


def test_lock_at_ten_minutes(tmp_path):
    now = [0.0]
    runner = runner_at(tmp_path, "G", participant="T02", clock=lambda: now[0], preview="off")
    session = RunnerSession(runner)
    assert session.gui_created() == 0  # teaching is open
    now[0] = 9 * 60 + 1
    session.tick()
    st = session.state()
    assert st["warning"] and not st["locked"] and st["phase"] == "teaching" and st["mode"] == "gui"
    assert 58.0 <= st["remaining_s"] <= 60.0
    now[0] = 10 * 60 + 1
    session.tick()
    st = session.state()
    assert not st["locked"] and st["mode"] == "" and st["phase"] == "survey"  # the lock ends with its teaching phase (C1)
    assert session.gui_created() == -1
    assert st["survey"] and st["survey"][0]["id"] == "difficulty"
    session.close()
    log = read_session(runner.folder)
    timer = [m["event"] for m in log.channel("/timer")]
    assert "warning" in timer and "locked" in timer
    assert timer.index("warning") < timer.index("locked")
    (exit_,) = log.where("/phase", event="exit", phase="teaching")
    assert exit_["locked"] is True and exit_["teaching_time_s"] == pytest.approx(600.0)
    assert [m["event"] for m in log.channel("/teach/gui")] == ["created"]  # nothing after the lock
    final = log.where("/skill", reason="final")
    assert final and len(final[-1]["skill"]["keyframes"]) == 1


def test_runner_backed_kinesthetic_practice(tmp_path):
    """The kinesthetic practice of the real protocol (kurenkov2015, order K, G, KG)."""
    runner = Runner(None, "P91", root=tmp_path, order=["K", "G", "KG"], background_flush=False)
    rig = Rig(tmp_path, runner=runner)
    rig.act("next")  # introduction -> practice (kinesthetic)
    st = rig.session.state()
    assert st["phase"] == "practice" and st["mode"] == "kinesthetic" and not st["timed"]
    tm = rig.tm
    rig.act("new_demo")
    wrist = rig.handle.data.xpos[tm.model.body(scene.WRIST_BODY).id].copy()
    for i in range(1, 8):
        rig.drag_mocap(tm.handle_mocap, wrist + [0, 0.01 * i, 0])
    rig.sync(10)
    rig.act("record_keyframe")
    rig.act("toggle_hand")
    rig.act("end_demo")
    st = rig.session.state()
    assert st["demonstrations"] == [1] and len(st["recorded"]) == 1
    rig.act("gui_create")  # rejected in kinesthetic mode: a message, no crash
    assert "message" in (rig.session.state()["preview"] or {})
    log = rig.close()
    kin = [m for ch, m in log if ch == "/teach/kinesthetic"]
    assert [m["event"] for m in kin] == ["demonstration_started", "keyframe_recorded", "hand",
                                         "demonstration_ended"]
    assert kin[1]["phase"] == "practice" and kin[1]["keyframe"]["position"] == st["recorded"][0]["position"]
    assert not any(ch == "/teach/gui" for ch, _ in log)
    assert any(ch == "/robot/state" for ch, _ in log)


def test_runner_backed_gui_preview(tmp_path):
    runner = Runner(None, "P91", root=tmp_path, order=["G", "K", "KG"], background_flush=False)
    rig = Rig(tmp_path, runner=runner)
    rig.act("next")
    assert rig.session.state()["mode"] == "gui"
    rig.act("gui_create")
    rig.act("gui_set", 0, ("size", 10.0, 10.0, 6.0))
    rig.act("preview")
    rig.session.wait_preview(60)
    rig.sync(5)
    pv = rig.session.state()["preview"]
    assert pv["status"] == "done", pv
    assert rig.ctx.playback is not None
    log = rig.close()
    gui = [m for ch, m in log if ch == "/teach/gui"]
    assert [m["event"] for m in gui] == ["created", "resized"]
    assert np.allclose(gui[1]["keyframe"]["half_extents"], [0.05, 0.05, 0.03])
    assert [m["event"] for ch, m in log if ch == "/preview"] == ["request", "result"]


def test_panels_build_in_every_state(tmp_path):
    """Each panel's Dear ImGui code runs (balanced Begin/End, valid calls) for typical states.

    In a fresh interpreter: a Dear ImGui context made in a process where a Studio viewer already
    ran (the browser test) crashes, and Dear ImGui writes imgui.ini into the working folder."""
    import os
    import subprocess
    import sys

    code = ("import runpy, sys; sys.path.insert(0, sys.argv[2]); "
            "runpy.run_path(sys.argv[1])['_build_every_panel_state']()")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    r = subprocess.run([sys.executable, "-c", code, os.path.abspath(__file__), root], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    assert "panels built: 40" in r.stdout


def _build_every_panel_state():
    from mujoco.studio.dear_imgui import dear_imgui as imgui

    from study.teach import experimenter_panel, gui_editor, kgui, kinesthetic, survey_panel

    kf = {"center": [0.4, 0, 0.1], "rotation": [1, 0, 0, 0], "half_extents": [0.05, 0.05, 0.05],
          "orientation": [0, 1, 0, 0], "hand": "open"}
    base = {"participant": "P01", "condition": "KG", "task": "practice", "position": 1, "phase": "teaching",
            "elapsed_s": 545.0, "remaining_s": 55.0, "warning": True, "locked": False, "paused": False,
            "demonstrations": [2, 3], "demo_open": True, "hand": "open",
            "recorded": [{"position": [0.4, 0, 0.1], "orientation": [0, 1, 0, 0], "hand": "open", "demo": 0,
                          "current": False},
                         {"position": [0.5, 0, 0.1], "orientation": [0, 1, 0, 0], "hand": "closed", "demo": 1,
                          "current": True}],
            "keyframes": [kf, kf], "selected": 1, "notes": 1, "instructions": "Place the cup.", "survey": []}
    states = [
        {**base, "mode": "kinesthetic"},
        {**base, "mode": "gui", "preview": {"status": "done", "success": False,
                                            "keyframes": [{"index": 0, "success": True},
                                                          {"index": 1, "success": False, "reason": "unreachable"}]}},
        {**base, "mode": "gui", "preview": {"status": "planning"}},
        {**base, "mode": "", "phase": "survey", "survey": [
            {"id": "difficulty", "text": "How difficult?", "kind": "likert", "low": 1, "high": 7, "step": 1,
             "labels": ["easy", "hard"]}]},
        {**base, "mode": "", "phase": "final_survey", "survey": [
            {"id": "preference", "text": "Which?", "kind": "choice", "choices": ["K", "G", "KG"]}]},
        {**base, "mode": "", "phase": "final_survey", "survey": [{"id": "comments", "text": "Say", "kind": "text"}]},
        {**base, "mode": "", "phase": "teaching", "locked": True},
        {},
    ]
    panels = [experimenter_panel.ExperimenterPanel(), kinesthetic.KinestheticPanel(), kgui.KguiPanel(),
              gui_editor.GuiEditorPanel(), survey_panel.SurveyPanel()]
    ctx = imgui.CreateContext()
    try:
        io = imgui.GetIO()
        io.DisplaySize = imgui.Vec2(1200, 768)
        io.BackendFlags = int(io.BackendFlags) | int(imgui.BackendFlags.RendererHasTextures)
        built = 0
        for st in states:
            for p in panels:
                p.st = st
            imgui.NewFrame()
            for p in panels:
                p.on_build_gui(messages.BuildGuiEvent())
                built += 1
            imgui.Render()
    finally:
        imgui.DestroyContext(ctx)
    print(f"panels built: {built}")
