"""The physical world on the participant's page, in a real headless browser (Debian's chromium,
Playwright, 1280x800): in a K-GUI practice demonstration the cup follows the closed hand and stays
put when released (the runner's world and the pixels the browser draws); a preview of a skill that
lets go of the cup too early says that the task was not done.

The hand is moved as a drag of its gizmo moves it: each step's target goes to the page's hand guide
(`HandGuide`'s gizmo callback stores exactly this), which solves IK and reports the joints; buttons
are clicked in the page by their names.
"""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

from browser_util import Live, button, have_chromium, launch, open_tab, natural_skill, project, wait_for

pytestmark = [
    pytest.mark.browser, pytest.mark.slow,
    pytest.mark.skipif(not have_chromium(), reason="Debian's chromium is not at /usr/bin/chromium "
                                                   "(apt-get install -y chromium)"),
]


def cup_pixels(page, cam, pos, r: int = 6) -> int:
    """How many pixels around the projection of `pos` are the cup's red (lit or shaded: red well
    above green and blue; the brown table and the black arm are not)."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), float)
    x, y = (int(round(v)) for v in project(cam, pos))
    p = img[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1]
    return int(((p[..., 0] > 40) & (p[..., 0] > 2.5 * p[..., 1]) & (p[..., 0] > 2.5 * p[..., 2])).sum())


def test_the_cup_follows_the_hand_and_a_dropping_preview_says_so(tmp_path, monkeypatch):
    from playwright.sync_api import sync_playwright

    from ckf.tasks import get_task
    from study import runner as R

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    runner = R.Runner(None, "P91", root=tmp_path / "sessions", order=["KG", "G", "K"])
    runner.handle(R.Next())  # practice, K-GUI
    live = Live(runner)
    fe = live.fe
    spec = get_task(runner.view()["task"])
    cup = next(o for o in spec.objects if o.name == "cup")
    grasp = spec.natural_keyframes[0]
    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp_path / "profile")
            page = open_tab(ctx, live.url, "New demonstration", settle_ms=1500)
            cam = live.client().camera
            page.screenshot(path=str(tmp_path / "world_start.png"))
            assert cup_pixels(page, cam, cup.pos) > 10  # drawn where the task starts it
            button(page, "New demonstration").click()
            wait_for(lambda: runner.view()["current_demonstration"] is not None, 20, "the demonstration", page)
            guide = fe.controller_page().hand

            def hand_to(pos, seconds=1.2):
                start = np.array(fe.world.fk(fe.world.qpos)[0])
                n = int(seconds * 30)
                for i in range(1, n + 1):
                    with guide._lock:  # what the gizmo's drag callback stores, step by step
                        guide._target = (start + (np.asarray(pos) - start) * i / n, np.array(grasp.orientation))
                        guide._target_at = time.perf_counter()
                    guide._wake.set()
                    page.wait_for_timeout(33)
                with guide._lock:
                    guide._released = True
                guide._wake.set()
                page.wait_for_timeout(300)

            hand_to(np.add(grasp.position, [0, 0, 0.1]))
            hand_to(grasp.position)
            button(page, "Close hand").click()
            wait_for(lambda: runner.world.physics is not None and runner.world.physics.held, 20, "the grasp", page)
            button(page, "Record keyframe").click()
            up = np.add(grasp.position, [0.05, 0.12, 0.12])
            hand_to(up, 2.0)
            wait_for(lambda: runner.view()["objects"]["cup"]["pos"][2] > cup.pos[2] + 0.08, 20, "the cup lifted", page)
            lifted = np.array(runner.view()["objects"]["cup"]["pos"])
            assert np.linalg.norm(lifted[:2] - np.asarray(up[:2])) < 0.05, lifted
            page.wait_for_timeout(500)
            page.screenshot(path=str(tmp_path / "world_carried.png"))
            # the browser draws it there, and no longer where it stood
            assert cup_pixels(page, cam, lifted, r=12) > 10  # (the fingers cover its middle)
            assert cup_pixels(page, cam, cup.pos) < 5
            button(page, "Open hand").click()
            wait_for(lambda: abs(runner.view()["objects"]["cup"]["pos"][2] - cup.size[1]) < 0.01, 20,
                     "the released cup on the table", page)
            page.wait_for_timeout(1500)
            rest = np.array(runner.view()["objects"]["cup"]["pos"])
            hand_to(np.add(up, [-0.1, 0.1, 0.1]))  # the open hand goes away: the cup stays put
            page.wait_for_timeout(1000)
            page.screenshot(path=str(tmp_path / "world_released.png"))
            assert np.linalg.norm(np.array(runner.view()["objects"]["cup"]["pos"]) - rest) < 2e-3
            assert cup_pixels(page, cam, rest) > 10

            button(page, "Record keyframe").click()
            wait_for(lambda: len(runner.view()["current_demonstration"] or []) == 2, 20, "two keyframes", page)
            # a skill that lets go of the cup while lifting it: planned, executed, and not a success
            button(page, "End demonstration").click()
            wait_for(lambda: runner.view()["demonstrations"] == 1, 30, "the demonstration ended", page)
            button(page, "Edit the keyframes").click()
            button(page, "Yes, edit the keyframes").click()  # (the page asks: the editor is one way)
            wait_for(lambda: runner.view()["editor_open"], 30, "the editor", page)
            natural_skill(fe.act, spec, len(runner.skill.keyframes), hands=False)
            fe.act(R.GuiSelect(0))
            fe.act(R.HandToggled(hand="closed"))  # closes on the cup, then opens at once at the lift
            page.wait_for_timeout(500)
            n0 = len(fe.metrics["preview_motion"])
            button(page, "Preview").click()
            page.wait_for_selector("text=the task was not done", timeout=90000)
            assert len(fe.metrics["preview_motion"]) > n0  # the arm and the cup were played first
            page.screenshot(path=str(tmp_path / "world_preview_dropped.png"))
            ctx.close()
    finally:
        live.close()
    from study.log import SessionHistory
    from study.log.records import PreviewRecord, WorldObjectsRecord

    h = SessionHistory.read(runner.folder)
    assert sum(isinstance(r, WorldObjectsRecord) and r.event == "moved" for r in h.records) > 20
    result = [r for r in h.records if isinstance(r, PreviewRecord) and r.event == "result"][-1]
    assert result.plan["success"] and not result.execution["done"]
