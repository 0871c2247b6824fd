"""Task as a factor (issue 23): studies whose tasks are crossed with the conditions or
counterbalanced apart from them (`[tasks] assignment = "crossed"` or `"latin"`).

The tidy table then has one row per participant x condition x task (one per teaching run).
Two views of it are analysed:

- `cells(runs, design)`: one row per participant x condition, each measure the mean over the
  condition's tasks (counts of successes and totals summed, "locked" when any run was), so the
  condition tests (Friedman, RM ANOVA, pairwise, order models) compare what they compared before
  and stay on one value per participant and condition. Its `position` is the condition's place
  in the participant's order (1..k), its `task` the tasks joined with "+".
- `tests(runs, measure, design)`: the condition x task model on the runs themselves: a two-way
  repeated-measures ANOVA (pingouin.rm_anova, within = condition and task, on participants with
  every cell; Greenhouse-Geisser corrected p where sphericity can fail), and a linear mixed model
  `y ~ C(condition, Sum) * C(task, Sum) + (1 | participant)` (statsmodels MixedLM, REML; sum-to-zero
  coding, so each Wald test is a main effect or the interaction, not a simple effect at a
  reference level), which also uses participants missing a cell. Each term is one `TestResult` named
  "<measure>: condition × task ...".
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd

from analysis.results import TestResult

#: counts summed over a condition's tasks (a total of environments, not a mean)
SUMMED = ("env_successes", "env_total", "pre_edit_env_successes", "pre_edit_env_total",
          "env_task_successes", "pre_edit_env_task_successes", "n_demonstrations", "n_keyframes",
          "n_gui_edits")
#: the terms the two models test, by pingouin's and by statsmodels' name
TERMS = (("condition", "C(condition, Sum)"), ("task", "C(task, Sum)"),
         ("condition × task", "C(condition, Sum):C(task, Sum)"))


def crossed(design: Any) -> bool:
    """Whether the design assigns tasks other than by position (a crossed condition x task design)."""
    return getattr(design, "task_assignment", "by_position") != "by_position"


def several_runs(table: pd.DataFrame) -> bool:
    """Whether some participant has two or more rows of one condition (a crossed design)."""
    if not len(table):
        return False
    return bool(table.groupby(["participant", "condition"]).size().max() > 1)


def cells(runs: pd.DataFrame, design: Any) -> pd.DataFrame:
    """One row per participant x condition (see the module docstring); the rows' order kept."""
    if not len(runs):
        return runs
    t = runs.copy()
    t["_first"] = t.groupby(["participant", "condition"], sort=False)["position"].transform("min")
    key = ["participant", "condition"]
    first = t.sort_values(["participant", "position"], kind="stable").drop_duplicates(key)
    out = first.set_index(key).copy()
    g = t.groupby(key, sort=False)
    for col in t.columns:
        if col in key or col.startswith("_") or col not in out.columns:
            continue
        s = t[col]
        if col in SUMMED:
            out[col] = g[col].sum(min_count=1)
        elif col == "locked":
            out[col] = g[col].agg(lambda v: None if v.isna().all() else bool((v == True).any()))  # noqa: E712
        elif col == "task":
            out[col] = g[col].agg(lambda v: "+".join(str(x) for x in v if isinstance(x, str)))
        elif col in ("skill", "pre_edit_skill"):
            out[col] = None      # a condition has several skills: the runs table keeps them
        elif col != "position" and pd.api.types.is_numeric_dtype(s) and not pd.api.types.is_bool_dtype(s):
            out[col] = g[col].mean()
    out = out.reset_index()
    # the condition's place in the participant's order (1..k)
    out["position"] = (out.groupby("participant")["_first"].rank(method="first")).astype("Int64")
    out = out.drop(columns=["_first"]).sort_values(["participant", "position"], kind="stable")
    return out.reset_index(drop=True)[[c for c in runs.columns if c in out.columns]]


def _long(runs: pd.DataFrame, measure: str, design: Any) -> pd.DataFrame:
    d = runs[["participant", "condition", "task", measure]].dropna().rename(columns={measure: "y"})
    d = d[d["condition"].isin(design.ids)]
    d["y"] = d["y"].astype(float)
    # one value per cell (a run taught twice would be averaged; the design gives one)
    return d.groupby(["participant", "condition", "task"], as_index=False, observed=True)["y"].mean()


def tests(runs: pd.DataFrame, measure: str, design: Any) -> list[TestResult]:
    """The condition x task tests of one measure (see the module docstring)."""
    d = _long(runs, measure, design)
    return _rm_anova(d, measure, design) + _mixed(d, measure, design)


def _rm_anova(d: pd.DataFrame, measure: str, design: Any) -> list[TestResult]:
    import pingouin as pg

    ids = [c for c in design.ids if c in set(d["condition"])]
    tasks = sorted(set(d["task"]), key=lambda t: (list(design.tasks).index(t) if t in design.tasks else 99, t))
    per = d.groupby("participant").size()
    full = per[per == len(ids) * len(tasks)].index
    dd = d[d["participant"].isin(full)]
    name = f"{measure}: condition × task repeated-measures ANOVA"
    base = {"conditions": ids, "tasks": tasks, "complete_participants": int(len(full)),
            "participants": int(d["participant"].nunique())}
    if len(ids) < 2 or len(tasks) < 2 or len(full) < 3 or dd["y"].std() == 0:
        why = ("needs two or more conditions and two or more tasks" if len(ids) < 2 or len(tasks) < 2 else
               "needs at least 3 participants with every condition x task cell" if len(full) < 3 else
               "every value is the same")
        return [TestResult(name=f"{name}: {term}", test="anova_rm2", measure=measure, n=int(len(full)),
                           note=f"not run: {why}", details={**base, "term": term}) for term, _ in TERMS]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tab = pg.rm_anova(dd, dv="y", within=["condition", "task"], subject="participant", correction=True,
                          effsize="np2")
    out = []
    for (term, _), (_, row) in zip(TERMS, tab.iterrows()):
        p_gg = row.get("p_GG_corr")
        eps = row.get("eps")
        corrected = p_gg is not None and not pd.isna(p_gg) and eps is not None and not pd.isna(eps) and eps < 1 - 1e-9
        p = float(p_gg) if corrected else float(row["p_unc"])
        note = f"uncorrected p = {float(row['p_unc']):.4g}" if corrected else ""
        if len(full) < d["participant"].nunique():
            note = "; ".join(x for x in (note, f"{d['participant'].nunique() - len(full)} participant(s) "
                                               "missing a cell left out (the mixed model uses them)") if x)
        out.append(TestResult(name=f"{name}: {term}", test="anova_rm2", measure=measure,
                              statistic=float(row["F"]), df=[float(row["ddof1"]), float(row["ddof2"])],
                              p_value=p, effect_size=float(row["np2"]), effect_size_name="partial eta squared",
                              n=int(len(full)), note=note,
                              details={**base, "term": term, "p_uncorrected": float(row["p_unc"]),
                                       "epsilon_gg": None if eps is None or pd.isna(eps) else float(eps),
                                       "sphericity_W": None if pd.isna(row.get("W_spher")) else
                                       float(row["W_spher"]),
                                       "sphericity_p": None if pd.isna(row.get("p_spher")) else
                                       float(row["p_spher"])}))
    return out


def _mixed(d: pd.DataFrame, measure: str, design: Any) -> list[TestResult]:
    import statsmodels.formula.api as smf

    ids = [c for c in design.ids if c in set(d["condition"])]
    tasks = [t for t in design.tasks if t in set(d["task"])] + sorted(set(d["task"]) - set(design.tasks))
    name = f"{measure}: condition × task mixed model (participant random intercept)"
    formula = "y ~ C(condition, Sum) * C(task, Sum)"   # sum-to-zero coding: main effects, not simple ones
    base = {"formula": formula + " + (1 | participant)", "coding": "sum-to-zero (each term's Wald test is "
            "its main effect or interaction, as in the ANOVA)",
            "participants": int(d["participant"].nunique()), "observations": int(len(d))}

    def none(why: str) -> list[TestResult]:
        return [TestResult(name=f"{name}: {term}", test="mixedlm_wald", measure=measure,
                           n=int(d["participant"].nunique()), note=f"not run: {why}",
                           details={**base, "term": term}) for term, _ in TERMS]

    if len(ids) < 2 or len(tasks) < 2:
        return none("needs two or more conditions and two or more tasks")
    if d["participant"].nunique() < 3 or d["y"].std() == 0:
        return none("needs at least 3 participants and varying values")
    dd = d.copy()
    dd["condition"] = pd.Categorical(dd["condition"], categories=ids)
    dd["task"] = pd.Categorical(dd["task"], categories=tasks)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = smf.mixedlm(formula, dd, groups=dd["participant"]).fit(reml=True)
    except Exception as e:  # noqa: BLE001 - a model that cannot be fitted is reported as such
        return none(f"could not be fitted: {type(e).__name__}: {e}")
    if not fit.converged:
        return none("did not converge; no p values")
    names = list(fit.params.index)
    out = []
    for term, prefix in TERMS:
        cols = [c for c in fit.fe_params.index if _term_of(c) == prefix]
        if not cols:
            out.append(TestResult(name=f"{name}: {term}", test="mixedlm_wald", measure=measure,
                                  note="not estimable (no contrast of this term in the data)",
                                  details={**base, "term": term}))
            continue
        r = np.zeros((len(cols), len(names)))
        for i, c in enumerate(cols):
            r[i, names.index(c)] = 1
        w = fit.wald_test(r, scalar=True)
        boundary = [str(x.message).split("\n")[0] for x in caught if "boundary" in str(x.message)]
        out.append(TestResult(name=f"{name}: {term}", test="mixedlm_wald", measure=measure,
                              statistic=float(w.statistic), df=float(len(cols)), p_value=float(w.pvalue),
                              n=int(d["participant"].nunique()), note=boundary[0] if boundary else "",
                              details={**base, "term": term,
                                       "coefficients": {c: {"estimate": float(fit.fe_params[c]),
                                                            "se": float(fit.bse[c]), "p": float(fit.pvalues[c])}
                                                        for c in cols},
                                       "participant_variance": float(fit.cov_re.iloc[0, 0]),
                                       "residual_variance": float(fit.scale)}))
    return out


def _term_of(coef: str) -> str:
    """'C(condition)[T.G]:C(task)[T.pour]' -> 'C(condition):C(task)'."""
    return ":".join(part.split("[")[0] for part in coef.split(":"))


def apa(t: dict) -> str:
    """The APA string of a condition x task test ('' for other tests or one that did not run)."""
    if t.get("p_value") is None or t.get("test") not in ("anova_rm2", "mixedlm_wald"):
        return ""
    from analysis.apa import CHI2, ETA2P, bounded, dfnum, num, p

    if t["test"] == "anova_rm2":
        df1, df2 = t["df"]
        eps = (t.get("details") or {}).get("epsilon_gg")
        corr = f", Greenhouse-Geisser corrected (ε = {bounded(eps)})" if eps is not None and eps < 1 - 1e-9 else ""
        return (f"F({dfnum(df1)}, {dfnum(df2)}) = {num(t['statistic'])}, {p(t['p_value'])}{corr}, "
                f"{ETA2P} = {bounded(t.get('effect_size'))}, N = {t['n']}")
    return f"Wald {CHI2}({dfnum(t['df'])}) = {num(t['statistic'])}, {p(t['p_value'])}, N = {t['n']}"
