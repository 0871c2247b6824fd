"""Participants left out of an analysis, each with the experimenter's reason.

An exclusion is decided by the experimenter, never by editing data: `study analyze DIR --exclude
S02="did not follow the instructions"` (repeatable), or an `exclusions.toml` beside the data (in
the sessions folder, or the CSV's folder) with one line per participant::

    S02 = "did not follow the instructions"
    S07 = "the robot arm froze; session restarted as S11"

A `--exclude` of the same participant overrides the file's reason. The participant's data stay
where they are (their folder is never touched); their rows are left out of every table, test and
figure, written to the report folder's `excluded.csv`, and the report lists each exclusion with
its reason and the number of participants before and after. An exclusion naming a participant
the data do not have is an error (a typo would otherwise exclude no one, silently).
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path
from typing import Iterable

import pandas as pd

from analysis.load import AnalysisInputError

FILE_NAME = "exclusions.toml"
_CLI = re.compile(r"^\s*([^=\s]+)\s*=\s*(.*?)\s*$", re.S)


@dataclasses.dataclass(frozen=True)
class Exclusion:
    """One participant left out of the tables and tests, why, and where it was asked (--exclude or the file)."""

    participant: str
    reason: str
    source: str          # "--exclude" or the file's path

    def to_dict(self) -> dict:
        """The exclusion as a plain dict (the report's and stats.json's list of exclusions)."""
        return dataclasses.asdict(self)


def parse_cli(values: Iterable[str]) -> list[Exclusion]:
    """`--exclude ID=REASON` values -> exclusions (the reason may not be empty)."""
    out = []
    for v in values or ():
        m = _CLI.match(v)
        reason = m.group(2).strip().strip('"').strip("'").strip() if m else ""
        if not m or not reason:
            raise AnalysisInputError(f"--exclude {v!r}: give the participant and the reason, e.g. "
                                     "--exclude S02=\"did not follow the instructions\"")
        out.append(Exclusion(m.group(1), reason, "--exclude"))
    return out


def read_file(folder: Path) -> list[Exclusion]:
    """The folder's exclusions.toml (none when there is no such file)."""
    f = Path(folder) / FILE_NAME
    if not f.is_file():
        return []
    try:
        data = tomllib.loads(f.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise AnalysisInputError(f"{f}: {e}. Fix: one line per participant, e.g. S02 = \"did not follow "
                                 "the instructions\"") from None
    out = []
    for pid, reason in data.items():
        if not isinstance(reason, str) or not reason.strip():
            raise AnalysisInputError(f"{f}: {pid}: expected the reason as text, got {reason!r}. Fix: "
                                     f"{pid} = \"why this participant is left out\"")
        out.append(Exclusion(str(pid), reason.strip(), str(f)))
    return out


def gather(path: str | Path, cli: Iterable[str] = ()) -> list[Exclusion]:
    """The file's exclusions (beside the data), then --exclude's, the latter winning per participant."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    merged: dict[str, Exclusion] = {e.participant: e for e in read_file(folder)}
    merged.update({e.participant: e for e in parse_cli(cli)})
    return list(merged.values())


def apply(table: pd.DataFrame, exclusions: list[Exclusion]) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """(rows analysed, rows excluded with their reason, the summary for stats.json and the report)."""
    known = list(dict.fromkeys(table["participant"])) if len(table) else []
    unknown = [e.participant for e in exclusions if e.participant not in known]
    if unknown:
        raise AnalysisInputError(f"exclusion of {', '.join(unknown)}: no such participant in the data "
                                 f"(participants: {', '.join(map(str, known[:30]))}"
                                 f"{', ...' if len(known) > 30 else ''}). Fix: correct the id "
                                 f"(--exclude or {FILE_NAME})")
    ids = {e.participant for e in exclusions}
    mask = table["participant"].isin(ids)
    kept, dropped = table[~mask].reset_index(drop=True), table[mask].reset_index(drop=True)
    reasons = {e.participant: e.reason for e in exclusions}
    summary = {"n_before": len(known), "n_after": len(known) - len(ids),
               "excluded": [{**e.to_dict(), "rows": int((table["participant"] == e.participant).sum())}
                            for e in sorted(exclusions, key=lambda e: known.index(e.participant))]}
    dropped = dropped.assign(exclusion_reason=dropped["participant"].map(reasons))
    if len(kept) == 0:
        raise AnalysisInputError("every participant is excluded: nothing is left to analyse. Fix: remove "
                                 "an exclusion")
    return kept, dropped, summary


def report_lines(summary: dict) -> list[str]:
    """The report's list: each exclusion with its reason, and N before and after."""
    lines = [f"{e['participant']}: {e['reason']} ({e['rows']} row(s); from {e['source']})"
             for e in summary["excluded"]]
    return lines + [f"N = {summary['n_before']} participants before the exclusions, "
                    f"{summary['n_after']} analysed"]
