"""The participant's page under real use (issue 22), in one real headless browser page (Debian's
chromium, Playwright) on one live session, conditions K-GUI, G, K:

- nothing hidden: in every phase, with 0, 3 and 8 keyframes, every shown button is inside the
  window and reachable by a click at its centre (not clipped by the scrolled panel) at 1280x800
  and 1366x768 (and 1920x1080), the banner with the timer at the panel's top; only the rows of
  the keyframe list may be scrolled out of view;
- nothing flooding: the messages the server sends an idle tab, decoded from its WebSocket frames,
  over 20 s in kinesthetic teaching and a few seconds in the other phases: at most 10 a second;
- a second tab, and a reloaded one, never shows viser's own panel (connection address, Save
  Canvas, scene tree...), polled on every frame from the first;
- a typed answer saved at once is saved whole (typed and Save pressed with no pause, with 4
  CPU-bound processes beside the browser), and the page shows the words the log has;
- Create keyframe at the task's object; K-GUI's editor not before a demonstration, and asked for;
  the chosen survey answer filled in.
Screenshots go to pytest's tmp_path (and, with CKF_SCREENSHOTS=DIR, to DIR).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from browser_util import (REACHABLE_BUTTONS, Live, MessageCounter, button, failure_screenshot, have_chromium,
                          launch, wait_for)

pytestmark = [
    pytest.mark.browser, pytest.mark.slow,
    pytest.mark.skipif(not have_chromium(), reason="Debian's chromium is not at /usr/bin/chromium "
                                                   "(apt-get install -y chromium)"),
]
SCREENS = ((1280, 800), (1366, 768))
IDLE_LIMIT = 10.0  # messages a second to an idle tab (issue 22)
#: in a tab, from its first frame: whether viser's own server panel was ever drawn
VIEWER_PANEL_WATCH = """window.__viewerPanel = 0; (function watch() {
  const i = document.querySelector('input[value^="ws"]');
  const shown = i && i.getBoundingClientRect().height > 0;
  const text = document.body ? document.body.innerText : '';
  if (shown || /Save Canvas|Orbit Origin|Dev Settings|ws:\\/\\//.test(text)) window.__viewerPanel++;
  requestAnimationFrame(watch); })();"""
COMMENT = "K: moving the hand with arrows is slow. GUI: hard to see depth. K-GUI: good mix."


def test_the_page_fits_sends_little_and_keeps_every_word(tmp_path, monkeypatch):
    from playwright.sync_api import sync_playwright

    from ckf.tasks import get_task
    from study import runner as R
    from study.log import read_session
    from study.teach import geometry
    from study.teach.app import task_object
    from study.teach.editor import FACE_SCALE
    from test_browser_e2e import gizmo_drag

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    shots = Path(os.environ.get("CKF_SCREENSHOTS") or tmp_path)
    runner = R.Runner(None, "P92", root=tmp_path / "sessions", order=["KG", "G", "K"], preview="off")
    live = Live(runner)
    fe = live.fe
    page = None
    report: list[str] = []
    t0 = time.monotonic()

    def fits(name: str, screens=SCREENS) -> None:
        """Every shown button reachable at each screen size (rows of the keyframe list excepted)."""
        for w, h in screens:
            page.set_viewport_size({"width": w, "height": h})
            page.wait_for_timeout(500)
            # the panel's layout script refits after a resize or a new message; on a loaded machine
            # (the suite on every core) that took longer than 500 ms once: what counts is the
            # settled layout, within 3 s
            for _ in range(10):
                buttons = page.evaluate(REACHABLE_BUTTONS)
                lost = [b["label"] for b in buttons if not b["reachable"] and "Keyframe " not in b["label"]]
                if not lost:
                    break
                page.wait_for_timeout(250)
            page.screenshot(path=str(shots / f"teach_fit_{name}_{w}x{h}.png"))
            assert not lost, f"{name} at {w}x{h}: out of reach {lost} ({buttons})"
            banner = page.locator(".ckf-banner")
            if banner.count():
                box = banner.first.bounding_box()
                assert box is not None and 0 <= box["y"] and box["y"] + box["height"] <= 160, (name, w, h, box)
            report.append(f"{time.monotonic() - t0:6.1f} s  {name} {w}x{h}: {len(buttons)} buttons reachable")
        page.set_viewport_size({"width": 1280, "height": 800})

    def idle(name: str, seconds: float) -> None:
        got = counter.over(page, seconds)
        rate = len(got) / seconds
        report.append(f"{time.monotonic() - t0:6.1f} s  idle {name}: {rate:.2f} messages/s {Counter(m[1] for m in got).most_common(3)}")
        assert rate <= IDLE_LIMIT, (name, rate, Counter((m[1], m[2]) for m in got).most_common(5))

    def next_phase():
        before = (runner.phase, runner.step_i)
        assert fe.act_experimenter(R.Next())[0]
        wait_for(lambda: (runner.phase, runner.step_i) != before, 20, "the next phase", page)
        page.wait_for_timeout(600)

    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp_path / "profile")
            ctx.add_init_script(VIEWER_PANEL_WATCH)
            page = ctx.new_page()
            counter = MessageCounter(page)
            page.goto(live.url)
            page.wait_for_selector("text=Welcome", timeout=60000)
            assert page.evaluate("window.__viewerPanel") == 0

            # a second tab: the spectator's note, never viser's own panel, not for a frame
            spectator = ctx.new_page()
            spectator.goto(live.url)
            spectator.wait_for_selector("text=This session is open in another tab", timeout=60000)
            spectator.wait_for_timeout(500)
            assert spectator.evaluate("window.__viewerPanel") == 0
            assert spectator.locator("button:has-text('New demonstration')").count() == 0
            spectator.close()
            idle("introduction", 3)
            fits("introduction")

            # practice K-GUI, kinesthetic: no editor before a demonstration
            next_phase()
            edit = button(page, "Edit the keyframes")
            edit.wait_for(timeout=20000)
            assert edit.is_disabled()
            fits("kgui_practice_no_demonstration")
            idle("kinesthetic, no demonstration", 20)  # (End/Discard toggled every loop: 30-60/s)
            button(page, "New demonstration").click()
            wait_for(lambda: runner.view()["current_demonstration"] is not None, 10, "a demonstration", page)
            idle("kinesthetic, demonstration in progress", 3)
            fits("kgui_demonstrating")
            fe.record_keyframe()
            button(page, "End demonstration").click()
            wait_for(lambda: runner.view()["demonstrations"] == 1, 20, "the demonstration", page)
            wait_for(lambda: edit.is_enabled(), 20, "Edit the keyframes enabled", page)
            edit.click()  # asks first: the editor is one way
            button(page, "Yes, edit the keyframes").wait_for(timeout=10000)
            assert not runner.view()["editor_open"]
            fits("kgui_asking")
            button(page, "Not yet").click()
            edit.wait_for(timeout=10000)
            assert not runner.view()["editor_open"]
            edit.click()
            button(page, "Yes, edit the keyframes").click()
            wait_for(lambda: runner.view()["editor_open"], 20, "the editor", page)
            button(page, "Create keyframe").wait_for(timeout=20000)
            idle("editor", 3)
            fits("kgui_editor")

            # practice G: the first box at the task's object; the editor with 0, 3 and 8 keyframes
            next_phase()  # teaching KG
            next_phase()  # survey
            page.get_by_role("button", name="3", exact=True).click()
            wait_for(lambda: read_session(runner.folder).where("/survey", question_id="difficulty"), 10,
                     "the answer", page)
            chosen = page.get_by_role("button", name="3", exact=True)
            wait_for(lambda: "25, 135, 84" in chosen.evaluate("b => getComputedStyle(b).backgroundColor"), 10,
                     "the chosen answer filled in", page)
            idle("survey", 3)
            fits("survey")
            next_phase()  # practice G
            button(page, "Create keyframe").wait_for(timeout=20000)
            fits("gui_0_keyframes", SCREENS + ((1920, 1080),))
            button(page, "Create keyframe").click()
            wait_for(lambda: len(runner.skill.keyframes) == 1, 10, "a box", page)
            spec = get_task(runner.view()["task"])
            obj = np.asarray(task_object(spec))
            assert np.linalg.norm(np.subtract(runner.skill.keyframes[0].center[:2], obj[:2])) < 0.01, \
                (runner.skill.keyframes[0].center, obj)
            for n in (3, 8):
                while len(runner.skill.keyframes) < n:
                    k = len(runner.skill.keyframes)
                    button(page, "Create keyframe").click()
                    wait_for(lambda k=k: len(runner.skill.keyframes) == k + 1, 10, "a box", page)
                wait_for(lambda n=n: page.get_by_role("button", name=f"▶ Keyframe {n} · hand open").count() == 1,
                         10, "the list drawn", page)
                fits(f"gui_{n}_keyframes", SCREENS + ((1920, 1080),) if n == 8 else SCREENS)
            # top view: a face arrow resizes, it does not grab an edge-on ring and turn the box
            for _ in range(7):
                fe.act(R.GuiDelete(index=len(runner.skill.keyframes) - 1))
            if runner.view()["selected"] != 0:
                page.get_by_role("button", name=re.compile(r"Keyframe 1 ·")).click()
            wait_for(lambda: runner.view()["selected"] == 0, 10, "the row's selection", page)
            button(page, "Top view").click()
            cam = live.client().camera
            wait_for(lambda: np.subtract(cam.look_at, cam.position)[2] < -1.0, 10, "the top view", page)
            ed = fe.controller_page().editor
            wait_for(lambda: ed.gizmo is not None and tuple(ed.gizmo.active_axes) == (True, True, False), 10,
                     "the gizmo without its edge-on rings", page)
            assert not ed.faces[(2, 1)].visible and ed.faces[(0, 1)].visible
            page.wait_for_timeout(800)
            k1 = runner.skill.keyframes[0]
            face = [f for f in geometry.face_centres(k1.center, k1.rotation, k1.half_extents) if f[:2] == (0, 1)][0]
            gizmo_drag(page, fe, cam, face[2], face[3], FACE_SCALE, 40.0)
            wait_for(lambda: runner.skill.keyframes[0].half_extents[0] > k1.half_extents[0] + 0.005, 10,
                     "the box resized by its face in top view", page)
            assert np.allclose(runner.skill.keyframes[0].rotation, k1.rotation, atol=1e-9)
            fits("gui_top_view")
            button(page, "Reset view").click()
            wait_for(lambda: tuple(ed.gizmo.active_axes) == (True, True, True), 10, "the whole gizmo back", page)
            while len(runner.skill.keyframes) < 8:
                fe.act(R.GuiCreate(center=[0.45, 0.0, 0.12], half_extents=[0.04] * 3))
            # the typed values open, and a long failure sentence beside Preview
            page.get_by_text("Type exact values (cm, degrees)").click()
            page.get_by_label("size x (cm)", exact=True).wait_for(timeout=10000)
            fe.say("The hand cannot reach keyframe 8 with this orientation without hitting something. Turn the "
                   "hand (roll, pitch, yaw), move the box away from the table and objects, or make it larger.",
                   "preview-error")
            page.get_by_text("without hitting something").wait_for(timeout=10000)
            fits("gui_8_keyframes_typed_values_failure")
            idle("editor with 8 keyframes", 3)

            # the final survey: typed and saved at once, on a loaded machine, saved whole
            while runner.phase != "final_survey":
                next_phase()
            area = page.locator("textarea:not([aria-hidden='true'])").last
            save = page.get_by_role("button", name="Save this answer").last
            area.scroll_into_view_if_needed()
            box = save.bounding_box()
            burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(4)]
            try:
                area.click()
                page.keyboard.type(COMMENT, delay=8)
                page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)  # no pause at all
                got = wait_for(lambda: read_session(runner.folder).where("/survey", question_id="comments"), 20,
                               "the comment in the log", page)
            finally:
                for b in burners:
                    b.kill()
                    b.wait()
            assert got[-1]["answer"] == COMMENT, got[-1]["answer"]
            wait_for(lambda: COMMENT in page.inner_text("body").replace("\n", " "), 10, "the saved words shown", page)
            fits("final_survey")
            idle("final survey", 3)

            # a reloaded tab: viser's panel never drawn either
            page.reload()
            page.wait_for_selector("text=Last questions", timeout=60000)
            page.wait_for_timeout(500)
            assert page.evaluate("window.__viewerPanel") == 0
            ctx.close()
    except Exception:
        failure_screenshot(page, tmp_path)
        raise
    finally:
        print("\n".join(report))
        live.close()
