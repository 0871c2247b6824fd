"""A protocol's own questionnaires (`[[instruments]]`) and its `[surveys]` lists, checked.

    [[instruments]]
    id = "trust"                 # names the instrument in surveys.* lists, the log and tidy.csv
    title = "Trust in the robot"
    [[instruments.items]]
    id = "reliable"
    text = "The robot will do what I taught it."
    kind = "likert"              # likert | choice | text | number
    points = 7                   # likert: 1..points (default 7)
    anchors = ["strongly disagree", "strongly agree"]
    reverse = false              # likert: counted as points + 1 - answer in the score

Choice items give `options` (two or more), number items may give `min` / `max`. An instrument's
score (a measure when it is asked after each condition) is the mean of its Likert items, so they
must share one scale. Item ids are unique across the protocol (the runner and the log know an
answer by its question id; tidy.csv names a column `<instrument>_<item>`).

`[surveys]`: `before` (asked once, after the introduction and before the first condition, e.g.
demographics: own instruments only), `after_condition`, `final`, and `wording` (the words of the
built-in difficulty, preference and comments questions; default `survey.default_wording`).
"""

from __future__ import annotations

import math
import re
from typing import Any

from study import survey

INSTRUMENT_ID = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,31}")
MAX_POINTS = 11
MAX_BOUND = 1e15  # a number item's min / max beyond this is a typo (answers are checked against it)
SURVEY_LISTS = (("before", "before"), ("after_condition", "condition"), ("final", "final"))
_KIND_FIELDS = {"likert": ("points", "anchors", "reverse"), "choice": ("options",), "text": (),
                "number": ("min", "max")}
_ITEM_FIELDS = {"id": True, "text": True, "kind": True, "points": False, "anchors": False, "options": False,
                "reverse": False, "min": False, "max": False}
_BUILTIN_IDS = {q.id.lower() for inst in survey.INSTRUMENTS.values() for q in inst.questions}


def parse_instruments(c: Any, data: Any, taken: tuple[str, ...], prefixes: tuple[str, ...]) -> dict:
    """{id: survey.Instrument} of `[[instruments]]` (`c`: the protocol's checker, which collects
    each problem with its line, field and fix). `taken`/`prefixes`: column names of the analysis
    an instrument's score column must not reuse."""
    if not isinstance(data, list) or not data:
        c.err(("instruments",), "expected one or more [[instruments]] tables (id, title, [[instruments.items]]). "
                                "Fix: write each instrument as a [[instruments]] table, or remove the key")
        return {}
    out: dict[str, survey.Instrument] = {}
    seen_items: dict[str, str] = {}
    for i, raw in enumerate(data):
        p = ("instruments", i)
        t = c.table(raw, p, {"id": True, "title": False, "items": True})
        iid = c.typed(t, p, "id", (str,), "")
        if "id" in t and isinstance(t["id"], str):
            low = iid.lower()
            if not INSTRUMENT_ID.fullmatch(iid):
                c.err(p + ("id",), f"{iid!r} is not a short id (it names the instrument's column in tidy.csv). Fix: "
                                   "use 1-32 letters, digits or '_', starting with a letter, e.g. id = \"trust\"")
            elif low in survey.INSTRUMENTS:
                c.err(p + ("id",), f"{iid!r} is a built-in instrument. Fix: list the built-in one in [surveys] "
                                   "without defining it, or give yours another id")
            elif low in taken or low.startswith(prefixes):
                c.err(p + ("id",), f"{iid!r} is a column of the analysis already. Fix: give the instrument another "
                                   "id, e.g. \"my_" + iid + "\"")
            elif low in {k.lower() for k in out}:
                c.err(p + ("id",), f"duplicate instrument id {iid!r} (ids must differ also when case is ignored). "
                                   "Fix: give each instrument its own id")
        title = c.typed(t, p, "title", (str,), "", "text in quotes") or iid
        questions = []
        items = t.get("items", [])
        if "items" in t and (not isinstance(items, list) or not items):
            c.err(p + ("items",), "expected one or more [[instruments.items]] tables (id, text, kind). Fix: add "
                                  "the instrument's questions after its [[instruments]] table")
            items = []
        for j, it in enumerate(items if isinstance(items, list) else []):
            q = _item(c, it, p + ("items", j), iid, seen_items, taken, prefixes)
            if q is not None:
                questions.append(q)
        scales = {(q.low, q.high) for q in questions if q.kind == "likert"}
        if len(scales) > 1:
            c.err(p + ("items",), f"its Likert items have different scales ({', '.join(f'{lo}-{hi}' for lo, hi in sorted(scales))}); "
                                  "the instrument's score is their mean. Fix: give them one number of points, or "
                                  "put them in instruments of their own")
        if iid and INSTRUMENT_ID.fullmatch(iid) and iid not in out:
            out[iid] = survey.Instrument(iid, title.strip() or iid, "any", tuple(questions), own=True)
    ids = {k.lower() for k in out}
    for i, raw in enumerate(data):
        items = raw.get("items") if isinstance(raw, dict) else None
        for j, it in enumerate(items if isinstance(items, list) else []):
            qid = it.get("id") if isinstance(it, dict) else None
            if isinstance(qid, str) and qid.lower() in ids:
                c.err(("instruments", i, "items", j, "id"), f"{qid!r} is also an instrument's id, whose score "
                                                             "has that column. Fix: give the item another id")
    return out


def _item(c: Any, raw: Any, p: tuple, iid: str, seen: dict[str, str], taken: tuple = (),
          prefixes: tuple = ()) -> survey.Question | None:
    it = c.table(raw, p, _ITEM_FIELDS)
    if not it:
        return None
    qid = c.typed(it, p, "id", (str,), "")
    ok = True
    if "id" in it and isinstance(it["id"], str):
        if not INSTRUMENT_ID.fullmatch(qid):
            c.err(p + ("id",), f"{qid!r} is not a short id (it is the question's id in the log and part of its "
                               "tidy.csv column). Fix: use 1-32 letters, digits or '_', starting with a letter, "
                               "e.g. id = \"age\"")
            ok = False
        elif qid.lower() in _BUILTIN_IDS:
            c.err(p + ("id",), f"{qid!r} is the id of a built-in question. Fix: give the item another id")
            ok = False
        elif qid.lower() in taken or qid.lower().startswith(prefixes):
            c.err(p + ("id",), f"{qid!r} is a column of the analysis already (an item's id names its tidy.csv "
                               "column). Fix: give the item another id, e.g. \"my_" + qid + "\"")
            ok = False
        elif qid.lower() in seen:
            c.err(p + ("id",), f"the item id {qid!r} is also used in the instrument {seen[qid.lower()]!r}; the log "
                               "knows an answer by its item id. Fix: give each item of the protocol its own id")
            ok = False
        else:
            seen[qid.lower()] = iid
    text = c.typed(it, p, "text", (str,), "", "text in quotes") or ""
    if "text" in it and isinstance(it["text"], str) and not text.strip():
        c.err(p + ("text",), "an empty question. Fix: write the question the participant reads")
    kind = c.typed(it, p, "kind", (str,), "")
    if "kind" in it and kind not in survey.ITEM_KINDS:
        c.err(p + ("kind",), f"unknown kind {kind!r}. Fix: use one of {', '.join(survey.ITEM_KINDS)}")
        return None
    for key in _ITEM_FIELDS:
        owner = next((k for k, fields in _KIND_FIELDS.items() if key in fields), None)
        if owner is not None and kind and key in it and key not in _KIND_FIELDS[kind]:
            c.err(p + (key,), f"{key} is for {owner} items, and this one is a {kind} item. Fix: remove {key}, "
                              f"or write kind = \"{owner}\"")
    if not ok or not kind or not text.strip():
        return None
    if kind == "likert":
        points = c.typed(it, p, "points", (int,), 7, "a whole number")
        if not 2 <= points <= MAX_POINTS:
            c.err(p + ("points",), f"{points} points: a Likert item has 2 to {MAX_POINTS}. Fix: e.g. points = 7")
            points = 7
        anchors = c.typed(it, p, "anchors", (list,), ["", ""], "a list of two texts (the low and the high end)")
        if len(anchors) != 2 or not all(isinstance(a, str) for a in anchors):
            c.err(p + ("anchors",), "expected two texts: the words of the lowest and the highest point. Fix: e.g. "
                                    "anchors = [\"strongly disagree\", \"strongly agree\"]")
            anchors = ["", ""]
        reverse = c.typed(it, p, "reverse", (bool,), False, "true or false")
        return survey.Question(qid, text.strip(), "likert", 1, int(points), 1, (anchors[0], anchors[1]),
                               reverse=bool(reverse))
    if kind == "choice":
        options = c.typed(it, p, "options", (list,), [], "a list of texts")
        if "options" not in it:
            c.err(p, "missing required field 'options' (a choice item offers them). Fix: add e.g. "
                     "options = [\"yes\", \"no\"]")
        elif len(options) < 2 or not all(isinstance(o, str) and o.strip() for o in options):
            c.err(p + ("options",), "expected two or more texts to choose from. Fix: e.g. options = [\"yes\", \"no\"]")
        elif len({o.strip().lower() for o in options}) != len(options):
            c.err(p + ("options",), "an option appears twice. Fix: list each option once")
        return survey.Question(qid, text.strip(), "choice", choices=tuple(o.strip() for o in options
                                                                        if isinstance(o, str)))
    if kind == "number":
        lo = _bound(c, it, p, "min")
        hi = _bound(c, it, p, "max")
        if lo is not None and hi is not None and lo >= hi:
            c.err(p + ("max",), f"max ({hi:g}) must be more than min ({lo:g}). Fix: e.g. min = 18, max = 99")
        return survey.Question(qid, text.strip(), "number", minimum=lo, maximum=hi)
    return survey.Question(qid, text.strip(), "text")


def _bound(c: Any, it: dict, p: tuple, key: str) -> float | None:
    """A number item's `min` / `max`: a finite number of ordinary size, else an issue and None."""
    v = c.typed(it, p, key, (int, float), None, "a number")
    if v is None:
        return None
    try:
        x = float(v)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x) or abs(x) > MAX_BOUND:
        c.err(p + (key,), f"{v!r:.40} is not a bound an answer can be checked against. Fix: a finite number, "
                          f"e.g. {key} = {'18' if key == 'min' else '99'}")
        return None
    return x


def parse_surveys(c: Any, sv: dict, own: dict, between: Any = None) -> dict:
    """The `[surveys]` lists (instrument names, checked against the built-in and own instruments)
    and the built-in questions' wording: {"surveys_before", "surveys_after_condition",
    "surveys_final", "wording"}."""
    out: dict[str, Any] = {}
    used: dict[str, str] = {}
    known = ", ".join(list(survey.INSTRUMENTS) + list(own))
    for key, scope in SURVEY_LISTS:
        names = c.typed(sv, ("surveys",), key, (list,), [], "a list of instrument names")
        good = []
        for j, n in enumerate(names):
            inst = (own.get(n) or survey.INSTRUMENTS.get(n)) if isinstance(n, str) else None
            if inst is None:
                c.err(("surveys", key), f"item {j + 1}: unknown instrument {n!r}. Fix: use known instruments "
                                        f"({known}), or define it in an [[instruments]] table")
            elif n in used:
                c.err(("surveys", key), f"item {j + 1}: '{n}' is asked in surveys.{used[n]} already; its answers "
                                        "would share one column. Fix: list it once (for a before/after "
                                        "comparison, define two instruments, e.g. trust_pre and trust_post)")
            elif scope == "before" and not inst.own:
                c.err(("surveys", key), f"item {j + 1}: '{n}' is a built-in {inst.scope} instrument, not for "
                                        "the survey before the first condition. Fix: move it to the "
                                        f"{'after_condition' if inst.scope == 'condition' else 'final'} list")
            elif inst.scope not in (scope, "any"):
                c.err(("surveys", key), f"item {j + 1}: '{n}' is a {inst.scope} instrument, not for {key}. Fix: "
                                        f"move it to the {'after_condition' if key == 'final' else 'final'} list")
            else:
                good.append(n)
                used[n] = key
        out[f"surveys_{key}"] = tuple(good)
    for n in own:
        if n not in used:
            c.err(("instruments",), f"the instrument {n!r} is defined but asked in no survey. Fix: add \"{n}\" to "
                                    "surveys.before, surveys.after_condition or surveys.final, or remove it")
    wording = c.typed(sv, ("surveys",), "wording", (dict,), {}, "a table of instrument = question text")
    words: dict[str, str] = {}
    for k, v in wording.items():
        if k not in survey.WORDABLE:
            c.err(("surveys", "wording", k), f"cannot word {k!r}. Fix: word one of {', '.join(survey.WORDABLE)} "
                                             "(an own instrument's items carry their own text)")
        elif not isinstance(v, str) or not v.strip():
            c.err(("surveys", "wording", k), "expected the question's text. Fix: write it in quotes")
        else:
            words[k] = v.strip()
    out["wording"] = words
    return out
