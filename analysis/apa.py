"""Paste-ready APA-style result strings, e.g. `chi2(2, N = 10) = 7.40, p = .025`.

APA rules used: p with no leading zero and three decimals (`p < .001` below that); statistics
with two decimals; values bounded by 1 (p, r, W, eta^2, epsilon) without the leading zero;
corrected degrees of freedom with up to three significant digits (`F(1.27, 11.5)`).
"""

from __future__ import annotations

import math
from typing import Any


def p(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "p = NA"
    if x < 0.001:
        return "p < .001"
    return "p = " + f"{x:.3f}".lstrip("0") if x < 1 else "p = 1.000"


def bounded(x: float | None, digits: int = 2) -> str:
    """A value bounded by 1 in absolute value, APA-style: .64, -.30."""
    if x is None or not math.isfinite(x):
        return "NA"
    s = f"{x:.{digits}f}"
    return s.replace("0.", ".", 1) if abs(x) < 1 else s


def num(x: float | None, digits: int = 2) -> str:
    if x is None or not math.isfinite(x):
        return "NA"
    return f"{x:.{digits}f}"


def dfnum(x: float) -> str:
    if abs(x - round(x)) < 1e-9:
        return str(int(round(x)))
    return f"{x:.3g}"


def ci(v: list | None, fmt=num) -> str:
    if not v or v[0] is None or v[1] is None:
        return ""
    return f" [{fmt(v[0])}, {fmt(v[1])}]"


def result(t: dict[str, Any]) -> str:
    """The APA string of a TestResult dict ('' when the test did not run)."""
    if t.get("p_value") is None:
        return ""
    test, stat, n = t["test"], t["statistic"], t["n"]
    es = t.get("effect_size")
    if test == "chisquare":
        return (f"chi2({dfnum(t['df'])}, N = {n}) = {num(stat)}, {p(t['p_value'])}, "
                f"w = {num(es)}{ci(t.get('ci95'))}")
    if test == "exact_multinomial":
        return f"exact multinomial test, N = {n}, {p(t['p_value'])}"
    if test == "friedman":
        return (f"chi2_F({dfnum(t['df'])}, N = {n}) = {num(stat)}, {p(t['p_value'])}, "
                f"Kendall's W = {bounded(es)}{ci(t.get('ci95'), bounded)}")
    if test == "anova_rm":
        d = t.get("details", {})
        df1, df2 = t["df"]
        corr = (f", Greenhouse-Geisser corrected (epsilon = {bounded(d.get('epsilon_gg'))})"
                if d.get("epsilon_gg") is not None and d["epsilon_gg"] < 1 - 1e-9 else "")
        return (f"F({dfnum(df1)}, {dfnum(df2)}) = {num(stat)}, {p(t['p_value'])}{corr}, "
                f"partial eta2 = {bounded(es)}{ci(t.get('ci95'), bounded)}")
    if test == "wilcoxon":
        adj = f" (Holm-adjusted {p(t['p_adjusted'])})" if t.get("p_adjusted") is not None else ""
        lvl = (t.get("details") or {}).get("hl_achieved_level")
        short = (f" (achieved confidence {100 * lvl:.0f} %: too few pairs for 95 %)"
                 if t.get("estimate_ci") and lvl is not None and lvl < 0.95 - 1e-9 else "")
        est = (f", Hodges-Lehmann difference = {num(t['estimate'])}{ci(t.get('estimate_ci'))}{short}"
               if t.get("estimate") is not None else "")
        return (f"W = {num(stat, 1)}, n = {n}, {p(t['p_value'])}{adj}{est}, "
                f"r_rb = {bounded(es)}{ci(t.get('ci95'), bounded)}")
    if test == "ttest":
        adj = f" (Holm-adjusted {p(t['p_adjusted'])})" if t.get("p_adjusted") is not None else ""
        return (f"t({dfnum(t['df'])}) = {num(stat)}, {p(t['p_value'])}{adj}, "
                f"mean difference = {num(t.get('estimate'))}{ci(t.get('estimate_ci'))}, "
                f"d_z = {num(es)}{ci(t.get('ci95'))}")
    if test == "mixed_anova":  # every term of pingouin's table: the factor, condition, their interaction
        rows = t.get("details", {}).get("table") or []
        factor = next((str(r.get("Source")) for r in rows if r.get("Source") not in ("condition", "Interaction")),
                      "factor")
        terms = []
        for row in rows:
            if row.get("F") is None or row.get("p_unc") is None:
                continue
            src = f"condition x {factor}" if row.get("Source") == "Interaction" else str(row.get("Source"))
            terms.append(f"{src}: F({dfnum(row.get('DF1'))}, {dfnum(row.get('DF2'))}) = {num(row['F'])}, "
                         f"{p(row['p_unc'])}, partial eta2 = {bounded(row.get('np2'))}")
        if terms:
            return "; ".join(terms) + f"; N = {n}"
    return f"{num(stat)}, {p(t['p_value'])}"
