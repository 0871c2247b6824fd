"""A simulated participant's free-text comments speak only of the conditions it had (issue 23
item 2): in a between-subjects or mixed design a participant gets a subset of the protocol's
conditions, and a comment on a mode it never used would be made-up data."""

from __future__ import annotations

from study.simulated import simulate_participant
from study.simulated_answers import COMMENTS

from tests.test_design_tests import BETWEEN_BASE, ONE_EACH, _proto


def _final_comments(folder) -> str:
    from study.log import SessionHistory

    h = SessionHistory.read(folder / "S02")
    return " ".join(str(r.answer) for r in h.final_survey.records if r.instrument == "comments")


def test_a_between_participants_comments_name_only_its_own_condition(tmp_path):
    proto = _proto(BETWEEN_BASE + ONE_EACH)
    # S01 would be the first level (kin, condition K); the second participant gets the second
    # level (gui, condition G): make the folder hold a completed S01 first
    simulate_participant("S01", 0, str(tmp_path), 0, protocol=proto, preview=False)
    runner = simulate_participant("S02", 1, str(tmp_path), 0, protocol=proto, preview=False)
    assert tuple(runner.assignment.order) == ("G",)
    text = _final_comments(tmp_path)
    assert text and text in COMMENTS["gui"], text
    assert not any(k in text for k in COMMENTS["kinesthetic"]), text
