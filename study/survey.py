"""Questionnaires: the instruments a protocol can use, their questions, and answer validation.

Instruments (by name, as protocols list them):
- ``difficulty``  one 7-point Likert item after each condition (1 = very easy, 7 = very difficult)
- ``preference``  the paper's final question: which mode would you choose for another task
  (answer: a condition id of the protocol)
- ``comments``    the paper's free-form question on pros and cons of each mode
- ``nasa_tlx``    NASA Task Load Index, six subscales, 0-100 in steps of 5 (raw TLX), optional
- ``sus``         System Usability Scale, ten 5-point items (1 = strongly disagree), optional

A blank answer is logged as ``None``; `validate_answer` checks the rest.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence


@dataclasses.dataclass(frozen=True)
class Question:
    id: str
    text: str
    kind: str  # "likert" | "choice" | "text"
    low: int = 1
    high: int = 7
    step: int = 1
    labels: tuple[str, str] = ("", "")  # anchors of the low and high ends
    choices: tuple[str, ...] = ()  # for "choice"; "conditions" are filled in by the protocol

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["labels"] = list(self.labels)
        d["choices"] = list(self.choices)
        return d


@dataclasses.dataclass(frozen=True)
class Instrument:
    name: str
    title: str
    scope: str  # "condition" (after each condition), "final" (once, at the end) or "any"
    questions: tuple[Question, ...]
    optional: bool = False

    def with_choices(self, choices: Sequence[str]) -> "Instrument":
        qs = tuple(dataclasses.replace(q, choices=tuple(choices)) if q.kind == "choice" and not q.choices else q
                   for q in self.questions)
        return dataclasses.replace(self, questions=qs)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "title": self.title, "scope": self.scope, "optional": self.optional,
                "questions": [q.to_dict() for q in self.questions]}


PREFERENCE_QUESTION = ("If you had to teach another task to the robot, which mode of teaching "
                       "would you choose?")
COMMENTS_QUESTION = ("Based on your experience, comment on the pros and cons of each mode of "
                     "teaching for teaching skill constraints.")

_TLX = [
    ("mental", "Mental demand: how mentally demanding was the task?", ("very low", "very high")),
    ("physical", "Physical demand: how physically demanding was the task?", ("very low", "very high")),
    ("temporal", "Temporal demand: how hurried or rushed was the pace of the task?", ("very low", "very high")),
    ("performance", "Performance: how successful were you in accomplishing what you were asked to do?",
     ("perfect", "failure")),
    ("effort", "Effort: how hard did you have to work to accomplish your level of performance?",
     ("very low", "very high")),
    ("frustration", "Frustration: how insecure, discouraged, irritated, stressed and annoyed were you?",
     ("very low", "very high")),
]

_SUS = [
    "I think that I would like to use this system frequently.",
    "I found the system unnecessarily complex.",
    "I thought the system was easy to use.",
    "I think that I would need the support of a technical person to be able to use this system.",
    "I found the various functions in this system were well integrated.",
    "I thought there was too much inconsistency in this system.",
    "I would imagine that most people would learn to use this system very quickly.",
    "I found the system very cumbersome to use.",
    "I felt very confident using the system.",
    "I needed to learn a lot of things before I could get going with this system.",
]

INSTRUMENTS: dict[str, Instrument] = {
    "difficulty": Instrument("difficulty", "Difficulty", "condition", (
        Question("difficulty", "How difficult was it to teach the skill with this mode of teaching?",
                 "likert", 1, 7, 1, ("very easy", "very difficult")),)),
    "preference": Instrument("preference", "Preference", "final", (
        Question("preference", PREFERENCE_QUESTION, "choice"),)),
    "comments": Instrument("comments", "Comments", "final", (
        Question("comments", COMMENTS_QUESTION, "text"),)),
    "nasa_tlx": Instrument("nasa_tlx", "NASA Task Load Index (raw)", "condition", tuple(
        Question(f"tlx_{key}", text, "likert", 0, 100, 5, labels) for key, text, labels in _TLX),
        optional=True),
    "sus": Instrument("sus", "System Usability Scale", "condition", tuple(
        Question(f"sus_{i + 1}", text, "likert", 1, 5, 1, ("strongly disagree", "strongly agree"))
        for i, text in enumerate(_SUS)), optional=True),
}


def get_instrument(name: str, choices: Sequence[str] = ()) -> Instrument:
    try:
        inst = INSTRUMENTS[name]
    except KeyError:
        raise KeyError(f"unknown survey instrument {name!r}; known: {', '.join(INSTRUMENTS)}") from None
    return inst.with_choices(choices) if choices else inst


def validate_answer(question: Question, answer: Any) -> Any:
    """The answer normalised (int for Likert, str otherwise), or ValueError saying what is allowed."""
    if answer is None or (isinstance(answer, str) and answer.strip() == "" and question.kind != "text"):
        return None
    if question.kind == "likert":
        if isinstance(answer, bool):
            raise ValueError(f"{question.id}: expected a number from {question.low} to {question.high}")
        try:
            value = float(answer)
            if not math.isfinite(value):
                raise ValueError
        except (TypeError, ValueError):
            raise ValueError(f"{question.id}: expected a number from {question.low} to {question.high}, "
                             f"got {answer!r}") from None
        if value != int(value) or not question.low <= value <= question.high or (value - question.low) % question.step:
            raise ValueError(f"{question.id}: expected a whole number from {question.low} to {question.high}"
                             f"{' in steps of %d' % question.step if question.step != 1 else ''}, got {answer!r}")
        return int(value)
    if question.kind == "choice":
        if str(answer) not in question.choices:
            raise ValueError(f"{question.id}: expected one of {', '.join(question.choices)}, got {answer!r}")
        return str(answer)
    if question.kind == "text":
        text = str(answer)
        return text if text.strip() else None
    raise ValueError(f"{question.id}: unknown question kind {question.kind!r}")


def sus_score(answers: dict[str, int]) -> float | None:
    """The 0-100 SUS score from the ten answers (None if any is missing)."""
    vals = [answers.get(f"sus_{i}") for i in range(1, 11)]
    if any(v is None for v in vals):
        return None
    total = sum((v - 1) if i % 2 == 0 else (5 - v) for i, v in enumerate(vals))
    return total * 2.5
