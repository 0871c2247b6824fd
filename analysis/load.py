"""From session logs (or a tidy CSV) to one tidy table: one row per participant x condition.

`load(path, protocol=None)` takes a folder of sessions (`<folder>/<participant>/session.mcap`,
see docs/log-format.md) or a CSV (columns in docs/analysis.md) and returns a `StudyData`: the
table, the study `Design` (conditions, tasks, limits, instruments, analysis plan: from the
protocol the sessions recorded, or from the CSV's contents, or from `protocol`), and a list of
`Problem`s, everything that was skipped, missing or repaired and why. Nothing is dropped or
guessed silently: a value that cannot be read is NaN/None in the table and a line in `problems`.

Bad input that leaves nothing to analyse (an empty folder, a CSV without rows or without the
columns a results CSV needs, a file that is not text) raises `AnalysisInputError` naming the
file and the fix; a bad row or a bad skill file is a `Problem` and the rest is analysed.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import re
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pandas as pd

from analysis.design import TLX_SUBSCALES, Design, has_score, paper_condition_ids, sus_score, tlx_scores
from ckf.skill import Skill, SkillFormatError
from study.log import segment_paths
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
            if col in df and _whole(df[col]):
                df[col] = df[col].astype("Int64")
        own = [col for col, kind, _ in self.design.own_columns() if kind in ("likert", "number")] \
            if self.design is not None else []
        for col in ("difficulty",) + ITEM_COLUMNS + tuple(own):
            if col in df and _whole(df[col]):
                df[col] = df[col].astype("Int64")
        return df


def _item(v: Any) -> float | None:
    """One questionnaire item's answer as a number (None when blank or not a number)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _whole(s: pd.Series) -> bool:
    v = pd.to_numeric(s, errors="coerce").dropna()
    return bool(len(v) == 0 or (np.all(np.isfinite(v)) and np.all(v == np.round(v))
                                and v.abs().max() < 2 ** 53))


def load(path: str | Path, protocol: Any = None) -> StudyData:
    """A sessions folder or a CSV file -> StudyData (`protocol`: a Protocol or a TOML path)."""
    path = Path(path)
    proto = _protocol(protocol)
    if path.is_dir():
        return load_sessions(path, proto)
    if path.is_file() and path.suffix.lower() in (".csv", ".tsv", ".txt"):
        if proto is None:   # a report's tidy.csv: the design.json beside it (analysis.sidecar)
            from analysis import sidecar
            beside = sidecar.protocol_beside(path)
            if beside is not None:
                proto, analysed = beside
                data = load_csv(path, proto)
                data.design = dataclasses.replace(
                    data.design, source=f"the protocol {proto.name!r} in {sidecar.FILE_NAME} beside the CSV")
                if analysed is not None and data.csv_columns is not None:   # columns only the design named
                    measure_keys = set(data.design.measure_keys)
                    data.csv_columns = tuple(c for c in data.csv_columns if c not in measure_keys or c in analysed)
                return data
        return load_csv(path, proto)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such folder or CSV file")
    from ckf.file_kinds import not_regular

    raise AnalysisInputError(not_regular(path, "results CSV or the sessions folder")
                             or f"{path}: expected a folder of sessions or a .csv file")


def _protocol(protocol: Any):
    if protocol is None or not isinstance(protocol, (str, Path)):
        return protocol
    from study.protocol import load_protocol
    return load_protocol(protocol)


# ---------------------------------------------------------------------------------------------
# Reading the MCAP log: only through study.log's SessionHistory (the one fold of a session)
# ---------------------------------------------------------------------------------------------
def session_segments(folder: Path) -> list[Path]:
    """`session.mcap`, `session.1.mcap`, `session.2.mcap`, ... in order (the study's own rule)."""
    return segment_paths(folder)


# ---------------------------------------------------------------------------------------------
# Sessions -> rows
# ---------------------------------------------------------------------------------------------
def _is_report_folder(p: Path) -> bool:
    return any((p / n).exists() for n in ("report.md", "stats.json", ".cache", "power.csv"))


def participant_folders(folder: Path) -> tuple[list[Path], list[Problem]]:
    """The participant folders under `folder` (or `folder` itself if it holds a session log), in
    name order; report folders are passed over, and a folder with MCAP or JSON files but no
    session.mcap is a `no_log` problem."""
    folder = Path(folder)
    if session_segments(folder):
        return [folder], []
    found, problems = [], []
    for p in sorted(folder.iterdir()):
        if not p.is_dir() or p.name.startswith((".", "_")):
            continue
        if session_segments(p):
            found.append(p)
        elif _is_report_folder(p):
            continue
        elif any(p.glob("*.mcap")) or any(p.glob("*.json")):
            problems.append(Problem("no_log", f"folder {p.name}/ has no session.mcap; skipped",
                                    participant=p.name))
    return found, problems


def load_sessions(folder: str | Path, protocol: Any = None) -> StudyData:
    """Every session under `folder` -> StudyData (see module docstring)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a folder")
    pfolders, problems = participant_folders(folder)
    if not pfolders:
        raise AnalysisInputError(f"{folder}: no session.mcap found in it or in its sub-folders; "
                                 "nothing to analyse. Fix: give the folder `study session` or "
                                 "`study simulate` wrote (<folder>/<participant>/session.mcap), "
                                 "or a results CSV")
    per_folder = [(pdir, *_session_rows(pdir)) for pdir in pfolders]
    design, dproblems = _sessions_design(per_folder, protocol)
    problems += dproblems
    rows: list[dict] = []
    # two folders whose logs name the same participant (a copied folder, an id typed twice):
    # merged, one person's rows would silently stand in for the other's in every paired test.
    # Both are kept, each under its (unique) folder name, and reported.
    logged = {pdir: prow[0]["participant"] for pdir, prow, _, _ in per_folder if prow}
    final = dict(logged)
    for _ in range(len(final) + 1):
        users: dict[str, list[Path]] = {}
        for pdir, pid in final.items():
            users.setdefault(pid, []).append(pdir)
        clash = [pdir for dirs in users.values() if len(dirs) > 1 for pdir in dirs
                 if final[pdir] != pdir.name]
        if not clash:
            break
        for pdir in clash:
            final[pdir] = pdir.name
    for pdir, prow, pprobs, _ in per_folder:
        pid = logged.get(pdir)
        if pid is not None and final[pdir] != pid:
            others = ", ".join(f"{o.name}/" for o, q in logged.items() if q == pid and o != pdir)
            for r in prow:
                r["participant"] = final[pdir]
            for pr in pprobs:
                if pr.participant == pid:
                    pr.participant = final[pdir]
            pprobs.insert(0, Problem("duplicate_participant", f"the log in {pdir.name}/ names "
                                     f"participant {pid!r}" + (f", as does {others}" if others else
                                     ", the name of another folder") +
                                     f"; analysed under the folder name {final[pdir]!r}. Fix: if one "
                                     "folder is a copy, move it out of the study folder; otherwise "
                                     "correct the id", final[pdir]))
        prow, more = _fit_design(prow, design)
        rows.extend(prow)
        problems.extend(pprobs + more)
    return StudyData(_frame(rows, design), problems, folder, "sessions", design)


def _sessions_design(per_folder: list, protocol: Any) -> tuple[Design, list[Problem]]:
    """The design from `protocol`, else the protocol the sessions recorded, else what they hold."""
    problems: list[Problem] = []
    if protocol is not None:
        return Design.from_protocol(protocol, f"the protocol given with --protocol "
                                              f"({Path(protocol.path).name or protocol.name})"), problems
    found: dict[str, tuple[Any, list[str]]] = {}
    for pdir, prow, _, info in per_folder:
        proto = info.get("protocol")
        if proto is None:
            continue
        key = proto.sha256 or json.dumps(proto.raw, sort_keys=True, default=str)
        found.setdefault(key, (proto, []))[1].append(pdir.name)
    if found:
        designs = [(Design.from_protocol(p, f"the protocol the sessions recorded ({p.name!r})"), who)
                   for p, who in found.values()]
        designs.sort(key=lambda dw: -len(dw[1]))
        design = designs[0][0]
        for other, who in designs[1:]:
            if other.ids != design.ids or other.tasks != design.tasks:
                problems.append(Problem("mixed_protocols", f"{', '.join(who)} recorded protocol "
                                        f"{other.name!r} with conditions {', '.join(other.ids)} and "
                                        f"tasks {', '.join(other.tasks)}; the study is analysed with "
                                        f"{design.name!r} ({', '.join(design.ids)}), used by most "
                                        "sessions. Fix: analyse each protocol's sessions in their own "
                                        "folder"))
        return design, problems
    conds, tasks = [], []
    for _, prow, _, info in per_folder:
        for c in info.get("order", ()):
            if c not in conds:
                conds.append(c)
        for r in sorted(prow, key=lambda r: r["position"] or 0):
            if r["condition"] not in conds:
                conds.append(r["condition"])
            if r["task"] and r["task"] not in tasks:
                tasks.append(r["task"])
    cols = {"difficulty"} | {k for _, prow, _, _ in per_folder for r in prow for k in r
                             if k in INSTRUMENT_COLUMNS and r[k] is not None}
    d = Design.from_table(conds, {}, tasks, cols | {"preference"},
                          source="the conditions and tasks the sessions hold (their logs record "
                                 "no readable protocol)",
                          how="conditions in the order the sessions first name them, instruments from "
                              "the answers they hold")
    return d, problems


def _fit_design(rows: list[dict], design: Design) -> tuple[list[dict], list[Problem]]:
    """Rows of conditions the design does not have become problems; preferences become ids."""
    out, problems = [], []
    for r in rows:
        if r["condition"] not in design.ids:
            problems.append(Problem("bad_row", f"condition {r['condition']!r} is not one of the "
                                    f"protocol's ({', '.join(design.ids)}); left out",
                                    r["participant"], r["condition"]))
            continue
        if r.pop("_pre_missing", False) and design.mode(r["condition"]) == "kgui":
            problems.append(Problem("no_skill", "no pre-edit skill (before the GUI edits); left out "
                                    "of the before/after comparison", r["participant"], r["condition"]))
        group = r.pop("_group", None)   # the recorded between-subjects level, in the factor's column
        if design.between and group is not None and r.get(design.between) is None:
            r[design.between] = group
        raw = r.pop("_preference_raw", None)
        if raw is not None:
            r["preference"] = design.condition_id(raw)
            if r["preference"] is None and not any(p.kind == "bad_answer" and "preference" in p.message
                                                   for p in problems):
                problems.append(Problem("bad_answer", f"preference answer {raw!r} is not one of the "
                                        f"conditions ({', '.join(design.ids)}); left out of the "
                                        "preference test", r["participant"]))
        out.append(r)
    order = out[0]["order"].split("-") if out and out[0]["order"] else []
    for c in order:
        if c in design.ids and not any(r["condition"] == c for r in out):
            problems.append(Problem("missing_condition", "condition has no data in the log "
                                    "(not reached, or lost); left out of the paired tests",
                                    rows[0]["participant"] if rows else None, c))
    return out, problems


def _frame(rows: "list[dict] | pd.DataFrame", design: Design | None) -> pd.DataFrame:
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
        df[col] = _as_int64(df[col])
    for col in ("skill", "pre_edit_skill"):
        df[col] = df[col].astype(object)
    names = {c.id: c.name for c in design.conditions} if design is not None else {}
    df["mode"] = df["condition"].map(lambda c: names.get(c, c))
    df = df.sort_values(["participant", "position"], kind="stable").reset_index(drop=True)
    return df


def _as_int64(s: pd.Series) -> pd.Series:
    """Whole numbers as nullable Int64; anything else (text, 2.5, inf, beyond 2^53) is missing.

    Through float64 always: pandas' own cast raises on a non-whole or out-of-range value, and
    `to_numeric` of a 25-digit integer gives an object column whose cast depends on its contents."""
    x = pd.to_numeric(s, errors="coerce")
    if x.dtype == object:
        x = pd.Series([_float_or_nan(v) for v in x], index=s.index, dtype=float)
    x = x.astype(float)
    ok = np.isfinite(x) & (x == np.round(x)) & (x.abs() < 2 ** 53)
    return x.where(ok).astype("Int64")


def _bound(v: float) -> str:
    return f"{int(v):,}" if float(v).is_integer() and abs(v) >= 1e6 else f"{v:g}"


def _float_or_nan(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError, OverflowError):
        return math.nan


def _answer(value: Any) -> Any:
    if value is None:
        return None
    if isinstance(value, str) and not value.strip():
        return None
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _session_rows(pdir: Path) -> tuple[list[dict], list[Problem], dict]:
    """One participant's rows (any condition id the log names), problems, and design info.

    Reads the log once through `study.log.SessionHistory` (all segments, damage salvaged)."""
    from study.log import SessionHistory
    from study.recorded import recorded_design

    name = pdir.name
    problems: list[Problem] = []
    try:
        h = SessionHistory.read(pdir)
    except (FileNotFoundError, OSError) as e:
        return [], [Problem("unreadable_log", f"the log cannot be read ({e}); participant left "
                            "out", name)], {}
    participant = h.participant or name
    for seg in h.segments:
        if not seg.ok:
            problems.append(Problem("damaged_log", seg.describe(), participant))
    if h.missing:
        i, ch, fields = h.missing[0]
        problems.append(Problem("damaged_log", f"{len(h.missing)} message(s) lack required fields, "
                                f"e.g. {ch} missing {', '.join(fields)}", participant))
    if not h.records:
        problems.append(Problem("unreadable_log", "no message could be read from the log; "
                                "participant left out", participant))
        return [], problems, {}
    if h.design_record is None:
        problems.append(Problem("damaged_log", "no /session start message: the condition order "
                                "comes from the teaching phases found", participant))
    design = recorded_design(h)  # the Protocol the session recorded (the log reads it raw)
    protocol = design.protocol
    info = {"protocol": protocol, "order": tuple(h.order)}
    if protocol is None and design.protocol_error and h.design_record is not None:
        info["protocol_error"] = design.protocol_error
    order = list(h.order)
    order_text = "-".join(order)

    # preference: the last answer given (a resumed session may ask twice); mapped to a
    # condition id once the design is known (_fit_design)
    pref_raw = None
    pref_asked = protocol is None or "preference" in protocol.surveys_final
    if not h.final_survey.answered("preference") and not pref_asked:
        pass                          # a question the protocol does not ask is no problem
    elif not h.final_survey.answered("preference"):
        problems.append(Problem("blank_answer", "no preference answer in the log (final survey "
                                "missing); left out of the preference test", participant))
    else:
        pref_raw = _answer(h.final_survey.answer("preference"))
        if pref_raw is None:
            problems.append(Problem("blank_answer", "preference question left blank; left out of "
                                    "the preference test", participant))
    # the protocol's own instruments asked once (before the first condition, at the end): the same
    # answers on each of the participant's rows, as the preference is
    once: dict[str, Any] = {}
    if protocol is not None:
        for survey_answers, names in ((h.before_survey, protocol.surveys_before),
                                      (h.final_survey, protocol.surveys_final)):
            for n in names:
                if n in protocol.own_instruments:
                    inst = protocol.own_instruments[n]
                    once.update(own_answers(inst, survey_answers, participant, None, problems,
                                            has_score(inst, "once")))
    final_comments = [r.answer for r in h.final_survey.records if r.instrument == "comments"]
    comments = "; ".join(str(a) for a in map(_answer, final_comments) if a is not None)

    rows = []
    for c in h.conditions:
        run = c.teaching
        if not (c.reached or run.skills or c.survey.records):
            continue                  # not reached: _fit_design reports the missing condition
        c_name, pos, task = c.condition, c.position, c.task
        row = {"participant": participant, "condition": c_name, "position": pos, "order": order_text,
               "task": task, "teaching_time_s": c.teaching_time_s,
               "locked": run.locked if run.exited or run.timer else None,
               "n_demonstrations": len(run.completed_demonstrations),
               "n_gui_edits": len(run.gui_edits), "preference": None, "_preference_raw": pref_raw,
               "_group": h.group,
               "source": str(pdir)}
        cond_comments = [r.answer for r in c.survey.records if r.instrument == "comments"]
        row["comments"] = "; ".join(filter(None, ["; ".join(str(a) for a in map(_answer, cond_comments)
                                                            if a is not None), comments])) or None
        if c.teaching_time_s is None:
            extra = f" (last timer tick at {run.elapsed_s:.0f} s, not used)" if run.timer else ""
            what = "teaching phase never ended" if not run.exited else "teaching exit has no time"
            problems.append(Problem("no_teaching_time", f"{what}{extra}; left out of the "
                                    "teaching-time tests", participant, c_name))
        diffs = [r.answer for r in c.survey.records if r.instrument == "difficulty"]
        asked = protocol is None or "difficulty" in protocol.surveys_after_condition
        row["difficulty"] = (_rating(diffs, "difficulty", participant, c_name, problems)
                             if diffs or asked else None)
        inst = c.survey.by_instrument
        if "nasa_tlx" in inst:
            row.update(tlx_scores(inst["nasa_tlx"]))
            if row["tlx_overall"] is None:
                problems.append(Problem("blank_answer", "NASA-TLX incomplete (a subscale blank): "
                                        "no overall score", participant, c_name))
        row.update(once)
        if protocol is not None:
            for n in protocol.surveys_after_condition:
                if n in protocol.own_instruments:
                    row.update(own_answers(protocol.own_instruments[n], c.survey, participant, c_name, problems))
        if "sus" in inst:
            row.update({c: _item(inst["sus"].get(c)) for c in ITEM_COLUMNS})
            row["sus_score"] = sus_score(inst["sus"])
            if row["sus_score"] is None:
                problems.append(Problem("blank_answer", "SUS incomplete (an item blank): no score",
                                        participant, c_name))

        final = c.final_skill.skill if c.final_skill is not None else None
        skill = _skill_from(final, participant, c_name, "final skill", problems)
        if skill is None and final is None:
            json_path = pdir / f"{pos}_{c_name}_{task}.json" if pos and task else None
            if json_path is not None and json_path.exists():
                skill, err = read_skill_file(json_path)
                if skill is not None:
                    problems.append(Problem("no_skill", f"no final /skill message in the log; "
                                            f"used {json_path.name} beside it", participant, c_name))
                else:
                    problems.append(Problem("bad_skill", err, participant, c_name))
            else:
                n_snap = len(run.skills)
                snap = f" ({n_snap} intermediate snapshot(s) not used)" if n_snap else ""
                problems.append(Problem("no_skill", f"no final skill{snap}; left out of the "
                                        "robustness results", participant, c_name))
        pre_d = c.pre_edit_skill.skill if c.pre_edit_skill is not None else None
        pre = _skill_from(pre_d, participant, c_name, "pre-edit skill", problems)
        if pre is None and pre_d is None:
            json_path = pdir / f"{pos}_{c_name}_{task}_pre_edit.json" if pos and task else None
            if json_path is not None and json_path.exists():
                pre, _ = read_skill_file(json_path)
            row["_pre_missing"] = pre is None   # a problem only for a kgui condition (_fit_design)
        row["skill"] = skill
        row["pre_edit_skill"] = pre
        row["skill_hash"] = skill.content_hash() if skill is not None else None
        row["pre_edit_skill_hash"] = pre.content_hash() if pre is not None else None
        row["n_keyframes"] = len(skill) if skill is not None else None
        rows.append(row)
    return rows, problems, info


def own_answers(inst: Any, answers: Any, participant: str, condition: str | None,
                problems: list[Problem], score: bool = True) -> dict[str, Any]:
    """An own instrument's columns from one survey's answers (study.log SurveyAnswers): each item's
    last answer (a number for likert and number items, text otherwise; None when blank) and, with
    `score` (analysis.design.has_score), its score (study.survey.scale_score; None, and a problem,
    when an item is blank)."""
    from study import survey

    given = answers.by_instrument.get(inst.name, {})
    out: dict[str, Any] = {}
    for q in inst.questions:
        v = _answer(given.get(q.id))
        if q.kind in ("likert", "number"):
            v = _item(v)
        elif v is not None:
            v = str(v)
        out[q.id] = v
    if score and inst.likert_items:
        out[inst.name] = survey.scale_score(inst, out)
        if out[inst.name] is None:
            blank = [q.id for q in inst.likert_items if out[q.id] is None]
            asked = "not answered" if not given else f"item(s) {', '.join(blank)} blank"
            problems.append(Problem("blank_answer", f"{inst.name} {asked}: no {inst.name} score; left out of "
                                    f"the {inst.name} {'tests' if condition else 'description'}",
                                    participant, condition))
    return out


def _rating(answers: list, what: str, participant: str, condition: str,
            problems: list[Problem]) -> float | None:
    value = _answer(answers[-1]) if answers else None
    if not answers:
        problems.append(Problem("blank_answer", f"no {what} rating in the log; left out of "
                                f"the {what} tests", participant, condition))
        return None
    if value is None:
        problems.append(Problem("blank_answer", f"{what} rating left blank; left out of the "
                                f"{what} tests", participant, condition))
        return None
    try:
        value = float(value)
        if not math.isfinite(value):
            raise ValueError
    except (TypeError, ValueError):
        problems.append(Problem("bad_answer", f"{what} answer {answers[-1]!r} is not a number; "
                                f"left out of the {what} tests", participant, condition))
        return None
    return value


def _skill_from(d: Any, participant: str, condition: str, what: str,
                problems: list[Problem]) -> Skill | None:
    if d is None:
        return None
    try:
        return Skill.from_dict(d, where=f"{participant} {condition} {what}")
    except (SkillFormatError, ValueError, TypeError, RecursionError, OverflowError) as e:
        problems.append(Problem("bad_skill", f"{what} in the log is invalid: {e}", participant, condition))
        return None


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


# ---------------------------------------------------------------------------------------------
# CSV -> rows
# ---------------------------------------------------------------------------------------------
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
            x = pd.Series([_float_or_nan(v) for v in x], index=x.index, dtype=float)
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
                why = f"is outside {_bound(low)}..{_bound(high)}" + (" or not a whole number" if integer else "")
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
    return StudyData(_frame(t, design), _cap(problems), path, "csv", design,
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


def _cap(problems: list[Problem]) -> list[Problem]:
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
