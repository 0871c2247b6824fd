"""The tidy table's shape and its values' rules, shared by both readers (sessions and CSV).

`StudyData` is what `analysis.load.load` returns: the table (one row per participant x condition,
columns `COLUMNS` plus the design's instrument columns), the design and the `Problem`s found.
The coercions here (`as_int64`, `float_or_nan`, `tidy_frame`) are the one place a value is made a
number or a missing one, whichever reader it came from.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pandas as pd

from analysis.design import TLX_SUBSCALES, Design
from ckf.skill import Skill, SkillFormatError
from study.errors import StudyError

#: Columns of the tidy table, in order (object columns `skill` and `pre_edit_skill` last);
#: instrument columns (tlx_*, sus_score) are added after `difficulty` when the design has them.
COLUMNS = ("participant", "condition", "mode", "position", "order", "task", "teaching_time_s",
           "locked", "n_demonstrations", "n_keyframes", "n_gui_edits", "difficulty", "preference",
           "comments", "env_successes", "env_total", "pre_edit_env_successes", "pre_edit_env_total",
           "env_task_successes", "pre_edit_env_task_successes",
           "skill_hash", "pre_edit_skill_hash", "source", "skill", "pre_edit_skill")
INSTRUMENT_COLUMNS = ("tlx_overall",) + tuple(f"tlx_{k}" for k in TLX_SUBSCALES) + ("sus_score",)
#: item-level answers kept beside the scores (for reliability, and for others' re-analysis)
ITEM_COLUMNS = tuple(f"sus_{i}" for i in range(1, 11))
FLOAT_COLUMNS = ("teaching_time_s", "difficulty", "env_successes", "env_total",
                 "pre_edit_env_successes", "pre_edit_env_total", "env_task_successes",
                 "pre_edit_env_task_successes") + INSTRUMENT_COLUMNS
INT_COLUMNS = ("position", "n_demonstrations", "n_keyframes", "n_gui_edits")

#: CSV columns that must be present, and the optional ones the loader understands.
CSV_REQUIRED = ("participant", "condition", "position", "skill")
CSV_OPTIONAL = ("teaching_time_s", "difficulty", "preference", "env_successes", "env_total",
                "order", "locked", "n_demonstrations", "n_keyframes", "n_gui_edits", "comments",
                "pre_edit_env_successes", "pre_edit_env_total", "env_task_successes",
                "pre_edit_env_task_successes", "skill_hash", "pre_edit_skill_hash",
                "skill_file", "pre_edit_skill_file", "mode", "source", "teaching_limit_s",
                ) + INSTRUMENT_COLUMNS + tuple(f"sus_{i}" for i in range(1, 11))
#: the CSV columns holding measures: at least one must be present
CSV_MEASURES = ("teaching_time_s", "difficulty", "preference", "env_successes") + INSTRUMENT_COLUMNS

#: Limits on inputs, enforced before parsing (docs/analysis.md states them)
MAX_CSV_BYTES = 512 * 1024 * 1024
MAX_SKILL_BYTES = 4 * 1024 * 1024
MAX_PROBLEMS_PER_KIND = 10_000
#: the largest count (demonstrations, keyframes, GUI edits) a CSV row may hold
MAX_COUNT = 1_000_000_000


class AnalysisInputError(StudyError, ValueError):
    """Input that leaves nothing to analyse; the message names the file and the fix."""


@dataclasses.dataclass
class Problem:
    """Something the analysis could not use as it is, and what it did about it."""

    kind: str          # damaged_log, unreadable_log, no_log, missing_condition, blank_answer,
                       # bad_answer, no_skill, bad_skill, no_teaching_time, bad_row, ...
    message: str
    participant: str | None = None
    condition: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The problem as a plain dict (report.md's and stats.json's 'data problems')."""
        return dataclasses.asdict(self)

    def __str__(self) -> str:
        who = self.participant or "(study)"
        if self.condition:
            who += f" / {self.condition}"
        return f"{who}: {self.message}"


@dataclasses.dataclass
class StudyData:
    """The tidy table (one row per participant x condition), the design and the problems found."""

    table: pd.DataFrame
    problems: list[Problem]
    source: Path
    kind: str  # "sessions" or "csv"
    design: Design | None = None
    csv_columns: tuple[str, ...] | None = None   # a CSV's header (its measures are those it has)

    def has_column(self, key: str) -> bool:
        """Whether the input carries this measure at all (a CSV: a column; sessions: always)."""
        if self.csv_columns is None:
            return True
        if key in self.csv_columns:
            return True
        if key == "tlx_overall":
            return any(c.startswith("tlx_") for c in self.csv_columns)
        if key == "sus_score":
            return "sus_1" in self.csv_columns
        return key == "env_successes" and any(c.endswith("skill_file") for c in self.csv_columns)

    @property
    def participants(self) -> list[str]:
        """The participant ids in the table, sorted."""
        return sorted(self.table["participant"].unique().tolist()) if len(self.table) else []

    def export(self) -> pd.DataFrame:
        """The table as written to `tidy.csv`: documented CSV columns, skills as hashes.

        Reading this CSV back with `load_csv` gives the same numbers (not the skill objects).
        Whole-number columns stay integers (pandas' nullable Int64: blank when missing).
        """
        df = self.table.drop(columns=["skill", "pre_edit_skill"]).rename(columns={"task": "skill"})
        for col in ("env_successes", "env_total", "pre_edit_env_successes", "pre_edit_env_total",
                    "env_task_successes", "pre_edit_env_task_successes"):
            if col in df and is_whole(df[col]):
                df[col] = df[col].astype("Int64")
        own = [col for col, kind, _ in self.design.own_columns() if kind in ("likert", "number")] \
            if self.design is not None else []
        for col in ("difficulty",) + ITEM_COLUMNS + tuple(own):
            if col in df and is_whole(df[col]):
                df[col] = df[col].astype("Int64")
        return df


def item_number(v: Any) -> float | None:
    """One questionnaire item's answer as a number (None when blank or not a number)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def is_whole(s: pd.Series) -> bool:
    """Whether every number in `s` is a whole one below 2^53 (then it is written as an integer)."""
    v = pd.to_numeric(s, errors="coerce").dropna()
    return bool(len(v) == 0 or (np.all(np.isfinite(v)) and np.all(v == np.round(v))
                                and v.abs().max() < 2 ** 53))


def tidy_frame(rows: "list[dict] | pd.DataFrame", design: Design | None) -> pd.DataFrame:
    """Rows (dicts or a frame) as the tidy table: its columns in order, each of its type, sorted."""
    cols = list(COLUMNS)
    keys = set(rows.columns) if isinstance(rows, pd.DataFrame) else {k for r in rows for k in r}
    extra = [c for c in INSTRUMENT_COLUMNS if c in keys or
             (design is not None and c in {m.key for m in design.measures()})]
    extra += [c for c in ITEM_COLUMNS if c in keys]
    own = design.own_columns() if design is not None else []
    extra += [col for col, _, _ in own if col not in extra]
    if extra:
        i = cols.index("difficulty") + 1
        cols = cols[:i] + extra + cols[i:]
    if design is not None and design.between and design.between not in cols:
        cols.insert(cols.index("order") + 1, design.between)   # the plan's between-subjects factor
    df = (rows.reindex(columns=cols) if isinstance(rows, pd.DataFrame)
          else pd.DataFrame(rows, columns=cols))
    for col in FLOAT_COLUMNS + tuple(col for col, kind, _ in own if kind in ("score", "likert", "number")):
        if col in df:
            df[col] = pd.to_numeric(df[col], errors="coerce").astype(float)
    for col in (col for col, kind, _ in own if kind in ("choice", "text")):
        df[col] = df[col].astype(object).where(df[col].notna(), None)
    for col in INT_COLUMNS:
        df[col] = as_int64(df[col])
    for col in ("skill", "pre_edit_skill"):
        df[col] = df[col].astype(object)
    names = {c.id: c.name for c in design.conditions} if design is not None else {}
    df["mode"] = df["condition"].map(lambda c: names.get(c, c))
    df = df.sort_values(["participant", "position"], kind="stable").reset_index(drop=True)
    return df


def as_int64(s: pd.Series) -> pd.Series:
    """Whole numbers as nullable Int64; anything else (text, 2.5, inf, beyond 2^53) is missing.

    Through float64 always: pandas' own cast raises on a non-whole or out-of-range value, and
    `to_numeric` of a 25-digit integer gives an object column whose cast depends on its contents."""
    x = pd.to_numeric(s, errors="coerce")
    if x.dtype == object:
        x = pd.Series([float_or_nan(v) for v in x], index=s.index, dtype=float)
    x = x.astype(float)
    ok = np.isfinite(x) & (x == np.round(x)) & (x.abs() < 2 ** 53)
    return x.where(ok).astype("Int64")


def bound_text(v: float) -> str:
    """A limit as an error message prints it (1,000,000 rather than 1e+06)."""
    return f"{int(v):,}" if float(v).is_integer() and abs(v) >= 1e6 else f"{v:g}"


def float_or_nan(v: Any) -> float:
    """`float(v)`, or NaN when it is not a number."""
    try:
        return float(v)
    except (TypeError, ValueError, OverflowError):
        return math.nan


def cap_problems(problems: list[Problem]) -> list[Problem]:
    """At most MAX_PROBLEMS_PER_KIND of a kind (then one line saying how many more)."""
    counts: dict[str, int] = {}
    out = []
    for p in problems:
        counts[p.kind] = counts.get(p.kind, 0) + 1
        if counts[p.kind] <= MAX_PROBLEMS_PER_KIND:
            out.append(p)
    for kind, n in counts.items():
        if n > MAX_PROBLEMS_PER_KIND:
            out.append(Problem(kind, f"... and {n - MAX_PROBLEMS_PER_KIND} more problem(s) of this kind"))
    return out


def read_skill_file(path: Path, limit: int = MAX_SKILL_BYTES) -> tuple[Skill | None, str]:
    """(skill, "") or (None, what is wrong and the fix). Reads at most `limit` bytes, regular files only."""
    try:
        st = path.stat()
    except OSError as e:
        return None, f"{path}: cannot read ({e.strerror or e}). Fix: correct the path"
    import stat as _stat
    if not _stat.S_ISREG(st.st_mode):
        return None, f"{path}: not a regular file (a device, pipe or folder); not read. Fix: name a skill JSON file"
    if st.st_size > limit:
        return None, (f"{path}: {st.st_size:,} bytes, over the {limit:,}-byte limit for a skill "
                      "file; not read. Fix: name the skill JSON `study` saved")
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except OSError as e:
        return None, f"{path}: cannot read ({e.strerror or e})"
    if len(data) > limit:
        return None, f"{path}: over the {limit:,}-byte limit for a skill file; not read"
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        return None, (f"{path}: not UTF-8 text (byte {e.start}); a skill file is JSON. Fix: name "
                      "the skill JSON `study` saved")
    try:
        return Skill.from_json(text, str(path)), ""
    except (SkillFormatError, ValueError, TypeError, RecursionError, OverflowError) as e:
        return None, f"{path}: not a valid skill ({type(e).__name__}: {str(e)[:300]})"


def complete_cases(table: pd.DataFrame, column: str, conditions: Iterable[str]) -> pd.DataFrame:
    """participant x condition matrix of `column`, only participants with a value in every condition."""
    conditions = list(conditions)
    sub = table[table["condition"].isin(conditions)]
    wide = sub.pivot_table(index="participant", columns="condition", values=column, aggfunc="first")
    wide = wide.reindex(columns=conditions)
    return wide.dropna().astype(float)


def normalize_preference(answer: Any, design: Design | None = None) -> str | None:
    """A preference answer ('K', 'kinesthetic', 'K-GUI', ...) -> a condition id of the design."""
    if design is None:
        from study.protocol import load_protocol
        design = Design.from_protocol(load_protocol())
    if answer is None or (isinstance(answer, float) and math.isnan(answer)):
        return None
    return design.condition_id(re.sub(r"\s+", " ", str(answer)))
