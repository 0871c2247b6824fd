"""Issue 11's property test, the runner and simulate half: for random valid protocols (2-4
conditions, as many tasks, any limits, warnings, ticks and instruments), simulated participants'
logs name exactly the protocol's conditions and tasks and use its limits. The analysis and replay
halves can extend `simulated_study` (same strategy: tests/protocol_strategies.py)."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings

from study.log import SessionHistory, read_session
from study.protocol import parse_protocol
from study.recorded import recorded_design
from study.simulated import participant_ids, simulate_participant
from tests.protocol_strategies import protocol_toml, valid_protocols

PROPERTY = settings(derandomize=True, deadline=None, max_examples=8, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def simulated_study(d: dict, root, participants: int = 2):
    """Parse the protocol dict (the check must accept it) and simulate `participants` into root."""
    proto, issues = parse_protocol(protocol_toml(d), "random.toml")
    assert not issues, issues
    for i, pid in enumerate(participant_ids(participants)):
        simulate_participant(pid, i, str(root), 5, protocol=proto, preview=False)
    return proto


@PROPERTY
@given(valid_protocols())
def test_logs_name_exactly_the_protocols_conditions_tasks_and_limits(tmp_path_factory, d):
    root = tmp_path_factory.mktemp("study")
    p = simulated_study(d, root)
    ids, tasks = set(p.condition_ids), list(p.tasks)
    orders = []
    for pid in participant_ids(2):
        log = read_session(root / pid)
        assert log.complete
        (start,) = log.where("/session", event="start")
        assert start["protocol"]["conditions"] == d["conditions"] and start["protocol"]["timing"] == d["timing"]
        order = start["assignment"]["order"]
        orders.append(tuple(order))
        assert sorted(order) == sorted(ids)
        teach = log.where("/phase", event="enter", phase="teaching")
        assert [(m["condition"], m["task"]) for m in teach] == list(zip(order, tasks))
        practice = log.where("/phase", event="enter", phase="practice")
        assert {m["task"] for m in practice} == {p.practice_task}
        named = {m.get("condition") for _, m in log.messages if m.get("condition") is not None}
        assert named == ids
        for c in order:
            timer = [m for m in log.channel("/timer") if m["condition"] == c]
            ticks = [m["elapsed_s"] for m in timer if m["event"] == "tick"]
            assert all(0 < e <= p.teaching_limit_s for e in ticks)
            assert all(math.isclose(b - a, p.tick_s, abs_tol=1e-6) for a, b in zip(ticks, ticks[1:]))
            for m in timer:
                if m["event"] == "warning":
                    assert m["elapsed_s"] == p.warning_s
                    assert m["remaining_s"] == pytest.approx(p.teaching_limit_s - p.warning_s)
                if m["event"] == "locked":
                    assert m["elapsed_s"] == p.teaching_limit_s
            (exit_,) = log.where("/phase", event="exit", phase="teaching", condition=c)
            assert exit_["teaching_time_s"] <= p.teaching_limit_s + 1e-6
            assert exit_["locked"] == any(m["event"] == "locked" for m in timer)
            assert (root / pid / f"{order.index(c) + 1}_{c}_{tasks[order.index(c)]}.json").exists()
        h = SessionHistory.read(root / pid)  # the one reading of the log (C2) agrees
        assert h.done and recorded_design(h).protocol.condition_ids == p.condition_ids and h.order == tuple(order)
        assert [c.condition for c in h.conditions] == list(order) and [c.task for c in h.conditions] == tasks
        for c in h.conditions:
            assert c.mode == p.condition(c.condition).mode and c.teaching_time_s <= p.teaching_limit_s + 1e-6
            assert set(c.survey.instruments) == set(p.surveys_after_condition)
        assert set(h.final_survey.instruments) == set(p.surveys_final)
        after = {m["instrument"] for m in log.channel("/survey") if m["condition"] is not None}
        final = {m["instrument"] for m in log.channel("/survey") if m["condition"] is None}
        assert after == set(p.surveys_after_condition) and final == set(p.surveys_final)
        for m in log.where("/survey", instrument="preference"):
            assert m["answer"] in ids
    if len(ids) > 1:
        assert orders[0] != orders[1]  # counterbalanced
