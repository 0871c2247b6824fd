"""End to end in a real headless browser: Debian's chromium, driven by Playwright.

Opens the teaching GUI of a real runner session (K-GUI first, in its practice phase), moves the
arm by dragging the wrist handle, records a kinesthetic keyframe, opens the learned skill in the
GUI editor, creates a c-keyframe, types a size, clicks Preview; then the experimenter's Next
(practice -> teaching: a new task, so a new model, which the page's client loads in place),
checks the panel shows the new task and the remaining time and still takes clicks, moves the
runner's clock (real time plus a skew the test sets) to the 9-minute warning and past the
10-minute lock, and answers the difficulty question by clicking its Likert button. Checks those
events in the MCAP log (phases, the locked teaching exit, the survey answer). One browser session
for all of it (chromium's start-up is paid once). Screenshots go to pytest's tmp_path.

Widgets are clicked where the panels drew them (`study.teach.ui.RECTS`), and the handle's pixel
is found with Studio's own picking in the viewer (`ux.Pick`), not guessed.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not os.path.exists(CHROMIUM),
                       reason=f"Debian's chromium is not installed at {CHROMIUM} (apt-get install -y chromium)"),
]


def wait_for(cond, timeout, what, page=None):
    t0 = time.monotonic()
    t_end = t0 + timeout
    while time.monotonic() < t_end:
        v = cond()
        if v:
            if time.monotonic() - t0 > 1.0:
                print(f"  waited {time.monotonic() - t0:.1f} s for {what}")
            return v
        if page is not None:
            page.wait_for_timeout(100)
        else:
            time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def center(rect):
    x0, y0, x1, y1 = rect
    return (x0 + x1) / 2, (y0 + y1) / 2


def project(viewer, point, w=1200.0, h=768.0):
    """Screen pixel of a world point through the viewer's camera (one mjv_updateScene)."""
    import mujoco

    scn = mujoco.MjvScene(viewer.model, maxgeom=2000)
    mujoco.mjv_updateScene(viewer.model, viewer.data, viewer.vis_options, mujoco.MjvPerturb(), viewer.camera,
                           int(mujoco.mjtCatBit.mjCAT_ALL), scn)
    cam = scn.camera[0]
    fwd, up = np.array(cam.forward), np.array(cam.up)
    right = np.cross(fwd, up)
    v = np.asarray(point) - np.array(cam.pos)
    z = v @ fwd
    xn, yn = (v @ right) * cam.frustum_near / z, (v @ up) * cam.frustum_near / z
    half_h = (cam.frustum_top - cam.frustum_bottom) / 2
    sx = (xn - cam.frustum_center) / (half_h * w / h)
    sy = (yn - (cam.frustum_top + cam.frustum_bottom) / 2) / half_h
    return (sx + 1) / 2 * w, (1 - sy) / 2 * h


def find_pixel(viewer, body_id, ux, w=1200.0, h=768.0):
    """Where `body_id` is on screen: projected, then confirmed with the viewer's own picking."""
    px, py = project(viewer, viewer.data.xpos[body_id] + viewer.data.xmat[body_id].reshape(3, 3)
                     @ viewer.model.geom_pos[viewer.model.body_geomadr[body_id]])
    hits = [(x, y) for y in range(int(py) - 30, int(py) + 31, 6) for x in range(int(px) - 30, int(px) + 31, 6)
            if ux.Pick(viewer.model, viewer.data, viewer.camera, x / w, y / h, w / h,
                       viewer.vis_options).body == body_id]
    assert hits, f"the handle is not under its projected pixel {px:.0f}, {py:.0f}"
    return tuple(np.mean(hits, axis=0))


def _answered(session, page, qid, timeout=2.0):
    try:
        return wait_for(lambda: qid not in [q["id"] for q in session.state()["survey"]], timeout,
                        "the survey answer", page)
    except AssertionError:
        return False


def test_browser_teaching_end_to_end(tmp_path, monkeypatch):
    from mujoco.studio import ux
    from playwright.sync_api import sync_playwright

    from study.log import read_session
    from study.runner import Runner
    from study.teach import app, scene, ui
    from study.teach.bridge import TeachContext
    from study.teach.experimenter_panel import ExperimenterPanel
    from study.teach.gui_editor import GuiEditorPanel
    from study.teach.runner_session import RunnerSession
    from study.teach.scene_plugin import TeachScene

    t_start = time.monotonic()
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    skew = [0.0]  # the runner's clock runs with the real one; the test moves it on past the time limit
    runner = Runner(None, "P99", root=tmp_path / "sessions", order=["KG", "G", "K"],
                    clock=lambda: time.monotonic() + skew[0])
    session = RunnerSession(runner)
    ctx = TeachContext(session)
    stop = threading.Event()
    shots = []

    def shot(page, name):
        path = tmp_path / f"{len(shots) + 1:02d}_{name}.png"
        page.screenshot(path=str(path))
        shots.append(path)

    with app.settings_ini(tmp_path / "studio.ini") as ini:
        handle = app.launch(ctx, port=0)
        port = app.viewer_port(handle)
        loop = threading.Thread(target=lambda: [handle.sync() for _ in iter(lambda: stop.is_set(), True)],
                                daemon=True)
        loop.start()
        viewer = next(p for p in handle.teach_plugins if isinstance(p, GuiEditorPanel)).viewer
        panel = next(p for p in handle.teach_plugins if isinstance(p, ExperimenterPanel))
        teach_scene = next(p for p in handle.teach_plugins if isinstance(p, TeachScene))
        try:
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
                try:
                    page = browser.new_page(viewport={"width": 1200, "height": 800}, device_scale_factor=0.25)
                    with page.expect_console_message(lambda m: "First remote draw frame applied" in m.text,
                                                     timeout=30000):
                        page.goto(f"http://127.0.0.1:{port}/")
                    print(f"{time.monotonic() - t_start:.1f}s page ready")
                    page.mouse.move(600, 400)  # the first input makes this page the controller
                    page.wait_for_timeout(2500)

                    def click(wid, timeout=10.0):
                        rect = wait_for(lambda: ui.RECTS.get(wid), timeout, f"widget {wid}", page)
                        page.mouse.move(*center(rect))
                        page.mouse.click(*center(rect))

                    click("next")  # introduction -> practice, condition K-GUI (kinesthetic first)
                    wait_for(lambda: session.state()["mode"] == "kinesthetic", 10, "kinesthetic mode", page)
                    click("new_demo")
                    wait_for(lambda: session.state()["demo_open"], 10, "an open demonstration", page)
                    shot(page, "kinesthetic")

                    # move the arm: select the wrist handle (double-click), then Ctrl + right-drag up
                    tm = ctx.tm
                    wrist = tm.model.body(scene.WRIST_BODY).id
                    start = handle.data.xpos[wrist].copy()
                    x, y = find_pixel(viewer, tm.handle_body, ux)
                    page.mouse.move(x, y)
                    page.wait_for_timeout(500)
                    print(f"{time.monotonic() - t_start:.1f}s handle pixel", x, y, "viewer mouse", ui.MOUSE)
                    for _ in range(6):  # two clicks in separate frames: a double-click for Studio
                        page.mouse.move(x, y)
                        page.mouse.click(x, y)
                        page.wait_for_timeout(120)
                        page.mouse.click(x, y)
                        page.wait_for_timeout(400)
                        if int(viewer.perturb.select) == tm.handle_body:
                            break
                    assert int(viewer.perturb.select) == tm.handle_body, "the handle was not selected"
                    page.keyboard.down("Control")
                    page.mouse.down(button="right")
                    for i in range(1, 13):
                        page.mouse.move(x, y - 8 * i)
                        page.wait_for_timeout(120)
                    page.wait_for_timeout(1200)
                    page.mouse.up(button="right")
                    page.keyboard.up("Control")
                    moved = wait_for(lambda: np.linalg.norm(handle.data.xpos[wrist] - start) > 0.02 and
                                     np.linalg.norm(handle.data.xpos[wrist] - start), 10, "the arm to move", page)
                    print(f"{time.monotonic() - t_start:.1f}s arm moved {moved:.3f} m")
                    click("record_keyframe")
                    wait_for(lambda: session.state()["recorded"], 10, "a recorded keyframe", page)
                    click("end_demo")
                    wait_for(lambda: not session.state()["demo_open"], 10, "the demonstration to end", page)
                    shot(page, "keyframe_recorded")

                    click("open_in_editor")
                    wait_for(lambda: session.state()["mode"] == "gui", 10, "the GUI editor", page)
                    n0 = len(session.state()["keyframes"])
                    click("gui_create")
                    wait_for(lambda: len(session.state()["keyframes"]) == n0 + 1, 10, "a new c-keyframe", page)
                    page.wait_for_timeout(500)
                    ui.RECTS.pop("size_0", None)
                    click("size_0")  # size along x, cm
                    page.wait_for_timeout(400)
                    page.keyboard.press("Control+a")
                    page.keyboard.type("12")
                    page.keyboard.press("Enter")
                    wait_for(lambda: abs(session.state()["keyframes"][-1]["half_extents"][0] - 0.06) < 1e-6, 10,
                             "the typed size", page)
                    shot(page, "gui_editor")
                    print(f"{time.monotonic() - t_start:.1f}s size typed")
                    click("preview")
                    wait_for(lambda: (session.state()["preview"] or {}).get("status") in ("done", "error"), 40,
                             "the preview result", page)
                    page.wait_for_timeout(1500)  # the arm animates through the plan
                    shot(page, "preview")
                    print(f"{time.monotonic() - t_start:.1f}s preview done")

                    # the experimenter's Next: practice -> teaching, a new task, so a new model, which the
                    # page's client loads in place; it must show the new task in the panel and take input again
                    assert session.state()["task"] == "practice"
                    practice_geoms = viewer.model.geom_pos.copy()
                    with page.expect_console_message(lambda m: "Model loaded and scene initialized" in m.text,
                                                     timeout=30000):
                        click("next")
                    task = wait_for(lambda: session.state()["phase"] == "teaching" and session.state()["task"],
                                    10, "the teaching phase", page)
                    assert task != "practice"
                    print(f"{time.monotonic() - t_start:.1f}s new model loaded in the page for the task {task}")

                    def same_geoms(a, b):
                        return a.shape == b.shape and np.allclose(a, b)

                    wait_for(lambda: ctx.tm is teach_scene.model_for(task) and
                             same_geoms(viewer.model.geom_pos, ctx.tm.model.geom_pos), 10, "the new model in the viewer",
                             page)
                    assert not same_geoms(viewer.model.geom_pos, practice_geoms)
                    page.mouse.move(600, 400)  # input again after the reload (controller)
                    wait_for(lambda: panel.st.get("task") == task and panel.st.get("phase") == "teaching", 10,
                             "the panel to show the new task", page)
                    rem = panel.st["remaining_s"]
                    assert 590 < rem <= 600 and not panel.st["warning"], rem
                    click("new_demo")  # the reloaded page's clicks reach the sim
                    wait_for(lambda: session.state()["demo_open"], 15, "an open demonstration after the new model",
                             page)
                    shot(page, "teaching")
                    print(f"{time.monotonic() - t_start:.1f}s clicked after the new model")

                    # the remaining time: the warning at 9 minutes, then the lock at 10 moves on to the survey
                    skew[0] += 9 * 60 + 5 - runner.elapsed()  # 55 s left
                    wait_for(lambda: panel.st.get("warning") and 40 < panel.st.get("remaining_s", 0) < 56, 10,
                             "the one-minute warning in the panel", page)
                    page.wait_for_timeout(500)
                    shot(page, "one_minute_left")
                    print(f"{time.monotonic() - t_start:.1f}s one minute left")
                    skew[0] += 60
                    wait_for(lambda: panel.st.get("phase") == "survey" and panel.st.get("survey"), 10,
                             "the survey in the panel", page)
                    assert not panel.st["locked"] and panel.st["mode"] == ""  # the lock ends with its teaching phase (C1)
                    q = session.state()["survey"][0]
                    assert q["id"] == "difficulty" and q["kind"] == "likert"
                    answer = 5
                    wid = f"likert_{answer}"
                    wait_for(lambda: ui.RECTS.get(wid), 10, "the Likert buttons", page)
                    page.wait_for_timeout(1000)  # the browser draws the panel a few frames later
                    shot(page, "survey")
                    print(f"{time.monotonic() - t_start:.1f}s survey shown")
                    for _ in range(3):  # retry if a slow frame lost the click
                        click(wid)
                        if _answered(session, page, q["id"]):
                            break
                    assert _answered(session, page, q["id"], 10), "the survey answer did not arrive"
                    page.wait_for_timeout(300)
                    shot(page, "survey_answered")
                    print(f"{time.monotonic() - t_start:.1f}s survey answered")
                finally:
                    browser.close()
        finally:
            stop.set()
            loop.join(10)
            handle.close()
            session.close()
        assert not ini.exists() or ini.parent == tmp_path

    msgs = read_session(runner.folder).messages
    kin = [m for ch, m in msgs if ch == "/teach/kinesthetic"]
    rec = [m for m in kin if m["event"] == "keyframe_recorded"]
    assert len(rec) == 1 and np.linalg.norm(rec[0]["keyframe"]["position"]) > 0
    gui = [m for ch, m in msgs if ch == "/teach/gui"]
    assert [m["event"] for m in gui][:2] == ["created", "resized"]
    assert abs(gui[1]["keyframe"]["half_extents"][0] - 0.06) < 1e-6
    pre = [m["event"] for ch, m in msgs if ch == "/preview"]
    assert pre == ["request", "result"]
    assert any(ch == "/skill" and m["reason"] == "pre_edit" for ch, m in msgs)
    assert not (tmp_path / "home" / ".mujoco.ini").exists()  # settings went to our ini, not HOME
    assert all(p.stat().st_size > 1000 for p in shots) and moved > 0.02

    phases = [(m["event"], m["phase"]) for ch, m in msgs if ch == "/phase"]
    assert phases == [("enter", "introduction"), ("exit", "introduction"), ("enter", "practice"),
                      ("exit", "practice"), ("enter", "teaching"), ("exit", "teaching"), ("enter", "survey")], phases
    (exit_,) = [m for ch, m in msgs if ch == "/phase" and m["event"] == "exit" and m["phase"] == "teaching"]
    assert exit_["locked"] is True and exit_["task"] == task and exit_["teaching_time_s"] == pytest.approx(600.0)
    timer = [m["event"] for ch, m in msgs if ch == "/timer" and m["event"] != "tick"]
    assert timer == ["warning", "locked"], timer
    nexts = [m["text"] for ch, m in msgs if ch == "/experimenter" and m["event"] == "next"]
    assert nexts == ["introduction", "practice"]  # the lock, not a Next, ended teaching
    (sv,) = [m for ch, m in msgs if ch == "/survey"]
    assert sv["question_id"] == "difficulty" and sv["answer"] == answer and sv["condition"] == "KG"
    print(f"end to end: {time.monotonic() - t_start:.1f} s")
