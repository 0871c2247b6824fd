"""End to end in a real headless browser (Debian's chromium, Playwright, 1280x800, device scale 1).

One participant, conditions in the order K, G, KG, driven as a participant does: buttons by
their names (DOM), drags and clicks in the canvas at the pixels where the scene's handles are
(projected through the tab's own camera). The experimenter's Start/Next come from the
experimenter's page (opened with its token). After each part the MCAP log is read back
(`study.log.read_session`). Every request the participant's page makes is recorded: all of
them go to the loopback server. Screenshots go to pytest's tmp_path (and, with
CKF_SCREENSHOTS=DIR, to DIR: docs/img is made that way).
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import pytest

from browser_util import Live, button, drag, have_chromium, launch, project, wait_for

pytestmark = [
    pytest.mark.browser, pytest.mark.slow,
    pytest.mark.skipif(not have_chromium(), reason="Debian's chromium is not at /usr/bin/chromium "
                                                   "(apt-get install -y chromium)"),
]
#: labels a participant's page must never have: those end, skip, pause or quit something
FORBIDDEN = re.compile(r"\b(next|skip|pause|resume|quit|exit|stop|finish|end session|end teaching)\b", re.I)


def log(runner):
    from study.log import read_session
    return read_session(runner.folder)


def gizmo_drag(page, fe, cam, origin, axis_world, scale, pixels=70.0, at=0.75):
    """Drag the arrow of a gizmo at `origin` along `axis_world` by `pixels` on screen."""
    a = project(cam, origin)
    tip = project(cam, np.asarray(origin) + at * scale * np.asarray(axis_world))
    d = np.subtract(tip, a)
    d /= np.linalg.norm(d)
    drag(page, tip, (tip[0] + pixels * d[0], tip[1] + pixels * d[1]))


def plane_drag(page, cam, origin, rotation, axes=(0, 1), along=0, pixels=60.0):
    """Drag the move gizmo's square in the plane of `axes` (box frame) along axis `along`."""
    from study.teach import geometry
    from study.teach.editor import GIZMO_SCALE, PLANE_OFFSET

    m = geometry.matrix(rotation)
    grab = np.asarray(origin) + PLANE_OFFSET * GIZMO_SCALE * (m[:, axes[0]] + m[:, axes[1]])
    a, b = project(cam, grab), project(cam, grab + 0.05 * m[:, along])
    d = np.subtract(b, a)
    d /= np.linalg.norm(d)
    drag(page, a, (a[0] + pixels * d[0], a[1] + pixels * d[1]))


def test_participant_session_in_the_browser(tmp_path, monkeypatch):
    from playwright.sync_api import sync_playwright

    from study import runner as R
    from study.teach import geometry
    from study.teach.editor import FACE_SCALE

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    shots_dir = Path(os.environ.get("CKF_SCREENSHOTS") or tmp_path)
    skew = [0.0]
    runner = R.Runner(None, "P90", root=tmp_path / "sessions", order=["K", "G", "KG"],
                      clock=lambda: time.monotonic() + skew[0])
    live = Live(runner)
    fe = live.fe
    requests: list[str] = []
    t0 = time.monotonic()

    def shot(page, name):
        page.wait_for_timeout(400)
        page.screenshot(path=str(shots_dir / f"teach_{name}.png"))

    def stage(what):
        print(f"{time.monotonic() - t0:6.1f} s  {what}")

    page = None
    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp_path / "profile")
            page = ctx.new_page()
            page.on("request", lambda q: requests.append(q.url))
            page.goto(live.url)
            page.wait_for_selector("text=Welcome", timeout=60000)
            exp = ctx.new_page()
            exp.goto(live.experimenter_url)
            exp_next = exp.get_by_role("button", name=re.compile("^(Start|Next)"))
            exp_next.wait_for(timeout=60000)
            shot(page, "introduction")
            spectator = ctx.new_page()  # a second tab on the participant's page only watches
            spectator.goto(live.url)
            spectator.wait_for_selector("text=This session is open in another tab", timeout=60000)
            assert spectator.query_selector_all("button:has-text('New demonstration')") == []
            spectator.close()
            stage("pages loaded")

            def next_phase(confirm=False):
                before = (runner.phase, runner.step_i)
                exp_next.click()
                if confirm:
                    button(exp, "Yes, end teaching now").click()
                wait_for(lambda: (runner.phase, runner.step_i) != before, 20, "the next phase", page)
                page.wait_for_timeout(300)

            def no_forbidden_controls():
                labels = [b.inner_text().strip() for b in page.query_selector_all("button")]
                bad = [x for x in labels if FORBIDDEN.search(x) and x != "End demonstration"]
                assert not bad, f"the participant's page has session controls: {bad}"

            no_forbidden_controls()
            next_phase()  # introduction -> practice (K)
            button(page, "New demonstration").wait_for(timeout=20000)
            cam = live.client().camera
            w = fe.world

            def hand_drag(axis, pixels=70.0):
                # the task's own world: a new task's scene takes the loop a while to build on a loaded
                # machine, and a drag measured on the previous world's arm would wait for nothing
                wait_for(lambda: fe.world.task == runner.step.task, 30, "the task's world drawn", page)
                w = fe.world
                # and the tab's camera back from the browser where the new task put it (pixels are
                # projected through it: a stale camera misses the gizmo, and the drag orbits instead)
                look = fe._task_frame()[0]
                wait_for(lambda: np.allclose(cam.look_at, look, atol=1e-3), 10, "the task's camera", page)
                page.wait_for_timeout(300)
                pos, quat = w.fk(w.qpos)
                before = w.qpos.copy()
                gizmo_drag(page, fe, cam, pos, geometry.matrix(quat)[:, axis], 0.22, pixels)
                wait_for(lambda: not np.allclose(w.qpos, before), 20, "the arm to follow the hand", page)
                page.wait_for_timeout(300)
                return np.linalg.norm(w.fk(w.qpos)[0] - pos)

            # practice: one drag, one keyframe
            assert hand_drag(0) > 0.03
            button(page, "Record keyframe").click()
            wait_for(lambda: log(runner).where("/teach/kinesthetic", event="keyframe_recorded"), 10, "a keyframe")
            no_forbidden_controls()
            shot(page, "kinesthetic")
            next_phase()  # practice -> teaching K (platter)
            assert runner.phase == "teaching" and runner.step.condition == "K"
            stage("K teaching")
            w = fe.world
            for demo in range(2):
                button(page, "New demonstration").click()
                wait_for(lambda: runner.view()["current_demonstration"] is not None, 10, "a demonstration")
                for axis in (0, 1):
                    hand_drag(axis, 60.0 if demo == 0 else -60.0)
                    button(page, "Record keyframe").click()
                    n = axis + 1
                    wait_for(lambda n=n: len(runner.view()["current_demonstration"] or []) == n, 10, "the keyframe")
                n_learned = len(log(runner).where("/skill", reason="learned"))
                button(page, "End demonstration").click()
                wait_for(lambda d=demo: runner.view()["demonstrations"] == d + 1, 15, "the demonstration to end")
                wait_for(lambda n=n_learned: len(log(runner).where("/skill", reason="learned")) > n, 30,
                         "the skill learned from it")
                stage(f"demonstration {demo + 1}")
            wait_for(lambda: len(fe.boxes.box_nodes) >= 1, 15, "the learned boxes drawn", page)
            shot(page, "kinesthetic_learned")
            L = log(runner)
            rec = [m for m in L.where("/teach/kinesthetic", event="keyframe_recorded") if m["condition"] == "K"
                   and m["phase"] == "teaching"]
            assert len(rec) == 4 and len({tuple(m["keyframe"]["position"]) for m in rec}) == 4
            learned = [m for m in L.where("/skill", reason="learned") if m["condition"] == "K"]
            assert learned and learned[-1]["skill"]["keyframes"]
            assert len(fe.boxes.box_nodes) == len(learned[-1]["skill"]["keyframes"])
            assert L.where("/robot/state") and all(np.all(np.isfinite(m["qpos"])) for m in L.channel("/robot/state"))

            # the arm holds exactly still with no input: 60 s of session time, also paused
            q_still = w.qpos.copy()
            n_states = len(L.channel("/robot/state"))
            skew[0] += 30.0
            page.wait_for_timeout(1000)
            exp.get_by_role("button", name="Pause the teaching timer").click()
            wait_for(lambda: runner.view()["paused"], 10, "the pause")
            skew[0] += 30.0
            wait_for(lambda: "Paused by the experimenter" in page.inner_text("body"), 10, "the pause shown", page)
            exp.get_by_role("button", name="Resume the teaching timer").click()
            wait_for(lambda: not runner.view()["paused"], 10, "the resume")
            assert np.max(np.abs(w.qpos - q_still)) <= 1e-3
            assert len(log(runner).channel("/robot/state")) == n_states  # nothing moved, nothing sent

            next_phase(confirm=True)  # teaching K -> survey, after the confirmation
            assert runner.phase == "survey"
            page.get_by_role("button", name="3", exact=True).click()
            wait_for(lambda: log(runner).where("/survey", question_id="difficulty"), 10, "the difficulty answer")
            shot(page, "survey")
            assert log(runner).where("/survey", question_id="difficulty")[0]["answer"] == 3
            next_phase()  # -> practice G
            page.reload()  # a reload gets the page (and the control) back
            button(page, "Create keyframe").wait_for(timeout=60000)
            cam = live.client().camera  # the reloaded tab is a new client
            next_phase()  # -> teaching G (pour)
            assert runner.step.condition == "G" and runner.phase == "teaching"
            stage("G teaching")

            # G: create two boxes, select the first by one click, move it, resize it by a face
            for _ in range(2):
                n = len(runner.skill.keyframes)
                button(page, "Create keyframe").click()
                wait_for(lambda n=n: len(runner.skill.keyframes) == n + 1, 10, "a new box")
            c_first = runner.skill.keyframes[0].center  # the second out of the way of the first (setup)
            fe.act(R.GuiMove([c_first[0] - 0.1, c_first[1] - 0.42, c_first[2] + 0.1], index=1))
            wait_for(lambda: len(fe.boxes.box_nodes) == 2 and runner.view()["selected"] == 1, 10, "two boxes", page)
            page.wait_for_timeout(500)
            k0 = runner.skill.keyframes[0]
            shot(page, "debug_before_click")
            stage(f"click at {project(cam, k0.center)}; camera {cam.position} -> {cam.look_at}")
            def selections():
                return [m for m in log(runner).channel("/teach/gui") if m["event"] == "selected"]
            n_sel = len(selections())
            page.mouse.click(*project(cam, k0.center))
            wait_for(lambda: runner.view()["selected"] == 0, 10, "the box selected by one click", page)
            # the selection's record reaches the file at the next flush (twice a second); wait for it, so
            # that the drag's records below are counted from after it
            wait_for(lambda: len(selections()) > n_sel, 10, "the selection in the log")
            ed = fe.controller_page().editor
            wait_for(lambda: ed.index == 0 and ed.gizmo is not None, 10, "the editor's handles", page)
            page.wait_for_timeout(500)
            n_gui = len(log(runner).channel("/teach/gui"))
            c0 = np.asarray(k0.center)
            plane_drag(page, cam, c0, k0.rotation, (0, 1), along=1, pixels=60.0)
            wait_for(lambda: np.linalg.norm(np.subtract(runner.skill.keyframes[0].center, c0)) > 0.01, 10,
                     "the box moved", page)
            wait_for(lambda: log(runner).channel("/teach/gui")[n_gui:], 10, "the move in the log")
            page.wait_for_timeout(1200)  # (the log is flushed twice a second)
            gui = log(runner).channel("/teach/gui")[n_gui:]
            assert [m["event"] for m in gui] == ["moved"], gui  # one drag, one edit
            k1 = runner.skill.keyframes[0]
            wait_for(lambda: ed.kf is not None and np.allclose(ed.kf["center"], k1.center), 10, "handles moved", page)
            page.wait_for_timeout(500)
            face = [f for f in geometry.face_centres(k1.center, k1.rotation, k1.half_extents) if f[:2] == (0, 1)][0]
            gizmo_drag(page, fe, cam, face[2], face[3], FACE_SCALE, 50.0)
            wait_for(lambda: runner.skill.keyframes[0].half_extents[0] > k1.half_extents[0] + 0.005, 10,
                     "the box resized by its face", page)
            k2 = runner.skill.keyframes[0]
            opposite = np.asarray(k1.center) - np.asarray(face[3]) * k1.half_extents[0]
            opposite2 = np.asarray(k2.center) - np.asarray(face[3]) * k2.half_extents[0]
            assert np.allclose(opposite, opposite2, atol=1e-6)  # the opposite face stayed
            assert np.allclose(k2.half_extents[1:], k1.half_extents[1:])
            shot(page, "gui_editor")

            # preview: success, then a failure with its sentence (a box typed out of reach)
            fe.act(R.GuiDelete(index=1))
            wait_for(lambda: page.get_by_role("button", name=re.compile(r"Keyframe \d ")).count() == 1, 10,
                     "the list redrawn", page)
            page.wait_for_timeout(500)
            button(page, "Preview").click()
            wait_for(lambda: runner.view()["preview_pending"] or log(runner).where("/preview"), 10, "the request")
            res = wait_for(lambda: log(runner).where("/preview", event="result"), 60, "the preview", page)[-1]
            assert res["plan"]["success"], res["plan"]["reason"]
            wait_for(lambda: fe.metrics["preview_motion"], 10, "the arm to animate", page)
            wait_for(lambda: "reached all" in page.inner_text("body"), 10, "the preview's text", page)
            shot(page, "preview")
            wait_for(lambda: not fe.animating, 30, "the animation to end", page)
            page.get_by_role("button", name=re.compile(r"Keyframe 1 ")).click()  # its row selects it
            wait_for(lambda: runner.view()["selected"] == 0, 10, "the row's selection", page)
            page.get_by_text("Type exact values (cm, degrees)").click()  # the folder opens
            x = page.get_by_label("x (cm)", exact=True)
            x.fill("150")
            button(page, "Apply typed values").click()
            wait_for(lambda: abs(runner.skill.keyframes[0].center[0] - 1.5) < 1e-6, 10, "the typed x", page)
            button(page, "Preview").click()
            wait_for(lambda: len(log(runner).where("/preview", event="result")) == 2, 60, "the second preview", page)
            wait_for(lambda: "out of the arm's reach" in page.inner_text("body"), 10, "the failure sentence", page)
            assert fe.boxes.failed == 0
            assert np.linalg.norm(np.subtract(live.client().camera.look_at, runner.skill.keyframes[0].center)) < 0.05
            shot(page, "preview_failed")
            button(page, "Undo last change").click()
            wait_for(lambda: abs(runner.skill.keyframes[0].center[0] - 1.5) > 0.1, 10, "the undo", page)
            wait_for(lambda: log(runner).where("/teach/gui", event="undo"), 10, "the undo in the log")

            # the 10-minute lock: its survey, then the next practice is usable
            skew[0] += 600.0
            wait_for(lambda: runner.phase == "survey", 15, "the lock", page)
            ex = wait_for(lambda: [m for m in log(runner).where("/phase", event="exit", phase="teaching")
                                   if m["condition"] == "G"], 10, "the locked exit in the log")
            assert ex[0]["locked"]
            page.get_by_role("button", name="6", exact=True).click()
            wait_for(lambda: [m for m in log(runner).where("/survey", question_id="difficulty")
                              if m["condition"] == "G"], 10, "the difficulty answer after the lock", page)
            next_phase()  # -> practice KG
            assert runner.phase == "practice" and not runner.view()["locked"]
            b = button(page, "New demonstration")
            b.wait_for(timeout=10000)
            assert b.is_enabled() and "Time is up" not in page.inner_text("body")
            b.click()
            wait_for(lambda: runner.view()["current_demonstration"] is not None, 10, "practice after a lock works")
            next_phase()  # -> teaching KG (box)
            stage("KG teaching")
            w = fe.world
            button(page, "New demonstration").click()
            for axis in (0, 1):
                hand_drag(axis, 60.0)
                button(page, "Record keyframe").click()
            button(page, "End demonstration").click()
            wait_for(lambda: runner.view()["demonstrations"] == 1, 10, "the KG demonstration")
            button(page, "Edit the keyframes").click()
            button(page, "Yes, edit the keyframes").click()  # (the page asks: the editor is one way)
            wait_for(lambda: runner.view()["editor_open"], 10, "the editor", page)
            button(page, "Create keyframe").wait_for(timeout=10000)
            fe.camera(live.client(), "task")
            rows = page.get_by_role("button", name=re.compile(r"^Keyframe 1 "))
            rows.click()
            wait_for(lambda: runner.view()["selected"] == 0, 10, "a row selects", page)
            page.wait_for_timeout(600)
            k = runner.skill.keyframes[0]
            n_kg = len(log(runner).where("/teach/gui", condition="KG"))
            m = geometry.matrix(k.rotation)
            view = np.subtract(cam.look_at, cam.position)
            facing = int(np.argmax([abs(float(np.dot(m[:, a], view))) for a in range(3)]))
            plane = tuple(a for a in range(3) if a != facing)  # the move square that faces the camera
            edits = []
            for along in plane:  # (a second try along the other axis if the first found no handle)
                shot(page, "debug_kg_before_drag")
                plane_drag(page, cam, k.center, k.rotation, plane, along=along, pixels=50.0)
                try:
                    edits = wait_for(lambda: [e for e in log(runner).where("/teach/gui", condition="KG")[n_kg:]
                                              if e["event"] != "selected"], 8, "the KG edit", page)
                    break
                except AssertionError:
                    k = runner.skill.keyframes[0]
            assert edits, "no KG edit"
            assert edits[0]["event"] in ("moved", "rotated"), edits
            button(page, "Preview").click()
            wait_for(lambda: [m for m in log(runner).where("/preview", event="result") if m["condition"] == "KG"],
                     60, "the KG preview", page)
            shot(page, "kgui_editor")
            wait_for(lambda: log(runner).where("/skill", reason="pre_edit", condition="KG"), 10, "the pre-edit skill")
            next_phase(confirm=True)  # -> survey
            page.get_by_role("button", name="2", exact=True).click()
            wait_for(lambda: [m for m in log(runner).where("/survey", question_id="difficulty")
                              if m["condition"] == "KG"], 10, "the KG difficulty")
            next_phase()  # -> final survey: preference by condition NAMES
            body = page.inner_text("body")
            assert "Kinesthetic" in body and "K-GUI" in body
            page.get_by_role("button", name="Kinesthetic", exact=True).click()
            wait_for(lambda: log(runner).where("/survey", question_id="preference"), 10, "the preference")
            assert log(runner).where("/survey", question_id="preference")[0]["answer"] == "K"
            page.locator("textarea:not([aria-hidden='true'])").last.fill("Moving the arm was easy.")
            page.get_by_role("button", name="Save this answer").last.click()
            wait_for(lambda: log(runner).where("/survey", question_id="comments"), 10, "the comment")
            shot(page, "final_survey")
            next_phase()  # -> done: the thank-you screen
            wait_for(lambda: "Thank you!" in page.inner_text("body"), 10, "the closing screen", page)
            shot(page, "closing")
            no_forbidden_controls()
            stage("done")
            ctx.close()
    except Exception:
        try:
            page.screenshot(path=str(tmp_path / "failure.png"))
            print("failure screenshot:", tmp_path / "failure.png")
        except Exception:
            pass
        raise
    finally:
        live.close()

    # the page loaded nothing from outside this machine
    hosts = {urlsplit(u).hostname for u in requests if not u.startswith(("blob:", "data:"))}
    assert hosts == {"127.0.0.1"}, hosts
    L = log(runner)
    assert [m["event"] for m in L.channel("/session")][-1] == "end"
    assert L.where("/phase", event="enter", phase="done")
    assert L.where("/experimenter", event="pause") and L.where("/experimenter", event="resume")
