"""The session's steps: introduction, the survey before the first condition (when the protocol has
one), then practice, teaching and survey per condition, then the final survey and the end.

A participant's steps follow from the protocol and the counterbalanced assignment: one teaching
run per (condition, task) of `Assignment.runs` (by_position: the task at position i is the
protocol's `tasks.order[i]`; crossed: every task in each condition; latin: the participant's
task order). A step's `position` is its teaching run's place in the session (1, 2, ...; for
by_position the condition's position, as before). A condition's practice comes before its first
run (`[practice] before = "condition"`) or before each (`"each_run"`); the after-condition survey
follows every teaching run, so each (condition, task) is rated on its own.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

from study import survey
from study.counterbalance import Assignment
from study.protocol import Protocol

PHASES = ("introduction", "before_survey", "practice", "teaching", "survey", "final_survey", "done")
TEACHING_PHASES = ("practice", "teaching")
#: before_survey: the protocol's surveys.before (e.g. demographics), once, before the first condition
SURVEY_PHASES = ("before_survey", "survey", "final_survey")
#: the protocol's instrument scope (Protocol.instruments) each survey phase asks
SURVEY_SCOPES = {"before_survey": "before", "survey": "condition", "final_survey": "final"}


@dataclasses.dataclass(frozen=True)
class Step:
    """One step of a session: its phase and, within a condition, the position (1-based), condition and task."""

    phase: str
    position: int | None = None
    condition: str | None = None
    task: str | None = None
    #: the final survey's: the conditions this participant had (the preference question offers them)
    conditions: tuple[str, ...] = ()


def build_steps(protocol: Protocol, order: "Sequence[str] | Assignment") -> list[Step]:
    """The steps of a session; `order` is an Assignment (its runs), or a condition order (by_position)."""
    if isinstance(order, Assignment):
        runs, order = order.runs, order.order
    else:
        runs = tuple((cid, protocol.tasks[i]) for i, cid in enumerate(order))
    steps = [Step("introduction")] + ([Step("before_survey")] if protocol.surveys_before else [])
    previous = None
    for i, (cid, task) in enumerate(runs):
        if cid != previous or protocol.practice_before == "each_run":
            steps.append(Step("practice", i + 1, cid, protocol.practice_task))
        previous = cid
        steps += [Step("teaching", i + 1, cid, task), Step("survey", i + 1, cid, task)]
    return steps + [Step("final_survey", conditions=tuple(order)), Step("done")]


def mode_of(protocol: Protocol, step: Step) -> str | None:
    """The teaching mode of the step's condition (kinesthetic, gui, kgui), None for a step without one."""
    return protocol.condition(step.condition).mode if step.condition else None


def questions_for(protocol: Protocol, step: Step) -> list[tuple[str, survey.Question]]:
    """(instrument name, question) of the survey at this step (after a condition, or the final one)."""
    if step.phase not in SURVEY_PHASES:
        return []
    scope = SURVEY_SCOPES[step.phase]
    return [(inst.name, q) for inst in protocol.instruments(scope, step.conditions or None)
            for q in inst.questions]
