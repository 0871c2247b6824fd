"""Between-subjects and mixed designs that are real (issue 23 item 2): levels with their own
conditions in the protocol, a measured level at `study session --level`, and the tests the
analysis chooses by the design, each checked against scipy / pingouin / statsmodels on fixed data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from analysis import between, stats
from analysis.design import Design
from study.counterbalance import SessionSummary, protocol_assign
from study.protocol import parse_protocol

from tests.test_between import BASE  # two-mode.toml with a 90 s limit
ONE_EACH = """
[between]
factor = "teaching"

[[between.levels]]
id = "kin"
name = "Kinesthetic group"
conditions = ["K"]

[[between.levels]]
id = "gui"
name = "GUI group"
conditions = ["G"]
"""
BETWEEN_BASE = BASE.replace('order = ["pour", "box"]', 'order = ["pour"]').replace(
    'box = "Close the lid of the box."\n', '').replace('final = ["preference", "comments"]', 'final = ["comments"]')


def _proto(text: str):
    proto, issues = parse_protocol(text, "p.toml")
    assert issues == [], [str(i) for i in issues]
    return proto


def _issues(text: str) -> list[str]:
    proto, issues = parse_protocol(text, "p.toml")
    assert proto is None
    return [str(i) for i in issues]


# -- the protocol ------------------------------------------------------------------------------
def test_levels_name_their_conditions_and_the_design_kind_follows():
    p = _proto(BETWEEN_BASE + ONE_EACH)
    assert p.between.level("kin").conditions == ("K",)
    assert p.conditions_for("gui") == ("G",) and p.conditions_for(None) == ("K", "G")
    assert p.design_kind == "between" and p.conditions_per_participant == 1
    assert _proto(BASE).design_kind == "within"
    mixed = BASE + ONE_EACH.replace('conditions = ["K"]\n', "").replace('conditions = ["G"]\n', "")
    assert _proto(mixed).design_kind == "mixed"


@pytest.mark.parametrize("text, needle", [
    (BETWEEN_BASE + ONE_EACH.replace('["G"]', '["X"]'), "'X' is not a condition id"),
    (BETWEEN_BASE + ONE_EACH.replace('["G"]', '[]'), "an empty list"),
    (BETWEEN_BASE + ONE_EACH.replace('["G"]', '["K"]'), "no level gets condition(s) G"),
    (BASE + ONE_EACH, "a participant gets up to 1 condition(s)"),
    (BETWEEN_BASE.replace('final = ["comments"]', 'final = ["preference"]') + ONE_EACH,
     "the preference question asks which condition"),
    (BETWEEN_BASE + ONE_EACH + '\n[analysis.primary]\ndifficulty = "wilcoxon"\n', "independent groups. Fix: use "
                                                                                 "mannwhitney or welch_t"),
    (BASE + '\n[analysis.primary]\ndifficulty = "mannwhitney"\n', "compares independent groups"),
    (BASE + '\n[analysis.primary]\ndifficulty = "mixed_anova"\n', "mixed_anova needs a between-subjects factor"),
])
def test_bad_level_conditions_and_plans_name_the_fix(text, needle):
    issues = _issues(text)
    assert any(needle in i and "Fix" in i for i in issues), issues


def test_a_between_plan_may_name_the_independent_tests():
    p = _proto(BETWEEN_BASE + ONE_EACH + '\n[analysis.primary]\ndifficulty = "mannwhitney"\n'
                                        'teaching_time_s = "welch_t"\n')
    d = Design.from_protocol(p)
    assert d.plan.for_measure("difficulty").test == "mannwhitney"
    assert d.level_conditions == (("kin", ("K",)), ("gui", ("G",)))
    # without a plan the default fits the design: Mann-Whitney for two independent groups
    assert Design.from_protocol(_proto(BETWEEN_BASE + ONE_EACH)).plan.for_measure("difficulty").test == "mannwhitney"


def test_assignment_balances_levels_and_orders_within_each_levels_conditions():
    paper = (Path(__file__).resolve().parents[1] / "protocols" / "kurenkov2015.toml").read_text()
    levels = """
[between]
factor = "group"

[[between.levels]]
id = "a"
conditions = ["K", "G"]

[[between.levels]]
id = "b"
"""
    p = _proto(paper.replace("seed = 2015", "seed = 0") + levels)
    sessions, got = [], []
    for i in range(10):
        a = protocol_assign(p, sessions)
        got.append(a)
        sessions.append(SessionSummary(f"P{i}", a.order, True, a.group))
    assert [a.group for a in got[:4]] == ["a", "b", "a", "b"]
    for a in got:
        assert sorted(a.order) == sorted(p.conditions_for(a.group))
        assert a.tasks == p.tasks[:len(a.order)]
    b_orders = [a.order for a in got if a.group == "b"]
    assert len(set(b_orders)) == 5          # five participants of b: five of its six orders, no repeat
    # a measured level is taken as given, and the order balanced among that level's sessions
    forced = protocol_assign(p, sessions, group="a")
    assert forced.group == "a" and sorted(forced.order) == ["G", "K"]
    with pytest.raises(ValueError, match="unknown level"):
        protocol_assign(p, sessions, group="zzz")


def test_session_level_is_recorded_and_a_measured_factor_requires_it(tmp_path):
    from study.log import SessionHistory
    from study.runner import Runner
    from tests.test_runner import Clock

    proto = tmp_path / "p.toml"
    proto.write_text(BETWEEN_BASE + ONE_EACH.replace('factor = "teaching"', 'factor = "teaching"\nmeasured = true'))
    with pytest.raises(ValueError, match="give --level"):
        Runner(str(proto), "P01", tmp_path / "s", clock=Clock(), preview="off")
    with pytest.raises(ValueError, match="not a level"):
        Runner(str(proto), "P01", tmp_path / "s", clock=Clock(), preview="off", level="zzz")
    r = Runner(str(proto), "P01", tmp_path / "s", clock=Clock(), preview="off", level="gui")
    assert r.assignment.group == "gui" and r.assignment.order == ("G",)
    assert [s.condition for s in r.steps if s.phase == "teaching"] == ["G"]
    r.close()
    h = SessionHistory.read(tmp_path / "s" / "P01")
    assert h.group == "gui" and tuple(h.order) == ("G",)
    with pytest.raises(ValueError, match="declares no between-subjects factor"):
        Runner(str(BASE and (Path(__file__).resolve().parents[1] / "protocols" / "two-mode.toml")), "P02",
               tmp_path / "s", clock=Clock(), preview="off", level="gui")


def test_the_preference_offers_the_participants_own_conditions(tmp_path):
    from study.runner import Runner
    from study.session.steps import questions_for
    from tests.test_runner import Clock

    text = BASE + ONE_EACH.replace('conditions = ["K"]', 'conditions = ["K", "G"]').replace(
        'conditions = ["G"]', 'conditions = ["G", "K"]')
    r = Runner(_proto(text), "P01", tmp_path, clock=Clock(), preview="off")
    final = [s for s in r.steps if s.phase == "final_survey"][0]
    q = [q for _, q in questions_for(r.protocol, final) if q.id == "preference"][0]
    assert sorted(q.choices) == ["G", "K"]
    r.close()


# -- the tests, against scipy / pingouin / statsmodels -----------------------------------------
A = np.array([3, 5, 4, 6, 2, 5, 7, 4.0])
B = np.array([6, 7, 5, 8, 7, 6, 9.0])
C = np.array([4, 4, 6, 5, 3, 8.0])


def _groups(*samples):
    return [(lab, lab, np.asarray(x, float)) for lab, x in zip("ABC", samples)]


def test_mann_whitney_and_welch_t_match_scipy_and_pingouin():
    import pingouin as pg

    mw = between.mann_whitney(_groups(A, B), "y", seed=1)
    ref = sps.mannwhitneyu(A, B, alternative="two-sided")
    assert mw.statistic == pytest.approx(ref.statistic) and mw.p_value == pytest.approx(ref.pvalue)
    # rank-biserial r = 2U/(n1 n2) - 1, A lower: negative; pingouin's RBC has the same size
    assert mw.effect_size == pytest.approx(2 * ref.statistic / (len(A) * len(B)) - 1)
    assert abs(mw.effect_size) == pytest.approx(abs(float(pg.mwu(A, B)["RBC"].iloc[0])))
    assert mw.effect_size < 0 and mw.ci95[0] <= mw.effect_size <= mw.ci95[1]
    wt = between.welch_t(_groups(A, B), "y")
    ref = sps.ttest_ind(A, B, equal_var=False)
    assert wt.statistic == pytest.approx(ref.statistic) and wt.p_value == pytest.approx(ref.pvalue)
    assert wt.df == pytest.approx(ref.df)
    ci = ref.confidence_interval()
    assert wt.estimate == pytest.approx(A.mean() - B.mean())
    assert wt.estimate_ci == pytest.approx([ci.low, ci.high])
    sp = np.sqrt(((len(A) - 1) * A.var(ddof=1) + (len(B) - 1) * B.var(ddof=1)) / (len(A) + len(B) - 2))
    assert wt.effect_size == pytest.approx((A.mean() - B.mean()) / sp)     # Cohen's d, signed
    assert wt.ci95[0] < wt.effect_size < wt.ci95[1]
    assert between.apa(wt.to_dict()).startswith("Welch's t(")


def test_kruskal_and_welch_anova_match_scipy_and_statsmodels():
    from statsmodels.stats.oneway import anova_oneway

    kw = between.kruskal(_groups(A, B, C), "y", seed=2)
    ref = sps.kruskal(A, B, C)
    assert kw.statistic == pytest.approx(ref.statistic) and kw.p_value == pytest.approx(ref.pvalue)
    assert kw.df == 2 and kw.effect_size == pytest.approx(ref.statistic / (len(A) + len(B) + len(C) - 1))
    wa = between.welch_anova(_groups(A, B, C), "y")
    ref = anova_oneway([A, B, C], use_var="unequal")
    assert wa.statistic == pytest.approx(ref.statistic) and wa.p_value == pytest.approx(ref.pvalue)
    assert wa.df == pytest.approx([ref.df[0], ref.df[1]])


def test_too_few_or_constant_values_say_why():
    r = between.welch_t(_groups([1.0], B), "y")
    assert r.p_value is None and "A has 1" in r.note
    r = between.mann_whitney(_groups([2.0, 2.0], [2.0, 2.0]), "y")
    assert r.p_value is None and "same" in r.note


def _between_table(values: dict[str, np.ndarray], groups: dict[str, str] | None = None) -> pd.DataFrame:
    rows, i = [], 0
    for c, xs in values.items():
        for x in xs:
            i += 1
            rows.append({"participant": f"P{i:02d}", "condition": c, "position": 1, "task": "pour",
                         "teaching_time_s": 60.0 + x, "difficulty": x, "preference": None,
                         "env_successes": np.nan, "env_total": np.nan, "pre_edit_env_successes": np.nan,
                         **({"teaching": groups[c]} if groups else {})})
    return pd.DataFrame(rows)


def test_a_between_study_gets_independent_group_tests_and_no_within_ones():
    d = Design.from_protocol(_proto(BETWEEN_BASE + ONE_EACH))
    st = stats.analyze(_between_table({"K": A, "G": B}, {"K": "kin", "G": "gui"}), d)
    assert st["layout"]["kind"] == "between"
    names = {t["test"] for t in st["tests"]}
    assert {"mannwhitney", "welch_t"} <= names
    assert not names & {"wilcoxon", "ttest", "friedman", "mixed_anova"}
    prim = [t for t in st["tests"] if t["role"] == "primary" and t["measure"] == "difficulty"]
    assert len(prim) == 1 and prim[0]["test"] == "mannwhitney" and prim[0]["p_value"] is not None
    assert prim[0]["p_value"] == pytest.approx(sps.mannwhitneyu(A, B).pvalue)


def test_a_csv_of_one_condition_per_participant_is_read_as_between():
    from analysis.design import ConditionInfo

    d = Design((ConditionInfo("K", "K"), ConditionInfo("G", "G"), ConditionInfo("KG", "KG")), ("pour",), 600.0)
    st = stats.analyze(_between_table({"K": A, "G": B, "KG": C}), d)
    assert st["layout"]["kind"] == "between"
    kw = next(t for t in st["tests"] if t["test"] == "kruskal" and t["measure"] == "difficulty")
    assert kw["role"] == "primary" and kw["p_value"] == pytest.approx(sps.kruskal(A, B, C).pvalue)
    pairs = [t for t in st["tests"] if t["test"] == "mannwhitney" and t["measure"] == "difficulty"]
    assert len(pairs) == 3 and all(t["p_adjusted"] is not None for t in pairs)
    gh = [t for t in st["tests"] if t["test"] == "games_howell" and t["measure"] == "difficulty"]
    assert len(gh) == 3


def test_levels_with_their_own_conditions_are_tested_within_each_level():
    from analysis.design import ConditionInfo

    d = Design((ConditionInfo("K", "K"), ConditionInfo("G", "G"), ConditionInfo("KG", "KG")), ("pour", "box"),
               600.0, between="group", between_levels=(("a", "A"), ("b", "B")),
               level_conditions=(("a", ("K", "G")), ("b", ("K", "KG"))))
    rng = np.random.default_rng(3)
    rows = []
    for i in range(12):
        lv = "a" if i % 2 == 0 else "b"
        for pos, c in enumerate(("K", "G") if lv == "a" else ("K", "KG"), 1):
            rows.append({"participant": f"P{i:02d}", "condition": c, "position": pos, "task": "pour",
                         "group": lv, "teaching_time_s": float(rng.integers(50, 90)),
                         "difficulty": float(rng.integers(1, 8)), "preference": "K" if i % 3 else c,
                         "env_successes": np.nan, "env_total": np.nan, "pre_edit_env_successes": np.nan})
    st = stats.analyze(pd.DataFrame(rows), d)
    assert st["layout"]["kind"] == "levels"
    wil = [t for t in st["tests"] if t["test"] == "wilcoxon" and t["measure"] == "difficulty"]
    assert {t["name"] for t in wil} == {"difficulty [A]: Wilcoxon K vs G", "difficulty [B]: Wilcoxon K vs KG"}
    assert all(0 < t["n"] <= 6 for t in wil)   # the pairs used (zero differences dropped)
    mixed = next(t for t in st["tests"] if t["test"] == "mixed_anova" and t["measure"] == "difficulty")
    assert mixed["p_value"] is None and "different conditions" in mixed["note"]
    prefs = [t for t in st["tests"] if t["measure"] == "preference" and t["test"] == "chisquare"]
    assert [t["n"] for t in prefs] == [6, 6] and all(t["df"] == 1 for t in prefs)


def test_no_problem_for_a_question_the_protocol_does_not_ask(tmp_path):
    from analysis.load import load
    from study.simulated import simulate_participant

    proto = _proto(BETWEEN_BASE + ONE_EACH)
    simulate_participant("S01", 0, str(tmp_path), 0, protocol=proto, preview=False)
    data = load(tmp_path)
    assert not [p for p in data.problems if "preference" in p.message]


def test_the_vectorised_bootstrap_statistics_are_scipys():
    rng = np.random.default_rng(4)
    for _ in range(20):
        xs = [rng.integers(1, 6, rng.integers(3, 9)).astype(float) for _ in range(3)]
        assert between.kruskal_h(xs)[0] == pytest.approx(sps.kruskal(*xs).statistic)
        u = sps.mannwhitneyu(xs[0], xs[1]).statistic
        assert between.rank_biserial(xs[0], xs[1])[0] == pytest.approx(2 * u / (len(xs[0]) * len(xs[1])) - 1)


def test_a_between_report_speaks_of_its_own_design_only(tmp_path):
    from analysis.report import build_report

    rows = ["participant,condition,position,skill,teaching_time_s,difficulty,teaching,env_successes,env_total"]
    for i, (c, lv, x) in enumerate([("K", "kin", v) for v in A[:6]] + [("G", "gui", v) for v in B[:6]]):
        rows.append(f"P{i + 1:02d},{c},1,pour,{60 + x},{int(x)},{lv},{int(x)},15")
    csv = tmp_path / "results.csv"
    csv.write_text("\n".join(rows) + "\n")
    rep = build_report(csv, tmp_path / "rep", protocol=_proto(BETWEEN_BASE + ONE_EACH), robustness=False,
                       figure_formats=("png",), progress=False)
    md = (rep.out / "report.md").read_text()
    assert "paper" not in md.lower()
    for key in ("teaching_time_s", "difficulty", "env_successes"):   # the measures with values
        assert f"{key} by mannwhitney (alpha = 0.05): U = " in md
    assert "Wilcoxon" not in md.split("## All tests")[0]
    assert "difficulty by mannwhitney (alpha = 0.05): U = " in md
    assert "Design: each teaching level gets one condition" in md
    assert "preference" not in md.split("## Data problems")[1].split("##")[0]
