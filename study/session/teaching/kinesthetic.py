"""Kinesthetic teaching: demonstrations of keyframes, as a pure state machine.

`apply(state, event)` returns the new `Demonstrations` and the /teach/kinesthetic records to
log, or raises EventRejected and changes nothing. Demonstration indices count every
demonstration started (discarded ones too) and are never reused. Learning the skill from the
completed demonstrations (`learn`) is the one impure step; the runner calls it when an outcome
says a demonstration ended.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

from ckf.skill import Skill
from study.session.events import (DemonstrationDiscarded, DemonstrationEnded, DemonstrationStarted, EventRejected,
                                  HandToggled, KeyframeRecorded, finite)

HANDS = ("open", "closed")


@dataclasses.dataclass(frozen=True)
class Demonstrations:
    """Kinesthetic teaching's state: the completed demonstrations' keyframes, the one in progress,
    how many were started (the next index), and the hand."""

    done: tuple[tuple[dict, ...], ...] = ()  # completed demonstrations: keyframe dicts
    current: tuple[dict, ...] | None = None  # the one in progress
    counter: int = 0  # demonstrations started so far
    hand: str = "open"

    @property
    def current_index(self) -> int | None:
        """The index of the demonstration in progress, or None."""
        return self.counter - 1 if self.current is not None else None


@dataclasses.dataclass(frozen=True)
class KinRecord:
    """One /teach/kinesthetic record: the event, the demonstration it belongs to, its fields."""

    event: str
    demonstration: int | None
    fields: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Outcome:
    """What a kinesthetic event did: the new state, the /teach/kinesthetic records to log, and whether a
    demonstration was completed (the skill is then learned again)."""

    state: Demonstrations
    records: tuple[KinRecord, ...]
    ended: bool = False  # a demonstration was completed: learn the skill again


def _start(s: Demonstrations) -> tuple[Demonstrations, KinRecord]:
    s = dataclasses.replace(s, current=(), counter=s.counter + 1)
    return s, KinRecord("demonstration_started", s.current_index)


def _started(s: Demonstrations, ev: DemonstrationStarted) -> Outcome:
    if s.current is not None:
        raise EventRejected("a demonstration is already in progress")
    s, rec = _start(s)
    return Outcome(s, (rec,))


def _hand_of(value: Any) -> str:
    if value not in HANDS:
        raise EventRejected(f"hand must be 'open' or 'closed', got {value!r}")
    return value


def _keyframe(s: Demonstrations, ev: KeyframeRecorded) -> Outcome:
    hand = _hand_of(ev.hand or s.hand)
    kf = {"position": finite(ev.position, "keyframe position", 3),
          "orientation": finite(ev.orientation, "keyframe orientation (w-x-y-z)", 4), "hand": hand}
    qpos = finite(ev.qpos, "qpos") if ev.qpos is not None else None
    records = []
    if s.current is None:  # the first keyframe starts a demonstration (once it is known to be good)
        s, rec = _start(s)
        records.append(rec)
    s = dataclasses.replace(s, current=s.current + (kf,))
    records.append(KinRecord("keyframe_recorded", s.current_index, {"keyframe": kf, "qpos": qpos, "hand": hand}))
    return Outcome(s, tuple(records))


def _ended(s: Demonstrations, ev: DemonstrationEnded) -> Outcome:
    if s.current is None:
        raise EventRejected("no demonstration in progress")
    rec = KinRecord("demonstration_ended", s.current_index, {"keyframes": len(s.current)})
    done = s.done + (s.current,) if s.current else s.done
    return Outcome(dataclasses.replace(s, done=done, current=None), (rec,), ended=True)


def _discarded(s: Demonstrations, ev: DemonstrationDiscarded) -> Outcome:
    if s.current is None:
        raise EventRejected("no demonstration in progress")
    rec = KinRecord("demonstration_discarded", s.current_index, {"keyframes": len(s.current)})
    return Outcome(dataclasses.replace(s, current=None), (rec,))


def _hand(s: Demonstrations, ev: HandToggled) -> Outcome:
    hand = _hand_of(ev.hand or ("closed" if s.hand == "open" else "open"))
    s = dataclasses.replace(s, hand=hand)
    return Outcome(s, (KinRecord("hand", s.current_index, {"hand": hand}),))


#: The rule for each event type (the table the runner's routing relies on).
RULES: dict[type, Callable[[Demonstrations, Any], Outcome]] = {
    DemonstrationStarted: _started, KeyframeRecorded: _keyframe, DemonstrationEnded: _ended,
    DemonstrationDiscarded: _discarded, HandToggled: _hand,
}


def apply(state: Demonstrations, event: Any) -> Outcome:
    """Apply one kinesthetic event (KeyframeRecorded, Demonstration*, HandToggled): the Outcome, or
    EventRejected with nothing changed."""
    rule = RULES.get(type(event))
    if rule is None:
        raise EventRejected(f"{type(event).__name__} is not a kinesthetic teaching event")
    return rule(state, event)


def learn(demonstrations: tuple, *, method: str, name: str, task: str) -> Skill:
    """The skill learned from the completed demonstrations (ckf.learn); ValueError if it cannot be."""
    from ckf.learn import learn_skill
    return learn_skill([list(d) for d in demonstrations], method=method, name=name, task=task)
