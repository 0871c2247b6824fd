"""A bounded fuzz of the skill loader (fixed seed, a few seconds): whatever bytes or JSON a file holds,
`Skill.load` either returns a skill or raises one SkillFormatError naming the file and a fix. Never
another exception, never a traceback."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ckf.skill import Skill, SkillFormatError
from ckf.skill_format import MAX_KEYFRAMES, MAX_NESTING

FUZZ = settings(derandomize=True, max_examples=250, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

GOOD = {"schema": "ckf.skill", "version": 1, "name": "s", "task": "platter",
        "keyframes": [{"center": [0.5, 0.0, 0.2], "rotation": [1, 0, 0, 0], "half_extents": [0.05, 0.05, 0.05],
                       "orientation": [1, 0, 0, 0], "hand": "open"}],
        "provenance": {"kind": "created", "source": "", "created": "", "method": "", "parent": "", "details": {}}}

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-10**60, max_value=10**60)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner, max_size=5),
    max_leaves=20)

PATHS = [("schema",), ("version",), ("name",), ("task",), ("keyframes",), ("provenance",), ("provenance", "kind"),
         ("provenance", "details"), ("keyframes", 0), ("keyframes", 0, "center"), ("keyframes", 0, "rotation"),
         ("keyframes", 0, "half_extents"), ("keyframes", 0, "orientation"), ("keyframes", 0, "hand"),
         ("keyframes", 0, "center", 1)]


def check_load(path) -> None:
    try:
        Skill.load(path)
    except SkillFormatError as e:
        text = str(e)
        assert str(path) in text and "Fix:" in text, text


def replaced(path: tuple, value):
    d = json.loads(json.dumps(GOOD))
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


@FUZZ
@given(data=st.binary(max_size=300))
def test_any_bytes(tmp_path, data):
    p = tmp_path / "s.json"
    p.write_bytes(data)
    check_load(p)


@FUZZ
@given(path=st.sampled_from(PATHS), value=json_values)
def test_any_value_in_any_field(tmp_path, path, value):
    p = tmp_path / "s.json"
    p.write_text(json.dumps(replaced(path, value)))
    check_load(p)


@FUZZ
@given(pos=st.integers(min_value=0, max_value=400), junk=st.text(alphabet='[]{}",:0123456789.eE-+ \\nNaI\u00ff',
                                                                   max_size=12), cut=st.booleans())
def test_edits_of_a_valid_file(tmp_path, pos, junk, cut):
    text = json.dumps(GOOD)
    pos = min(pos, len(text))
    text = text[:pos] + junk + (text[pos + len(junk):] if cut else text[pos:])
    p = tmp_path / "s.json"
    p.write_text(text, encoding="utf-8")
    check_load(p)


@pytest.mark.parametrize("text", [
    "[" * 100_000, "{\"a\":" * 50_000, "1" + "0" * 5000, "[1" + "0" * 400 + "]",
    json.dumps(replaced(("keyframes", 0, "center"), [10**400, 0, 0])),
    json.dumps(replaced(("keyframes",), [GOOD["keyframes"][0]] * (MAX_KEYFRAMES + 1))),
    json.dumps(replaced(("provenance", "details"), json.loads("[" * (MAX_NESTING - 2) + "]" * (MAX_NESTING - 2)))),
    json.dumps(replaced(("keyframes", 0, "center"), [math.nan, 0, 0])),
    json.dumps(replaced(("keyframes", 0, "center"), "0.5, 0, 0.2")),
    json.dumps(replaced(("version",), True)),
])
def test_hostile_files(tmp_path, text):
    p = tmp_path / "s.json"
    p.write_text(text)
    with pytest.raises(SkillFormatError) as e:
        Skill.load(p)
    assert str(p) in str(e.value) and "Fix:" in str(e.value)


def test_a_huge_file_is_refused_without_reading_it_all(tmp_path):
    p = tmp_path / "big.json"
    with open(p, "wb") as f:
        f.seek(64 * 1024 * 1024)
        f.write(b" ")
    with pytest.raises(SkillFormatError, match="larger than 4 MiB"):
        Skill.load(p)
