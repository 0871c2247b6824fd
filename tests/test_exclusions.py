"""Exclusions (issue 23 item 7): `study analyze --exclude ID="reason"` and exclusions.toml leave a
participant out of every table and test, keep their rows (excluded.csv) and say so in the report."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from scipy import stats as sps

from study.cli import main

TIMES = {"K": [120, 200, 150, 300, 180, 260], "G": [160, 210, 190, 320, 150, 300]}
DIFF = {"K": [3, 4, 2, 5, 3, 4], "G": [5, 5, 3, 6, 4, 7]}


def _csv(tmp_path):
    rows = ["participant,condition,position,skill,teaching_time_s,difficulty"]
    for i in range(6):
        for pos, c in enumerate(("K", "G") if i % 2 == 0 else ("G", "K"), 1):
            rows.append(f"S0{i + 1},{c},{pos},{'pour' if pos == 1 else 'box'},{TIMES[c][i]},{DIFF[c][i]}")
    f = tmp_path / "results.csv"
    f.write_text("\n".join(rows) + "\n")
    return f


def _analyze(args, capsys):
    code = main(["analyze", *args, "--no-robustness", "--figures", "png", "--no-progress"])
    return code, capsys.readouterr()


def test_excluded_participants_leave_the_tests_and_the_report_says_why(tmp_path, capsys):
    f = _csv(tmp_path)
    (tmp_path / "exclusions.toml").write_text('S02 = "did not follow the instructions"\n'
                                              'S05 = "a reason the command line overrides"\n')
    out = tmp_path / "rep"
    code, io = _analyze([str(f), "--out", str(out), "--exclude", "S05=the robot froze"], capsys)
    assert code == 0, io.err
    assert "excluded: S02, S05 (N 6 -> 4" in io.out
    st = json.loads((out / "stats.json").read_text())
    assert st["n_participants"] == 4
    assert [(e["participant"], e["reason"]) for e in st["exclusions"]["excluded"]] == [
        ("S02", "did not follow the instructions"), ("S05", "the robot froze")]
    wil = next(t for t in st["tests"] if t["measure"] == "difficulty" and t["test"] == "wilcoxon")
    keep = [0, 2, 3, 5]
    ref = sps.wilcoxon([DIFF["K"][i] for i in keep], [DIFF["G"][i] for i in keep])
    assert wil["p_value"] == pytest.approx(ref.pvalue)
    md = (out / "report.md").read_text()
    assert "## Exclusions" in md and "- S02: did not follow the instructions (2 row(s)" in md
    assert "N = 6 participants before the exclusions, 4 analysed" in md
    tidy = pd.read_csv(out / "tidy.csv")
    assert set(tidy["participant"]) == {"S01", "S03", "S04", "S06"}
    ex = pd.read_csv(out / "excluded.csv")
    assert sorted(set(ex["participant"])) == ["S02", "S05"] and len(ex) == 4
    assert set(ex["exclusion_reason"]) == {"did not follow the instructions", "the robot froze"}
    assert f.read_text().count("S02,") == 2            # the data themselves are untouched


@pytest.mark.parametrize("extra, needle", [
    (["--exclude", "S99=typo"], "S99: no such participant"),
    (["--exclude", "S02"], "give the participant and the reason"),
    (["--exclude", "S02="], "give the participant and the reason"),
])
def test_bad_exclusions_are_errors_that_name_the_fix(tmp_path, capsys, extra, needle):
    code, io = _analyze([str(_csv(tmp_path)), "--out", str(tmp_path / "rep"), *extra], capsys)
    assert code == 2 and needle in io.err, io.err


def test_a_bad_exclusions_file_names_the_file(tmp_path, capsys):
    f = _csv(tmp_path)
    (tmp_path / "exclusions.toml").write_text("S02 = 3\n")
    code, io = _analyze([str(f), "--out", str(tmp_path / "rep")], capsys)
    assert code == 2 and "exclusions.toml: S02: expected the reason as text" in io.err
