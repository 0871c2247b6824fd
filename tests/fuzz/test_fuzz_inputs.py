"""Fuzzing what a person types or hands over (issue 24 items 2, 5, 7): a protocol's [analysis.primary]
values, a results CSV's count columns, a skill's provenance.details, evaluate's arguments. Each
either works or is refused with an error naming the field; never a traceback, never invalid JSON."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzz_settings import fuzz_settings

pytestmark = pytest.mark.fuzz

toml_values = st.recursive(
    st.booleans() | st.integers(-10**20, 10**20) | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.from_regex(r"[a-z]{1,5}", fullmatch=True),
                                                                inner, max_size=3),
    max_leaves=6)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if not (isinstance(v, float) and math.isinf(v)) else ("inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"


@fuzz_settings(20)
@given(value=toml_values, measure=st.sampled_from(["teaching_time_s", "difficulty", "preference", "zz"]))
def test_any_primary_value_is_a_named_problem_or_valid(value, measure):
    from pathlib import Path

    from study.protocol import ProtocolError, parse_protocol

    base = (Path(__file__).resolve().parents[2] / "protocols" / "kurenkov2015.toml").read_text()
    text = base.replace('teaching_time_s = "friedman"', f"{measure} = {_toml(value)}", 1)
    try:
        _, issues = parse_protocol(text, "p.toml")
    except ProtocolError:
        return
    for i in issues:
        assert str(i)


count_cells = st.one_of(st.integers(-10**30, 10**30).map(str), st.floats().map(repr),
                        st.from_regex(r"[0-9eE+\-.]{1,30}", fullmatch=True), st.text(max_size=6))


@fuzz_settings(12)
@given(cells=st.lists(count_cells, min_size=3, max_size=3))
def test_any_count_cell_is_a_number_or_a_problem(tmp_path_factory, cells):
    from analysis import load

    rows = ["participant,condition,position,skill,teaching_time_s,n_demonstrations,n_keyframes,n_gui_edits"]
    for i, c in enumerate(("K", "G", "KG")):
        for p in range(3):
            cell = cells[p].replace(",", ";").replace("\n", " ").replace('"', "'")
            rows.append(f"P{p},{c},{i + 1},platter,{100 + p},{cell},{cell},{cell}")
    path = tmp_path_factory.mktemp("c") / "r.csv"
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    try:
        d = load.load(path)
    except load.AnalysisInputError as e:
        assert "r.csv" in str(e)
        return
    for col in ("n_demonstrations", "n_keyframes", "n_gui_edits"):
        assert str(d.table[col].dtype) == "Int64"
        assert (d.table[col].dropna() >= 0).all()


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**40, 10**40) | st.floats() | st.text(max_size=6),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=4),
    max_leaves=12)


@fuzz_settings(60)
@given(details=st.dictionaries(st.text(max_size=5), json_values, max_size=4))
def test_provenance_details_never_written_back_as_invalid_json(details):
    from ckf.skill import Skill, SkillFormatError

    doc = {"schema": "ckf.skill", "version": 1, "name": "s", "task": "platter", "keyframes": [],
           "provenance": {"kind": "learned", "details": details}}
    try:
        s = Skill.from_json(json.dumps(doc))
    except (SkillFormatError, ValueError) as e:  # ValueError: json.dumps of a huge int (the digit limit)
        assert "provenance" in str(e) or "digits" in str(e) or "limit" in str(e)
        return
    text = s.to_json()

    def constant(c):
        raise AssertionError(f"{c} written into a skill file")

    json.loads(text, parse_constant=constant)


@fuzz_settings(25)
@given(seed=st.integers(-2**70, 2**70), task=st.one_of(st.none(), st.text(max_size=6)))
def test_evaluate_arguments_are_refused_or_accepted_never_a_traceback(tmp_path_factory, seed, task):
    from study.cli import main

    if 0 <= seed < 2**63 and task is None:
        return  # a valid evaluation: the robustness tests cover those; here only the refusals
    if task is not None and task.strip() and task.strip().lower() in ("platter", "pour", "box") and 0 <= seed < 2**63:
        return
    p = tmp_path_factory.mktemp("e") / "s.json"
    p.write_text(json.dumps({"schema": "ckf.skill", "version": 1, "name": "s", "task": "platter", "keyframes": [
        {"center": [0.4, 0.0, 0.2], "rotation": [1, 0, 0, 0], "half_extents": [0.05] * 3,
         "orientation": [0, 1, 0, 0], "hand": "open"}]}))
    argv = ["evaluate", str(p), "--seed", str(seed), "--no-progress"] + (["--task", task] if task is not None else [])
    assert main(argv) == 2
