"""Teaching times as what they are: right-censored at the protocol's limit.

A run that the teaching limit ended (`locked`) has a time that is the limit, not the time the
teacher would have needed. Rank tests count those as ties at the limit, and means, t tests and
ANOVA treat them as finished times (biased towards the limit). This module analyses the times as
censored data:

- `kaplan_meier`: the product-limit estimate per condition (statsmodels `SurvfuncRight`): the
  proportion of runs still teaching at each time, the median time with its Brookmeyer-Crowley
  95 % CI (statsmodels `quantile_ci`), events and censored runs;
- `cox`: a Cox proportional-hazards model of the hazard of *finishing* teaching, stratified by
  participant (statsmodels `PHReg`, Efron ties): each participant has their own baseline
  hazard, so conditions are compared within participants, as the within-subject tests do. The
  test of the condition is the likelihood-ratio chi-square (k - 1 df); hazard ratios against the
  reference condition with Wald 95 % CIs (HR > 1: that condition's teaching ends sooner);
- `censoring_note`: the label the mean-based tests of censored times carry;
- `figure`: Kaplan-Meier curves per condition (PNG, PDF, SVG).

A run counts as censored when `locked` is true; without a `locked` column (a CSV), a time at or
above the protocol's limit counts as censored, and the result says so.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps

from analysis.design import Design
from analysis.results import TestResult

MEASURE = "teaching_time_s"


def censored_data(table: pd.DataFrame, design: Design) -> tuple[pd.DataFrame, str]:
    """participant, condition, time, event (1 = teaching finished, 0 = the limit ended it), and
    how censoring was read ('locked' or 'limit')."""
    cols = ["participant", "condition", MEASURE] + (["locked"] if "locked" in table else [])
    d = table[table["condition"].isin(design.ids)][cols].copy()
    d["time"] = pd.to_numeric(d[MEASURE], errors="coerce")
    d = d[d["time"].notna()]
    if "locked" in d and d["locked"].notna().any():
        d["event"] = (~d["locked"].fillna(False).astype(bool)).astype(int)
        how = "locked"
    elif design.teaching_limit_s:
        d["event"] = (d["time"] < design.teaching_limit_s - 1e-9).astype(int)
        how = "limit"
    else:
        d["event"] = 1
        how = "none"
    return d[["participant", "condition", "time", "event"]].reset_index(drop=True), how


def any_censored(table: pd.DataFrame, design: Design) -> int:
    """How many runs have a censored teaching time."""
    if MEASURE not in table:
        return 0
    d, _ = censored_data(table, design)
    return int((d["event"] == 0).sum())


def censoring_note(n_censored: int, n: int) -> str:
    """The report's warning that `n_censored` of `n` teaching times ended at the limit and how each test
    treats them."""
    return (f"{n_censored} of {n} teaching times are censored at the limit (the limit ended the run): "
            "this test treats them as finished times, which biases the means towards the limit; the "
            "Cox model and the Kaplan-Meier medians treat them as censored")


def kaplan_meier(table: pd.DataFrame, design: Design) -> dict[str, Any]:
    """Per condition: n, events, censored, median time and its 95 % CI, and the curve."""
    from statsmodels.duration.survfunc import SurvfuncRight

    d, how = censored_data(table, design)
    out: dict[str, Any] = {"censoring_from": how, "limit_s": design.teaching_limit_s, "conditions": {}}
    for c in design.ids:
        g = d[d["condition"] == c]
        row: dict[str, Any] = {"mode": design.cname(c), "n": int(len(g)),
                               "events": int(g["event"].sum()), "censored": int((g["event"] == 0).sum()),
                               "median": None, "median_ci95": [None, None], "median_reached": False,
                               "times": [], "survival": [], "n_at_risk": [],
                               "last_time": float(g["time"].max()) if len(g) else None}
        if len(g) and g["event"].sum():
            sf = SurvfuncRight(g["time"].to_numpy(float), g["event"].to_numpy(int))
            row["times"] = [float(v) for v in sf.surv_times]
            row["survival"] = [float(v) for v in sf.surv_prob]
            row["n_at_risk"] = [int(v) for v in sf.n_risk]
            below = np.nonzero(sf.surv_prob <= 0.5 + 1e-9)[0]   # (5/6)(4/5)(3/4) is 0.5 to rounding
            row["median_reached"] = bool(len(below))
            if row["median_reached"]:
                row["median"] = float(sf.surv_times[below[0]])
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    lo, hi = sf.quantile_ci(0.5)
                row["median_ci95"] = [float(lo) if np.isfinite(lo) else None,
                                      float(hi) if np.isfinite(hi) else None]
        out["conditions"][c] = row
    out["note"] = ("median: the first time at which the Kaplan-Meier estimate of runs still teaching "
                   "is at most 0.5; 95 % CI by Brookmeyer-Crowley (statsmodels, log-log transform); "
                   "an upper bound of None is not reached within the data; a median that is not "
                   "reached means more than half the runs were still teaching at the limit")
    return out


def cox(table: pd.DataFrame, design: Design) -> TestResult:
    """Stratified Cox model `time ~ C(condition)`, strata = participant; LR test of the condition."""
    from statsmodels.duration.hazard_regression import PHReg

    ids = list(design.ids)
    ref = ids[0]
    res = TestResult(name=f"{MEASURE}: Cox model (strata: participant)", test="cox", measure=MEASURE,
                     df=len(ids) - 1, effect_size_name="hazard ratio of finishing teaching",
                     details={"reference": ref, "ties": "efron", "strata": "participant"})
    d, how = censored_data(table, design)
    per = d.groupby("participant")["condition"].nunique()
    d = d[d["participant"].isin(per[per >= 2].index)]
    res.n = int(d["participant"].nunique())
    res.details.update({"censoring_from": how, "n_runs": int(len(d)), "events": int(d["event"].sum()),
                        "censored": int((d["event"] == 0).sum())})
    if res.n < 2 or d["event"].sum() < 2 or d["condition"].nunique() < 2:
        res.note = ("needs at least 2 participants with 2 or more conditions and 2 finished runs; has "
                    f"{res.n} participants, {int(d['event'].sum())} finished runs")
        return res
    d = d.copy()
    d["condition"] = pd.Categorical(d["condition"], categories=[c for c in ids if c in set(d["condition"])])
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = PHReg.from_formula("time ~ C(condition)", d, status=d["event"].to_numpy(),
                                       strata=d["participant"].astype(str).to_numpy(), ties="efron")
            fit = model.fit()
            ll0 = float(model.loglike(np.zeros(len(fit.params))))
    except Exception as e:  # noqa: BLE001 - a model that cannot be fitted is reported as such
        res.note = f"statsmodels PHReg failed: {type(e).__name__}: {e}"
        return res
    params, bse = np.asarray(fit.params, float), np.asarray(fit.bse, float)
    bad = [str(w.message).split("\n")[0] for w in caught
           if "converge" in str(w.message).lower() or "singular" in str(w.message).lower()]
    if not np.all(np.isfinite(params)) or not np.all(np.isfinite(bse)) or np.any(np.abs(params) > 15) or bad:
        res.note = ("did not converge (" + ("; ".join(bad) or "a hazard ratio runs to 0 or infinity: "
                    "one condition's runs finish first within every participant (complete separation)")
                    + "): no p value; the Kaplan-Meier medians describe the times")
        res.details["estimates"] = {str(k): float(v) for k, v in zip(model.exog_names, params)}
        return res
    lr = max(0.0, 2 * (float(fit.llf) - ll0))
    res.statistic, res.df = lr, len(params)
    res.p_value = float(sps.chi2.sf(lr, len(params)))
    z = sps.norm.ppf(0.975)
    hrs = {}
    for name, b, se, pv in zip(model.exog_names, params, bse, np.asarray(fit.pvalues, float)):
        cond = name.replace("C(condition)[T.", "").rstrip("]")
        hrs[cond] = {"hazard_ratio": math.exp(b), "ci95": [math.exp(b - z * se), math.exp(b + z * se)],
                     "log_hr": float(b), "se": float(se), "p": float(pv), "vs": ref,
                     "name": design.cname(cond), "vs_name": design.cname(ref)}
    res.details["hazard_ratios"] = hrs
    res.details["log_likelihood"] = {"model": float(fit.llf), "null": ll0}
    if len(hrs) == 1:
        (cond, h), = hrs.items()
        res.effect_size, res.ci95 = h["hazard_ratio"], h["ci95"]
        res.ci95_of = f"hazard ratio {design.cname(cond)} vs {design.cname(ref)} (Wald, exp of the log-HR CI)"
    res.note = (f"likelihood-ratio test of the condition; hazard ratios vs {design.cname(ref)} "
                "(HR > 1: teaching ends sooner); censored: the runs the limit ended"
                + ("; censoring read as time >= the limit (no 'locked' column)" if how == "limit" else ""))
    return res


def apa(t: dict) -> str:
    """`LR χ²(2, N = 10) = 6.10, p = .047; HR K vs G = 2.10 [0.90, 4.90]`."""
    from analysis import apa as a

    hrs = (t.get("details") or {}).get("hazard_ratios") or {}
    hr = "; ".join(f"HR {h.get('name', c)} vs {h.get('vs_name', h.get('vs'))} = {a.num(h['hazard_ratio'])}"
                   f"{a.ci(h['ci95'])}" for c, h in hrs.items())
    return (f"LR {a.CHI2}({a.dfnum(t['df'])}, N = {t['n']}) = "
            f"{a.num(t['statistic'])}, {a.p(t['p_value'])}" + (f"; {hr}" if hr else ""))


# ---------------------------------------------------------------------------------------------
# Report and figure
# ---------------------------------------------------------------------------------------------
def report_lines(km: dict, design: Design) -> list[str]:
    """One line per condition: median time [CI], events and censored runs."""
    lines = []
    for c in design.display_order:
        r = km["conditions"].get(c)
        if not r:
            continue
        if r["median_reached"]:
            lo, hi = r["median_ci95"]
            med = (f"median {r['median']:.1f} s (95 % CI {lo:.1f} to "
                   + (f"{hi:.1f} s)" if hi is not None else "not reached)") if lo is not None else
                   f"median {r['median']:.1f} s")
        else:
            med = "median not reached (more than half the runs were still teaching at the limit)"
        lines.append(f"{r['mode']}: {med}; {r['events']} finished, {r['censored']} censored of {r['n']}")
    return lines


def figure(km: dict, design: Design, out: Path, name: str, width: float, height: float,
           formats: Sequence[str]) -> list[Path]:
    """Kaplan-Meier curves: the proportion of runs still teaching over time, per condition."""
    import matplotlib.pyplot as plt

    from analysis import figures as fg

    col = fg.colors(design)
    with plt.rc_context(fg.RC):
        fig, ax = plt.subplots(figsize=(width, height), layout="constrained")
        tmax = km.get("limit_s") or 0
        for c in design.display_order:
            r = km["conditions"].get(c)
            if not r or not r["n"]:
                continue
            t = [0.0] + r["times"]
            s = [1.0] + r["survival"]
            if r.get("last_time") is not None and r["last_time"] > t[-1]:   # on to the last censored run
                t, s = t + [r["last_time"]], s + [s[-1]]
            tmax = max([tmax] + t)
            ax.step(t, s, where="post", color=col[c], lw=1.1,
                    label=f"{r['mode']} (n = {r['n']}, {r['censored']} censored)")
            if r["censored"]:   # a tick where censored runs leave the risk set
                ax.plot([t[-1]], [s[-1]], marker="|", ms=6, mew=1.2, color=col[c])
        if km.get("limit_s"):
            ax.axvline(km["limit_s"], color="#C00000", lw=0.8, ls="--", zorder=0)
            ax.annotate(f"limit {km['limit_s']:g} s", (km["limit_s"], 1.0), fontsize=6, color="#C00000",
                        ha="right", va="top", xytext=(-2, 0), textcoords="offset points")
        ax.axhline(0.5, color="0.6", lw=0.5, ls=":", zorder=0)
        ax.set_xlim(0, tmax * 1.03 if tmax else 1)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("Teaching time (s)")
        ax.set_ylabel("Runs still teaching")
        ax.grid(alpha=0.3, lw=0.5)
        fg.fit_legend(fig, ax, fontsize=6)   # below the axes: never over a curve
        return fg._save(fig, out, name, tuple(formats))


def write_figures(km: dict, design: Design, out: Path, formats: Sequence[str]) -> dict[str, list[Path]]:
    """The Kaplan-Meier figure at every width (WIDTHS) in PNG plus `formats`: {name: [paths]}."""
    from analysis import figures as fg

    formats = ("png",) + tuple(f for f in formats if f != "png")
    return {"teaching_time_survival" + sfx: figure(km, design, Path(out), "teaching_time_survival" + sfx,
                                                   w, fg.HEIGHTS[sfx], formats)
            for sfx, w in fg.WIDTHS.items()}
