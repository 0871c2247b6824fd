"""Issue 23 part 1, tasks as a factor: `[tasks] assignment = "by_position" | "crossed" | "latin"`.

Property tests over random protocols of each assignment: the log names exactly the teaching runs
the design asks for (and their practice, surveys and skill files), the schedule lists what the
sessions were assigned. Then the counterbalancing's balance, the protocol check's errors, and the
analysis: rows per participant x condition x task, each condition's mean over its tasks, and the
condition x task model checked against statsmodels' AnovaRM on fixed data."""

from __future__ import annotations

import itertools
from collections import Counter

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from study.counterbalance import protocol_assign, SessionSummary
from study.log import SessionHistory, read_session
from study.protocol import parse_protocol
from study.schedule import balance, schedule
from study.simulated import participant_ids, simulate_participant
from tests.protocol_strategies import protocol_toml, valid_protocols

PROPERTY = settings(derandomize=True, deadline=None, max_examples=4, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@st.composite
def task_protocols(draw, assignment: str) -> dict:
    """A valid protocol (tests/protocol_strategies.py) with the given task assignment: crossed
    draws 2-3 tasks whatever the number of conditions; latin and by_position keep one per condition."""
    d = draw(valid_protocols(max_conditions=3))
    d["timing"] = {"teaching_limit_s": 30, "warning_s": 20, "tick_s": 5}   # short runs: a fast test
    d["surveys"]["after_condition"] = ["difficulty"]
    if assignment == "crossed":
        known = list(dict.fromkeys(d["tasks"]["order"] + ["platter", "pour", "box", "practice"]))
        d["tasks"]["order"] = draw(st.permutations(known))[:draw(st.integers(2, 3))]
        d["tasks"]["descriptions"] = {}
    if assignment != "by_position" or draw(st.booleans()):
        d["tasks"]["assignment"] = assignment
    if draw(st.booleans()):
        d["practice"]["before"] = draw(st.sampled_from(["condition", "each_run"]))
    return d


def _expected_runs(proto, order, task_order) -> list[tuple[str, str]]:
    if proto.task_assignment == "crossed":
        return [(c, t) for c in order for t in task_order]
    if proto.task_assignment == "latin":
        return list(zip(order, task_order))
    return list(zip(order, proto.tasks))


@pytest.mark.slow
@pytest.mark.parametrize("assignment", ["by_position", "crossed", "latin"])
def test_logs_name_exactly_the_runs_the_design_asks_for(tmp_path_factory, assignment):
    @PROPERTY
    @given(task_protocols(assignment))
    def check(d):
        root = tmp_path_factory.mktemp("study")
        proto, issues = parse_protocol(protocol_toml(d), "random.toml")
        assert not issues, issues
        assert proto.task_assignment == assignment
        planned = schedule(proto, 2)
        for i, pid in enumerate(participant_ids(2)):
            simulate_participant(pid, i, str(root), 5, protocol=proto, preview=False)
        for slot, pid in zip(planned, participant_ids(2)):
            log = read_session(root / pid)
            assert log.complete
            (start,) = log.where("/session", event="start")
            a = start["assignment"]
            order = a["order"]
            task_order = a.get("task_order") or list(proto.tasks)
            if assignment == "by_position":   # by_position start records are as they were before issue 23
                assert set(a) == {"order", "order_index", "tasks", "method", "seed", "completed_counts"}
            else:
                assert sorted(task_order) == sorted(proto.tasks) and a["task_assignment"] == assignment
            runs = _expected_runs(proto, order, task_order)
            assert a.get("runs", [list(r) for r in runs]) == [list(r) for r in runs]
            # the schedule said what this session was assigned
            assert (tuple(order), tuple(slot.task_order) or tuple(proto.tasks[:len(order)])) == \
                (tuple(slot.order), tuple(task_order) if assignment != "by_position" else tuple(proto.tasks))
            teach = log.where("/phase", event="enter", phase="teaching")
            assert [(m["condition"], m["task"]) for m in teach] == runs
            assert [m["position"] for m in teach] == list(range(1, len(runs) + 1))
            practice = log.where("/phase", event="enter", phase="practice")
            firsts = [i + 1 for i, (c, _) in enumerate(runs) if i == 0 or runs[i - 1][0] != c]
            want = list(range(1, len(runs) + 1)) if proto.practice_before == "each_run" else firsts
            assert [m["position"] for m in practice] == want
            assert {m["task"] for m in practice} == {proto.practice_task}
            surveyed = [(m["condition"], m["position"]) for m in log.where("/survey", instrument="difficulty")]
            assert surveyed == [(c, i + 1) for i, (c, _) in enumerate(runs)]
            for i, (c, t) in enumerate(runs):
                assert (root / pid / f"{i + 1}_{c}_{t}.json").exists()
                (exit_,) = log.where("/phase", event="exit", phase="teaching", position=i + 1)
                assert exit_["condition"] == c and exit_["task"] == t
                assert exit_["teaching_time_s"] <= proto.teaching_limit_s + 1e-6
            h = SessionHistory.read(root / pid)
            assert h.done and [(c.condition, c.task) for c in h.conditions] == runs
        # what `study session` assigns next is the schedule's third participant
        nxt = schedule(proto, 3)[2]
        got = protocol_assign(proto, [SessionSummary(s.participant, s.order, True, s.level, s.task_order or None)
                                      for s in planned])
        assert (got.order, got.tasks) == (nxt.order, nxt.tasks)

    check()


def _proto(tasks: str, assignment: str, n_conditions: int = 3, extra: str = "") -> tuple:
    modes = ["kinesthetic", "gui", "kgui", "gui"]
    conds = "".join(f'[[conditions]]\nid = "C{i}"\nmode = "{modes[i]}"\n\n' for i in range(n_conditions))
    text = (f'[study]\nname = "t"\n\n{conds}[tasks]\norder = [{tasks}]\nassignment = "{assignment}"\n\n'
            '[practice]\ntask = "practice"\n' + extra + '[practice.instructions]\nkinesthetic = "k"\ngui = "g"\n'
            'kgui = "kg"\n\n[timing]\nteaching_limit_s = 60\nwarning_s = 50\n\n[surveys]\n'
            'after_condition = ["difficulty"]\n')
    return parse_protocol(text, "study.toml")


def test_crossed_orders_balance_every_pair_of_condition_and_task_order():
    proto, issues = _proto('"platter", "pour"', "crossed")
    assert not issues, issues
    slots = schedule(proto, 12)
    pairs = Counter((s.order, s.task_order) for s in slots)
    assert len(pairs) == 12 and set(pairs.values()) == {1}          # 6 condition orders x 2 task orders
    assert balance(proto, 12) is None and "12" in balance(proto, 6)
    # the first six already use every condition order once, each task order three times
    assert len({s.order for s in slots[:6]}) == 6 and Counter(s.task_order for s in slots[:6]) == \
        Counter({("platter", "pour"): 3, ("pour", "platter"): 3})
    for s in slots:
        assert len(s.tasks) == 6 and Counter(s.tasks) == Counter({"platter": 3, "pour": 3})


def test_latin_meets_every_condition_with_every_task_equally_often():
    proto, issues = _proto('"platter", "pour", "box"', "latin")
    assert not issues, issues
    slots = schedule(proto, 18)       # 6 condition orders x 3 shifts of the condition-task square
    met = Counter((c, t) for s in slots for c, t in zip(s.order, s.tasks))
    assert set(met.values()) == {6} and len(met) == 9
    # the first cycle of condition orders already varies which task a condition meets
    first = Counter((c, t) for s in slots[:6] for c, t in zip(s.order, s.tasks))
    assert set(first.values()) == {2} and len(first) == 9
    at = Counter((t, i) for s in slots for i, t in enumerate(s.tasks))   # tasks in every position
    assert set(at.values()) == {6}
    assert balance(proto, 18) is None and balance(proto, 12) is not None
    # by_position (the paper's design) ties each task to a position: a condition meets a task only
    # through its position
    bp, _ = _proto('"platter", "pour", "box"', "by_position")
    assert all(s.tasks == bp.tasks for s in schedule(bp, 6))


@pytest.mark.parametrize("tasks,assignment,n,field,words", [
    ('"platter"', "crossed", 3, "tasks.order", "crosses nothing"),
    ('"platter", "pour"', "latin", 3, "tasks.order", "2 tasks for 3 conditions"),
    ('"platter", "pour"', "by_position", 3, "tasks.order", "assignment = \"crossed\""),
    ('"platter", "pour"', "diagonal", 2, "tasks.assignment", "unknown assignment 'diagonal'"),
])
def test_bad_task_assignments_are_refused_with_field_and_fix(tasks, assignment, n, field, words):
    proto, issues = _proto(tasks, assignment, n)
    assert proto is None
    (issue,) = [i for i in issues if i.field == field]
    assert words in issue.message and "Fix:" in issue.message and issue.line is not None


def test_practice_before_is_checked():
    proto, issues = _proto('"platter", "pour"', "crossed", 2, 'before = "never"\n')
    assert proto is None and issues[0].field == "practice.before" and "each_run" in issues[0].message


# -- analysis ------------------------------------------------------------------------------------
def _runs_table(effect: float = 2.0, seed: int = 0, n: int = 12) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(n):
        base = rng.normal(0, 1)
        for pos, (c, t) in enumerate(itertools.product(["K", "G", "KG"], ["platter", "pour"]), 1):
            y = 100 + base * 10 + (effect * 10 if c == "G" else 0) + rng.normal(0, 3)
            rows.append({"participant": f"P{p:02d}", "condition": c, "task": t, "position": pos,
                         "teaching_time_s": y, "env_successes": float(pos), "env_total": 15.0,
                         "locked": pos == 2, "skill": None})
    return pd.DataFrame(rows)


def _design():
    from analysis.design import ConditionInfo, Design

    return Design(tuple(ConditionInfo(c, c) for c in ("K", "G", "KG")), ("platter", "pour"),
                  task_assignment="crossed")


def test_cells_average_measures_and_sum_counts_over_a_conditions_tasks():
    from analysis.condition_task import cells

    runs = _runs_table()
    c = cells(runs, _design())
    assert len(c) == 36 and not c.duplicated(["participant", "condition"]).any()
    one = c[(c.participant == "P00") & (c.condition == "G")].iloc[0]
    src = runs[(runs.participant == "P00") & (runs.condition == "G")]
    assert one["teaching_time_s"] == pytest.approx(src["teaching_time_s"].mean())
    assert one["env_successes"] == src["env_successes"].sum() and one["env_total"] == 30
    assert one["task"] == "platter+pour" and one["position"] == 2
    assert bool(c[(c.participant == "P00") & (c.condition == "K")].iloc[0]["locked"]) is True


def test_condition_task_anova_matches_statsmodels_anovarm():
    from statsmodels.stats.anova import AnovaRM

    from analysis.condition_task import tests

    runs = _runs_table(effect=1.5, seed=3)
    got = {t.details["term"]: t for t in tests(runs, "teaching_time_s", _design()) if t.test == "anova_rm2"}
    ref = AnovaRM(runs, "teaching_time_s", "participant", within=["condition", "task"]).fit().anova_table
    for term, row in (("condition", "condition"), ("task", "task"), ("condition × task", "condition:task")):
        assert got[term].statistic == pytest.approx(ref.loc[row, "F Value"], rel=1e-9)
        assert got[term].details["p_uncorrected"] == pytest.approx(ref.loc[row, "Pr > F"], rel=1e-9)
    assert got["condition"].p_value < 0.001 and got["task"].p_value > 0.01


def test_condition_task_mixed_model_finds_the_condition_effect_not_the_task():
    from analysis.condition_task import tests

    runs = _runs_table(effect=1.5, seed=4)
    runs = runs.drop(index=[0, 7])            # two missing cells: the ANOVA drops P00 and P01, the model not
    got = {t.details["term"]: t for t in tests(runs, "teaching_time_s", _design()) if t.test == "mixedlm_wald"}
    assert got["condition"].p_value < 0.001 and got["condition"].df == 2
    assert got["task"].df == 1 and got["condition × task"].df == 2
    assert got["condition"].n == 12
    anova = [t for t in tests(runs, "teaching_time_s", _design()) if t.test == "anova_rm2"]
    assert anova[0].n == 10 and "missing a cell" in anova[0].note


@pytest.mark.parametrize("d", [
    [1.0, 1.0, -2.0, 3.0, 3.0, 3.0, -0.5, 4.0, 1.0, -1.0, 2.0, 2.5],
    [0.5, 0.5, 0.5, -0.5, 1.5, 2.0, 2.0, -2.0, 3.0, 1.0, 1.0, 4.5, 5.0],
    [-1.0, -1.0, 2.0],
    [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0],
])
def test_signed_rank_permutation_p_is_scipys(d):
    """Tied differences (cell means of crossed designs have many) take scipy's permutation test;
    the vectorised pass gives its p bit for bit."""
    import scipy.stats as sps

    from analysis.within import signed_rank_permutation_p, wilcoxon

    d = np.asarray(d)
    assert signed_rank_permutation_p(d) == sps.wilcoxon(d).pvalue
    t = wilcoxon(d, np.zeros_like(d), "x")
    assert t.p_value == sps.wilcoxon(d).pvalue and t.statistic == sps.wilcoxon(d).statistic
    assert t.details["method"] == "exact permutation (midranks)"


@pytest.mark.slow
def test_a_crossed_study_reports_condition_by_task_and_its_tidy_csv_stands_alone(tmp_path):
    """protocols/crossed-3x2.toml, 3 simulated participants, analysed end to end (no robustness:
    the statistics and the report): rows per run, the condition × task section, no confound
    sentence, and tidy.csv + design.json re-analysed alone give the same tests."""
    import json

    from analysis.report import build_report
    from study.protocol import load_protocol

    proto = load_protocol("protocols/crossed-3x2.toml")
    sessions = tmp_path / "sessions"
    for i, pid in enumerate(participant_ids(3)):
        simulate_participant(pid, i, str(sessions), 1, protocol=proto, preview=False)
    rep = build_report(sessions, tmp_path / "report", robustness=False, progress=False, figure_formats=("png",))
    tidy = pd.read_csv(rep.files["tidy.csv"])
    assert len(tidy) == 18 and not tidy.duplicated(["participant", "condition", "skill"]).any()
    assert set(map(tuple, tidy[["condition", "skill"]].drop_duplicates().to_numpy())) == \
        {(c, t) for c in ("K", "G", "KG") for t in ("platter", "pour")}
    md = rep.files["report.md"].read_text()
    assert "## Condition × task" in md and "condition × task repeated-measures ANOVA: condition × task" in md
    assert "confounded" not in md and 'tasks.assignment = "crossed"' in md
    st = rep.stats
    assert st["confound"]["task_is_position"] is False and st["condition_task"]["n_runs"] == 18
    assert st["n_rows"] == 9      # the condition tests: one mean per participant and condition
    ran = [t for t in st["tests"] if t["test"] == "anova_rm2" and t["measure"] == "teaching_time_s"]
    assert len(ran) == 3 and all(t["p_value"] is not None for t in ran)
    again = build_report(rep.files["tidy.csv"], tmp_path / "again", robustness=False, progress=False,
                         figure_formats=("png",))
    assert not [p for p in again.problems if p.kind == "bad_row"]
    p1 = {t["name"]: t["p_value"] for t in st["tests"]}
    p2 = {t["name"]: t["p_value"] for t in again.stats["tests"]}
    assert p1 == p2
    assert json.loads((tmp_path / "report" / "design.json").read_text())["protocol"]["tasks"]["assignment"] == "crossed"
