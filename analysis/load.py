"""From session logs (or a tidy CSV) to one tidy table: one row per participant x condition.

`load(path)` takes a folder of sessions (`<folder>/<participant>/session.mcap`, see
docs/log-format.md) or a CSV (columns in docs/analysis.md) and returns a `StudyData`: the
table plus a list of `Problem`s, everything that was skipped, missing or repaired and why.
Nothing is dropped or guessed silently: a value that cannot be read is NaN/None in the table and
a line in `problems`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pandas as pd

from ckf.skill import Skill, SkillFormatError
from study.log import read_session, segment_paths

CONDITIONS = ("K", "G", "KG")
#: The paper's names of the modes, in the order its Table I uses (GUI, Kinesthetic, K-GUI).
MODE_NAMES = {"G": "GUI", "K": "Kinesthetic", "KG": "K-GUI"}
TABLE_ORDER = ("G", "K", "KG")
TASK_NAMES = {"platter": "Platter", "pour": "Pour", "box": "Close Box Lid"}

#: Columns of the tidy table, in order (object columns `skill` and `pre_edit_skill` last).
COLUMNS = ("participant", "condition", "mode", "position", "order", "task", "teaching_time_s",
           "locked", "n_demonstrations", "n_keyframes", "n_gui_edits", "difficulty", "preference",
           "comments", "env_successes", "env_total", "pre_edit_env_successes", "pre_edit_env_total",
           "skill_hash", "pre_edit_skill_hash", "source", "skill", "pre_edit_skill")

#: CSV columns that must be present, and the optional ones the loader understands.
CSV_REQUIRED = ("participant", "condition", "position", "skill", "teaching_time_s", "difficulty",
                "preference", "env_successes", "env_total")
CSV_OPTIONAL = ("order", "locked", "n_demonstrations", "n_keyframes", "n_gui_edits", "comments",
                "pre_edit_env_successes", "pre_edit_env_total", "skill_hash", "pre_edit_skill_hash",
                "skill_file", "pre_edit_skill_file")

_PREFERENCE_WORDS = {
    "k": "K", "kin": "K", "kinesthetic": "K", "kinaesthetic": "K", "kinesthetic teaching": "K",
    "g": "G", "gui": "G", "gui teaching": "G",
    "kg": "KG", "k-gui": "KG", "k gui": "KG", "kgui": "KG", "k+gui": "KG", "kin+gui": "KG",
    "kinesthetic+gui": "KG", "kinesthetic + gui": "KG", "kinesthetic-gui": "KG",
    "kinesthetic then gui": "KG", "kinesthetic with gui": "KG", "k-g": "KG",
    "kinesthetic and gui": "KG", "kinesthetic followed by gui": "KG",
}


@dataclasses.dataclass
class Problem:
    """Something the analysis could not use as it is, and what it did about it."""

    kind: str          # damaged_log, unreadable_log, no_log, missing_condition, blank_answer,
                       # bad_answer, no_skill, bad_skill, no_teaching_time, bad_row, ...
    message: str
    participant: str | None = None
    condition: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def __str__(self) -> str:
        who = self.participant or "(study)"
        if self.condition:
            who += f" / {MODE_NAMES.get(self.condition, self.condition)}"
        return f"{who}: {self.message}"


@dataclasses.dataclass
class StudyData:
    """The tidy table (one row per participant x condition) and the problems found loading it."""

    table: pd.DataFrame
    problems: list[Problem]
    source: Path
    kind: str  # "sessions" or "csv"

    @property
    def participants(self) -> list[str]:
        return sorted(self.table["participant"].unique().tolist()) if len(self.table) else []

    def export(self) -> pd.DataFrame:
        """The table as written to `tidy.csv`: documented CSV columns, skills as hashes.

        Reading this CSV back with `load_csv` gives the same numbers (not the skill objects).
        """
        df = self.table.drop(columns=["skill", "pre_edit_skill"]).rename(columns={"task": "skill"})
        return df


def normalize_preference(answer: Any) -> str | None:
    """'K', 'kinesthetic', 'K-GUI', 'kin+gui', 'GUI', ... -> 'K' / 'G' / 'KG'; None if unknown."""
    if answer is None or (isinstance(answer, float) and math.isnan(answer)):
        return None
    text = re.sub(r"\s+", " ", str(answer).strip().lower())
    text = text.replace("–", "-").replace("_", "-")
    if text in _PREFERENCE_WORDS:
        return _PREFERENCE_WORDS[text]
    text2 = text.replace(" ", "")
    for k, v in _PREFERENCE_WORDS.items():
        if text2 == k.replace(" ", ""):
            return v
    return None


def load(path: str | Path) -> StudyData:
    """A sessions folder or a CSV file -> StudyData."""
    path = Path(path)
    if path.is_dir():
        return load_sessions(path)
    if path.suffix.lower() in (".csv", ".tsv", ".txt") and path.is_file():
        return load_csv(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such folder or CSV file")
    raise ValueError(f"{path}: expected a folder of sessions or a .csv file")


# ---------------------------------------------------------------------------------------------
# Reading the MCAP log
# ---------------------------------------------------------------------------------------------
@dataclasses.dataclass
class _Messages:
    messages: list[tuple[str, dict]]   # (topic, message) in log order
    problems: list[str]                # what was lost, in words
    fatal: bool = False                # nothing could be read


def session_segments(folder: Path) -> list[Path]:
    """`session.mcap`, `session.1.mcap`, `session.2.mcap`, ... in order (the study's own rule)."""
    return segment_paths(folder)


def read_messages(folder: str | Path) -> _Messages:
    """Every decoded message of a participant's log, salvaging damaged files (`study.log`)."""
    log = read_session(Path(folder))
    msgs = [(str(ch), m) for ch, m in log.messages if isinstance(m, dict)]
    problems = [seg.describe() for seg in log.segments if not seg.ok]
    if log.missing:
        i, ch, fields = log.missing[0]
        problems.append(f"{len(log.missing)} message(s) lack required fields, e.g. {ch} missing "
                        f"{', '.join(fields)}")
    return _Messages(msgs, problems, fatal=not msgs)


# ---------------------------------------------------------------------------------------------
# Sessions -> rows
# ---------------------------------------------------------------------------------------------
def _is_report_folder(p: Path) -> bool:
    return any((p / n).exists() for n in ("report.md", "stats.json", ".cache"))


def participant_folders(folder: Path) -> tuple[list[Path], list[Problem]]:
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


def load_sessions(folder: str | Path) -> StudyData:
    """Every session under `folder` -> StudyData (see module docstring)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a folder")
    pfolders, problems = participant_folders(folder)
    rows: list[dict] = []
    per_folder = [(pdir, *_session_rows(pdir)) for pdir in pfolders]
    # two folders whose logs name the same participant (a copied folder, an id typed twice):
    # merged, one person's rows would silently stand in for the other's in every paired test.
    # Both are kept, each under its (unique) folder name, and reported.
    logged = {pdir: prow[0]["participant"] for pdir, prow, _ in per_folder if prow}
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
    for pdir, prow, pprobs in per_folder:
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
        rows.extend(prow)
        problems.extend(pprobs)
    if not pfolders:
        problems.append(Problem("no_sessions", f"no session.mcap found under {folder}"))
    return StudyData(_frame(rows), problems, folder, "sessions")


def _frame(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    for col in ("teaching_time_s", "difficulty", "env_successes", "env_total",
                "pre_edit_env_successes", "pre_edit_env_total"):
        df[col] = pd.to_numeric(df[col], errors="coerce").astype(float)
    for col in ("position", "n_demonstrations", "n_keyframes", "n_gui_edits"):
        df[col] = pd.to_numeric(df[col], errors="coerce").astype("Int64")
    for col in ("skill", "pre_edit_skill"):
        df[col] = df[col].astype(object)
    df["mode"] = df["condition"].map(MODE_NAMES)
    df = df.sort_values(["participant", "position"], kind="stable").reset_index(drop=True)
    return df


def _answer(value: Any) -> Any:
    if value is None:
        return None
    if isinstance(value, str) and not value.strip():
        return None
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _session_rows(pdir: Path) -> tuple[list[dict], list[Problem]]:
    read = read_messages(pdir)
    name = pdir.name
    problems: list[Problem] = []
    starts = [m for t, m in read.messages if t == "/session" and m.get("event") in ("start", "resume")]
    participant = next((str(m["participant"]) for m in starts if m.get("participant")), name)
    for text in read.problems:
        problems.append(Problem("damaged_log", text, participant))
    if read.fatal:
        problems.append(Problem("unreadable_log", "no message could be read from the log; "
                                "participant left out", participant))
        return [], problems

    assignment = next((m.get("assignment") for m in starts if isinstance(m.get("assignment"), dict)), {})
    order = [str(c) for c in assignment.get("order") or []]
    tasks = [str(t) for t in assignment.get("tasks") or []]
    if not starts:
        problems.append(Problem("damaged_log", "no /session start message: the condition order "
                                "comes from the teaching phases found", participant))

    per: dict[str, dict] = {}

    def cond(c: Any) -> dict | None:
        if c not in CONDITIONS:
            return None
        return per.setdefault(c, {"condition": c, "demos": {},
                                  "gui_edits": 0, "final": None, "pre_edit": None, "snapshots": 0,
                                  "difficulty": [], "comments": [], "teaching_time_s": None,
                                  "locked": None, "position": None, "task": None,
                                  "entered": False, "exited": False, "last_tick": None})

    final_survey: dict[str, list] = {"preference": [], "comments": []}
    for topic, m in read.messages:
        if topic == "/phase":
            c = cond(m.get("condition"))
            if c is None or m.get("phase") != "teaching":
                continue
            c["position"] = m.get("position") or c["position"]
            c["task"] = m.get("task") or c["task"]
            if m.get("event") == "enter":
                c["entered"] = True
            elif m.get("event") == "exit":
                c["exited"] = True
                if isinstance(m.get("teaching_time_s"), (int, float)):
                    c["teaching_time_s"] = float(m["teaching_time_s"])
                c["locked"] = bool(m["locked"]) if "locked" in m else c["locked"]
        elif topic == "/timer":
            c = cond(m.get("condition"))
            if c is not None and isinstance(m.get("elapsed_s"), (int, float)):
                c["last_tick"] = float(m["elapsed_s"])
        elif topic == "/teach/kinesthetic":
            c = cond(m.get("condition"))
            if c is None:
                continue
            d = m.get("demonstration")
            ev = m.get("event")
            # in log order: a discarded index can be recorded again (indices are reused)
            if ev == "demonstration_ended":
                c["demos"][d] = True
            elif ev == "demonstration_discarded":
                c["demos"].pop(d, None)
        elif topic == "/teach/gui":
            c = cond(m.get("condition"))
            if c is not None and m.get("event") not in ("selected", None):
                c["gui_edits"] += 1
        elif topic == "/skill":
            c = cond(m.get("condition"))
            if c is None:
                continue
            c["position"] = c["position"] or m.get("position")
            c["task"] = c["task"] or m.get("task")
            reason = m.get("reason")
            if reason in ("final", "pre_edit"):
                c["final" if reason == "final" else "pre_edit"] = m.get("skill")
            else:
                c["snapshots"] += 1
        elif topic == "/survey":
            inst = m.get("instrument")
            c = cond(m.get("condition"))
            if inst == "difficulty" and c is not None:
                c["difficulty"].append(m.get("answer"))
            elif inst == "comments":
                (c["comments"] if c is not None else final_survey["comments"]).append(m.get("answer"))
            elif inst == "preference" and m.get("condition") is None:
                final_survey["preference"].append(m.get("answer"))

    if not order:
        order = [c for c, _ in sorted(per.items(), key=lambda kv: kv[1]["position"] or 99)]
    order_text = "-".join(order)

    # preference: the last answer given (a resumed session may ask twice)
    preference = None
    if not final_survey["preference"]:
        problems.append(Problem("blank_answer", "no preference answer in the log (final survey "
                                "missing); left out of the preference test", participant))
    else:
        raw = _answer(final_survey["preference"][-1])
        if raw is None:
            problems.append(Problem("blank_answer", "preference question left blank; left out of "
                                    "the preference test", participant))
        else:
            preference = normalize_preference(raw)
            if preference is None:
                problems.append(Problem("bad_answer", f"preference answer {raw!r} is not a mode "
                                        "(K, G or KG); left out of the preference test", participant))
    comments = "; ".join(str(a) for a in map(_answer, final_survey["comments"]) if a is not None)

    rows = []
    for c_name in order:
        if c_name not in per:
            problems.append(Problem("missing_condition", "condition has no data in the log "
                                    "(not reached, or lost); left out of the paired tests",
                                    participant, c_name))
    for c_name, c in per.items():
        if not order or c_name not in order:
            if order:
                problems.append(Problem("bad_row", f"condition {c_name} is not in the participant's "
                                        f"order {order_text}", participant, c_name))
        pos = c["position"] or (order.index(c_name) + 1 if c_name in order else None)
        task = c["task"] or (tasks[pos - 1] if pos and pos <= len(tasks) else None)
        row = {"participant": participant, "condition": c_name, "position": pos, "order": order_text,
               "task": task, "teaching_time_s": c["teaching_time_s"], "locked": c["locked"],
               "n_demonstrations": len(c["demos"]) if c_name in ("K", "KG") else 0,
               "n_gui_edits": c["gui_edits"], "preference": preference,
               "comments": "; ".join(filter(None, ["; ".join(str(a) for a in map(_answer, c["comments"])
                                                              if a is not None), comments])) or None,
               "source": str(pdir)}
        if c["teaching_time_s"] is None:
            extra = (f" (last timer tick at {c['last_tick']:.0f} s, not used)"
                     if c["last_tick"] is not None else "")
            what = "teaching phase never ended" if not c["exited"] else "teaching exit has no time"
            problems.append(Problem("no_teaching_time", f"{what}{extra}; left out of the "
                                    "teaching-time tests", participant, c_name))
        diffs = c["difficulty"]
        difficulty = _answer(diffs[-1]) if diffs else None
        if not diffs:
            problems.append(Problem("blank_answer", "no difficulty rating in the log; left out of "
                                    "the difficulty tests", participant, c_name))
        elif difficulty is None:
            problems.append(Problem("blank_answer", "difficulty rating left blank; left out of the "
                                    "difficulty tests", participant, c_name))
        else:
            try:
                difficulty = float(difficulty)
                if not math.isfinite(difficulty):
                    raise ValueError
            except (TypeError, ValueError):
                problems.append(Problem("bad_answer", f"difficulty answer {diffs[-1]!r} is not a "
                                        "number; left out of the difficulty tests", participant, c_name))
                difficulty = None
        row["difficulty"] = difficulty

        skill, pre = None, None
        skill = _skill_from(c["final"], participant, c_name, "final skill", problems)
        if skill is None and c["final"] is None:
            json_path = pdir / f"{pos}_{c_name}_{task}.json" if pos and task else None
            if json_path is not None and json_path.exists():
                try:
                    skill = Skill.load(json_path)
                    problems.append(Problem("no_skill", f"no final /skill message in the log; "
                                            f"used {json_path.name} beside it", participant, c_name))
                except (SkillFormatError, OSError) as e:
                    problems.append(Problem("bad_skill", f"{json_path.name}: {e}", participant, c_name))
            else:
                snap = (f" ({c['snapshots']} intermediate snapshot(s) not used)"
                        if c["snapshots"] else "")
                problems.append(Problem("no_skill", f"no final skill{snap}; left out of the "
                                        "robustness results", participant, c_name))
        if c_name == "KG":
            pre = _skill_from(c["pre_edit"], participant, c_name, "pre-edit skill", problems)
            if pre is None and c["pre_edit"] is None:
                json_path = pdir / f"{pos}_KG_{task}_pre_edit.json" if pos and task else None
                if json_path is not None and json_path.exists():
                    try:
                        pre = Skill.load(json_path)
                    except (SkillFormatError, OSError):
                        pre = None
                if pre is None:
                    problems.append(Problem("no_skill", "no pre-edit skill (K-GUI before the GUI "
                                            "edits); left out of the before/after comparison",
                                            participant, c_name))
        row["skill"] = skill
        row["pre_edit_skill"] = pre
        row["skill_hash"] = skill.content_hash() if skill is not None else None
        row["pre_edit_skill_hash"] = pre.content_hash() if pre is not None else None
        row["n_keyframes"] = len(skill) if skill is not None else None
        rows.append(row)
    return rows, problems


def _skill_from(d: Any, participant: str, condition: str, what: str,
                problems: list[Problem]) -> Skill | None:
    if d is None:
        return None
    try:
        return Skill.from_dict(d, where=f"{participant} {condition} {what}")
    except SkillFormatError as e:
        problems.append(Problem("bad_skill", f"{what} in the log is invalid: {e}", participant, condition))
        return None


# ---------------------------------------------------------------------------------------------
# CSV -> rows
# ---------------------------------------------------------------------------------------------
def load_csv(path: str | Path) -> StudyData:
    """A tidy CSV (columns in docs/analysis.md) -> StudyData.

    `skill` is the skill taught (task: platter, pour, box); `condition` is K, G or KG (the
    mode names Kinesthetic, GUI, K-GUI are accepted too). Blank cells are missing values.
    """
    path = Path(path)
    raw = pd.read_csv(path, sep=None if path.suffix.lower() == ".tsv" else ",", engine="python",
                      dtype=str, keep_default_na=False)
    raw.columns = [c.strip() for c in raw.columns]
    if "skill" not in raw.columns and "task" in raw.columns:
        raw = raw.rename(columns={"task": "skill"})
    missing = [c for c in CSV_REQUIRED if c not in raw.columns]
    problems: list[Problem] = []
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}; a results CSV needs "
                         f"{', '.join(CSV_REQUIRED)} (see docs/analysis.md)")
    unknown = [c for c in raw.columns if c not in CSV_REQUIRED + CSV_OPTIONAL + ("mode", "source")]
    if unknown:
        problems.append(Problem("extra_columns", f"columns not used: {', '.join(unknown)}"))

    def num(v: str, what: str, p: str, c: str | None) -> float | None:
        v = (v or "").strip()
        if not v or v.lower() in ("na", "nan", "none", "null"):
            return None
        try:
            x = float(v)
        except ValueError:
            problems.append(Problem("bad_answer", f"{what} {v!r} is not a number; treated as "
                                    "missing", p, c))
            return None
        return x if math.isfinite(x) else None

    rows = []
    seen = set()
    prefs: dict[str, set] = {}
    for i, r in raw.iterrows():
        line = i + 2
        p = r["participant"].strip()
        c_raw = r["condition"].strip()
        c = c_raw.upper() if c_raw.upper() in CONDITIONS else {
            v.lower(): k for k, v in MODE_NAMES.items()}.get(c_raw.lower(), normalize_preference(c_raw))
        if not p or c not in CONDITIONS:
            problems.append(Problem("bad_row", f"line {line}: participant {p!r}, condition "
                                    f"{c_raw!r}: not a participant x condition row; skipped", p or None))
            continue
        if (p, c) in seen:
            problems.append(Problem("bad_row", f"line {line}: a second row for this participant "
                                    "and condition; skipped", p, c))
            continue
        seen.add((p, c))
        row: dict[str, Any] = {"participant": p, "condition": c, "source": f"{path.name}:{line}"}
        pos = num(r["position"], "position", p, c)
        row["position"] = int(pos) if pos is not None else None
        row["task"] = r["skill"].strip().lower() or None
        row["teaching_time_s"] = num(r["teaching_time_s"], "teaching_time_s", p, c)
        if row["teaching_time_s"] is None:
            problems.append(Problem("no_teaching_time", "no teaching time; left out of the "
                                    "teaching-time tests", p, c))
        row["difficulty"] = num(r["difficulty"], "difficulty", p, c)
        if row["difficulty"] is None:
            problems.append(Problem("blank_answer", "difficulty rating blank; left out of the "
                                    "difficulty tests", p, c))
        pref_raw = _answer(r["preference"])
        pref = normalize_preference(pref_raw)
        if pref_raw is not None and pref is None:
            problems.append(Problem("bad_answer", f"preference {pref_raw!r} is not a mode", p, c))
        prefs.setdefault(p, set()).add(pref)
        row["preference"] = pref
        for col in ("env_successes", "env_total", "pre_edit_env_successes", "pre_edit_env_total"):
            row[col] = num(r[col], col, p, c) if col in raw.columns else None
        s, t = row["env_successes"], row["env_total"]
        if s is not None and (t is None or t <= 0 or s < 0 or s > t):
            problems.append(Problem("bad_answer", f"env_successes {s:g} out of env_total {t} is "
                                    "impossible; robustness treated as missing", p, c))
            row["env_successes"] = row["env_total"] = None
        elif s is None:
            problems.append(Problem("no_skill", "no robustness result (env_successes blank); left "
                                    "out of the robustness results", p, c))
            row["env_total"] = None
        ps, pt = row["pre_edit_env_successes"], row["pre_edit_env_total"]
        if ps is not None and (pt is None or pt <= 0 or ps < 0 or ps > pt):
            problems.append(Problem("bad_answer", f"pre_edit_env_successes {ps:g} out of "
                                    f"pre_edit_env_total {pt} is impossible; the before/after "
                                    "comparison leaves this row out", p, c))
            row["pre_edit_env_successes"] = row["pre_edit_env_total"] = None
        elif ps is None:
            row["pre_edit_env_total"] = None
        for col in ("n_demonstrations", "n_keyframes", "n_gui_edits"):
            v = num(r[col], col, p, c) if col in raw.columns else None
            row[col] = int(v) if v is not None else None
        row["locked"] = (r["locked"].strip().lower() in ("1", "true", "yes")
                         if "locked" in raw.columns and r["locked"].strip() else None)
        row["comments"] = _answer(r["comments"]) if "comments" in raw.columns else None
        row["order"] = r["order"].strip() if "order" in raw.columns else ""
        for col in ("skill_hash", "pre_edit_skill_hash"):
            row[col] = _answer(r[col]) if col in raw.columns else None
        row["skill"] = row["pre_edit_skill"] = None
        for col, key in (("skill_file", "skill"), ("pre_edit_skill_file", "pre_edit_skill")):
            f = _answer(r[col]) if col in raw.columns else None
            if f:
                fp = (path.parent / f) if not Path(f).is_absolute() else Path(f)
                try:
                    row[key] = Skill.load(fp)
                    row[key.replace("skill", "skill_hash")] = row[key].content_hash()
                except (SkillFormatError, OSError) as e:
                    problems.append(Problem("bad_skill", f"{col} {f}: {e}", p, c))
        rows.append(row)

    for p, vals in prefs.items():
        vals.discard(None)
        if len(vals) > 1:
            problems.append(Problem("bad_answer", f"rows disagree on the preference "
                                    f"({', '.join(sorted(vals))}); left out of the preference test", p))
            for row in rows:
                if row["participant"] == p:
                    row["preference"] = None
        elif len(vals) == 1:
            v = next(iter(vals))
            for row in rows:
                if row["participant"] == p:
                    row["preference"] = v
        else:
            problems.append(Problem("blank_answer", "preference blank; left out of the preference "
                                    "test", p))

    # orders and positions
    by_p: dict[str, list[dict]] = {}
    for row in rows:
        by_p.setdefault(row["participant"], []).append(row)
    for p, prow in by_p.items():
        known = [r for r in prow if r["position"] is not None]
        derived = "-".join(r["condition"] for r in sorted(known, key=lambda r: r["position"]))
        for r in prow:
            if not r["order"]:
                r["order"] = derived
        present = {r["condition"] for r in prow}
        for c in CONDITIONS:
            if c not in present:
                problems.append(Problem("missing_condition", "no row for this condition; left out "
                                        "of the paired tests", p, c))
    return StudyData(_frame(rows), problems, path, "csv")


def complete_cases(table: pd.DataFrame, column: str, conditions: Iterable[str] = CONDITIONS
                   ) -> pd.DataFrame:
    """participant x condition matrix of `column`, only participants with a value in every condition."""
    conditions = list(conditions)
    sub = table[table["condition"].isin(conditions)]
    wide = sub.pivot_table(index="participant", columns="condition", values=column, aggfunc="first")
    wide = wide.reindex(columns=conditions)
    return wide.dropna().astype(float)
