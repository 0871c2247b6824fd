"""Random own instruments (1-3, 1-4 items of every kind, any points, reverse items, options, bounds),
placed at random in surveys.before / after_condition / final of a short two-condition protocol:
the check accepts them, a simulated participant's log asks exactly their items in the right
survey with answers the item accepts, and the tidy table has each item's column and each
score (the mean of the Likert items, reverse items reversed), the same after a tidy.csv round trip."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from study import survey
from study.log import SessionHistory
from study.protocol import parse_protocol
from study.simulated import simulate_participant
from tests.protocol_strategies import protocol_toml

ROOT = Path(__file__).resolve().parent.parent
BASE = tomllib.loads((ROOT / "protocols" / "two-mode.toml").read_text().replace(
    "teaching_limit_s = 300", "teaching_limit_s = 40").replace("warning_s = 240", "warning_s = 30"))
PROPERTY = settings(derandomize=True, deadline=None, max_examples=8, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
_WORDS = st.text(st.characters(min_codepoint=97, max_codepoint=122), min_size=1, max_size=12)


@st.composite
def items(draw, prefix: str) -> list[dict]:
    out = []
    points = draw(st.integers(2, 11))  # one scale per instrument (its score is the mean)
    for j in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(survey.ITEM_KINDS))
        it = {"id": f"{prefix}_i{j}", "text": f"Question {j}?", "kind": kind}
        if kind == "likert":
            it["points"] = points
            if draw(st.booleans()):
                it["reverse"] = True
            if draw(st.booleans()):
                it["anchors"] = ["low", "high"]
        elif kind == "choice":
            it["options"] = draw(st.lists(_WORDS, min_size=2, max_size=4, unique=True))
        elif kind == "number" and draw(st.booleans()):
            lo = draw(st.integers(0, 50))
            it["min"], it["max"] = lo, lo + draw(st.integers(1, 60))
        out.append(it)
    return out


@st.composite
def protocols_with_instruments(draw) -> tuple[dict, dict]:
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    insts = [{"id": f"q{i}", "title": f"Questionnaire {i}", "items": draw(items(f"q{i}"))}
             for i in range(draw(st.integers(1, 3)))]
    where = {inst["id"]: draw(st.sampled_from(("before", "after_condition", "final"))) for inst in insts}
    d["instruments"] = insts
    d["surveys"] = {"before": [i for i, w in where.items() if w == "before"],
                    "after_condition": ["difficulty"] + [i for i, w in where.items() if w == "after_condition"],
                    "final": ["preference"] + [i for i, w in where.items() if w == "final"]}
    return d, where


@pytest.mark.slow
@PROPERTY
@given(protocols_with_instruments())
def test_random_own_instruments_are_asked_logged_and_tabled(tmp_path_factory, case):
    from analysis.load import load, load_csv

    d, where = case
    proto, issues = parse_protocol(protocol_toml(d), "random.toml")
    assert not issues, [str(i) for i in issues]
    root = tmp_path_factory.mktemp("study")
    simulate_participant("S01", 0, str(root), 3, protocol=proto, preview=False)
    h = SessionHistory.read(root / "S01")
    assert h.done
    surveys = {"before": [h.before_survey], "after_condition": [c.survey for c in h.conditions],
               "final": [h.final_survey]}
    for iid, w in where.items():
        inst = proto.own_instruments[iid]
        for answers in surveys[w]:
            got = answers.by_instrument[iid]
            assert list(got) == [q.id for q in inst.questions]  # exactly its items, in order
            for q in inst.questions:
                assert survey.validate_answer(q, got[q.id]) == got[q.id]
        for other in set(surveys) - {w}:
            assert not any(a.answered(iid) for a in surveys[other])
    data = load(root)
    t = data.table
    for col, kind, inst in data.design.own_columns():
        assert col in t.columns
        if kind == "score":
            for _, row in t.iterrows():
                assert row[col] == pytest.approx(survey.scale_score(inst, {q.id: row[q.id] for q in inst.questions}))
    assert [m.key for m in data.design.measures()][2:] == [
        i for i in proto.surveys_after_condition if i in proto.own_instruments
        and proto.own_instruments[i].likert_items]
    csv = root / "tidy.csv"
    data.export().to_csv(csv, index=False)
    back = load_csv(csv, proto).table
    for col, kind, _ in data.design.own_columns():
        a, b = t[col].tolist(), back[col].tolist()
        if kind in ("choice", "text"):
            assert a == b, col
        else:
            assert a == pytest.approx(b, nan_ok=True), col
