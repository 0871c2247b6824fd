"""Within-subject tests on an (n participants x k conditions) matrix, as a careful analyst runs them.

- `friedman`: scipy's Friedman chi-square; Kendall's W = chi2 / (n (k - 1)) with a percentile
  bootstrap CI (vectorised: every resample's W from one array expression, ties handled by the
  general rank-variance form of the statistic, which equals scipy's tie-corrected one);
- `anova_rm`: pingouin's repeated-measures ANOVA with Mauchly's test and the Greenhouse-Geisser
  and Huynh-Feldt corrected p (the GG-corrected p is the one reported: it does not depend on a
  pre-test of sphericity), partial eta^2 with a bootstrap CI;
- `wilcoxon`: scipy's signed-rank test (zero differences dropped, and said so), the
  Hodges-Lehmann estimate (median of the Walsh averages) with its exact CI (the Walsh averages at
  the signed-rank critical value, as R's wilcox.test(conf.int = TRUE)), the matched-pairs
  rank-biserial correlation with a bootstrap CI;
- `paired_t`: the paired t test, the mean difference with its t CI, Cohen's d_z with its CI from
  the noncentral t;
- `holm`: every pair of conditions by both, Holm-corrected over the pairs.
"""

from __future__ import annotations

import math
import warnings
from typing import Sequence

import numpy as np
import pandas as pd
from scipy import optimize
from scipy import stats as sps

from analysis.design import Design
from analysis.results import TestResult
from analysis.tidy_data import complete_cases

N_BOOT = 2000
MAX_EXACT_SIGNRANK_N = 800     # 2 ** n stays a float; beyond, the normal approximation
MAX_WALSH_N = 2000             # n (n + 1) / 2 Walsh averages held; beyond, a sample of them
WALSH_SAMPLE = 2_000_000


MAX_BOOT_CELLS = 4_000_000     # values held at once by a bootstrap (chunks of resamples)


def n_boot(n: int) -> int:
    """Resamples for n participants: N_BOOT, fewer (at least 200) past 2,000 participants,
    where the interval is narrow and 2000 resamples of a huge table cost minutes."""
    return N_BOOT if n <= 2000 else max(200, N_BOOT * 2000 // n)


#: Fewer participants than this get no bootstrap interval: 4 participants have only 35 distinct
#: resamples, and a percentile interval from them is no 95 % interval.
MIN_BOOT_N = 5


def bootstrap(stat, x: np.ndarray, seed: int) -> np.ndarray:
    """stat over resamples of x's rows (participants), vectorised in memory-bounded chunks; empty
    (no interval) below MIN_BOOT_N participants."""
    n = len(x)
    if n < MIN_BOOT_N:
        return np.empty(0)
    b = n_boot(n)
    rng = np.random.default_rng(seed)
    per = max(1, MAX_BOOT_CELLS // max(1, x[:1].size * n))
    out = []
    for start in range(0, b, per):
        idx = rng.integers(0, n, size=(min(per, b - start), n))
        out.append(np.asarray(stat(x[idx]), float))
    return np.concatenate(out)


def _boot_note(what: str, n: int, seed: int) -> str:
    return f"{what} (percentile bootstrap, {n_boot(n)} resamples of participants, seed {seed})"


def nonnegative_interval_note(symbol: str) -> str:
    """What a bootstrap interval of a statistic that cannot be negative is, and is not."""
    return (f"the {symbol} interval is a percentile bootstrap of participants: the spread of {symbol} "
            f"over samples of this size; {symbol} cannot be negative, so the interval never contains 0 "
            "and is not a test (the p value is)")


def _pct_ci(values: np.ndarray) -> list[float] | None:
    v = values[np.isfinite(values)]
    if len(v) < 0.9 * len(values) or len(v) < 150:
        return None
    return [float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))]


# ---------------------------------------------------------------------------------------------
# Friedman
# ---------------------------------------------------------------------------------------------
def friedman_statistic(x: np.ndarray) -> np.ndarray:
    """Friedman's chi-square (tie-corrected) of (..., n, k) arrays, vectorised over leading axes.

    Q = (k - 1) sum_j (R_j - n (k+1)/2)^2 / sum_ij (r_ij - (k+1)/2)^2, r the within-row ranks:
    the general form, equal to scipy.stats.friedmanchisquare's tie-corrected statistic.
    """
    r = sps.rankdata(x, axis=-1)
    n, k = x.shape[-2], x.shape[-1]
    R = r.sum(axis=-2)
    num = (k - 1) * ((R - n * (k + 1) / 2) ** 2).sum(axis=-1)
    den = ((r - (k + 1) / 2) ** 2).sum(axis=(-2, -1))
    with np.errstate(all="ignore"):
        return np.where(den > 0, num / den, np.nan)


def friedman(wide: pd.DataFrame, measure: str, seed: int = 0, excluded: Sequence[str] = ()) -> TestResult:
    """Friedman's test on a (participants x conditions) table: chi-square, p, Kendall's W with a
    bootstrap CI (`seed`), mean ranks. Not run (the note says why) with < 2 participants or no variation."""
    k = wide.shape[1]
    res = TestResult(name=f"{measure}: Friedman", test="friedman", measure=measure, n=len(wide),
                     effect_size_name="Kendall's W", df=k - 1,
                     details={"conditions": list(wide.columns), "excluded_participants": list(excluded)})
    if len(wide) < 2:
        res.note = f"needs at least 2 participants with all {k} conditions; has {len(wide)}"
        return res
    x = wide.to_numpy(float)
    if np.all(x == x[:, :1]):
        res.note = "every participant gave the same value in each condition: no ranks to compare"
        return res
    r = sps.friedmanchisquare(*x.T) if k >= 3 else None
    stat = float(r.statistic) if r is not None else float(friedman_statistic(x))
    res.statistic = stat
    res.p_value = float(r.pvalue) if r is not None else float(sps.chi2.sf(stat, k - 1))
    res.effect_size = stat / (len(x) * (k - 1))
    boots = bootstrap(friedman_statistic, x, seed) / (len(x) * (k - 1))
    res.ci95 = _pct_ci(boots)
    if res.ci95:
        res.ci95_of = _boot_note("Kendall's W", len(x), seed)
        res.note = nonnegative_interval_note("W")
    res.details["mean_ranks"] = dict(zip(map(str, wide.columns), sps.rankdata(x, axis=1).mean(axis=0)))
    return res


# ---------------------------------------------------------------------------------------------
# Repeated-measures ANOVA (pingouin)
# ---------------------------------------------------------------------------------------------
def partial_eta_squared(x: np.ndarray) -> np.ndarray:
    """SS_conditions / (SS_conditions + SS_error) of (..., n, k) arrays, vectorised."""
    n, k = x.shape[-2], x.shape[-1]
    gm = x.mean(axis=(-2, -1), keepdims=True)
    cm = x.mean(axis=-2, keepdims=True)
    sm = x.mean(axis=-1, keepdims=True)
    ss_c = n * ((cm - gm) ** 2).sum(axis=(-2, -1))
    ss_e = ((x - cm - sm + gm) ** 2).sum(axis=(-2, -1))
    with np.errstate(all="ignore"):
        return np.where(ss_c + ss_e > 0, ss_c / (ss_c + ss_e), np.nan)


def anova_rm(wide: pd.DataFrame, measure: str, seed: int = 0, excluded: Sequence[str] = ()) -> TestResult:
    """Repeated-measures ANOVA (pingouin) on a (participants x conditions) table: F, p uncorrected and
    sphericity-corrected, partial eta squared. Not run (the note says why) with < 3 participants."""
    import pingouin as pg

    k = wide.shape[1]
    res = TestResult(name=f"{measure}: repeated-measures ANOVA", test="anova_rm", measure=measure,
                     n=len(wide), effect_size_name="partial eta squared",
                     details={"excluded_participants": list(excluded)})
    if len(wide) < 3:
        res.note = f"needs at least 3 participants with all {k} conditions; has {len(wide)}"
        return res
    x = wide.to_numpy(float)
    if np.allclose(x - x.mean(axis=1, keepdims=True), 0):
        res.note = "F is undefined (no variation within participants)"
        return res
    long = wide.reset_index().melt(id_vars="participant", var_name="condition", value_name="y")
    try:
        with warnings.catch_warnings():   # pingouin's own deprecation and 0/0 (k = 2) warnings
            warnings.simplefilter("ignore")
            a = pg.rm_anova(data=long, dv="y", within="condition", subject="participant",
                            correction=True, detailed=True, effsize="np2")
            eps_hf = float(pg.epsilon(long, dv="y", within="condition", subject="participant",
                                      correction="hf"))
    except Exception as e:  # noqa: BLE001 - say why it could not run
        res.note = f"pingouin.rm_anova failed: {type(e).__name__}: {e}"
        return res
    row = a.iloc[0]
    f, df1, df2 = float(row["F"]), float(row["DF"]), float(a.iloc[1]["DF"])
    if not math.isfinite(f):
        res.note = "F is undefined (no variation within participants)"
        return res
    p_unc = float(row["p_unc"])
    eps_gg = float(row["eps"]) if "eps" in row and pd.notna(row["eps"]) else 1.0
    p_gg = float(row["p_GG_corr"]) if "p_GG_corr" in row and pd.notna(row.get("p_GG_corr")) else p_unc
    eps_hf = min(1.0, eps_hf) if math.isfinite(eps_hf) else 1.0
    p_hf = float(sps.f.sf(f, df1 * eps_hf, df2 * eps_hf))
    res.statistic = f
    res.df = [df1 * eps_gg, df2 * eps_gg]
    res.p_value = p_gg
    res.effect_size = float(row["np2"])
    res.ci95 = _pct_ci(bootstrap(partial_eta_squared, x, seed))
    if res.ci95:
        res.ci95_of = _boot_note("partial eta squared", len(x), seed)
    w = float(row["W_spher"]) if "W_spher" in row and pd.notna(row.get("W_spher")) else None
    pw = float(row["p_spher"]) if "p_spher" in row and pd.notna(row.get("p_spher")) else None
    res.details.update({"df_uncorrected": [df1, df2], "p_uncorrected": p_unc,
                        "epsilon_gg": eps_gg, "p_gg": p_gg, "epsilon_hf": eps_hf, "p_hf": p_hf,
                        "mauchly_w": w, "mauchly_p": pw})
    if k == 2:
        res.note = "2 conditions: sphericity holds trivially (epsilon = 1)"
    else:
        from analysis.apa import bounded, p as apa_p
        res.note = (f"Greenhouse-Geisser corrected (ε = {bounded(eps_gg)}); Mauchly's W = "
                    f"{bounded(w)}, {apa_p(pw)}; Huynh-Feldt (ε = {bounded(eps_hf)}) "
                    f"{apa_p(p_hf)}; uncorrected {apa_p(p_unc)}"
                    if w is not None and pw is not None else
                    f"Greenhouse-Geisser corrected (ε = {bounded(eps_gg)}); uncorrected {apa_p(p_unc)}")
    if res.ci95:
        res.note += ("; " if res.note else "") + nonnegative_interval_note("η²p")
    return res


# ---------------------------------------------------------------------------------------------
# Wilcoxon signed-rank with the Hodges-Lehmann estimate
# ---------------------------------------------------------------------------------------------
def signrank_counts(n: int) -> np.ndarray:
    """Number of sign assignments giving each W+ = 0..n(n+1)/2 (the exact null distribution)."""
    counts = np.zeros(n * (n + 1) // 2 + 1, dtype=float)
    counts[0] = 1
    for i in range(1, n + 1):
        counts[i:] = counts[i:] + counts[:-i].copy()
    return counts


def hodges_lehmann(d: Sequence[float], level: float = 0.95) -> dict:
    """HL estimate (median of Walsh averages) and its exact CI at the signed-rank critical value.

    As R's wilcox.test(conf.int = TRUE) for n < 50 without ties: with the Walsh averages sorted,
    the CI is [w_(c), w_(M + 1 - c)], c = qsignrank(alpha / 2, n) (at least 1), M = n (n + 1) / 2;
    the achieved confidence is 1 - 2 P(W+ <= c - 1).
    """
    d = np.asarray(d, float)
    n = len(d)
    out = {"estimate": None, "ci": None, "achieved_level": None, "n": n, "method": "exact"}
    if n < 1:
        return out
    m = n * (n + 1) // 2
    alpha = 1 - level
    if n <= MAX_WALSH_N:
        i, j = np.triu_indices(n)
        walsh = np.sort((d[i] + d[j]) / 2)
    else:   # too many Walsh averages to hold: a fixed-seed random sample of them, said so
        rng = np.random.default_rng(0)
        i, j = rng.integers(0, n, size=(2, WALSH_SAMPLE))
        walsh = np.sort((d[i] + d[j]) / 2)
        out["method"] = f"{WALSH_SAMPLE:,} of the {m:,} Walsh averages sampled (seed 0)"
    out["estimate"] = float(np.median(walsh))
    if n <= MAX_EXACT_SIGNRANK_N:
        cdf = np.cumsum(signrank_counts(n)) / 2.0 ** n
        c = max(int(np.searchsorted(cdf, alpha / 2 - 1e-12)), 1)  # smallest c: P(W+ <= c) >= alpha/2
        out["achieved_level"] = float(1 - 2 * cdf[c - 1])
    else:   # the normal approximation of the signed-rank critical value
        z = sps.norm.ppf(1 - alpha / 2)
        c = max(int(math.floor(m / 2 - z * math.sqrt(n * (n + 1) * (2 * n + 1) / 24))), 1)
        out["achieved_level"] = level
        out["method"] += "; critical value by the normal approximation"
    k = len(walsh)
    if k == m:       # every Walsh average: the order statistics c and M + 1 - c
        out["ci"] = [float(walsh[c - 1]), float(walsh[m - c])]
    else:            # sampled: the same order statistics as quantiles of the sample
        out["ci"] = [float(walsh[int((c - 1) / m * k)]), float(walsh[min(k - 1, int((m - c) / m * k))])]
    return out


def rank_biserial(d: np.ndarray) -> np.ndarray:
    """Matched-pairs rank-biserial r = (W+ - W-) / (W+ + W-) of (..., n) arrays (zeros dropped)."""
    d = np.asarray(d, float)
    absd = np.where(d == 0, np.nan, np.abs(d))
    r = sps.rankdata(absd, axis=-1, nan_policy="omit") if d.ndim > 1 else sps.rankdata(absd[~np.isnan(absd)])
    if d.ndim == 1:
        nz = d[d != 0]
        wp, wm = r[nz > 0].sum(), r[nz < 0].sum()
        return np.asarray((wp - wm) / (wp + wm) if wp + wm else np.nan)
    r = np.where(np.isnan(absd), 0, r)
    wp = (r * (d > 0)).sum(axis=-1)
    wm = (r * (d < 0)).sum(axis=-1)
    with np.errstate(all="ignore"):
        return np.where(wp + wm > 0, (wp - wm) / (wp + wm), np.nan)


def signed_rank_permutation_p(nz: np.ndarray) -> float:
    """The two-sided p of the signed-rank sum W+ over all 2^n sign flips: what scipy.stats.wilcoxon
    computes for tied differences with n <= 13 (its permutation test, the same comparisons with its
    tolerance), but in one vectorised pass instead of 2^n calls (seconds per test at n = 13).
    Midranks are multiples of 1/2, so every sum is exact and the p is bit for bit scipy's."""
    nz = np.asarray(nz, float)
    n = len(nz)
    r = sps.rankdata(np.abs(nz))
    flips = ((np.arange(2 ** n)[:, None] >> np.arange(n)) & 1).astype(bool)
    null = np.where(flips, r, 0.0).sum(axis=1)
    obs = float(np.where(nz > 0, r, 0.0).sum())
    gamma = abs(np.finfo(float).eps * 100 * obs)
    less = np.count_nonzero(null <= obs + gamma) / float(2 ** n)
    greater = np.count_nonzero(null >= obs - gamma) / float(2 ** n)
    return float(np.clip(min(less, greater) * 2, 0.0, 1.0))


def wilcoxon(x: Sequence[float], y: Sequence[float], name: str, measure: str = "", seed: int = 0,
             details: dict | None = None) -> TestResult:
    """Wilcoxon signed-rank test of paired x, y (zero differences dropped): T, p, rank-biserial r with a
    bootstrap CI (`seed`), the median difference. Not run with < 2 non-zero differences."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    d = x - y
    nz = d[d != 0]
    res = TestResult(name=name, test="wilcoxon", measure=measure, n=len(nz),
                     effect_size_name="rank-biserial r", details=dict(details or {}))
    res.details.update({"statistic": "T = min(W+, W-), the smaller signed-rank sum (scipy)",
                        "n_pairs": len(d), "n_zero_dropped": int(len(d) - len(nz)),
                        "n_nonzero": len(nz), "median_difference": float(np.median(d)) if len(d) else None})
    if len(nz) < 2:
        res.note = (f"needs at least 2 pairs with a difference; has {len(d)} pairs, {len(nz)} "
                    "non-zero")
        return res
    ties = len(np.unique(np.abs(nz))) < len(nz)
    # scipy's method="auto": without ties the exact null up to n = 50; with ties the exact
    # permutation distribution of the signed midranks up to n = 13; else the normal approximation
    permuted = ties and len(nz) <= 13
    r = sps.wilcoxon(nz, method="asymptotic") if permuted else sps.wilcoxon(nz)
    res.statistic, res.p_value = float(r.statistic), float(r.pvalue)
    if permuted:   # the same p as scipy's permutation test, from every sign flip at once
        res.p_value = signed_rank_permutation_p(nz)
    res.details["method"] = ("exact permutation (midranks)" if permuted else
                             "exact" if not ties and len(nz) <= 50 else "normal approximation")
    res.effect_size = float(rank_biserial(nz)) + 0.0
    res.ci95 = _pct_ci(bootstrap(rank_biserial, nz, seed))
    if res.ci95:
        res.ci95_of = _boot_note("rank-biserial r", len(nz), seed)
    hl = hodges_lehmann(nz)
    res.estimate, res.estimate_ci = hl["estimate"], hl["ci"]
    res.estimate_name = "Hodges-Lehmann estimate of the difference (first minus second)"
    res.details["hl_achieved_level"] = hl["achieved_level"]
    notes = []
    if len(d) > len(nz):
        notes.append(f"{len(d) - len(nz)} of {len(d)} pairs had no difference and were dropped "
                     f"(n = {len(nz)})")
    if ties:
        notes.append("tied differences: " + ("p from the exact permutation distribution of the "
                                             "signed midranks" if permuted else
                                             "p from the normal approximation with the tie correction")
                     + "; the HL interval's level is approximate")
    if res.ci95 is None and len(nz) < MIN_BOOT_N:
        notes.append(f"no bootstrap interval for r_rb with fewer than {MIN_BOOT_N} pairs")
    if hl["method"] != "exact":
        notes.append(f"Hodges-Lehmann: {hl['method']}")
    res.note = "; ".join(notes)
    return res


# ---------------------------------------------------------------------------------------------
# Paired t
# ---------------------------------------------------------------------------------------------
def dz_ci(t: float, n: int, level: float = 0.95) -> list[float] | None:
    """CI of Cohen's d_z by inverting the noncentral t (Cumming & Finch 2001)."""
    df = n - 1
    if df < 1 or not math.isfinite(t):
        return None
    a = (1 - level) / 2

    def solve(target: float) -> float:
        def f(ncp: float) -> float:
            v = sps.nct.cdf(t, df, ncp)
            if not math.isfinite(v):   # scipy's nct is NaN far in a tail: the cdf is 1 or 0 there
                v = 1.0 if ncp < t else 0.0
            return v - target
        lo, hi = t - 10 - 2 * abs(t), t + 10 + 2 * abs(t)
        return optimize.brentq(f, lo, hi)

    try:
        return [solve(1 - a) / math.sqrt(n), solve(a) / math.sqrt(n)]
    except ValueError:
        return None


def paired_t(x: Sequence[float], y: Sequence[float], name: str, measure: str = "",
             details: dict | None = None) -> TestResult:
    """Paired t-test of x - y: t, p, the mean difference with its 95 % CI, Cohen's d_z with its CI.
    Not run with < 2 pairs or differences that do not vary."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    d = x - y
    n = len(d)
    res = TestResult(name=name, test="ttest", measure=measure, n=n, df=n - 1,
                     effect_size_name="Cohen's d_z", details=dict(details or {}))
    if n < 2 or np.std(d) == 0:
        res.note = f"needs at least 2 pairs whose differences vary; has {n}"
        return res
    r = sps.ttest_rel(x, y)
    res.statistic, res.p_value = float(r.statistic), float(r.pvalue)
    m, sd = float(d.mean()), float(d.std(ddof=1))
    h = float(sps.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    res.estimate, res.estimate_ci = m, [m - h, m + h]
    res.estimate_name = "mean difference (first minus second)"
    res.effect_size = m / sd
    res.ci95 = dz_ci(res.statistic, n)
    res.ci95_of = "Cohen's d_z (noncentral t)" if res.ci95 else None
    return res


# ---------------------------------------------------------------------------------------------
# Pairs
# ---------------------------------------------------------------------------------------------
def holm_adjust(p: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p values (min(1, running max of (m - i) p_(i)) in sorted order).

    The formula of statsmodels' multipletests(method="holm") (tests check they agree), written
    out because that function runs gc.collect() on every call (~0.2 s here, 6 calls a report)."""
    p = np.asarray(p, float)
    m = len(p)
    order = np.argsort(p, kind="stable")
    adj = np.minimum(1.0, np.maximum.accumulate(p[order] * np.arange(m, 0, -1)))
    out = np.empty(m)
    out[order] = adj
    return out


def holm(results: list[TestResult]) -> None:
    """Set each run result's `p_adjusted` by Holm over the results that ran (in place)."""
    ran = [r for r in results if r.ran]
    if not ran:
        return
    adj = holm_adjust([r.p_value for r in ran])
    for r, p in zip(ran, adj):
        r.p_adjusted = float(p)
        r.details["correction"] = f"Holm over {len(ran)} comparisons"


def _excluded(table: pd.DataFrame, wide: pd.DataFrame) -> list[str]:
    return sorted(set(table["participant"]) - set(wide.index))


def measure_tests(table: pd.DataFrame, measure: str, design: Design, seed: int = 0,
                  extra: Sequence[str] = ()) -> list[TestResult]:
    """The omnibus tests and the pairs for one within-subject measure."""
    ids = list(design.ids)
    wide = complete_cases(table, measure, ids)
    excl = _excluded(table, wide)
    out: list[TestResult] = []
    if design.k >= 3 or "friedman" in extra:
        out.append(friedman(wide, measure, seed, excl))
    if design.k >= 3 or "anova_rm" in extra:
        out.append(anova_rm(wide, measure, seed, excl))
    wil, tt = [], []
    for a, b in design.pairs:
        pw = complete_cases(table, measure, (a, b))
        label = f"{design.cname(a)} vs {design.cname(b)}"
        det = {"a": a, "b": b, "excluded_participants": _excluded(table, pw)}
        wil.append(wilcoxon(pw[a], pw[b], f"{measure}: Wilcoxon {label}", measure, seed, det))
        tt.append(paired_t(pw[a], pw[b], f"{measure}: paired t {label}", measure, dict(det)))
    if design.k >= 3:
        holm(wil)
        holm(tt)
    for r in wil + tt:
        r.details["pairwise"] = design.k >= 3
    return out + wil + tt
