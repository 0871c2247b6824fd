"""Tables I and II for any conditions and tasks, as display tables, count CSVs and LaTeX.

Table I: one row per participant: the condition order (e.g. `G-KG-K`) and successes out of
the environments tried per condition (e.g. `7/15`); then Average, Standard Deviation (sample
SD, ddof=1) and Total rows. Table II: success percentage by task x condition, pooled over the
participants who taught that task in that condition. When the results carry task-valid
successes (the skill plans *and* does the task), each condition gets a second column beside the
paper's planning success.

Columns follow the design's display order (the paper's profile: GUI, Kinesthetic, K-GUI) and
names; cells without a result are "NA"; averages and SDs are over the cells that have one.
`*_counts` frames keep the counts as integers (what table1.csv / table2.csv hold besides the
display strings), and `to_latex` writes a booktabs table.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd

from analysis.design import Design

NA = "NA"
TASK_SUFFIX = ", task-valid"


def _fmt(x: float, digits: int = 1) -> str:
    if x is None or not math.isfinite(x):
        return NA
    return f"{x:.{digits}f}"


def _frac(s, t) -> str:
    if s is None or t is None or pd.isna(s) or pd.isna(t):
        return NA
    return f"{int(s)}/{int(t)}"


def _has_task(table: pd.DataFrame) -> bool:
    return "env_task_successes" in table and bool(table["env_task_successes"].notna().any())


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(s))]


def order_header(design: Design) -> str:
    """Table I's order column heading: the paper's 'Mode Order' under its profile, else 'Condition Order'."""
    return "Mode Order" if design.profile.name == "kurenkov2015" else "Condition Order"


def table1_numeric(table: pd.DataFrame, design: Design) -> pd.DataFrame:
    """participant x condition counts (`<id>_successes`, `<id>_total`, `<id>_task_successes`), integers."""
    parts = sorted(table["participant"].unique(), key=_natural)
    out = pd.DataFrame(index=pd.Index(parts, name="participant"))
    out["order"] = table.groupby("participant")["order"].first().reindex(parts)
    task = _has_task(table)
    for c in design.display_order:
        sub = table[table["condition"] == c].set_index("participant")
        out[f"{c}_successes"] = sub["env_successes"].reindex(parts).astype("Float64").astype("Int64")
        out[f"{c}_total"] = sub["env_total"].reindex(parts).astype("Float64").astype("Int64")
        if task:
            out[f"{c}_task_successes"] = (sub["env_task_successes"].reindex(parts)
                                          .astype("Float64").astype("Int64"))
    return out


def table1(table: pd.DataFrame, design: Design) -> pd.DataFrame:
    """Table I as display strings: Participant, order, one column per condition (and task-valid)."""
    num = table1_numeric(table, design)
    task = _has_task(table)
    oh = order_header(design)
    cols = []
    for c in design.display_order:
        cols.append((c, "successes", design.cname(c)))
        if task:
            cols.append((c, "task_successes", design.cname(c) + TASK_SUFFIX))
    rows = []
    for p, r in num.iterrows():
        row = {"Participant": p, oh: r["order"] or NA}
        for c, what, label in cols:
            row[label] = _frac(r[f"{c}_{what}"], r[f"{c}_total"])
        rows.append(row)
    avg = {"Participant": "Average", oh: NA}
    sd = {"Participant": "Standard Deviation", oh: NA}
    tot = {"Participant": "Total", oh: NA}
    for c, what, label in cols:
        s = num[f"{c}_{what}"].dropna().astype(float)
        t = num.loc[s.index, f"{c}_total"].astype(float)
        avg[label] = _fmt(s.mean()) if len(s) else NA
        sd[label] = _fmt(s.std(ddof=1)) if len(s) > 1 else NA
        tot[label] = _frac(s.sum(), t.sum()) if len(s) else NA
    rows += [avg, sd, tot]
    return pd.DataFrame(rows, columns=["Participant", oh] + [label for _, _, label in cols])


def table2_numeric(table: pd.DataFrame, design: Design) -> pd.DataFrame:
    """task x condition: pooled successes (and task-valid), totals, percent, number of skills."""
    present = list(dict.fromkeys(table["task"].dropna()))
    tasks = [t for t in design.tasks if t in present] + [t for t in present if t not in design.tasks]
    ok = table.dropna(subset=["env_successes", "env_total"])
    task = _has_task(table)
    rows = []
    for tk in tasks:
        for c in design.display_order:
            sub = ok[(ok["task"] == tk) & (ok["condition"] == c)]
            s, t = int(sub["env_successes"].sum()), int(sub["env_total"].sum())
            row = {"task": tk, "condition": c, "skills": int(len(sub)), "successes": s, "total": t,
                   "percent": 100 * s / t if t else math.nan}
            if task:
                st = sub.dropna(subset=["env_task_successes"])
                ts, tt = int(st["env_task_successes"].sum()), int(st["env_total"].sum())
                row.update({"task_successes": ts, "task_total": tt,
                            "task_percent": 100 * ts / tt if tt else math.nan})
            rows.append(row)
    cols = ["task", "condition", "skills", "successes", "total", "percent"]
    if task:
        cols += ["task_successes", "task_total", "task_percent"]
    return pd.DataFrame(rows, columns=cols)


def _table2_rows(table: pd.DataFrame, design: Design, cells) -> tuple[str, list[dict], bool]:
    """Table II's rows, one per task: `cells(name, numeric_row, task)` gives a condition's columns."""
    num = table2_numeric(table, design)
    task = "task_percent" in num
    head = "Skill Type" if design.profile.name == "kurenkov2015" else "Task"
    rows = []
    for tk, g in num.groupby("task", sort=False):
        row = {head: design.task_name(tk)}
        for _, r in g.iterrows():
            row.update(cells(design.cname(r["condition"]), r, task))
        rows.append(row)
    return head, rows, task


def _pct(r, pre: str = ""):
    return round(float(r[f"{pre}percent"]), 1) if r[f"{pre}total"] else np.nan


def table2(table: pd.DataFrame, design: Design, with_counts: bool = False) -> pd.DataFrame:
    """Table II: task x condition success percentages (1 decimal); `with_counts`: `56.7% (17/30)`."""
    def cells(name, r, task):
        out = {}
        for pre, label in (("", name), ("task_", name + TASK_SUFFIX)) if task else (("", name),):
            pct, s, t = r[f"{pre}percent"], r[f"{pre}successes"], r[f"{pre}total"]
            out[label] = ((f"{pct:.1f}% ({int(s)}/{int(t)})" if t else NA) if with_counts
                          else _pct(r, pre))
        return out

    head, rows, task = _table2_rows(table, design, cells)
    labels = []
    for c in design.display_order:
        labels.append(design.cname(c))
        if task:
            labels.append(design.cname(c) + TASK_SUFFIX)
    return pd.DataFrame(rows, columns=[head] + labels)


def table2_counts(table: pd.DataFrame, design: Design) -> pd.DataFrame:
    """Table II as table2.csv writes it: per condition the percent, then integer counts beside it."""
    def cells(name, r, task):
        out = {name: _pct(r), f"{name} successes": int(r["successes"]), f"{name} total": int(r["total"]),
               f"{name} skills": int(r["skills"])}
        if task:
            out[name + TASK_SUFFIX] = _pct(r, "task_")
            out[f"{name} task-valid successes"] = int(r["task_successes"])
        return out

    return pd.DataFrame(_table2_rows(table, design, cells)[1])


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table (no tabulate dependency)."""
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for _, r in df.iterrows():
        cells = []
        for v in r.tolist():
            if isinstance(v, float):
                cells.append(NA if not math.isfinite(v) else f"{v:.1f}")
            elif v is None or v is pd.NA:
                cells.append(NA)
            else:
                cells.append(str(v).replace("|", "\\|"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


_LATEX_ESCAPE = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
                 "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "\\": r"\textbackslash{}"}


def _tex(v) -> str:
    if isinstance(v, float):
        v = NA if not math.isfinite(v) else f"{v:.1f}"
    return "".join(_LATEX_ESCAPE.get(ch, ch) for ch in str(v))


#: a table's own number at the start of a title ("Table I: ", "Table 2. "): LaTeX numbers tables itself
_TABLE_NUMBER = re.compile(r"^\s*table\s+([ivxlc]+|\d+)\s*[:.\-–]\s*", re.IGNORECASE)
#: a cell a numeric column may hold: 7/15, 56.7, 56.7% (17/30), -1.0, NA, empty
_NUMERIC_CELL = re.compile(r"^(NA|-?\d+(\.\d+)?(/\d+)?%?( \(\d+/\d+\))?)?$")


def latex_caption(title: str) -> str:
    """A title as a LaTeX caption: without its own "Table I:" (\\caption numbers the table)."""
    rest = _TABLE_NUMBER.sub("", title, count=1)
    return rest[:1].upper() + rest[1:] if rest != title else title


def _numeric_column(values) -> bool:
    cells = [NA if (isinstance(v, float) and not math.isfinite(v)) or v is None or v is pd.NA
             else (f"{v:.1f}" if isinstance(v, float) else str(v)) for v in values]
    return any(c != NA for c in cells) and all(_NUMERIC_CELL.match(c) for c in cells)


def column_spec(df: pd.DataFrame) -> str:
    """'l' for text columns, 'r' for numeric ones (counts, fractions, percents: right-aligned,
    so their digits line up: every cell of a column has the same decimals)."""
    return "".join("r" if _numeric_column(df[c].tolist()) else "l" for c in df.columns)


def to_latex(df: pd.DataFrame, caption: str, label: str, summary_rows: int = 0) -> str:
    """A booktabs table (needs \\usepackage{booktabs}); a \\midrule before the last summary rows.

    The caption is the title without its own "Table I:" (LaTeX's \\caption numbers the table);
    numeric columns are right-aligned, text columns left-aligned."""
    cols = list(df.columns)
    lines = [r"\begin{table}[t]", r"\centering", rf"\caption{{{_tex(latex_caption(caption))}}}",
             rf"\label{{{label}}}", rf"\begin{{tabular}}{{{column_spec(df)}}}", r"\toprule",
             " & ".join(_tex(c) for c in cols) + r" \\", r"\midrule"]
    body = [" & ".join(_tex(v) for v in r) + r" \\" for r in df.itertuples(index=False)]
    if summary_rows and len(body) > summary_rows:
        body.insert(len(body) - summary_rows, r"\midrule")
    lines += body + [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"
