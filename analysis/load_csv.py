"""A tidy CSV (columns in docs/analysis.md) read into `StudyData`, in time linear in the rows.

Every bad cell or row is a `Problem` and the rest is analysed; a file that leaves nothing to
analyse (not text, too large, no rows, without the columns a results CSV needs) raises
`AnalysisInputError` naming the file and the fix.
"""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.design import TLX_SUBSCALES, Design, paper_condition_ids, sus_score
from analysis.tidy_data import (CSV_MEASURES, CSV_OPTIONAL, CSV_REQUIRED, INSTRUMENT_COLUMNS, MAX_COUNT, MAX_CSV_BYTES,
                                AnalysisInputError, Problem, StudyData, bound_text, cap_problems, float_or_nan,
                                read_skill_file, tidy_frame)


def _read_csv_text(path: Path) -> str:
    from ckf.file_kinds import not_regular

    why = not_regular(path, "results CSV")  # a FIFO would block the read forever
    if why is not None:
        raise AnalysisInputError(why)
    try:
        size = path.stat().st_size
        if size > MAX_CSV_BYTES:
            raise AnalysisInputError(f"{path}: {size:,} bytes, over the {MAX_CSV_BYTES:,}-byte "
                                     "limit for a results CSV. Fix: split the study into several CSVs")
        data = path.read_bytes()
    except OSError as e:
        raise AnalysisInputError(f"{path}: cannot read ({e.strerror or e})") from None
    if b"\x00" in data[:65536]:
        raise AnalysisInputError(f"{path}: holds NUL bytes: a binary file, not a CSV. Fix: export "
                                 "the results as a comma-separated text file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise AnalysisInputError(f"{path}: line {line}: byte {data[e.start]:#04x} is not UTF-8. Fix: "
                                 "save the CSV as UTF-8 (e.g. 'CSV UTF-8' in a spreadsheet)") from None


def load_csv(path: str | Path, protocol: Any = None) -> StudyData:
    """A tidy CSV (columns in docs/analysis.md) -> StudyData, in time linear in the rows.

    `condition` holds the condition ids (or names) of the study; `skill` (or `task`) the task
    taught. Blank cells are missing values. The design (conditions, tasks, instruments) is the
    CSV's own unless `protocol` names it.
    """
    path = Path(path)
    text = _read_csv_text(path)
    sep = "\t" if path.suffix.lower() == ".tsv" else ","
    reader = csv.reader(io.StringIO(text), delimiter=sep)
    try:
        header = next(reader)
    except StopIteration:
        raise AnalysisInputError(f"{path}: empty file: no header, no rows. Fix: a results CSV "
                                 f"has a header row ({', '.join(CSV_REQUIRED)}, measures...) and "
                                 "one row per participant x condition") from None
    except csv.Error as e:
        raise AnalysisInputError(f"{path}: line 1: {e}") from None
    header = [h.strip() for h in header]
    if "skill" not in header and "task" in header:
        header = ["skill" if h == "task" else h for h in header]
    missing = [c for c in CSV_REQUIRED if c not in header]
    if missing:
        raise AnalysisInputError(f"{path}: missing column(s) {', '.join(missing)}; a results CSV needs "
                                 f"{', '.join(CSV_REQUIRED)} and at least one measure column "
                                 f"({', '.join(CSV_MEASURES[:4])}, ...) (see docs/analysis.md)")
    if not any(c in header for c in CSV_MEASURES):
        raise AnalysisInputError(f"{path}: no measure column; a results CSV needs at least one of "
                                 f"{', '.join(CSV_MEASURES)} (see docs/analysis.md)")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise AnalysisInputError(f"{path}: column(s) {', '.join(dup)} appear twice in the header. "
                                 "Fix: keep one of each")
    problems: list[Problem] = []
    width = len(header)
    cells: list[list[str]] = []
    lines: list[int] = []
    try:
        for rec in reader:
            line = reader.line_num
            if not rec or all(not x.strip() for x in rec):
                continue
            if len(rec) > width:
                problems.append(Problem("bad_row", f"{path.name} line {line}: {len(rec)} fields, the "
                                        f"header has {width}; row skipped. Fix: quote values that "
                                        "hold the separator"))
                continue
            if len(rec) < width:
                problems.append(Problem("bad_row", f"{path.name} line {line}: {len(rec)} of {width} "
                                        f"fields; the missing ones ({', '.join(header[len(rec):])}) "
                                        "are treated as blank", rec[0].strip() or None))
                rec = rec + [""] * (width - len(rec))
            cells.append(rec)
            lines.append(line)
    except csv.Error as e:
        raise AnalysisInputError(f"{path}: line {reader.line_num}: {e}. Fix: check the quoting") from None
    if not cells:
        raise AnalysisInputError(f"{path}: a header and no rows: nothing to analyse. Fix: one row "
                                 "per participant x condition")
    raw = pd.DataFrame(cells, columns=header, dtype=object)
    for col in header:
        raw[col] = [v.strip() for v in raw[col].to_numpy(object)]
    raw["_line"] = lines
    return _csv_table(raw, path, protocol, problems)


def _csv_table(raw: pd.DataFrame, path: Path, protocol: Any, problems: list[Problem]) -> StudyData:
    name = path.name
    cols = set(raw.columns)
    # -- design: the CSV's conditions (ids, or names from a `mode` column), tasks and measures
    if protocol is not None:
        design = Design.from_protocol(protocol, f"the protocol given with --protocol "
                                                f"({Path(protocol.path).name or protocol.name})")
    else:
        conds = list(dict.fromkeys(c for c in raw["condition"] if c))
        names = {}
        if "mode" in cols:
            names = dict(raw.loc[raw["mode"] != "", ["condition", "mode"]].drop_duplicates("condition")
                         .itertuples(index=False, name=None))
        conds = paper_condition_ids(conds) or conds   # the paper's modes written as names
        tasks = list(dict.fromkeys(t.lower() for t in raw["skill"] if t))
        limit = None
        if "teaching_limit_s" in cols:
            lim = pd.to_numeric(raw["teaching_limit_s"], errors="coerce").dropna()
            limit = float(lim.iloc[0]) if len(lim) and np.isfinite(lim.iloc[0]) and lim.iloc[0] > 0 else None
        # instruments from the measure columns that hold values: a column written for a question
        # never asked (a report's tidy.csv has one for every measure it knows) is not an instrument
        filled = {c for c in cols if c != "_line" and (raw[c] != "").any()}
        design = Design.from_table(conds, names, tasks, filled, limit,
                                   f"the contents of {name}, with no --protocol and no design.json for it")
        empty = [c for c in raw.columns if c not in filled and c != "_line" and
                 (c in ("difficulty", "preference", "tlx_overall", "sus_score") or re.fullmatch(r"(tlx|sus)_\w+", c))]
        if empty:
            problems.append(Problem("empty_column", f"{name}: column(s) {', '.join(empty)} hold no values: not "
                                    "analysed (a question the study did not ask, or every answer missing; "
                                    "with the protocol, --protocol, an asked question's blanks are listed)"))
    own_cols = tuple(col for col, _, _ in design.own_columns())
    unknown = [c for c in raw.columns if c not in CSV_REQUIRED + CSV_OPTIONAL + ("_line", design.between) + own_cols]
    if unknown:
        hint = ("" if protocol is not None else
                " (a between-subjects factor's column is read only with the protocol that names it: --protocol)")
        problems.insert(0, Problem("extra_columns", f"{name}: columns not used: {', '.join(unknown)}{hint}"))
    # -- participant and condition
    cond = _map_unique(raw["condition"], design.condition_id)
    bad = (raw["participant"] == "") | cond.isna()
    for _, r in raw[bad].iterrows():
        problems.append(Problem("bad_row", f"{name} line {r['_line']}: participant {r['participant']!r}, "
                                f"condition {r['condition']!r}: not a participant x condition row of "
                                f"this study (conditions {', '.join(design.ids)}); skipped",
                                r["participant"] or None))
    raw = raw[~bad].copy()
    raw["condition"] = cond[~bad]
    # tasks crossed with conditions (the protocol's tasks.assignment): a row per participant,
    # condition and task (skill); else one per participant and condition
    by_task = design.task_assignment != "by_position"
    dup = raw.duplicated(["participant", "condition"] + (["skill"] if by_task else []), keep="first")
    for _, r in raw[dup].iterrows():
        problems.append(Problem("bad_row", f"{name} line {r['_line']}: a second row for this "
                                f"participant and condition{' and skill' if by_task else ''}; skipped",
                                r["participant"], r["condition"]))
    raw = raw[~dup]
    t = pd.DataFrame({"participant": raw["participant"].to_numpy(),
                      "condition": raw["condition"].to_numpy()})
    t["source"] = [f"{name}:{n}" for n in raw["_line"]]
    lines = raw["_line"].to_numpy()

    def num(col: str, *, integer: bool = False, low: float | None = None,
            high: float | None = None, what: str = "") -> pd.Series:
        if col not in raw:
            return pd.Series(np.nan, index=range(len(raw)))
        s = raw[col].reset_index(drop=True)
        blank = s.str.lower().isin(["", "na", "nan", "none", "null"])
        x = pd.to_numeric(s.where(~blank), errors="coerce")
        if x.dtype == object:  # a 25-digit integer: Python ints pandas keeps as objects
            x = pd.Series([float_or_nan(v) for v in x], index=x.index, dtype=float)
        x = x.astype(float)
        bad = (~blank & x.isna()) | ~np.isfinite(x.fillna(0))
        rng_bad = pd.Series(False, index=x.index)
        if low is not None:
            rng_bad |= x < low
        if high is not None:
            rng_bad |= x > high
        if integer:
            rng_bad |= x.notna() & (x != np.round(x))
        for i in np.flatnonzero(bad | rng_bad):
            if bad.iloc[i]:
                why = "is not a number"
            elif high is not None:
                why = f"is outside {bound_text(low)}..{bound_text(high)}" + (" or not a whole number" if integer else "")
            else:
                why = f"is below {low:g}" + (" or not a whole number" if integer else "")
            problems.append(Problem("bad_answer", f"{name} line {lines[i]}, column {col}: "
                                    f"{s.iloc[i]!r} {why}; treated as missing{what}",
                                    t["participant"].iloc[i], t["condition"].iloc[i]))
        return x.where(~(bad | rng_bad))

    t["position"] = num("position", integer=True, low=1,
                        high=max(design.k * (max(len(design.tasks), 1) if by_task else 1), 1))
    t["task"] = raw["skill"].str.lower().replace("", None).to_numpy()
    for col, kw in (("teaching_time_s", dict(low=0)),
                    ("difficulty", dict(low=1, high=7)),
                    ("n_demonstrations", dict(low=0, high=MAX_COUNT, integer=True)),
                    ("n_keyframes", dict(low=0, high=MAX_COUNT, integer=True)),
                    ("n_gui_edits", dict(low=0, high=MAX_COUNT, integer=True))):
        if col == "difficulty":
            m = next((m for m in design.measures() if m.key == "difficulty"), None)
            if m is not None:
                kw = dict(low=m.low, high=m.high)
        t[col] = num(col, **kw)
    for col in INSTRUMENT_COLUMNS:
        if col in cols:
            t[col] = num(col, low=0, high=100)
    if "sus_1" in cols:
        items = pd.DataFrame({f"sus_{i}": num(f"sus_{i}", low=1, high=5, integer=True)
                              for i in range(1, 11) if f"sus_{i}" in cols})
        for c in items:
            t[c] = items[c]
        if "sus_score" not in cols:
            t["sus_score"] = [sus_score(r) for r in items.to_dict("records")]
    _own_csv_columns(t, raw, cols, design, num)
    if "tlx_overall" not in cols and all(f"tlx_{k}" in cols for k in TLX_SUBSCALES):
        t["tlx_overall"] = t[[f"tlx_{k}" for k in TLX_SUBSCALES]].mean(axis=1, skipna=False)
    for col in ("teaching_time_s", "difficulty"):
        if col in cols:
            for i in np.flatnonzero(t[col].isna() & (raw[col].reset_index(drop=True) == "")):
                kind = "no_teaching_time" if col == "teaching_time_s" else "blank_answer"
                problems.append(Problem(kind, f"{col} blank; left out of the {col} tests",
                                        t["participant"].iloc[i], t["condition"].iloc[i]))
    # -- robustness counts: successes out of a total; impossible pairs are problems
    for pre in ("", "pre_edit_"):
        s, tot = num(f"{pre}env_successes", low=0), num(f"{pre}env_total", low=0)
        ts = num(f"{pre}env_task_successes", low=0)
        imp = s.notna() & (tot.isna() | (tot <= 0) | (s > tot))
        for i in np.flatnonzero(imp):
            problems.append(Problem("bad_answer", f"{name} line {lines[i]}: {pre}env_successes "
                                    f"{s.iloc[i]:g} out of {pre}env_total {tot.iloc[i]} is impossible; "
                                    + ("robustness treated as missing" if not pre else
                                       "the before/after comparison leaves this row out"),
                                    t["participant"].iloc[i], t["condition"].iloc[i]))
        s, ts = s.where(~imp), ts.where(~imp & ~(ts > tot))
        tot = tot.where(s.notna())
        t[f"{pre}env_successes"], t[f"{pre}env_total"] = s, tot
        t[f"{pre}env_task_successes"] = ts.where(s.notna())
        if not pre and "env_successes" in cols and s.isna().all() and (raw["env_successes"] == "").all():
            problems.append(Problem("no_robustness", f"{name}: env_successes has no values (robustness "
                                    "was not evaluated for these data); the robustness measures are not "
                                    "analysed"))
        elif not pre and "env_successes" in cols:
            for i in np.flatnonzero(s.isna() & ~imp):
                problems.append(Problem("no_skill", "no robustness result (env_successes blank); left "
                                        "out of the robustness results", t["participant"].iloc[i],
                                        t["condition"].iloc[i]))
    if "locked" in cols:
        lk = raw["locked"].str.lower().to_numpy()
        t["locked"] = pd.Series([None if v == "" else v in ("1", "true", "yes") for v in lk],
                                dtype=object)
    else:
        t["locked"] = None
    t["comments"] = raw["comments"].replace("", None).to_numpy() if "comments" in cols else None
    t["order"] = raw["order"].to_numpy() if "order" in cols else ""
    if design.between:
        if design.between in cols:
            t[design.between] = raw[design.between].replace("", None).to_numpy()
        else:
            problems.append(Problem("missing_column", f"{name}: the analysis plan's between-subjects "
                                    f"factor {design.between!r} is not a column; the mixed ANOVA is "
                                    f"left out. Fix: add a {design.between} column"))
    for col in ("skill_hash", "pre_edit_skill_hash"):
        t[col] = raw[col].replace("", None).to_numpy() if col in cols else None
    t["skill"] = None
    t["pre_edit_skill"] = None
    t["skill"] = t["skill"].astype(object)
    t["pre_edit_skill"] = t["pre_edit_skill"].astype(object)
    for col, key in (("skill_file", "skill"), ("pre_edit_skill_file", "pre_edit_skill")):
        if col not in cols:
            continue
        files = raw[col].to_numpy()
        for i in np.flatnonzero(files != ""):
            f = files[i]
            fp = Path(f) if Path(f).is_absolute() else path.parent / f
            skill, err = read_skill_file(fp)
            if skill is None:
                problems.append(Problem("bad_skill", f"{name} line {lines[i]}, column {col}: {err}; "
                                        "left out of the robustness results",
                                        t["participant"].iloc[i], t["condition"].iloc[i]))
                continue
            t.at[i, key] = skill
            t.at[i, key.replace("skill", "skill_hash")] = skill.content_hash()
    # -- preference: one per participant; rows that disagree are a problem
    t["preference"] = None
    if "preference" in cols and design.has_preference:   # a column of a question never asked: no problem
        pref_raw = raw["preference"].reset_index(drop=True)
        pref = _map_unique(pref_raw, design.condition_id)
        for i in np.flatnonzero((pref_raw != "") & pref.isna()):
            problems.append(Problem("bad_answer", f"{name} line {lines[i]}: preference "
                                    f"{pref_raw.iloc[i]!r} is not a condition ({', '.join(design.ids)})",
                                    t["participant"].iloc[i], t["condition"].iloc[i]))
        t["_pref"] = pref.to_numpy()
        g = t.dropna(subset=["_pref"]).groupby("participant")["_pref"]
        nun, first = g.nunique(), g.first()
        for p in nun.index[nun > 1]:
            vals = sorted(set(t.loc[t["participant"] == p, "_pref"].dropna()))
            problems.append(Problem("bad_answer", f"rows disagree on the preference "
                                    f"({', '.join(vals)}); left out of the preference test", p))
        one = first[nun == 1]
        t["preference"] = t["participant"].map(one).astype(object)
        t["preference"] = t["preference"].where(t["preference"].notna(), None)
        for p in sorted(set(t["participant"]) - set(nun.index)):
            problems.append(Problem("blank_answer", "preference blank; left out of the preference "
                                    "test", p))
        t = t.drop(columns="_pref")
    # -- orders (derived from positions when the CSV has no `order`) and missing conditions
    need = t["order"] == ""
    if need.any():
        known = t.dropna(subset=["position"]).drop_duplicates(["participant", "position"])
        wide = known.pivot(index="participant", columns="position", values="condition")
        joined = pd.Series([_join(r) for r in wide.to_numpy(object)], index=wide.index, dtype=object)
        t.loc[need, "order"] = t.loc[need, "participant"].map(joined).astype(object).fillna("")
    present = set(zip(t["participant"], t["condition"]))
    for p in dict.fromkeys(t["participant"]):
        for c in _expected_conditions(t, design, p):
            if (p, c) not in present:
                problems.append(Problem("missing_condition", "no row for this condition; left out "
                                        "of the paired tests", p, c))
    return StudyData(tidy_frame(t, design), cap_problems(problems), path, "csv", design,
                     tuple(c for c in cols if c != "_line"))


def _expected_conditions(t: pd.DataFrame, design: Design, participant: str) -> tuple[str, ...]:
    """The conditions a CSV participant should have rows for: its level's when the protocol gives
    levels their own conditions; none to miss when every participant in the data has one condition
    of two or more (independent groups, analysis.between); else every condition."""
    lc = dict(design.level_conditions)
    if lc and design.between in t:
        level = next((v for v in t.loc[t["participant"] == participant, design.between] if v), None)
        return tuple(lc.get(level, design.ids))
    per = t.groupby("participant")["condition"].nunique()
    if len(per) and int(per.max()) == 1 and t["condition"].nunique() >= 2:
        return ()
    return design.ids


def _own_csv_columns(t: pd.DataFrame, raw: pd.DataFrame, cols: set, design: Design, num) -> None:
    """The design's own-instrument columns a CSV has: scores and Likert items within their scale,
    number items within their bounds, choice and text items as text; a score the CSV lacks is
    computed from its items (study.survey.scale_score)."""
    from study import survey

    for col, kind, inst in design.own_columns():
        if col not in cols:
            continue
        q = next((q for q in inst.questions if q.id == col), None)
        if kind == "score":
            t[col] = num(col, low=inst.likert_items[0].low, high=inst.likert_items[0].high)
        elif kind == "likert":
            t[col] = num(col, low=q.low, high=q.high, integer=True)
        elif kind == "number":
            lo = q.minimum if q.minimum is not None else (-math.inf if q.maximum is not None else None)
            t[col] = num(col, low=lo, high=q.maximum)
        else:
            t[col] = raw[col].replace("", None).to_numpy()
    for inst in {inst.name: inst for _, _, inst in design.own_columns()}.values():
        ids = [q.id for q in inst.likert_items]
        if ids and inst.name not in cols and all(i in cols for i in ids) and \
                any(col == inst.name for col, _, _ in design.own_columns()):
            t[inst.name] = [survey.scale_score(inst, r) for r in t[ids].to_dict("records")]


def _join(row) -> str:
    return "-".join(x for x in row if isinstance(x, str))


def _map_unique(s: pd.Series, fn) -> pd.Series:
    """`s.map(fn)` calling fn once per distinct value (a CSV repeats a few values many times)."""
    table = {v: fn(v) for v in pd.unique(s.to_numpy(object))}
    return pd.Series([table[v] for v in s.to_numpy(object)], index=s.index, dtype=object)
