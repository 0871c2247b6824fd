"""Property: for random valid protocols the analysis and the tables name exactly the protocol's
conditions and tasks and use its limit (bounded, derandomised hypothesis run)."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analysis import load, stats, tables
from analysis.synthetic import ConditionSpec, SessionSpec, write_session
from study.protocol import parse_protocol

MODES = ("kinesthetic", "gui", "kgui")
TASKS = ("platter", "pour", "box", "practice")
TLX = ("mental", "physical", "temporal", "performance", "effort", "frustration")


def _protocol(ids, modes, tasks, limit, after):
    conds = "\n".join(f'[[conditions]]\nid = "{i}"\nname = "Cond {i}"\nmode = "{m}"\n'
                      for i, m in zip(ids, modes))
    instr = "\n".join(f'{m} = "Practise."' for m in sorted(set(modes)))
    return (f'[study]\nname = "prop"\n{conds}\n[tasks]\norder = {list(tasks)!r}\n'
            f'[practice]\ntask = "practice"\n[practice.instructions]\n{instr}\n'
            f'[timing]\nteaching_limit_s = {limit}\nwarning_s = {limit - 30}\n'
            f'[surveys]\nafter_condition = {list(after)!r}\nfinal = ["preference"]\n').replace("'", '"')


@settings(max_examples=8, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(k=st.integers(2, 4), data=st.data())
def test_analysis_names_the_protocols_conditions_and_tasks(tmp_path_factory, k, data):
    ids = data.draw(st.lists(st.sampled_from(["A", "B", "Kin", "Gui", "X1", "Edit", "Z"]),
                             min_size=k, max_size=k, unique=True))
    modes = data.draw(st.lists(st.sampled_from(MODES), min_size=k, max_size=k))
    tasks = data.draw(st.permutations(TASKS))[:k]
    limit = data.draw(st.sampled_from([120, 300, 450, 900]))
    after = data.draw(st.sampled_from([["difficulty"], ["nasa_tlx"], ["difficulty", "sus"], []]))
    proto, issues = parse_protocol(_protocol(ids, modes, tasks, limit, after), "p.toml")
    assert not issues, issues
    folder = tmp_path_factory.mktemp("prop")
    rng = np.random.default_rng(k)
    orders = list(itertools.permutations(ids))
    for i in range(4):
        order = orders[i % len(orders)]
        conds = [ConditionSpec(c, teaching_time_s=float(rng.uniform(10, limit)),
                               difficulty=int(rng.integers(1, 8)), skill=None,
                               answers={"nasa_tlx": {f"tlx_{t}": 5 * int(rng.integers(0, 21)) for t in TLX}}
                               if "nasa_tlx" in after else {})
                 for c in order]
        write_session(folder, SessionSpec(f"P{i}", order, conds, preference=order[0], tasks=tasks,
                                          protocol=proto.raw))
    data_ = load.load(folder)
    d = data_.design
    assert d.ids == tuple(ids) and d.tasks == tuple(tasks) and d.teaching_limit_s == limit
    assert set(data_.table["condition"]) == set(ids) and set(data_.table["task"]) <= set(tasks)
    st_ = stats.analyze(data_.table, d)
    names = " ".join(t["name"] for t in st_["tests"])
    assert ("Friedman" in names) == (k >= 3)
    for t in st_["tests"]:
        for key in ("a", "b"):
            if key in t["details"]:
                assert t["details"][key] in ids
    assert set(st_["preference_counts"]) == set(ids)
    assert ("tlx_overall" in st_["measures"]) == ("nasa_tlx" in after)
    assert ("difficulty" in st_["measures"]) == ("difficulty" in after)
    assert list(st_["descriptives"]["teaching_time_s"]) == list(ids)
    # Table II rows and columns: the protocol's tasks and conditions, nothing else
    data_.table["env_successes"], data_.table["env_total"] = 5.0, 15.0
    t2 = tables.table2(data_.table, d)
    assert list(t2.columns[1:]) == [d.cname(c) for c in d.display_order]
    assert set(t2.iloc[:, 0]) == {d.task_name(t) for t in set(data_.table["task"])}
    t1 = tables.table1(data_.table, d)
    assert list(t1.columns[2:]) == [f"Cond {c}" for c in ids]
    m = next(x for x in d.measures() if x.key == "teaching_time_s")
    assert m.high == limit
