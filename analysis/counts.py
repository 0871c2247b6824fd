"""k-of-n counts as counts: a binomial GEE of robustness successes, with odds ratios.

A skill's robustness is k successes in n test environments: a binomial count per participant x
condition, bounded and with a variance that depends on its mean, which ANOVA and t tests ignore.
`gee_binomial` fits statsmodels' GEE with a logit link to every environment attempt (the count
expanded to k ones and n - k zeros: the same likelihood), clustered by participant with an
exchangeable working correlation (attempts of one participant are not independent), and
`y ~ C(condition)`. The standard errors are the bias-reduced sandwich (Mancl and DeRouen 2001,
statsmodels `cov_type="bias_reduced"`), because studies have few participants and the plain
sandwich is too small then. The test of the condition is the Wald chi-square of its k - 1
coefficients; each condition's odds ratio against the reference has a Wald 95 % CI.
The pooled Wilson intervals of the report stay as descriptives.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
from scipy import stats as sps

from analysis.design import Design
from analysis.results import TestResult

MEASURES = ("env_successes", "env_task_successes")
MIN_CLUSTERS = 4
MAX_ABS_LOGIT = 15.0     # beyond this a coefficient has run off: separation (0 % or 100 % in a condition)


def attempts(table: pd.DataFrame, measure: str, ids: list[str], total: str = "env_total") -> pd.DataFrame:
    """One row per environment attempt: participant, condition, y (1 = success)."""
    d = table[table["condition"].isin(ids)][["participant", "condition", measure, total]].dropna()
    k = d[measure].astype(int).to_numpy()
    n = d[total].astype(int).to_numpy()
    reps = np.repeat(np.arange(len(d)), n)
    within = np.arange(len(reps)) - np.repeat(np.cumsum(n) - n, n)
    return pd.DataFrame({"participant": d["participant"].astype(str).to_numpy()[reps],
                         "condition": d["condition"].to_numpy()[reps],
                         "y": (within < k[reps]).astype(float)})


def gee_binomial(table: pd.DataFrame, measure: str, design: Design) -> TestResult:
    """A binomial GEE of the per-environment successes of `measure` (logit, exchangeable, clustered by
    participant, bias-reduced sandwich): odds ratios against the first condition with results.
    Not fitted (the note says why) with too few participants or a 0 % / 100 % condition."""
    import statsmodels.api as sm
    import statsmodels.formula.api as smf

    ids = list(design.ids)
    ref = ids[0]
    res = TestResult(name=f"{measure}: binomial GEE (exchangeable, participant clusters)",
                     test="gee_binomial", measure=measure, df=len(ids) - 1,
                     effect_size_name="odds ratio",
                     details={"reference": ref, "working_correlation": "exchangeable",
                              "cov_type": "bias-reduced sandwich (Mancl-DeRouen)", "link": "logit"})
    d = attempts(table, measure, ids)
    present = [c for c in ids if c in set(d["condition"])]
    res.n = int(d["participant"].nunique())
    res.details["n_attempts"] = int(len(d))
    if res.n < MIN_CLUSTERS or len(present) < 2:
        res.note = (f"needs at least {MIN_CLUSTERS} participants and 2 conditions with results; has "
                    f"{res.n} participants, {len(present)} conditions")
        return res
    ref = present[0]
    res.details["reference"] = ref
    d["condition"] = pd.Categorical(d["condition"], categories=present)
    rates = d.groupby("condition", observed=True)["y"].mean()
    if ((rates == 0) | (rates == 1)).any():
        res.note = ("not fitted: " + ", ".join(f"{design.cname(c)} {100 * r:.0f} %" for c, r in rates.items()
                                                if r in (0, 1))
                    + " of attempts succeed, so its odds ratio is 0 or infinite (separation); the "
                      "Wilson intervals and the rank tests describe it")
        return res
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = smf.gee("y ~ C(condition)", "participant", d, family=sm.families.Binomial(),
                            cov_struct=sm.cov_struct.Exchangeable())
            fit = model.fit(cov_type="bias_reduced")
    except Exception as e:  # noqa: BLE001 - a model that cannot be fitted is reported as such
        res.note = f"statsmodels GEE failed: {type(e).__name__}: {e}"
        return res
    params, cov = np.asarray(fit.params, float), np.asarray(fit.cov_params(), float)
    bad = [str(w.message).split("\n")[0] for w in caught if "converge" in str(w.message).lower()]
    if bad or not np.all(np.isfinite(params)) or not np.all(np.isfinite(cov)) \
            or np.any(np.abs(params) > MAX_ABS_LOGIT):
        res.note = ("did not converge (" + ("; ".join(bad) or "a coefficient runs off: separation")
                    + "): no p value")
        res.details["estimates"] = {str(k): float(v) for k, v in zip(model.exog_names, params)}
        return res
    names = list(model.exog_names)
    idx = [i for i, nm in enumerate(names) if nm.startswith("C(condition)")]
    b, v = params[idx], cov[np.ix_(idx, idx)]
    wald = float(b @ np.linalg.solve(v, b))
    res.statistic, res.df = wald, len(idx)
    res.p_value = float(sps.chi2.sf(wald, len(idx)))
    z = sps.norm.ppf(0.975)
    ors = {}
    for i in idx:
        cond = names[i].replace("C(condition)[T.", "").rstrip("]")
        se = math.sqrt(cov[i, i])
        ors[cond] = {"odds_ratio": math.exp(params[i]),
                     "ci95": [math.exp(params[i] - z * se), math.exp(params[i] + z * se)],
                     "log_or": float(params[i]), "se": se,
                     "p": float(2 * sps.norm.sf(abs(params[i]) / se)),
                     "vs": ref, "name": design.cname(cond), "vs_name": design.cname(ref)}
    res.details["odds_ratios"] = ors
    res.details["success_rate"] = {str(c): float(r) for c, r in rates.items()}
    res.details["working_rho"] = float(np.asarray(fit.cov_struct.dep_params).ravel()[0])
    if len(ors) == 1:
        (cond, o), = ors.items()
        res.effect_size, res.ci95 = o["odds_ratio"], o["ci95"]
        res.ci95_of = f"odds ratio {design.cname(cond)} vs {design.cname(ref)} (Wald, bias-reduced SE)"
    res.note = (f"Wald test of the condition; odds ratios of success per environment vs "
                f"{design.cname(ref)}; working correlation within a participant "
                f"{res.details['working_rho']:.2f}")
    return res


def apa(t: dict) -> str:
    """`Wald χ²(2, N = 10) = 12.30, p = .002; OR K vs G = 2.10 [1.20, 3.70]`."""
    from analysis import apa as a

    ors = (t.get("details") or {}).get("odds_ratios") or {}
    txt = "; ".join(f"OR {o['name']} vs {o['vs_name']} = {a.num(o['odds_ratio'])}{a.ci(o['ci95'])}"
                    for o in ors.values())
    return (f"Wald {a.CHI2}({a.dfnum(t['df'])}, N = {t['n']}) = {a.num(t['statistic'])}, "
            f"{a.p(t['p_value'])}" + (f"; {txt}" if txt else ""))
