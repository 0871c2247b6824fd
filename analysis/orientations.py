"""How many c-keyframes of each condition's skills have more than one orientation (issue 27).

A study comparing single- and multi-orientation learning (protocol `learn_method =
"multi_orientation"` on a K or K-GUI condition) needs to see whether the learner kept several
orientations at all before it reads the robustness difference: this counts, per condition, the
final skills, their c-keyframes and those with several orientations (`CKeyframe.orientations`).
"""

from __future__ import annotations

from typing import Any, Sequence

import pandas as pd


def orientation_counts(table: pd.DataFrame, order: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per condition id (in `order`): skills (the final skill of each row that has one), c-keyframes,
    c-keyframes with more than one orientation, skills with at least one such c-keyframe, and the
    largest number of orientations of one c-keyframe. Rows without a skill object (a CSV without
    skill files) are not counted."""
    out: dict[str, dict[str, Any]] = {}
    for cid in order:
        rows = table[table["condition"] == cid] if len(table) else table
        skills = [s for s in (rows["skill"] if "skill" in rows else []) if s is not None and hasattr(s, "keyframes")]
        multi = [sum(k.n_orientations > 1 for k in s.keyframes) for s in skills]
        out[cid] = {"skills": len(skills), "keyframes": sum(len(s.keyframes) for s in skills),
                    "multi": sum(multi), "skills_with_multi": sum(m > 0 for m in multi),
                    "max_orientations": max((k.n_orientations for s in skills for k in s.keyframes), default=0)}
    return out


def shown(counts: dict[str, dict[str, Any]], learn_methods: Sequence[str]) -> bool:
    """Whether a report should show the counts: a condition learned with several orientations, or
    a skill has them."""
    return any(m == "multi_orientation" for m in learn_methods) or any(c["multi"] for c in counts.values())


def sentence(counts: dict[str, dict[str, Any]], names: dict[str, str], methods: dict[str, str]) -> str:
    """The report's paragraph."""
    parts = []
    for cid, c in counts.items():
        how = f", learned with '{methods[cid]}'" if methods.get(cid) else ""
        parts.append(f"{names.get(cid, cid)}{how}: {c['multi']} of {c['keyframes']} c-keyframes "
                     f"({c['skills_with_multi']} of {c['skills']} skills)")
    return ("C-keyframes with more than one orientation in the final skills: " + "; ".join(parts) +
            ". A learner that keeps several orientations only does so where the demonstrations showed "
            "clearly different ones (ckf.learn, 'multi_orientation'); GUI edits may add or remove them.")
