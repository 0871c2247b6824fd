"""In a real headless browser (Debian's chromium, Playwright, 1280x800): a protocol of the
experimenter's own with short limits and the optional instruments. The participant's tab is
closed and reopened in practice (the new tab takes control and shows the skill as it was); the
protocol's warning arrives as a notification and in the banner, the lock ends teaching; the
NASA-TLX sliders and the SUS buttons are answered in the page, a few questions a page (the page
turned with More questions / Previous questions), and read back from the log.
Screenshots go to pytest's tmp_path (and, with CKF_SCREENSHOTS=DIR, to DIR)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from browser_util import Live, button, failure_screenshot, have_chromium, launch, open_tab, wait_for

pytestmark = [
    pytest.mark.browser, pytest.mark.slow,
    pytest.mark.skipif(not have_chromium(), reason="Debian's chromium is not at /usr/bin/chromium "
                                                   "(apt-get install -y chromium)"),
]
ROOT = Path(__file__).resolve().parent.parent
LIMIT_S, WARNING_S = 16, 8  # the protocol's: the warning 8 s before the lock
NO_SCROLL = ("() => { const v = document.querySelector('.ckf-banner').closest('.mantine-ScrollArea-viewport');"
             " return v.scrollHeight - v.clientHeight; }")


def short_protocol(tmp_path: Path) -> Path:
    text = (ROOT / "protocols" / "kurenkov2015.toml").read_text()
    for old, new in (("teaching_limit_s = 600", f"teaching_limit_s = {LIMIT_S}"),
                     ("warning_s = 540", f"warning_s = {WARNING_S}"),
                     ('after_condition = ["difficulty"]', 'after_condition = ["difficulty", "nasa_tlx", "sus"]')):
        assert old in text, old
        text = text.replace(old, new, 1)
    p = tmp_path / "short.toml"
    p.write_text(text)
    return p


def after(question: str, what: str) -> str:
    """XPath of the first `what` after the question's text (each question's controls follow it)."""
    return f"xpath=//*[normalize-space(text())={_lit(question)}]/following::{what}[1]"


def _lit(s: str) -> str:
    return "'" + s + "'" if "'" not in s else 'concat("' + s.replace('"', '", \'"\', "') + '")'


def test_surveys_warning_and_a_reopened_tab(tmp_path, monkeypatch):
    from playwright.sync_api import sync_playwright

    from study import runner as R
    from study.log import read_session
    from study.survey import INSTRUMENTS

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    shots = Path(os.environ.get("CKF_SCREENSHOTS") or tmp_path)
    runner = R.Runner(short_protocol(tmp_path), "P91", root=tmp_path / "sessions", order=["G", "K", "KG"],
                      preview="off")
    live = Live(runner)
    fe = live.fe
    page = None

    def shot(name):
        page.wait_for_timeout(400)
        page.screenshot(path=str(shots / f"teach_{name}.png"))

    def turn_to(question: str) -> None:
        """Turn the survey's pages (first back to the first) until the question is shown."""
        loc = page.get_by_text(question, exact=True)
        if loc.count() and loc.first.is_visible():
            return
        while button(page, "Previous questions").is_enabled():
            button(page, "Previous questions").click()
            page.wait_for_timeout(200)
        while not (loc.count() and loc.first.is_visible()):
            assert button(page, "More questions").is_enabled(), f"no page shows {question!r}"
            button(page, "More questions").click()
            page.wait_for_timeout(200)
        page.wait_for_timeout(300)
        assert page.evaluate(NO_SCROLL) <= 0, f"the page of {question!r} scrolls"  # all in view at 1280x800

    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp_path / "profile")
            page = open_tab(ctx, live.url, "text=Welcome")
            assert fe.act_experimenter(R.Next())[0]  # -> practice G
            # viser's "Software WebGL rendering detected" toast is not the participant's business
            assert page.locator("#webgl-software-rendering").count() <= 1
            assert not page.locator("#webgl-software-rendering").is_visible()
            button(page, "Create keyframe").wait_for(timeout=20000)
            button(page, "Create keyframe").click()
            wait_for(lambda: len(runner.skill.keyframes) == 1, 10, "a box", page)

            # the tab is closed and reopened: the new tab takes control, the box is still there
            first = fe.controller
            page.close()
            wait_for(lambda: fe.controller is None, 10, "the closed tab to let go")
            page = ctx.new_page()
            page.goto(live.url)
            page.get_by_role("button", name="Keyframe 1 · hand open").wait_for(timeout=60000)
            assert fe.controller is not None and fe.controller != first
            button(page, "Create keyframe").click()
            wait_for(lambda: len(runner.skill.keyframes) == 2, 10, "a box from the reopened tab", page)
            # (the log is flushed twice a second: wait for the second record, then check there are no more)
            wait_for(lambda: len(read_session(runner.folder).where("/teach/gui", event="created")) >= 2, 10,
                     "the reopened tab's box in the log")
            assert len(read_session(runner.folder).where("/teach/gui", event="created")) == 2

            # teaching: the protocol's warning (a notification and the banner), then the lock
            assert fe.act_experimenter(R.Next())[0]
            page.wait_for_selector("text=Please finish teaching", timeout=(WARNING_S + 10) * 1000)
            left = LIMIT_S - WARNING_S
            assert f"{left} seconds left" in page.inner_text("body")
            assert "Time is nearly up" in page.inner_text("body")
            shot("warning")
            wait_for(lambda: runner.phase == "survey", LIMIT_S + 10, "the lock", page)
            L = read_session(runner.folder)
            assert [m["event"] for m in L.channel("/timer") if m["event"] != "tick"] == ["warning", "locked"]

            # the survey: difficulty, NASA-TLX (sliders 0-100 in steps of 5, with Save), SUS (buttons)
            page.wait_for_selector("text=Mental demand", timeout=20000)
            wait_for(lambda: "Please finish teaching" not in page.inner_text("body"), 10,
                     "the warning gone with its teaching phase", page)
            page.locator(after(INSTRUMENTS["difficulty"].questions[0].text, "button[normalize-space(.)='5']")).click()
            expected = {"difficulty": 5}
            for i, q in enumerate(INSTRUMENTS["nasa_tlx"].questions):
                turn_to(q.text)
                slider = page.locator(after(q.text, "*[@role='slider']"))
                slider.scroll_into_view_if_needed()
                slider.focus()
                for _ in range(i + 1):  # 50 (the middle) + 5 per key press
                    page.keyboard.press("ArrowRight")
                page.locator(after(q.text, "button[normalize-space(.)='Save this answer']")).click()
                expected[q.id] = 50 + 5 * (i + 1)
                if i == 0:
                    wait_for(lambda: read_session(runner.folder).where("/survey", question_id=q.id), 10,
                             "the first TLX answer", page)
                    shot("survey_tlx")
            for i, q in enumerate(INSTRUMENTS["sus"].questions):
                turn_to(q.text)
                b = page.locator(after(q.text, f"button[normalize-space(.)='{1 + i % 5}']"))
                b.scroll_into_view_if_needed()
                b.click()
                expected[q.id] = 1 + i % 5
            wait_for(lambda: len(read_session(runner.folder).channel("/survey")) >= len(expected), 15,
                     "every answer in the log", page)
            page.locator(after(INSTRUMENTS["sus"].questions[-1].text, "*")).scroll_into_view_if_needed()
            shot("survey_sus")
            # every answer shown as saved, page by page (turning pages lost none)
            turn_to(INSTRUMENTS["difficulty"].questions[0].text)
            saved = page.inner_text("body").count("(you can still change it)")
            while button(page, "More questions").is_enabled():
                button(page, "More questions").click()
                page.wait_for_timeout(200)
                saved += page.inner_text("body").count("(you can still change it)")
            assert saved == len(expected)
            ctx.close()
    except Exception:
        failure_screenshot(page, tmp_path)
        raise
    finally:
        live.close()
    answers = {m["question_id"]: m["answer"] for m in read_session(runner.folder).channel("/survey")}
    assert answers == expected
