"""analysis.stats against scipy/statsmodels directly, on known data."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from analysis import stats


def _table(wide: dict[str, list[float]], column: str, prefs: list | None = None) -> pd.DataFrame:
    rows = []
    n = len(next(iter(wide.values())))
    for i in range(n):
        for c in ("K", "G", "KG"):
            rows.append({"participant": f"P{i + 1:02d}", "condition": c, column: wide[c][i],
                         "preference": prefs[i] if prefs else None,
                         "env_successes": np.nan, "env_total": np.nan,
                         "pre_edit_env_successes": np.nan})
    return pd.DataFrame(rows)


TIME = {"K": [120, 200, 150, 300, 180, 260, 90, 210],
        "G": [140, 180, 200, 280, 150, 330, 120, 190],
        "KG": [260, 310, 250, 420, 300, 390, 200, 330]}


def test_describe_matches_numpy_and_t_interval():
    d = stats.describe(_table(TIME, "t"), "t")
    x = np.array(TIME["G"], float)
    assert d["G"]["n"] == 8
    assert d["G"]["mean"] == pytest.approx(x.mean())
    assert d["G"]["sd"] == pytest.approx(x.std(ddof=1))
    lo, hi = sps.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=sps.sem(x))
    assert d["G"]["ci95"] == pytest.approx([lo, hi])


def test_friedman_and_kendalls_w():
    t = _table(TIME, "t")
    r = stats.friedman(t, "t")
    ref = sps.friedmanchisquare(TIME["K"], TIME["G"], TIME["KG"])
    assert r.statistic == pytest.approx(ref.statistic)
    assert r.p_value == pytest.approx(ref.pvalue)
    assert r.df == 2 and r.n == 8
    assert r.effect_size == pytest.approx(ref.statistic / (8 * 2))
    # Kendall's W from its definition (no ties within a participant here)
    ranks = np.array([sps.rankdata([TIME[c][i] for c in ("K", "G", "KG")]) for i in range(8)])
    R = ranks.sum(axis=0)
    w = 12 * ((R - R.mean()) ** 2).sum() / (8 ** 2 * (3 ** 3 - 3))
    assert r.effect_size == pytest.approx(w)
    assert r.ci95 is not None and r.ci95[0] <= r.effect_size <= r.ci95[1] + 1e-9


def test_anova_rm_matches_statsmodels_and_partial_eta():
    from statsmodels.stats.anova import AnovaRM
    t = _table(TIME, "t")
    r = stats.anova_rm(t, "t")
    ref = AnovaRM(t, "t", "participant", within=["condition"]).fit().anova_table.iloc[0]
    assert r.statistic == pytest.approx(ref["F Value"])
    assert r.p_value == pytest.approx(ref["Pr > F"])
    assert r.df == [ref["Num DF"], ref["Den DF"]]
    # partial eta^2 = SS_effect / (SS_effect + SS_error), computed by hand
    x = np.array([TIME[c] for c in ("K", "G", "KG")], float).T   # n x k
    gm = x.mean()
    ss_cond = 8 * ((x.mean(axis=0) - gm) ** 2).sum()
    ss_subj = 3 * ((x.mean(axis=1) - gm) ** 2).sum()
    ss_err = ((x - gm) ** 2).sum() - ss_cond - ss_subj
    assert r.effect_size == pytest.approx(ss_cond / (ss_cond + ss_err))


def test_complete_cases_only_and_reports_who_was_left_out():
    t = _table(TIME, "t")
    t.loc[(t.participant == "P03") & (t.condition == "G"), "t"] = np.nan
    r = stats.friedman(t, "t")
    assert r.n == 7
    assert r.details["excluded_participants"] == ["P03"]
    keep = [i for i in range(8) if i != 2]
    ref = sps.friedmanchisquare(*[[TIME[c][i] for i in keep] for c in ("K", "G", "KG")])
    assert r.statistic == pytest.approx(ref.statistic)
    # pairwise tests use pairwise complete cases: K vs KG keeps P03
    pairs = {tuple(p.details[k] for k in ("a", "b")): p for p in stats.wilcoxon_pairs(t, "t")}
    assert pairs[("K", "KG")].n == 8 and pairs[("K", "G")].n == 7


def test_wilcoxon_pairs_holm_and_r():
    from statsmodels.stats.multitest import multipletests
    t = _table(TIME, "t")
    res = stats.wilcoxon_pairs(t, "t")
    raw = []
    for r, (a, b) in zip(res, stats.PAIRS):
        ref = sps.wilcoxon(TIME[a], TIME[b])
        assert r.statistic == pytest.approx(ref.statistic)
        assert r.p_value == pytest.approx(ref.pvalue)
        z = sps.norm.isf(ref.pvalue / 2)
        d = np.subtract(TIME[a], TIME[b]).astype(float)
        nz = d[d != 0]
        rk = sps.rankdata(np.abs(nz))
        sign = np.sign(rk[nz > 0].sum() - rk[nz < 0].sum())
        assert r.effect_size == pytest.approx(sign * z / math.sqrt(8))
        raw.append(ref.pvalue)
    holm = multipletests(raw, method="holm")[1]
    assert [r.p_adjusted for r in res] == pytest.approx(list(holm))
    # K-GUI takes longer than both: negative r for K vs KG
    assert res[1].effect_size < 0


def test_tests_that_cannot_run_say_why():
    t = _table({"K": [3, 3], "G": [3, 3], "KG": [3, 3]}, "d")
    r = stats.friedman(t, "d")
    assert r.p_value is None and "same value" in r.note
    w = stats.wilcoxon_pairs(t, "d")
    assert all(x.p_value is None and x.note for x in w)
    one = _table({"K": [1], "G": [2], "KG": [3]}, "d")
    assert stats.anova_rm(one, "d").p_value is None
    assert "at least" in stats.friedman(one, "d").note


def _brute_multinomial(counts, probs):
    n, k = sum(counts), len(counts)
    def pmf(x):
        return math.factorial(n) / math.prod(math.factorial(v) for v in x) * math.prod(
            p ** v for p, v in zip(probs, x))
    p_obs = pmf(counts)
    total = 0.0
    for x in itertools.product(range(n + 1), repeat=k):
        if sum(x) == n and pmf(x) <= p_obs * (1 + 1e-9):
            total += pmf(x)
    return total


@pytest.mark.parametrize("counts", [(0, 3, 7), (3, 3, 4), (10, 0, 0), (1, 2, 2), (5, 1, 0)])
def test_exact_multinomial_against_brute_force(counts):
    e = stats.exact_multinomial(counts)
    assert e["p_probability"] == pytest.approx(_brute_multinomial(counts, [1 / 3] * 3))
    assert e["n_outcomes"] == math.comb(sum(counts) + 2, 2)
    assert 0 < e["p_probability"] <= 1 and 0 < e["p_chisquare"] <= 1


@pytest.mark.parametrize("k,n", [(2, 7), (0, 9), (5, 10), (3, 12)])
def test_exact_multinomial_two_categories_is_the_binomial_test(k, n):
    e = stats.exact_multinomial([k, n - k])
    assert e["p_probability"] == pytest.approx(sps.binomtest(k, n, 0.5).pvalue)


def test_preference_chisquare_and_exact():
    prefs = ["KG"] * 7 + ["K"] * 3
    t = _table({c: [1] * 10 for c in ("K", "G", "KG")}, "d", prefs)
    chi, exact = stats.preference_tests(t)
    ref = sps.chisquare([3, 0, 7])
    assert chi.statistic == pytest.approx(ref.statistic)
    assert chi.p_value == pytest.approx(ref.pvalue)
    assert chi.df == 2 and chi.n == 10
    assert chi.effect_size == pytest.approx(math.sqrt(ref.statistic / 10))
    assert chi.details["cramers_v"] == pytest.approx(math.sqrt(ref.statistic / 10 / 2))
    assert "approximate" in chi.note          # expected 3.3 < 5
    assert exact.p_value == pytest.approx(_brute_multinomial((3, 0, 7), [1 / 3] * 3))


def test_preference_ignores_blank_answers():
    prefs = ["KG", "KG", None, "K"]
    t = _table({c: [1] * 4 for c in ("K", "G", "KG")}, "d", prefs)
    assert stats.preference_counts(t) == {"K": 1, "G": 0, "KG": 2}
    chi, _ = stats.preference_tests(t)
    assert chi.n == 3 and chi.details["no_preference"] == ["P03"]


def test_analyze_is_json_safe_and_complete():
    import json
    t = _table(TIME, "teaching_time_s", ["KG"] * 5 + ["K"] * 3)
    t["difficulty"] = np.tile([2, 5, 4], 8).astype(float)
    rng = np.random.default_rng(1)
    t["env_successes"] = rng.integers(0, 16, len(t)).astype(float)
    t["env_total"] = 15.0
    t.loc[t.condition == "KG", "pre_edit_env_successes"] = rng.integers(0, 16, 8).astype(float)
    out = stats.analyze(t)
    text = json.dumps(out, allow_nan=False)
    assert "Kendall" in text
    for test in out["tests"]:
        for key in ("name", "statistic", "df", "p_value", "effect_size", "n"):
            assert key in test
    names = [x["name"] for x in out["tests"]]
    assert "teaching_time_s: repeated-measures ANOVA" in names
    assert any(n.startswith("env_successes: Wilcoxon K-GUI after vs before") for n in names)
    tot = out["robustness_totals"]["K"]
    assert tot["successes"] == t.loc[t.condition == "K", "env_successes"].sum()
    assert tot["total"] == 120


def test_wilcoxon_r_is_not_negative_zero():
    """p = 1 gives z = 0; with more negative rank weight the report used to print r = -0.00."""
    from analysis.stats import paired_wilcoxon

    r = paired_wilcoxon([3, 5, 5, 5], [4, 5, 5, 5], "x")
    assert r.p_value == 1.0 and r.effect_size == 0.0
    assert math.copysign(1.0, r.effect_size) == 1.0 and math.copysign(1.0, r.details["z"]) == 1.0
