"""What a skill file may hold and how a bad one is named: the limits (size, nesting, number length,
c-keyframes, orientations, box sizes and distances), `SkillFormatError` (file, field or line, the
problem and the fix) and the checks `ckf.skill` builds its c-keyframes and skills through. Apart
from the model so the rules a file must keep read in one place."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from ckf.errors import CkfError

#: A half-extent above this (a box over 4 m across) is no constraint a person meant to teach.
MAX_HALF_EXTENT = 2.0
#: A centre farther than this from the world origin is outside any scene this platform builds.
MAX_CENTER_DISTANCE = 10.0
#: Quaternions whose norm is within this of 1 are normalised silently; others are rejected.
QUAT_NORM_TOLERANCE = 0.05
#: Limits a skill file must keep, checked before parsing (see the module docstring).
MAX_FILE_BYTES = 4 * 1024 * 1024
MAX_NESTING = 32
MAX_NUMBER_DIGITS = 40
MAX_KEYFRAMES = 1000
#: orientations of one c-keyframe: each costs the planner's goal search once more
MAX_ORIENTATIONS = 8


class SkillFormatError(CkfError, ValueError):
    """Bad skill data: says where (file), which field, what is wrong and how to fix it."""

    def __init__(self, where: str, field: str, problem: str, fix: str):
        self.where, self.field, self.problem, self.fix = where, field, problem, fix
        # a place in the file ("(line 3, column 9)") rather than a field name is said as a place
        at = field[1:-1] if field.startswith("(") and field.endswith(")") else f"field '{field}'"
        super().__init__(f"{where}: {at}: {problem}. Fix: {fix}")


def checked_vector(value: Any, n: int, where: str, field: str) -> np.ndarray:
    """`value` as `n` finite floats; SkillFormatError naming `where` and `field` otherwise."""
    if isinstance(value, (str, bytes, dict)) or (isinstance(value, (list, tuple))
                                                  and any(isinstance(v, (bool, str)) for v in value)):
        raise SkillFormatError(where, field, f"expected {n} numbers, got {short_repr(value)}",
                               f"write a list of {n} numbers, e.g. [0.5, 0.0, 0.2]")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise SkillFormatError(where, field, f"expected {n} numbers, got {short_repr(value)}",
                               f"write a list of {n} numbers (each of at most {MAX_NUMBER_DIGITS} digits)") from None
    if arr.shape != (n,):
        raise SkillFormatError(where, field, f"expected {n} numbers, got shape {arr.shape}",
                               f"write a list of exactly {n} numbers")
    if not np.all(np.isfinite(arr)):
        raise SkillFormatError(where, field, f"contains NaN, infinity or a number too large: {arr.tolist()}",
                               "replace it with finite numbers in metres")
    return arr


def short_repr(value: Any, limit: int = 80) -> str:
    """A short repr for an error message (a huge value must not flood the terminal)."""
    try:
        s = repr(value)
    except (ValueError, RecursionError):  # e.g. an int over Python's str-conversion digit limit
        s = f"<{type(value).__name__}>"
    return s if len(s) <= limit else s[:limit - 3] + "..."


def checked_text(value: Any, where: str, field: str, fix: str) -> str:
    """`value` when it is text; SkillFormatError with `fix` otherwise."""
    if not isinstance(value, str):
        raise SkillFormatError(where, field, f"expected text, got {type(value).__name__} {short_repr(value)}", fix)
    return value


def first_non_finite(value: Any) -> str | None:
    """The path (e.g. ".a[2]") of the first NaN or infinite number in a JSON value, else None."""
    stack = [(value, "")]
    while stack:
        v, path = stack.pop()
        if isinstance(v, float) and not math.isfinite(v):
            return path
        if isinstance(v, dict):
            stack.extend((x, f"{path}.{k}") for k, x in v.items())
        elif isinstance(v, (list, tuple)):
            stack.extend((x, f"{path}[{i}]") for i, x in enumerate(v))
    return None


def nesting_depth(value: Any) -> int:
    """How deep lists/dicts nest in `value` (iteratively: a deep value cannot overflow the stack)."""
    best, stack = 0, [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            v = list(v.values())
        if isinstance(v, (list, tuple)):
            best = max(best, d)
            if d <= MAX_NESTING:
                stack.extend((x, d + 1) for x in v)
    return best


def checked_unit_quaternion(value: Any, where: str, field: str) -> np.ndarray:
    """`value` as a unit w-x-y-z quaternion (normalised when within QUAT_NORM_TOLERANCE of 1)."""
    q = checked_vector(value, 4, where, field)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise SkillFormatError(
            where, field, f"quaternion has length {norm:.4g}, far from 1",
            "give a unit quaternion in w-x-y-z order, e.g. [1, 0, 0, 0] for no rotation")
    # leave already-unit quaternions bit for bit as they are, so JSON round trips are exact
    return q if abs(norm - 1.0) < 1e-12 else q / norm


_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)
_LONG_NUMBER = re.compile(r"\d{%d,}" % (MAX_NUMBER_DIGITS + 1))


def _line_at(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def check_limits(text: str, where: str) -> None:
    """Size, nesting and number length, checked on the text before json.loads sees it."""
    if len(text) > MAX_FILE_BYTES:
        raise SkillFormatError(where, "(file)", f"is longer than {MAX_FILE_BYTES} characters",
                               "check that this is a skill file; skills are a few KiB")
    # strings blanked to same-length filler, so brackets and digits inside them do not count
    bare = _STRING.sub(lambda m: '"' + " " * (len(m.group()) - 2) + '"', text)
    long = _LONG_NUMBER.search(bare)
    if long:
        raise SkillFormatError(where, f"(line {_line_at(text, long.start())})",
                               f"a number of {len(long.group())} digits (the limit is {MAX_NUMBER_DIGITS})",
                               "write coordinates in metres with ordinary precision, e.g. 0.25")
    depth = 0
    for m in re.finditer(r"[\[\]{}]", bare):
        depth += 1 if m.group() in "[{" else -1
        if depth > MAX_NESTING:
            raise SkillFormatError(where, f"(line {_line_at(text, m.start())})",
                                   f"arrays/objects nested more than {MAX_NESTING} deep",
                                   "a skill nests 4 levels (skill, keyframes, c-keyframe, numbers): check the file")


def parse_json_int(s: str) -> int | float:
    """json.loads' parse_int: a long integer becomes a float, so no int-to-float conversion overflows later."""
    return int(s) if len(s) <= 18 else float(s)
