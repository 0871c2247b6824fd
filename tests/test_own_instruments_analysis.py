"""A protocol's own Likert instrument is a measure with the design's tests (its score: the mean of
its items, reverse items reversed), checked against scipy / pingouin on fixed data; its items go
to tidy.csv and come back through design.json; choice, number and text items are described."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from analysis import stats
from analysis.load import load_csv
from study.protocol import DEFAULT_PROTOCOL, parse_protocol

ROOT = Path(__file__).resolve().parent.parent
TRUST = """
[[instruments]]
id = "trust"
title = "Trust"

[[instruments.items]]
id = "t_works"
text = "It will work."
kind = "likert"
points = 5

[[instruments.items]]
id = "t_check"
text = "I would check every move."
kind = "likert"
points = 5
reverse = true

[[instruments]]
id = "about"
title = "About you"

[[instruments.items]]
id = "age"
text = "Age?"
kind = "number"
min = 16

[[instruments.items]]
id = "hand"
text = "Which hand do you write with?"
kind = "choice"
options = ["left", "right"]

[[instruments.items]]
id = "job"
text = "Your job?"
kind = "text"
"""
#: fixed answers: participant -> condition -> (t_works, t_check)
WORKS = np.array([[4, 2, 5], [3, 3, 4], [5, 1, 4], [4, 2, 3], [2, 2, 5], [4, 1, 4], [3, 2, 2], [5, 3, 4]])
CHECK = np.array([[2, 4, 1], [3, 3, 2], [1, 5, 2], [2, 3, 3], [4, 4, 1], [2, 5, 2], [3, 4, 4], [1, 2, 2]])


def _paper_with_trust():
    text = DEFAULT_PROTOCOL.read_text().replace('after_condition = ["difficulty"]',
                                                 'after_condition = ["difficulty", "trust"]\nbefore = ["about"]')
    text = text.replace("[surveys]", TRUST + "\n[surveys]", 1)
    proto, issues = parse_protocol(text, "p.toml")
    assert issues == [], [str(i) for i in issues]
    return proto


def _csv(path: Path) -> Path:
    rows = ["participant,condition,position,skill,teaching_time_s,difficulty,t_works,t_check,age,hand,job"]
    for i in range(len(WORKS)):
        for j, c in enumerate(("K", "G", "KG")):
            rows.append(f"P{i + 1:02d},{c},{j + 1},{('platter', 'pour', 'box')[j]},{100 + 10 * i + j},4,"
                        f"{WORKS[i, j]},{CHECK[i, j]},{20 + i},{'left' if i % 3 == 0 else 'right'},"
                        f"{'nurse' if i == 2 else ''}")
    path.write_text("\n".join(rows) + "\n")
    return path


def test_the_score_is_a_measure_tested_like_difficulty(tmp_path):
    proto = _paper_with_trust()
    data = load_csv(_csv(tmp_path / "r.csv"), proto)
    assert "trust" in [m.key for m in data.design.measures()]
    score = (WORKS + (6 - CHECK)) / 2  # reverse item: low + high - answer
    wide = data.table.pivot(index="participant", columns="condition", values="trust")[["K", "G", "KG"]]
    assert wide.to_numpy() == pytest.approx(score)
    st = stats.analyze(data.table, data.design)
    fr = next(t for t in st["tests"] if t["measure"] == "trust" and t["test"] == "friedman")
    ref = sps.friedmanchisquare(*score.T)
    assert fr["statistic"] == pytest.approx(ref.statistic) and fr["p_value"] == pytest.approx(ref.pvalue)
    import pingouin as pg

    long = pd.DataFrame([(i, c, score[i, j]) for i in range(len(score)) for j, c in enumerate(("K", "G", "KG"))],
                        columns=["p", "c", "y"])
    aov = pg.rm_anova(data=long, dv="y", within="c", subject="p", correction=True)
    rm = next(t for t in st["tests"] if t["measure"] == "trust" and t["test"] == "anova_rm")
    assert rm["statistic"] == pytest.approx(float(aov["F"].iloc[0]))
    wil = next(t for t in st["tests"] if t["measure"] == "trust" and t["test"] == "wilcoxon"
               and t["details"]["a"] == "K" and t["details"]["b"] == "G")
    assert wil["p_value"] == pytest.approx(sps.wilcoxon(score[:, 0], score[:, 1]).pvalue)
    assert wil["p_adjusted"] is not None  # Holm over the three pairs, as every measure's pairs
    # the paper's declared plan does not name it: exploratory, as the report labels every unplanned measure
    assert fr["role"] == "exploratory"
    # the items are described; the reliability of the two-item scale (reverse item reversed) is pingouin's
    (about,) = [e for e in st["instruments"] if e["id"] == "about"]
    age, hand, job = about["items"]
    assert age["by"]["None"]["median"] == pytest.approx(np.median(20 + np.arange(8)))
    assert hand["by"]["None"]["counts"] == {"left": 3, "right": 5}
    assert [a["text"] for a in job["by"]["None"]["answers"]] == ["nurse"]
    rel = st["reliability"]["trust"]["conditions"]["K"]
    a, _ = pg.cronbach_alpha(data=pd.DataFrame({"w": WORKS[:, 0], "c": 6 - CHECK[:, 0]}))
    assert rel["alpha"] == pytest.approx(a)


def test_a_between_design_tests_the_score_between_groups(tmp_path):
    from tests.test_design_tests import BETWEEN_BASE, ONE_EACH

    text = (BETWEEN_BASE + ONE_EACH).replace('after_condition = ["difficulty", "nasa_tlx"]',
                                             'after_condition = ["difficulty", "trust"]\nbefore = ["about"]')
    text = text.replace("[surveys]", TRUST + "\n[surveys]", 1)
    proto, issues = parse_protocol(text, "p.toml")
    assert issues == [], [str(i) for i in issues]
    rows = ["participant,condition,position,skill,teaching_time_s,t_works,t_check,teaching,age,hand,job"]
    for i in range(8):
        c, lv = ("K", "kin") if i < 4 else ("G", "gui")
        rows.append(f"P{i + 1:02d},{c},1,pour,{100 + i},{WORKS[i, 0]},{CHECK[i, 1]},{lv},{20 + i},"
                    f"{'left' if i in (0, 5) else 'right'},")
    (tmp_path / "b.csv").write_text("\n".join(rows) + "\n")
    data = load_csv(tmp_path / "b.csv", proto)
    st = stats.analyze(data.table, data.design)
    score = (WORKS[:, 0] + 6 - CHECK[:, 1]) / 2
    mw = next(t for t in st["tests"] if t["measure"] == "trust" and t["test"] == "mannwhitney")
    ref = sps.mannwhitneyu(score[:4], score[4:], alternative="two-sided")
    assert mw["p_value"] == pytest.approx(ref.pvalue)
    assert not any(t["measure"] == "trust" and t["test"] == "friedman" for t in st["tests"])
    # demographics: over all participants and per group, side by side (described, not tested)
    (about,) = [e for e in st["instruments"] if e["id"] == "about"]
    age, hand, _ = about["items"]
    assert [age["by"][g]["median"] for g in ("None", "kin", "gui")] == [23.5, 21.5, 25.5]
    assert hand["by"]["kin"]["counts"] == {"left": 1, "right": 3} and hand["by"]["gui"]["counts"]["left"] == 1
    from analysis.instruments import report_blocks

    (table,) = [b[1] for b in report_blocks(st["instruments"], data.design) if b[0] == "table"
                and "Kinesthetic group" in b[1].columns]
    assert list(table.columns) == ["Item", "All participants", "Kinesthetic group", "GUI group"]


@pytest.mark.slow
def test_a_simulated_study_reports_its_own_instrument_and_demographics(tmp_path):
    """`study simulate` + `study analyze` of protocols/own-questionnaire.toml: the trust score's
    Wilcoxon test is scipy's on the tidy.csv it writes; demographics are described; the tidy.csv
    re-analysed alone (design.json) gives the same tests."""
    from analysis.report import build_report
    from study.simulated import simulate_participant
    from study.protocol import load_protocol

    proto = load_protocol(ROOT / "protocols" / "own-questionnaire.toml")
    for i in range(6):
        simulate_participant(f"S{i + 1:02d}", i, str(tmp_path / "s"), 7, protocol=proto, preview=False)
    first = build_report(tmp_path / "s", tmp_path / "r1", robustness=False, figure_formats=(), progress=False)
    tidy = pd.read_csv(first.out / "tidy.csv")
    for col in ("age", "gender", "robot_experience", "trust", "trust_works", "trust_check"):
        assert col in tidy.columns
    items = tidy[["trust_works", "trust_new_places", "trust_check", "trust_understood"]].to_numpy(float)
    items[:, 2] = 8 - items[:, 2]
    assert tidy["trust"].to_numpy() == pytest.approx(items.mean(axis=1))
    wide = tidy.pivot(index="participant", columns="condition", values="trust")
    ref = sps.wilcoxon(wide["K"], wide["G"])
    (t,) = [t for t in first.stats["tests"] if t["measure"] == "trust" and t["test"] == "wilcoxon"]
    assert t["role"] == "primary" and t["p_value"] == pytest.approx(ref.pvalue)
    md = (first.out / "report.md").read_text()
    assert "## Trust in the taught skill (1-7)" in md and "About you (demographics" in md
    assert "primary" in md and "trust by wilcoxon" in md
    genders = tidy.drop_duplicates("participant")["gender"].value_counts().to_dict()
    (demo,) = [e for e in first.stats["instruments"] if e["id"] == "demographics"]
    assert {k: v for k, v in demo["items"][1]["by"]["None"]["counts"].items() if v} == genders
    again = build_report(first.out / "tidy.csv", tmp_path / "r2", robustness=False, figure_formats=(),
                         progress=False)
    same = {x["name"]: x["p_value"] for x in again.stats["tests"]}
    assert {x["name"]: x["p_value"] for x in first.stats["tests"]} == pytest.approx(same)
    assert again.stats["instruments"] == first.stats["instruments"]
    assert json.loads((first.out / "design.json").read_text())["protocol"]["instruments"][1]["id"] == "trust"


def test_the_plan_and_protocol_check_say_how_each_own_instrument_is_scored(capsys):
    from analysis.design import Design
    from analysis.preregistration import plan_markdown
    from study.cli import main
    from study.protocol import load_protocol

    path = ROOT / "protocols" / "own-questionnaire.toml"
    md = plan_markdown(Design.from_protocol(load_protocol(path)), str(path))
    assert "- Instruments before the first condition: demographics" in md
    assert ("score = mean of its 4 Likert item(s) on 1-7, trust_check reversed (8 - answer); a score needs every "
            "item answered; the score is a measure with the design's tests") in md
    assert "`demographics` (About you, before the first condition): items age (number)" in md
    assert main(["protocol", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "surveys: before the first condition demographics; after each condition difficulty, trust" in out
    assert "trust_check (likert 1-7, reversed)" in out and "age (number)" in out
