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

    def to_dict(self) -> dict:
        """The start record's `assignment` dict (counts as `completed_counts`; `group` only when set)."""
        d = {"order": list(self.order), "order_index": self.order_index, "tasks": list(self.tasks),
             "method": self.method, "seed": self.seed, "completed_counts": list(self.counts)}
        if self.group is not None:
            d["group"] = self.group
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Assignment":
        """An Assignment from a start record's dict (the reverse of to_dict); KeyError without `order`."""
        return cls(tuple(d["order"]), int(d.get("order_index", -1)), tuple(d.get("tasks", ())),
                   str(d.get("method", "")), int(d.get("seed", 0)), tuple(d.get("completed_counts", ())),
                   str(d["group"]) if d.get("group") is not None else None)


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
        out.append(SessionSummary(folder.name, ends.order, ends.completed, ends.group))
    return out


def assign(conditions: Sequence[str], tasks: Sequence[str], sessions: Sequence[SessionSummary] = (),
           method: str = "auto", seed: int = 0, levels: Sequence[str] = (),
           level_conditions: dict[str, Sequence[str]] | None = None, group: str | None = None) -> Assignment:
    """The next participant's level (unless `group` is given) and condition order; the tasks are
    the first len(order) of `tasks` (one per position)."""
    if group is not None and levels and group not in levels:
        raise ValueError(f"unknown level {group!r}; the protocol's levels are {', '.join(levels)}")
    if levels and group is None:
        gi, _ = choose_order([(lv,) for lv in levels], [(s.group,) for s in sessions if s.completed],
                             [(s.group,) for s in sessions if not s.completed])
        group = levels[gi]
    if group is not None:
        sessions = [s for s in sessions if s.group == group]
        conditions = tuple((level_conditions or {}).get(group) or conditions)
    tasks = tuple(tasks)[:len(conditions)]
    orders = order_set(conditions, method, seed)
    completed = [s.order for s in sessions if s.completed and s.order]
    started = [s.order for s in sessions if not s.completed and s.order]
    i, counts = choose_order(orders, completed, started)
    return Assignment(orders[i], i, tasks, resolve_method(len(conditions), method), seed, tuple(counts),
                      group)


def protocol_assign(protocol, sessions: Sequence[SessionSummary] = (), group: str | None = None) -> Assignment:
    """`assign` with everything the protocol says (conditions, tasks, method, seed, levels and the
    conditions each level gets): what `study session` and `study schedule` both use."""
    bt = protocol.between
    levels = bt.level_ids if bt else ()
    lc = {lv.id: lv.conditions for lv in bt.levels if lv.conditions} if bt else None
    return assign(protocol.condition_ids, protocol.tasks, sessions, protocol.counterbalance_method,
                  protocol.counterbalance_seed, levels, lc, group)
