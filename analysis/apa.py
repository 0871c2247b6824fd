"""Paste-ready APA-style result strings in Unicode, e.g. `χ²(2, N = 10) = 7.40, p = .025`.

APA rules used: p with no leading zero and three decimals, `p < .001` below that and
`p > .999` above (a p that rounds to 1.000); statistics with two decimals; values that cannot
exceed 1 (p, r, Kendall's W, η²p, ε) without the leading zero; corrected degrees of freedom with
up to three significant digits (`F(1.27, 11.5)`); a value that rounds to zero never carries a
minus sign (`.00`, not `-.00`). Symbols: χ² (chi-square), Friedman's χ²F, η²p (partial eta
squared), ε (sphericity epsilon); the Wilcoxon signed-rank statistic is T (the smaller of the
signed-rank sums, what scipy returns), never W, which names Kendall's and Mauchly's statistics.
"""

from __future__ import annotations

import math
from typing import Any

CHI2 = "χ²"
ETA2P = "η²p"
EPS = "ε"


def _fixed(x: float, digits: int) -> str:
    """f"{x:.{digits}f}" without a negative zero ('-0.00' -> '0.00')."""
    s = f"{x:.{digits}f}"
    return s[1:] if s.startswith("-") and float(s) == 0 else s


def p(x: float | None) -> str:
    """A p value APA-style: 'p = .034', 'p < .001', 'p > .999', or 'p = NA' (None, NaN)."""
    if x is None or not math.isfinite(x):
        return "p = NA"
    if x < 0.001:
        return "p < .001"
    if x >= 0.9995:          # rounds to 1.000: APA writes p > .999
        return "p > .999"
    return "p = " + _fixed(x, 3).lstrip("0")


def bare_p(x: float | None) -> str:
    """The p value for a column headed p: '.082', '< .001', '> .999', 'NA'."""
    return p(x).replace("p = ", "").replace("p ", "")


def bounded(x: float | None, digits: int = 2) -> str:
    """A value bounded by 1 in absolute value, APA-style: .64, -.30, 1.00."""
    if x is None or not math.isfinite(x):
        return "NA"
    s = _fixed(x, digits)
    return s.replace("0.", ".", 1) if abs(float(s)) < 1 else s


def num(x: float | None, digits: int = 2) -> str:
    """A number with `digits` decimals (no negative zero), or 'NA' for None and NaN."""
    if x is None or not math.isfinite(x):
        return "NA"
    return _fixed(x, digits)


def dfnum(x: float) -> str:
    """Degrees of freedom: a whole number as one ('12'), a corrected one to 3 significant digits ('11.4')."""
    if abs(x - round(x)) < 1e-9:
        return str(int(round(x)))
    return f"{x:.3g}"


def ci(v: list | None, fmt=num) -> str:
    """' [low, high]' with each end formatted by `fmt`, or '' when the interval is missing."""
    if not v or v[0] is None or v[1] is None:
        return ""
    return f" [{fmt(v[0])}, {fmt(v[1])}]"


def boot(v: list | None) -> str:
    """A bootstrap interval of a bounded statistic, labelled as one (it is not a test)."""
    c = ci(v, bounded)
    return f", bootstrap 95 % CI{c}" if c else ""


def result(t: dict[str, Any]) -> str:
    """The APA string of a TestResult dict ('' when the test did not run)."""
    if t.get("p_value") is None:
        return ""
    test, stat, n = t["test"], t["statistic"], t["n"]
    es = t.get("effect_size")
    if test == "chisquare":
        return (f"{CHI2}({dfnum(t['df'])}, N = {n}) = {num(stat)}, {p(t['p_value'])}, "
                f"w = {num(es)}{ci(t.get('ci95'))}")
    if test == "exact_multinomial":
        return f"exact multinomial test, N = {n}, {p(t['p_value'])}"
    if test == "friedman":
        return (f"{CHI2}F({dfnum(t['df'])}, N = {n}) = {num(stat)}, {p(t['p_value'])}, "
                f"Kendall's W = {bounded(es)}{boot(t.get('ci95'))}")
    if test == "anova_rm":
        d = t.get("details", {})
        df1, df2 = t["df"]
        corr = (f", Greenhouse-Geisser corrected ({EPS} = {bounded(d.get('epsilon_gg'))})"
                if d.get("epsilon_gg") is not None and d["epsilon_gg"] < 1 - 1e-9 else "")
        return (f"F({dfnum(df1)}, {dfnum(df2)}) = {num(stat)}, {p(t['p_value'])}{corr}, "
                f"{ETA2P} = {bounded(es)}{boot(t.get('ci95'))}")
    if test == "wilcoxon":
        adj = f" (Holm-adjusted {p(t['p_adjusted'])})" if t.get("p_adjusted") is not None else ""
        lvl = (t.get("details") or {}).get("hl_achieved_level")
        short = (f" (achieved confidence {100 * lvl:.0f} %: too few pairs for 95 %)"
                 if t.get("estimate_ci") and lvl is not None and lvl < 0.95 - 1e-9 else "")
        est = (f", Hodges-Lehmann difference = {num(t['estimate'])}{ci(t.get('estimate_ci'))}{short}"
               if t.get("estimate") is not None else "")
        return (f"T = {num(stat, 1)}, n = {n}, {p(t['p_value'])}{adj}{est}, "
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
                         f"{p(row['p_unc'])}, {ETA2P} = {bounded(row.get('np2'))}")
        if terms:
            return "; ".join(terms) + f"; N = {n}"
    return f"{num(stat)}, {p(t['p_value'])}"
