"""A protocol's own questionnaires in the participant's page, in real headless chromium (Playwright)
at 1280x800: the demographics before the first condition (a number typed and saved, a choice, a
Likert item) answered by clicks, kept on a reload; an after-condition survey of five questions
shown a page at a time, every control in view without scrolling, no answer lost by turning pages.
Screenshots go to pytest's tmp_path (and, with CKF_SCREENSHOTS=DIR, to DIR)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from browser_util import REACHABLE_BUTTONS, Live, button, failure_screenshot, have_chromium, launch, open_tab, wait_for

pytestmark = [
    pytest.mark.browser, pytest.mark.slow,
    pytest.mark.skipif(not have_chromium(), reason="Debian's chromium is not at /usr/bin/chromium"),
]
ROOT = Path(__file__).resolve().parent.parent
NO_SCROLL = ("() => { const v = document.querySelector('.ckf-banner').closest('.mantine-ScrollArea-viewport');"
             " return v.scrollHeight - v.clientHeight; }")


def test_demographics_and_a_paged_own_survey_in_the_browser(tmp_path, monkeypatch):
    from playwright.sync_api import sync_playwright

    from study import runner as R
    from study.log import SessionHistory
    from study.protocol import load_protocol

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    shots = Path(os.environ.get("CKF_SCREENSHOTS") or tmp_path)
    runner = R.Runner(load_protocol(ROOT / "protocols" / "own-questionnaire.toml"), "P93",
                      root=tmp_path / "sessions", order=["G", "K"], preview="off")
    live = Live(runner)
    page = None

    def in_view(name: str) -> None:
        page.wait_for_timeout(500)
        page.screenshot(path=str(shots / f"teach_{name}_1280x800.png"))
        lost = [b["label"] for b in page.evaluate(REACHABLE_BUTTONS) if not b["reachable"]]
        assert not lost, f"{name}: out of reach {lost}"
        assert page.evaluate(NO_SCROLL) <= 0, f"{name}: the panel scrolls"

    def answers() -> dict:
        return runner.view()["answers"]

    try:
        with sync_playwright() as pw:
            ctx = launch(pw, tmp_path / "profile")
            page = open_tab(ctx, live.url, "text=Welcome")
            assert live.fe.act_experimenter(R.Next())[0]
            page.wait_for_selector("text=How old are you (in years)?", timeout=20000)
            assert "First questions" in page.inner_text("body")
            in_view("before_survey")

            box = page.get_by_role("textbox").first
            box.fill("200")
            button(page, "Save this answer").click()
            page.wait_for_selector("text=expected a number from 16 to 100", timeout=10000)  # refused, said why
            assert "age" not in answers()
            box.fill("34")
            button(page, "Save this answer").click()
            wait_for(lambda: answers().get("age") == 34, 10, "the age saved", page)
            button(page, "prefer not to say").click()
            wait_for(lambda: answers().get("gender") == "prefer not to say", 10, "the gender saved", page)
            button(page, "4").click()
            wait_for(lambda: answers().get("robot_experience") == 4, 10, "the experience saved", page)
            page.wait_for_selector("text=Your answer: 34", timeout=10000)

            page.reload()  # a reload keeps what was saved, and shows it
            page.wait_for_selector("text=How old are you (in years)?", timeout=60000)
            text = page.inner_text("body")
            for saved in ("Your answer: 34", "Your answer: prefer not to say", "Your answer: 4"):
                assert saved in text, saved
            assert page.get_by_role("textbox").first.input_value() == "34"
            in_view("before_survey_reloaded")

            for _ in range(3):  # to practice, teaching and the survey of the first condition (G)
                assert live.fe.act_experimenter(R.Next())[0]
                page.wait_for_timeout(300)
            wait_for(lambda: runner.phase == "survey", 20, "the survey", page)
            page.wait_for_selector("text=Questions 1-3 of 5", timeout=20000)
            in_view("survey_page1")
            page.get_by_role("button", name="5", exact=True).nth(1).click()  # trust_works (2nd question)
            wait_for(lambda: answers().get("trust_works") == 5, 10, "trust_works saved", page)
            button(page, "More questions").click()
            page.wait_for_selector("text=Questions 4-5 of 5", timeout=10000)
            page.wait_for_selector("text=I would want to check every move", timeout=10000)
            in_view("survey_page2")
            page.get_by_role("button", name="2", exact=True).first.click()  # trust_check
            wait_for(lambda: answers().get("trust_check") == 2, 10, "trust_check saved", page)
            button(page, "Previous questions").click()
            page.wait_for_selector("text=Questions 1-3 of 5", timeout=10000)
            assert "Your answer: 5" in page.inner_text("body")  # the first page's answer is still there
            assert answers()["trust_works"] == 5 and answers()["trust_check"] == 2
    except BaseException:
        failure_screenshot(page, tmp_path)
        raise
    finally:
        live.close()
    h = SessionHistory.read(tmp_path / "sessions" / "P93")
    assert h.before_survey.by_instrument["demographics"] == {"age": 34, "gender": "prefer not to say",
                                                             "robot_experience": 4}
    assert h.condition("G").survey.by_instrument["trust"] == {"trust_works": 5, "trust_check": 2}
