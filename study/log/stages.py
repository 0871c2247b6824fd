"""The stage fold: which stage of the session (practice, or one teaching run of a condition's task)
each record belongs to, decided once for every reader that draws a session (replay, export).

A stage is keyed `"<position>_<condition>_<task>"` (`"<condition>_<task>"` when no position is
known) for a condition's run and by the task alone for practice outside a condition. A record
names its stage by its `condition`, `task` and `position`; one that names only a condition takes
that condition's last stage (seeded from the start record's assignment: each condition's first
run); one that names neither, or a phase outside teaching (introduction, before_survey,
final_survey, done), stays in the stage before it.
"""

from __future__ import annotations

import dataclasses
from typing import Iterable

from study.log.records import PhaseRecord, Record, SessionRecord

#: phases that belong to no stage: the stage before them goes on
STAGELESS_PHASES = ("before_survey", "final_survey", "done", "introduction")


@dataclasses.dataclass(frozen=True)
class Stage:
    """One stage of a session: its key, task, condition (None for practice outside a condition)
    and position (the teaching run's place, 1-based; None when the log does not say)."""

    key: str
    task: str
    condition: str | None
    position: int | None


def first_runs(start: SessionRecord | None) -> dict[str, tuple[int, str]]:
    """Each condition's first teaching run, (position, task), from a start record's raw assignment
    (`runs` for crossed tasks: several runs per condition; else `order` with `tasks`)."""
    a = start.assignment if start is not None and isinstance(start.assignment, dict) else {}
    out: dict[str, tuple[int, str]] = {}
    order, tasks = a.get("order") or [], a.get("tasks") or []
    runs = a.get("runs") or (list(zip(order, tasks)) if isinstance(order, list) and isinstance(tasks, list) else [])
    for i, run in enumerate(runs if isinstance(runs, list) else []):
        if isinstance(run, (list, tuple)) and len(run) == 2 and isinstance(run[0], str):
            out.setdefault(run[0], (i + 1, run[1]))
    return out


def fold_stages(records: Iterable[Record], start: SessionRecord | None) -> list[Stage | None]:
    """The stage of each record, in order (None until the first record that names one)."""
    cond_task: dict[str, tuple[int | None, str]] = dict(first_runs(start))
    stage: Stage | None = None
    out: list[Stage | None] = []
    for r in records:
        stage = _next(r, stage, cond_task)
        out.append(stage)
    return out


def _next(r: Record, stage: Stage | None, cond_task: dict[str, tuple[int | None, str]]) -> Stage | None:
    cond, task, pos = getattr(r, "condition", None), getattr(r, "task", None), getattr(r, "position", None)
    pos = pos if isinstance(pos, int) and not isinstance(pos, bool) else None
    if isinstance(cond, str) and isinstance(task, str):
        if pos is None and cond in cond_task:
            pos = cond_task[cond][0]
        cond_task[cond] = (pos, task)
    elif isinstance(cond, str) and cond in cond_task:
        pos, task = cond_task[cond]
    elif not (cond is None and isinstance(task, str)):
        return stage
    if isinstance(r, PhaseRecord) and r.phase in STAGELESS_PHASES:
        return stage
    if isinstance(cond, str):
        key = f"{pos}_{cond}_{task}" if pos is not None else f"{cond}_{task}"
    else:
        key = task
    if stage is not None and stage.key == key:
        return stage
    return Stage(key, task, cond if isinstance(cond, str) else None, pos)
