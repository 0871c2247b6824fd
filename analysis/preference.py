"""The final preference question: counts per condition, chi-square and exact multinomial tests.

Chi-square goodness of fit against equal preference (scipy) with Cohen's w = sqrt(chi2 / N)
(CI by inverting the noncentral chi-square) and Cramer's V = w / sqrt(k - 1); the
exact multinomial test enumerates every outcome with the same N, and falls back to a Monte Carlo
estimate (with its standard error, and a note) when there are too many outcomes to enumerate.
"""

from __future__ import annotations

import itertools
import math
from typing import Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps
from scipy.special import gammaln

from analysis.results import TestResult

MAX_OUTCOMES = 2_000_000
MC_DRAWS = 200_000


def counts(table: pd.DataFrame, conditions: Sequence[str]) -> dict[str, int]:
    """One preference per participant (participants without one are left out)."""
    per = table.groupby("participant")["preference"].first().dropna()
    return {c: int((per == c).sum()) for c in conditions}


def compositions(n: int, k: int) -> np.ndarray:
    """All k-tuples of non-negative integers summing to n, as an (outcomes x k) array."""
    rows = []
    for bars in itertools.combinations(range(n + k - 1), k - 1):
        b = np.array((-1,) + bars + (n + k - 1,))
        rows.append(np.diff(b) - 1)
    return np.array(rows, dtype=float).reshape(-1, k)


def _logpmf(x: np.ndarray, n: int, logp: np.ndarray) -> np.ndarray:
    return gammaln(n + 1) - gammaln(x + 1).sum(axis=-1) + (x * logp).sum(axis=-1)


def exact_multinomial(obs: Sequence[int], probs: Sequence[float] | None = None,
                      max_outcomes: int = MAX_OUTCOMES, seed: int = 0) -> dict:
    """Exact multinomial goodness-of-fit test; Monte Carlo when the outcomes are too many.

    `p_probability` sums the probabilities of outcomes no more likely than the observed one (the
    classical exact test); `p_chisquare` those whose chi-square is at least the observed one.
    """
    obs = np.asarray(obs, int)
    k, n = len(obs), int(obs.sum())
    p = np.full(k, 1 / k) if probs is None else np.asarray(probs, float) / np.sum(probs)
    n_outcomes = math.comb(n + k - 1, k - 1)
    logp = np.log(p)
    expected = n * p
    lp_obs = float(_logpmf(obs.astype(float), n, logp))
    chi_obs = float(((obs - expected) ** 2 / expected).sum())
    tol = 1e-9
    if n_outcomes <= max_outcomes:
        allx = compositions(n, k)
        lp = _logpmf(allx, n, logp)
        pr = np.exp(lp)
        chi_all = ((allx - expected) ** 2 / expected).sum(axis=1)
        return {"p_probability": float(min(1.0, pr[lp <= lp_obs + tol].sum())),
                "p_chisquare": float(min(1.0, pr[chi_all >= chi_obs - tol].sum())),
                "n_outcomes": n_outcomes, "probability_observed": math.exp(lp_obs),
                "method": "exact (every outcome enumerated)"}
    draws = np.random.default_rng(seed).multinomial(n, p, size=MC_DRAWS).astype(float)
    hit_p = _logpmf(draws, n, logp) <= lp_obs + tol
    hit_c = ((draws - expected) ** 2 / expected).sum(axis=1) >= chi_obs - tol
    pp, pc = float(hit_p.mean()), float(hit_c.mean())
    return {"p_probability": pp, "p_chisquare": pc, "n_outcomes": n_outcomes,
            "probability_observed": math.exp(lp_obs),
            "method": f"Monte Carlo ({MC_DRAWS:,} multinomial draws, seed {seed}): "
                      f"{n_outcomes:,} outcomes are too many to enumerate",
            "mc_se": math.sqrt(max(pp * (1 - pp), 1e-12) / MC_DRAWS)}


def w_ci(chi2: float, df: int, n: int, level: float = 0.95) -> list[float]:
    """CI of Cohen's w: lambda such that the observed chi2 is at the upper / lower (1-level)/2
    tail of the noncentral chi-square, w = sqrt(lambda / N) (0 when even lambda = 0 fits)."""
    from scipy import optimize

    a = (1 - level) / 2

    def solve(f) -> float:
        hi = max(10.0, 4 * chi2 + 50)
        if f(0.0) <= 0:
            return 0.0
        return optimize.brentq(f, 0.0, hi)

    lam_lo = solve(lambda lam: a - sps.ncx2.sf(chi2, df, lam) if lam > 0 else a - sps.chi2.sf(chi2, df))
    lam_hi = solve(lambda lam: (sps.ncx2.cdf(chi2, df, lam) if lam > 0 else sps.chi2.cdf(chi2, df)) - a)
    top = math.sqrt(df)   # the largest w there is (everyone choosing one of df + 1 options)
    return [min(top, math.sqrt(lam_lo / n)), min(top, math.sqrt(lam_hi / n))]


def tests(table: pd.DataFrame, conditions: Sequence[str], names: dict[str, str],
          seed: int = 0) -> list[TestResult]:
    """The preference tests: chi-square goodness of fit (Cohen's w with its CI) and the exact multinomial
    test, both against equal preference; not run without a preference or with fewer than 2 conditions."""
    cnt = counts(table, conditions)
    obs = np.array([cnt[c] for c in conditions])
    n, k = int(obs.sum()), len(obs)
    det = {"counts": {names.get(c, c): cnt[c] for c in conditions},
           "expected_each": n / k if n else None,
           "no_preference": sorted(set(table["participant"]) -
                                   set(table.loc[table["preference"].notna(), "participant"]))}
    chi = TestResult(name="preference: chi-square goodness of fit (equal preference)",
                     test="chisquare", measure="preference", n=n, df=k - 1,
                     effect_size_name="Cohen's w", details=dict(det))
    exact = TestResult(name="preference: exact multinomial test (equal preference)",
                       test="exact_multinomial", measure="preference", n=n, df=None,
                       effect_size_name="Cohen's w", details=dict(det))
    if n < 1 or k < 2:
        chi.note = exact.note = ("no participant gave a preference" if n < 1 else
                                 "a preference test needs at least 2 conditions")
        return [chi, exact]
    r = sps.chisquare(obs)
    w = math.sqrt(r.statistic / n)
    chi.statistic, chi.p_value, chi.effect_size = float(r.statistic), float(r.pvalue), w
    chi.details["cramers_v"] = w / math.sqrt(k - 1)
    chi.ci95 = w_ci(float(r.statistic), k - 1, n)
    chi.ci95_of = ("Cohen's w, sqrt(lambda / N) at the ends of the CI of the noncentrality lambda "
                   "found by inverting the noncentral chi-square (Smithson 2003); capped at sqrt(k - 1), the "
                   "largest w possible")
    if n / k < 5:
        chi.note = (f"expected count {n / k:.2g} per condition is below 5: the chi-square p value is "
                    "approximate; see the exact multinomial test")
    ex = exact_multinomial(obs, seed=seed)
    exact.statistic, exact.p_value, exact.effect_size = float(r.statistic), ex["p_probability"], w
    exact.details.update(ex)
    exact.note = ("statistic is the chi-square statistic; p sums the probabilities of all outcomes "
                  "no more likely than the one observed")
    if not ex["method"].startswith("exact"):
        exact.note += f"; {ex['method']} (Monte Carlo SE of p {ex['mc_se']:.1g})"
    return [chi, exact]
