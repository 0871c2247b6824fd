"""Hypothesis strategies for study protocols, and a small TOML writer for them (shared fixture).

`valid_protocols()` draws protocols the check must accept: 2-4 conditions (any ids, modes and
feedback options), as many distinct tasks, limits, warnings and ticks, and any instruments.
`protocol_toml(d)` renders a protocol dict as TOML text. The analysis and replay property tests
can reuse both (issue 11: every part names exactly the protocol's conditions and tasks).
"""

from __future__ import annotations

import json
import math
import re

from hypothesis import strategies as st

from study.protocol import FEEDBACK, MODES, known_tasks

CONDITION_INSTRUMENTS = ("difficulty", "nasa_tlx", "sus")
FINAL_INSTRUMENTS = ("preference", "comments")
_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML for {v!r}")


def _key(k: str) -> str:
    return k if _BARE.fullmatch(k) else json.dumps(k, ensure_ascii=False)


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def protocol_toml(d: dict, prefix: tuple = ()) -> str:
    """`d` as TOML: scalars and arrays first, then sub-tables, then arrays of tables."""
    lines = [f"{_key(k)} = {_value(v)}" for k, v in d.items() if not isinstance(v, dict) and not _is_table_array(v)]
    for k, v in d.items():
        name = ".".join(_key(p) for p in prefix + (k,))
        if isinstance(v, dict):
            lines += ["", f"[{name}]", protocol_toml(v, prefix + (k,))]
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{name}]]", protocol_toml(item, prefix + (k,))]
    return "\n".join(lines).strip() + "\n"


_TEXT = st.text(st.characters(min_codepoint=32, max_codepoint=126), min_size=1, max_size=40).filter(str.strip)
_IDS = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,6}", fullmatch=True)


@st.composite
def valid_protocols(draw, min_conditions: int = 2, max_conditions: int = 4) -> dict:
    tasks_known = [t for t in known_tasks()]
    n = draw(st.integers(min_conditions, min(max_conditions, len(tasks_known))))
    ids = draw(st.lists(_IDS, min_size=n, max_size=n, unique_by=str.lower))
    modes = draw(st.lists(st.sampled_from(MODES), min_size=n, max_size=n))
    tasks = draw(st.permutations(tasks_known))[:n]
    limit = draw(st.integers(20, 900))
    warning = draw(st.integers(1, limit - 1)) if draw(st.booleans()) else round(limit * draw(
        st.floats(0.05, 0.95)), 3)
    tick = draw(st.sampled_from([0.5, 1, 2, 5]))
    # names as the parser reads them (an empty one is the id), distinct as a protocol file needs them
    names = draw(st.lists(_TEXT, min_size=n, max_size=n).filter(
        lambda ns: len({(x or i).strip().lower() for x, i in zip(ns, ids)}) == n))
    conditions = []
    for cid, mode, name in zip(ids, modes, names):
        c = {"id": cid, "name": name, "mode": mode, "instructions": draw(_TEXT)}
        fb = draw(st.sampled_from((None,) + FEEDBACK))
        if fb is not None:
            c["feedback"] = fb
        conditions.append(c)
    return {
        "study": {"name": draw(_TEXT), "participants": draw(st.integers(1, 40))},
        "introduction": {"text": draw(_TEXT)},
        "conditions": conditions,
        "tasks": {"order": list(tasks), "descriptions": {t: draw(_TEXT) for t in tasks if draw(st.booleans())}},
        "counterbalance": {"method": draw(st.sampled_from(["auto", "full", "latin"])),
                           "seed": draw(st.integers(0, 2**31))},
        "practice": {"task": draw(st.sampled_from(tasks_known)), "timed": False,
                     "instructions": {m: draw(_TEXT) for m in sorted(set(modes))}},
        "timing": {"teaching_limit_s": limit, "warning_s": warning, "tick_s": tick},
        "surveys": {"after_condition": draw(st.lists(st.sampled_from(CONDITION_INSTRUMENTS), unique=True)),
                    "final": draw(st.lists(st.sampled_from(FINAL_INSTRUMENTS), unique=True))},
    }


#: Values that break naive code: wrong types, non-finite and huge numbers, deep nesting, odd text.
NASTY_VALUES = st.one_of(
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 0, -1, 0.0, 1e-9, 1e300, 10**30, 10**400, "",
                     " ", "K/..", "../x", "a\nb", "é", True, [], {}, [[[[]]]], "x" * 300]),
    st.integers(), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=10),
    st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _paths(d, prefix=()):
    if isinstance(d, dict):
        for k, v in d.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated_protocols(draw) -> dict:
    """A valid protocol with one to three fields replaced by a nasty value or removed."""
    d = draw(valid_protocols())
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(d))
        path = draw(st.sampled_from(paths))
        parent = d
        for p in path[:-1]:
            parent = parent[p]
        if isinstance(parent, dict) and draw(st.booleans()):
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(NASTY_VALUES)
    return d
