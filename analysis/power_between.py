"""Power of the independent-groups tests (a between-subjects study), for `study power`.

A between-subjects study (analysis.between's "between" layout: each participant has one
condition, or one level) is analysed by Mann-Whitney U / Welch's t (two groups) or
Kruskal-Wallis / Welch's ANOVA (three or more), so its power is simulated with those tests, on
groups of the sizes the next study will have: N participants split across the groups as
`study schedule` assigns them (`allocation`; a design without a protocol: in turn, in the
groups' order). The next study's groups are drawn from the pilot's, group by group:
- `resample`: each group's participants drawn with replacement from that pilot group;
- `parametric`: a normal with the pilot group's mean and SD (rounded and clipped to the scale
  like the within-subject model).
Each p is the one the report's test gets for that study alone (`P_INDEPENDENT`, vectorised over
simulations; tests/test_power_between.py checks them against scipy, pingouin and statsmodels).
A group too small for the test (Welch needs two values per group) or a study whose values are
all equal is a test not run: it does not reject, as the report would not.
"""

from __future__ import annotations

import warnings
from collections import Counter
from typing import Callable, Sequence

import numpy as np
from scipy import stats as sps

from analysis.between import kruskal_h


def _all_equal(groups: list[np.ndarray]) -> np.ndarray:
    allv = np.concatenate(groups, axis=1)
    return np.ptp(allv, axis=1) == 0


def p_mannwhitney(groups: list[np.ndarray]) -> np.ndarray:
    """Mann-Whitney U's two-sided p of each simulated study, as the report's (scipy's
    mannwhitneyu, method "auto", via pingouin.mwu) gets it for that study alone: scipy decides
    exact or asymptotic for a whole batch at once (one tied study moves all to the
    approximation), so untied and tied studies are passed separately."""
    x, y = groups
    out = np.ones(len(x))
    if x.shape[1] < 1 or y.shape[1] < 1:
        return out
    allv = np.sort(np.concatenate([x, y], axis=1), axis=1)
    tied = (np.diff(allv, axis=1) == 0).any(axis=1)
    with np.errstate(all="ignore"):
        if (~tied).any():
            out[~tied] = sps.mannwhitneyu(x[~tied], y[~tied], alternative="two-sided", axis=1).pvalue
        if tied.any():
            out[tied] = sps.mannwhitneyu(x[tied], y[tied], alternative="two-sided", axis=1,
                                         method="asymptotic").pvalue
    out[_all_equal(groups)] = 1.0
    return np.where(np.isfinite(out), out, 1.0)


def p_welch_t(groups: list[np.ndarray]) -> np.ndarray:
    """Welch's t two-sided p of each simulated study (scipy.stats.ttest_ind, equal_var=False)."""
    x, y = groups
    if x.shape[1] < 2 or y.shape[1] < 2:
        return np.ones(len(x))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # "precision loss": near-equal values
        p = sps.ttest_ind(x, y, equal_var=False, axis=1).pvalue
    p = np.where(_all_equal(groups), 1.0, p)
    return np.where(np.isfinite(p), p, 1.0)


def p_kruskal(groups: list[np.ndarray]) -> np.ndarray:
    """Kruskal-Wallis p (tie-corrected H against chi-square, as scipy.stats.kruskal) of each study."""
    if any(g.shape[1] < 1 for g in groups):
        return np.ones(len(groups[0]))
    h = kruskal_h(groups)
    with np.errstate(all="ignore"):
        p = sps.chi2.sf(h, len(groups) - 1)
    return np.where(np.isfinite(p), p, 1.0)


def p_welch_anova(groups: list[np.ndarray]) -> np.ndarray:
    """Welch's one-way ANOVA p of each simulated study (the formula of pingouin.welch_anova)."""
    k = len(groups)
    if any(g.shape[1] < 2 for g in groups):
        return np.ones(len(groups[0]))
    n = np.array([g.shape[1] for g in groups], float)
    m = np.stack([g.mean(axis=1) for g in groups], axis=1)
    v = np.stack([g.var(axis=1, ddof=1) for g in groups], axis=1)
    with np.errstate(all="ignore"):
        w = n / v
        sw = w.sum(axis=1, keepdims=True)
        mw = (w * m).sum(axis=1, keepdims=True) / sw
        a = (w * (m - mw) ** 2).sum(axis=1) / (k - 1)
        lam = ((1 - w / sw) ** 2 / (n - 1)).sum(axis=1)
        f = a / (1 + 2 * (k - 2) * lam / (k ** 2 - 1))
        p = sps.f.sf(f, k - 1, (k ** 2 - 1) / (3 * lam))
    p = np.where(_all_equal(groups), 1.0, p)
    return np.where(np.isfinite(p), p, 1.0)


P_INDEPENDENT: dict[str, Callable[[list[np.ndarray]], np.ndarray]] = {
    "mannwhitney": p_mannwhitney, "welch_t": p_welch_t, "kruskal": p_kruskal,
    "welch_anova": p_welch_anova}


def allocation(design, lay, n_max: int) -> tuple[list[dict[str, int]], str]:
    """Group sizes for every N from 1 to n_max (item N-1: {group value: participants}) and, in
    words, how they were split: as `study schedule` assigns the protocol's participants (the
    level, hence the group, of each next participant), else in turn in the groups' order."""
    by_level = lay.kind == "levels" or lay.column == design.between
    groups = [lv for lv, _ in lay.levels] if lay.kind == "levels" else [g for g, _ in lay.groups]
    seq: list[str] | None = None
    how = "in turn across the groups, in their order (no protocol assigns them)"
    if design.protocol is not None and design.between:
        from study.protocol import protocol_from_dict
        from study.schedule import schedule

        proto = protocol_from_dict(design.protocol, design.name or "design", design.sha256)
        bt = proto.between
        if bt is not None and not bt.measured:
            slots = schedule(proto, n_max)
            level_cond = {lv.id: (lv.conditions or proto.condition_ids) for lv in bt.levels}
            seq = [s.level if by_level else level_cond[s.level][0] for s in slots]
            how = "as `study schedule` assigns the protocol's participants to its levels"
        elif bt is not None:
            how = (f"in turn across the groups (the {bt.factor} levels are measured, not assigned: "
                   "equal groups assumed)")
    if seq is None:
        seq = [groups[i % len(groups)] for i in range(n_max)]
    out, c = [], Counter()
    for g in seq:
        c[g] += 1
        out.append({k: c.get(k, 0) for k in groups})
    return out, how


#: the within-subject tests (analysis.power.WITHIN_P) and the numbers of conditions they apply to
_WITHIN_K = {"wilcoxon": (2, 2), "ttest": (2, 2), "friedman": (3, 99), "anova_rm": (2, 99)}


def level_test(planned: str, k: int) -> str:
    """The within-subject test of a level with k conditions of its own: the planned one when it
    applies to k conditions, else the default for k (Wilcoxon for two, Friedman for more), as the
    report tests each level's conditions within it (analysis.between.level_tests)."""
    lo, hi = _WITHIN_K.get(planned, (0, -1))
    if lo <= k <= hi:
        return planned
    return "wilcoxon" if k == 2 else "friedman"


def independent_power(samples: Sequence[np.ndarray], test: str, sizes: dict[int, Sequence[int]],
                      alpha: float, method: str, rng: np.random.Generator, n_sims: int,
                      clip: Callable[[np.ndarray], np.ndarray] = lambda x: x) -> dict[int, float]:
    """Power at each N (`sizes`: N -> participants per group) of an independent-groups test
    (a key of P_INDEPENDENT) from the pilot's values per group: the fraction of `n_sims`
    simulated studies with p < alpha. `clip` rounds parametric draws to the measure's scale."""
    pfun = P_INDEPENDENT[test]
    out = {}
    for n, per in sizes.items():
        draws = []
        for x, k in zip(samples, per):
            if method == "resample":
                draws.append(x[rng.integers(0, len(x), size=(n_sims, k))])
            else:
                draws.append(clip(rng.normal(x.mean(), x.std(ddof=1), size=(n_sims, k))))
        out[n] = float((pfun(draws) < alpha).mean())
    return out
