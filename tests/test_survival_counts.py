"""Censored teaching times (Kaplan-Meier, stratified Cox), binomial GEE of k-of-n counts, Holm
across the primary tests: each against a closed-form computation on fixed data."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from statsmodels.stats.multitest import multipletests

from analysis import counts, order, stats, survival
from analysis.design import ConditionInfo, Design
from study.analysis_plan import AnalysisPlan, problems

TWO = Design((ConditionInfo("A", "Alpha"), ConditionInfo("B", "Beta")), ("pour", "box"), 600.0)
THREE = Design((ConditionInfo("A", "Alpha"), ConditionInfo("B", "Beta"), ConditionInfo("C", "Gamma")),
               ("pour", "box", "lid"), 600.0)


def _times(rows):
    """rows: (participant, condition, time, locked)."""
    return pd.DataFrame([{"participant": p, "condition": c, "teaching_time_s": t, "locked": lk,
                          "position": 1, "task": None, "preference": None, "env_successes": np.nan,
                          "env_total": np.nan, "pre_edit_env_successes": np.nan} for p, c, t, lk in rows])


# A: 100, 200, 300(locked at 600 -> censored), 400 ... by hand below
TIMES = [("P1", "A", 100.0, False), ("P1", "B", 150.0, False),
         ("P2", "A", 200.0, False), ("P2", "B", 120.0, False),
         ("P3", "A", 600.0, True), ("P3", "B", 300.0, False),
         ("P4", "A", 400.0, False), ("P4", "B", 600.0, True),
         ("P5", "A", 500.0, False), ("P5", "B", 250.0, False),
         ("P6", "A", 600.0, True), ("P6", "B", 600.0, True)]


def test_kaplan_meier_is_the_product_limit_estimate():
    km = survival.kaplan_meier(_times(TIMES), TWO)
    a = km["conditions"]["A"]
    # A: events at 100, 200, 400, 500; censored 600, 600. At risk 6, 5, 4, 3.
    want = np.cumprod([1 - 1 / 6, 1 - 1 / 5, 1 - 1 / 4, 1 - 1 / 3])
    assert a["times"] == [100, 200, 400, 500]
    assert np.allclose(a["survival"], want)
    assert a["events"] == 4 and a["censored"] == 2
    # S drops to <= 0.5 first at 400 (S = 0.5)
    assert a["median_reached"] and a["median"] == 400
    lo, hi = a["median_ci95"]
    assert lo is not None and lo <= 400 and (hi is None or hi >= 400)
    b = km["conditions"]["B"]        # B: events 120, 150, 250, 300; censored 600, 600
    assert np.allclose(b["survival"], want) and b["median"] == 250


def test_a_median_not_reached_is_said_so():
    rows = [(f"P{i}", "A", 600.0, True) for i in range(4)] + [("P9", "A", 100.0, False)]
    rows += [(f"P{i}", "B", 100.0 + i, False) for i in range(4)] + [("P9", "B", 90.0, False)]
    km = survival.kaplan_meier(_times(rows), TWO)
    assert not km["conditions"]["A"]["median_reached"] and km["conditions"]["A"]["median"] is None
    assert "not reached" in survival.report_lines(km, TWO)[0]


def test_stratified_cox_with_two_conditions_is_the_conditional_logit():
    # strata of 2 runs: only which run finishes first informs beta. B first in P2, P3, P5; A first
    # in P1, P4; P6 both censored (no information). beta = log(3 / 2); LR against beta = 0 by hand
    t = survival.cox(_times(TIMES), TWO)
    hr = t.details["hazard_ratios"]["B"]
    assert hr["hazard_ratio"] == pytest.approx(3 / 2, rel=1e-4)
    b = math.log(3 / 2)
    ll = 3 * (b - math.log(1 + math.exp(b))) + 2 * (-math.log(1 + math.exp(b)))
    lr = 2 * (ll - 5 * math.log(0.5))
    assert t.statistic == pytest.approx(lr, rel=1e-4) and t.df == 1
    # SE of the conditional logit: 1 / sqrt(m p (1 - p)), p = 3/5, m = 5
    assert hr["se"] == pytest.approx(1 / math.sqrt(5 * 0.6 * 0.4), rel=1e-3)
    assert t.n == 6 and t.details["censored"] == 4 and t.effect_size == pytest.approx(1.5, rel=1e-4)
    assert t.p_value == pytest.approx(float(__import__("scipy").stats.chi2.sf(lr, 1)), rel=1e-3)


def test_complete_separation_gives_no_p_value_and_says_why():
    rows = [(f"P{i}", "A", 100.0 + i, False) for i in range(5)] + \
           [(f"P{i}", "B", 300.0 + i, False) for i in range(5)]
    t = survival.cox(_times(rows), TWO)
    assert t.p_value is None and "did not converge" in t.note


def test_mean_tests_of_censored_times_are_labelled_and_cox_is_a_test_of_the_measure():
    st = stats.analyze(_times(TIMES), TWO)
    ttest = next(t for t in st["tests"] if t["measure"] == "teaching_time_s" and t["test"] == "ttest")
    assert "censored" in ttest["note"] and ttest["details"]["censored_times"] == 4
    cox = next(t for t in st["tests"] if t["test"] == "cox")
    assert cox["role"] == "secondary" and cox["apa"].startswith("LR χ²(1, N = 6) = ")
    assert "HR Beta vs Alpha = 1.50" in cox["apa"]
    assert st["survival"]["conditions"]["A"]["median"] == 400


def test_cox_is_primary_where_the_plan_declares_it():
    plan = AnalysisPlan.from_protocol({"analysis": {"primary": {"teaching_time_s": "cox"}}}, 2,
                                      ["teaching_time_s"])
    d = Design(TWO.conditions, TWO.tasks, 600.0, plan=plan)
    st = stats.analyze(_times(TIMES), d)
    assert next(t for t in st["tests"] if t["test"] == "cox")["role"] == "primary"
    assert next(t for t in st["tests"] if t["test"] == "wilcoxon")["role"] == "secondary"


def _counts_table(k: dict[str, list[int]], n: int = 15) -> pd.DataFrame:
    rows = []
    for c, ks in k.items():
        for i, v in enumerate(ks):
            rows.append({"participant": f"P{i + 1:02d}", "condition": c, "env_successes": v,
                         "env_total": n, "position": 1, "task": None, "preference": None,
                         "pre_edit_env_successes": np.nan})
    return pd.DataFrame(rows)


KS = {"A": [5, 7, 6, 9, 4, 8, 7, 6], "B": [9, 10, 8, 12, 7, 11, 9, 10], "C": [11, 12, 13, 10, 9, 14, 12, 11]}


def test_gee_odds_ratios_are_the_pooled_odds_ratios_of_a_balanced_design():
    # every participant has every condition with the same n: the exchangeable GEE's estimating
    # equations are solved by the pooled proportions, so each OR is the pooled odds ratio
    t = counts.gee_binomial(_counts_table(KS), "env_successes", THREE)
    p = {c: sum(v) / (15 * len(v)) for c, v in KS.items()}
    odds = {c: q / (1 - q) for c, q in p.items()}
    for c in ("B", "C"):
        o = t.details["odds_ratios"][c]
        assert o["odds_ratio"] == pytest.approx(odds[c] / odds["A"], rel=1e-5)
        assert o["ci95"][0] < o["odds_ratio"] < o["ci95"][1]
    assert t.df == 2 and t.n == 8 and t.p_value < 0.001
    assert t.apa.startswith("") and "OR Beta vs Alpha" in counts.apa(t.to_dict())


def test_gee_wald_statistic_is_the_quadratic_form_of_its_coefficients():
    import statsmodels.api as sm
    import statsmodels.formula.api as smf

    t = counts.gee_binomial(_counts_table(KS), "env_successes", THREE)
    d = counts.attempts(_counts_table(KS), "env_successes", ["A", "B", "C"])
    assert len(d) == 8 * 3 * 15 and d["y"].sum() == sum(map(sum, KS.values()))
    fit = smf.gee("y ~ C(condition)", "participant", d, family=sm.families.Binomial(),
                  cov_struct=sm.cov_struct.Exchangeable()).fit(cov_type="bias_reduced")
    w = fit.wald_test("C(condition)[T.B] = 0, C(condition)[T.C] = 0", scalar=True)
    assert t.statistic == pytest.approx(float(w.statistic), rel=1e-6)


def test_gee_refuses_a_condition_with_no_failures():
    k = {"A": [15] * 5, "B": [3, 4, 5, 6, 7]}
    t = counts.gee_binomial(_counts_table(k), "env_successes", TWO)
    assert t.p_value is None and "separation" in t.note


def test_holm_across_the_primary_tests():
    plan = AnalysisPlan.from_protocol({"analysis": {"correction": "holm", "primary": {
        "teaching_time_s": "wilcoxon", "env_successes": "wilcoxon"}}}, 2, ["teaching_time_s", "env_successes"])
    tab = _times(TIMES)
    ks = {"A": [5, 6, 7, 8, 4, 5], "B": [9, 11, 10, 12, 10, 11]}
    for i, (a, b) in enumerate(zip(ks["A"], ks["B"])):
        tab.loc[(tab.participant == f"P{i + 1}") & (tab.condition == "A"), ["env_successes", "env_total"]] = [a, 15]
        tab.loc[(tab.participant == f"P{i + 1}") & (tab.condition == "B"), ["env_successes", "env_total"]] = [b, 15]
    st = stats.analyze(tab, Design(TWO.conditions, TWO.tasks, 600.0, plan=plan))
    prim = [t for t in st["tests"] if t["role"] == "primary"]
    assert len(prim) == 2
    want = multipletests([t["p_value"] for t in prim], method="holm")[1]
    assert [t["details"]["p_primary_adjusted"] for t in prim] == pytest.approx(list(want))
    assert all("Holm-adjusted over the 2 primary tests" in t["apa"] for t in prim)
    assert st["plan"]["correction"] == "holm"


@pytest.mark.parametrize("table, want", [
    ({"correction": "bonferroni"}, "unknown correction 'bonferroni'; use \"none\" or \"holm\""),
    ({"primary": {"difficulty": "cox"}}, "cox models right-censored times"),
    ({"primary": {"difficulty": "gee_binomial"}}, "gee_binomial models k-of-n counts"),
])
def test_plan_validation(table, want):
    msgs = [m for _, m in problems(table, 3, ["difficulty"])]
    assert any(want in m for m in msgs), msgs


def test_a_mixed_model_that_did_not_converge_has_no_p_values(monkeypatch):
    # a real non-converged fit: statsmodels' optimiser stopped after one iteration
    from statsmodels.regression.mixed_linear_model import MixedLM

    fit = MixedLM.fit
    monkeypatch.setattr(MixedLM, "fit", lambda self, **kw: fit(self, **kw, maxiter=1, method=["bfgs"]))
    tab = _counts_table(KS)
    tab["position"] = np.tile([1, 2, 3, 1, 2, 3, 1, 2], 3)
    tab["env_successes"] += np.random.default_rng(0).normal(0, 2, len(tab))
    mm = order.mixed_model(tab, "env_successes", ["A", "B", "C"])
    for model in mm["models"].values():
        assert "coefficients" not in model and "did not converge (" in model["note"], model
        assert "without p values" in model["note"] and "Intercept" in model["estimates"]
