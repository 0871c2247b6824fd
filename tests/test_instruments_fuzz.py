"""The check of [[instruments]] and [surveys] never raises: any value of any type in any field
(hypothesis, fixed seed) gives a Protocol or a list of issues naming a line or a field and a fix."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from study.protocol import parse_protocol
from tests.protocol_strategies import protocol_toml

ROOT = Path(__file__).resolve().parent.parent
BASE = tomllib.loads((ROOT / "protocols" / "own-questionnaire.toml").read_text())
VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 30, 10 ** 30), st.floats(allow_nan=True),
                   st.text(max_size=8), st.lists(st.one_of(st.integers(-3, 20), st.text(max_size=5)), max_size=4),
                   st.dictionaries(st.text(min_size=1, max_size=5), st.integers(), max_size=2))
FIELDS = ("id", "title", "items", "text", "kind", "points", "anchors", "options", "reverse", "min", "max",
          "before", "after_condition", "final", "wording", "extra_field")


@settings(derandomize=True, deadline=None, max_examples=300, database=None)
@given(st.lists(st.tuples(st.integers(0, 1), st.integers(0, 3), st.sampled_from(FIELDS), VALUES),
                min_size=1, max_size=4))
def test_no_value_in_an_instrument_or_survey_field_crashes_the_check(edits):
    d = copy.deepcopy(BASE)
    for i, j, field, value in edits:
        if value is None:
            continue
        inst = d["instruments"][i]
        if field in ("before", "after_condition", "final", "wording"):
            d["surveys"][field] = value
        elif field in ("id", "title", "items"):
            inst[field] = value
        elif isinstance(inst.get("items"), list) and inst["items"] and isinstance(inst["items"][0], dict):
            inst["items"][min(j, len(inst["items"]) - 1)][field] = value  # (items may be fuzzed away)
    try:
        text = protocol_toml(d)
    except (TypeError, ValueError):
        return  # a value TOML cannot write (our writer's limit, not the checker's)
    proto, issues = parse_protocol(text, "fuzz.toml")
    assert (proto is None) == bool(issues)
    for issue in issues:
        assert issue.field and "Fix" in issue.message or "expected" in issue.message or "unknown" in issue.message, \
            str(issue)
