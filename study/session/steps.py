"""The session's steps: introduction, the survey before the first condition (when the protocol has
one), then practice, teaching and survey per condition, then the final survey and the end.

A participant's steps follow from the protocol and the counterbalanced condition order; the
task at position i is the protocol's `tasks.order[i]`.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

from study import survey
from study.protocol import Protocol

PHASES = ("introduction", "before_survey", "practice", "teaching", "survey", "final_survey", "done")
TEACHING_PHASES = ("practice", "teaching")
#: before_survey: the protocol's surveys.before (e.g. demographics), once, before the first condition
SURVEY_PHASES = ("before_survey", "survey", "final_survey")
#: the protocol's instrument scope (Protocol.instruments) each survey phase asks
SURVEY_SCOPES = {"before_survey": "before", "survey": "condition", "final_survey": "final"}


@dataclasses.dataclass(frozen=True)
class Step:
    phase: str
    position: int | None = None
    condition: str | None = None
    task: str | None = None
    #: the final survey's: the conditions this participant had (the preference question offers them)
    conditions: tuple[str, ...] = ()


def build_steps(protocol: Protocol, order: Sequence[str]) -> list[Step]:
    steps = [Step("introduction")] + ([Step("before_survey")] if protocol.surveys_before else [])
    for i, cid in enumerate(order):
        task = protocol.tasks[i]
        steps += [Step("practice", i + 1, cid, protocol.practice_task), Step("teaching", i + 1, cid, task),
                  Step("survey", i + 1, cid, task)]
    return steps + [Step("final_survey", conditions=tuple(order)), Step("done")]


def mode_of(protocol: Protocol, step: Step) -> str | None:
    return protocol.condition(step.condition).mode if step.condition else None


def questions_for(protocol: Protocol, step: Step) -> list[tuple[str, survey.Question]]:
    """(instrument name, question) of the survey at this step (after a condition, or the final one)."""
    if step.phase not in SURVEY_PHASES:
        return []
    scope = SURVEY_SCOPES[step.phase]
    return [(inst.name, q) for inst in protocol.instruments(scope, step.conditions or None)
            for q in inst.questions]
