"""The paper's two robustness tables, computed from the tidy table.

Table I: one row per participant: the mode order (e.g. `G-KG-K`) and planning successes out of
the environments tried per mode (e.g. `7/15`); then Average, Standard Deviation (sample SD,
ddof=1) and Total rows. Table II: success percentage by skill (platter, pour, box) x mode,
pooled over the participants who taught that skill with that mode.

Cells without a robustness result are "NA"; averages and SDs are over the cells that have one.
Columns follow the paper's order: GUI, Kinesthetic, K-GUI.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from analysis.load import MODE_NAMES, TABLE_ORDER, TASK_NAMES

NA = "NA"


def _fmt(x: float, digits: int = 1) -> str:
    if x is None or not math.isfinite(x):
        return NA
    return f"{x:.{digits}f}"


def _frac(s: float, t: float) -> str:
    if s is None or t is None or not (math.isfinite(s) and math.isfinite(t)):
        return NA
    return f"{s:g}/{t:g}"


def table1_numeric(table: pd.DataFrame) -> pd.DataFrame:
    """participant x mode: successes and totals (columns `<C>_successes`, `<C>_total`), order."""
    parts = sorted(table["participant"].unique(), key=_natural)
    out = pd.DataFrame(index=pd.Index(parts, name="participant"))
    out["order"] = table.groupby("participant")["order"].first().reindex(parts)
    for c in TABLE_ORDER:
        sub = table[table["condition"] == c].set_index("participant")
        out[f"{c}_successes"] = sub["env_successes"].reindex(parts).astype(float)
        out[f"{c}_total"] = sub["env_total"].reindex(parts).astype(float)
    return out


def table1(table: pd.DataFrame) -> pd.DataFrame:
    """Table I as display strings: Participant, Mode Order, GUI, Kinesthetic, K-GUI."""
    num = table1_numeric(table)
    rows = []
    for p, r in num.iterrows():
        row = {"Participant": p, "Mode Order": r["order"] or NA}
        for c in TABLE_ORDER:
            row[MODE_NAMES[c]] = _frac(r[f"{c}_successes"], r[f"{c}_total"])
        rows.append(row)
    avg = {"Participant": "Average", "Mode Order": NA}
    sd = {"Participant": "Standard Deviation", "Mode Order": NA}
    tot = {"Participant": "Total", "Mode Order": NA}
    for c in TABLE_ORDER:
        s = num[f"{c}_successes"].dropna()
        t = num.loc[s.index, f"{c}_total"]
        avg[MODE_NAMES[c]] = _fmt(s.mean()) if len(s) else NA
        sd[MODE_NAMES[c]] = _fmt(s.std(ddof=1)) if len(s) > 1 else NA
        tot[MODE_NAMES[c]] = _frac(s.sum(), t.sum()) if len(s) else NA
    rows += [avg, sd, tot]
    return pd.DataFrame(rows, columns=["Participant", "Mode Order"] + [MODE_NAMES[c] for c in TABLE_ORDER])


def table2_numeric(table: pd.DataFrame) -> pd.DataFrame:
    """task x mode: pooled successes, totals, percent and the number of skills."""
    tasks = [t for t in TASK_NAMES if t in set(table["task"].dropna())]
    tasks += sorted(set(table["task"].dropna()) - set(tasks))
    rows = []
    ok = table.dropna(subset=["env_successes", "env_total"])
    for task in tasks:
        for c in TABLE_ORDER:
            sub = ok[(ok["task"] == task) & (ok["condition"] == c)]
            s, t = float(sub["env_successes"].sum()), float(sub["env_total"].sum())
            rows.append({"task": task, "condition": c, "skills": len(sub), "successes": s,
                         "total": t, "percent": 100 * s / t if t else math.nan})
    return pd.DataFrame(rows, columns=["task", "condition", "skills", "successes", "total", "percent"])


def table2(table: pd.DataFrame, with_counts: bool = False) -> pd.DataFrame:
    """Table II: Skill Type x (GUI, Kinesthetic, K-GUI) success percentages (1 decimal).

    `with_counts=True` gives display strings like `56.7% (17/30)`.
    """
    num = table2_numeric(table)
    rows = []
    for task, g in num.groupby("task", sort=False):
        row = {"Skill Type": TASK_NAMES.get(task, task)}
        for _, r in g.iterrows():
            name = MODE_NAMES[r["condition"]]
            if with_counts:
                row[name] = (f"{r['percent']:.1f}% ({r['successes']:g}/{r['total']:g})"
                             if r["total"] else NA)
            else:
                row[name] = round(float(r["percent"]), 1) if r["total"] else np.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=["Skill Type"] + [MODE_NAMES[c] for c in TABLE_ORDER])


def _natural(s: str):
    import re
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(s))]


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table (no tabulate dependency)."""
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for _, r in df.iterrows():
        cells = []
        for v in r.tolist():
            if isinstance(v, float):
                cells.append(NA if not math.isfinite(v) else f"{v:.1f}")
            else:
                cells.append(str(v).replace("|", "\\|"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
