"""Several orientations per c-keyframe (issue 27): the model and its JSON (schema version 2)."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ckf.skill import CKeyframe, Provenance, Skill, SkillFormatError

DOWN = np.array([0.0, 1.0, 0.0, 0.0])
TURNED = Rotation.from_euler("z", 90, degrees=True) * Rotation.from_quat(DOWN, scalar_first=True)
TURNED = TURNED.as_quat(scalar_first=True)


def kf(*orientations, hand="open"):
    return CKeyframe(np.array([0.45, 0.1, 0.15]), np.array([1.0, 0, 0, 0]), np.full(3, 0.03),
                     np.array(orientations[0], float), hand, tuple(np.array(q, float) for q in orientations))


#: a skill file as ckf-study wrote it before issue 27 (schema version 1)
V1_FILE = json.dumps({
    "schema": "ckf.skill", "version": 1, "name": "old", "task": "platter",
    "keyframes": [{"center": [0.5, 0.2, 0.1], "rotation": [1.0, 0.0, 0.0, 0.0], "half_extents": [0.05, 0.05, 0.02],
                   "orientation": [0.0, 1.0, 0.0, 0.0], "hand": "closed"}],
    "provenance": {"kind": "created", "source": "gui", "created": "2026-01-01T00:00:00+00:00", "method": "",
                   "parent": "", "details": {}}}, indent=2)


def test_one_orientation_is_the_default_and_written_as_version_1():
    k = CKeyframe(np.zeros(3), np.array([1.0, 0, 0, 0]), np.full(3, 0.1), DOWN)
    assert k.n_orientations == 1 and k.orientations[0] is k.orientation
    s = Skill("a", "platter", (k,))
    assert s.version == 1 and "orientations" not in s.to_dict()["keyframes"][0]


def test_an_old_file_loads_unchanged_and_writes_back_byte_for_byte():
    s = Skill.from_json(V1_FILE, "old.json")
    assert s.keyframes[0].n_orientations == 1
    assert s.to_json() == V1_FILE


def test_several_orientations_round_trip_as_version_2(tmp_path):
    s = Skill("two", "platter", (kf(DOWN, TURNED), kf(DOWN)), Provenance("created", "gui", "2026-01-01T00:00:00+00:00"))
    d = s.to_dict()
    assert d["version"] == 2 and len(d["keyframes"][0]["orientations"]) == 2
    assert "orientations" not in d["keyframes"][1]
    back = Skill.load(s.save(tmp_path / "two.json"))
    assert back == s and back.to_json() == s.to_json() and back.content_hash() == s.content_hash()
    assert np.array_equal(back.keyframes[0].orientations[1], s.keyframes[0].orientations[1])
    # the orientations are part of what the skill constrains
    assert s.content_hash() != Skill("two", "platter", (kf(DOWN), kf(DOWN))).content_hash()


def test_a_version_2_keyframe_may_give_only_its_orientations():
    d = Skill("two", "platter", (kf(DOWN, TURNED),)).to_dict()
    del d["keyframes"][0]["orientation"]
    k = Skill.from_dict(d, "f.json").keyframes[0]
    assert np.array_equal(k.orientation, DOWN) and k.n_orientations == 2


@pytest.mark.parametrize("version, words", [(3, "newer ckf-study"), (99, "newer ckf-study"), (0, "unknown schema")])
def test_an_unknown_version_is_refused_naming_it(version, words):
    d = json.loads(V1_FILE)
    d["version"] = version
    with pytest.raises(SkillFormatError) as e:
        Skill.from_dict(d, "new.json")
    assert e.value.field == "version" and f"version {version}" in str(e.value) and words in str(e.value)
    assert "Fix:" in str(e.value)


@pytest.mark.parametrize("mutate, field, words", [
    (lambda d: d.update(version=1), "keyframes[0].orientations", "needs schema version 2"),
    (lambda d: d["keyframes"][0].update(orientations=[]), "keyframes[0].orientations", "at least one"),
    (lambda d: d["keyframes"][0].update(orientations="down"), "keyframes[0].orientations", "list"),
    (lambda d: d["keyframes"][0]["orientations"].__setitem__(1, [0, 0, 0, 4]), "keyframes[0].orientations[1]",
     "far from 1"),
    (lambda d: d["keyframes"][0]["orientations"].__setitem__(0, [1, 0, 0, 0]), "keyframes[0].orientations[0]",
     "differs from 'orientation'"),
    (lambda d: d["keyframes"][0].update(orientations=[[0, 1, 0, 0]] * 9), "keyframes[0].orientations", "limit"),
])
def test_bad_orientations_name_their_field(mutate, field, words):
    d = Skill("two", "platter", (kf(DOWN, TURNED),)).to_dict()
    mutate(d)
    with pytest.raises(SkillFormatError) as e:
        Skill.from_dict(d, "f.json")
    assert e.value.field == field and words in str(e.value) and "Fix:" in str(e.value)


def test_replace_keeps_orientation_the_first_of_orientations():
    k = kf(DOWN, TURNED)
    up = np.array([1.0, 0, 0, 0])
    a = k.replace(orientation=up)  # the first orientation only
    assert np.array_equal(a.orientation, up) and np.array_equal(a.orientations[1], TURNED)
    b = k.replace(orientations=(TURNED,))
    assert np.array_equal(b.orientation, TURNED) and b.n_orientations == 1
    c = k.with_orientation(1, up)
    assert np.array_equal(c.orientations[1], up) and np.array_equal(c.orientation, DOWN)
    d = k.orientation_added(up, 0)
    assert d.n_orientations == 3 and np.array_equal(d.orientation, up)
    assert d.orientation_removed(0) == k
    with pytest.raises(ValueError):
        kf(DOWN).orientation_removed(0)
    assert k.replace(center=np.ones(3)).n_orientations == 2


finite = st.floats(-1, 1, allow_nan=False)
quats = st.tuples(finite, finite, finite, finite).filter(lambda q: np.linalg.norm(q) > 0.1).map(
    lambda q: np.array(q) / np.linalg.norm(q))


@given(st.lists(st.lists(quats, min_size=1, max_size=4), min_size=1, max_size=4))
@settings(max_examples=40, deadline=None)
def test_json_round_trip_is_lossless_with_any_orientations(per_kf):
    s = Skill("p", "pour", tuple(kf(*qs) for qs in per_kf))
    back = Skill.from_json(s.to_json(), "t")
    assert back == s and back.to_json() == s.to_json()
    assert s.version == (2 if any(len(qs) > 1 for qs in per_kf) else 1)
