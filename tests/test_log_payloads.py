"""study.log.payloads: the log's geometry fields read once, tolerantly: a real c-keyframe's
to_dict() reads back as the box it was; odd payloads read as None or the identity, never raise."""

import numpy as np
import pytest

from ckf.skill import CKeyframe, Provenance, Skill
from study.log.payloads import IDENTITY, BoxPayload, KeyframePose, skill_boxes


def test_a_logged_c_keyframe_reads_back_as_it_was():
    turned = (np.cos(0.3), 0.0, 0.0, np.sin(0.3))
    kf = CKeyframe((0.4, 0.1, 0.2), turned, (0.05, 0.02, 0.03), (0.0, 1.0, 0.0, 0.0), "closed")
    b = BoxPayload.from_dict(kf.to_dict())
    assert b.center == pytest.approx((0.4, 0.1, 0.2)) and b.half_extents == pytest.approx((0.05, 0.02, 0.03))
    assert b.rotation == pytest.approx(turned) and b.orientation == pytest.approx((0.0, 1.0, 0.0, 0.0))
    assert b.hand == "closed" and len(b.orientations) == 1
    skill = Skill("s", "pour", (kf, kf), Provenance(kind="created"))
    assert skill_boxes(skill.to_dict()) == [b, b]


def test_several_orientations_and_odd_payloads():
    d = {"center": [0, 0, 0.1], "half_extents": [-0.01, 0.02, 0.03], "rotation": [0, 0, 0, 0],
         "orientation": [0, 2, 0, 0], "orientations": [[0, 2, 0, 0], "bad", [1, 0, 0, 0]], "hand": "half"}
    b = BoxPayload.from_dict(d)
    assert b.half_extents == (0.01, 0.02, 0.03) and b.rotation == IDENTITY and b.hand == "open"
    assert b.orientations == ((0.0, 1.0, 0.0, 0.0), IDENTITY, IDENTITY) and b.orientation == (0.0, 1.0, 0.0, 0.0)
    assert BoxPayload.from_dict({"center": [0, 0, float("nan")], "half_extents": [1, 1, 1]}) is None
    assert skill_boxes({"keyframes": [d, "x"]})[1] is None and skill_boxes({"name": "no keyframes"}) is None
    assert skill_boxes("not a skill") is None


def test_a_kinesthetic_keyframe():
    kp = KeyframePose.from_dict({"position": [0.4, 0, 0.2], "orientation": [0, 0, 0, 3], "hand": "closed"})
    assert kp == KeyframePose((0.4, 0.0, 0.2), (0.0, 0.0, 0.0, 1.0), "closed")
    assert KeyframePose.from_dict({"position": [0.4, 0, 0.2]}) == KeyframePose((0.4, 0.0, 0.2), IDENTITY, None)
    assert KeyframePose.from_dict({"position": [0.4, True, 0.2]}) is None and KeyframePose.from_dict([1, 2]) is None
