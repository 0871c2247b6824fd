"""Every descriptive and test on the tidy table, chosen by the study's design and analysis plan.

`analyze(table, design)` returns the JSON-safe dict `stats.json` holds. Per within-subject
measure (teaching time, each instrument's scores, robustness):
- descriptives per condition: n, mean, SD, t-based 95 % CI, median, quartiles, min, max;
- 3 or more conditions: Friedman (Kendall's W) and the repeated-measures ANOVA (Mauchly,
  Greenhouse-Geisser and Huynh-Feldt), then every pair by Wilcoxon (Hodges-Lehmann) and paired
  t, Holm-corrected over the pairs; 2 conditions: Wilcoxon and paired t are the omnibus;
- a between-subjects factor (the plan's `between`, a column of the data): pingouin's mixed ANOVA;
- a design whose participants each have one condition, or whose levels get different conditions:
  the tests analysis.between chooses for it (independent groups; each level within itself);
- order and carry-over: MixedLM with and without position, the position breakdown, and the
  condition x task cell counts (analysis.order).
The preference: counts, chi-square and the exact multinomial test (analysis.preference).
Robustness totals: successes out of environments tried, Wilson 95 % CI (statsmodels).
Each test carries its role in the plan (primary / secondary / exploratory) and an APA string.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable

import numpy as np
import pandas as pd

from analysis import (apa, between, condition_task, counts, instruments, order, preference, reliability, survival,
                      within)
from analysis.design import Design
from analysis.estimates import mean_ci, wilson_ci
from analysis.results import TestResult, clean
from analysis.within import measure_tests

#: tests whose own module writes their APA string (analysis.apa formats the common ones)
OWN_APA = {"cox": survival.apa, "gee_binomial": counts.apa, "anova_rm2": condition_task.apa,
           "mixedlm_wald": condition_task.apa}

#: robustness measures (counts out of env_total), in report order: planning success first
ROBUSTNESS = {"env_successes": "Planning successes",
              "env_task_successes": "Task-valid successes (plans and does the task)"}


def robustness_label(key: str, design: Design) -> str:
    """A robustness measure's heading; the paper is named only when the protocol's profile is the paper's."""
    label = ROBUSTNESS[key]
    if key == "env_successes" and design.profile.name == "kurenkov2015":
        return label + " (the paper's measure)"
    return label


# ---------------------------------------------------------------------------------------------
# Descriptives
# ---------------------------------------------------------------------------------------------


def describe(table: pd.DataFrame, column: str, conditions: Iterable[str],
             names: dict[str, str] | None = None) -> dict:
    """Per condition: n, mean, sd, ci95, median, q1, q3, min, max of `column` (missing left out)."""
    out = {}
    for c in conditions:
        x = pd.to_numeric(table.loc[table["condition"] == c, column], errors="coerce").dropna()
        x = x.to_numpy(float)
        lo, hi = mean_ci(x)
        has = len(x) > 0
        out[c] = {"mode": (names or {}).get(c, c), "n": int(len(x)),
                  "mean": float(x.mean()) if has else math.nan,
                  "sd": float(x.std(ddof=1)) if len(x) > 1 else math.nan,
                  "ci95": [lo, hi],
                  "median": float(np.median(x)) if has else math.nan,
                  "q1": float(np.percentile(x, 25)) if has else math.nan,
                  "q3": float(np.percentile(x, 75)) if has else math.nan,
                  "min": float(x.min()) if has else math.nan,
                  "max": float(x.max()) if has else math.nan}
    return out


def robustness_totals(table: pd.DataFrame, conditions: Iterable[str], names: dict[str, str],
                      column: str = "env_successes", prefix: str = "") -> dict:
    """Per condition: total successes out of environments tried (rows with a result)."""
    s_col, t_col = f"{prefix}{column}", f"{prefix}env_total"
    out = {}
    for c in conditions:
        sub = table[(table["condition"] == c) & table[s_col].notna() & table[t_col].notna()]
        s, t = int(sub[s_col].sum()), int(sub[t_col].sum())
        lo, hi = wilson_ci(s, t)
        out[c] = {"mode": names.get(c, c), "skills": int(len(sub)), "successes": s, "total": t,
                  "percent": 100 * s / t if t else math.nan, "ci95_percent": [100 * lo, 100 * hi]}
    return out


def has_data(table: pd.DataFrame, column: str) -> bool:
    """The table has `column` with at least one numeric value."""
    return column in table and bool(pd.to_numeric(table[column], errors="coerce").notna().any())


# ---------------------------------------------------------------------------------------------
# Tests of one measure
# ---------------------------------------------------------------------------------------------


def between_test(table: pd.DataFrame, measure: str, design: Design) -> TestResult | None:
    """pingouin's mixed ANOVA: condition (within) x the plan's between-subjects factor."""
    col = design.between
    if not col or col not in table:
        return None
    import pingouin as pg

    res = TestResult(name=f"{measure}: mixed ANOVA (condition x {col})", test="mixed_anova",
                     measure=measure, effect_size_name="partial eta squared")
    d = table[["participant", "condition", col, measure]].dropna()
    full = d.groupby("participant")["condition"].nunique() == design.k
    d = d[d["participant"].isin(full[full].index)]
    res.n = int(d["participant"].nunique())
    if res.n < 4 or d[col].nunique() < 2:
        res.note = f"needs at least 4 complete participants in 2 or more {col} groups"
        return res
    try:
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = pg.mixed_anova(data=d, dv=measure, within="condition", between=col,
                               subject="participant")
    except Exception as e:  # noqa: BLE001
        res.note = f"pingouin.mixed_anova failed: {type(e).__name__}: {e}"
        return res
    rows = {r["Source"]: r for _, r in a.iterrows()}
    inter = rows.get("Interaction")
    res.details["table"] = clean(a.to_dict("records"))
    if inter is None or not np.isfinite(float(inter["F"])) or not np.isfinite(float(inter["p_unc"])):
        res.note = f"F is undefined: {_no_within_residual(d, measure, col)}"
        return res
    res.statistic, res.p_value = float(inter["F"]), float(inter["p_unc"])
    res.df = [float(inter["DF1"]), float(inter["DF2"])]
    res.effect_size = float(inter["np2"])
    res.note = f"the test's statistic, df and p are the condition x {col} interaction's"
    return res


def _no_within_residual(d: pd.DataFrame, measure: str, col: str) -> str:
    """Why pingouin's mixed ANOVA gave no F, in words: its within-participant error is 0 when every
    participant's values differ between the conditions exactly as their group's do."""
    wide = d.pivot_table(index="participant", columns="condition", values=measure)
    group = d.groupby("participant")[col].first().reindex(wide.index)
    centred = wide.sub(wide.mean(axis=1), axis=0)
    resid = centred - centred.groupby(group).transform("mean")
    if float((resid.to_numpy() ** 2).sum()) < 1e-12:
        return ("the within-participant error is 0 (in each group every participant's values differ "
                "between the conditions by exactly the same amounts), so no F can be formed")
    return "pingouin gave no F for the interaction (a term with no variance)"


# ---------------------------------------------------------------------------------------------
# Everything
# ---------------------------------------------------------------------------------------------
def within_measures(table: pd.DataFrame, design: Design) -> dict[str, str]:
    """measure key -> label, for the measures the table has data for (report order)."""
    out = {m.key: m.label for m in design.measures() if has_data(table, m.key)}
    for k in ROBUSTNESS:
        if has_data(table, k):
            out[k] = robustness_label(k, design)
    return out


def analyze(table: pd.DataFrame, design: Design, seed: int = 0, n_jobs: int = 1) -> dict[str, Any]:
    """All descriptives and tests; a JSON-safe dict (what `stats.json` holds). A table of several
    runs per condition (tasks crossed, analysis.condition_task) is analysed per condition on the
    mean over its tasks, and each measure's condition x task model on the runs. `n_jobs` > 1: the
    slow model fits run in worker processes meanwhile (analysis.fits_ahead; the same values)."""
    from analysis.fits_ahead import FitsAhead

    with FitsAhead(n_jobs) as fits:
        return _analyze(table, design, seed, fits)


def _analyze(table: pd.DataFrame, design: Design, seed: int, fits) -> dict[str, Any]:
    runs = table
    by_task = condition_task.crossed(design) or condition_task.several_runs(table)
    if by_task:
        table = condition_task.cells(runs, design)
    lay = between.layout(table, design)
    plan = design.plan_or_default()
    if lay.kind == "between" and not plan.declared:
        plan = dataclasses.replace(design.default_plan(len(lay.groups)),
                                   between=plan.between, profile=plan.profile)
    names = {c.id: c.name for c in design.conditions}
    ids = list(design.ids)
    tests: list[TestResult] = []
    desc: dict[str, Any] = {}
    orders: dict[str, Any] = {}
    measures = within_measures(table, design)
    within_design = lay.kind != "between"   # independent groups: no order to model, no strata
    if within_design and survival.MEASURE in measures:
        fits.start("cox", survival.cox, table, design)   # the longest first
    for key in measures if within_design else ():
        fits.start(("mixed_model", key), order.mixed_model, table, key, ids)
    for key in measures:
        desc[key] = describe(table, key, ids, names)
        planned = plan.for_measure(key)
        extra = (planned.test,) if planned else ()
        if lay.kind == "between":
            tests.extend(between.independent_tests(table, key, lay, seed))
            continue      # one condition each: no order within a participant to model
        if lay.kind == "levels":
            tests.extend(between.level_tests(table, key, design, lay, seed, extra))
            tests.append(TestResult(name=f"{key}: mixed ANOVA (condition x {design.between})",
                                    test="mixed_anova", measure=key, note=between.mixed_anova_note(
                                        lay, design.between)))
        else:
            tests.extend(measure_tests(table, key, design, seed, extra))
            if key in counts.MEASURES:
                tests.append(counts.gee_binomial(table, key, design))
            bt = between_test(table, key, design)
            if bt is not None:
                tests.append(bt)
        if by_task and lay.kind != "between":
            tests.extend(condition_task.tests(runs, key, design))
        orders[key] = {"mixed_model": None,   # (fitted meanwhile: filled in below)
                       "by_position": order.position_breakdown(table, key)}
    for key in orders:
        orders[key]["mixed_model"] = fits.get(("mixed_model", key), order.mixed_model, table, key, ids)
    km = censored_tests(table, design, tests, within_design, fits) if survival.MEASURE in measures else None
    groups = between_groups(table, design)
    if groups is not None:
        out_between = {"factor": design.between, **groups,
                       "descriptives": {key: {lv["id"]: describe(table[table[design.between] == lv["id"]], key,
                                                                ids, names) for lv in groups["levels"]}
                                        for key in measures}}
    if lay.kind == "levels" and (design.has_preference or table["preference"].notna().any()):
        for lv, conds in lay.levels:   # each level chose among its own conditions
            for t in preference.tests(table[table[lay.column] == lv], list(conds), names, seed):
                t.name = t.name.replace("preference: ", f"preference [{design.level_name(lv)}]: ", 1)
                tests.append(t)
    elif design.has_preference or table["preference"].notna().any():
        tests.extend(preference.tests(table, ids, names, seed))
    out: dict[str, Any] = {
        "n_participants": int(table["participant"].nunique()) if len(table) else 0,
        "n_rows": int(len(table)),
        "seed": seed,
        "design": design_summary(design),
        "measures": measures,
        "descriptives": desc,
        "preference_counts": preference.counts(table, ids),
        "order": orders,
        "confound": order.confound(runs, ids, design.tasks),
        "layout": between.summary(lay),
    }
    if by_task:
        out["condition_task"] = {"task_assignment": getattr(design, "task_assignment", "by_position"),
                                 "n_runs": int(len(runs)),
                                 "runs_per_condition": int(runs.groupby(["participant", "condition"]).size().max())}
    if groups is not None:
        out["between"] = out_between
    if km is not None:
        out["survival"] = km
    rel = reliability.cronbach(table, design)
    if rel:
        out["reliability"] = rel
    if design.own_instruments:   # the protocol's own questionnaires, item by item
        out["instruments"] = instruments.describe(table, design)
    if "locked" in table.columns and table["locked"].notna().any():
        # runs the time limit ended: their teaching time is the limit (right-censored)
        out["locked"] = {c: {"locked": int((table.loc[table["condition"] == c, "locked"] == True).sum()),  # noqa: E712
                             "n": int(table.loc[table["condition"] == c, "locked"].notna().sum())}
                         for c in ids}
    if has_data(table, "env_successes"):
        out["robustness_totals"] = robustness_totals(table, ids, names)
        if has_data(table, "env_task_successes"):
            out["task_robustness_totals"] = robustness_totals(table, ids, names, "env_task_successes")
        out["pre_vs_post"] = {}
        for c in design.conditions:
            sub = table[table["condition"] == c.id].dropna(subset=["env_successes",
                                                                    "pre_edit_env_successes"])
            if not len(sub):
                continue
            out["pre_vs_post"][c.id] = {
                "mode": c.name, "n": int(len(sub)),
                "pre_edit_mean": float(sub["pre_edit_env_successes"].mean()),
                "pre_edit_sd": float(sub["pre_edit_env_successes"].std(ddof=1)) if len(sub) > 1 else None,
                "post_edit_mean": float(sub["env_successes"].mean()),
                "post_edit_sd": float(sub["env_successes"].std(ddof=1)) if len(sub) > 1 else None,
                "improved": int((sub["env_successes"] > sub["pre_edit_env_successes"]).sum()),
                "worse": int((sub["env_successes"] < sub["pre_edit_env_successes"]).sum()),
                "same": int((sub["env_successes"] == sub["pre_edit_env_successes"]).sum())}
            tests.append(within.wilcoxon(sub["env_successes"], sub["pre_edit_env_successes"],
                                         f"env_successes: Wilcoxon {c.name} after vs before the "
                                         "GUI edits", "env_successes_edit", seed))
    for t in tests:
        t.role = plan.role(t.measure, t.test)
        t.details["alpha"] = plan.alpha_for(t.measure)
        p = plan.for_measure(t.measure)
        if t.role == "primary" and p is not None and p.rationale:
            t.details["rationale"] = p.rationale
        d = t.to_dict()
        own = OWN_APA.get(d["test"])
        t.apa = between.apa(d) or (own(d) if own is not None else apa.result(d))
    correct_primary(tests, plan.correction)
    out["plan"] = {"declared": plan.declared, "alpha": plan.alpha, "correction": plan.correction,
                   "primary": [{"measure": p.measure, "test": p.test, "alpha": p.alpha,
                                "rationale": p.rationale} for p in plan.primary]}
    out["tests"] = [t.to_dict() for t in tests]
    return clean(out)


def censored_tests(table: pd.DataFrame, design: Design, tests: list[TestResult], cox: bool = True,
                   fits=None) -> dict:
    """Teaching times as censored data (analysis.survival): the Kaplan-Meier summary (returned),
    the stratified Cox model (appended to `tests`; not for independent groups, `cox=False`: its
    strata are participants), and the label of the mean-based tests. `fits`: an
    analysis.fits_ahead.FitsAhead that may have fitted the Cox model already."""
    if cox:
        tests.append(fits.get("cox", survival.cox, table, design) if fits is not None
                     else survival.cox(table, design))
    n_cens = survival.any_censored(table, design)
    if n_cens:
        n = int(pd.to_numeric(table[survival.MEASURE], errors="coerce").notna().sum())
        for t in tests:
            if t.measure == survival.MEASURE and t.test in ("anova_rm", "ttest", "mixed_anova", "welch_t",
                                                            "welch_anova", "games_howell"):
                t.note = "; ".join(x for x in (t.note, survival.censoring_note(n_cens, n)) if x)
                t.details["censored_times"] = n_cens
            elif t.measure == survival.MEASURE and t.test in ("friedman", "wilcoxon", "mannwhitney", "kruskal"):
                t.details["censored_times"] = n_cens
                t.note = "; ".join(x for x in (t.note, f"{n_cens} censored time(s) count as ties "
                                                        "at the limit") if x)
    return survival.kaplan_meier(table, design)


def correct_primary(tests: list[TestResult], correction: str) -> None:
    """`[analysis] correction = "holm"`: Holm over every primary test that ran (one per planned
    measure); each gets `details["p_primary_adjusted"]`, its verdict uses it, its APA string says so."""
    prim = [t for t in tests if t.role == "primary" and t.ran]
    if correction != "holm" or len(prim) < 2:
        for t in prim:
            t.details["primary_correction"] = ("none (the plan declares no correction across "
                                               "its primary tests)" if correction != "holm" else
                                               "Holm over 1 primary test: nothing to correct")
        return
    adj = within.holm_adjust([t.p_value for t in prim])
    for t, pa in zip(prim, adj):
        t.details["p_primary_adjusted"] = float(pa)
        t.details["primary_correction"] = f"Holm over the {len(prim)} primary tests"
        t.apa += f" (Holm-adjusted over the {len(prim)} primary tests {apa.p(float(pa))})"


def between_groups(table: pd.DataFrame, design: Design) -> dict[str, Any] | None:
    """The between-subjects factor's levels with their participant counts (the protocol's levels
    first, in its order, then any other value the data hold), and how many have no level."""
    col = design.between
    if not col or col not in table.columns or not len(table):
        return None
    per = table.drop_duplicates("participant").set_index("participant")[col]
    known = per.dropna()
    ids = [lid for lid, _ in design.between_levels]
    ids += sorted(str(v) for v in set(known) - set(ids))
    return {"levels": [{"id": lid, "name": design.level_name(lid), "n": int((known == lid).sum())}
                       for lid in ids],
            "missing": int(len(per) - len(known))}


def design_summary(design: Design) -> dict[str, Any]:
    """The design as stats.json records it: name, source, profile, conditions, tasks, limits (s),
    instruments and the between-subjects factor."""
    return {"name": design.name, "source": design.source, "profile": design.profile.name,
            "conditions": [{"id": c.id, "name": c.name, "mode": c.mode} for c in design.conditions],
            "tasks": list(design.tasks), "teaching_limit_s": design.teaching_limit_s,
            "warning_s": design.warning_s, "instruments_after_condition": list(design.instruments_after),
            "instruments_final": list(design.instruments_final), "between": design.between,
            "between_levels": [{"id": lid, "name": name} for lid, name in design.between_levels],
            **({"instruments_before": list(design.instruments_before)} if design.instruments_before else {}),
            **({"task_assignment": design.task_assignment}
               if getattr(design, "task_assignment", "by_position") != "by_position" else {})}


def find_test(stats: dict, name_start: str) -> dict | None:
    """The first test in stats.json's `tests` whose name starts with `name_start`, or None."""
    return next((t for t in stats["tests"] if t["name"].startswith(name_start)), None)
