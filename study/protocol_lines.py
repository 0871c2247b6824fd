"""Where each key of a protocol's TOML text is (tomllib gives no line numbers), and how a field's
path is said in an error: `key_lines`, `line_for`, `field_name` and the `add_hint` that shows what
a missing field looks like."""

from __future__ import annotations

import re

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-\".]+)\s*=")


def _split_key(key: str) -> list[str]:
    return [p.strip().strip('"') for p in key.split(".")]


def key_lines(text: str) -> dict[tuple, int]:
    """Map key paths (('conditions', 1, 'mode'), ('timing', 'warning_s'), ...) to 1-based lines."""
    lines: dict[tuple, int] = {}
    table: tuple = ()
    array_counts: dict[tuple, int] = {}
    in_multiline = None
    for n, line in enumerate(text.splitlines(), 1):
        if in_multiline:
            if line.count(in_multiline) % 2 == 1:
                in_multiline = None
            continue
        m = _HEADER.match(line)
        if m and not _KEY.match(line):
            parts = tuple(_split_key(m.group(2)))
            if m.group(1) == "[[":
                idx = array_counts.get(parts, -1) + 1
                array_counts[parts] = idx
                table = parts + (idx,)
            else:
                # a sub-table of the last element of an array of tables
                resolved: tuple = ()
                for p in parts:
                    resolved = resolved + (p,)
                    if resolved in array_counts:
                        resolved = resolved + (array_counts[resolved],)
                table = resolved
            lines.setdefault(table, n)
            continue
        k = _KEY.match(line)
        if k:
            path = table + tuple(_split_key(k.group(1)))
            lines.setdefault(path, n)
            rest = line[k.end():]
            for q in ('"""', "'''"):
                if rest.count(q) % 2 == 1:
                    in_multiline = q
    return lines


def line_for(lines: dict[tuple, int], path: tuple) -> int | None:
    """The line of `path`, else of its nearest enclosing table; None when none is known."""
    while path:
        if path in lines:
            return lines[path]
        path = path[:-1]
    return None


def field_name(path: tuple) -> str:
    """A key path as a reader writes it: ("conditions", 1, "mode") -> "conditions[1].mode"."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (("." if out else "") + p)
    return out or "(top level)"


#: What a missing required field looks like, for the fix in the message.
_EXAMPLES = {
    "study": "[study] with name = \"my_study\"", "conditions": "[[conditions]] tables (id, mode, instructions)",
    "tasks": "[tasks] with order = [\"platter\", \"pour\", \"box\"]",
    "practice": "[practice] with task = \"practice\" and [practice.instructions]",
    "timing": "[timing] with teaching_limit_s = 600 and warning_s = 540",
    "surveys": "[surveys] with after_condition = [\"difficulty\"] and final = [\"preference\", \"comments\"]",
    "name": "name = \"my_study\"", "id": "id = \"K\"", "mode": "mode = \"kinesthetic\" (or \"gui\", \"kgui\")",
    "order": "order = [\"platter\", \"pour\", \"box\"]", "task": "task = \"practice\"",
    "instructions": "a [practice.instructions] table with one text per mode, e.g. kinesthetic = \"...\"",
    "teaching_limit_s": "teaching_limit_s = 600", "warning_s": "warning_s = 540",
    "factor": "factor = \"group\"", "levels": "[[between.levels]] tables (id, name), two or more",
}


def add_hint(path: tuple, key: str) -> str:
    """The fix for a missing `key` under `path`: what to add, and where."""
    what = _EXAMPLES.get(key, f"{key} = ...")
    if not path or "[" in what:
        return f"add {what}"
    if isinstance(path[-1], int):
        return f"add {what} to the [[{field_name(path[:-1])}]] table number {path[-1] + 1}"
    return f"add {what} under [{field_name(path)}]"
