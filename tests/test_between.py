"""A between-subjects factor declared by the protocol (issue 11 item 3): `[between]` is validated,
each new participant is assigned a level (balanced, least used first), the level is recorded in
the start record, the MCAP metadata and SessionHistory, kept on resume, and `study analyze`
reports the mixed ANOVA (condition x factor) without any `[analysis] between`."""

from pathlib import Path

import pytest
from mcap.reader import make_reader

from study.cli import main
from study.counterbalance import SessionSummary, assign
from study.log import SessionHistory
from study.protocol import parse_protocol
from study.recorded import recorded_design

BASE = (Path(__file__).resolve().parents[1] / "protocols" / "two-mode.toml").read_text()
BASE = BASE.replace("teaching_limit_s = 300", "teaching_limit_s = 90").replace("warning_s = 240", "warning_s = 60")
BETWEEN = """
[between]
factor = "group"

[[between.levels]]
id = "novice"
name = "No robot experience"

[[between.levels]]
id = "expert"
name = "Robot programmers"
"""


def _issues(extra: str) -> list[str]:
    proto, issues = parse_protocol(BASE + extra, "p.toml")
    assert proto is None
    return [str(i) for i in issues]


def test_the_protocol_declares_the_factor():
    proto, issues = parse_protocol(BASE + BETWEEN, "p.toml")
    assert issues == []
    assert proto.between.factor == "group"
    assert proto.between.level_ids == ("novice", "expert")
    assert proto.between.levels[1].name == "Robot programmers"
    assert parse_protocol(BASE, "p.toml")[0].between is None


@pytest.mark.parametrize("extra, needle", [
    ('\n[between]\nfactor = "group"\n[[between.levels]]\nid = "a"\n', "two or more"),
    ('\n[between]\nfactor = "group"\n', "missing required field 'levels'"),
    ('\n[between]\n[[between.levels]]\nid = "a"\n[[between.levels]]\nid = "b"\n', "missing required field 'factor'"),
    ('\n[between]\nfactor = "group"\n[[between.levels]]\nid = "a"\n[[between.levels]]\nid = "A"\n',
     "duplicate level id"),
    ('\n[between]\nfactor = "group"\n[[between.levels]]\nid = "a/b"\n[[between.levels]]\nid = "c"\n',
     "not a short id"),
    ('\n[between]\nfactor = "condition"\n[[between.levels]]\nid = "a"\n[[between.levels]]\nid = "b"\n',
     "that column exists already"),
    ('\n[between]\nfactor = "tlx_group"\n[[between.levels]]\nid = "a"\n[[between.levels]]\nid = "b"\n',
     "that column exists already"),
    ('\n[between]\nfactor = "my group"\n[[between.levels]]\nid = "a"\n[[between.levels]]\nid = "b"\n',
     "cannot name the between-subjects factor"),
    ('\n[between]\nfactor = "group"\ncolour = 1\n[[between.levels]]\nid = "a"\n[[between.levels]]\nid = "b"\n',
     "unknown field"),
    ('\n[between]\nfactor = "group"\n[[between.levels]]\nname = "x"\n[[between.levels]]\nid = "b"\n',
     "missing required field 'id'"),
])
def test_bad_between_tables_name_line_field_and_fix(extra, needle):
    issues = _issues(extra)
    hit = [i for i in issues if needle in i]
    assert hit, issues
    assert all("between" in i and "Fix:" in i and i.startswith("line ") for i in hit), hit


def test_analysis_between_must_agree_with_the_declared_factor():
    issues = _issues(BETWEEN + '\n[analysis]\nbetween = "cohort"\n')
    assert any("analysis.between" in i and "'group'" in i and "Fix:" in i for i in issues), issues


def test_levels_are_balanced_and_orders_balanced_within_levels():
    sessions: list[SessionSummary] = []
    got = []
    for i in range(8):
        a = assign(("K", "G"), ("pour", "box"), sessions, "full", 0, ("novice", "expert"))
        got.append((a.group, a.order))
        sessions.append(SessionSummary(f"P{i}", a.order, True, a.group))
    assert [g for g, _ in got[:4]] == ["novice", "expert", "novice", "expert"]
    for g in ("novice", "expert"):
        orders = [o for gg, o in got if gg == g]
        assert orders.count(("K", "G")) == orders.count(("G", "K")) == 2
    # a withdrawn (started, not completed) session counts only as a tie-break
    a = assign(("K", "G"), ("pour", "box"), [SessionSummary("P1", ("K", "G"), False, "novice")], "full", 0,
               ("novice", "expert"))
    assert a.group == "expert"
    assert assign(("K", "G"), ("pour", "box"), []).group is None


def _session_metadata(folder: Path) -> dict:
    with open(folder / "session.mcap", "rb") as f:
        return next(m.metadata for m in make_reader(f).iter_metadata() if m.name == "session")


@pytest.mark.slow
def test_simulate_four_participants_then_analyze(tmp_path, capsys):
    proto = tmp_path / "groups.toml"
    proto.write_text(BASE + BETWEEN)
    out, rep = tmp_path / "sim", tmp_path / "report"
    # (seed 6: with seed 5 every participant's difficulty differs by exactly +1 between the
    # conditions since the simulated teachers changed, and the mixed ANOVA has no error term:
    # test_mixed_anova_without_within_error_says_why)
    assert main(["simulate", "--protocol", str(proto), "--participants", "4", "--out", str(out), "--seed", "6",
                 "--no-preview"]) == 0
    groups = {}
    for pid in ("S01", "S02", "S03", "S04"):
        h = SessionHistory.read(out / pid)
        assert h.done and h.group in ("novice", "expert")
        assert h.start.group == h.group == recorded_design(h).assignment.group
        assert SessionHistory.read_ends(out / pid).group == h.group
        assert _session_metadata(out / pid)["group"] == h.group
        groups[pid] = (h.group, h.order)
    assert sorted(g for g, _ in groups.values()) == ["expert", "expert", "novice", "novice"]
    for g in ("novice", "expert"):  # each group is counterbalanced in itself
        assert sorted(o for gg, o in groups.values() if gg == g) == [("G", "K"), ("K", "G")]
    capsys.readouterr()
    assert main(["analyze", str(out), "--out", str(rep), "--no-progress"]) == 0
    assert "group: No robot experience 2, Robot programmers 2" in capsys.readouterr().out
    md = (rep / "report.md").read_text()
    assert ("Between-subjects factor `group` (each participant is in one level): No robot experience "
            "(novice) n = 2, Robot programmers (expert) n = 2.") in md
    import json

    st = json.loads((rep / "stats.json").read_text())
    cells = st["between"]["descriptives"]["difficulty"]
    import pandas as pd

    tidy_df = pd.read_csv(rep / "tidy.csv")
    for lv in ("novice", "expert"):   # each level's cells: its own participants' difficulty answers
        for c in ("K", "G"):
            mine = tidy_df[(tidy_df["group"] == lv) & (tidy_df["condition"] == c)]["difficulty"]
            assert cells[lv][c]["n"] == len(mine) == 2
            assert cells[lv][c]["mean"] == pytest.approx(mine.mean())
    table = md[md.index("By group: mean (SD), n per condition."):][:400]
    assert "| No robot experience |" in table and "| Robot programmers |" in table
    lines = [ln for ln in md.splitlines() if "difficulty: mixed ANOVA (condition x group)" in ln]
    assert lines and "N = 4" in lines[0], md[-3000:]
    for term in ("group: F(1, 2) = ", "condition: F(1, 2) = ", "condition x group: F(1, 2) = "):
        assert term in lines[0], lines[0]     # every term of the mixed ANOVA, with its df
    tidy = (rep / "tidy.csv").read_text().splitlines()
    assert "group" in tidy[0].split(",")                  # the recorded level, in the factor's column
    assert sum(",novice," in ln for ln in tidy[1:]) == sum(",expert," in ln for ln in tidy[1:]) == 4


def test_resume_keeps_the_recorded_level(tmp_path):
    from study.runner import Next, Runner
    from tests.test_resume import crash
    from tests.test_runner import Clock

    proto = tmp_path / "groups.toml"
    proto.write_text(BASE + BETWEEN)
    # P01 is assigned the first level ("novice"); after a crash the resumed run keeps it, in its
    # resume record, its segment's metadata and the assignment (nothing is re-assigned)
    r = Runner(str(proto), "P01", tmp_path / "a", clock=Clock(), preview="off")
    assert r.assignment.group == "novice"
    r.handle(Next())
    crash(r, tmp_path / "a", tmp_path / "b")
    r.close()
    r2 = Runner(None, "P01", tmp_path / "b", resume=True, clock=Clock(), preview="off")
    assert r2.assignment.group == "novice"
    r2.close()
    h = SessionHistory.read(tmp_path / "b" / "P01")
    assert h.group == "novice"
    assert [rec.group for rec in h.records if type(rec).__name__ == "SessionRecord" and rec.event != "interrupted"] \
        == ["novice", "novice"]
    with open(tmp_path / "b" / "P01" / "session.1.mcap", "rb") as f:
        meta = next(m.metadata for m in make_reader(f).iter_metadata() if m.name == "session")
    assert meta["group"] == "novice" and meta["event"] == "resume"


def test_a_fixed_order_still_gets_a_balanced_level(tmp_path):
    from study.runner import Runner
    from tests.test_runner import Clock

    proto = tmp_path / "groups.toml"
    proto.write_text(BASE + BETWEEN)
    got = []
    for pid in ("P01", "P02"):
        r = Runner(str(proto), pid, tmp_path / "root", clock=Clock(), preview="off", order=("G", "K"))
        got.append((r.assignment.group, r.assignment.order))
        r.close()
    assert got == [("novice", ("G", "K")), ("expert", ("G", "K"))]  # P01 started, not completed: a tie-break


def test_mixed_anova_without_within_error_says_why():
    """Every participant's difficulty one point higher in G than in K: no within-participant error,
    so no F; the report says so in words instead of a bare "not run"."""
    import pandas as pd

    from analysis.design import ConditionInfo, Design
    from analysis.stats import between_test

    rows = [("S01", "a", "K", 1), ("S01", "a", "G", 2), ("S02", "b", "K", 3), ("S02", "b", "G", 4),
            ("S03", "a", "K", 3), ("S03", "a", "G", 4), ("S04", "b", "K", 3), ("S04", "b", "G", 4)]
    table = pd.DataFrame(rows, columns=["participant", "group", "condition", "difficulty"])
    design = Design((ConditionInfo("K", "K"), ConditionInfo("G", "G")), ("pour",), 600.0, between="group")
    r = between_test(table, "difficulty", design)
    assert r.p_value is None and "within-participant error is 0" in r.note
    table.loc[7, "difficulty"] = 5  # one participant differs by 2: an error term, an F
    r = between_test(table, "difficulty", design)
    assert r.p_value is not None and 0.0 <= r.p_value <= 1.0
