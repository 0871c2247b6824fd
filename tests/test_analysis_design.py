"""The analysis adapts to the design the sessions recorded: conditions, tasks, limits,
instruments and plan come from the protocol, never from constants (issue 11 item 3)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from analysis import load
from analysis.report import build_report
from analysis.synthetic import ConditionSpec, SessionSpec, write_session
from study.protocol import parse_protocol

PROTOCOL = '''
[study]
name = "feedback_pilot"
[[conditions]]
id = "KIN"
name = "Kinesthetic only"
mode = "kinesthetic"
[[conditions]]
id = "EDIT"
name = "Editor"
mode = "gui"
[tasks]
order = ["pour", "box"]
[practice]
task = "practice"
[practice.instructions]
kinesthetic = "Practise."
gui = "Practise."
[timing]
teaching_limit_s = 300
warning_s = 240
[surveys]
after_condition = ["nasa_tlx", "sus"]
final = ["preference"]
[analysis]
alpha = 0.01
[analysis.primary]
tlx_overall = "wilcoxon"
teaching_time_s = "ttest"
[analysis.rationale]
tlx_overall = "workload is the question of this pilot"
'''

TLX = ("mental", "physical", "temporal", "performance", "effort", "frustration")


def _study(folder, n=8, seed=1):
    proto, issues = parse_protocol(PROTOCOL, "feedback.toml")
    assert not issues, issues
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        order = ("KIN", "EDIT") if i % 2 == 0 else ("EDIT", "KIN")
        conds = []
        for c in order:
            tlx = {f"tlx_{k}": int(rng.integers(0, 21)) * 5 for k in TLX}
            sus = {f"sus_{j}": int(rng.integers(1, 6)) for j in range(1, 11)}
            t = float(rng.uniform(60, 280)) + (40 if c == "EDIT" else 0)
            conds.append(ConditionSpec(c, teaching_time_s=round(t, 1), difficulty=None,
                                       n_demonstrations=2 if c == "KIN" else 0, skill=None,
                                       answers={"nasa_tlx": tlx, "sus": sus}))
            rows.append((f"P{i + 1}", c, t, tlx, sus))
        write_session(folder, SessionSpec(f"P{i + 1}", order, conds, preference=order[0],
                                          tasks=("pour", "box"), protocol=proto.raw))
    return rows


def test_two_condition_protocol_with_tlx_and_sus_end_to_end(tmp_path):
    truth = _study(tmp_path / "s")
    rep = build_report(tmp_path / "s", tmp_path / "out", robustness=False, progress=False,
                       figure_formats=("png",), cache_dir=tmp_path / "cache")
    d = rep.data.design
    assert d.ids == ("KIN", "EDIT") and d.tasks == ("pour", "box") and d.teaching_limit_s == 300
    t = rep.data.table.set_index(["participant", "condition"])
    for p, c, time_s, tlx, sus in truth:
        assert t.loc[(p, c), "tlx_overall"] == pytest.approx(np.mean(list(tlx.values())))
        assert t.loc[(p, c), "tlx_mental"] == tlx["tlx_mental"]
        # SUS by hand (Brooke): odd items x - 1, even items 5 - x, sum x 2.5
        exp = 2.5 * sum((sus[f"sus_{j}"] - 1) if j % 2 else (5 - sus[f"sus_{j}"]) for j in range(1, 11))
        assert t.loc[(p, c), "sus_score"] == exp
    st = rep.stats
    names = {x["name"] for x in st["tests"]}
    assert "tlx_overall: Wilcoxon Kinesthetic only vs Editor" in names
    assert "sus_score: paired t Kinesthetic only vs Editor" in names
    assert not any("Friedman" in n or "K-GUI" in n for n in names)
    wil = next(x for x in st["tests"] if x["name"] == "tlx_overall: Wilcoxon Kinesthetic only vs Editor")
    assert wil["role"] == "primary" and wil["details"]["alpha"] == 0.01
    a = [np.mean(list(tlx.values())) for p, c, _, tlx, _ in truth if c == "KIN"]
    b = [np.mean(list(tlx.values())) for p, c, _, tlx, _ in truth if c == "EDIT"]
    diffs = np.subtract(a, b)
    assert wil["p_value"] == pytest.approx(sps.wilcoxon(diffs[diffs != 0]).pvalue)
    md = (tmp_path / "out" / "report.md").read_text()
    assert "workload is the question of this pilot" in md and "alpha = 0.01" in md
    assert "NASA-TLX overall" in md and "SUS score" in md and "Kinesthetic only" in md
    assert "K-GUI" not in md and "600" not in md
    assert (tmp_path / "out" / "tlx_overall.png").is_file() and (tmp_path / "out" / "sus_score.png").is_file()
    assert "teaching limit 300 s" in md


def test_paper_table1_csv_report(tmp_path):
    """The paper's Table I (planning successes per participant and mode) and preference counts
    (0 GUI, 3 Kinesthetic, 7 K-GUI) as a CSV: the report reproduces Table I's summary rows and the
    chi-square, computed from the data (expected values worked by hand below)."""
    t1 = [("G-KG-K", 7, 13, 12), ("G-KG-K", 9, 13, 9), ("K-G-KG", 5, 7, 0), ("KG-K-G", 9, 6, 14),
          ("G-KG-K", 7, 4, 13), ("KG-G-K", 6, 11, 14), ("K-KG-G", 5, 10, 6), ("G-K-KG", 11, 7, 4),
          ("K-G-KG", 0, 10, 5), ("KG-G-K", 0, 11, 12)]          # order, GUI, Kinesthetic, K-GUI
    prefs = ["K"] * 3 + ["KG"] * 7
    lines = ["participant,condition,position,skill,preference,env_successes,env_total"]
    for i, (order, g, k, kg) in enumerate(t1):
        for pos, c in enumerate(order.split("-"), 1):
            lines.append(f"Participant {i + 1},{c},{pos},{['platter', 'pour', 'box'][pos - 1]},"
                         f"{prefs[i]},{ {'G': g, 'K': k, 'KG': kg}[c] },15")
    p = tmp_path / "paper.csv"
    p.write_text("\n".join(lines) + "\n")
    rep = build_report(p, tmp_path / "rep", progress=False, figure_formats=("png",),
                       cache_dir=tmp_path / "cache")
    t = pd.read_csv(tmp_path / "rep" / "table1.csv", dtype=str, keep_default_na=False).set_index("Participant")
    assert list(t.columns) == ["Mode Order", "GUI", "Kinesthetic", "K-GUI"]
    # totals by hand: GUI 7+9+5+9+7+6+5+11+0+0 = 59; K 92; K-GUI 89 (of 150 each)
    assert (t.loc["Total", "GUI"], t.loc["Total", "Kinesthetic"], t.loc["Total", "K-GUI"]) == (
        "59/150", "92/150", "89/150")
    assert t.loc["Average", "Kinesthetic"] == "9.2" and t.loc["Average", "GUI"] == "5.9"
    assert t.loc["Participant 3", "K-GUI"] == "0/15"
    counts = pd.read_csv(tmp_path / "rep" / "table1_counts.csv")
    assert counts["G_successes"].dtype.kind == "i"
    st = rep.stats
    chi = next(x for x in st["tests"] if x["test"] == "chisquare")
    assert chi["role"] == "primary" and chi["apa"].startswith("χ²(2, N = 10) = 7.40, p = .025")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert md.index("## Primary results") < md.index("## Preference")
    assert "the paper's test" in md and "our choice" in md
    # only the measures the CSV has: no teaching-time or difficulty section, no error
    assert "## Teaching time" not in md and "## Difficulty" not in md
    tex = (tmp_path / "rep" / "table2.tex").read_text()
    assert r"\toprule" in tex and "Close Box Lid" in tex and r"\%" in tex


def test_design_from_a_csv_of_other_conditions(tmp_path):
    p = tmp_path / "r.csv"
    rows = ["participant,condition,mode,position,skill,teaching_time_s,preference"]
    for i in range(5):
        for pos, (c, name) in enumerate((("A", "Audio"), ("V", "Visual")), 1):
            rows.append(f"p{i},{c},{name},{pos},{'stack' if pos == 1 else 'sort'},{50 + 9 * i + 30 * pos},V")
    p.write_text("\n".join(rows) + "\n")
    data = load.load(p)
    assert data.design.ids == ("A", "V") and data.design.cname("V") == "Visual"
    assert data.design.tasks == ("stack", "sort") and data.design.teaching_limit_s is None
    assert data.table["preference"].eq("V").all()


def test_stats_json_names_the_design(tmp_path):
    _study(tmp_path / "s", n=4)
    rep = build_report(tmp_path / "s", tmp_path / "out", robustness=False, progress=False,
                       figure_formats=("png",), cache_dir=tmp_path / "cache")
    st = json.loads((tmp_path / "out" / "stats.json").read_text())
    assert [c["id"] for c in st["design"]["conditions"]] == ["KIN", "EDIT"]
    assert st["plan"]["declared"] and st["plan"]["alpha"] == 0.01
    assert st["design"]["instruments_after_condition"] == ["nasa_tlx", "sus"]


def test_a_between_subjects_factor_the_plan_declares(tmp_path):
    """[analysis] between = "group": pingouin's mixed ANOVA, its interaction F checked against
    the same data through pingouin directly (and the group column is kept in the tidy table)."""
    import pingouin as pg

    proto = tmp_path / "p.toml"
    proto.write_text(PROTOCOL.replace("[analysis]\nalpha = 0.01", '[analysis]\nalpha = 0.01\nbetween = "group"'))
    rng = np.random.default_rng(3)
    rows = ["participant,condition,position,skill,teaching_time_s,group"]
    long = []
    for i in range(12):
        g = "novice" if i < 6 else "expert"
        for pos, c in enumerate(("KIN", "EDIT") if i % 2 else ("EDIT", "KIN"), 1):
            t = 150 + (60 if (c == "EDIT" and g == "novice") else 0) + rng.normal(0, 20)
            rows.append(f"p{i},{c},{pos},{['pour', 'box'][pos - 1]},{t:.2f},{g}")
            long.append({"participant": f"p{i}", "condition": c, "group": g, "y": round(t, 2)})
    p = tmp_path / "r.csv"
    p.write_text("\n".join(rows) + "\n")
    rep = build_report(p, tmp_path / "out", progress=False, protocol=proto, figure_formats=("png",),
                       cache_dir=tmp_path / "cache")
    assert "group" in rep.data.table and not [x for x in rep.problems if x.kind == "extra_columns"]
    mixed = next(x for x in rep.stats["tests"] if x["test"] == "mixed_anova" and x["measure"] == "teaching_time_s")
    ref = pg.mixed_anova(data=pd.DataFrame(long), dv="y", within="condition", between="group",
                         subject="participant").set_index("Source").loc["Interaction"]
    assert mixed["statistic"] == pytest.approx(ref["F"]) and mixed["p_value"] == pytest.approx(ref["p_unc"])


def test_conditions_of_one_name_in_a_logged_protocol_are_told_apart_by_id():
    """A protocol file may no longer give two conditions one name, but a session logged before that
    check still loads; its report labels such conditions with their ids."""
    import tomllib

    from analysis.design import Design
    from study.protocol import DEFAULT_PROTOCOL, protocol_from_dict

    data = tomllib.loads(DEFAULT_PROTOCOL.read_text())
    data["conditions"][1]["name"] = "kinesthetic "
    design = Design.from_protocol(protocol_from_dict(data, "logged.toml"))
    assert [design.cname(c) for c in design.ids] == ["Kinesthetic (K)", "kinesthetic (G)", "K-GUI"]
    assert design.condition_id("K-GUI") == "KG" and design.condition_id("G") == "G"
