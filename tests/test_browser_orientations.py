"""Several hand orientations per c-keyframe in the real browser (issue 27): the participant adds an
orientation, turns it with the rings, and previews; the log says so (Debian's chromium, 1280x800)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from browser_util import Live, button, drag, have_chromium, launch, project, wait_for

pytestmark = [
    pytest.mark.browser, pytest.mark.slow,
    pytest.mark.skipif(not have_chromium(), reason="Debian's chromium is not at /usr/bin/chromium"),
]
PROTOCOL = Path(__file__).resolve().parent.parent / "protocols" / "two-mode.toml"


def ring_drag(page, cam, origin, wxyz, axis, radius, pixels=60.0):
    """Drag the gizmo's ring about its `axis` (gizmo frame): grabbed halfway along its quarter arc
    (between the two other axes, `radius` from the centre), pulled along the arc."""
    from study.teach import geometry

    m = geometry.matrix(wxyz)
    e1, e2 = m[:, (axis + 1) % 3], m[:, (axis + 2) % 3]
    grab = np.asarray(origin) + radius * (e1 + e2) / np.sqrt(2)
    a, b = project(cam, grab), project(cam, grab + 0.02 * (e2 - e1))
    d = np.subtract(b, a)
    d /= np.linalg.norm(d)
    drag(page, a, (a[0] + pixels * d[0], a[1] + pixels * d[1]), steps=16)


def test_add_an_orientation_turn_it_with_the_rings_and_preview(tmp_path, monkeypatch):
    from playwright.sync_api import sync_playwright

    from study import runner as R
    from study.log import read_session
    from study.teach.editor import GIZMO_SCALE

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    shots = Path(os.environ.get("CKF_SCREENSHOTS") or tmp_path)
    runner = R.Runner(str(PROTOCOL), "P91", root=tmp_path / "sessions", order=["G", "K"], clock=time.monotonic)
    runner.handle(R.Next())  # introduction -> practice (G): the practice task, edited as in teaching
    live = Live(runner)
    fe = live.fe

    def gui_log():
        return read_session(runner.folder).channel("/teach/gui")

    try:
        with sync_playwright() as pw:
            page = launch(pw, tmp_path / "profile").new_page()
            page.goto(live.url)
            button(page, "Create keyframe").wait_for(timeout=60000)
            button(page, "Create keyframe").click()
            wait_for(lambda: len(runner.skill.keyframes) == 1, 10, "a new box")
            page.get_by_text("Hand orientations").click()  # a folder closed at first
            button(page, "Add orientation").wait_for(timeout=10000)
            button(page, "Add orientation").click()
            wait_for(lambda: runner.skill.keyframes[0].n_orientations == 2, 10, "a second orientation", page)
            wait_for(lambda: page.get_by_role("button", name="▶ Orientation 2", exact=False).count() == 1, 10,
                     "the orientation list", page)
            ed = fe.controller_page().editor
            wait_for(lambda: ed.gizmo is not None and ed.orientation == 1 and ed.kf is not None
                     and len(ed.kf.get("orientations") or ()) == 2, 10, "the rings on orientation 2", page)
            fe.camera(live.client(), "task")
            page.wait_for_timeout(800)
            cam = live.client().camera
            k = runner.skill.keyframes[0]
            before = k.orientations[1].copy()
            turned = False
            for radius in (0.65, 0.5, 0.8, 1.0):  # (where drei draws the rings, as a fraction of the scale)
                for axis in (2, 0, 1):
                    ring_drag(page, cam, k.center, before, axis, radius * GIZMO_SCALE)
                    try:
                        wait_for(lambda: np.abs(np.abs(np.dot(runner.skill.keyframes[0].orientations[1], before))
                                                - 1) > 1e-4, 2, "orientation 2 turned", page)
                        turned = True
                        break
                    except AssertionError:
                        pass
                if turned:
                    break
            assert turned, "the rings did not turn the orientation"
            k2 = runner.skill.keyframes[0]
            assert np.array_equal(k2.orientations[0], k.orientations[0])  # the first one stays
            assert np.array_equal(k2.rotation, k.rotation)  # and so does the box
            page.wait_for_timeout(400)
            page.screenshot(path=str(shots / "teach_orientations.png"))
            button(page, "Preview").click()
            res = wait_for(lambda: read_session(runner.folder).where("/preview", event="result"), 60, "the preview",
                           page)[-1]
            assert "plan" in res and res["plan"]["keyframes"], res
            out = res["plan"]["keyframes"][0]
            if res["plan"]["success"]:
                assert out["orientation_index"] in (0, 1)
            wait_for(lambda: len(gui_log()) >= 3, 10, "the edits in the log")
            events = [m["event"] for m in gui_log()]
            assert "orientation_added" in events and "rotated" in events
            added = [m for m in gui_log() if m["event"] == "orientation_added"][0]
            assert added["index"] == 0 and added["orientation_index"] == 1
            rotated = [m for m in gui_log() if m["event"] == "rotated"][-1]
            assert rotated["orientation_index"] == 1
    finally:
        live.close()
