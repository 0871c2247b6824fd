"""What a study protocol is, once read: its conditions, tasks, timing, surveys and between-subjects
factor (`Protocol`, `Condition`, `Level`, `BetweenFactor`), the vocabularies a protocol chooses from
(modes, tasks, counterbalancing, task assignment, feedback) and how a problem of a file is named
(`Issue`, `ProtocolError`). Apart from reading and checking a TOML file (`study.protocol`) so the
model can be read, and imported, on its own."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from study import survey
from study.errors import StudyError
from study.session.modes import REGISTRY as _TEACHING_MODES

#: The teaching modes a condition may name: the registered ones (study/session/modes/), so a new
#: mode is its module there, never an edit here
MODES = tuple(_TEACHING_MODES)
#: The study's tasks (ckf.tasks builds their scenes); used when ckf.tasks is not importable.
KNOWN_TASKS = ("practice", "platter", "pour", "box")
COUNTERBALANCE_METHODS = ("auto", "full", "latin")
#: How tasks meet conditions (`[tasks] assignment`, issue 23): "by_position" (position i teaches
#: tasks.order[i], the paper's design), "crossed" (every condition teaches every task, the task
#: order counterbalanced) or "latin" (one task per condition, counterbalanced apart from the
#: condition order).
TASK_ASSIGNMENTS = ("by_position", "crossed", "latin")
#: When a condition's practice comes (`[practice] before`): before its first teaching run, or before each.
PRACTICE_BEFORE = ("condition", "each_run")
DEFAULT_PROTOCOL = Path(__file__).resolve().parent.parent / "protocols" / "kurenkov2015.toml"
#: Live feedback a condition can show while teaching (issue 13): none, or the training-scene robustness.
FEEDBACK = ("none", "robustness")


@dataclasses.dataclass(frozen=True)
class Issue:
    """One problem of a protocol file: its line (None when it has none), the field's path and what to fix."""

    line: int | None
    field: str
    message: str

    def __str__(self) -> str:
        where = f"line {self.line}" if self.line else "(no line)"
        return f"{where}: {self.field}: {self.message}"


class ProtocolError(StudyError, ValueError):
    """A protocol that cannot be run: `issues` lists every problem found, the message names the file."""

    def __init__(self, path: str, issues: list[Issue]):
        self.path, self.issues = path, issues
        super().__init__(f"{path}: {len(issues)} problem(s):\n" + "\n".join(f"  {path}:{i}" for i in issues))


@dataclasses.dataclass(frozen=True)
class Condition:
    """One condition of the study: its id (as logged), display name, teaching mode (one of MODES),
    the participant's texts, its live feedback and the learning method."""

    id: str
    name: str
    mode: str  # "kinesthetic" | "gui" | "kgui"
    description: str = ""
    instructions: str = ""
    feedback: str = "none"  # one of FEEDBACK: what the teaching page shows after each edit
    #: the ckf.learn method that learns the skill from demonstrations (kinesthetic and kgui
    #: conditions): "paper", or e.g. "multi_orientation" (several orientations per c-keyframe)
    learn_method: str = "paper"


@dataclasses.dataclass(frozen=True)
class Level:
    """One level of a between-subjects factor: id, display name and the conditions its participants get."""

    id: str
    name: str
    conditions: tuple[str, ...] = ()  # the conditions this level's participants get; () = all


@dataclasses.dataclass(frozen=True)
class BetweenFactor:
    """A between-subjects factor (`[between]`): each participant is assigned one level, balanced."""

    factor: str                  # the column the analysis names it by, e.g. "group"
    levels: tuple[Level, ...]
    measured: bool = False       # the experimenter records each participant's level (--level)

    @property
    def level_ids(self) -> tuple[str, ...]:
        """The levels' ids, in the protocol's order."""
        return tuple(lv.id for lv in self.levels)

    def level(self, lid: str) -> Level:
        """The level with id `lid`; KeyError naming the factor's levels if there is none."""
        for lv in self.levels:
            if lv.id == lid:
                return lv
        raise KeyError(f"no level {lid!r} of the between-subjects factor {self.factor!r} (levels: "
                       f"{', '.join(self.level_ids)})")


@dataclasses.dataclass(frozen=True)
class Protocol:
    """A validated study protocol (load_protocol / parse_protocol): conditions, tasks, counterbalancing,
    the practice, the timing (seconds), the surveys and the optional between-subjects factor.
    `raw` is the TOML as parsed (what the session log stores), `sha256` the file text's hash."""

    name: str
    title: str
    participants: int | None
    introduction: str
    conditions: tuple[Condition, ...]
    tasks: tuple[str, ...]
    task_descriptions: dict
    counterbalance_method: str
    counterbalance_seed: int
    practice_task: str
    practice_description: str
    practice_timed: bool
    practice_instructions: dict
    teaching_limit_s: float
    warning_s: float
    tick_s: float
    surveys_after_condition: tuple[str, ...]
    surveys_final: tuple[str, ...]
    raw: dict
    path: str = ""
    sha256: str = ""
    between: BetweenFactor | None = None
    #: surveys.before (asked once before the first condition: own instruments, e.g. demographics)
    surveys_before: tuple[str, ...] = ()
    #: the protocol's own instruments ([[instruments]]), by id
    own_instruments: dict = dataclasses.field(default_factory=dict)
    #: [surveys.wording]: the built-in questions' words the protocol gives (difficulty, preference, comments)
    wording: dict = dataclasses.field(default_factory=dict)
    task_assignment: str = "by_position"   # one of TASK_ASSIGNMENTS
    practice_before: str = "condition"     # one of PRACTICE_BEFORE

    @property
    def task_crossed(self) -> bool:
        """Whether task is a factor apart from position (crossed or latin): the analysis models it."""
        return self.task_assignment != "by_position"

    @property
    def condition_ids(self) -> tuple[str, ...]:
        """The conditions' ids, in the protocol's order."""
        return tuple(c.id for c in self.conditions)

    def conditions_for(self, level: str | None) -> tuple[str, ...]:
        """The condition ids a participant of this between-subjects level gets (all without one)."""
        if level is None or self.between is None or level not in self.between.level_ids:
            return self.condition_ids
        return self.between.level(level).conditions or self.condition_ids

    @property
    def conditions_per_participant(self) -> int:
        """How many conditions (hence teaching positions) the largest level's participants get."""
        if self.between is None:
            return len(self.conditions)
        return max(len(self.conditions_for(lv)) for lv in self.between.level_ids)

    @property
    def design_kind(self) -> str:
        """"within", "mixed" (a between factor, two or more conditions each) or "between"."""
        return design_kind(self.condition_ids, self.between)

    def condition(self, cid: str) -> Condition:
        """The condition with id `cid`; KeyError if the protocol has none."""
        for c in self.conditions:
            if c.id == cid:
                return c
        raise KeyError(f"protocol {self.name!r} has no condition {cid!r}")

    def instruments(self, scope: str, conditions: tuple[str, ...] | None = None) -> list[survey.Instrument]:
        """The instruments of a survey ("before", "condition" or "final"); a choice among conditions
        offers `conditions` (the ones the participant had; default all). Built-in questions come in
        the protocol's words (`question_wording`)."""
        names = {"before": self.surveys_before, "condition": self.surveys_after_condition}.get(scope,
                                                                                              self.surveys_final)
        words = self.question_wording
        return [self.own_instruments[n] if n in self.own_instruments
                else survey.worded(survey.get_instrument(n, conditions or self.condition_ids), words.get(n))
                for n in names]

    def instrument(self, name: str) -> survey.Instrument:
        """An instrument the protocol can ask, own or built in (in the protocol's words)."""
        if name in self.own_instruments:
            return self.own_instruments[name]
        return survey.worded(survey.get_instrument(name, self.condition_ids), self.question_wording.get(name))

    @property
    def all_instruments(self) -> tuple[str, ...]:
        """Every instrument the protocol asks: before, after each condition, final."""
        return self.surveys_before + self.surveys_after_condition + self.surveys_final

    @property
    def question_wording(self) -> dict[str, str]:
        """The built-in questions' words: [surveys.wording], else today's words unless two conditions
        share a teaching mode (then words that do not say "mode of teaching")."""
        return {**survey.default_wording([c.mode for c in self.conditions]), **self.wording}

    def to_dict(self) -> dict:
        """The TOML as parsed (`raw`): what a session log records and protocol_from_dict reads back."""
        return self.raw


def design_kind(condition_ids: tuple[str, ...], between: BetweenFactor | None) -> str:
    """"within" (no between factor), "between" (each level one condition) or "mixed"."""
    if between is None:
        return "within"
    sizes = [len(lv.conditions or condition_ids) for lv in between.levels]
    return "between" if max(sizes) == 1 else "mixed"


def known_tasks() -> tuple[str, ...]:
    """The task names a protocol may use: ckf.tasks' registry when it has one, else KNOWN_TASKS."""
    try:  # the robot engineer's registry, when present
        from ckf import tasks as _tasks  # type: ignore
        names = getattr(_tasks, "TASKS", None) or getattr(_tasks, "TASK_NAMES", None)
        if names:
            return tuple(sorted(set(names) | set(KNOWN_TASKS)))
    except Exception:
        pass
    return KNOWN_TASKS
