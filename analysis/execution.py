"""Planning success against executed task success across the study's skills (issue 21).

The paper expected a skill's planning success to "correlate with" the success of executing the
action (Sec. VI-D). With the physics measure (`ckf.world`: each plan executed in the task's
physical world) both are counted per skill in the same 15 test environments, so the hypothesis
can be tested: Spearman's rank correlation between the two counts across the study's final
skills, with a 95 % interval from Fisher's z with the Fieller-Hartley-Pearson variance
1.06 / (n - 3) (the usual interval for Spearman's rho; n >= 5), and the table of both.

Also here: how often the fast kinematic check (`kinematic_done`, used for live feedback) agrees
with the physics verdict, over every (skill, environment) cell where both ran: the agreement
and Cohen's kappa.

`analyze(env_rows)` takes the report's per skill x environment rows (analysis.robustness'
`RobustnessRun.environments`) and returns a JSON-able dict (None when physics did not run);
`blocks(result, design)` the report's blocks for it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

#: fewest skills a correlation is reported for (the interval needs n - 3 > 0; 5 keeps it finite)
MIN_SKILLS = 5


def skill_table(env_rows: pd.DataFrame) -> pd.DataFrame:
    """One row per evaluated final skill: participant, condition, task, environments, planned,
    physics (task done in physics), kinematic (the kinematic check's count)."""
    cols = ["participant", "condition", "task", "environments", "planned", "physics", "kinematic"]
    if env_rows is None or not len(env_rows) or "physics_done" not in env_rows:
        return pd.DataFrame(columns=cols)
    rows = env_rows[env_rows.get("which", "final") == "final"] if "which" in env_rows else env_rows
    out = []
    for (pid, cond, task, h), g in rows.groupby(["participant", "condition", "task", "skill_hash"], sort=False):
        if g["physics_done"].isna().any():
            continue
        kin = g["kinematic_done"] if "kinematic_done" in g else pd.Series([np.nan] * len(g))
        out.append({"participant": pid, "condition": cond, "task": task, "environments": len(g),
                    "planned": int(g["success"].astype(bool).sum()),
                    "physics": int(g["physics_done"].astype(bool).sum()),
                    "kinematic": int(kin.astype(bool).sum()) if kin.notna().all() else None})
    return pd.DataFrame(out, columns=cols)


def spearman(x: Any, y: Any) -> dict[str, Any]:
    """Spearman's rho of x and y with its 95 % interval (Fisher z, variance 1.06 / (n - 3)) and
    the two-sided p value of scipy's test; rho None when either is constant."""
    from scipy import stats

    x, y = np.asarray(x, float), np.asarray(y, float)
    n = int(len(x))
    out: dict[str, Any] = {"test": "spearman", "n": n, "rho": None, "ci95": None, "p_value": None, "note": ""}
    if n < MIN_SKILLS:
        out["note"] = f"only {n} skill(s) with both counts; at least {MIN_SKILLS} are needed"
        return out
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        which = "planning successes" if np.ptp(x) == 0 else "physics task successes"
        out["note"] = f"the {which} are the same for every skill: no rank correlation"
        return out
    r = stats.spearmanr(x, y)
    rho = float(r.statistic)
    out["rho"], out["p_value"] = rho, float(r.pvalue)
    z = math.atanh(max(-0.999999, min(0.999999, rho)))
    half = 1.959963984540054 * math.sqrt(1.06 / (n - 3))
    out["ci95"] = [math.tanh(z - half), math.tanh(z + half)]
    return out


def agreement(env_rows: pd.DataFrame) -> dict[str, Any] | None:
    """Kinematic vs physics verdicts over the cells where both ran (planned or not)."""
    if env_rows is None or not len(env_rows) or not {"physics_done", "kinematic_done"} <= set(env_rows):
        return None
    both = env_rows.dropna(subset=["physics_done", "kinematic_done"])
    if not len(both):
        return None
    k = both["kinematic_done"].astype(bool).to_numpy()
    p = both["physics_done"].astype(bool).to_numpy()
    n = int(len(k))
    agree = int((k == p).sum())
    po = agree / n
    pe = k.mean() * p.mean() + (1 - k.mean()) * (1 - p.mean())
    kappa = None if pe >= 1 else float((po - pe) / (1 - pe))
    return {"cells": n, "agree": agree, "kappa": kappa,
            "kinematic_only": int((k & ~p).sum()), "physics_only": int((~k & p).sum()),
            "both": int((k & p).sum()), "neither": int((~k & ~p).sum())}


def analyze(env_rows: pd.DataFrame) -> dict[str, Any] | None:
    """The correlation, the per-skill table and the agreement; None when physics did not run."""
    t = skill_table(env_rows)
    agree = agreement(env_rows)
    if not len(t) and agree is None:
        return None
    return {"spearman": spearman(t["planned"], t["physics"]), "skills": t.to_dict("records"),
            "agreement": agree}


def blocks(result: dict[str, Any] | None, design: Any = None) -> list:
    """The report section (blocks as analysis.report renders them)."""
    if not result:
        return []
    from analysis import apa

    b: list = [("h2", "Planning success and executed task success")]
    s = result["spearman"]
    if s["rho"] is None:
        b.append(("p", f"Spearman's rank correlation between planning successes and physics task "
                       f"successes per skill: not computed ({s['note']})."))
    else:
        b.append(("p", f"The paper expected planning success to correlate with the success of executing the "
                       f"action (Sec. VI-D). Across the study's {s['n']} final skills, planning successes and "
                       f"task successes in physics (each plan executed in the task's physical world, in the same "
                       f"test environments): Spearman's rho = {apa.bounded(s['rho'])}"
                       f"{apa.ci(s['ci95'], apa.bounded)}, {apa.p(s['p_value'])} (95 % interval from Fisher's z "
                       f"with variance 1.06 / (n - 3))."))
    a = result.get("agreement")
    if a:
        b.append(("p", f"The kinematic check (live feedback's fast verdict) agrees with the physics verdict in "
                       f"{a['agree']} of {a['cells']} skill x environment cells ({100 * a['agree'] / a['cells']:.0f} %"
                       f"; Cohen's kappa = {apa.bounded(a['kappa'])}): it passes {a['kinematic_only']} that fail in "
                       f"physics and fails {a['physics_only']} that pass."))
    t = pd.DataFrame(result["skills"])
    if len(t):
        if design is not None and hasattr(design, "cname"):
            t["condition"] = t["condition"].map(design.cname)
        t = t.rename(columns={"participant": "Participant", "condition": "Condition", "task": "Task",
                              "environments": "Environments", "planned": "Plans",
                              "physics": "Does the task (physics)", "kinematic": "Kinematic check"})
        b.append(("table", t))
    return b
