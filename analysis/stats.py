"""Statistics on the tidy table: descriptives, repeated-measures tests, preference tests.

Every test returns a `TestResult` (name, statistic, df, p value, effect size, n, ...). A test
that cannot run on the data (too few complete cases, no variation) still returns a
`TestResult`, with `p_value=None` and a `note` saying why: nothing is silently skipped.

What is computed (all from the data given, never from the paper):
- per mode: n, mean, SD, t-based 95 % CI of the mean, median, min, max;
- Friedman test (scipy) with Kendall's W = chi2 / (n (k - 1)) and a bootstrap 95 % CI of W;
- repeated-measures ANOVA (statsmodels AnovaRM, complete cases) with partial eta^2 =
  F df1 / (F df1 + df2);
- pairwise Wilcoxon signed-rank tests (scipy), Holm-corrected (statsmodels multipletests), with
  r = z / sqrt(n) (z from the two-sided p value, signed + when the first mode's values are
  higher: W+ > W-) and a bootstrap 95 % CI of the median paired difference;
- preference: counts per mode, chi-square goodness of fit against equal preference (scipy)
  with Cohen's w = sqrt(chi2 / N) and Cramer's V = w / sqrt(k - 1), and an exact multinomial
  test (all outcomes enumerated);
- robustness: per mode mean/SD of successes, total successes out of environments tried with a
  Wilson 95 % CI; K-GUI before vs after the GUI edits (Wilcoxon, paired).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps
from scipy.special import gammaln

from analysis.load import CONDITIONS, MODE_NAMES, complete_cases

PAIRS = (("K", "G"), ("K", "KG"), ("G", "KG"))
N_BOOT = 2000


@dataclasses.dataclass
class TestResult:
    name: str                       # e.g. "teaching_time_s: Friedman"
    test: str                       # "friedman", "anova_rm", "wilcoxon", "chisquare", ...
    statistic: float | None = None
    df: float | list[float] | None = None
    p_value: float | None = None
    effect_size: float | None = None
    effect_size_name: str | None = None
    n: int = 0
    ci95: list[float] | None = None   # of the effect size (or of the difference; see ci95_of)
    ci95_of: str | None = None
    p_adjusted: float | None = None   # Holm, for pairwise tests
    note: str = ""
    details: dict = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return _clean(dataclasses.asdict(self))

    @property
    def ran(self) -> bool:
        return self.p_value is not None


def _clean(x: Any) -> Any:
    """JSON-safe: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if x is pd.NA:
        return None
    return x


# ---------------------------------------------------------------------------------------------
# Descriptives
# ---------------------------------------------------------------------------------------------
def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float]:
    """t-based confidence interval of the mean (NaN for fewer than 2 values)."""
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], float)
    if len(x) < 2:
        return (math.nan, math.nan)
    m, se = x.mean(), x.std(ddof=1) / math.sqrt(len(x))
    h = sps.t.ppf(0.5 + level / 2, len(x) - 1) * se
    return (float(m - h), float(m + h))


def describe(table: pd.DataFrame, column: str, conditions: Iterable[str] = CONDITIONS) -> dict:
    """Per condition: n, mean, sd, ci95, median, min, max of `column` (missing values left out)."""
    out = {}
    for c in conditions:
        x = pd.to_numeric(table.loc[table["condition"] == c, column], errors="coerce").dropna()
        x = x.to_numpy(float)
        lo, hi = mean_ci(x)
        out[c] = {"mode": MODE_NAMES[c], "n": int(len(x)),
                  "mean": float(x.mean()) if len(x) else math.nan,
                  "sd": float(x.std(ddof=1)) if len(x) > 1 else math.nan,
                  "ci95": [lo, hi],
                  "median": float(np.median(x)) if len(x) else math.nan,
                  "min": float(x.min()) if len(x) else math.nan,
                  "max": float(x.max()) if len(x) else math.nan}
    return out


def wilson_ci(successes: float, total: float, level: float = 0.95) -> tuple[float, float]:
    if total <= 0:
        return (math.nan, math.nan)
    z = sps.norm.ppf(0.5 + level / 2)
    p = successes / total
    den = 1 + z * z / total
    centre = (p + z * z / (2 * total)) / den
    h = z * math.sqrt(p * (1 - p) / total + z * z / (4 * total * total)) / den
    return (max(0.0, centre - h), min(1.0, centre + h))


def robustness_totals(table: pd.DataFrame, prefix: str = "") -> dict:
    """Per condition: total successes out of environments tried (rows with a result)."""
    s_col, t_col = f"{prefix}env_successes", f"{prefix}env_total"
    out = {}
    for c in CONDITIONS:
        sub = table[(table["condition"] == c) & table[s_col].notna() & table[t_col].notna()]
        s, t = float(sub[s_col].sum()), float(sub[t_col].sum())
        lo, hi = wilson_ci(s, t)
        out[c] = {"mode": MODE_NAMES[c], "skills": int(len(sub)), "successes": s, "total": t,
                  "percent": 100 * s / t if t else math.nan, "ci95_percent": [100 * lo, 100 * hi]}
    return out


# ---------------------------------------------------------------------------------------------
# Repeated-measures tests
# ---------------------------------------------------------------------------------------------
def _boot_rows(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.integers(0, n, size=(N_BOOT, n))


def kendalls_w(wide: np.ndarray) -> float:
    """Kendall's W of an (n subjects x k conditions) matrix via the Friedman chi-square."""
    n, k = wide.shape
    with np.errstate(all="ignore"):
        try:
            chi2 = sps.friedmanchisquare(*wide.T).statistic
        except ValueError:
            return math.nan
    return float(chi2 / (n * (k - 1)))


def friedman(table: pd.DataFrame, column: str, seed: int = 0) -> TestResult:
    wide = complete_cases(table, column)
    res = TestResult(name=f"{column}: Friedman", test="friedman", n=len(wide),
                     effect_size_name="Kendall's W", df=len(CONDITIONS) - 1,
                     details={"conditions": list(CONDITIONS),
                              "excluded_participants": _excluded(table, wide)})
    if len(wide) < 2:
        res.note = f"needs at least 2 participants with all 3 conditions; has {len(wide)}"
        return res
    x = wide.to_numpy(float)
    if np.all(x == x[:, :1]):
        res.note = "every participant gave the same value in each condition: no ranks to compare"
        return res
    r = sps.friedmanchisquare(*x.T)
    res.statistic, res.p_value = float(r.statistic), float(r.pvalue)
    res.effect_size = float(r.statistic / (len(x) * (x.shape[1] - 1)))
    rng = np.random.default_rng(seed)
    boots = [kendalls_w(x[idx]) for idx in _boot_rows(rng, len(x))]
    boots = np.asarray([b for b in boots if np.isfinite(b)])
    if len(boots) > 100:
        res.ci95 = [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))]
        res.ci95_of = f"Kendall's W (percentile bootstrap, {N_BOOT} resamples of participants, seed {seed})"
    return res


def anova_rm(table: pd.DataFrame, column: str) -> TestResult:
    from statsmodels.stats.anova import AnovaRM

    wide = complete_cases(table, column)
    res = TestResult(name=f"{column}: repeated-measures ANOVA", test="anova_rm", n=len(wide),
                     effect_size_name="partial eta squared",
                     details={"excluded_participants": _excluded(table, wide)})
    if len(wide) < 3:
        res.note = f"needs at least 3 participants with all 3 conditions; has {len(wide)}"
        return res
    long = wide.reset_index().melt(id_vars="participant", var_name="condition", value_name=column)
    try:
        fit = AnovaRM(long, depvar=column, subject="participant", within=["condition"]).fit()
    except Exception as e:  # noqa: BLE001 - report why it could not run
        res.note = f"AnovaRM failed: {type(e).__name__}: {e}"
        return res
    row = fit.anova_table.iloc[0]
    f, df1, df2, p = (float(row["F Value"]), float(row["Num DF"]), float(row["Den DF"]),
                      float(row["Pr > F"]))
    if not math.isfinite(f):
        res.note = "F is undefined (no variation within participants)"
        return res
    res.statistic, res.df, res.p_value = f, [df1, df2], p
    res.effect_size = f * df1 / (f * df1 + df2)
    res.note = "assumes sphericity (no correction applied)"
    return res


def wilcoxon_pairs(table: pd.DataFrame, column: str, seed: int = 0,
                   pairs: Sequence[tuple[str, str]] = PAIRS) -> list[TestResult]:
    """Pairwise Wilcoxon signed-rank tests (pairwise complete cases), Holm-corrected."""
    from statsmodels.stats.multitest import multipletests

    out = []
    for a, b in pairs:
        wide = complete_cases(table, column, (a, b))
        out.append(paired_wilcoxon(wide[a].to_numpy(), wide[b].to_numpy(),
                                   f"{column}: Wilcoxon {MODE_NAMES[a]} vs {MODE_NAMES[b]}", seed,
                                   details={"a": a, "b": b}))
    ran = [r for r in out if r.ran]
    if ran:
        adj = multipletests([r.p_value for r in ran], method="holm")[1]
        for r, p in zip(ran, adj):
            r.p_adjusted = float(p)
            r.details["correction"] = f"Holm over {len(ran)} comparisons"
    return out


def paired_wilcoxon(x: Sequence[float], y: Sequence[float], name: str, seed: int = 0,
                    details: dict | None = None) -> TestResult:
    x, y = np.asarray(x, float), np.asarray(y, float)
    d = x - y
    res = TestResult(name=name, test="wilcoxon", n=len(d), effect_size_name="r",
                     details=dict(details or {}))
    res.details["median_difference"] = float(np.median(d)) if len(d) else None
    res.details["n_nonzero"] = int(np.count_nonzero(d))
    if np.count_nonzero(d) < 1 or len(d) < 2:
        res.note = (f"needs at least 2 pairs with a difference; has {len(d)} pairs, "
                    f"{np.count_nonzero(d)} non-zero")
        return res
    r = sps.wilcoxon(x, y)
    res.statistic, res.p_value = float(r.statistic), float(r.pvalue)
    z = float(sps.norm.isf(res.p_value / 2)) if res.p_value > 0 else math.inf
    sign = _direction(d)
    # (+ 0.0: no "r = -0.00" in the report when p is 1, i.e. z = 0)
    res.effect_size = float(sign * z / math.sqrt(len(d))) + 0.0
    res.details["z"] = float(sign * z) + 0.0
    rng = np.random.default_rng(seed)
    meds = np.median(d[_boot_rows(rng, len(d))], axis=1)
    res.ci95 = [float(np.percentile(meds, 2.5)), float(np.percentile(meds, 97.5))]
    res.ci95_of = (f"median of the paired differences (first minus second; percentile bootstrap, "
                   f"{N_BOOT} resamples, seed {seed})")
    return res


def _direction(d: np.ndarray) -> float:
    """+1 when the positive differences carry more rank weight (W+ > W-), -1 when less, else 0."""
    nz = d[d != 0]
    ranks = sps.rankdata(np.abs(nz))
    return float(np.sign(ranks[nz > 0].sum() - ranks[nz < 0].sum()))


def _excluded(table: pd.DataFrame, wide: pd.DataFrame) -> list[str]:
    return sorted(set(table["participant"]) - set(wide.index))


# ---------------------------------------------------------------------------------------------
# Preference
# ---------------------------------------------------------------------------------------------
def preference_counts(table: pd.DataFrame) -> dict[str, int]:
    """One preference per participant (participants without one are left out)."""
    per = table.groupby("participant")["preference"].first().dropna()
    return {c: int((per == c).sum()) for c in CONDITIONS}


def _compositions(n: int, k: int):
    """All k-tuples of non-negative integers summing to n."""
    for bars in itertools.combinations(range(n + k - 1), k - 1):
        prev, parts = -1, []
        for b in bars:
            parts.append(b - prev - 1)
            prev = b
        parts.append(n + k - 2 - prev)
        yield parts


def exact_multinomial(counts: Sequence[int], probs: Sequence[float] | None = None
                      ) -> dict[str, float]:
    """Exact multinomial goodness-of-fit test, by enumerating every outcome with the same N.

    Returns `p_probability` (sum of the probabilities of outcomes no more likely than the
    observed one: the classical exact test) and `p_chisquare` (sum over outcomes whose
    chi-square statistic is at least the observed one).
    """
    counts = np.asarray(counts, int)
    k, n = len(counts), int(counts.sum())
    p = np.full(k, 1 / k) if probs is None else np.asarray(probs, float) / np.sum(probs)
    n_outcomes = math.comb(n + k - 1, k - 1)
    if n_outcomes > 2_000_000:
        raise ValueError(f"{n_outcomes} outcomes is too many to enumerate; use the chi-square test")
    logp = np.log(p)
    expected = n * p

    def logpmf(x: np.ndarray) -> np.ndarray:
        return gammaln(n + 1) - gammaln(x + 1).sum(axis=-1) + (x * logp).sum(axis=-1)

    allx = np.array(list(_compositions(n, k)), float)
    lp = logpmf(allx)
    pr = np.exp(lp)
    lp_obs = logpmf(counts.astype(float))
    chi_all = ((allx - expected) ** 2 / expected).sum(axis=1)
    chi_obs = float(((counts - expected) ** 2 / expected).sum())
    tol = 1e-9
    return {"p_probability": float(min(1.0, pr[lp <= lp_obs + tol].sum())),
            "p_chisquare": float(min(1.0, pr[chi_all >= chi_obs - tol].sum())),
            "n_outcomes": n_outcomes, "probability_observed": float(math.exp(lp_obs))}


def preference_tests(table: pd.DataFrame) -> list[TestResult]:
    counts = preference_counts(table)
    obs = np.array([counts[c] for c in CONDITIONS])
    n, k = int(obs.sum()), len(obs)
    det = {"counts": {MODE_NAMES[c]: counts[c] for c in CONDITIONS}, "expected_each": n / k if n else None,
           "no_preference": sorted(set(table["participant"]) -
                                   set(table.loc[table["preference"].notna(), "participant"]))}
    chi = TestResult(name="preference: chi-square goodness of fit (equal preference)",
                     test="chisquare", n=n, df=k - 1, effect_size_name="Cohen's w", details=dict(det))
    exact = TestResult(name="preference: exact multinomial test (equal preference)",
                       test="exact_multinomial", n=n, df=None, effect_size_name="Cohen's w",
                       details=dict(det))
    if n < 1:
        chi.note = exact.note = "no participant gave a preference"
        return [chi, exact]
    r = sps.chisquare(obs)
    w = math.sqrt(r.statistic / n)
    chi.statistic, chi.p_value, chi.effect_size = float(r.statistic), float(r.pvalue), w
    chi.details["cramers_v"] = w / math.sqrt(k - 1)
    if n / k < 5:
        chi.note = (f"expected count {n / k:.2g} per mode is below 5: the chi-square p value is "
                    "approximate; see the exact multinomial test")
    e = exact_multinomial(obs)
    exact.statistic, exact.p_value, exact.effect_size = float(r.statistic), e["p_probability"], w
    exact.details.update(e)
    exact.note = ("statistic is the chi-square statistic; p sums the probabilities of all outcomes "
                  "no more likely than the one observed")
    return [chi, exact]


# ---------------------------------------------------------------------------------------------
# Everything
# ---------------------------------------------------------------------------------------------
MEASURES = {"teaching_time_s": "Teaching time (s)", "difficulty": "Difficulty rating",
            "env_successes": "Planning successes"}


def has_robustness(table: pd.DataFrame) -> bool:
    return bool(table["env_successes"].notna().any())


def analyze(table: pd.DataFrame, seed: int = 0) -> dict[str, Any]:
    """All descriptives and tests; a JSON-safe dict (what `stats.json` holds)."""
    tests: list[TestResult] = []
    desc: dict[str, Any] = {}
    for col in MEASURES:
        if col == "env_successes" and not has_robustness(table):
            continue
        desc[col] = describe(table, col)
        tests.append(friedman(table, col, seed))
        if col == "teaching_time_s":
            tests.append(anova_rm(table, col))
        tests.extend(wilcoxon_pairs(table, col, seed))
    tests.extend(preference_tests(table))
    out: dict[str, Any] = {
        "n_participants": int(table["participant"].nunique()) if len(table) else 0,
        "n_rows": int(len(table)),
        "seed": seed,
        "descriptives": desc,
        "preference_counts": {MODE_NAMES[c]: v for c, v in preference_counts(table).items()},
    }
    if has_robustness(table):
        out["robustness_totals"] = robustness_totals(table)
        kg = table[table["condition"] == "KG"].dropna(subset=["env_successes", "pre_edit_env_successes"])
        if len(kg):
            out["kgui_pre_vs_post"] = {
                "n": int(len(kg)),
                "pre_edit_mean": float(kg["pre_edit_env_successes"].mean()),
                "pre_edit_sd": float(kg["pre_edit_env_successes"].std(ddof=1)) if len(kg) > 1 else None,
                "post_edit_mean": float(kg["env_successes"].mean()),
                "post_edit_sd": float(kg["env_successes"].std(ddof=1)) if len(kg) > 1 else None,
                "improved": int((kg["env_successes"] > kg["pre_edit_env_successes"]).sum()),
                "worse": int((kg["env_successes"] < kg["pre_edit_env_successes"]).sum()),
                "same": int((kg["env_successes"] == kg["pre_edit_env_successes"]).sum()),
            }
            tests.append(paired_wilcoxon(kg["env_successes"].to_numpy(),
                                         kg["pre_edit_env_successes"].to_numpy(),
                                         "env_successes: Wilcoxon K-GUI after vs before the GUI edits",
                                         seed))
    out["tests"] = [t.to_dict() for t in tests]
    return _clean(out)


def find_test(stats: dict, name_start: str) -> dict | None:
    return next((t for t in stats["tests"] if t["name"].startswith(name_start)), None)
