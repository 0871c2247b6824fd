"""`study schedule` and the balance check (issue 23 item 6): the schedule is what `study session`
assigns, participant by participant, for random protocols of every design (within, mixed with
levels of their own conditions, between), and `protocol check` names the design, the factor,
the plan and whether N balances the orders."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from study.cli import main
from study.counterbalance import scan_sessions
from study.protocol import parse_protocol
from study.schedule import balance, schedule
from tests.protocol_strategies import protocol_toml, valid_protocols

ROOT = Path(__file__).resolve().parents[1]


def _run_through(proto, pid: str, root: Path, level: str | None = None):
    """Start a session as `study session` does and finish it at once (Next through every phase)."""
    from study.runner import Next, Runner
    from tests.test_runner import Clock

    r = Runner(proto, pid, root, clock=Clock(), preview="off", level=level, background_flush=False)
    while not r.done:
        r.handle(Next())
    return r.assignment


@st.composite
def designed_protocols(draw):
    d = draw(valid_protocols(max_conditions=3))
    ids = [c["id"] for c in d["conditions"]]
    kind = draw(st.sampled_from(["within", "mixed", "between"]))
    if kind != "within":
        n_levels = draw(st.integers(2, 3))
        if kind == "between":
            conds = [[ids[i % len(ids)]] for i in range(max(n_levels, len(ids)))]
            d.get("surveys", {}).pop("final", None)
            d["tasks"]["order"] = d["tasks"]["order"][:1]
            d["tasks"].pop("descriptions", None)
        else:
            # the first level gets every condition (so every condition is taught, and tasks.order fits)
            conds = [[]] + [draw(st.sampled_from([[], ids[:2], ids[::-1]])) for _ in range(n_levels - 1)]
        levels = [{"id": f"L{i}", **({"conditions": c} if c else {})} for i, c in enumerate(conds)]
        d["between"] = {"factor": "grp", "levels": levels}
        d.pop("analysis", None)
    return d


@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(designed_protocols(), st.integers(1, 3))
def test_the_schedule_is_what_sessions_assign(tmp_path_factory, d, n):
    proto, issues = parse_protocol(protocol_toml(d), "random.toml")
    assert issues == [], [str(i) for i in issues]
    root = tmp_path_factory.mktemp("s")
    planned = schedule(proto, n)
    for slot in planned:
        a = _run_through(proto, slot.participant, root)
        assert (a.group, a.order, a.tasks) == (slot.level, slot.order, slot.tasks)
        assert sorted(a.order) == sorted(proto.conditions_for(a.group))
    # the folder now holds them; what comes next is what the next session gets
    nxt = [s for s in schedule(proto, 2, scan_sessions(root)) if s.status == "next"]
    assert [s.status for s in schedule(proto, 0, scan_sessions(root))] == ["completed"] * n
    a = _run_through(proto, nxt[0].participant, root)
    assert (a.group, a.order) == (nxt[0].level, nxt[0].order)


def test_schedule_command_writes_csv_and_says_when_n_does_not_balance(tmp_path, capsys):
    assert main(["schedule", str(ROOT / "protocols" / "kurenkov2015.toml"), "--participants", "7"]) == 0
    out = capsys.readouterr()
    rows = list(csv.DictReader(io.StringIO(out.out)))
    assert [r["participant"] for r in rows] == [f"P0{i}" for i in range(1, 8)]
    assert len({r["order"] for r in rows[:6]}) == 6 and rows[6]["order"] == rows[0]["order"]
    assert rows[0]["tasks"] == "platter-pour-box" and rows[0]["status"] == "next"
    assert "7 does not balance" in out.err and "6 or 12" in out.err
    f = tmp_path / "s.csv"
    assert main(["schedule", str(ROOT / "protocols" / "two-mode.toml"), "--participants", "4", "--out", str(f)]) == 0
    assert f.read_text().splitlines()[0] == "participant,status,order,tasks,order_index"
    assert "balance" not in capsys.readouterr().err


def test_protocol_check_names_the_design_factor_plan_and_balance(tmp_path, capsys):
    text = (ROOT / "protocols" / "two-mode.toml").read_text().replace("participants = 6", "participants = 5")
    text += ('\n[between]\nfactor = "group"\nmeasured = false\n[[between.levels]]\nid = "novice"\n'
             '[[between.levels]]\nid = "expert"\nconditions = ["G", "K"]\n')
    f = tmp_path / "p.toml"
    f.write_text(text)
    assert main(["protocol", "check", str(f)]) == 0
    out = capsys.readouterr().out
    assert "design: mixed" in out
    assert "between-subjects factor 'group' (assigned, balanced): novice (novice): K, G, 2 order(s)" in out
    assert "analysis plan (not declared: the default, alpha 0.05): teaching_time_s wilcoxon" in out
    assert "warning: participants = 5 does not balance" in out and "4 or 8" in out
    proto, _ = parse_protocol(text.replace("participants = 5", "participants = 8"), "p.toml")
    assert balance(proto, 8) is None
