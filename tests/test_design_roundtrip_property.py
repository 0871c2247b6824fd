"""Property test over random between-subjects and mixed protocols (issue 23 items 5 and 6):
random numbers of levels and of conditions per level. A CSV of the participants `study
schedule` lists (each with the level, conditions and tasks the schedule gives, random values
for every measure the protocol asks) is analysed with the protocol; the report's tidy.csv with
the design.json beside it, re-analysed alone, gives the same tests, p values and signs. (That
the schedule is what `study session` assigns, for the same random designs, is
tests/test_schedule.py's property.)"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analysis.design import TLX_SUBSCALES, Design
from analysis.report import build_report
from study.protocol import parse_protocol
from study.schedule import schedule
from tests.protocol_strategies import protocol_toml
from tests.test_schedule import designed_protocols
from tests.test_tidy_roundtrip import _same


def _rows(proto, n: int, seed: int) -> pd.DataFrame:
    """One row per (scheduled participant, condition), values drawn for the protocol's measures."""
    rng = np.random.default_rng(seed)
    after = proto.surveys_after_condition
    limit = float(proto.teaching_limit_s)
    rows = []
    for slot in schedule(proto, n):
        pref = str(rng.choice(slot.order)) if "preference" in proto.surveys_final else None
        for pos, (c, task) in enumerate(zip(slot.order, slot.tasks), 1):
            r = {"participant": slot.participant, "condition": c, "position": pos, "skill": task,
                 "teaching_time_s": round(float(rng.uniform(0.1, 1.0)) * limit, 1),
                 proto.between.factor: slot.level}
            if "difficulty" in after:
                r["difficulty"] = int(rng.integers(1, 8))
            if "nasa_tlx" in after:
                r.update({f"tlx_{k}": int(rng.integers(0, 21)) * 5 for k in TLX_SUBSCALES})
            if "sus" in after:
                r["sus_score"] = float(rng.integers(0, 41)) * 2.5
            if pref is not None:
                r["preference"] = pref
            rows.append(r)
    return pd.DataFrame(rows)


@pytest.mark.slow   # ~20 s CPU for the four examples (two reports each)
@settings(max_examples=4, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(designed_protocols().filter(lambda d: "between" in d), st.integers(2, 4), st.integers(0, 2**16))
def test_a_random_between_or_mixed_studys_tidy_csv_reanalyses_alone(tmp_path_factory, d, per_level, seed):
    proto, issues = parse_protocol(protocol_toml(d), "random.toml")
    assert issues == [], [str(i) for i in issues]
    root = tmp_path_factory.mktemp("rt")
    n = per_level * len(proto.between.levels)
    table = _rows(proto, n, seed)
    # every scheduled participant got exactly its level's conditions
    for pid, g in table.groupby("participant"):
        assert sorted(g["condition"]) == sorted(proto.conditions_for(g[proto.between.factor].iloc[0]))
    table.to_csv(root / "results.csv", index=False)
    first = build_report(root / "results.csv", root / "r1", protocol=proto, robustness=False,
                         figure_formats=(), progress=False)
    assert (first.out / "design.json").is_file()
    again = build_report(first.out / "tidy.csv", root / "r2", robustness=False, figure_formats=(),
                         progress=False)
    _same(first.stats, again.stats)
    assert first.stats["layout"] == again.stats["layout"]
    assert Design.from_protocol(proto).between == proto.between.factor
    ran = [t for t in again.stats["tests"] if t["p_value"] is not None]
    assert ran, "some test ran"
