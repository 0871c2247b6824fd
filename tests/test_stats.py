"""Every statistic against an independent computation on fixed data.

Each expected value is written in the test with where it came from: worked by hand (the
arithmetic is in the comment), from a textbook formula coded here in plain numpy, or from the
distribution function of scipy applied to a hand-computed statistic.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from analysis import apa, order, preference, stats, within
from analysis.design import ConditionInfo, Design
from analysis.results import TestResult

PAPER3 = Design((ConditionInfo("K", "Kinesthetic", "kinesthetic"), ConditionInfo("G", "GUI", "gui"),
                 ConditionInfo("KG", "K-GUI", "kgui")), ("platter", "pour", "box"), 600.0, 540.0)
TWO = Design((ConditionInfo("A", "Alpha"), ConditionInfo("B", "Beta")), ("pour", "box"), 300.0)


def _table(wide: dict[str, list[float]], column: str, prefs: list | None = None) -> pd.DataFrame:
    rows = []
    n = len(next(iter(wide.values())))
    for i in range(n):
        for pos, c in enumerate(wide, 1):
            rows.append({"participant": f"P{i + 1:02d}", "condition": c, column: wide[c][i],
                         "position": (pos + i) % len(wide) + 1, "task": None,
                         "preference": prefs[i] if prefs else None,
                         "env_successes": np.nan, "env_total": np.nan,
                         "pre_edit_env_successes": np.nan})
    return pd.DataFrame(rows)


TIME = {"K": [120, 200, 150, 300, 180, 260, 90, 210],
        "G": [140, 180, 200, 280, 150, 330, 120, 190],
        "KG": [260, 310, 250, 420, 300, 390, 200, 330]}


def _wide(d: dict) -> pd.DataFrame:
    w = pd.DataFrame(d)
    w.index = [f"P{i + 1:02d}" for i in range(len(w))]
    w.index.name = "participant"
    return w


# ---------------------------------------------------------------------------------------------
def test_describe_matches_numpy_and_t_interval():
    d = stats.describe(_table(TIME, "t"), "t", ["K", "G", "KG"])
    x = np.array(TIME["G"], float)
    assert d["G"]["n"] == 8
    assert d["G"]["mean"] == pytest.approx(x.mean())
    assert d["G"]["sd"] == pytest.approx(x.std(ddof=1))
    lo, hi = sps.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=sps.sem(x))
    assert d["G"]["ci95"] == pytest.approx([lo, hi])
    # quartiles of 120,140,150,180,190,200,280,330 (linear interpolation, numpy default):
    # q1 at rank 2.75 -> 140 + 0.75 * 10 = 147.5; q3 at rank 5.25 -> 200 + 0.25 * 80 = 220
    assert (d["G"]["q1"], d["G"]["q3"]) == (147.5, 220.0)


def test_friedman_by_hand():
    # ranks per row (1 = smallest): (1,2,3), (1,2,3), (1,3,2), (2,1,3) -> R = (5, 8, 11)
    # Q = 12 / (n k (k+1)) sum R^2 - 3 n (k+1) = 12/48 * 210 - 48 = 4.5; chi2(2) sf = exp(-4.5/2)
    w = _wide({"A": [1, 1, 1, 5], "B": [2, 2, 3, 4], "C": [3, 3, 2, 6]})
    r = within.friedman(w, "y")
    assert r.statistic == pytest.approx(4.5)
    assert r.p_value == pytest.approx(math.exp(-2.25))
    assert r.effect_size == pytest.approx(4.5 / (4 * 2))        # Kendall's W = 0.5625
    assert r.df == 2 and r.n == 4


def test_friedman_vectorised_bootstrap_equals_scipy_per_resample():
    """The bootstrap's one-array Friedman statistic equals scipy's, ties included."""
    x = np.array([TIME[c] for c in ("K", "G", "KG")], float).T
    x[0, 1] = x[0, 0]                                    # a tie within a participant
    idx = np.random.default_rng(3).integers(0, 8, size=(25, 8))
    vec = within.friedman_statistic(x[idx])
    loop = [sps.friedmanchisquare(*x[i].T).statistic for i in idx]
    assert vec == pytest.approx(loop)


def _gg_hf_mauchly_by_hand(x: np.ndarray):
    """Textbook formulas: S = covariance of orthonormal (Helmert) contrasts of the k conditions.
    GG epsilon = tr(S)^2 / ((k-1) tr(S^2)); Mauchly W = det(S) / (tr(S)/(k-1))^(k-1);
    HF epsilon (Huynh & Feldt 1976) = (n (k-1) eps_gg - 2) / ((k-1) (n - 1 - (k-1) eps_gg))."""
    n, k = x.shape
    h = np.zeros((k, k - 1))
    for j in range(1, k):
        h[:j, j - 1] = 1
        h[j, j - 1] = -j
        h[:, j - 1] /= np.linalg.norm(h[:, j - 1])
    s = np.cov(x @ h, rowvar=False)
    p = k - 1
    gg = np.trace(s) ** 2 / (p * np.trace(s @ s))
    w = np.linalg.det(s) / (np.trace(s) / p) ** p
    hf = (n * p * gg - 2) / (p * (n - 1 - p * gg))
    return gg, w, hf


def test_anova_rm_corrections_by_hand():
    x = np.array([TIME[c] for c in ("K", "G", "KG")], float).T   # n x k
    n, k = x.shape
    gm = x.mean()
    ss_c = n * ((x.mean(axis=0) - gm) ** 2).sum()
    ss_s = k * ((x.mean(axis=1) - gm) ** 2).sum()
    ss_e = ((x - gm) ** 2).sum() - ss_c - ss_s
    f = (ss_c / (k - 1)) / (ss_e / ((n - 1) * (k - 1)))
    gg, w, hf = _gg_hf_mauchly_by_hand(x)
    r = within.anova_rm(_wide({c: TIME[c] for c in ("K", "G", "KG")}), "t")
    assert r.statistic == pytest.approx(f)
    assert r.details["p_uncorrected"] == pytest.approx(sps.f.sf(f, 2, 14))
    assert r.details["epsilon_gg"] == pytest.approx(gg)
    assert r.details["mauchly_w"] == pytest.approx(w)
    assert r.details["epsilon_hf"] == pytest.approx(min(1.0, hf))
    assert r.p_value == pytest.approx(sps.f.sf(f, 2 * gg, 14 * gg))           # GG-corrected
    assert r.details["p_hf"] == pytest.approx(sps.f.sf(f, 2 * min(1, hf), 14 * min(1, hf)))
    assert r.df == pytest.approx([2 * gg, 14 * gg])
    assert r.effect_size == pytest.approx(ss_c / (ss_c + ss_e))
    assert r.ci95[0] < r.effect_size < r.ci95[1]
    assert "Greenhouse-Geisser" in r.note and "Mauchly" in r.note


def test_anova_rm_sphericity_violated_example():
    """A design whose third condition varies far more: GG epsilon well below 1, corrected p larger."""
    rng = np.random.default_rng(5)
    base = rng.normal(0, 1, 12)
    w = _wide({"A": base + rng.normal(0, 0.2, 12), "B": base + 0.5 + rng.normal(0, 0.2, 12),
               "C": base + 3 + rng.normal(0, 3, 12)})
    r = within.anova_rm(w, "y")
    gg, mw, _ = _gg_hf_mauchly_by_hand(w.to_numpy())
    assert gg < 0.7 and r.details["epsilon_gg"] == pytest.approx(gg)
    assert r.details["mauchly_p"] < 0.05 and r.details["mauchly_w"] == pytest.approx(mw)
    f = r.statistic
    assert r.p_value == pytest.approx(sps.f.sf(f, 2 * gg, 22 * gg))


def test_hodges_lehmann_exact_ci_by_hand():
    # d = 1..8: Walsh averages (i + j)/2, i <= j: 36 of them. The signed-rank null for n = 8:
    # subsets of {1..8} with sum <= 3: {}, {1}, {2}, {3}, {1,2} -> 5/256 = 0.0195 < 0.025;
    # sum <= 4 adds {4}, {1,3} -> 7/256 = 0.0273 >= 0.025, so c = 4 (R: qsignrank(0.025, 8) = 4).
    # Sorted Walsh averages start 1, 1.5, 2, 2: the 4th is 2; by symmetry the 33rd is 9 - 2 = 7.
    # Achieved confidence 1 - 2 * 5/256 = 0.9609. HL = median of the Walsh averages = 4.5.
    hl = within.hodges_lehmann(np.arange(1, 9))
    assert hl["estimate"] == 4.5
    assert hl["ci"] == [2.0, 7.0]
    assert hl["achieved_level"] == pytest.approx(1 - 2 * 5 / 256)


def test_hodges_lehmann_interval_agrees_with_the_signed_rank_test():
    """Issue 12: the report's interval (a bootstrap of the median) contained 0 while the test
    rejected. The exact HL interval cannot: the number of negative Walsh averages is W-, so the
    interval excludes 0 exactly when min(W+, W-) <= c - 1, i.e. when the exact p < alpha."""
    rng = np.random.default_rng(11)
    disagree = 0
    for _ in range(300):
        d = rng.normal(rng.uniform(-1, 1), 1, 10)
        r = within.wilcoxon(d, np.zeros(10), "t", "t")
        excludes = r.estimate_ci[0] > 0 or r.estimate_ci[1] < 0
        disagree += excludes != (r.p_value < 0.05)
    assert disagree == 0


def test_signrank_null_distribution_by_enumeration():
    n = 6
    counts = within.signrank_counts(n)
    brute = np.zeros(n * (n + 1) // 2 + 1)
    for signs in itertools.product((0, 1), repeat=n):
        brute[sum(r for r, s in zip(range(1, n + 1), signs) if s)] += 1
    assert counts.tolist() == brute.tolist()


def test_wilcoxon_drops_zeros_and_says_so():
    # differences 0, 0, 1, 2, -3, 4, 5, 6: two zeros dropped -> n = 6
    x = np.array([5, 5, 6, 7, 2, 9, 10, 11], float)
    y = np.array([5, 5, 5, 5, 5, 5, 5, 5], float)
    r = within.wilcoxon(x, y, "t", "t")
    assert r.n == 6 and r.details["n_zero_dropped"] == 2 and r.details["n_pairs"] == 8
    assert "2 of 8 pairs had no difference" in r.note
    # W = min(W+, W-): ranks of |1, 2, -3, 4, 5, 6| are 1..6; W- = 3, W+ = 18
    assert r.statistic == 3.0
    # exact two-sided p: P(W+ <= 3) for n = 6 = #{sum <= 3} / 64 = 5 / 64; doubled
    assert r.p_value == pytest.approx(2 * 5 / 64)
    # rank-biserial (W+ - W-) / (W+ + W-) = 15 / 21
    assert r.effect_size == pytest.approx(15 / 21)
    # HL estimate of 1, 2, -3, 4, 5, 6 from its 21 Walsh averages (median = the 11th)
    d = np.array([1, 2, -3, 4, 5, 6], float)
    walsh = sorted((d[i] + d[j]) / 2 for i in range(6) for j in range(i, 6))
    assert r.estimate == walsh[10]
    # n = 6: P(W+ <= 0) = 1/64 = 0.0156 < 0.025, P(W+ <= 1) = 2/64 = 0.031 -> c = 1: CI [min, max]
    assert r.estimate_ci == [walsh[0], walsh[-1]]


def test_wilcoxon_with_ties_is_the_exact_permutation_test():
    """With tied |d|, the p value is the exact permutation test of the signed midranks: all
    2^8 sign assignments enumerated here (12 of 256 as extreme as |W+ - 18| = 13.5)."""
    d = np.array([1, 1, 2, -3, 4, 4, 5, 6], float)
    r = within.wilcoxon(d, np.zeros(8), "t", "t")
    ranks = sps.rankdata(np.abs(d))
    obs = ranks[d > 0].sum()
    ws = np.array([sum(ri for ri, s in zip(ranks, signs) if s)
                   for signs in itertools.product((0, 1), repeat=8)])
    assert r.p_value == pytest.approx(np.mean(np.abs(ws - ranks.sum() / 2) >= abs(obs - ranks.sum() / 2) - 1e-9))
    assert r.p_value == pytest.approx(12 / 256)
    assert "exact permutation" in r.note


def test_paired_t_by_hand():
    # d = 1..5: mean 3, sd sqrt(2.5), se = sqrt(0.5); t = 3 / sqrt(0.5) = 4.2426, df = 4
    x, y = np.array([2, 4, 6, 8, 10], float), np.array([1, 2, 3, 4, 5], float)
    r = within.paired_t(x, y, "t", "t")
    t = 3 / math.sqrt(0.5)
    assert r.statistic == pytest.approx(t) and r.df == 4
    assert r.p_value == pytest.approx(2 * sps.t.sf(t, 4))
    h = sps.t.ppf(0.975, 4) * math.sqrt(0.5)                    # 2.7764 * 0.7071 = 1.9632
    assert r.estimate_ci == pytest.approx([3 - h, 3 + h])
    assert r.effect_size == pytest.approx(3 / math.sqrt(2.5))   # d_z = 1.897
    # the d_z CI ends are the noncentrality parameters (/ sqrt n) that put t at the 97.5 / 2.5 %
    lo, hi = r.ci95
    assert sps.nct.cdf(t, 4, lo * math.sqrt(5)) == pytest.approx(0.975, abs=1e-6)
    assert sps.nct.cdf(t, 4, hi * math.sqrt(5)) == pytest.approx(0.025, abs=1e-6)


def test_holm_by_hand():
    # p = .01, .04, .03 -> sorted .01 * 3 = .03; .03 * 2 = .06; .04 * 1 = .04 -> max(.06, .04)
    rs = [TestResult("a", "x", p_value=0.01), TestResult("b", "x", p_value=0.04),
          TestResult("c", "x", p_value=0.03)]
    within.holm(rs)
    assert [r.p_adjusted for r in rs] == pytest.approx([0.03, 0.06, 0.06])
    from statsmodels.stats.multitest import multipletests
    p = np.random.default_rng(2).uniform(0, 0.2, 7)
    assert within.holm_adjust(p) == pytest.approx(multipletests(p, method="holm")[1])


def test_chisquare_preference_by_hand():
    # 0 / 3 / 7 (the paper's counts): expected 10/3 each; chi2 = (100/9 + 1/9 + 121/9) / (10/3)
    # = 24.667 / 3.333 = 7.4; p = chi2(2) sf = exp(-7.4 / 2) = 0.0247; w = sqrt(7.4 / 10)
    prefs = ["K"] * 3 + ["KG"] * 7
    t = _table({c: [1] * 10 for c in ("K", "G", "KG")}, "d", prefs)
    chi, exact = preference.tests(t, ["G", "K", "KG"], {"G": "GUI", "K": "Kinesthetic", "KG": "K-GUI"})
    assert chi.statistic == pytest.approx(7.4)
    assert chi.p_value == pytest.approx(math.exp(-3.7))
    assert chi.effect_size == pytest.approx(math.sqrt(0.74))
    assert chi.details["counts"] == {"GUI": 0, "Kinesthetic": 3, "K-GUI": 7}
    assert apa.result(chi.to_dict()).startswith("χ²(2, N = 10) = 7.40, p = .025")
    # the w CI ends are the noncentralities (N w^2) putting 7.4 at the upper / lower 2.5 % tail,
    # the upper one capped at sqrt(2), the largest w with 3 options
    lo, hi = chi.ci95
    assert sps.ncx2.sf(7.4, 2, 10 * lo ** 2) == pytest.approx(0.025, abs=1e-6)
    assert hi == pytest.approx(math.sqrt(2))
    lo, hi = preference.w_ci(3.0, 2, 30)
    assert lo == 0.0                                         # p = .22: lambda = 0 fits
    assert sps.ncx2.cdf(3.0, 2, 30 * hi ** 2) == pytest.approx(0.025, abs=1e-6)
    assert exact.p_value == pytest.approx(_brute_multinomial((0, 3, 7), [1 / 3] * 3))


def _brute_multinomial(counts, probs):
    n, k = sum(counts), len(counts)

    def pmf(x):
        return math.factorial(n) / math.prod(math.factorial(v) for v in x) * math.prod(
            p ** v for p, v in zip(probs, x))
    p_obs = pmf(counts)
    return sum(pmf(x) for x in itertools.product(range(n + 1), repeat=k)
               if sum(x) == n and pmf(x) <= p_obs * (1 + 1e-9))


@pytest.mark.parametrize("counts", [(0, 3, 7), (3, 3, 4), (10, 0, 0), (1, 2, 2), (5, 1, 0)])
def test_exact_multinomial_against_brute_force(counts):
    e = preference.exact_multinomial(counts)
    assert e["p_probability"] == pytest.approx(_brute_multinomial(counts, [1 / 3] * 3))
    assert e["n_outcomes"] == math.comb(sum(counts) + 2, 2)


@pytest.mark.parametrize("k,n", [(2, 7), (0, 9), (5, 10), (3, 12)])
def test_exact_multinomial_two_categories_is_the_binomial_test(k, n):
    assert preference.exact_multinomial([k, n - k])["p_probability"] == pytest.approx(
        sps.binomtest(k, n, 0.5).pvalue)


def test_exact_multinomial_falls_back_to_monte_carlo_with_a_note():
    """2,000 participants: 2,003,001 outcomes; the Monte Carlo p agrees with the chi-square p."""
    e = preference.exact_multinomial([600, 700, 700], max_outcomes=2_000_000)
    assert e["method"].startswith("Monte Carlo") and "too many" in e["method"]
    chi_p = sps.chisquare([600, 700, 700]).pvalue          # large N: the asymptotic p is good
    assert abs(e["p_chisquare"] - chi_p) < 4 * e["mc_se"] + 0.005


def test_wilson_interval_is_statsmodels_and_the_formula():
    # Wilson (1927) by hand for 38 / 60: centre (p + z^2/2n) / (1 + z^2/n), half-width below
    s, n, z = 38, 60, sps.norm.ppf(0.975)
    p = s / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    assert stats.wilson_ci(s, n) == pytest.approx((c - h, c + h))


def test_rank_biserial_by_hand():
    # d = 1, 2, -3, 4: ranks 1..4; W+ = 7, W- = 3 -> (7 - 3) / 10
    assert float(within.rank_biserial(np.array([1, 2, -3, 4.0]))) == pytest.approx(0.4)
    many = within.rank_biserial(np.array([[1, 2, -3, 4.0], [-1, -2, -3, 4.0]]))
    assert many.tolist() == pytest.approx([0.4, (4 - 6) / 10])


def test_mixed_model_equals_the_within_participant_ols_on_a_balanced_latin_square():
    """Each participant has each condition and each position once, so condition and position are
    orthogonal to the participants and the GLS (MixedLM) fixed effects equal the OLS estimates
    with participant dummies (the within estimator), computed here with numpy lstsq."""
    rng = np.random.default_rng(1)
    conds, rows = ["K", "G", "KG"], []
    latin = [("K", "G", "KG"), ("G", "KG", "K"), ("KG", "K", "G")]
    effect = {"K": 0.0, "G": 20.0, "KG": 90.0}
    for i in range(12):
        u = rng.normal(0, 30)
        for pos, c in enumerate(latin[i % 3], 1):
            rows.append({"participant": f"P{i:02d}", "condition": c, "position": pos,
                         "y": 200 + u + effect[c] + 15 * pos + rng.normal(0, 20)})
    t = pd.DataFrame(rows)
    mm = order.mixed_model(t, "y", conds)
    co = mm["models"]["condition + position"]["coefficients"]
    x = np.column_stack([(t.condition == "G"), (t.condition == "KG"), (t.position == 2),
                         (t.position == 3)] + [(t.participant == p) for p in sorted(t.participant.unique())]
                        ).astype(float)
    beta = np.linalg.lstsq(x, t.y.to_numpy(), rcond=None)[0]
    assert co["C(condition)[T.G]"]["estimate"] == pytest.approx(beta[0], abs=1e-4)
    assert co["C(condition)[T.KG]"]["estimate"] == pytest.approx(beta[1], abs=1e-4)
    assert co["C(position)[T.3]"]["estimate"] == pytest.approx(beta[3], abs=1e-4)
    assert "C(condition)" in mm["models"]["condition + position"]["wald"]


def test_confound_cell_counts():
    t = pd.DataFrame({"participant": ["a", "a", "b", "b"], "condition": ["A", "B", "B", "A"],
                      "task": ["pour", "box", "pour", "box"], "position": [1, 2, 1, 2]})
    cf = order.confound(t, ["A", "B"], ["pour", "box"])
    assert cf["cells"] == {"A": {"pour": 1, "box": 1}, "B": {"pour": 1, "box": 1}}
    assert cf["task_is_position"] is True


def test_two_conditions_use_wilcoxon_and_t_as_the_omnibus():
    a = [100, 120, 90, 150, 130, 110]
    b = [140, 150, 100, 190, 160, 115]
    t = _table({"A": a, "B": b}, "teaching_time_s", ["A", "A", "B", "A", "B", "A"])
    out = stats.analyze(t, TWO)
    kinds = [(x["measure"], x["test"]) for x in out["tests"]]
    assert ("teaching_time_s", "wilcoxon") in kinds and ("teaching_time_s", "ttest") in kinds
    assert ("teaching_time_s", "friedman") not in kinds and ("teaching_time_s", "anova_rm") not in kinds
    wil = stats.find_test(out, "teaching_time_s: Wilcoxon")
    assert wil["role"] == "primary" and wil["p_adjusted"] is None     # the omnibus: no Holm
    assert wil["p_value"] == pytest.approx(sps.wilcoxon(a, b).pvalue)
    assert out["preference_counts"] == {"A": 4, "B": 2}


def test_tests_that_cannot_run_say_why():
    w = _wide({"K": [3, 3], "G": [3, 3], "KG": [3, 3]})
    r = within.friedman(w, "d")
    assert r.p_value is None and "same value" in r.note
    one = _wide({"K": [1], "G": [2], "KG": [3]})
    assert within.anova_rm(one, "d").p_value is None
    assert "at least" in within.friedman(one, "d").note
    assert "at least 2 pairs" in within.wilcoxon([1, 2], [1, 2], "x").note


def test_analyze_is_json_safe_roles_and_apa():
    import json
    t = _table(TIME, "teaching_time_s", ["KG"] * 5 + ["K"] * 3)
    t["difficulty"] = np.tile([2, 5, 4], 8).astype(float)
    rng = np.random.default_rng(1)
    t["env_successes"] = rng.integers(0, 16, len(t)).astype(float)
    t["env_total"] = 15.0
    t.loc[t.condition == "KG", "pre_edit_env_successes"] = rng.integers(0, 16, 8).astype(float)
    t["task"] = "pour"
    from study.protocol import load_protocol
    design = Design.from_protocol(load_protocol())
    out = stats.analyze(t, design)
    json.dumps(out, allow_nan=False)
    roles = {(x["measure"], x["test"]): x["role"] for x in out["tests"]}
    assert roles[("teaching_time_s", "friedman")] == "primary"
    assert roles[("teaching_time_s", "anova_rm")] == "secondary"
    assert roles[("preference", "chisquare")] == "primary"
    assert roles[("env_successes", "friedman")] == "primary"
    anova = stats.find_test(out, "teaching_time_s: repeated-measures ANOVA")
    assert anova["apa"].startswith("F(") and "Greenhouse-Geisser" in anova["apa"]
    tot = out["robustness_totals"]["K"]
    assert tot["successes"] == t.loc[t.condition == "K", "env_successes"].sum() and tot["total"] == 120
    assert out["pre_vs_post"]["KG"]["n"] == 8


def test_apa_formatting():
    assert apa.p(0.0247) == "p = .025" and apa.p(0.0004) == "p < .001"
    assert apa.bounded(0.64) == ".64" and apa.bounded(-0.3) == "-.30"
    assert apa.dfnum(1.2734) == "1.27" and apa.dfnum(11.46) == "11.5" and apa.dfnum(2.0) == "2"


def test_wilcoxon_says_which_null_scipy_used_and_what_few_pairs_cannot_give():
    from analysis import apa, within

    rng = np.random.default_rng(3)
    tied20 = rng.integers(1, 6, 20).astype(float)
    r = within.wilcoxon(tied20, np.full(20, 3.0), "t")
    assert r.details["method"] == "normal approximation" and "normal approximation" in r.note
    assert r.p_value == pytest.approx(sps.wilcoxon(tied20[tied20 != 3] - 3).pvalue)
    r = within.wilcoxon([1.0, 2, 2, 4, 5], [0.0] * 5, "t")
    assert r.details["method"] == "exact permutation (midranks)"
    two = within.wilcoxon([5.0, 9.0], [1.0, 2.0], "t")        # n = 2: the HL interval is a 50 % one
    assert two.details["hl_achieved_level"] == pytest.approx(0.5)
    line = apa.result({**two.to_dict(), "details": two.details})
    assert "(achieved confidence 50 %: too few pairs for 95 %)" in line
    assert two.ci95 is None and "no bootstrap interval" in two.note   # 3 distinct resamples of 2
    six = within.wilcoxon(np.arange(1.0, 7.0), np.zeros(6), "t")
    assert six.ci95 is not None and "achieved confidence" not in apa.result(six.to_dict())
