"""Questionnaires: the instruments a protocol can use, their questions, and answer validation.

Instruments (by name, as protocols list them):
- ``difficulty``  one 7-point Likert item after each condition (1 = very easy, 7 = very difficult)
- ``preference``  the paper's final question: which mode would you choose for another task
  (answer: a condition id of the protocol)
- ``comments``    the paper's free-form question on pros and cons of each mode
- ``nasa_tlx``    NASA Task Load Index, six subscales, 0-100 in steps of 5 (raw TLX), optional
- ``sus``         System Usability Scale, ten 5-point items (1 = strongly disagree), optional

A protocol may define its own instruments (`[[instruments]]`, parsed by `study.protocol` into
`Instrument`s with `own=True`): items of kind likert (``points`` from 1, ``anchors``, ``reverse``),
choice (``options``), text, or number (optional ``min`` / ``max``). The built-in single questions'
words (difficulty, preference, comments) can be replaced by the protocol (`[surveys.wording]`);
`default_wording` keeps today's words unless two conditions share a teaching mode, where
"mode of teaching" would not tell them apart.

A blank answer is logged as ``None``; `validate_answer` checks the rest.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence


@dataclasses.dataclass(frozen=True)
class Question:
    """One survey question: id (the tidy table's column), its words and kind (likert, choice, text, number),
    the Likert range and anchors, the choices, and a number item's bounds."""

    id: str
    text: str
    kind: str  # "likert" | "choice" | "text" | "number"
    low: int = 1
    high: int = 7
    step: int = 1
    labels: tuple[str, str] = ("", "")  # anchors of the low and high ends
    choices: tuple[str, ...] = ()  # for "choice"; "conditions" are filled in by the protocol
    #: a Likert item worded the other way: its instrument's score counts it as low + high - answer
    reverse: bool = False
    #: a number item's bounds (None: open)
    minimum: float | None = None
    maximum: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The question as a plain JSON-ready dict (lists for the anchors and choices)."""
        d = dataclasses.asdict(self)
        d["labels"] = list(self.labels)
        d["choices"] = list(self.choices)
        return d


@dataclasses.dataclass(frozen=True)
class Instrument:
    """A named questionnaire (difficulty, preference, nasa_tlx, sus, or the protocol's own) and when it is
    asked: after each condition, at the end, or either."""

    name: str
    title: str
    scope: str  # "condition" (after each condition), "final" (once, at the end) or "any"
    questions: tuple[Question, ...]
    optional: bool = False
    own: bool = False  # defined by the protocol (`[[instruments]]`), not built in

    @property
    def likert_items(self) -> tuple[Question, ...]:
        """The Likert questions (the ones an own instrument's score averages)."""
        return tuple(q for q in self.questions if q.kind == "likert")

    def with_choices(self, choices: Sequence[str]) -> "Instrument":
        """A copy whose choice questions without choices offer `choices` (e.g. the participant's conditions)."""
        qs = tuple(dataclasses.replace(q, choices=tuple(choices)) if q.kind == "choice" and not q.choices else q
                   for q in self.questions)
        return dataclasses.replace(self, questions=qs)

    def to_dict(self) -> dict[str, Any]:
        """The instrument and its questions as a plain JSON-ready dict."""
        return {"name": self.name, "title": self.title, "scope": self.scope, "optional": self.optional,
                "own": self.own, "questions": [q.to_dict() for q in self.questions]}


#: the protocol's item kinds (`[[instruments.items]] kind`)
ITEM_KINDS = ("likert", "choice", "text", "number")


def scale_score(inst: Instrument, answers: dict[str, Any]) -> float | None:
    """An own instrument's score: the mean of its Likert items, reverse items reversed
    (low + high - answer); None when an item is blank or not a number (no partial scores)."""
    vals = []
    for q in inst.likert_items:
        v = answers.get(q.id)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            return None
        vals.append(q.low + q.high - v if q.reverse else v)
    return sum(vals) / len(vals) if vals else None


PREFERENCE_QUESTION = ("If you had to teach another task to the robot, which mode of teaching "
                       "would you choose?")
COMMENTS_QUESTION = ("Based on your experience, comment on the pros and cons of each mode of "
                     "teaching for teaching skill constraints.")
DIFFICULTY_QUESTION = "How difficult was it to teach the skill with this mode of teaching?"
#: the same questions for conditions that share a teaching mode (they differ in something else,
#: e.g. feedback): "mode of teaching" would not tell them apart
SHARED_MODE_WORDING = {
    "difficulty": "How difficult was it to teach the skill this way?",
    "preference": "If you had to teach another task to the robot, which of these ways of teaching would "
                  "you choose?",
    "comments": "Based on your experience, comment on the pros and cons of each way of teaching you used "
                "for teaching skill constraints.",
}
#: the built-in instruments whose one question a protocol may word (`[surveys.wording]`)
WORDABLE = ("difficulty", "preference", "comments")


def default_wording(modes: Sequence[str]) -> dict[str, str]:
    """The built-in questions' words for conditions of these teaching modes: today's words when
    every condition has its own mode, else words that do not say "mode of teaching"."""
    if len(set(modes)) == len(modes):
        return {"difficulty": DIFFICULTY_QUESTION, "preference": PREFERENCE_QUESTION,
                "comments": COMMENTS_QUESTION}
    return dict(SHARED_MODE_WORDING)


def worded(inst: Instrument, text: str | None) -> Instrument:
    """A one-question built-in instrument with its question in the protocol's words."""
    if not text or len(inst.questions) != 1 or inst.questions[0].text == text:
        return inst
    return dataclasses.replace(inst, questions=(dataclasses.replace(inst.questions[0], text=text),))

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
        Question("difficulty", DIFFICULTY_QUESTION, "likert", 1, 7, 1, ("very easy", "very difficult")),)),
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
    """A built-in instrument by name (choice questions offering `choices`); KeyError naming the known ones."""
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
    if question.kind == "number":
        return _number(question, answer)
    raise ValueError(f"{question.id}: unknown question kind {question.kind!r}")


def _number(question: Question, answer: Any) -> int | float:
    """A number item's answer: a finite number within its bounds (a whole number stays an int)."""
    lo, hi = question.minimum, question.maximum
    span = (f" from {lo:g} to {hi:g}" if lo is not None and hi is not None else f" of at least {lo:g}"
            if lo is not None else f" of at most {hi:g}" if hi is not None else "")
    if isinstance(answer, bool):
        raise ValueError(f"{question.id}: expected a number{span}")
    try:
        value = float(str(answer).strip()) if isinstance(answer, str) else float(answer)
        if not math.isfinite(value):
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{question.id}: expected a number{span}, got {answer!r}") from None
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ValueError(f"{question.id}: expected a number{span}, got {answer!r}")
    return int(value) if value == int(value) and abs(value) < 2 ** 53 else value


def sus_score(answers: dict[str, int]) -> float | None:
    """The 0-100 SUS score from the ten answers (None if any is missing)."""
    vals = [answers.get(f"sus_{i}") for i in range(1, 11)]
    if any(v is None for v in vals):
        return None
    total = sum((v - 1) if i % 2 == 0 else (5 - v) for i, v in enumerate(vals))
    return total * 2.5
