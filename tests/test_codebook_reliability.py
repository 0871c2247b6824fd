"""Item-level answers, Cronbach's alpha (against its formula), participants.csv and codebook.csv."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import codebook, reliability
from analysis.design import ConditionInfo, Design
from analysis.load import load

TWO = Design((ConditionInfo("A", "Alpha"), ConditionInfo("B", "Beta")), ("pour", "box"), 300.0,
             instruments_after=("difficulty", "sus"))


def _alpha(x: np.ndarray) -> float:
    """Cronbach (1951): k / (k - 1) (1 - sum of item variances / variance of the total)."""
    k = x.shape[1]
    return k / (k - 1) * (1 - x.var(axis=0, ddof=1).sum() / x.sum(axis=1).var(ddof=1))


def _csv(tmp_path, n=8, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        base = rng.integers(1, 6)
        for pos, c in enumerate(("A", "B"), 1):
            r = {"participant": f"P{i + 1}", "condition": c, "position": pos, "skill": "pour",
                 "teaching_time_s": 100 + 10 * i + pos, "difficulty": int(rng.integers(1, 8)),
                 "env_successes": int(rng.integers(0, 16)), "env_total": 15}
            for j in range(1, 11):   # odd items agree with base, even items disagree: one direction when scored
                v = base if j % 2 else 6 - base
                r[f"sus_{j}"] = int(np.clip(v + rng.integers(-1, 2), 1, 5))
            rows.append(r)
    p = tmp_path / "r.csv"
    pd.DataFrame(rows).to_csv(p, index=False)
    return p


def test_sus_items_reach_tidy_and_alpha_matches_the_formula(tmp_path):
    data = load(_csv(tmp_path))
    t = data.table
    assert all(f"sus_{j}" in t for j in range(1, 11))
    assert (data.export()["sus_3"].dtype.name == "Int64")
    rel = reliability.cronbach(t, data.design)
    for c in data.design.ids:
        x = reliability.scored_items(t[t["condition"] == c], "sus").to_numpy(float)
        assert rel["sus"]["conditions"][c]["alpha"] == pytest.approx(_alpha(x), rel=1e-9)
        assert rel["sus"]["conditions"][c]["alpha"] > 0.5       # the items agree by construction
        lo, hi = rel["sus"]["conditions"][c]["ci95"]
        assert lo < rel["sus"]["conditions"][c]["alpha"] < hi


def test_scored_items_point_one_way():
    t = pd.DataFrame({f"sus_{j}": [5 if j % 2 else 1] for j in range(1, 11)})
    assert (reliability.scored_items(t, "sus").to_numpy() == 4).all()


def test_the_report_folder_documents_every_csv_column(tmp_path):
    from analysis.report import build_report

    rep = build_report(_csv(tmp_path), tmp_path / "out", robustness=False, progress=False,
                       figure_formats=("png",))
    cb = pd.read_csv(rep.out / "codebook.csv")
    csvs = sorted(p.name for p in rep.out.glob("*.csv") if p.name != "codebook.csv")
    assert "participants.csv" in csvs and "tidy.csv" in csvs
    for name in csvs:
        cols = list(pd.read_csv(rep.out / name).columns)
        assert cb.loc[cb.file == name, "column"].tolist() == cols, name
    assert cb["description"].notna().all() and not cb["description"].str.contains("see docs").any()
    tt = cb[(cb.file == "tidy.csv") & (cb.column == "teaching_time_s")].iloc[0]
    assert tt["unit"] == "s" and tt["type"] == "number" and tt["range"] == "101 to 172"
    parts = pd.read_csv(rep.out / "participants.csv")
    assert len(parts) == 8 and parts.loc[0, "n_conditions"] == 2
    assert parts.loc[0, "total_teaching_time_s"] == pytest.approx(101 + 102)
    md = (rep.out / "report.md").read_text()
    assert "Questionnaire reliability" in md and "Cronbach's α" in md
