"""Counterbalancing: all orders (or a balanced Latin square), least-used among completed sessions."""

import itertools
from collections import Counter

from hypothesis import given, settings, strategies as st

from study.counterbalance import (SessionSummary, all_orders, assign, balanced_latin_square, choose_order,
                                  order_set, scan_sessions)

CONDS = ("K", "G", "KG")


def test_all_orders_for_three():
    orders = order_set(CONDS, "auto")
    assert len(orders) == 6 and set(orders) == set(itertools.permutations(CONDS))
    assert order_set(CONDS, "auto", seed=7) == order_set(CONDS, "auto", seed=7)
    assert set(order_set(CONDS, "auto", seed=7)) == set(orders)


def test_balanced_latin_square_properties():
    for n in range(2, 8):
        conds = [f"C{i}" for i in range(n)]
        rows = balanced_latin_square(conds)
        assert len(rows) == (n if n % 2 == 0 else 2 * n)
        for pos in range(n):  # each condition equally often in each position
            assert len(set(Counter(r[pos] for r in rows).values())) == 1
        pairs = Counter((r[i], r[i + 1]) for r in rows for i in range(n - 1))
        assert len(pairs) == n * (n - 1) and len(set(pairs.values())) == 1  # carry-over balanced
    assert order_set([f"C{i}" for i in range(4)], "auto") == balanced_latin_square([f"C{i}" for i in range(4)])
    assert len(order_set([f"C{i}" for i in range(4)], "full")) == 24


def test_each_order_equally_often():
    sessions = []
    for i in range(12):
        a = assign(CONDS, ("platter", "pour", "box"), sessions)
        sessions.append(SessionSummary(f"P{i}", a.order, True))
    assert set(Counter(s.order for s in sessions).values()) == {2}
    # reproducible: the same history gives the same next order
    assert assign(CONDS, (), sessions[:5]).order == assign(CONDS, (), sessions[:5]).order


def test_withdrawals_do_not_unbalance():
    orders = all_orders(CONDS)
    sessions = [SessionSummary("P1", orders[0], False)]  # withdrew
    a = assign(CONDS, (), sessions, method="full")
    assert a.order != orders[0]  # not completed, but running: the next person differs
    sessions = [SessionSummary(f"P{i}", o, True) for i, o in enumerate(orders[1:])] + sessions
    a = assign(CONDS, (), sessions, method="full")
    assert a.order == orders[0]  # the withdrawn order is still owed
    assert a.to_dict()["completed_counts"] == [0, 1, 1, 1, 1, 1]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=40))
def test_completed_counts_stay_balanced(completes):
    orders = all_orders(CONDS)
    sessions = []
    for i, c in enumerate(completes):
        idx, _ = choose_order(orders, [s.order for s in sessions if s.completed])
        sessions.append(SessionSummary(f"P{i}", orders[idx], c))
    counts = Counter(s.order for s in sessions if s.completed)
    values = [counts.get(o, 0) for o in orders]
    assert max(values) - min(values) <= 1


def test_scan_sessions_reads_real_logs(tmp_path):
    from study.runner import Next, Runner

    class Clock:
        t = 0.0

        def __call__(self):
            return self.t

    r1 = Runner(None, "P01", tmp_path, clock=Clock(), preview="off")
    r1.close()  # withdrew after the introduction
    r2 = Runner(None, "P02", tmp_path, clock=Clock(), preview="off")
    assert r2.assignment.order != r1.assignment.order
    r2.close()
    found = {s.participant: s for s in scan_sessions(tmp_path)}
    assert found["P01"].order == r1.assignment.order and not found["P01"].completed


def test_scan_reads_only_each_sessions_ends(tmp_path):
    """Counting orders reads O(1) records per session: a session of 3,000 records costs what a short one does."""
    from study.log import SessionHistory
    from study.runner import Next, RobotState, Runner
    from tests.test_history import run_session
    from tests.test_runner import Clock

    run_session(tmp_path, "P01")
    clock = Clock()
    r = Runner(None, "P02", tmp_path, clock=clock, preview="off")
    r.handle(Next())
    for i in range(3000):
        clock.t += 1 / 30
        r.handle(RobotState([0.0] * 6, "open"))
    r._writer.flush()
    killed = tmp_path / "P03"  # a copy of P02 as a kill -9 leaves it: no summary to seek to
    import shutil
    shutil.copytree(tmp_path / "P02", killed)
    r.close()
    found = {s.participant: s for s in scan_sessions(tmp_path)}
    assert found["P01"].completed and found["P01"].order == ("K", "G", "KG")
    assert not found["P02"].completed and found["P02"].order == r.assignment.order
    assert not found["P03"].completed and found["P03"].order == r.assignment.order
    short, long_ = SessionHistory.read_ends(tmp_path / "P01"), SessionHistory.read_ends(tmp_path / "P02")
    assert long_.records_read <= short.records_read + 2 < 20
