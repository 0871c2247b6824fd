"""The protocol's questionnaires as forms in the participant's page.

One block per question (`view()["questions"]`): the question's text, its anchors, and buttons
(Likert scales of up to 11 points, choices), a slider with a Save button (longer scales such as
NASA-TLX's 0-100), or a text box with a Save button. Choices that are condition ids (the
preference question) are shown with the conditions' NAMES from the protocol and answered with
the id. Each answer goes to the runner (`SurveyAnswer`) at once; the block then shows it, and it
can still be changed until the experimenter moves on.
"""

from __future__ import annotations

import html
from typing import Any, Callable

from study.teach.handles import remove_all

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
    def __init__(self, gui, questions: list[dict], names: dict[str, str], answer: Callable[[str, Any], bool]):
        """`names`: condition id -> name; `answer(question_id, value)` sends it (False: refused)."""
        self.gui = gui
        self.handles: list = []
        self.answered: dict[str, object] = {}
        self.names = names
        self.answer = answer
        for q in questions:
            self._question(q)

    def _add(self, h):
        self.handles.append(h)
        return h

    def _question(self, q: dict) -> None:
        gui = self.gui
        qid = q["id"]
        folder = self._add(gui.add_folder(None))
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
                    group.on_click(lambda ev, qid=qid, opts=[str(v) for v in values]: self._send(
                        qid, int(ev.target.value), str(ev.target.value), (ev.target, opts.index(ev.target.value)))
                        if ev.client_id is not None else None)
                else:
                    gui.add_markdown("Move the slider (or type a number), then press *Save this answer*: "
                                     "the answer counts once it is saved.")
                    slider = gui.add_slider("Your answer", lo, hi, step, lo + (hi - lo) // 2 // step * step)
                    save = gui.add_button("Save this answer")
                    save.on_click(lambda ev, qid=qid, slider=slider: self._send(
                        qid, int(slider.value), str(slider.value)))
            elif kind == "choice":
                choices = list(q.get("choices") or [])
                labels = [self.names.get(c, c) for c in choices]
                by_label = dict(zip(labels, choices))
                group = gui.add_button_group("Your answer", labels)
                group.on_click(lambda ev, qid=qid, by_label=by_label, labels=labels: self._send(
                    qid, by_label[ev.target.value], ev.target.value, (ev.target, labels.index(ev.target.value)))
                    if ev.client_id is not None else None)
            else:
                gui.add_markdown("Type your answer, then press *Save this answer* (you may leave it blank).")
                text = gui.add_text("Your answer", "", multiline=True)
                save = gui.add_button("Save this answer")
                # the field's value when the click arrives: the page holds a click back until the
                # text's last keystroke has been sent (`layout.CLICK_AFTER_INPUT_SCRIPT`), and the
                # confirmation shows the words saved, so what the page says is what the log has
                save.on_click(lambda ev, qid=qid, text=text: self._save_text(qid, text.value))
            # under the controls: the answer as saved
            self.answered[qid] = gui.add_html(NOT_ANSWERED)
            gui.add_divider()

    def _save_text(self, qid: str, typed: str) -> None:
        value = typed.strip() or None
        self._send(qid, value, f"“{value}”" if value else "left blank")

    def _send(self, qid: str, value, label: str, chosen: tuple | None = None) -> None:
        """`chosen`: (button group, index of the button pressed), which is then filled in."""
        if self.answer(qid, value):
            self.answered[qid].content = answered_html(label) + (chosen_style(*chosen) if chosen else "")

    def remove(self) -> None:
        remove_all(self.handles)
