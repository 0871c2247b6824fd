"""Counterbalanced condition orders and their assignment to participants.

- `order_set(conditions, method)`: ``"full"`` = all n! permutations (lexicographic in the given
  condition order); ``"latin"`` = a balanced (Williams) Latin square: n orders for even n, 2n for
  odd n, each condition once in each position and each condition immediately followed by each other
  equally often; ``"auto"`` = full for n <= 3, Latin square for n >= 4 (4! = 24 already needs 24
  participants to balance). A non-zero seed shuffles the list reproducibly.
- `assign(orders, completed, started)`: the next participant gets the order used least often
  among COMPLETED sessions; ties go to the order least often among sessions started but not
  completed (so two people run back to back differ), then to the lowest index. Withdrawn
  (incomplete) sessions therefore never unbalance the completed set.
- with a between-subjects factor (`levels`, the protocol's `[between]`), the level is chosen first,
  by the same rule (least used among completed sessions, then among started ones, then the
  protocol's level order), and the order is then balanced among that level's sessions only, so
  each group is counterbalanced in itself. A level may name its own conditions
  (`level_conditions`): its participants get only those, in orders balanced among that level.
  A measured level (`group=`, recorded by the experimenter) is taken as given, not chosen.
- tasks (`[tasks] assignment`, study.protocol.TASK_ASSIGNMENTS): "by_position" gives position i
  the task tasks.order[i] (the paper's design). "crossed" (every condition teaches every task, in
  the participant's task order, the same in each condition) and "latin" (one task per condition,
  position i teaching task_order[i], so which task meets which condition varies) also choose a
  task order: crossed from `order_set(tasks, method, seed)`; latin from a cyclic Latin square of
  the conditions over the tasks (shift s gives the condition at index i of the protocol's (or
  level's) conditions the task tasks[(i + s) % n]; the task order then follows the condition
  order), so every n shifts meet each condition with each task once. The condition order and the
  task order (latin: the shift) are balanced together: the units are the pairs, listed so that
  the first ones already spread both (`order_pairs`), each participant getting the pair least
  used. (Latin task orders drawn apart from the condition orders would pair the i-th condition
  order with the i-th task order in the first cycle: the same condition-task mapping for all.)
- `scan_sessions(root)`: which orders the sessions under `root` used and whether they completed,
  from each session's start and end only (O(1) records per session).
"""

from __future__ import annotations

import dataclasses
import itertools
import random
from pathlib import Path
from typing import Sequence


def all_orders(conditions: Sequence[str]) -> list[tuple[str, ...]]:
    """Every permutation of the conditions, in lexicographic order of their given order (n! of them)."""
    return [tuple(p) for p in itertools.permutations(conditions)]


def balanced_latin_square(conditions: Sequence[str]) -> list[tuple[str, ...]]:
    """Williams design: rows are orders. n rows for even n; for odd n the rows plus their mirrors."""
    n = len(conditions)
    if n == 0:
        return []
    first = [0]
    lo, hi = 1, n - 1
    for j in range(1, n):
        if j % 2 == 1:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
    rows = [[(x + r) % n for x in first] for r in range(n)]
    if n % 2 == 1:
        rows += [list(reversed(row)) for row in rows]
    return [tuple(conditions[i] for i in row) for row in rows]


def resolve_method(n: int, method: str = "auto") -> str:
    """The method `order_set` uses for n conditions: "auto" is "full" up to 3, "latin" from 4;
    ValueError for an unknown method."""
    if method == "auto":
        return "full" if n <= 3 else "latin"
    if method not in ("full", "latin"):
        raise ValueError(f"unknown counterbalancing method {method!r}; use auto, full or latin")
    return method


def order_set(conditions: Sequence[str], method: str = "auto", seed: int = 0) -> list[tuple[str, ...]]:
    """The orders participants are balanced over (see the module docstring); a non-zero seed shuffles them."""
    m = resolve_method(len(conditions), method)
    orders = all_orders(conditions) if m == "full" else balanced_latin_square(conditions)
    if seed:
        random.Random(seed).shuffle(orders)
    return orders


@dataclasses.dataclass(frozen=True)
class Assignment:
    """The order (and tasks, between-subjects level) a participant was given, how it was chosen, and the
    completed sessions per order at that moment; logged in the session's start record."""

    order: tuple[str, ...]
    order_index: int
    tasks: tuple[str, ...]
    method: str
    seed: int
    counts: tuple[int, ...]  # completed sessions per order when this one was assigned
    group: str | None = None  # the between-subjects level, when the protocol declares a factor
    #: how tasks meet conditions ("by_position", "crossed", "latin"); `tasks` is then the task of
    #: each teaching run in session order (for by_position and latin one per condition)
    task_assignment: str = "by_position"
    task_order: tuple[str, ...] = ()      # crossed/latin: the participant's counterbalanced task order
    task_order_index: int | None = None

    @property
    def runs(self) -> tuple[tuple[str, str | None], ...]:
        """(condition, task) of each teaching run, in session order."""
        if self.task_assignment == "crossed":
            return tuple((c, t) for c in self.order for t in self.task_order)
        return tuple((c, self.tasks[i] if i < len(self.tasks) else None) for i, c in enumerate(self.order))

    def to_dict(self) -> dict:
        """The start record's `assignment` dict (counts as `completed_counts`; `group` only when set)."""
        d = {"order": list(self.order), "order_index": self.order_index, "tasks": list(self.tasks),
             "method": self.method, "seed": self.seed, "completed_counts": list(self.counts)}
        if self.group is not None:
            d["group"] = self.group
        if self.task_assignment != "by_position":  # (by_position records stay as they were)
            d.update(task_assignment=self.task_assignment, task_order=list(self.task_order),
                     task_order_index=self.task_order_index, runs=[list(r) for r in self.runs])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Assignment":
        """An Assignment from a start record's dict (the reverse of to_dict); KeyError without `order`."""
        toi = d.get("task_order_index")
        return cls(tuple(d["order"]), int(d.get("order_index", -1)), tuple(d.get("tasks", ())),
                   str(d.get("method", "")), int(d.get("seed", 0)), tuple(d.get("completed_counts", ())),
                   str(d["group"]) if d.get("group") is not None else None,
                   str(d.get("task_assignment") or "by_position"), tuple(d.get("task_order") or ()),
                   int(toi) if isinstance(toi, int) else None)


def run_tasks(order: Sequence[str], task_order: Sequence[str], task_assignment: str) -> tuple[str, ...]:
    """The task of each teaching run (see Assignment.runs), from the orders."""
    if task_assignment == "crossed":
        return tuple(t for _ in order for t in task_order)
    return tuple(task_order)[:len(order)]


def order_pairs(n_orders: int, n_task_orders: int) -> list[tuple[int, int]]:
    """All (condition order, task order) index pairs, listed so that pair k = (k mod n, (q + c) mod m)
    for k = c + n q: the first n pairs use every condition order once and spread the task orders,
    and every n consecutive ones do again (each condition order meets each task order once in all)."""
    n, m = max(n_orders, 1), max(n_task_orders, 1)
    return [(k % n, (k // n + k % n) % m) for k in range(n * m)]


def choose_order(orders: Sequence[tuple[str, ...]], completed: Sequence[Sequence[str]],
                 started: Sequence[Sequence[str]] = ()) -> tuple[int, list[int]]:
    """(index of the next order, completed counts per order); see the module docstring."""
    index = {tuple(o): i for i, o in enumerate(orders)}
    done = [0] * len(orders)
    pending = [0] * len(orders)
    for o in completed:
        if tuple(o) in index:
            done[index[tuple(o)]] += 1
    for o in started:
        if tuple(o) in index:
            pending[index[tuple(o)]] += 1
    best = min(range(len(orders)), key=lambda i: (done[i], pending[i], i))
    return best, done


@dataclasses.dataclass(frozen=True)
class SessionSummary:
    """One participant folder as scan_sessions sees it: id, order (None if unknown), completed, level."""

    participant: str
    order: tuple[str, ...] | None
    completed: bool
    group: str | None = None
    task_order: tuple[str, ...] | None = None  # crossed/latin assignments


def scan_sessions(root: str | Path, exclude: str | None = None) -> list[SessionSummary]:
    """Every participant folder under root with a log: its order and whether it completed.

    Reads only each session's start and end (`SessionHistory.read_ends`: O(1) records per
    session), so assigning participant 200 costs as much as participant 2 per folder."""
    from study.log import SessionHistory, segment_paths

    root = Path(root)
    out = []
    if not root.is_dir():
        return out
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        if folder.name == exclude or not segment_paths(folder):
            continue
        try:
            ends = SessionHistory.read_ends(folder)
        except Exception:  # an unreadable folder is not a session in use
            continue
        a = ends.start.assignment if ends.start is not None and isinstance(ends.start.assignment, dict) else {}
        to = tuple(str(t) for t in a.get("task_order") or ()) or None
        out.append(SessionSummary(folder.name, ends.order, ends.completed, ends.group, to))
    return out


def assign(conditions: Sequence[str], tasks: Sequence[str], sessions: Sequence[SessionSummary] = (),
           method: str = "auto", seed: int = 0, levels: Sequence[str] = (),
           level_conditions: dict[str, Sequence[str]] | None = None, group: str | None = None,
           task_assignment: str = "by_position") -> Assignment:
    """The next participant's level (unless `group` is given), condition order and (crossed, latin)
    task order; by_position tasks are the first len(order) of `tasks` (one per position)."""
    if group is not None and levels and group not in levels:
        raise ValueError(f"unknown level {group!r}; the protocol's levels are {', '.join(levels)}")
    if levels and group is None:
        gi, _ = choose_order([(lv,) for lv in levels], [(s.group,) for s in sessions if s.completed],
                             [(s.group,) for s in sessions if not s.completed])
        group = levels[gi]
    if group is not None:
        sessions = [s for s in sessions if s.group == group]
        conditions = tuple((level_conditions or {}).get(group) or conditions)
    orders = order_set(conditions, method, seed)
    used = resolve_method(len(conditions), method)
    if task_assignment == "by_position":
        tasks = tuple(tasks)[:len(conditions)]
        completed = [s.order for s in sessions if s.completed and s.order]
        started = [s.order for s in sessions if not s.completed and s.order]
        i, counts = choose_order(orders, completed, started)
        return Assignment(orders[i], i, tasks, used, seed, tuple(counts), group)
    if task_assignment == "latin":
        # which task meets which condition: the cyclic Latin square of the conditions over the tasks
        # (shift s gives the condition at index i the task tasks[(i + s) % n]), so over any n
        # shifts each condition meets each task once; the task order follows the condition order
        index = {c: i for i, c in enumerate(conditions)}
        n = len(tasks)

        def task_order_of(ci: int, s: int) -> tuple[str, ...]:
            return tuple(tasks[(index[c] + s) % n] for c in orders[ci])
        pairs = order_pairs(len(orders), n)
    else:
        torders = order_set(tuple(tasks), method, seed)

        def task_order_of(ci: int, ti: int) -> tuple[str, ...]:
            return torders[ti]
        pairs = order_pairs(len(orders), len(torders))
    units = [orders[ci] + ("|",) + task_order_of(ci, ti) for ci, ti in pairs]

    def unit(s: SessionSummary) -> tuple:
        return tuple(s.order) + ("|",) + tuple(s.task_order or ())

    k, counts = choose_order(units, [unit(s) for s in sessions if s.completed and s.order],
                             [unit(s) for s in sessions if not s.completed and s.order])
    ci, ti = pairs[k]
    to = task_order_of(ci, ti)
    return Assignment(orders[ci], ci, run_tasks(orders[ci], to, task_assignment), used, seed,
                      tuple(counts), group, task_assignment, to, ti)


def protocol_assign(protocol, sessions: Sequence[SessionSummary] = (), group: str | None = None) -> Assignment:
    """`assign` with everything the protocol says (conditions, tasks, method, seed, levels and the
    conditions each level gets): what `study session` and `study schedule` both use."""
    bt = protocol.between
    levels = bt.level_ids if bt else ()
    lc = {lv.id: lv.conditions for lv in bt.levels if lv.conditions} if bt else None
    return assign(protocol.condition_ids, protocol.tasks, sessions, protocol.counterbalance_method,
                  protocol.counterbalance_seed, levels, lc, group, protocol.task_assignment)
