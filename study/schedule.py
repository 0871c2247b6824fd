"""A study's participant schedule before (or while) it runs, and whether its N balances the design.

`schedule(protocol, n, sessions)` lists what `study session` will assign: the sessions already in
the folder (their recorded level and order) and then the next n participants, each assigned by
`study.counterbalance.protocol_assign` exactly as the runner does, assuming each one completes
before the next starts. A measured between-subjects factor (`measured = true`) is recorded by the
experimenter, so the schedule cannot know who comes: it lists n participants per level.

`assign_in_turn(protocol, ids, sessions, resuming)` gives each of `ids` the assignment the
runner would make if they ran one after another in that order (`study simulate`, whose
participants may run in parallel, hands these to the runner so the assignment does not depend on
which process finished first).

`balance(protocol, n)` says whether n participants fill every order equally often (per level),
for `study protocol check`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

from study.counterbalance import (Assignment, SessionSummary, order_set, protocol_assign, resolve_method,
                                  run_tasks)


@dataclasses.dataclass(frozen=True)
class Slot:
    """One row of the participant schedule: id, status (completed, started, next), level, condition order,
    tasks, and the order's index and task order when known."""

    participant: str
    status: str                 # "completed" | "started" (in the folder) | "next" (to come)
    level: str | None
    order: tuple[str, ...]
    tasks: tuple[str, ...]
    order_index: int | None = None
    task_order: tuple[str, ...] = ()   # crossed / latin task assignment

    def row(self, protocol) -> dict:
        """The CSV row; a crossed or latin protocol adds task_order and runs (condition:task, in order)."""
        bt = protocol.between
        row = {"participant": self.participant, "status": self.status,
               **({bt.factor: self.level or "",
                   f"{bt.factor}_name": bt.level(self.level).name if self.level in bt.level_ids else ""}
                  if bt else {}),
               "order": "-".join(self.order), "tasks": "-".join(self.tasks),
               "order_index": "" if self.order_index is None else self.order_index}
        if protocol.task_crossed:
            runs = (zip([c for c in self.order for _ in self.task_order], self.tasks)
                    if protocol.task_assignment == "crossed" else zip(self.order, self.tasks))
            row.update(task_order="-".join(self.task_order), runs=" ".join(f"{c}:{t}" for c, t in runs))
        return row


def _slot(pid: str, status: str, a) -> Slot:
    return Slot(pid, status, a.group, a.order, a.tasks, a.order_index, tuple(a.task_order))


def _done(pid: str, a) -> SessionSummary:
    return SessionSummary(pid, a.order, True, a.group, tuple(a.task_order) or None)


def _session_tasks(protocol, s: SessionSummary) -> tuple[str, ...]:
    order = tuple(s.order or ())
    if protocol.task_crossed and s.task_order:
        return run_tasks(order, s.task_order, protocol.task_assignment)
    return tuple(protocol.tasks[:len(order)])


def _ids(n: int, prefix: str, taken: set[str], start: int = 1) -> list[str]:
    width = max(2, len(str(n + start - 1 + len(taken))))
    out, i = [], start
    while len(out) < n:
        pid = f"{prefix}{i:0{width}d}"
        if pid not in taken:
            out.append(pid)
        i += 1
    return out


def schedule(protocol, n: int, sessions: Sequence[SessionSummary] = (), prefix: str = "P") -> list[Slot]:
    """The sessions already run, then the next n participants' assignments (see module docstring)."""
    out = [Slot(s.participant, "completed" if s.completed else "started", s.group, tuple(s.order or ()),
                _session_tasks(protocol, s), None, tuple(s.task_order or ())) for s in sessions]
    taken = {s.participant for s in sessions}
    bt = protocol.between
    known = list(sessions)
    if bt is not None and bt.measured:
        ids = iter(_ids(n * len(bt.levels), prefix, taken))
        for lv in bt.level_ids:
            level_known = list(known)
            for _ in range(n):
                a = protocol_assign(protocol, level_known, group=lv)
                pid = next(ids)
                out.append(_slot(pid, "next", a))
                level_known.append(_done(pid, a))
        return out
    for pid in _ids(n, prefix, taken):
        a = protocol_assign(protocol, known)
        out.append(_slot(pid, "next", a))
        known.append(_done(pid, a))
    return out


def task_orders(protocol) -> int:
    """How many task orders a crossed or latin protocol counterbalances (1 for by_position)."""
    if not protocol.task_crossed:
        return 1
    if protocol.task_assignment == "latin":   # the shifts of the condition-task Latin square
        return len(protocol.tasks)
    return len(order_set(protocol.tasks, protocol.counterbalance_method, protocol.counterbalance_seed))


def assign_in_turn(protocol, ids: Sequence[str], sessions: Sequence[SessionSummary] = (),
                   resuming: Sequence[str] = ()) -> dict[str, Assignment]:
    """The assignment of each id in `ids` that has no session yet, as the runner makes it when
    `ids` run one after another, each completing before the next starts: the sessions already in
    the folder count as they are, an id in `resuming` (its interrupted session is continued when its
    turn comes) counts as completed once its turn has passed, and each new id as completed after
    its own turn. Ids with a session (in `sessions`) get none: they keep the one they recorded."""
    known = {s.participant: s for s in sessions}
    resuming = set(resuming)
    out: dict[str, Assignment] = {}
    for pid in ids:
        if pid in resuming and pid in known:
            s = known[pid]
            known[pid] = SessionSummary(s.participant, s.order, True, s.group, s.task_order)
            continue
        if pid in known:
            continue
        a = protocol_assign(protocol, [s for s in known.values() if s.participant != pid])
        out[pid] = a
        known[pid] = _done(pid, a)
    return out


def orders_per_level(protocol) -> dict[str | None, int]:
    """How many distinct orders each level (None: the whole study) cycles through (crossed, latin:
    pairs of a condition order and a task order, study.counterbalance.order_pairs)."""
    bt = protocol.between
    levels = bt.level_ids if bt else (None,)
    m = task_orders(protocol)
    return {lv: m * len(order_set(protocol.conditions_for(lv), protocol.counterbalance_method,
                                  protocol.counterbalance_seed)) for lv in levels}


def balanced_ns(protocol, up_to: int = 200) -> list[int]:
    """The participant numbers (<= up_to) that fill every level's orders equally often."""
    per = orders_per_level(protocol)
    bt = protocol.between
    if bt is not None and bt.measured:   # the experimenter fills each level: per level
        step = math.lcm(*per.values())
    else:
        step = len(per) * math.lcm(*per.values())
    return list(range(step, up_to + 1, step))


def balance(protocol, n: int) -> str | None:
    """A warning when n participants do not fill every order equally often, else None. (A measured
    factor's level counts are the experimenter's to fill: no warning on its total.)"""
    per = orders_per_level(protocol)
    bt = protocol.between
    if bt is not None and bt.measured:
        return None
    ok = balanced_ns(protocol, max(n, 1) * 4 + 100)
    if n in ok:
        return None
    if bt is None:
        m = per[None]
        what = (f"{m} condition orders ({resolve_method(len(protocol.conditions), protocol.counterbalance_method)} "
                f"counterbalancing of "
                f"{len(protocol.conditions)} conditions)")
        if protocol.task_crossed:
            t = task_orders(protocol)
            what = (f"{m} pairs of {m // t} condition orders and {t} task orders ("
                    f"{resolve_method(len(protocol.conditions), protocol.counterbalance_method)} counterbalancing "
                    f"of {len(protocol.conditions)} conditions, "
                    + (f"a Latin square of {len(protocol.tasks)} tasks over the conditions"
                       if protocol.task_assignment == "latin" else
                       f"{resolve_method(len(protocol.tasks), protocol.counterbalance_method)} of "
                       f"{len(protocol.tasks)} tasks") + f", tasks.assignment = \"{protocol.task_assignment}\")")
        uneven = f"{n} participants use {n % m} of them once more than the others"
    else:
        what = (f"{len(per)} {bt.factor} levels with "
                f"{', '.join(f'{m} order(s) in {lv}' for lv, m in per.items())}")
        uneven = f"{n} participants do not fill every level's orders equally often"
    near = sorted([k for k in ok if k < n][-1:] + [k for k in ok if k > n][:1])
    return (f"participants = {n} does not balance the design: {what}; {uneven}. Fix: plan "
            f"{' or '.join(map(str, near))} participants (a multiple of {ok[0]})")
