"""Order and carry-over: is the condition effect a position effect in disguise?

- `mixed_model`: statsmodels MixedLM `measure ~ C(condition) + C(position)` with a random
  intercept per participant, beside the same model without position, so the condition effect
  is shown with and without position (REML; Wald tests of each term);
- `position_breakdown`: n, mean, SD, median of the measure per position;
- `confound`: the condition x task cell counts: when every participant teaches the tasks in
  the same order (as in the paper), task and position are the same factor, and the condition
  effect cannot be told apart from the task effect beyond what counterbalancing gives.
"""

from __future__ import annotations

import warnings
from typing import Any, Sequence

import numpy as np
import pandas as pd


MAX_MIXED_PARTICIPANTS = 500     # statsmodels fits participant by participant in Python


def _long(table: pd.DataFrame, measure: str, conditions: Sequence[str]) -> pd.DataFrame:
    d = table[table["condition"].isin(conditions)][["participant", "condition", "position", measure]]
    d = d.dropna()
    d = d.rename(columns={measure: "y"})
    d["y"] = d["y"].astype(float)
    d["position"] = d["position"].astype(int)
    d["condition"] = pd.Categorical(d["condition"], categories=list(conditions))
    return d


def mixed_model(table: pd.DataFrame, measure: str, conditions: Sequence[str]) -> dict[str, Any]:
    """Both models' condition coefficients (vs the first condition), SEs, p, and a Wald test."""
    import statsmodels.formula.api as smf

    d = _long(table, measure, conditions)
    out: dict[str, Any] = {"measure": measure, "n_observations": int(len(d)),
                           "n_participants": int(d["participant"].nunique()),
                           "reference": conditions[0], "models": {}}
    people = d["participant"].unique()
    if len(people) > MAX_MIXED_PARTICIPANTS:
        # statsmodels' MixedLM works participant by participant in Python (minutes for 10,000)
        keep = np.random.default_rng(0).choice(people, MAX_MIXED_PARTICIPANTS, replace=False)
        d = d[d["participant"].isin(set(keep))]
        out["subsample"] = (f"fitted on {MAX_MIXED_PARTICIPANTS:,} of {len(people):,} participants "
                            "drawn at random (seed 0)")
    if d["participant"].nunique() < 3 or d["y"].std() == 0:
        out["note"] = "needs at least 3 participants and varying values"
        return out
    for label, formula in (("condition", "y ~ C(condition)"),
                           ("condition + position", "y ~ C(condition) + C(position)")):
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                fit = smf.mixedlm(formula, d, groups=d["participant"]).fit(reml=True)
        except Exception as e:  # noqa: BLE001 - a model that cannot be fitted is reported as such
            out["models"][label] = {"note": f"could not be fitted: {type(e).__name__}: {e}"}
            continue
        if not fit.converged:
            # a model that did not converge has no trustworthy SEs: no p values, no CIs, the reason
            out["models"][label] = {"formula": formula + " + (1 | participant)", "converged": False,
                                    "estimates": {k: float(v) for k, v in fit.fe_params.items()},
                                    "note": "did not converge (" + _why(fit, caught) + "): its "
                                            "estimates are shown without p values or CIs"}
            continue
        coefs = {}
        for name, val in fit.fe_params.items():
            coefs[name] = {"estimate": float(val), "se": float(fit.bse[name]),
                           "p": float(fit.pvalues[name]),
                           "ci95": [float(v) for v in fit.conf_int().loc[name]]}
        wald = {}
        for term in ("C(condition)", "C(position)"):
            cols = [c for c in fit.fe_params.index if c.startswith(term)]
            if not cols:
                continue
            names = list(fit.params.index)      # fixed effects, then the variance parameter(s)
            r = np.zeros((len(cols), len(names)))
            for i, c in enumerate(cols):
                r[i, names.index(c)] = 1
            try:
                w = fit.wald_test(r, scalar=True)
                wald[term] = {"chi2": float(w.statistic), "df": len(cols), "p": float(w.pvalue)}
            except Exception:  # noqa: BLE001
                pass
        boundary = [str(w.message).split("\n")[0] for w in caught if "boundary" in str(w.message)]
        out["models"][label] = {"formula": formula + " + (1 | participant)", "coefficients": coefs,
                                "note": boundary[0] if boundary else "",
                                "wald": wald, "converged": bool(fit.converged),
                                "participant_variance": float(fit.cov_re.iloc[0, 0]),
                                "residual_variance": float(fit.scale)}
    return out


def _why(fit, caught) -> str:
    """The reason a fit failed, from statsmodels' own warnings (ConvergenceWarning and kin)."""
    msgs = list(dict.fromkeys(str(w.message).split("\n")[0].strip() for w in caught
                              if "Convergence" in type(w.message).__name__ or "converge" in str(w.message)
                              or "boundary" in str(w.message) or "Hessian" in str(w.message)))
    return "; ".join(msgs) or "the optimiser stopped without converging"


def position_breakdown(table: pd.DataFrame, measure: str) -> list[dict]:
    """`measure` by position in the order (1, 2, ...): n, mean, SD (None for one value) and median per position."""
    d = table.dropna(subset=[measure, "position"])
    out = []
    for pos, g in d.groupby("position"):
        v = g[measure].astype(float)
        out.append({"position": int(pos), "n": int(len(v)), "mean": float(v.mean()),
                    "sd": float(v.std(ddof=1)) if len(v) > 1 else None,
                    "median": float(v.median())})
    return out


def confound(table: pd.DataFrame, conditions: Sequence[str], tasks: Sequence[str]) -> dict[str, Any]:
    """condition x task (and x position) cell counts, and whether task and position coincide."""
    d = table.dropna(subset=["task"])
    ct = pd.crosstab(d["condition"], d["task"]).reindex(index=list(conditions), fill_value=0)
    ct = ct.reindex(columns=[t for t in tasks if t in ct.columns] +
                    [t for t in ct.columns if t not in tasks], fill_value=0)
    by_pos = d.dropna(subset=["position"]).groupby("task")["position"].nunique()
    fixed = bool(len(by_pos) and (by_pos == 1).all())
    cells = ct.to_numpy()
    return {"cells": {c: {t: int(ct.loc[c, t]) for t in ct.columns} for c in ct.index},
            "min_cell": int(cells.min()) if cells.size else 0,
            "max_cell": int(cells.max()) if cells.size else 0,
            "task_is_position": fixed}
