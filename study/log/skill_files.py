"""Each condition's skill as JSON beside the log (a convenience; the log is the source of truth)."""

from __future__ import annotations

import json
from pathlib import Path


def skill_filename(position: int, condition: str, task: str, pre_edit: bool = False) -> str:
    """A condition's skill file name: <position>_<condition>_<task>[_pre_edit].json (e.g. 2_KG_pour.json)."""
    return f"{position}_{condition}_{task}{'_pre_edit' if pre_edit else ''}.json"


def export_skill(folder: str | Path, position: int, condition: str, task: str, skill: dict,
                 pre_edit: bool = False) -> Path:
    """Write a condition's skill (`Skill.to_dict()`) next to the log, atomically."""
    from ckf.file_kinds import write_atomic

    path = Path(folder) / skill_filename(position, condition, task, pre_edit)
    return write_atomic(path, json.dumps(skill, indent=2) + "\n")
