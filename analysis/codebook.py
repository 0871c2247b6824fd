"""What a data repository asks for beside the data: `codebook.csv` and `participants.csv`.

- `participants(table, design, stats, problems)`: one row per participant: condition order,
  between-subjects level, conditions with data, total teaching time, runs the limit ended,
  total robustness successes of environments tried, preference, the data problems found, and
  the tests each participant was left out of (and why: the problems);
- `codebook(frames)`: one row per column of every CSV the report writes: file, column, type,
  unit, the range observed (numbers: min to max; text: the distinct values, or how many), how
  many values are missing, and what the column is (its source). Columns are described by name
  (COLUMNS) or by the pattern a per-condition column follows (PATTERNS).
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pandas as pd

from analysis.design import TLX_SUBSCALES, Design

#: column -> (unit, description / source)
COLUMNS: dict[str, tuple[str, str]] = {
    "participant": ("", "participant id (the session's, or the CSV's)"),
    "condition": ("", "condition id from the protocol"),
    "mode": ("", "the condition's name in the protocol"),
    "position": ("", "position of the condition in the participant's order (1 = first)"),
    "order": ("", "the participant's condition order, ids joined by '-'"),
    "skill": ("", "the task taught in this condition (protocol task id)"),
    "task": ("", "the task taught in this condition (protocol task id)"),
    "teaching_time_s": ("s", "teaching time, pauses excluded; the limit itself when the limit ended the run (see locked)"),
    "locked": ("", "true when the teaching limit ended the run (its time is right-censored)"),
    "n_demonstrations": ("count", "kinesthetic demonstrations that ended with keyframes (not discarded)"),
    "n_keyframes": ("count", "c-keyframes in the final skill"),
    "n_gui_edits": ("count", "GUI edits of the skill"),
    "difficulty": ("Likert 1-7", "difficulty rating after the condition (survey answer)"),
    "preference": ("", "condition the participant would choose for another task (final survey; a condition id)"),
    "comments": ("", "free-text comments (surveys)"),
    "env_successes": ("count", "test environments where the final skill's execution was planned (robustness evaluator)"),
    "env_total": ("count", "test environments tried"),
    "pre_edit_env_successes": ("count", "the same for the skill before the GUI edits (K-GUI)"),
    "pre_edit_env_total": ("count", "test environments tried for the pre-edit skill"),
    "env_task_successes": ("count", "test environments where the skill plans and its execution does the task"),
    "pre_edit_env_task_successes": ("count", "the same for the pre-edit skill"),
    "skill_hash": ("", "content hash of the final skill (sha256 of its canonical JSON)"),
    "pre_edit_skill_hash": ("", "content hash of the pre-edit skill"),
    "source": ("", "where the row was read from (a participant's folder or the CSV)"),
    "tlx_overall": ("0-100", "raw NASA-TLX: unweighted mean of the six subscales"),
    "sus_score": ("0-100", "SUS score: (sum of odd items - 1 and 5 - even items) x 2.5"),
    "Participant": ("", "participant id, then the Average, Standard Deviation (sample) and Total rows"),
    "Mode Order": ("", "the participant's condition order"),
    "Condition Order": ("", "the participant's condition order"),
    "Skill Type": ("", "the task"),
    "Task": ("", "the task"),
    "n_conditions": ("count", "conditions with a row for this participant"),
    "total_teaching_time_s": ("s", "sum of the teaching times (censored times count as the limit)"),
    "n_locked": ("count", "runs the teaching limit ended"),
    "total_env_successes": ("count", "planning successes summed over the participant's skills"),
    "total_env_total": ("count", "test environments tried, summed over the participant's skills"),
    "problems": ("", "the data problems found for this participant (kind: message), '; '-separated"),
    "excluded_from": ("", "the tests this participant was left out of (complete cases)"),
    "environment": ("", "test environment id"),
    "success": ("", "the skill's execution was planned in this environment"),
    "failure_reason": ("", "why planning failed"),
    "failed_keyframe_number": ("", "the c-keyframe planning failed at, counted from 1"),
    "planning_time_s": ("s", "planning time in this environment"),
}
for _k in TLX_SUBSCALES:
    COLUMNS[f"tlx_{_k}"] = ("0-100", f"raw NASA-TLX {_k} subscale (survey answer)")
for _i in range(1, 11):
    COLUMNS[f"sus_{_i}"] = ("Likert 1-5", f"SUS item {_i} as answered (1 = strongly disagree); "
                                          f"{'odd: scored x - 1' if _i % 2 else 'even: scored 5 - x'}")

#: per-condition columns of the tables: (regex, unit, description)
PATTERNS: tuple[tuple[str, str, str], ...] = (
    (r"^(.+)_task_successes$", "count", "task-valid successes of condition {0}'s skill"),
    (r"^(.+)_successes$", "count", "planning successes of condition {0}'s skill"),
    (r"^(.+)_total$", "count", "test environments tried for condition {0}'s skill"),
    (r"^(.+) task-valid successes$", "count", "pooled task-valid successes, condition {0}"),
    (r"^(.+) successes$", "count", "pooled planning successes, condition {0}"),
    (r"^(.+) total$", "count", "pooled environments tried, condition {0}"),
    (r"^(.+) skills$", "count", "skills pooled, condition {0}"),
    (r"^(.+), task-valid$", "%", "task-valid success percentage, condition {0}"),
)

#: what each CSV is (file -> description), for the columns the patterns above do not name
FILES = {"tidy.csv": "one row per participant x condition",
         "table1.csv": "Table I: successes per participant and condition, as 'k/n'",
         "table1_counts.csv": "Table I as integers",
         "table2.csv": "Table II: pooled success by task and condition",
         "environments.csv": "one row per skill x test environment",
         "participants.csv": "one row per participant",
         "power.csv": "power per measure, test, N and method"}


#: the type of columns whose values may all be missing (a CSV cannot tell then)
TYPES = {"comments": "text", "skill_hash": "text", "pre_edit_skill_hash": "text", "preference": "text",
         "n_demonstrations": "integer", "n_keyframes": "integer", "n_gui_edits": "integer",
         "pre_edit_env_successes": "integer", "pre_edit_env_total": "integer",
         "env_task_successes": "integer", "pre_edit_env_task_successes": "integer", "locked": "boolean",
         "teaching_time_s": "number", "tlx_overall": "number", "sus_score": "number",
         "total_teaching_time_s": "number", "participant": "text"}


def _type(s: pd.Series) -> str:
    v = s.dropna()
    if str(s.name) in TYPES:
        return TYPES[str(s.name)]
    if not len(v):
        return "number"
    if pd.api.types.is_bool_dtype(s) or (len(v) and v.map(lambda x: isinstance(x, bool)).all()):
        return "boolean"
    if pd.api.types.is_integer_dtype(s):
        return "integer"
    if pd.api.types.is_numeric_dtype(s):
        x = pd.to_numeric(v, errors="coerce")
        return "integer" if len(x) and (x == x.round()).all() else "number"
    return "text"


def _range(s: pd.Series, kind: str) -> str:
    v = s.dropna()
    if not len(v):
        return "(all missing)"
    if kind in ("integer", "number"):
        x = pd.to_numeric(v, errors="coerce")
        fmt = (lambda a: f"{int(a)}") if kind == "integer" else (lambda a: f"{a:.4g}")
        return f"{fmt(x.min())} to {fmt(x.max())}"
    if kind == "boolean":
        return "true / false"
    vals = sorted({str(a) for a in v})
    return " | ".join(vals) if len(vals) <= 8 and max(map(len, vals)) <= 30 else f"{len(vals)} distinct values"


def describe_column(name: str, design: Design | None, what: str) -> tuple[str, str]:
    """(unit, description) of a tidy-table column for the codebook: a documented column, a condition
    name, an own instrument's column, a known pattern (e.g. tlx_*), else a pointer to docs/analysis.md."""
    if name in COLUMNS:
        return COLUMNS[name]
    if design is not None:
        names = {c.name: c.id for c in design.conditions} | {c.id: c.id for c in design.conditions}
        if name in names:
            return ("", f"{what}: condition {name}")
        own = own_column(name, design)
        if own is not None:
            return own
    for rx, unit, text in PATTERNS:
        m = re.match(rx, name)
        if m:
            return (unit, text.format(m.group(1)))
    return ("", f"{what}: column {name!r} (see docs/analysis.md)")


def own_column(name: str, design: Design) -> tuple[str, str] | None:
    """(unit, description) of a column of the protocol's own instruments (analysis.design.own_columns)."""
    for col, kind, inst in design.own_columns():
        if col != name:
            continue
        if kind == "score":
            rev = [q.id for q in inst.likert_items if q.reverse]
            return (f"{inst.likert_items[0].low}-{inst.likert_items[0].high}",
                    f"{inst.title}: score, the mean of {', '.join(q.id for q in inst.likert_items)}"
                    + (f" ({', '.join(rev)} reversed)" if rev else "") + " (the protocol's own instrument)")
        q = next(q for q in inst.questions if q.id == col)
        unit = {"likert": f"Likert {q.low}-{q.high}", "number": "number", "choice": "", "text": ""}[kind]
        extra = " (reverse-worded)" if q.reverse else (f"; options {', '.join(q.choices)}" if kind == "choice" else "")
        return (unit, f"{inst.title} ({inst.name}), {kind} item: {q.text}{extra}")
    return None


def codebook(frames: dict[str, pd.DataFrame], design: Design | None = None) -> pd.DataFrame:
    """Every column of every frame: file, column, type, unit, range, missing, description."""
    rows = []
    for fname, df in frames.items():
        for col in df.columns:
            kind = _type(df[col])
            unit, desc = describe_column(str(col), design, FILES.get(fname, fname))
            if fname == "table2.csv" and design is not None and str(col) in {c.name for c in design.conditions}:
                unit, desc = "%", f"pooled planning success percentage, condition {col}"
            rows.append({"file": fname, "column": str(col), "type": kind, "unit": unit,
                         "range": _range(df[col], kind), "missing": int(df[col].isna().sum()),
                         "n": int(len(df)), "description": desc})
    return pd.DataFrame(rows, columns=["file", "column", "type", "unit", "range", "missing", "n",
                                       "description"])


def participants(table: pd.DataFrame, design: Design, st: dict[str, Any], problems: list) -> pd.DataFrame:
    """One row per participant (see module docstring)."""
    from analysis.tables import _natural

    excluded: dict[str, list[str]] = {}
    for t in st.get("tests", []):
        for p in (t.get("details") or {}).get("excluded_participants") or []:
            excluded.setdefault(str(p), []).append(t["name"])
    probs: dict[str, list[str]] = {}
    for p in problems:
        if getattr(p, "participant", None):
            probs.setdefault(str(p.participant), []).append(f"{p.kind}: {p.message}"
                                                            + (f" ({p.condition})" if p.condition else ""))
    # each participant's rows by position, found once (a boolean mask per participant was
    # quadratic: 22 s of a 2,500-participant report); the values are those of the rows themselves
    pids = table["participant"].astype(str).to_numpy()
    rows_of = pd.Series(np.arange(len(table))).groupby(pids, sort=False).indices
    notna = {c: table[c].notna().to_numpy() for c in ("order", "preference", "env_successes")}
    between = design.between if design.between and design.between in table else None
    if between:
        notna[between] = table[between].notna().to_numpy()
    tt = pd.to_numeric(table["teaching_time_s"], errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    locked = ((table["locked"] == True).fillna(False).to_numpy(dtype=bool)  # noqa: E712
              if "locked" in table else None)
    es = pd.to_numeric(table["env_successes"], errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    et = pd.to_numeric(table["env_total"], errors="coerce").to_numpy(dtype=float, na_value=np.nan)
    n_conditions = table["condition"].groupby(pids, sort=False).nunique()

    def first(col: str, at: np.ndarray):
        """The first value present in these rows (table order), else None."""
        ok = at[notna[col][at]]
        return table[col].iloc[ok[0]] if len(ok) else None

    rows = []
    for pid in sorted(rows_of, key=_natural):
        at = rows_of[pid]
        row: dict[str, Any] = {"participant": pid, "order": first("order", at)}
        if between:
            row[between] = first(between, at)
        t = tt[at]
        has_es = notna["env_successes"][at]
        row.update({"n_conditions": int(n_conditions[pid]),
                    "total_teaching_time_s": float(t.sum()) if len(t) and not np.isnan(t).any() else None,
                    "n_locked": int(locked[at].sum()) if locked is not None else None})
        row["total_env_successes"] = int(np.nansum(es[at])) if has_es.any() else None
        row["total_env_total"] = int(np.nansum(et[at][has_es])) if has_es.any() else None
        row["preference"] = first("preference", at)
        row["problems"] = "; ".join(probs.get(pid, []))
        row["excluded_from"] = "; ".join(excluded.get(pid, []))
        rows.append(row)
    df = pd.DataFrame(rows)
    for c in ("n_locked", "total_env_successes", "total_env_total"):
        if c in df:
            df[c] = df[c].astype("Int64")
    return df
