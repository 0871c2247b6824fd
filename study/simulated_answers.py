"""How a simulated teacher answers the surveys: from what each of its teaching runs cost it.

`SurveyAnswers` keeps the per-run experience the teacher's actions add to (`Teacher` in
study.simulated: effort, previews, failed previews, time pressure, minutes) and turns it into
answers: the difficulty felt, NASA-TLX and SUS items, a protocol's own items, the preferred
condition and the final comments. It draws on the teacher's own random stream, in the order the
questions come, so a simulated session is the same whichever module answers.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from study import runner as R
from study.session import modes as teaching_modes
from study.session.view import View

#: Effort at which a condition feels 63 % of the way from the easiest to the hardest rating.
EFFORT_SCALE = 20.0
#: Comments a simulated teacher writes about each teaching mode it used: each mode's own
#: `simulated_comments` (study.session.modes), so any protocol's conditions get them; a condition's
#: comment is prefixed with its name when the protocol has two conditions of one mode.
COMMENTS = {name: list(m.simulated_comments) for name, m in teaching_modes.REGISTRY.items() if m.simulated_comments}


class SurveyAnswers:
    """One simulated teacher's answers, from its experience of each teaching run."""

    def __init__(self, params, rng: np.random.Generator, experience: dict[tuple, dict]):
        """`params`: the teacher's TeacherParams; `experience`: per (condition id, position), shared
        with the Teacher that fills it."""
        self.p, self.rng, self.experience = params, rng, experience

    def run(self, run: tuple) -> dict:
        """The experience of one teaching run, (condition id, position)."""
        return self.experience.setdefault(run, {"effort": 0.0, "previews": 0, "failed_previews": 0,
                                                "warned": False, "minutes": 0.0})

    def of(self, what) -> dict | None:
        """A run's experience (a (condition, position) key), or a condition's over its runs (an id;
        None when it had none): one run per condition (by_position) gives that run's numbers."""
        if isinstance(what, tuple):
            return self.experience.get(what) or self.run(what)
        runs = [e for (c, _), e in self.experience.items() if c == what]
        if not runs:
            return None
        return {"effort": sum((e["effort"] for e in runs), 0.0), "previews": sum(e["previews"] for e in runs),
                "failed_previews": sum(e["failed_previews"] for e in runs),
                "warned": any(e["warned"] for e in runs), "minutes": sum((e["minutes"] for e in runs), 0.0)}

    def item(self, q: dict, condition: tuple | None):
        """An answer to any other item (a protocol's own instruments): a Likert item after a condition
        reads as a positively worded view of it (agree more the easier it felt; a `reverse` item the
        other way), elsewhere anywhere on its scale; a choice any option, a number anywhere within
        its bounds (18-70 when open), a text a short remark."""
        kind = q["kind"]
        if kind == "likert":
            lo, hi, step = q["low"], q["high"], q["step"]
            if condition is None:
                return lo + int(self.rng.integers(0, (hi - lo) // step + 1)) * step
            felt = self.felt_difficulty(condition, 0, 1)
            agree = felt if q.get("reverse") else 1.0 - felt
            raw = lo + (hi - lo) * agree + self.rng.normal(0, 0.15 * (hi - lo))
            return int(lo + round((np.clip(raw, lo, hi) - lo) / step) * step)
        if kind == "choice":
            return str(self.rng.choice(q["choices"]))
        if kind == "number":
            lo = q.get("minimum") if q.get("minimum") is not None else 18
            hi = q.get("maximum") if q.get("maximum") is not None else max(lo, 70)
            lo_i, hi_i = int(np.ceil(lo)), int(np.floor(hi))
            return int(self.rng.integers(lo_i, hi_i + 1)) if hi_i >= lo_i else float(lo)
        return "It was fine."

    def workload(self, condition: tuple, q: dict) -> int:
        """A NASA-TLX or SUS item from the same experience as the difficulty rating: workload items
        (and SUS's negatively worded, even items) rise with the felt difficulty, SUS's positive items
        fall with it; TLX "performance" (perfect .. failure) follows the failed previews."""
        felt = self.felt_difficulty(condition, 0, 1)
        if q["id"] == "tlx_performance":
            e = self.of(condition)
            felt = min(1.0, 0.2 + 0.25 * e["failed_previews"] + (0.2 if e["warned"] else 0.0))
        if q["id"].startswith("sus_") and int(q["id"][4:]) % 2 == 1:
            felt = 1.0 - felt
        raw = q["low"] + (q["high"] - q["low"]) * felt + self.rng.normal(0, 0.1 * (q["high"] - q["low"]))
        steps = round((np.clip(raw, q["low"], q["high"]) - q["low"]) / q["step"])
        return int(q["low"] + steps * q["step"])

    def felt_difficulty(self, condition, low: int, high: int) -> float:
        """Difficulty felt: saturates with the effort spent, plus failed previews and time pressure;
        of a run ((condition, position)) or of a condition's runs together (its id)."""
        e = self.of(condition)
        felt = 1.0 - np.exp(-e["effort"] / EFFORT_SCALE) + 0.1 * e["failed_previews"] + (0.15 if e["warned"] else 0.0)
        return low + (high - low) * float(np.clip(felt, 0.0, 1.0))

    def preferred(self, choices: list[str], protocol) -> str:
        """The condition this teacher would choose again: the least difficult, weighed against how
        sure the teacher is the robot learned the right thing (seeing the skill and a preview succeed)."""
        modes = {c.id: teaching_modes.get(c.mode) for c in protocol.conditions}

        def utility(c: str) -> float:
            e = self.of(c)
            if e is None:
                return -np.inf
            sure = 0.0
            if c in modes and modes[c].edits:  # the skill was shown; previews tell whether it works
                sure = 0.15 + 0.1 * min(2, e["previews"] - e["failed_previews"])
            return -self.felt_difficulty(c, 0, 1) + sure + self.rng.normal(0, 0.25)
        return str(max(choices, key=utility))

    def comments(self, protocol, had: tuple[str, ...] | None = None) -> str:
        """The final comments: one per condition the participant had (`had`: its assigned order;
        in a between or mixed design a subset of the protocol's), in the protocol's order."""
        modes = [c.mode for c in protocol.conditions]
        picks = []
        for c in protocol.conditions:
            if had is not None and c.id not in had:
                continue
            if c.mode in COMMENTS:
                text = str(self.rng.choice(COMMENTS[c.mode]))
                picks.append(f"{c.name}: {text}" if modes.count(c.mode) > 1 else text)
        return " ".join(picks)

    def survey(self, runner: R.Runner, v: View, wait: Callable[[R.Runner, float], None]) -> None:
        """Answer a survey after a teaching run (`wait`: the teacher's time per answer), then go on."""
        run = (v.condition, v.position) if v.condition is not None else None

        def answer(q: dict):
            if q["kind"] != "likert":
                return self.item(q, run)
            if q["instrument"] == "difficulty":
                val = self.felt_difficulty(run, q["low"], q["high"])
                return int(np.clip(round(val + self.rng.normal(0, 0.7)), q["low"], q["high"]))
            if q["instrument"] in ("nasa_tlx", "sus"):
                return self.workload(run, q)
            return self.item(q, run)
        self._answer_all(runner, v, wait, answer, 10)

    def final(self, runner: R.Runner, v: View, wait: Callable[[R.Runner, float], None]) -> None:
        """Answer the final survey (preference, comments, the protocol's own items), then go on."""
        def answer(q: dict):
            if q["kind"] == "choice" and q["instrument"] == "preference":
                pref = self.p.preference
                return pref if pref in q["choices"] else self.preferred(q["choices"], runner.protocol)
            if q["kind"] == "text" and q["instrument"] == "comments":
                return self.comments(runner.protocol, tuple(runner.assignment.order))
            return self.item(q, None)
        self._answer_all(runner, v, wait, answer, 40)

    @staticmethod
    def _answer_all(runner: R.Runner, v: View, wait: Callable[[R.Runner, float], None], answer: Callable,
                    think_s: float) -> None:
        """Each unanswered question of the page: its answer drawn, `think_s` spent, sent; then Next."""
        for q in v.questions:
            if q["id"] in v.answers:
                continue
            ans = answer(q)
            wait(runner, think_s)
            runner.handle(R.SurveyAnswer(q["id"], ans))
        wait(runner, 5)
        runner.handle(R.Next())
