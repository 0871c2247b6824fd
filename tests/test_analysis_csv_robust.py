"""Malformed analysis input never gives a traceback: the reproducers of issue 15 through the CLI,
and a bounded hypothesis fuzz of load_csv (derandomised: the same examples on every run)."""

from __future__ import annotations

import os
import stat
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analysis import load
from study.cli import main as study_main

HEADER = "participant,condition,position,skill,teaching_time_s,difficulty,preference,env_successes,env_total"


def _good_rows(n=4):
    rows, orders = [], ["K-G-KG", "G-KG-K", "KG-K-G", "K-KG-G", "G-K-KG", "KG-G-K"]
    for i in range(n):
        for pos, c in enumerate(orders[i % 6].split("-"), 1):
            rows.append(f"P{i + 1},{c},{pos},{['platter', 'pour', 'box'][pos - 1]},{100 + 13 * i + 7 * pos},"
                        f"{(i + pos) % 7 + 1},KG,{(i + 2 * pos) % 16},15")
    return rows


def _analyze(capsys, path, *extra):
    code = study_main(["analyze", str(path), "--no-robustness", "--no-progress", "--figures", "png",
                       *extra])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_row_with_missing_trailing_fields_is_a_problem_not_a_crash(tmp_path, capsys):
    p = tmp_path / "r.csv"
    p.write_text("\n".join([HEADER] + _good_rows() + ["P01,G,2,pour"]) + "\n")
    code, out, err = _analyze(capsys, p)
    assert code == 0, err
    md = (tmp_path / "r_report" / "report.md").read_text()
    assert "r.csv line 14: 4 of 9 fields" in md and "treated as blank" in md


def test_position_1e20_is_a_problem_naming_line_and_column(tmp_path, capsys):
    rows = _good_rows()
    rows[0] = rows[0].replace(",1,platter,", ",1e20,platter,")
    p = tmp_path / "r.csv"
    p.write_text("\n".join([HEADER] + rows) + "\n")
    code, out, err = _analyze(capsys, p)
    assert code == 0, err
    md = (tmp_path / "r_report" / "report.md").read_text()
    assert "r.csv line 2, column position: '1e20' is outside 1..3" in md


def test_non_utf8_csv_is_one_clear_error(tmp_path, capsys):
    p = tmp_path / "r.csv"
    p.write_bytes((HEADER + "\n").encode() + b"P1,K,1,platter,1\xff0,3,K,1,15\n")
    code, out, err = _analyze(capsys, p)
    assert code == 2 and "line 2" in err and "not UTF-8" in err and "Traceback" not in err


@pytest.mark.parametrize("content,kind", [
    (None, "cannot read"),                         # a file that does not exist
    (b"\x00\x01\x02\xff" * 100, "not UTF-8"),      # binary
    (b"[" * 5000, "not a valid skill"),            # deep nesting
    (b'{"name": "x", "task": "pour", "keyframes": [{"center": [1' + b"0" * 5000 + b', 0, 0]}]}',
     "not a valid skill"),                         # a 5,000-digit number
])
def test_bad_skill_file_is_a_problem_naming_the_file_and_the_rest_is_analysed(tmp_path, capsys, content, kind):
    skill = tmp_path / "s.json"
    if content is not None:
        skill.write_bytes(content)
    rows = [r + "," for r in _good_rows()]
    rows[0] = rows[0] + "s.json"
    p = tmp_path / "r.csv"
    p.write_text("\n".join([HEADER + ",skill_file"] + rows) + "\n")
    code, out, err = _analyze(capsys, p)
    assert code == 0, err
    md = (tmp_path / "r_report" / "report.md").read_text()
    line = next(x for x in md.splitlines() if "[bad_skill]" in x)
    assert "s.json" in line and kind in line and "line 2, column skill_file" in line


def test_skill_file_dev_zero_is_refused_without_reading(tmp_path):
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero here")
    skill, err = load.read_skill_file(load.Path("/dev/zero"))
    assert skill is None and "not a regular file" in err
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(load.MAX_SKILL_BYTES + 1)      # sparse: no disk used
    skill, err = load.read_skill_file(big)
    assert skill is None and "limit" in err


def test_empty_inputs_are_errors_naming_what_is_missing(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    code, _, err = _analyze(capsys, tmp_path / "empty")
    assert code == 2 and "no session.mcap" in err
    p = tmp_path / "h.csv"
    p.write_text(HEADER + "\n")
    code, _, err = _analyze(capsys, p)
    assert code == 2 and "no rows" in err
    p.write_text("")
    code, _, err = _analyze(capsys, p)
    assert code == 2 and "empty file" in err
    blank = [",".join(r.split(",")[:5]) + ",,KG,3,15" for r in _good_rows()]   # difficulty blank
    p.write_text("\n".join([HEADER] + blank) + "\n")
    # without a protocol an empty column is no instrument (a report's tidy.csv has a column for
    # every measure it knows): analysed without it, and said so (issue 23 item 5)
    code, out, err = _analyze(capsys, p)
    assert code == 0 and "column(s) difficulty hold no values: not analysed" in out, err
    code, out, err = _analyze(capsys, p, "--measures", "teaching_time_s,preference")
    assert code == 0, err


@pytest.mark.skipif(sys.platform == "win32" or os.geteuid() == 0, reason="root can write anywhere")
def test_read_only_out_folder_is_one_clear_message(tmp_path, capsys):
    p = tmp_path / "r.csv"
    p.write_text("\n".join([HEADER] + _good_rows()) + "\n")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        code, _, err = _analyze(capsys, p, "--out", str(ro / "rep"))
    finally:
        ro.chmod(stat.S_IRWXU)
    assert code == 2 and "cannot write the report" in err and "--out" in err
    assert err.count("\n") <= 2 and "Traceback" not in err


def test_read_only_out_folder_as_root_via_a_file_in_the_way(tmp_path, capsys):
    """Root ignores permissions; a file where the folder should be fails the same way."""
    p = tmp_path / "r.csv"
    p.write_text("\n".join([HEADER] + _good_rows()) + "\n")
    (tmp_path / "blocker").write_text("")
    code, _, err = _analyze(capsys, p, "--out", str(tmp_path / "blocker" / "rep"))
    assert code == 2 and "cannot write the report" in err and "Traceback" not in err


@pytest.mark.slow
def test_2000_participants_exact_test_falls_back_with_a_note(tmp_path, capsys):
    rows = [HEADER]
    prefs = ["K", "G", "KG"]
    for i in range(2000):
        for pos, c in enumerate(("K", "G", "KG"), 1):
            rows.append(f"P{i},{c},{pos},{['platter', 'pour', 'box'][pos - 1]},{100 + (i * 7 + pos * 13) % 400},"
                        f"{(i + pos) % 7 + 1},{prefs[(i * i) % 3]},{(i + pos) % 16},15")
    p = tmp_path / "big.csv"
    p.write_text("\n".join(rows) + "\n")
    code, out, err = _analyze(capsys, p)
    assert code == 0, err
    md = (tmp_path / "big_report" / "report.md").read_text()
    assert "Monte Carlo" in md and "too many to enumerate" in md


_CELLS = st.sampled_from(["", " ", "K", "G", "KG", "k-gui", "Kinesthetic", "x", "1", "2", "3", "0",
                          "-1", "1e20", "-1e308", "nan", "inf", "NA", "15", "7.5", "999999999999999999999",
                          '"a,b"', '"', "platter", "pour", "box", "P1", "P2", "P01\n", "\t", "é", "true"])


@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(rows=st.lists(st.lists(_CELLS, min_size=0, max_size=12), min_size=0, max_size=12),
       extra=st.sampled_from(["", ",skill_file", ",locked,order", ",tlx_mental,sus_score"]))
def test_fuzz_load_csv_never_raises_anything_but_its_error(tmp_path_factory, rows, extra):
    p = tmp_path_factory.mktemp("fz") / "f.csv"
    p.write_text("\n".join([HEADER + extra] + [",".join(r) for r in rows]) + "\n")
    try:
        data = load.load_csv(p)
    except load.AnalysisInputError as e:
        assert str(p) in str(e)
        return
    assert set(data.table["condition"]) <= set(data.design.ids)
    assert all(isinstance(x.message, str) for x in data.problems)
