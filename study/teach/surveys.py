"""The protocol's questionnaires as forms in the participant's page.

One block per question (`view()["questions"]`): the question's text, its anchors, and buttons
(Likert scales of up to 11 points, choices), a slider with a Save button (longer scales such as
NASA-TLX's 0-100), or a text box with a Save button. Choices that are condition ids (the
preference question) are shown with the conditions' NAMES from the protocol and answered with
the id. Each answer goes to the runner (`SurveyAnswer`) at once; the block then shows it, and it
can still be changed until the experimenter moves on.
"""

from __future__ import annotations

from typing import Any, Callable

from study.teach.handles import remove_all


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
            shown = gui.add_markdown("*Not answered yet.*")
            self.answered[qid] = shown
            kind = q.get("kind")
            if kind == "likert":
                lo, hi, step = int(q.get("low", 1)), int(q.get("high", 7)), int(q.get("step", 1))
                labels = q.get("labels") or ["", ""]
                if labels and labels[0]:
                    gui.add_markdown(f"{lo} = {labels[0]}, {hi} = {labels[1]}")
                values = list(range(lo, hi + 1, step))
                if len(values) <= 11:
                    group = gui.add_button_group("Your answer", [str(v) for v in values])
                    group.on_click(lambda ev, qid=qid, shown=shown: self._send(
                        qid, int(ev.target.value), str(ev.target.value), shown) if ev.client_id is not None else None)
                else:
                    gui.add_markdown("Move the slider (or type a number), then press *Save this answer*: "
                                     "the answer counts once it is saved.")
                    slider = gui.add_slider("Your answer", lo, hi, step, lo + (hi - lo) // 2 // step * step)
                    save = gui.add_button("Save this answer")
                    save.on_click(lambda ev, qid=qid, slider=slider, shown=shown: self._send(
                        qid, int(slider.value), str(slider.value), shown))
            elif kind == "choice":
                choices = list(q.get("choices") or [])
                labels = [self.names.get(c, c) for c in choices]
                by_label = dict(zip(labels, choices))
                group = gui.add_button_group("Your answer", labels)
                group.on_click(lambda ev, qid=qid, shown=shown, by_label=by_label: self._send(
                    qid, by_label[ev.target.value], ev.target.value, shown) if ev.client_id is not None else None)
            else:
                gui.add_markdown("Type your answer, then press *Save this answer* (you may leave it blank).")
                text = gui.add_text("Your answer", "", multiline=True)
                save = gui.add_button("Save this answer")
                save.on_click(lambda ev, qid=qid, text=text, shown=shown: self._send(
                    qid, text.value.strip() or None, "saved" if text.value.strip() else "left blank", shown))
            gui.add_divider()

    def _send(self, qid: str, value, label: str, shown) -> None:
        if self.answer(qid, value):
            shown.content = f"Your answer: **{label}** (you can still change it)"

    def remove(self) -> None:
        remove_all(self.handles)
