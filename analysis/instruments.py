"""The protocol's own questionnaires ([[instruments]]), described item by item.

A Likert instrument asked after each condition is a measure (its score, the mean of its Likert
items with reverse items reversed) and gets the design's tests in analysis.stats like difficulty
does. Here every own instrument is described, so nothing asked is left out of the report:
- numbers (Likert items, number items, scores): n, mean, SD, median, quartiles, min, max;
- choice items: how many chose each option (the protocol's options in order, then any other value
  the data hold), and how many left it blank;
- text items: every answer, listed with its participant.
Items asked after each condition are described per condition; items asked once (surveys.before,
e.g. demographics, and surveys.final) once per participant, over all participants and, with a
between-subjects factor, per level (its groups side by side). They are described, not tested.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from analysis.design import Design, has_score

SCOPE_WORDS = {"before": "asked once, before the first condition", "after": "asked after each condition",
               "final": "asked once, after the last condition"}


def numbers(values: pd.Series) -> dict[str, Any]:
    """n, mean, SD (NaN for one value), median, quartiles, min and max of the numeric values ({"n": 0} if none)."""
    x = pd.to_numeric(values, errors="coerce").dropna().to_numpy(float)
    if not len(x):
        return {"n": 0}
    return {"n": int(len(x)), "mean": float(x.mean()), "sd": float(x.std(ddof=1)) if len(x) > 1 else math.nan,
            "median": float(np.median(x)), "q1": float(np.percentile(x, 25)), "q3": float(np.percentile(x, 75)),
            "min": float(x.min()), "max": float(x.max())}


def choices(values: pd.Series, options: tuple[str, ...]) -> dict[str, Any]:
    """n answered, blanks, and counts per option (the given options first, then any other answers seen)."""
    given = [v for v in values if isinstance(v, str) and v.strip()]
    counts = {o: sum(v == o for v in given) for o in options}
    for v in given:
        if v not in counts:
            counts[v] = sum(w == v for w in given)
    return {"n": len(given), "blank": int(len(values) - len(given)), "counts": counts}


def _item_summary(rows: pd.DataFrame, col: str, kind: str, q: Any) -> dict[str, Any]:
    if kind in ("likert", "number", "score"):
        return numbers(rows[col])
    if kind == "choice":
        return choices(rows[col].tolist(), q.choices)
    answers = [{"participant": p, "condition": c, "text": str(v)}
               for p, c, v in zip(rows["participant"], rows["condition"], rows[col])
               if isinstance(v, str) and v.strip()]
    return {"n": len(answers), "answers": answers}


def describe(table: pd.DataFrame, design: Design) -> list[dict[str, Any]]:
    """One entry per own instrument the design has (see the module docstring); JSON-safe."""
    out = []
    for scope in ("before", "after", "final"):
        for inst in design.own_in(scope):
            cols = [q.id for q in inst.questions] + ([inst.name] if has_score(inst, scope) else [])
            if not len(table) or not all(c in table for c in cols):
                continue
            once = table.drop_duplicates("participant")
            groups = ([(c, table[table["condition"] == c]) for c in design.ids] if scope == "after"
                      else [(None, once)] + _levels(once, design))
            entry: dict[str, Any] = {"id": inst.name, "title": inst.title, "scope": scope, "items": []}
            if has_score(inst, scope):
                rev = [q.id for q in inst.likert_items if q.reverse]
                entry["score"] = {"column": inst.name, "items": [q.id for q in inst.likert_items],
                                  "reversed": rev, "low": inst.likert_items[0].low,
                                  "high": inst.likert_items[0].high,
                                  "measure": scope == "after",
                                  "by": {str(g): numbers(rows[inst.name]) for g, rows in groups}}
            for q in inst.questions:
                item = {"id": q.id, "text": q.text, "kind": q.kind,
                        "by": {str(g): _item_summary(rows, q.id, q.kind, q) for g, rows in groups}}
                if q.kind == "likert":
                    item.update(low=q.low, high=q.high, anchors=list(q.labels), reverse=q.reverse)
                elif q.kind == "choice":
                    item["options"] = list(q.choices)
                elif q.kind == "number":
                    item.update(minimum=q.minimum, maximum=q.maximum)
                entry["items"].append(item)
            out.append(entry)
    return out


def _levels(once: pd.DataFrame, design: Design) -> list[tuple[str, pd.DataFrame]]:
    """A between-subjects factor's levels (the protocol's, in its order), for items asked once:
    the groups' demographics side by side."""
    col = design.between
    if not col or col not in once:
        return []
    return [(lid, once[once[col] == lid]) for lid, _ in design.between_levels if (once[col] == lid).any()]


def _fmt(x: Any, digits: int = 1) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def _cell(s: dict[str, Any], kind: str) -> str:
    if kind in ("likert", "number", "score"):
        if not s.get("n"):
            return "no answers"
        return (f"median {_fmt(s['median'])} [{_fmt(s['q1'])}, {_fmt(s['q3'])}], mean {_fmt(s['mean'], 2)} "
                f"(SD {_fmt(s['sd'], 2)}), range {_fmt(s['min'])}-{_fmt(s['max'])}, n = {s['n']}")
    if kind == "choice":
        parts = [f"{o} {n}" for o, n in s["counts"].items()]
        return ", ".join(parts) + f" (n = {s['n']}" + (f", {s['blank']} blank)" if s["blank"] else ")")
    return f"{s['n']} answer(s), listed below"


def report_blocks(entries: list[dict[str, Any]], design: Design) -> list[tuple]:
    """The report's section on the own questionnaires (blocks as analysis.report builds them)."""
    if not entries:
        return []
    b: list[tuple] = [("h2", "Own questionnaires (the protocol's [[instruments]])")]
    b.append(("p", "Every item of the protocol's own instruments, described: numbers by median [IQR], mean "
                   "(SD) and range; choices by how many chose each option; text answers listed. A Likert "
                   "instrument asked after each condition is also a measure: its score (the mean of its "
                   "Likert items, reverse-worded items reversed as low + high - answer) has its own section "
                   "above with the design's tests."))
    for e in entries:
        b.append(("h3", f"{e['title']} ({e['id']}; {SCOPE_WORDS[e['scope']]})"))
        groups = list(e["items"][0]["by"]) if e["items"] else []
        heads = [design.cname(g) if e["scope"] == "after" else "All participants" if g == "None"
                 else design.level_name(g) for g in groups]
        rows = []
        if "score" in e:
            sc = e["score"]
            what = (f"score: mean of {', '.join(sc['items'])}" + (f" ({', '.join(sc['reversed'])} reversed)"
                                                                   if sc["reversed"] else "")
                    + f", {sc['low']}-{sc['high']}")
            rows.append({"Item": what, **{h: _cell(sc["by"][g], "score") for g, h in zip(groups, heads)}})
        for it in e["items"]:
            label = f"{it['id']} ({it['kind']}" + (", reversed" if it.get("reverse") else "") + f"): {it['text']}"
            rows.append({"Item": label, **{h: _cell(it["by"][g], it["kind"]) for g, h in zip(groups, heads)}})
        b.append(("table", pd.DataFrame(rows)))
        for it in e["items"]:
            if it["kind"] != "text":
                continue
            lines = [f"{a['participant']}" + (f" ({design.cname(a['condition'])})" if e["scope"] == "after" else "")
                     + f": {a['text']}" for g in groups[:len(groups) if e["scope"] == "after" else 1]
                     for a in it["by"][g]["answers"]]
            if lines:
                b.append(("p", f"Answers to {it['id']} ({it['text']}):"))
                b.append(("ul", lines))
    return b
