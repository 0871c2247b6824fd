"""The protocol's questionnaires as forms in the participant's page.

One block per question (`view()["questions"]`): the question's text, its anchors, and buttons
(Likert scales of up to 11 points, choices), a slider with a Save button (longer scales such as
NASA-TLX's 0-100), a text box with a Save button, or, for a number item (a protocol's own
instruments, e.g. age), a one-line box with a Save button (the runner checks the number and its
bounds; a refusal is the page's message). Choices that are condition ids (the preference
question) are shown with the conditions' NAMES from the protocol and answered with the id. Each
answer goes to the runner (`SurveyAnswer`) at once; the block then shows it, and it can still be
changed until the experimenter moves on.

A survey taller than the panel (`ONE_PAGE_PX`; `block_height` estimates each question's block
from measured heights) is shown a page at a time, with *Previous questions* / *More questions* buttons,
so every question's controls are on a 1280x800 screen without scrolling; answers are saved as
they are given, so turning a page loses none. The answers saved
before (`saved`: a reloaded tab, a resumed session) are shown as saved, and a text or number box
starts with its saved words.
"""

from __future__ import annotations

import html
from typing import Any, Callable

from study.teach.handles import remove_all

#: the panel's height for questions at 1280x800 (px): 680 px under the panel's title, less the
#: banner and the instructions (~100 px); with page buttons (~120 px) a page holds less
ONE_PAGE_PX = 560
PAGE_PX = 440
CHARS_PER_LINE = 48  # of a question's bold text in the 340-px panel


def block_height(q: dict) -> int:
    """A question block's height in px, as measured in chromium at 1280x800 (screenshots of
    tests/test_browser_own_instruments.py): the question's lines (20 px each) and its controls:
    Likert buttons with their anchors ~95, a choice's row of buttons ~65 (a second row past four
    options), a number box with Save ~130, a slider (NASA-TLX's 0-100) or a text area with Save
    ~175 (two sliders with the page buttons filled 659 of the panel's 680 px)."""
    lines = max(1, -(-len(str(q.get("text", ""))) // CHARS_PER_LINE))
    kind = q.get("kind")
    if kind == "likert":
        points = (int(q.get("high", 7)) - int(q.get("low", 1))) // max(1, int(q.get("step", 1))) + 1
        base = 95 if points <= 11 else 175
    elif kind == "choice":
        base = 65 + 35 * ((len(q.get("choices") or ()) - 1) // 4)
    else:
        base = {"number": 130}.get(kind, 175)
    return base + 20 * lines


def pages_of(questions: list[dict], one_page: int = ONE_PAGE_PX, page: int = PAGE_PX) -> list[list[int]]:
    """The questions' indices page by page: all on one page when they fit it, else in order, as
    many a page as fit beside the page buttons (at least one)."""
    heights = [block_height(q) for q in questions]
    if sum(heights) <= one_page:
        return [list(range(len(questions)))]
    pages: list[list[int]] = [[]]
    used = 0
    for i, h in enumerate(heights):
        if pages[-1] and used + h > page:
            pages.append([])
            used = 0
        pages[-1].append(i)
        used += h
    return pages


NOT_ANSWERED = ("<div style='padding:4px 8px;border-left:4px solid #adb5bd;color:#495057;font-size:0.875em'>"
                "<i>Not answered yet.</i></div>")


def chosen_style(group, index: int) -> str:
    """A <style> that fills in the pressed button of a viser button group (found by its label's
    `for`, the group's GUI id): an outlined button among outlined ones was hard to see."""
    uid = str(group._impl.uuid)  # noqa: SLF001 - viser renders it as the label's `for`
    return (f'<style>div:has(> .mantine-Flex-root label[for="{uid}"]) button:nth-child({int(index) + 1})'
            "{background:#198754 !important;color:#fff !important;border-color:#198754 !important;"
            "font-weight:700}</style>")


def answered_html(label: str) -> str:
    """The saved answer, as the log has it, in a green block that is seen at a glance."""
    return ("<div style='padding:6px 10px;border-radius:4px;background:#d1e7dd;border-left:6px solid #198754;"
            "font-size:0.95em;overflow-wrap:anywhere'>&#10004; Your answer: "
            f"<b>{html.escape(label)}</b>, saved <span style='color:#495057;font-size:0.9em'>(you can still "
            "change it)</span></div>")


class SurveyForm:
    """One survey's questions as page controls (Likert buttons, choices, numbers, text); each answer goes
    to the runner at once and is shown as saved."""

    def __init__(self, gui, questions: list[dict], names: dict[str, str], answer: Callable[[str, Any], bool],
                 saved: dict[str, Any] | None = None):
        """`names`: condition id -> name; `answer(question_id, value)` sends it (False: refused);
        `saved`: question id -> the answer saved already (shown as saved)."""
        self.gui = gui
        self.handles: list = []
        self.answered: dict[str, object] = {}
        self.names = names
        self.answer = answer
        self.saved = {k: v for k, v in (saved or {}).items() if v is not None}
        self.blocks: list = []
        self.page = 0
        for q in questions:
            self._question(q)
        self.page_of = pages_of(questions) if questions else [[]]
        self.pages = len(self.page_of)
        self.nav = None
        if self.pages > 1:
            self.nav_text = self._add(gui.add_markdown(""))
            self.b_prev = self._add(gui.add_button("Previous questions", color="gray"))
            self.b_more = self._add(gui.add_button("More questions"))
            self.b_prev.on_click(lambda ev: self.turn(-1))
            self.b_more.on_click(lambda ev: self.turn(+1))
        self.turn(0)

    def turn(self, by: int) -> None:
        """Show the page `by` pages on (answers given are saved already: nothing is lost)."""
        self.page = min(self.pages - 1, max(0, self.page + by))
        shown = self.page_of[self.page]
        for i, block in enumerate(self.blocks):
            block.visible = i in shown
        if self.pages > 1:
            n = len(self.blocks)
            which = f"{shown[0] + 1}-{shown[-1] + 1}" if len(shown) > 1 else f"{shown[0] + 1}"
            self.nav_text.content = (f"**Question{'s' if len(shown) > 1 else ''} {which} of {n}** (page {self.page + 1} of "
                                     f"{self.pages})" + ("" if self.page == self.pages - 1 else
                                                         ": press *More questions* for the rest."))
            self.b_prev.disabled = self.page == 0
            self.b_more.disabled = self.page == self.pages - 1

    def _add(self, h):
        self.handles.append(h)
        return h

    def _question(self, q: dict) -> None:
        gui = self.gui
        qid = q["id"]
        folder = self._add(gui.add_folder(None))
        self.blocks.append(folder)
        saved = self.saved.get(qid)
        chosen_at = None
        with folder:
            gui.add_markdown(f"**{q['text']}**")
            kind = q.get("kind")
            if kind == "likert":
                lo, hi, step = int(q.get("low", 1)), int(q.get("high", 7)), int(q.get("step", 1))
                labels = q.get("labels") or ["", ""]
                if labels and labels[0]:
                    gui.add_markdown(f"{lo} = {labels[0]}, {hi} = {labels[1]}")
                values = list(range(lo, hi + 1, step))
                if len(values) <= 11:
                    group = gui.add_button_group("Your answer", [str(v) for v in values])
                    if saved is not None and str(saved) in [str(v) for v in values]:
                        chosen_at = (group, [str(v) for v in values].index(str(saved)))
                    group.on_click(lambda ev, qid=qid, opts=[str(v) for v in values]: self._send(
                        qid, int(ev.target.value), str(ev.target.value), (ev.target, opts.index(ev.target.value)))
                        if ev.client_id is not None else None)
                else:
                    gui.add_markdown("Move the slider (or type a number), then press *Save this answer*: "
                                     "the answer counts once it is saved.")
                    start = int(saved) if isinstance(saved, (int, float)) else lo + (hi - lo) // 2 // step * step
                    slider = gui.add_slider("Your answer", lo, hi, step, start)
                    save = gui.add_button("Save this answer")
                    save.on_click(lambda ev, qid=qid, slider=slider: self._send(
                        qid, int(slider.value), str(slider.value)))
            elif kind == "choice":
                choices = list(q.get("choices") or [])
                labels = [self.names.get(c, c) for c in choices]
                by_label = dict(zip(labels, choices))
                group = gui.add_button_group("Your answer", labels)
                if saved is not None and saved in choices:
                    chosen_at = (group, choices.index(saved))
                group.on_click(lambda ev, qid=qid, by_label=by_label, labels=labels: self._send(
                    qid, by_label[ev.target.value], ev.target.value, (ev.target, labels.index(ev.target.value)))
                    if ev.client_id is not None else None)
            elif kind == "number":
                lo, hi = q.get("minimum"), q.get("maximum")
                span = (f" ({lo:g} to {hi:g})" if lo is not None and hi is not None else "")
                gui.add_markdown(f"Type a number{span}, then press *Save this answer*.")
                box = gui.add_text("Your answer", "" if saved is None else f"{saved:g}"
                                   if isinstance(saved, float) else str(saved))
                save = gui.add_button("Save this answer")
                save.on_click(lambda ev, qid=qid, box=box: self._save_number(qid, box.value))
            else:
                gui.add_markdown("Type your answer, then press *Save this answer* (you may leave it blank).")
                text = gui.add_text("Your answer", "" if saved is None else str(saved), multiline=True)
                save = gui.add_button("Save this answer")
                # the field's value when the click arrives: the page holds a click back until the
                # text's last keystroke has been sent (`layout.CLICK_AFTER_INPUT_SCRIPT`), and the
                # confirmation shows the words saved, so what the page says is what the log has
                save.on_click(lambda ev, qid=qid, text=text: self._save_text(qid, text.value))
            # under the controls: the answer as saved
            self.answered[qid] = gui.add_html(NOT_ANSWERED if saved is None else
                                              answered_html(self._label(q, saved))
                                              + (chosen_style(*chosen_at) if chosen_at else ""))
            gui.add_divider()

    def _label(self, q: dict, value: Any) -> str:
        """A saved answer as the page says it (a condition's name, a text in quotes)."""
        if q.get("kind") == "choice":
            return self.names.get(value, str(value))
        if q.get("kind") == "text":
            return f"“{value}”"
        return f"{value:g}" if isinstance(value, float) else str(value)

    def _save_number(self, qid: str, typed: str) -> None:
        value = typed.strip() or None
        self._send(qid, value, value if value else "left blank")

    def _save_text(self, qid: str, typed: str) -> None:
        value = typed.strip() or None
        self._send(qid, value, f"“{value}”" if value else "left blank")

    def _send(self, qid: str, value, label: str, chosen: tuple | None = None) -> None:
        """`chosen`: (button group, index of the button pressed), which is then filled in."""
        if self.answer(qid, value):
            self.answered[qid].content = answered_html(label) + (chosen_style(*chosen) if chosen else "")

    def remove(self) -> None:
        """Take the form's controls off the page."""
        remove_all(self.handles)
