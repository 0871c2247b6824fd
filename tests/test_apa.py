"""APA strings (Unicode symbols, p bounds, no negative zero) and LaTeX tables, table-driven."""

from __future__ import annotations

import pandas as pd
import pytest

from analysis import apa, tables


@pytest.mark.parametrize("x, want", [
    (0.0004, "p < .001"), (0.001, "p = .001"), (0.0249, "p = .025"), (0.05, "p = .050"),
    (0.83, "p = .830"), (0.9994, "p = .999"), (0.9995, "p > .999"), (1.0, "p > .999"),
    (None, "p = NA"), (float("nan"), "p = NA")])
def test_p(x, want):
    assert apa.p(x) == want


@pytest.mark.parametrize("x, want", [(0.0004, "< .001"), (0.5, ".500"), (1.0, "> .999"), (None, "NA")])
def test_bare_p(x, want):
    assert apa.bare_p(x) == want


@pytest.mark.parametrize("fn, x, want", [
    (apa.bounded, -0.001, ".00"), (apa.bounded, -0.004, ".00"), (apa.bounded, -0.3, "-.30"),
    (apa.bounded, 0.64, ".64"), (apa.bounded, 1.0, "1.00"), (apa.bounded, 0.999, "1.00"),
    (apa.bounded, -0.999, "-1.00"), (apa.num, -0.001, "0.00"), (apa.num, -1e-14, "0.00"),
    (apa.num, -0.5, "-0.50"), (apa.num, 7.4, "7.40")])
def test_no_negative_zero(fn, x, want):
    assert fn(x) == want


def _t(**kw):
    base = {"p_value": 0.025, "statistic": 7.4, "n": 10, "df": 2, "effect_size": 0.86,
            "ci95": None, "details": {}}
    base.update(kw)
    return base


@pytest.mark.parametrize("t, want", [
    (_t(test="chisquare", ci95=[0.2, 1.1]), "χ²(2, N = 10) = 7.40, p = .025, w = 0.86 [0.20, 1.10]"),
    (_t(test="friedman", effect_size=0.37, ci95=[-0.001, 1.0], p_value=1.0),
     "χ²F(2, N = 10) = 7.40, p > .999, Kendall's W = .37, bootstrap 95 % CI [.00, 1.00]"),
    (_t(test="anova_rm", statistic=3.2, df=[1.27, 11.46], effect_size=0.26, p_value=0.0004,
        details={"epsilon_gg": 0.64}),
     "F(1.27, 11.5) = 3.20, p < .001, Greenhouse-Geisser corrected (ε = .64), η²p = .26"),
    (_t(test="wilcoxon", statistic=3.0, effect_size=-0.6, estimate=None, p_adjusted=0.03, n=8),
     "T = 3.0, n = 8, p = .025 (Holm-adjusted p = .030), r_rb = -.60"),
    (_t(test="ttest", statistic=-2.5, df=9, estimate=-0.0001, estimate_ci=[-1.0, -0.00001],
        effect_size=-0.79, ci95=[-1.5, -0.05]),
     "t(9) = -2.50, p = .025, mean difference = 0.00 [-1.00, 0.00], d_z = -0.79 [-1.50, -0.05]"),
])
def test_result_strings(t, want):
    assert apa.result(t) == want


def test_result_strings_are_unicode_not_ascii_stand_ins():
    for test in ("chisquare", "friedman", "anova_rm"):
        s = apa.result(_t(test=test, df=[2, 18] if test == "anova_rm" else 2))
        assert "chi2" not in s and "eta2" not in s and "epsilon" not in s


@pytest.mark.parametrize("title, want", [
    ("Table I: constraint robustness by skill type", "Constraint robustness by skill type"),
    ("Table 2. success by task", "Success by task"),
    ("table iv - counts", "Counts"),
    ("Robustness per table", "Robustness per table")])
def test_latex_caption_drops_its_own_number(title, want):
    assert tables.latex_caption(title) == want


def test_latex_columns_text_left_numbers_right():
    df = pd.DataFrame({"Skill Type": ["Platter", "Pour"], "GUI": ["56.7% (17/30)", "NA"],
                       "Kinesthetic": [12.5, float("nan")], "Order": ["G-K", "K-G"],
                       "Successes": ["7/15", "10/15"]})
    tex = tables.to_latex(df, "Table II: by task", "tab:x")
    assert r"\begin{tabular}{lrrlr}" in tex
    assert r"\caption{By task}" in tex and "Table II" not in tex
