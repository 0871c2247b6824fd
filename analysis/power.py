"""Power of each primary test at each N, estimated from a pilot: `study power PILOT --n 6,10,20`.

For every test the pilot's analysis plan names as primary, power at N participants is the
fraction of simulated studies of N whose test rejects at the plan's alpha, by two models of the
next study:
- `resample`: N participants drawn with replacement from the pilot's (complete-case)
  participants, each bringing their whole row of conditions (so the within-participant
  correlation is the pilot's);
- `parametric`: N participants from a multivariate normal with the pilot's condition means and
  covariance (rounded and clipped to the scale for Likert items and counts);
- for the preference: `resample` (multinomial draws from the pilot's proportions) and `exact`
  (every multinomial outcome of N enumerated: no simulation error).
Every simulated test is one vectorised array computation over all simulations (no loop of test
calls). Monte Carlo 95 % CIs are Wilson intervals of the rejection fraction. The smallest N
reaching the target power (80 %) is searched over every integer N from 2 to the largest asked
for, and every one of them is a row of the result (`requested` flags the N asked for).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps

from analysis.design import Design, Measure
from analysis.load import AnalysisInputError, complete_cases
from analysis.preference import compositions
from analysis.estimates import wilson_ci
from analysis.within import friedman_statistic

N_SIMS = 2000
TARGET = 0.8
MAX_EXACT_OUTCOMES = 3_000_000


@dataclasses.dataclass
class PowerRow:
    """The power of one test of one measure at N participants by one method, with its Monte Carlo 95 % CI."""

    measure: str
    test: str
    n: int
    power: float
    ci_low: float
    ci_high: float
    method: str
    requested: bool = False      # one of the N asked for (--n); the others fill in every N from 2


# ---------------------------------------------------------------------------------------------
# p values of many simulated studies at once: arrays (sims, n, k) -> (sims,)
# ---------------------------------------------------------------------------------------------
def p_friedman(x: np.ndarray) -> np.ndarray:
    """The Friedman test's p of each simulated study: x is (sims, n, k) -> (sims,), 1.0 where undefined."""
    q = friedman_statistic(x)
    return np.where(np.isfinite(q), sps.chi2.sf(q, x.shape[-1] - 1), 1.0)


def p_anova_gg(x: np.ndarray) -> np.ndarray:
    """Repeated-measures ANOVA, Greenhouse-Geisser corrected (as the report's primary p)."""
    s, n, k = x.shape
    gm = x.mean(axis=(1, 2), keepdims=True)
    cm = x.mean(axis=1, keepdims=True)
    sm = x.mean(axis=2, keepdims=True)
    ss_c = n * ((cm - gm) ** 2).sum(axis=(1, 2))
    ss_e = ((x - cm - sm + gm) ** 2).sum(axis=(1, 2))
    df1, df2 = k - 1, (n - 1) * (k - 1)
    with np.errstate(all="ignore"):
        f = (ss_c / df1) / (ss_e / df2)
        h = np.zeros((k, k - 1))
        for j in range(1, k):
            h[:j, j - 1] = 1
            h[j, j - 1] = -j
            h[:, j - 1] /= np.linalg.norm(h[:, j - 1])
        y = x @ h
        y = y - y.mean(axis=1, keepdims=True)
        cov = np.einsum("sni,snj->sij", y, y) / (n - 1)
        tr = np.trace(cov, axis1=1, axis2=2)
        tr2 = np.einsum("sij,sji->s", cov, cov)
        eps = np.clip(tr ** 2 / ((k - 1) * tr2), 1 / (k - 1), 1.0)
        p = sps.f.sf(f, eps * df1, eps * df2)
    return np.where(np.isfinite(p), p, 1.0)


def p_wilcoxon(x: np.ndarray) -> np.ndarray:
    """The Wilcoxon signed-rank p of each simulated study, exactly as the report's test
    (scipy.stats.wilcoxon, method "auto") gets it for that study alone: the exact null without
    ties or zeros, the exact permutation null (all 2^n sign flips) with ties or zeros up to
    n = 13, else the normal approximation.

    Why not one batched scipy call: scipy picks the method for the whole batch (one tied study
    moves every study above n = 13 to the approximation), and its permutation test enumerates
    the flips study by study (0.1-0.7 s a study at n = 10-13: hours for `study power`). For those
    studies the null is counted here instead (`_tied_exact_p`: the distribution of the sum of
    positive midranks, the same statistic and two-sided rule as scipy's permutation_test);
    tests/test_power.py checks it against scipy's own p on random tied data."""
    d = x[..., 0] - x[..., 1]
    out = np.ones(len(d))
    ok = (d != 0).sum(axis=1) >= 1
    if not ok.any():
        return out
    d = d[ok]
    n = d.shape[1]
    a = np.abs(d)
    a[d == 0] = np.nan
    r = sps.rankdata(a, axis=1, nan_policy="omit")
    signed = np.where(np.isnan(r), 0.0, np.sign(d) * r)
    mags = np.sort(np.abs(signed), axis=1)
    tied = (mags == 0).any(axis=1) | (np.diff(mags, axis=1) == 0).any(axis=1)
    p = np.ones(len(d))
    if (~tied).any():
        with np.errstate(all="ignore"):
            p[~tied] = sps.wilcoxon(d[~tied], axis=1).pvalue
    if tied.any():
        if n <= 13:
            p[tied] = _tied_exact_p(signed[tied])
        else:
            with np.errstate(all="ignore"):
                p[tied] = sps.wilcoxon(d[tied], axis=1).pvalue
    out[ok] = np.where(np.isfinite(p), p, 1.0)
    return out


def _tied_exact_p(signed: np.ndarray) -> np.ndarray:
    """Two-sided exact p of the signed-rank statistic (sum of positive midranks) under all sign
    flips, per row of signed midranks (0 for a zero difference, which no flip changes)."""
    twice = np.rint(2 * np.abs(signed)).astype(int)       # midranks are halves: 2r is whole
    stat = np.where(signed > 0, twice, 0).sum(axis=1)
    out = np.empty(len(signed))
    patterns, inv = np.unique(np.sort(twice, axis=1), axis=0, return_inverse=True)
    inv = inv.ravel()
    for k, w in enumerate(patterns):
        counts = np.zeros(int(w.sum()) + 1)
        counts[0] = 1.0
        for wi in w[w > 0]:                                # one more rank: with or without it
            counts[wi:] += counts[:-wi].copy()
        cdf = np.cumsum(counts) / counts.sum()
        sf = np.cumsum(counts[::-1])[::-1] / counts.sum()
        rows = inv == k
        s = stat[rows]
        out[rows] = np.clip(2 * np.minimum(cdf[s], sf[s]), 0.0, 1.0)
    return out


def p_ttest(x: np.ndarray) -> np.ndarray:
    """The paired t-test's two-sided p of each simulated study (two conditions): (sims, n, 2) -> (sims,)."""
    d = x[..., 0] - x[..., 1]
    n = d.shape[1]
    sd = d.std(axis=1, ddof=1)
    with np.errstate(all="ignore"):
        t = d.mean(axis=1) / (sd / math.sqrt(n))
        p = 2 * sps.t.sf(np.abs(t), n - 1)
    return np.where(np.isfinite(p), p, 1.0)


WITHIN_P = {"friedman": p_friedman, "anova_rm": p_anova_gg, "wilcoxon": p_wilcoxon,
            "ttest": p_ttest}


def p_chisquare_counts(counts: np.ndarray) -> np.ndarray:
    """The chi-square goodness-of-fit p (equal proportions) of each row of counts: (sims, k) -> (sims,)."""
    n = counts.sum(axis=1, keepdims=True)
    k = counts.shape[1]
    e = n / k
    chi = ((counts - e) ** 2 / e).sum(axis=1)
    return sps.chi2.sf(chi, k - 1)


def p_exact_counts(counts: np.ndarray) -> np.ndarray:
    """The exact multinomial p (probability ordering) of each row of counts, by a table of N's outcomes."""
    from scipy.special import gammaln

    n, k = int(counts[0].sum()), counts.shape[1]
    allx = compositions(n, k)
    lp = gammaln(n + 1) - gammaln(allx + 1).sum(axis=1) + n * math.log(1 / k)
    order = np.argsort(lp)
    cum = np.cumsum(np.exp(lp[order]))
    # p of an outcome = sum of the probabilities of outcomes no more likely (ties included)
    sorted_lp = lp[order]
    lpc = gammaln(n + 1) - gammaln(counts + 1).sum(axis=1) + n * math.log(1 / k)
    idx = np.searchsorted(sorted_lp, lpc + 1e-9, side="right") - 1
    return np.minimum(1.0, cum[idx])


# ---------------------------------------------------------------------------------------------
# Exact power where it can be computed
# ---------------------------------------------------------------------------------------------
def exact_chisquare_power(probs: Sequence[float], n: int, alpha: float = 0.05,
                          test: str = "chisquare") -> float:
    """Power of the equal-preference test at N = n by enumerating every multinomial outcome."""
    from scipy.special import gammaln

    p = np.asarray(probs, float) / np.sum(probs)
    k = len(p)
    if math.comb(n + k - 1, k - 1) > MAX_EXACT_OUTCOMES:
        return math.nan
    allx = compositions(n, k)
    with np.errstate(divide="ignore", invalid="ignore"):
        logp = np.log(p)
        term = np.where(allx > 0, allx * logp, 0.0)
    pmf = np.exp(gammaln(n + 1) - gammaln(allx + 1).sum(axis=1) + term.sum(axis=1))
    pv = p_chisquare_counts(allx) if test == "chisquare" else p_exact_counts(allx)
    return float(pmf[pv < alpha].sum())


# ---------------------------------------------------------------------------------------------
# Simulation
# ---------------------------------------------------------------------------------------------
def _clip_round(x: np.ndarray, m: Measure | None, total: float | None) -> np.ndarray:
    if m is not None and m.kind == "likert":
        return np.clip(np.round(x), m.low, m.high)
    if m is not None and m.kind == "count":
        return np.clip(np.round(x), 0, total if total else np.inf)
    if m is not None and m.kind == "score":
        return np.clip(x, m.low, m.high)
    if m is not None and m.kind == "time":
        return np.clip(x, 0, m.high if m.high else np.inf)
    return x


def within_power(wide: np.ndarray, test: str, ns: Sequence[int], alpha: float, method: str,
                 rng: np.random.Generator, n_sims: int = N_SIMS, measure: Measure | None = None,
                 total: float | None = None) -> dict[int, float]:
    """Power at each N in `ns` of a within-subject test (a key of WITHIN_P) from the pilot's
    (participants x conditions) array: the fraction of `n_sims` simulated studies with p < alpha.
    `method` "resample" draws the pilot's participants, "parametric" a multivariate normal."""
    pfun = WITHIN_P[test]
    out = {}
    mean, cov = wide.mean(axis=0), np.cov(wide, rowvar=False)
    for n in ns:
        if method == "resample":
            x = wide[rng.integers(0, len(wide), size=(n_sims, n))]
        else:
            x = rng.multivariate_normal(mean, cov, size=(n_sims, n), method="eigh")
            x = _clip_round(x, measure, total)
        out[n] = float((pfun(x) < alpha).mean())
    return out


def preference_power(counts: Sequence[int], test: str, ns: Sequence[int], alpha: float,
                     method: str, rng: np.random.Generator, n_sims: int = N_SIMS) -> dict[int, float]:
    """Power at each N in `ns` of the preference test (`test` "chisquare", else the exact multinomial)
    from the pilot's counts:
    `method` "exact" enumerates every outcome, "resample" simulates `n_sims` studies."""
    p = np.asarray(counts, float) / np.sum(counts)
    out = {}
    for n in ns:
        if method == "exact":
            out[n] = exact_chisquare_power(p, n, alpha, test)
            continue
        draws = rng.multinomial(n, p, size=n_sims).astype(float)
        pv = p_chisquare_counts(draws) if test == "chisquare" else p_exact_counts(draws)
        out[n] = float((pv < alpha).mean())
    return out


@dataclasses.dataclass
class PowerResult:
    """Every power row, the smallest N reaching the target per (measure, test, method), the N range searched
    and notes for the report."""

    rows: list[PowerRow]
    smallest_n: dict[tuple[str, str, str], int | None]     # (measure, test, method) -> N
    searched: tuple[int, int]
    notes: list[str]

    def frame(self) -> pd.DataFrame:
        """The rows as a DataFrame (measure, test, n, power, ci_low, ci_high, method, requested): power.csv."""
        return pd.DataFrame([dataclasses.asdict(r) for r in self.rows],
                            columns=["measure", "test", "n", "power", "ci_low", "ci_high", "method", "requested"])


#: the smallest study power.csv covers
MIN_N = 2


def level_power(wide: np.ndarray, test: str, sizes: dict[int, int], *args) -> dict[int, float]:
    """Power at each N of one level's within-subject test, the level having sizes[N] of the N
    participants (within_power at that size; under two participants: no test)."""
    per = within_power(wide, test, sorted({k for k in sizes.values() if k >= 2}), *args)
    return {n: per.get(k, 0.0) for n, k in sizes.items()}


def _curve(kind: str, args: tuple) -> dict[int, float]:
    """One power curve (a job for a worker process): preference_power, within_power or
    (independent groups) analysis.power_between.independent_power."""
    if kind in ("independent", "level"):
        from analysis.power_between import independent_power
        return (independent_power if kind == "independent" else level_power)(*args)
    return (preference_power if kind == "preference" else within_power)(*args)


def estimate(table: pd.DataFrame, design: Design, ns: Sequence[int], *, n_sims: int = N_SIMS,
             seed: int = 0, target: float = TARGET, has_column=lambda key: True,
             n_jobs: int = 1) -> PowerResult:
    """Power of every primary test of the design's plan at each N in `ns` (see module docstring).

    Each (test, method) curve draws from its own generator, seeded by (seed, its index), so the
    curves are the same whether they run one after another or in `n_jobs` processes."""
    from analysis import between, power_between

    plan = design.plan_or_default()
    ns = sorted(set(int(n) for n in ns))
    if not ns or ns[0] < 2:
        raise AnalysisInputError("--n: give participant numbers of at least 2, e.g. --n 6,10,20,30")
    lo, hi = MIN_N, ns[-1]
    grid = list(range(lo, hi + 1))    # every N from 2: power is saw-toothed in N, so "the smallest N"
    asked = set(ns)                   # can only be checked against every N (power.csv holds them all)
    notes: list[str] = []
    lay = between.layout(table, design)
    sizes: dict[int, list[int]] = {}
    if lay.kind == "between":         # independent groups: the analysis' own tests and default plan
        if not plan.declared:
            plan = design.default_plan(len(lay.groups))
        alloc, how = power_between.allocation(design, lay, hi)
        sizes = {n: [alloc[n - 1][g] for g, _ in lay.groups] for n in grid}
        shown = ", ".join(f"N={n}: " + " / ".join(f"{label} {alloc[n - 1][g]}" for g, label in lay.groups)
                          for n in ns)
        notes.append(f"independent groups ({lay.why}): N participants split {how} ({shown})")
    if lay.kind == "levels":          # each level's conditions tested within its participants
        alloc, how = power_between.allocation(design, lay, hi)
        shown = ", ".join(f"N={n}: " + " / ".join(f"{design.level_name(lv)} {alloc[n - 1][lv]}"
                                                  for lv, _ in lay.levels) for n in ns)
        notes.append(f"{lay.why}: each level's conditions are tested within its participants; N "
                     f"participants split {how} ({shown})")
    measures = {m.key: m for m in design.measures()}
    rows: list[PowerRow] = []
    smallest: dict[tuple[str, str, str], int | None] = {}
    missing = []
    jobs: list[tuple] = []      # (planned test, method, kind, args), in the plan's order
    for pt in plan.primary:
        if not has_column(pt.measure):
            notes.append(f"{pt.measure}: not in the pilot's data (no column); its primary test "
                         f"({pt.test}) is left out")
            continue
        if pt.measure == "preference":
            per = table.groupby("participant")["preference"].first().dropna()
            counts = [int((per == c).sum()) for c in design.ids]
            if sum(counts) < 2:
                missing.append("preference")
                continue
            for m in ("resample", "exact"):
                jobs.append((pt, m, "preference", (counts, pt.test, grid, pt.alpha, m,
                                                   np.random.default_rng([seed, len(jobs)]), n_sims)))
        else:
            if pt.measure not in table or not table[pt.measure].notna().any():
                missing.append(pt.measure)
                continue
            total = float(table["env_total"].max()) if pt.measure.startswith("env_") else None
            m = measures.get(pt.measure) or Measure(pt.measure, pt.measure, "count", 0, total)
            if lay.kind == "between":
                if pt.test not in power_between.P_INDEPENDENT:
                    notes.append(f"{pt.measure}: {pt.test} is not a test of independent groups; "
                                 "left out")
                    continue
                samples = [x for _, _, x in between._groups(table, pt.measure, lay)]
                small = [f"{label} has {len(x)}" for (_, label), x in zip(lay.groups, samples) if len(x) < 2]
                if small:
                    missing.append(f"{pt.measure} (needs 2 or more pilot participants in each group; "
                                   + ", ".join(small) + ")")
                    continue
                for meth in ("resample", "parametric"):
                    jobs.append((pt, meth, "independent", (
                        samples, pt.test, sizes, pt.alpha, meth, np.random.default_rng([seed, len(jobs)]),
                        n_sims, functools.partial(_clip_round, m=m, total=total))))
                continue
            if lay.kind == "levels":
                for lv, conds in lay.levels:
                    name = f"{pt.measure} [{design.level_name(lv)}]"
                    test = power_between.level_test(pt.test, len(conds))
                    sub = table[table[lay.column] == lv]
                    wide = complete_cases(sub, pt.measure, list(conds)).to_numpy(float)
                    if len(wide) < 2:
                        missing.append(f"{name} (needs 2 or more of the level's participants with each of "
                                       f"its conditions; has {len(wide)})")
                        continue
                    lpt = dataclasses.replace(pt, measure=name, test=test)
                    level_sizes = {n: alloc[n - 1][lv] for n in grid}
                    for meth in ("resample", "parametric"):
                        jobs.append((lpt, meth, "level", (wide, test, level_sizes, pt.alpha, meth,
                                                          np.random.default_rng([seed, len(jobs)]), n_sims,
                                                          m, total)))
                continue
            if pt.test not in WITHIN_P:
                notes.append(f"{pt.measure}: no power model for {pt.test}")
                continue
            ids = list(design.ids)
            wide = complete_cases(table, pt.measure, ids).to_numpy(float)
            if len(wide) < 2:
                missing.append(f"{pt.measure} (needs 2 or more participants with every condition; "
                               f"has {len(wide)})")
                continue
            for meth in ("resample", "parametric"):
                jobs.append((pt, meth, "within", (wide, pt.test, grid, pt.alpha, meth,
                                                  np.random.default_rng([seed, len(jobs)]), n_sims, m, total)))
            if np.linalg.matrix_rank(np.cov(wide, rowvar=False)) < wide.shape[1]:
                notes.append(f"{pt.measure}: the pilot's covariance is singular; the parametric "
                             "model draws on its non-degenerate directions only")
    if missing:
        raise AnalysisInputError("no pilot data for the primary test(s) of " + "; ".join(missing) +
                                 ". Fix: a pilot with these measures, or a protocol whose [analysis] "
                                 "plan names the measures the pilot has (--protocol)")
    if n_jobs > 1 and len(jobs) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(min(n_jobs, len(jobs)), mp_context=mp.get_context("fork")) as pool:
            curves = list(pool.map(_curve, [j[2] for j in jobs], [j[3] for j in jobs]))
    else:
        curves = [_curve(j[2], j[3]) for j in jobs]
    for (pt, meth, _, _), curve in zip(jobs, curves):
        for n in grid:
            pw = curve[n]
            cl = (pw, pw) if meth == "exact" else wilson_ci(round(pw * n_sims), n_sims)
            rows.append(PowerRow(pt.measure, pt.test, n, pw, cl[0], cl[1], meth, n in asked))
        smallest[(pt.measure, pt.test, meth)] = next((n for n in grid if curve[n] >= target), None)
    if not rows:
        raise AnalysisInputError("the analysis plan names no primary test to estimate power for")
    return PowerResult(rows, smallest, (lo, hi), notes)


def figure(result: PowerResult, out, target: float = TARGET) -> list:
    """power.png/.pdf/.svg: power against N per primary test, one line per method, MC CI bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.figures import FORMATS, RC

    df = result.frame()
    keys = list(dict.fromkeys(zip(df.measure, df.test)))
    styles = {"resample": "-o", "parametric": "--s", "exact": ":^"}
    from analysis.figures import _save, fit_legend

    with plt.rc_context(RC):
        fig, axes = plt.subplots(1, len(keys), figsize=(min(7.0, 2.4 * len(keys)) or 3.5, 2.8),
                                 squeeze=False, sharey=True, layout="constrained")
        for ax, (meas, test) in zip(axes[0], keys):
            sub = df[(df.measure == meas) & (df.test == test)]
            for meth, g in sub.groupby("method"):
                (line,) = ax.plot(g.n, g.power, styles.get(meth, "-o")[:-1], lw=1, label=meth)
                req = g[g.requested]         # markers at the N asked for; the line is every N
                ax.plot(req.n, req.power, styles.get(meth, "-o")[-1], ms=3, color=line.get_color())
                if meth != "exact":
                    ax.fill_between(g.n, g.ci_low, g.ci_high, alpha=0.2, color=line.get_color(), lw=0)
            ax.axhline(target, color="0.4", lw=0.6, ls="--")
            ax.set_title(f"{meas}\n{test}", fontsize=7)
            ax.set_xlabel("participants (N)")
            ax.set_ylim(0, 1.02)
            ax.set_xlim(left=max(0, int(df.n.min()) - 1))
            ax.grid(alpha=0.3, lw=0.5)
        axes[0][0].set_ylabel("power")
        fit_legend(fig, list(axes[0]))   # below the panels: never over a curve
        paths = _save(fig, out, "power", FORMATS)
    return paths
