"""Tests chosen by the study's design: independent groups, levels with their own conditions.

`analysis.stats` asks `layout(table, design)` what the design compares, then calls the tests that
fit it. Three layouts:

- "within": every participant has every condition (the paper's design): the within-subject
  tests of analysis.within, and the mixed ANOVA when a between factor is declared.
- "between": each participant has ONE condition (`[[between.levels]] conditions = ["K"]`, or a
  CSV whose participants each have one row): the conditions are independent groups. Two groups:
  Mann-Whitney U (rank-biserial r, bootstrap CI) and Welch's t (mean difference with its CI,
  Cohen's d with pingouin's CI); three or more: Kruskal-Wallis (epsilon squared)
  and Welch's one-way ANOVA, then the pairs by Mann-Whitney (Holm) and Games-Howell.
- "levels": a between factor whose levels get different sets of two or more conditions: each
  level's conditions are tested within that level (its own within-subject tests); the mixed
  ANOVA needs every level to have the same conditions and says so.

Statistics are pingouin's and scipy's (cross-checked in tests/test_design_tests.py); the
bootstrap resamples participants within each group (stratified), with a fixed seed.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd

from analysis.design import Design
from analysis.results import TestResult, clean
from analysis.within import measure_tests

#: the tests of independent groups (names as the analysis plan writes them)
INDEPENDENT_TESTS = ("mannwhitney", "welch_t", "kruskal", "welch_anova")
N_BOOT = 2000
MIN_GROUP_BOOT = 5   # a group of fewer gives no bootstrap interval (as analysis.within.MIN_BOOT_N)


@dataclasses.dataclass(frozen=True)
class Layout:
    """What a design compares (`layout`): "within", "between" (independent groups, by `column`) or
    "levels" (each between-subjects level its own conditions), and why, in words for the report."""

    kind: str                                     # "within" | "between" | "levels"
    column: str = "condition"                     # the column whose values are the groups (between)
    groups: tuple[tuple[str, str], ...] = ()      # (value, label) per group, in design order
    levels: tuple[tuple[str, tuple[str, ...]], ...] = ()   # (level, its conditions) for "levels"
    why: str = ""                                 # how the layout was read (for the report)


def layout(table: pd.DataFrame, design: Design) -> Layout:
    """What the design compares (see the module docstring); from the protocol's levels, else from
    the data (a CSV whose participants each have one condition is a between-subjects study)."""
    lc = dict(design.level_conditions)
    if design.between and lc:
        sizes = {lv: len(c) for lv, c in lc.items()}
        if max(sizes.values()) == 1:
            conds = [c[0] for c in lc.values()]
            if len(set(conds)) == len(conds):  # one condition per level: the conditions are the groups
                return Layout("between", "condition", tuple((c, design.cname(c)) for c in design.ids if c in conds),
                              why=f"each {design.between} level gets one condition")
            return Layout("between", design.between,
                          tuple((lv, design.level_name(lv)) for lv, _ in design.between_levels),
                          why=f"each {design.between} level gets one condition")
        if len({tuple(sorted(c)) for c in lc.values()}) > 1:
            return Layout("levels", design.between, levels=tuple((lv, tuple(c)) for lv, c in lc.items()),
                          why=f"the {design.between} levels get different conditions")
        return Layout("within")
    if len(table) and "participant" in table:
        per = table.dropna(subset=["condition"]).groupby("participant")["condition"].nunique()
        if len(per) and int(per.max()) == 1 and table["condition"].nunique() >= 2:
            present = set(table["condition"])
            return Layout("between", "condition", tuple((c, design.cname(c)) for c in design.ids if c in present),
                          why="each participant in the data has one condition")
    return Layout("within")


def default_test(kind: str, n_groups: int) -> str:
    """The default primary test of a measure in a between-subjects layout."""
    return "mannwhitney" if n_groups == 2 else "kruskal"


# ---------------------------------------------------------------------------------------------
# independent groups
# ---------------------------------------------------------------------------------------------
def _groups(table: pd.DataFrame, measure: str, lay: Layout) -> list[tuple[str, str, np.ndarray]]:
    """(value, label, one value per participant) per group; a participant's rows are averaged
    (one row each in a between-subjects study)."""
    d = table[["participant", lay.column, measure]].copy()
    d[measure] = pd.to_numeric(d[measure], errors="coerce")
    d = d.dropna()
    per = d.groupby(["participant", lay.column])[measure].mean().reset_index()
    return [(g, label, per.loc[per[lay.column] == g, measure].to_numpy(float)) for g, label in lay.groups]


def _stratified_boot(stat: Callable[[list[np.ndarray]], np.ndarray], samples: list[np.ndarray],
                     seed: int) -> list[float] | None:
    """Percentile 95 % CI of stat, resampling participants within each group. `stat` takes one
    (resamples x n_group) array per group and returns one value per resample (vectorised)."""
    if any(len(x) < MIN_GROUP_BOOT for x in samples):
        return None
    rng = np.random.default_rng(seed)
    vals = np.asarray(stat([x[rng.integers(0, len(x), (N_BOOT, len(x)))] for x in samples]), float)
    vals = vals[np.isfinite(vals)]
    if len(vals) < 0.9 * N_BOOT:
        return None
    return [float(np.percentile(vals, 2.5)), float(np.percentile(vals, 97.5))]


def rank_biserial(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Rank-biserial r of two independent samples, 2 U_x / (n_x n_y) - 1 (positive: x larger; the
    size of pingouin's mwu RBC), of the last axis: one value per row of 2-D inputs."""
    x, y = np.atleast_2d(x), np.atleast_2d(y)
    cmp = x[:, :, None] - y[:, None, :]
    u = (cmp > 0).sum(axis=(1, 2)) + 0.5 * (cmp == 0).sum(axis=(1, 2))
    return 2 * u / (x.shape[1] * y.shape[1]) - 1


def kruskal_h(samples: list[np.ndarray]) -> np.ndarray:
    """The tie-corrected Kruskal-Wallis H of each row (scipy.stats.kruskal's, vectorised over
    resamples): the tie term from the average ranks, sum(t^3 - t) = 12 (N(N+1)(2N+1)/6 - sum r^2)."""
    from scipy.stats import rankdata

    samples = [np.atleast_2d(x) for x in samples]
    allv = np.concatenate(samples, axis=1)
    n = allv.shape[1]
    r = rankdata(allv, axis=1)
    h, start = 0.0, 0
    for x in samples:
        k = x.shape[1]
        h = h + r[:, start:start + k].sum(axis=1) ** 2 / k
        start += k
    h = 12 / (n * (n + 1)) * h - 3 * (n + 1)
    ties = 12 * (n * (n + 1) * (2 * n + 1) / 6 - (r ** 2).sum(axis=1))
    c = 1 - ties / (n ** 3 - n)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(c > 1e-12, h / c, np.nan)


def _base(name: str, test: str, measure: str, groups: list, es_name: str) -> TestResult:
    return TestResult(name=name, test=test, measure=measure, effect_size_name=es_name,
                      n=int(sum(len(x) for _, _, x in groups)),
                      details={"groups": {label: int(len(x)) for _, label, x in groups}, "independent": True})


def _too_few(res: TestResult, groups: list, need: int = 2) -> bool:
    small = [label for _, label, x in groups if len(x) < need]
    if small or len(groups) < 2:
        res.note = (f"needs at least {need} participants with a value in each group; "
                    + (", ".join(f"{label} has {len(x)}" for _, label, x in groups if len(x) < need)
                       or "fewer than 2 groups"))
        return True
    if np.ptp(np.concatenate([x for _, _, x in groups])) == 0:
        res.note = "every value is the same: nothing to compare"
        return True
    return False


def mann_whitney(groups: list, measure: str, seed: int = 0, label: str = "") -> TestResult:
    """Mann-Whitney U of two groups [(value, label, values), ...]: p, rank-biserial r with a stratified
    bootstrap CI (`seed`), medians. Not run (the note says why) if a group is empty or all values are equal."""
    import pingouin as pg

    (_, la, x), (_, lb, y) = groups
    res = _base(f"{measure}: Mann-Whitney U {label or f'{la} vs {lb}'}", "mannwhitney", measure, groups,
                "rank-biserial r")
    if _too_few(res, groups, 1):
        return res
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = pg.mwu(x, y, alternative="two-sided")
    res.statistic, res.p_value = float(r["U_val"].iloc[0]), float(r["p_val"].iloc[0])
    res.effect_size = float(rank_biserial(x, y)[0])
    res.ci95 = _stratified_boot(lambda s: rank_biserial(s[0], s[1]), [x, y], seed)
    res.ci95_of = (f"rank-biserial r (percentile bootstrap, {N_BOOT} resamples of participants within "
                   f"each group, seed {seed})")
    res.details.update({"a": la, "b": lb, "cles": float(r["CLES"].iloc[0]),
                        "median_a": float(np.median(x)), "median_b": float(np.median(y)),
                        "method": "scipy.stats.mannwhitneyu (via pingouin.mwu): exact p without ties "
                                  "for small groups, else the normal approximation with tie correction"})
    res.note = f"U is {la}'s; r > 0: {la} higher"
    return res


def cohen_d(x: np.ndarray, y: np.ndarray) -> float:
    """Cohen's d of two independent samples with the pooled SD (positive: x larger)."""
    nx, ny = len(x), len(y)
    sp = math.sqrt(((nx - 1) * x.var(ddof=1) + (ny - 1) * y.var(ddof=1)) / (nx + ny - 2))
    return float((x.mean() - y.mean()) / sp) if sp > 0 else math.nan


def welch_t(groups: list, measure: str, label: str = "") -> TestResult:
    """Welch's t of two groups: p, the mean difference with its 95 % CI, Cohen's d (pooled SD) with
    pingouin's CI. Not run (the note says why) if a group has < 2 values or all values are equal."""
    import pingouin as pg
    from scipy.stats import ttest_ind

    (_, la, x), (_, lb, y) = groups
    res = _base(f"{measure}: Welch t {label or f'{la} vs {lb}'}", "welch_t", measure, groups, "Cohen's d")
    if _too_few(res, groups, 2):
        return res
    r = ttest_ind(x, y, equal_var=False)
    res.statistic, res.df, res.p_value = float(r.statistic), float(r.df), float(r.pvalue)
    ci = r.confidence_interval()
    res.estimate, res.estimate_name = float(x.mean() - y.mean()), f"mean difference ({la} - {lb})"
    res.estimate_ci = [float(ci.low), float(ci.high)]
    res.effect_size = cohen_d(x, y)
    if math.isfinite(res.effect_size):
        res.ci95 = [float(v) for v in pg.compute_esci(stat=res.effect_size, nx=len(x), ny=len(y),
                                                      eftype="cohen", decimals=6)]
        res.ci95_of = "Cohen's d (pooled SD), CI by pingouin.compute_esci (noncentral approximation)"
    res.details.update({"a": la, "b": lb, "mean_a": float(x.mean()), "mean_b": float(y.mean()),
                        "method": "scipy.stats.ttest_ind(equal_var=False): Welch-Satterthwaite df"})
    return res


def epsilon_squared(h: float, n: int) -> float:
    """Kruskal-Wallis effect size epsilon^2 = H / (n - 1) (Tomczak & Tomczak 2014)."""
    return h / (n - 1) if n > 1 else math.nan


def kruskal(groups: list, measure: str, seed: int = 0) -> TestResult:
    """Kruskal-Wallis H of three or more groups: p, epsilon squared with a stratified bootstrap CI (`seed`)."""
    from scipy.stats import kruskal as kw

    res = _base(f"{measure}: Kruskal-Wallis", "kruskal", measure, groups, "epsilon squared")
    if _too_few(res, groups, 1):
        return res
    samples = [x for _, _, x in groups]
    r = kw(*samples)
    res.statistic, res.df, res.p_value = float(r.statistic), len(samples) - 1, float(r.pvalue)
    res.effect_size = epsilon_squared(res.statistic, res.n)
    res.ci95 = _stratified_boot(lambda s: kruskal_h(s) / (res.n - 1), samples, seed)
    res.ci95_of = f"epsilon squared (percentile bootstrap within groups, {N_BOOT} resamples, seed {seed})"
    return res


def welch_anova(groups: list, measure: str) -> TestResult:
    """Welch's one-way ANOVA of three or more groups: F, its two df, p and partial eta squared."""
    import pingouin as pg

    res = _base(f"{measure}: Welch ANOVA", "welch_anova", measure, groups, "partial eta squared")
    if _too_few(res, groups, 2):
        return res
    long = pd.DataFrame([(label, v) for _, label, x in groups for v in x], columns=["group", "y"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = pg.welch_anova(data=long, dv="y", between="group").iloc[0]
    res.statistic, res.p_value = float(r["F"]), float(r["p_unc"])
    res.df = [float(r["ddof1"]), float(r["ddof2"])]
    res.effect_size = float(r["np2"])
    return res


def games_howell(groups: list, measure: str) -> list[TestResult]:
    """Games-Howell pairwise tests (p already adjusted for the pairs, Hedges' g); [] if a group has < 2 values."""
    import pingouin as pg

    if any(len(x) < 2 for _, _, x in groups):
        return []
    long = pd.DataFrame([(label, v) for _, label, x in groups for v in x], columns=["group", "y"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gh = pg.pairwise_gameshowell(data=long, dv="y", between="group")
    out = []
    for _, r in gh.iterrows():
        res = TestResult(name=f"{measure}: Games-Howell {r['A']} vs {r['B']}", test="games_howell",
                         measure=measure, statistic=float(r["T"]), df=float(r["df"]),
                         p_value=float(r["pval"]), effect_size=float(r["hedges"]),
                         effect_size_name="Hedges' g",
                         n=int(sum(len(x) for _, lab, x in groups if lab in (r["A"], r["B"]))),
                         estimate=float(r["diff"]), estimate_name=f"mean difference ({r['A']} - {r['B']})",
                         note="p from the studentized range (Games-Howell): already adjusted for the pairs",
                         details={"a": r["A"], "b": r["B"], "pairwise": True, "independent": True})
        res.p_adjusted = res.p_value
        out.append(res)
    return out


def independent_tests(table: pd.DataFrame, measure: str, lay: Layout, seed: int = 0) -> list[TestResult]:
    """The tests of one measure across independent groups (see the module docstring)."""
    from analysis.within import holm

    groups = _groups(table, measure, lay)
    if len(groups) == 2:
        out = [mann_whitney(groups, measure, seed), welch_t(groups, measure)]
    else:
        out = [kruskal(groups, measure, seed), welch_anova(groups, measure)]
        pairs = [mann_whitney([groups[i], groups[j]], measure, seed) for i in range(len(groups))
                 for j in range(i + 1, len(groups))]
        holm(pairs)
        for r in pairs:
            r.details["pairwise"] = True
        out += pairs + games_howell(groups, measure)
    for r in out:
        r.details["layout"] = lay.why
    return out


# ---------------------------------------------------------------------------------------------
# levels with their own conditions
# ---------------------------------------------------------------------------------------------
def level_tests(table: pd.DataFrame, measure: str, design: Design, lay: Layout, seed: int = 0,
                extra: Sequence[str] = ()) -> list[TestResult]:
    """Each level's own conditions, tested within that level's participants."""
    out = []
    for lv, conds in lay.levels:
        sub_design = dataclasses.replace(design, conditions=tuple(c for c in design.conditions if c.id in conds))
        sub = table[table[lay.column] == lv]
        name = design.level_name(lv)
        for r in measure_tests(sub, measure, sub_design, seed, extra):
            r.name = r.name.replace(f"{measure}: ", f"{measure} [{name}]: ", 1)
            r.details["level"] = lv
            out.append(r)
    return out


def mixed_anova_note(lay: Layout, factor: str) -> str:
    """The report's words for why the mixed ANOVA was not run: the levels get different conditions."""
    return (f"not run: the {factor} levels get different conditions "
            f"({'; '.join(f'{lv}: ' + ', '.join(c) for lv, c in lay.levels)}), and a mixed ANOVA needs "
            "every level to have the same ones; each level's conditions are tested within it above")


# ---------------------------------------------------------------------------------------------
# APA strings of these tests
# ---------------------------------------------------------------------------------------------
def apa(t: dict[str, Any]) -> str | None:
    """The APA string of one of this module's tests; None for any other test."""
    from analysis.apa import bounded, ci, dfnum, num, p

    if t.get("p_value") is None or t["test"] not in INDEPENDENT_TESTS + ("games_howell",):
        return None
    test, es = t["test"], t.get("effect_size")
    adj = f" (Holm-adjusted {p(t['p_adjusted'])})" if t.get("p_adjusted") is not None and test != "games_howell" \
        else ""
    ns = ", ".join(f"n_{k} = {v}" for k, v in (t.get("details") or {}).get("groups", {}).items())
    if test == "mannwhitney":
        return f"U = {num(t['statistic'], 1)}, {ns}, {p(t['p_value'])}{adj}, r_rb = {bounded(es)}" \
               f"{ci(t.get('ci95'), bounded)}"
    if test == "welch_t":
        return (f"Welch's t({num(t['df'])}) = {num(t['statistic'])}, {p(t['p_value'])}, mean difference = "
                f"{num(t.get('estimate'))}{ci(t.get('estimate_ci'))}, d = {num(es)}{ci(t.get('ci95'))}")
    if test == "kruskal":
        return (f"H({dfnum(t['df'])}, N = {t['n']}) = {num(t['statistic'])}, {p(t['p_value'])}, "
                f"epsilon2 = {bounded(es)}{ci(t.get('ci95'), bounded)}")
    if test == "welch_anova":
        df1, df2 = t["df"]
        return f"Welch's F({dfnum(df1)}, {num(df2)}) = {num(t['statistic'])}, {p(t['p_value'])}, " \
               f"partial eta2 = {bounded(es)}"
    return (f"t({num(t['df'])}) = {num(t['statistic'])}, {p(t['p_value'])} (Games-Howell), "
            f"mean difference = {num(t.get('estimate'))}, g = {num(es)}")


def summary(lay: Layout) -> dict[str, Any]:
    """The layout for stats.json."""
    return clean({"kind": lay.kind, "column": lay.column, "groups": [list(g) for g in lay.groups],
                  "levels": {lv: list(c) for lv, c in lay.levels}, "why": lay.why})


def default_plan_words(layout_summary: dict | None) -> str:
    """What the default plan tests, in the report's words, for this layout."""
    if (layout_summary or {}).get("kind") == "between":
        return "Mann-Whitney U (two groups) or Kruskal-Wallis (three or more) per measure"
    return "Friedman or Wilcoxon per measure, chi-square for the preference"


def methods(layout_summary: dict | None) -> str:
    """The report's methods sentence for the layout's tests ('' for a within-subjects layout)."""
    kind = (layout_summary or {}).get("kind")
    if kind == "between":
        return (f"Design: {layout_summary['why']}, so the conditions are compared as independent groups. "
                "Mann-Whitney U (scipy via pingouin.mwu) with the rank-biserial r and a percentile bootstrap "
                f"CI ({N_BOOT} resamples of participants within each group, given with at least "
                f"{MIN_GROUP_BOOT} per group); Welch's t with the mean "
                "difference and its CI (scipy.stats.ttest_ind, equal_var=False) and Cohen's d (pooled SD) with its "
                "CI (pingouin.compute_esci); for three or more "
                "groups Kruskal-Wallis (scipy; epsilon squared = H / (n - 1)) and Welch's ANOVA "
                "(pingouin.welch_anova), then pairs by Mann-Whitney (Holm) and Games-Howell "
                "(pingouin.pairwise_gameshowell).")
    if kind == "levels":
        return (f"Design: {layout_summary['why']}; each level's conditions are tested within that "
                "level's participants by the within-subject tests above (test names carry the level in "
                "brackets), and each level's preference among its own conditions.")
    return ""
