"""What the runner's parts see of it: a narrow port to act through, a read-only face to read.

The runner (study.session.phases) builds its parts and passes itself in; the parts name these
types, never `Runner`, so they do not import the phase machine (no import circle) and reach no
private of it. `SessionPort` is all live feedback may do to the session; `SessionState` is what
the view and live feedback read.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, Callable, ContextManager, Protocol

if TYPE_CHECKING:  # types only: none of these imports the runner
    from ckf.skill import Skill
    from study.log.records import Record
    from study.counterbalance import Assignment
    from study.protocol import Protocol as StudyProtocol
    from study.session.preview import Previewer
    from study.session.steps import Step
    from study.session.teaching.state import Teaching
    from study.session.timer import TeachingTimer
    from study.session.world import LiveWorld


@dataclasses.dataclass(frozen=True)
class SessionPort:
    """What a part running beside the event loop (live feedback's worker) may do to the session:
    write a log record, send a notice, hold the session's lock, and ask whether it is closed
    (then nothing may be written)."""

    log: Callable[[Record], Any]  # one record of study.log.records: the runner's log writer
    notify: Callable[[str, dict], None]  # (notice kind, data) to every subscribed front end
    lock: ContextManager[Any]  # the runner's lock: one event, tick or result at a time
    closed: Callable[[], bool]  # the log segment is closed: write nothing more


class SessionState(Protocol):
    """The runner's public state the view and live feedback read (study.session.phases.Runner)."""

    participant: str
    protocol: StudyProtocol
    assignment: Assignment
    step_i: int
    done: bool
    answers: dict[str, Any]
    teaching: Teaching | None
    timer: TeachingTimer
    previewer: Previewer
    world: LiveWorld
    feedback: Any  # study.session.feedback.FeedbackMonitor

    @property
    def step(self) -> Step: ...

    @property
    def skill(self) -> Skill | None: ...

    def mode(self, step: Step | None = None) -> str | None: ...

    def now(self) -> float: ...

    def elapsed(self, at: float | None = None) -> float: ...

    def subscribe(self, fn: Callable[[Any], None]) -> None: ...
