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

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from analysis.design import Design, has_score, sus_score, tlx_scores
from analysis.load_csv import load_csv
from analysis.tidy_data import (COLUMNS, INSTRUMENT_COLUMNS, ITEM_COLUMNS, MAX_SKILL_BYTES, AnalysisInputError, Problem,
                                StudyData, complete_cases, item_number, normalize_preference, read_skill_file,
                                tidy_frame)
from ckf.skill import Skill, SkillFormatError
from study.log import segment_paths

#: what callers import from here (the readers' shared types live in analysis.tidy_data)
__all__ = ["COLUMNS", "MAX_SKILL_BYTES", "AnalysisInputError", "Problem", "StudyData", "complete_cases", "load",
           "load_csv", "load_sessions", "normalize_preference", "participant_folders", "read_skill_file",
           "session_segments", "own_answers"]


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
    return StudyData(tidy_frame(rows, design), problems, folder, "sessions", design)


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
        if r.pop("_pre_missing", False) and design.mode_has(r["condition"], "opens_editor"):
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
            row.update({c: item_number(inst["sus"].get(c)) for c in ITEM_COLUMNS})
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
            v = item_number(v)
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


