"""A tidy.csv analysed alone, without a protocol and without its design.json (issue 23 item 5):
the report says which design it read and from what (conditions in their first appearance's
order, instruments from the columns that hold values), never "design from " with nothing after
it, claims no declared plan, and raises no problem for a question the study never asked (an
empty preference column) or a condition a between-subjects participant never had."""

from __future__ import annotations

import shutil

import pytest

from analysis.report import build_report

from tests.test_design_tests import BETWEEN_BASE, ONE_EACH, _proto


def _alone(report_dir, tmp_path):
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(report_dir / "tidy.csv", alone / "tidy.csv")      # no design.json beside it
    return alone / "tidy.csv"


@pytest.mark.slow
def test_a_simulated_between_studys_tidy_csv_alone_says_what_it_inferred(tmp_path):
    from study.simulated import simulate_participant

    proto = _proto(BETWEEN_BASE + ONE_EACH)
    for i, pid in enumerate(("S01", "S02")):     # one per group: S01 K, S02 G
        simulate_participant(pid, i, str(tmp_path / "sim"), 0, protocol=proto, preview=False)
    first = build_report(tmp_path / "sim", tmp_path / "r1", robustness=False, figure_formats=(), progress=False)
    again = build_report(_alone(first.out, tmp_path), tmp_path / "r2", robustness=False, figure_formats=(),
                         progress=False)
    md = (tmp_path / "r2" / "report.md").read_text()
    head = md.split("## Data problems")[0]
    assert "Design from the contents of tidy.csv, with no --protocol and no design.json for it (read off " \
           "the data: conditions in the order they first appear in its condition column" in head
    assert "design from " not in md.lower().replace("design from the contents", "")
    assert "The protocol declares" not in md and "No protocol was given" in md
    assert "no protocol: the design was read off the data" in md
    problems = md.split("## Data problems")[1].split("\n## ")[0]
    # the protocol never asked the preference: one line says its column is empty, no blank answers
    assert "preference blank" not in problems
    assert problems.count("preference") == 1 and "column(s) preference hold no values: not analysed" in problems
    assert "no row for this condition" not in problems   # one condition each, by design
    assert problems.count("env_successes") == 1    # one line, not one per row
    assert "Design: each participant in the data has one condition" in md
    # the tests are the independent-groups tests, as with the protocol
    names = {t["name"] for t in again.stats["tests"] if t["measure"] == "difficulty"}
    assert {n for n in names if "Mann-Whitney" in n or "Welch" in n} == {
        t["name"] for t in first.stats["tests"] if t["measure"] == "difficulty"
        and ("Mann-Whitney" in t["name"] or "Welch" in t["name"])}
    assert not again.stats["plan"]["declared"]


def test_a_within_tidy_csv_alone_names_the_paper_protocol_it_used(tmp_path):
    from analysis.synthetic import write_study

    write_study(tmp_path / "s", n=4, seed=2)
    first = build_report(tmp_path / "s", tmp_path / "r1", robustness=False, figure_formats=(), progress=False)
    build_report(_alone(first.out, tmp_path), tmp_path / "r2", robustness=False, figure_formats=(), progress=False)
    md = (tmp_path / "r2" / "report.md").read_text()
    assert ("Design from the contents of tidy.csv, with no --protocol and no design.json for it: its "
            "conditions and tasks are the paper's, so the paper's protocol (kurenkov2015.toml) supplies") in md
