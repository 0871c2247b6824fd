"""Live robustness feedback in a real headless browser (Debian's chromium, Playwright, 1280x800).

One feedback condition (GF of protocols/robustness-feedback.toml): the page shows "Your skill
works in N of M practice scenes" with the keyframe that fails most and why; a box enlarged with
the page's own typed-size fields and "Apply typed values" raises the score on the page; "Look at
a failing scene" draws that scene's obstacles and the log records it. A condition without the
option shows no such panel. Screenshots go to pytest's tmp_path (and CKF_SCREENSHOTS=DIR).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from browser_util import Live, button, have_chromium, launch, open_tab, wait_for

pytestmark = [
    pytest.mark.browser, pytest.mark.slow,
    pytest.mark.skipif(not have_chromium(), reason="Debian's chromium is not at /usr/bin/chromium "
                                                   "(apt-get install -y chromium)"),
]
PROTOCOL = "protocols/robustness-feedback.toml"


def score_on_page(page) -> tuple[int, int]:
    text = page.get_by_text(re.compile(r"Your skill works in \d+ of \d+ practice scenes")).first.inner_text()
    m = re.search(r"works in (\d+) of (\d+)", text)
    return int(m.group(1)), int(m.group(2))


def test_feedback_condition_in_the_browser(tmp_path, monkeypatch):
    from playwright.sync_api import sync_playwright

    from ckf.planning import skill_from_natural
    from study import runner as R
    from study.log import SessionHistory

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    shots = Path(os.environ.get("CKF_SCREENSHOTS") or tmp_path)
    runner = R.Runner(PROTOCOL, "P91", root=tmp_path / "sessions", order=["GF", "G", "KGF", "KG"], preview="off")
    runner.handle(R.Next())  # introduction -> practice
    runner.handle(R.Next())  # practice -> teaching GF (platter)
    assert runner.view()["feedback"] == "robustness"
    # small boxes through the task's natural keyframes: the arm meets obstacles in many practice scenes
    for k in skill_from_natural("platter", scale=0.05).keyframes:
        runner.handle(R.GuiCreate(center=k.center.tolist(), half_extents=k.half_extents.tolist(),
                                  orientation=k.orientation.tolist(), hand=k.hand))
    assert runner.feedback.wait(60)
    live = Live(runner)
    fe = live.fe
    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp_path / "profile")
            page = open_tab(ctx, live.url, "Create keyframe")
            page.get_by_text("Practice scenes", exact=True).first.wait_for(timeout=30000)
            wait_for(lambda: page.get_by_text(re.compile("Your skill works in")).count(), 30, "the meter", page)
            before, total = score_on_page(page)
            assert total == 15 and before < 15
            assert page.get_by_text(re.compile(r"Keyframe \d fails most often")).count()
            page.wait_for_timeout(500)
            page.screenshot(path=str(shots / "feedback_before.png"))
            # select keyframe 2 on the page and type the natural spread's size (cm) into its fields
            button(page, "Keyframe 2 · hand closed").click()
            wait_for(lambda: runner.view()["selected"] == 1, 20, "the selection", page)
            big = skill_from_natural("platter").keyframes[1].half_extents
            page.get_by_text("Type exact values (cm, degrees)").click()  # the folder opens
            for axis, h in zip("xyz", big):
                field = page.get_by_label(f"size {axis} (cm)", exact=True)
                field.fill(f"{200 * h:.1f}")
                field.press("Tab")
            page.wait_for_timeout(300)
            button(page, "Apply typed values").click()
            wait_for(lambda: (runner.view()["feedback_result"] or {}).get("current")
                     and runner.view()["skill"]["keyframes"][1]["half_extents"][1] > 0.05, 60, "the new result", page)
            want = runner.view()["feedback_result"]["n_ok"]
            page.get_by_text(re.compile(rf"Your skill works in {want} of 15")).first.wait_for(timeout=20000)
            after, _ = score_on_page(page)
            assert after == want and after > before  # the enlarged box raised the score, on the page
            page.screenshot(path=str(shots / "feedback_after.png"))
            # the experimenter's page shows the same score in one line
            exp = ctx.new_page()
            exp.goto(live.experimenter_url)
            exp.get_by_text(re.compile(rf"works in {want} of 15 practice scenes")).first.wait_for(timeout=30000)
            exp.screenshot(path=str(shots / "feedback_experimenter.png"))
            exp.close()
            # look at a failing scene: its obstacles are drawn and the log says so
            button(page, "Look at a failing scene").click()
            wait_for(lambda: fe.practice_scene_name(), 20, "the practice scene", page)
            name = fe.practice_scene_name()
            assert name in runner.view()["feedback_result"]["failing"] and len(fe.practice.nodes) >= 2
            page.get_by_text(re.compile(f"Showing practice scene {name}")).first.wait_for(timeout=10000)
            page.wait_for_timeout(800)
            page.screenshot(path=str(shots / "feedback_scene.png"))
            button(page, "Hide the scene").click()
            wait_for(lambda: fe.practice_scene_name() is None, 20, "the scene hidden", page)
            # the next condition (G) has no feedback: no panel, no meter
            runner.handle(R.Next())  # teaching -> survey
            for q in runner.view()["questions"]:
                runner.handle(R.SurveyAnswer(q["id"], q.get("low", 1) if q["kind"] == "likert" else "x"))
            runner.handle(R.Next())  # survey -> practice of G
            runner.handle(R.Next())  # -> teaching G
            assert runner.view()["condition"] == "G"
            button(page, "Create keyframe").click()
            wait_for(lambda: runner.view()["skill"]["keyframes"], 20, "a keyframe", page)
            page.wait_for_timeout(1500)
            assert page.get_by_text(re.compile("practice scenes")).filter(visible=True).count() == 0
            ctx.close()
    finally:
        live.close()
    run = SessionHistory.read(tmp_path / "sessions" / "P91").condition(1).teaching
    assert run.feedback_results[-1].n_ok == after
    assert [f.environment for f in run.feedback_looks] == [name]
