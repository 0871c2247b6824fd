"""Table I and Table II from a CSV fixture written here (made-up numbers)."""

from __future__ import annotations

import pandas as pd
import pytest

from analysis import load, tables

ROWS = [
    # participant, order, {condition: successes}
    ("P1", "G-KG-K", {"G": 4, "KG": 10, "K": 12}),
    ("P2", "K-G-KG", {"K": 8, "G": 2, "KG": 15}),
    ("P3", "KG-K-G", {"KG": 0, "K": 11, "G": 6}),
]
TASKS = ("platter", "pour", "box")


def write_csv(path, rows=ROWS, drop=(), blank_env=()):
    lines = ["participant,condition,position,skill,teaching_time_s,difficulty,preference,"
             "env_successes,env_total"]
    for p, order, succ in rows:
        for pos, c in enumerate(order.split("-"), 1):
            if (p, c) in drop:
                continue
            s = "" if (p, c) in blank_env else succ[c]
            lines.append(f"{p},{c},{pos},{TASKS[pos - 1]},{100 + 10 * pos},{pos + 1},KG,{s},15")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_table1_rows_and_summary(tmp_path):
    data = load.load(write_csv(tmp_path / "r.csv"))
    t1 = tables.table1(data.table, data.design)
    assert list(t1.columns) == ["Participant", "Mode Order", "GUI", "Kinesthetic", "K-GUI"]
    assert t1["Participant"].tolist() == ["P1", "P2", "P3", "Average", "Standard Deviation", "Total"]
    p1 = t1.iloc[0]
    assert (p1["Mode Order"], p1["GUI"], p1["Kinesthetic"], p1["K-GUI"]) == ("G-KG-K", "4/15", "12/15", "10/15")
    avg = t1.set_index("Participant").loc["Average"]
    assert avg["GUI"] == "4.0" and avg["Kinesthetic"] == f"{(12 + 8 + 11) / 3:.1f}"
    sd = t1.set_index("Participant").loc["Standard Deviation"]
    assert sd["K-GUI"] == f"{pd.Series([10, 15, 0]).std():.1f}"
    assert t1.set_index("Participant").loc["Total", "K-GUI"] == "25/45"
    # written and read back
    t1.to_csv(tmp_path / "t1.csv", index=False)
    back = pd.read_csv(tmp_path / "t1.csv", dtype=str, keep_default_na=False)
    assert back.equals(t1.astype(str))


def test_table1_missing_cells_are_na_and_left_out_of_the_summary(tmp_path):
    data = load.load(write_csv(tmp_path / "r.csv", drop={("P2", "G")}, blank_env={("P3", "K")}))
    t1 = tables.table1(data.table, data.design).set_index("Participant")
    assert t1.loc["P2", "GUI"] == "NA" and t1.loc["P3", "Kinesthetic"] == "NA"
    assert t1.loc["Average", "GUI"] == "5.0"      # (4 + 6) / 2
    assert t1.loc["Total", "Kinesthetic"] == "20/30"
    kinds = {p.kind for p in data.problems}
    assert {"missing_condition", "no_skill"} <= kinds


def test_table2_percent_by_skill_and_mode(tmp_path):
    data = load.load(write_csv(tmp_path / "r.csv"))
    t2 = tables.table2(data.table, data.design).set_index("Skill Type")
    assert list(t2.index) == ["Platter", "Pour", "Close Box Lid"]
    # platter (position 1): P1 with G (4), P2 with K (8), P3 with KG (0)
    assert t2.loc["Platter", "GUI"] == pytest.approx(100 * 4 / 15, abs=0.05)
    assert t2.loc["Platter", "Kinesthetic"] == pytest.approx(100 * 8 / 15, abs=0.05)
    assert t2.loc["Platter", "K-GUI"] == 0.0
    # box (position 3): P1 K 12, P2 KG 15, P3 G 6
    assert t2.loc["Close Box Lid", "K-GUI"] == 100.0
    counts = tables.table2(data.table, data.design, with_counts=True).set_index("Skill Type")
    assert counts.loc["Pour", "GUI"] == "13.3% (2/15)"
    md = tables.to_markdown(tables.table2(data.table, data.design))
    assert md.splitlines()[0] == "| Skill Type | GUI | Kinesthetic | K-GUI |"


def test_table2_pools_several_participants(tmp_path):
    rows = ROWS + [("P4", "G-KG-K", {"G": 10, "KG": 5, "K": 3})]
    d = load.load(write_csv(tmp_path / "r.csv", rows)); t2 = tables.table2(d.table, d.design).set_index("Skill Type")
    assert t2.loc["Platter", "GUI"] == pytest.approx(100 * (4 + 10) / 30, abs=0.05)
