"""The skill model: geometry, JSON round trip, and the promised errors on bad files."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ckf.skill import CKeyframe, Provenance, Skill, SkillFormatError


def box(center=(0.4, 0.0, 0.2), half=(0.05, 0.1, 0.02), rot=(1, 0, 0, 0), hand="open"):
    return CKeyframe(np.array(center), np.array(rot, float), np.array(half), np.array([0, 1, 0, 0.0]), hand)


def test_contains_respects_rotation():
    q = Rotation.from_euler("z", 90, degrees=True).as_quat(scalar_first=True)
    k = box(half=(0.2, 0.01, 0.01), rot=q)  # long along the world y axis after rotation
    assert k.contains([0.4, 0.15, 0.2])
    assert not k.contains([0.55, 0.0, 0.2])
    assert k.contains(np.array([[0.4, 0.0, 0.2], [0.4, 0.3, 0.2]])).tolist() == [True, False]


def test_sample_corners_volume():
    q = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_quat(scalar_first=True)
    k = box(rot=q)
    pts = k.sample(500, rng=1)
    assert pts.shape == (500, 3) and k.contains(pts).all()
    assert np.allclose(k.sample(5, rng=3), k.sample(5, rng=3))
    corners = k.corners()
    assert corners.shape == (8, 3) and k.contains(corners).all()
    assert math.isclose(k.volume(), 8 * 0.05 * 0.1 * 0.02)
    # the corners span exactly the box: the farthest pair is the diagonal
    d = max(np.linalg.norm(a - b) for a in corners for b in corners)
    assert math.isclose(d, 2 * np.linalg.norm(k.half_extents))


def test_near_unit_quaternion_is_normalised_far_one_rejected():
    k = CKeyframe(np.zeros(3), np.array([1.01, 0, 0, 0]), np.ones(3) * 0.1, np.array([1, 0, 0, 0.0]))
    assert math.isclose(np.linalg.norm(k.rotation), 1.0)
    with pytest.raises(SkillFormatError, match="rotation.*far from 1"):
        CKeyframe(np.zeros(3), np.array([2.0, 0, 0, 0]), np.ones(3) * 0.1, np.array([1, 0, 0, 0.0]))


def test_keyframe_owns_a_copy_of_its_arrays():
    c = np.array([0.4, 0.0, 0.2])
    k = CKeyframe(c, np.array([1.0, 0, 0, 0]), np.ones(3) * 0.1, np.array([1.0, 0, 0, 0]))
    c[0] = 9.0
    assert k.center[0] == 0.4


finite = st.floats(-1, 1, allow_nan=False)
quats = st.tuples(finite, finite, finite, finite).filter(lambda q: np.linalg.norm(q) > 0.1)


@st.composite
def ckeyframes(draw):
    q = np.array(draw(quats))
    o = np.array(draw(quats))
    return CKeyframe(np.array(draw(st.tuples(finite, finite, finite))), q / np.linalg.norm(q),
                     np.array(draw(st.tuples(*[st.floats(1e-4, 1.5)] * 3))), o / np.linalg.norm(o),
                     draw(st.sampled_from(["open", "closed"])))


@given(st.lists(ckeyframes(), max_size=6), st.text(max_size=20))
@settings(max_examples=60, deadline=None)
def test_json_round_trip_is_lossless(kfs, name):
    s = Skill(name, "platter", tuple(kfs), Provenance("created", "gui", "2026-01-01T00:00:00+00:00"))
    back = Skill.from_json(s.to_json(), "test")
    assert back == s
    assert back.content_hash() == s.content_hash()
    assert back.to_json() == s.to_json()


def test_save_load_and_refuse_overwrite(tmp_path):
    s = Skill("a", "pour", (box(),))
    p = s.save(tmp_path / "a.json")
    assert Skill.load(p) == s
    with pytest.raises(FileExistsError):
        s.save(p)
    s.save(p, overwrite=True)


def good_dict():
    return Skill("a", "platter", (box(),)).to_dict()


@pytest.mark.parametrize("mutate, field, words", [
    (lambda d: d["keyframes"][0].update(center=[float("nan"), 0, 0]), "keyframes[0].center", "NaN"),
    (lambda d: d["keyframes"][0].update(half_extents=[0.1, 0.0, 0.1]), "keyframes[0].half_extents", "positive"),
    (lambda d: d["keyframes"][0].update(half_extents=[0.1, -1, 0.1]), "keyframes[0].half_extents", "positive"),
    (lambda d: d["keyframes"][0].update(half_extents=[50, 1, 1]), "keyframes[0].half_extents", "absurd"),
    (lambda d: d["keyframes"][0].update(orientation=[0, 0, 0, 3]), "keyframes[0].orientation", "far from 1"),
    (lambda d: d["keyframes"][0].update(hand="half"), "keyframes[0].hand", "unknown hand"),
    (lambda d: d["keyframes"][0].pop("rotation"), "keyframes[0].rotation", "missing"),
    (lambda d: d["keyframes"][0].update(center=[1, 2]), "keyframes[0].center", "3 numbers"),
    (lambda d: d.update(version=99), "version", "unknown schema version"),
    (lambda d: d.pop("version"), "version", "missing"),
    (lambda d: d.pop("task"), "task", "missing"),
    (lambda d: d.update(provenance={"kind": "stolen"}), "provenance.kind", "unknown kind"),
])
def test_bad_files_name_file_field_and_fix(tmp_path, mutate, field, words):
    d = good_dict()
    mutate(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(SkillFormatError) as e:
        Skill.load(p)
    msg = str(e.value)
    assert str(p) in msg and f"'{field}'" in msg and words in msg and "Fix:" in msg
    assert e.value.field == field


def test_nan_literal_and_bad_json_are_reported(tmp_path):
    p = tmp_path / "nan.json"
    p.write_text(json.dumps(good_dict()).replace("0.4", "NaN", 1))
    with pytest.raises(SkillFormatError, match="NaN"):
        Skill.load(p)
    p.write_text("{ not json")
    with pytest.raises(SkillFormatError, match=r"line 1.*not valid JSON"):
        Skill.load(p)


def test_edited_records_parent():
    s = Skill("a", "box", (box(),))
    e = s.edited([box(half=(0.2, 0.2, 0.2))])
    assert e.provenance.kind == "edited" and e.provenance.parent == s.content_hash()
    assert e.content_hash() != s.content_hash()


# -- issue 15: malformed skill data, each one SkillFormatError naming the field --------------------------
def _skill_dict(**changes):
    d = {"schema": "ckf.skill", "version": 1, "name": "s", "task": "platter",
         "keyframes": [{"center": [0.5, 0.0, 0.2], "rotation": [1, 0, 0, 0], "half_extents": [0.05, 0.05, 0.05],
                        "orientation": [1, 0, 0, 0], "hand": "open"}]}
    d.update(changes)
    return d


@pytest.mark.parametrize("changes, field", [
    ({"name": ["s"]}, "name"), ({"task": 3}, "task"), ({"version": True}, "version"),
    ({"provenance": {"kind": "created", "source": ["x"]}}, "provenance.source"),
    ({"provenance": {"kind": "created", "details": []}}, "provenance.details"),
    ({"provenance": {"kind": ["learned"]}}, "provenance.kind"),
])
def test_wrong_types_name_their_field(changes, field):
    from ckf.skill import SkillFormatError

    with pytest.raises(SkillFormatError) as e:
        Skill.from_dict(_skill_dict(**changes), "f.json")
    assert e.value.field == field and "Fix:" in str(e.value)


def test_huge_python_numbers_and_deep_details_through_the_api():
    from ckf.skill import SkillFormatError

    d = _skill_dict()
    d["keyframes"][0]["center"] = [10**400, 0, 0]
    with pytest.raises(SkillFormatError, match="keyframes\\[0\\].center"):
        Skill.from_dict(d, "api")
    deep: dict = {}
    node = deep
    for _ in range(5000):
        node["x"] = {}
        node = node["x"]
    with pytest.raises(SkillFormatError, match="provenance.details"):
        Skill.from_dict(_skill_dict(provenance={"kind": "created", "details": deep}), "api")


def test_a_utf8_bom_is_accepted(tmp_path):
    p = tmp_path / "bom.json"
    p.write_bytes(b"\xef\xbb\xbf" + json.dumps(_skill_dict()).encode())
    assert Skill.load(p).name == "s"
