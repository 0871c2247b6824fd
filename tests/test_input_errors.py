"""Every input a person can give answers with a named error, quickly (issue 24 items 2, 5, 7)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from study.cli import main

ROOT = Path(__file__).resolve().parent.parent
SKILL = {"schema": "ckf.skill", "version": 1, "name": "s", "task": "platter",
         "keyframes": [{"center": [0.4, 0.0, 0.2], "rotation": [1, 0, 0, 0], "half_extents": [0.05, 0.05, 0.05],
                        "orientation": [0, 1, 0, 0], "hand": "open"}]}


@pytest.fixture
def skill(tmp_path):
    p = tmp_path / "s.json"
    p.write_text(json.dumps(SKILL))
    return p


@pytest.mark.parametrize("value,kind", [('["friedman"]', "list"), ("{ a = 1 }", "table"), ("3", "number")])
def test_a_primary_test_that_is_not_text_is_a_named_error(tmp_path, capsys, value, kind):
    text = (ROOT / "protocols" / "kurenkov2015.toml").read_text()
    assert 'teaching_time_s = "friedman"' in text
    p = tmp_path / "p.toml"
    p.write_text(text.replace('teaching_time_s = "friedman"', f"teaching_time_s = {value}", 1))
    for argv in (["protocol", "check", str(p)], ["simulate", "--protocol", str(p), "--out", str(tmp_path / "o")]):
        code = main(argv)
        err = capsys.readouterr().err
        assert code != 0 or "problem" in err
        assert "analysis.primary.teaching_time_s" in err and f"got a {kind}" in err and "Traceback" not in err


def test_evaluate_refuses_a_negative_seed_and_an_empty_task(skill, capsys):
    assert main(["evaluate", str(skill), "--seed", "-1", "--no-progress"]) == 2
    assert "--seed must be a whole number from 0" in capsys.readouterr().err
    assert main(["evaluate", str(skill), "--task", "", "--no-progress"]) == 2
    assert "--task is empty" in capsys.readouterr().err


@pytest.mark.parametrize("address,says", [("tcp://127.0.0.1:1", "no Dask scheduler answers there"),
                                          ("foo://x", "unknown scheme"), ("nonsense", "not a scheduler address")])
def test_evaluate_names_an_unreachable_scheduler_at_once(skill, capsys, address, says):
    assert main(["evaluate", str(skill), "--scheduler", address, "--no-progress"]) == 2  # no 30 s wait: a probe
    err = capsys.readouterr().err
    assert f"--scheduler {address}" in err and says in err and "dask scheduler" in err
    assert "output folder" not in err and "disk" not in err


def test_a_server_that_is_not_a_scheduler_is_named(skill, capsys, monkeypatch):
    import socket
    import threading

    import ckf.robustness

    monkeypatch.setattr(ckf.robustness, "CONNECT_TIMEOUT_S", 1.0)
    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]

    def garbage():
        c, _ = srv.accept()
        c.sendall(b"\xff" * 64)
        time.sleep(2)
        c.close()

    threading.Thread(target=garbage, daemon=True).start()
    try:
        assert main(["evaluate", str(skill), "--scheduler", f"tcp://127.0.0.1:{port}", "--no-progress"]) == 2
    finally:
        srv.close()
    err = capsys.readouterr().err
    assert "does not answer as a Dask scheduler" in err and "Traceback" not in err


@pytest.mark.parametrize("value", ["1e308", "1e19", "2.5", "1234567890123456789012345", "-1", "inf"])
@pytest.mark.parametrize("column", ["n_demonstrations", "n_keyframes", "n_gui_edits"])
def test_a_count_column_that_is_no_count_is_a_problem_naming_line_and_column(tmp_path, value, column):
    from analysis import load
    from test_analysis_csv_robust import HEADER, _good_rows as good_rows

    rows = [r + "," + (value if i == 0 else "3") for i, r in enumerate(good_rows())]
    p = tmp_path / "r.csv"
    p.write_text("\n".join([HEADER + "," + column] + rows) + "\n")
    d = load.load(p)
    assert d.table[column].isna().sum() == 1 and d.table[column].dropna().eq(3).all()
    assert any(f"r.csv line 2, column {column}: '{value}'" in p.message for p in d.problems)


def test_count_columns_cast_the_same_whatever_ran_before():
    import pandas as pd

    from analysis.tidy_data import as_int64

    for values in (["1e308", "3"], [10**25, 3], [2.5, 3.0], ["1e19", "3"], [float("inf"), 3], ["x", 3]):
        out = as_int64(pd.Series(values, dtype=object))
        assert str(out.dtype) == "Int64" and pd.isna(out.iloc[0]) and out.iloc[1] == 3, values


@pytest.mark.parametrize("details,field", [('{"x": NaN}', "provenance.details.x"),
                                           ('{"a": [1, {"b": -Infinity}]}', "provenance.details.a[1].b"),
                                           ('{"big": 1e400}', "provenance.details.big")])
def test_a_number_json_cannot_hold_in_provenance_details_is_refused(tmp_path, details, field):
    from ckf.skill import Skill, SkillFormatError

    text = json.dumps({**SKILL, "provenance": {"kind": "learned", "details": "@"}}).replace('"@"', details)
    p = tmp_path / "s.json"
    p.write_text(text)
    with pytest.raises(SkillFormatError, match=field.replace("[", r"\[").replace("]", r"\]")):
        Skill.load(p)
    ok = json.dumps({**SKILL, "provenance": {"kind": "learned", "details": {"x": "NaN", "y": 1e300}}})
    s = Skill.from_json(ok)
    assert json.loads(s.to_json(), parse_constant=lambda c: pytest.fail(f"{c} written")) == json.loads(s.to_json())
    assert s.provenance.details == {"x": "NaN", "y": 1e300}


def test_a_skill_too_long_to_execute_in_physics_is_refused_up_front_naming_the_limit(tmp_path, capsys):
    from ckf.robustness import MAX_PHYSICS_KEYFRAMES

    p = tmp_path / "long.json"
    p.write_text(json.dumps({**SKILL, "keyframes": SKILL["keyframes"] * 1000}))
    assert main(["evaluate", str(p), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"1000 c-keyframes, over the limit of {MAX_PHYSICS_KEYFRAMES}" in err and "--measure kinematic" in err
