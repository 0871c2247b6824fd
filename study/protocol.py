"""Study protocols: TOML files (see `protocols/kurenkov2015.toml`), loaded and validated.

`load_protocol(path)` returns a `Protocol` or raises `ProtocolError` listing every problem;
`check_protocol(path)` returns the list of `Issue`s (line, field, message) without raising.
Line numbers come from finding each key's line in the TOML text (tomllib gives none):
`study.protocol_lines`. What a protocol is once read (Protocol, Condition, the vocabularies,
Issue, ProtocolError) is `study.protocol_model`; its names are importable from here too.

The check refuses what the runner cannot run (a protocol that passes it runs): times that are
not finite positive numbers of seconds, a warning not before the limit, a tick interval outside
[MIN_TICK_S, MAX_TICK_S], condition ids that are empty, not safe in a file name or duplicated
(also when differing only in case), a file that is not UTF-8 text, larger than MAX_FILE_BYTES or
nested deeper than TOML's parser allows, and numbers too large to be meant.

An optional `[between]` table declares a between-subjects factor (`factor = "group"` and two or more
`[[between.levels]]` with `id`, `name` and optionally `conditions`, the conditions that level's
participants get; default all): each new participant is assigned a level (study.counterbalance),
or, for a measured factor (`measured = true`, e.g. novice / expert), the experimenter records it
(`study session --level expert`); the start record carries it. `Protocol.design_kind` says what
the analysis compares: "within" (every participant every condition, no factor), "mixed" (a
factor; each participant two or more conditions) or "between" (each participant one condition).
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from study import protocol_instruments
from study.protocol_lines import add_hint, field_name, key_lines, line_for
from study.protocol_model import (COUNTERBALANCE_METHODS, DEFAULT_PROTOCOL, FEEDBACK, MODES, PRACTICE_BEFORE,
                                  TASK_ASSIGNMENTS, BetweenFactor, Condition, Issue, Level, Protocol, ProtocolError,
                                  design_kind, known_tasks)

#: the model's names, importable from here as before (study.protocol is the protocol's public module)
__all__ = ["COUNTERBALANCE_METHODS", "DEFAULT_PROTOCOL", "FEEDBACK", "MODES", "PRACTICE_BEFORE", "TASK_ASSIGNMENTS",
           "BetweenFactor", "Condition", "Issue", "Level", "Protocol", "ProtocolError", "check_protocol",
           "design_kind", "known_tasks", "load_protocol", "parse_protocol", "protocol_from_dict", "read_text"]

#: Limits of what the runner can run (see the module docstring).
MAX_FILE_BYTES = 1_000_000
MIN_TICK_S, MAX_TICK_S = 0.1, 5.0  # the log contract's tick interval is at most 5 s
MAX_TEACHING_LIMIT_S = 24 * 3600.0
MAX_SEED = 2**63 - 1
MAX_FULL_ORDERS_CONDITIONS = 6  # "full" counterbalancing of 7 conditions would be 5,040 orders
CONDITION_ID = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,15}")


# -- validation --------------------------------------------------------------------------------
class _Checker:
    def __init__(self, lines: dict[tuple, int]):
        self.lines, self.issues = lines, []

    def err(self, path: tuple, message: str) -> None:
        self.issues.append(Issue(line_for(self.lines, path), field_name(path), message))

    def table(self, data: Any, path: tuple, allowed: dict[str, bool]) -> dict:
        """Check a table: unknown keys and missing required keys (allowed: key -> required)."""
        if not isinstance(data, dict):
            self.err(path, f"expected a table, got {type(data).__name__} {data!r:.40}. Fix: write it as a "
                           f"[{field_name(path)}] table (see protocols/kurenkov2015.toml)")
            return {}
        for key in data:
            if key not in allowed:
                self.err(path + (key,), f"unknown field. Fix: remove it, or check its spelling (known here: "
                                        f"{', '.join(allowed)})")
        for key, required in allowed.items():
            if required and key not in data:
                self.err(path, f"missing required field '{key}'. Fix: {add_hint(path, key)}")
        return data

    def typed(self, data: dict, path: tuple, key: str, types: tuple, default: Any = None, what: str = "") -> Any:
        if key not in data:
            return default
        v = data[key]
        if isinstance(v, bool) and bool not in types:
            ok = False
        else:
            ok = isinstance(v, types)
        if not ok:
            want = what or ' or '.join(t.__name__ for t in types)
            self.err(path + (key,), f"expected {want}, got {v!r:.60}. Fix: write {key} as {want}")
            return default
        return v


def _validate(data: dict, lines: dict[tuple, int]) -> tuple[list[Issue], dict]:
    c = _Checker(lines)
    top = c.table(data, (), {"study": True, "introduction": False, "conditions": True, "tasks": True,
                             "counterbalance": False, "practice": True, "timing": True, "surveys": True,
                             "analysis": False, "between": False, "instruments": False})
    out: dict[str, Any] = {}

    st = c.table(top.get("study", {}), ("study",), {"name": True, "title": False, "participants": False})
    out["name"] = c.typed(st, ("study",), "name", (str,), "")
    out["title"] = c.typed(st, ("study",), "title", (str,), "")
    out["participants"] = c.typed(st, ("study",), "participants", (int,), None, "a whole number")
    if out["participants"] is not None and out["participants"] < 1:
        c.err(("study", "participants"), "must be at least 1. Fix: the number of participants planned, e.g. 12")

    intro = c.table(top.get("introduction", {}), ("introduction",), {"text": False})
    out["introduction"] = (c.typed(intro, ("introduction",), "text", (str,), "") or "").strip()

    conds = top.get("conditions", [])
    cond_objs = []
    if not isinstance(conds, list) or not conds:
        c.err(("conditions",), "expected one or more [[conditions]] tables. Fix: add a [[conditions]] table "
                               "(id, mode, instructions) per condition")
        conds = []
    seen = set()
    for i, cd in enumerate(conds):
        p = ("conditions", i)
        cd = c.table(cd, p, {"id": True, "name": False, "mode": True, "description": False, "instructions": False,
                             "feedback": False, "learn_method": False})
        cid = c.typed(cd, p, "id", (str,), "")
        if "id" in cd and isinstance(cd["id"], str) and not CONDITION_ID.fullmatch(cid):
            c.err(p + ("id",), f"{cid!r} is not a short id (it names the condition's skill files). Fix: use 1-16 "
                               "letters, digits or '_', starting with a letter, e.g. id = \"K\"")
        if cid and cid.lower() in seen:
            c.err(p + ("id",), f"duplicate condition id {cid!r} (ids must differ also when case is ignored: "
                               "they name files). Fix: give each condition its own id")
        seen.add(cid.lower())
        feedback = c.typed(cd, p, "feedback", (str,), "none")
        if feedback not in FEEDBACK:
            c.err(p + ("feedback",), f"unknown feedback {feedback!r}. Fix: use one of {', '.join(map(repr, FEEDBACK))}")
            feedback = "none"
        mode = c.typed(cd, p, "mode", (str,), "")
        if "mode" in cd and mode not in MODES:
            c.err(p + ("mode",), f"unknown mode {mode!r}. Fix: use one of {', '.join(MODES)}")
        learn_method = _learn_method(c, cd, p, mode)
        cond_objs.append(Condition(cid, c.typed(cd, p, "name", (str,), cid) or cid, mode,
                                   (c.typed(cd, p, "description", (str,), "") or "").strip(),
                                   (c.typed(cd, p, "instructions", (str,), "") or "").strip(), feedback, learn_method))
    out["conditions"] = tuple(cond_objs)

    tasks = c.table(top.get("tasks", {}), ("tasks",), {"order": True, "descriptions": False,
                                                         "assignment": False})
    order = c.typed(tasks, ("tasks",), "order", (list,), [], "a list of task names")
    known = known_tasks()
    for j, t in enumerate(order):
        if not isinstance(t, str) or t not in known:
            c.err(("tasks", "order"), f"item {j + 1}: unknown task {t!r}. Fix: use known tasks: {', '.join(known)}")
    if len(set(map(str, order))) != len(order):
        c.err(("tasks", "order"), "a task appears twice. Fix: each position teaches its own task; list each once")
    assignment = c.typed(tasks, ("tasks",), "assignment", (str,), "by_position", "text in quotes")
    if assignment not in TASK_ASSIGNMENTS:
        c.err(("tasks", "assignment"), f"unknown assignment {assignment!r}. Fix: use one of "
                                       f"{', '.join(map(repr, TASK_ASSIGNMENTS))} (by_position: position i teaches "
                                       "tasks.order[i]; crossed: every condition teaches every task; latin: tasks "
                                       "counterbalanced across conditions)")
        assignment = "by_position"
    per = _per_participant(top.get("between"), len(conds))
    if assignment == "crossed":
        if order and len(order) < 2:
            c.err(("tasks", "order"), "crossed assignment with one task crosses nothing (every condition would "
                                      "teach the same task once). Fix: list two or more tasks, or write "
                                      "assignment = \"by_position\"")
    elif conds and order and len(order) != per:
        how = ("each participant teaches one task per condition" if assignment == "by_position" else
               "latin assignment gives each participant one task per condition, the tasks counterbalanced")
        cross = " (or assignment = \"crossed\": every condition teaches every task)"
        if per == len(conds):
            c.err(("tasks", "order"), f"{len(order)} tasks for {len(conds)} conditions: {how}. Fix: give as many "
                                      f"tasks as conditions{cross}")
        else:
            c.err(("tasks", "order"), f"{len(order)} tasks, but a participant gets up to {per} condition(s) "
                                      f"([[between.levels]] conditions) and {how}. "
                                      f"Fix: give {per} task(s){cross}")
    out["task_assignment"] = assignment
    descs = c.typed(tasks, ("tasks",), "descriptions", (dict,), {}, "a table of task = text")
    for k, v in descs.items():
        if not isinstance(v, str):
            c.err(("tasks", "descriptions", k), "expected text. Fix: write the task's description in quotes")
    out["tasks"] = tuple(str(t) for t in order)
    out["task_descriptions"] = dict(descs)

    cb = c.table(top.get("counterbalance", {}), ("counterbalance",), {"method": False, "seed": False})
    method = c.typed(cb, ("counterbalance",), "method", (str,), "auto")
    if method not in COUNTERBALANCE_METHODS:
        c.err(("counterbalance", "method"), f"unknown method {method!r}. Fix: use one of "
                                            f"{', '.join(COUNTERBALANCE_METHODS)}")
    seed = c.typed(cb, ("counterbalance",), "seed", (int,), 0, "a whole number")
    if not 0 <= seed <= MAX_SEED:
        c.err(("counterbalance", "seed"), f"must be a whole number from 0 to {MAX_SEED}. Fix: e.g. seed = 2015")
        seed = 0
    if method == "full" and len(cond_objs) > MAX_FULL_ORDERS_CONDITIONS:
        c.err(("counterbalance", "method"), f"\"full\" counterbalancing of {len(cond_objs)} conditions needs "
                                            f"{len(cond_objs)}! orders. Fix: method = \"latin\" (or \"auto\")")
    if method == "full" and out["task_assignment"] != "by_position" and len(order) > MAX_FULL_ORDERS_CONDITIONS:
        c.err(("counterbalance", "method"), f"\"full\" counterbalancing of {len(order)} tasks (tasks.assignment = "
                                            f"\"{out['task_assignment']}\") needs {len(order)}! task orders. Fix: "
                                            "method = \"latin\" (or \"auto\")")
    out["counterbalance_method"], out["counterbalance_seed"] = method, seed

    pr = c.table(top.get("practice", {}), ("practice",), {"task": True, "description": False, "timed": False,
                                                         "instructions": True, "before": False})
    before = c.typed(pr, ("practice",), "before", (str,), "condition", "text in quotes")
    if before not in PRACTICE_BEFORE:
        c.err(("practice", "before"), f"unknown value {before!r}. Fix: use \"condition\" (practice before a "
                                      "condition's first teaching run) or \"each_run\" (before every run)")
        before = "condition"
    out["practice_before"] = before
    ptask = c.typed(pr, ("practice",), "task", (str,), "")
    if "task" in pr and ptask not in known:
        c.err(("practice", "task"), f"unknown task {ptask!r}. Fix: use a known task: {', '.join(known)}")
    out["practice_task"] = ptask
    out["practice_description"] = (c.typed(pr, ("practice",), "description", (str,), "") or "").strip()
    out["practice_timed"] = c.typed(pr, ("practice",), "timed", (bool,), False, "true or false")
    if out["practice_timed"] is True:  # the runner times teaching only, as the paper did
        c.err(("practice", "timed"), "timed practice is not supported: practice is untimed, as in the "
                                     "paper. Fix: write timed = false or remove the key")
    instr = c.typed(pr, ("practice",), "instructions", (dict,), {}, "a table of mode = text")
    for k, v in instr.items():
        if k not in MODES:
            c.err(("practice", "instructions", k), f"unknown mode {k!r}. Fix: use one of {', '.join(MODES)}")
        elif not isinstance(v, str) or not v.strip():
            c.err(("practice", "instructions", k), "expected the text the experimenter reads. Fix: write it in "
                                                   "quotes (or triple quotes for several lines)")
    if "instructions" in pr:
        for mode in sorted({cd.mode for cd in cond_objs if cd.mode in MODES}):
            if mode not in instr:
                c.err(("practice", "instructions"), f"no practice instructions for mode '{mode}'. Fix: add "
                                                    f"{mode} = \"...\" (the text the experimenter reads) here")
    out["practice_instructions"] = {k: v.strip() for k, v in instr.items() if isinstance(v, str)}

    tm = c.table(top.get("timing", {}), ("timing",), {"teaching_limit_s": True, "warning_s": True, "tick_s": False})
    limit = _seconds(c, tm, "teaching_limit_s", 600.0, 0.0, MAX_TEACHING_LIMIT_S, "teaching_limit_s = 600")
    warn = _seconds(c, tm, "warning_s", 540.0, 0.0, MAX_TEACHING_LIMIT_S, "warning_s = 540")
    tick = _seconds(c, tm, "tick_s", 1.0, MIN_TICK_S, MAX_TICK_S, "tick_s = 1")
    if limit is not None and warn is not None and warn >= limit:
        c.err(("timing", "warning_s"), f"the warning ({warn:g} s) must come before the end of teaching "
                                       f"(teaching_limit_s = {limit:g}). Fix: e.g. warning_s = {limit * 0.9:g}")
    out["teaching_limit_s"], out["warning_s"], out["tick_s"] = limit or 600.0, warn or 540.0, tick or 1.0

    # the surveys: own instruments ([[instruments]]) and the [surveys] lists (study.protocol_instruments)
    own = (protocol_instruments.parse_instruments(c, top["instruments"], _TAKEN_COLUMNS, _TAKEN_PREFIXES)
           if "instruments" in top else {})
    sv = c.table(top.get("surveys", {}), ("surveys",), {"before": False, "after_condition": False, "final": False,
                                                        "wording": False})
    out.update(protocol_instruments.parse_surveys(c, sv, own))
    out["own_instruments"] = own
    out["between"] = _between(c, top["between"], out["conditions"]) if "between" in top else None
    if out["between"] is not None and "preference" in out["surveys_final"]:
        one = [lv.id for lv in out["between"].levels if len(lv.conditions) == 1]
        if one:
            c.err(("surveys", "final"), f"the preference question asks which condition a participant would "
                                        f"choose, but level(s) {', '.join(one)} get one condition only. Fix: "
                                        "remove \"preference\" from surveys.final, or give those levels two or "
                                        "more conditions")
    plan_between = top.get("analysis", {}).get("between") if isinstance(top.get("analysis"), dict) else None
    if out["between"] is not None and isinstance(plan_between, str) and plan_between != out["between"].factor:
        c.err(("analysis", "between"), f"names {plan_between!r} but [between] declares the factor "
                                       f"{out['between'].factor!r}. Fix: remove [analysis] between (the "
                                       "declared factor is analysed) or make the two agree")
    from study import analysis_plan  # the declared analysis plan ([analysis]), its own module
    kind = design_kind(tuple(cd.id for cd in cond_objs), out["between"])
    groups = len({lv.conditions[0] for lv in out["between"].levels}) if kind == "between" else None
    if out["between"] is not None and out["between"].factor.lower() in {k.lower() for k in own}:
        c.err(("between", "factor"), f"{out['between'].factor!r} is also the id of an [[instruments]] table; both "
                                     "would name one column. Fix: give the factor or the instrument another name")
    # an own instrument asked after each condition is a measure (its score) the plan may name
    scored = tuple(n for n in out["surveys_after_condition"] if n in own and own[n].likert_items)
    for path, message in analysis_plan.problems(top.get("analysis"), len(cond_objs),
                                                out["surveys_after_condition"] + out["surveys_final"],
                                                kind, groups, scored):
        c.err(path, message)
    return c.issues, out


#: What the analysis already names; a between factor of the same name would overwrite it.
_TAKEN_COLUMNS = ("participant", "condition", "mode", "position", "order", "task", "skill", "source", "locked",
                  "teaching_time_s", "difficulty", "preference", "comments", "skill_file", "skill_hash")
_TAKEN_PREFIXES = ("tlx_", "sus_", "env_", "pre_edit_", "n_")


def _learn_method(c: _Checker, cd: dict, p: tuple, mode: str) -> str:
    """A condition's learn_method (ckf.learn's methods; only where demonstrations are learned from)."""
    method = c.typed(cd, p, "learn_method", (str,), "paper") or "paper"
    if "learn_method" not in cd:
        return method
    from ckf.learn import METHODS  # (only when a protocol names one: ckf.learn imports scikit-learn)

    if method not in METHODS:
        c.err(p + ("learn_method",), f"unknown learn_method {method!r}. Fix: use one of {', '.join(map(repr, METHODS))}")
        return "paper"
    if mode == "gui":
        c.err(p + ("learn_method",), "a gui condition learns nothing from demonstrations. Fix: remove learn_method, "
                                     "or use mode = \"kinesthetic\" or \"kgui\"")
    return method


def _per_participant(between: Any, n_conditions: int) -> int:
    """The most conditions a participant gets, read leniently from a raw `[between]` table."""
    levels = between.get("levels") if isinstance(between, dict) else None
    if not isinstance(levels, list):
        return n_conditions
    sizes = [len(lv["conditions"]) if isinstance(lv, dict) and isinstance(lv.get("conditions"), list)
             and lv["conditions"] else n_conditions for lv in levels]
    return max(sizes, default=n_conditions)


def _between(c: _Checker, data: Any, conditions: tuple = ()) -> BetweenFactor | None:
    """The `[between]` table: factor = "group", `measured`, and two or more [[between.levels]]
    (id, name, conditions)."""
    p = ("between",)
    bt = c.table(data, p, {"factor": True, "levels": True, "measured": False})
    measured = c.typed(bt, p, "measured", (bool,), False, "true or false")
    cids = [cd.id for cd in conditions]
    factor = c.typed(bt, p, "factor", (str,), "")
    taken = factor.lower() in _TAKEN_COLUMNS or factor.lower().startswith(_TAKEN_PREFIXES)
    if "factor" in bt and isinstance(bt["factor"], str) and (not CONDITION_ID.fullmatch(factor) or taken):
        c.err(p + ("factor",), f"{factor!r} cannot name the between-subjects factor (it is a column of the "
                               f"analysis{'; that column exists already' if taken else ''}). Fix: use 1-16 "
                               "letters, digits or '_', starting with a letter, not a measure's name, e.g. "
                               "factor = \"group\"")
    levels = bt.get("levels", [])
    if "levels" in bt and (not isinstance(levels, list) or len(levels) < 2):
        c.err(p + ("levels",), "expected two or more [[between.levels]] tables (a factor with one level "
                               "compares nothing). Fix: add a [[between.levels]] table (id, name) per group")
        levels = levels if isinstance(levels, list) else []
    out, seen = [], set()
    for i, lv in enumerate(levels):
        q = p + ("levels", i)
        lv = c.table(lv, q, {"id": True, "name": False, "conditions": False})
        lid = c.typed(lv, q, "id", (str,), "")
        if "id" in lv and isinstance(lv["id"], str) and not CONDITION_ID.fullmatch(lid):
            c.err(q + ("id",), f"{lid!r} is not a short id (it is written in file names and the log). Fix: "
                               "use 1-16 letters, digits or '_', starting with a letter, e.g. id = \"A\"")
        if lid and lid.lower() in seen:
            c.err(q + ("id",), f"duplicate level id {lid!r} (ids must differ also when case is ignored). "
                               "Fix: give each level its own id")
        seen.add(lid.lower())
        lconds = c.typed(lv, q, "conditions", (list,), [], "a list of condition ids")
        if "conditions" in lv and isinstance(lv["conditions"], list):
            if not lconds:
                c.err(q + ("conditions",), "an empty list gives this level's participants nothing to do. Fix: "
                                           "name one or more condition ids, or remove the key (all conditions)")
            bad = [x for x in lconds if x not in cids]
            if bad:
                c.err(q + ("conditions",), f"{', '.join(map(repr, bad))} is not a condition id of this protocol. "
                                           f"Fix: use ids of [[conditions]] ({', '.join(cids)})")
            if len(set(map(str, lconds))) != len(lconds):
                c.err(q + ("conditions",), "a condition appears twice. Fix: list each once")
        out.append(Level(lid, c.typed(lv, q, "name", (str,), lid, "text in quotes") or lid,
                         tuple(str(x) for x in lconds)))
    if out and cids and any(lv.conditions for lv in out):
        given = {x for lv in out for x in (lv.conditions or cids)}
        unused = [x for x in cids if x not in given]
        if unused:
            c.err(p + ("levels",), f"no level gets condition(s) {', '.join(unused)}: no participant would teach "
                                   "with them. Fix: add them to a level's conditions, or remove the condition")
    if not factor or len(out) < 2:
        return None
    return BetweenFactor(factor, tuple(out), bool(measured))


def _seconds(c: _Checker, table: dict, key: str, default: float, low: float, high: float, example: str) -> float | None:
    """A [timing] value in seconds: a finite number in (low, high] (low itself for the tick), else an
    issue and None. Non-finite values (nan, inf) and huge integers are refused here, not at run time."""
    path = ("timing", key)
    v = c.typed(table, ("timing",), key, (int, float), default, "a number of seconds")
    if v is None or (key in table and not isinstance(table[key], (int, float))) or isinstance(table.get(key), bool):
        return None
    try:
        x = float(v)
    except OverflowError:
        x = math.inf
    ok_low = x >= low if key == "tick_s" else x > low
    if not math.isfinite(x) or not ok_low or x > high:
        bound = f"at least {low:g}" if key == "tick_s" else f"more than {low:g}"
        c.err(path, f"must be a finite number of seconds, {bound} and at most {high:g}; got {v!r}. Fix: e.g. {example}")
        return None
    return x


def _check_descriptions(data: dict, lines: dict[tuple, int]) -> list[Issue]:
    """A description for a task that is not taught is a typo: the task would show no description.
    (Checked for TOML files only, so sessions logged before this check still resume.)"""
    tasks = data.get("tasks") if isinstance(data, dict) else None
    if not isinstance(tasks, dict) or not isinstance(tasks.get("descriptions"), dict):
        return []
    order = tasks.get("order") if isinstance(tasks.get("order"), list) else []
    c = _Checker(lines)
    for k in tasks["descriptions"]:
        if k not in order:
            c.err(("tasks", "descriptions", k), f"'{k}' is not in tasks.order ({', '.join(map(str, order))}), so "
                                                "no one sees this description. Fix: name the task as in tasks.order")
    return c.issues


def _check_condition_names(data: dict, lines: dict[tuple, int]) -> list[Issue]:
    """Two conditions shown under one name (a name defaults to the id) cannot be told apart: the
    preference question offers them to the participant by name, the report labels its columns by
    it. (Checked for TOML files only, so sessions logged before this check still load.)"""
    conds = data.get("conditions") if isinstance(data, dict) else None
    if not isinstance(conds, list):
        return []
    c = _Checker(lines)
    first: dict[str, int] = {}
    for i, cd in enumerate(conds):
        if not isinstance(cd, dict):
            continue
        name = cd.get("name") or cd.get("id")  # as the parser reads it: an empty name is the id
        if not isinstance(name, str):
            continue
        key = name.strip().lower()
        if key in first:
            c.err(("conditions", i, "name" if "name" in cd else "id"),
                  f"{name!r} is also the name of conditions[{first[key]}] (id {conds[first[key]].get('id')!r}); "
                  "participants choose their preferred condition by name, and the report labels its columns "
                  "by it. Fix: give each condition its own name")
        else:
            first[key] = i
    return c.issues


def parse_protocol(text: str, path: str = "<protocol>") -> tuple[Protocol | None, list[Issue]]:
    """Validate protocol TOML text: (Protocol, []) or (None, every Issue found); never raises on bad text."""
    if len(text) > MAX_FILE_BYTES:
        return None, [Issue(None, "(file)", f"{len(text):,} characters is more than a protocol needs (limit "
                                            f"{MAX_FILE_BYTES:,}). Fix: is this the right file?")]
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"line (\d+)", str(e))
        return None, [Issue(int(m.group(1)) if m else None, "(TOML syntax)",
                            f"{e}. Fix: correct the TOML syntax there (https://toml.io)")]
    except RecursionError:
        return None, [Issue(None, "(TOML syntax)", "values nested too deeply (arrays or tables inside each other "
                                                   "hundreds of levels deep). Fix: a protocol needs no such nesting")]
    except ValueError as e:  # e.g. an integer of thousands of digits ("Exceeds the limit ... digits")
        return None, [Issue(None, "(TOML syntax)", f"a value cannot be read: {e}. Fix: use ordinary numbers")]
    lines = key_lines(text)
    issues, fields = _validate(data, lines)
    issues += _check_descriptions(data, lines)
    issues += _check_condition_names(data, lines)
    if issues:
        return None, issues
    proto = Protocol(raw=data, path=str(path), sha256=hashlib.sha256(text.encode()).hexdigest(), **fields)
    return proto, []


def read_text(path: Path) -> tuple[str | None, list[Issue]]:
    """The file as UTF-8 text, or the issue saying why it cannot be (missing, a folder, too large,
    not text)."""
    from ckf.file_kinds import not_regular

    try:
        if path.is_dir():
            return None, [Issue(None, "(file)", "is a folder, not a protocol file. Fix: name the .toml file")]
        if not_regular(path):  # a FIFO would block the read forever, a device never end
            return None, [Issue(None, "(file)", f"{not_regular(path, 'protocol .toml file').split(': ', 1)[1]}")]
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        return None, [Issue(None, "(file)", f"cannot read: {e.strerror or e}. Fix: check the path and permissions")]
    if len(raw) > MAX_FILE_BYTES:
        return None, [Issue(None, "(file)", f"more than {MAX_FILE_BYTES:,} bytes: not a protocol. Fix: is this "
                                            "the right file?")]
    try:
        return raw.decode("utf-8"), []
    except UnicodeDecodeError as e:
        line = raw[:e.start].count(b"\n") + 1
        return None, [Issue(line, "(file)", f"not UTF-8 text (byte {e.start}: {raw[e.start:e.start + 1]!r}). "
                                            "Fix: save the protocol as UTF-8 text")]


def check_protocol(path: str | Path) -> list[Issue]:
    """The issues of the protocol file at `path` ([] when it can be run); never raises on a bad file."""
    path = Path(path)
    text, issues = read_text(path)
    if text is None:
        return issues
    return parse_protocol(text, str(path))[1]


def load_protocol(path: str | Path | None = None) -> Protocol:
    """The Protocol at `path` (default protocols/kurenkov2015.toml); ProtocolError listing every problem."""
    path = Path(path) if path else DEFAULT_PROTOCOL
    text, issues = read_text(path)
    if text is None:
        raise ProtocolError(str(path), issues)
    proto, issues = parse_protocol(text, str(path))
    if issues:
        raise ProtocolError(str(path), issues)
    return proto


def protocol_from_dict(data: dict, path: str = "", sha256: str = "") -> Protocol:
    """A Protocol from the dict a session log stores (the TOML as parsed)."""
    if not isinstance(data, dict):
        raise ProtocolError(path or "<logged protocol>", [Issue(None, "(top level)", "expected a table. Fix: the "
                                                                "log's protocol record is damaged")])
    issues, fields = _validate(data, {})
    if issues:
        raise ProtocolError(path or "<logged protocol>", issues)
    return Protocol(raw=data, path=path, sha256=sha256, **fields)
