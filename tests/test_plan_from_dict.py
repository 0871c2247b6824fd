"""Plan.from_dict: a logged plan (Plan.to_dict() through JSON) read back as the Plan it was, and a
damaged one read as far as it goes (real OMPL plans)."""

import json

import numpy as np

from ckf.planning import OUTSIDE_WORKSPACE, KeyframeOutcome, Plan, plan_skill, skill_from_natural
from ckf.scenes import build_scene
from ckf.skill import CKeyframe, Skill


def _through_json(plan: Plan) -> dict:
    return json.loads(json.dumps(plan.to_dict()))


def test_a_logged_plan_reads_back_as_it_was():
    scene = build_scene("platter")
    ok = plan_skill(skill_from_natural("platter"), scene, seed=0)
    far = CKeyframe(np.array([3.0, 0.0, 0.2]), np.array([1.0, 0, 0, 0]), np.array([0.03, 0.03, 0.01]),
                    np.array([0.0, 1.0, 0.0, 0.0]), "open")
    fail = plan_skill(Skill("far", "platter", (far,)), scene)
    for plan in (ok, fail):
        back = Plan.from_dict(_through_json(plan))
        assert back.to_dict() == _through_json(plan)
        assert back.qpos.shape == plan.qpos.shape and back.failed_keyframe == plan.failed_keyframe
    assert Plan.from_dict(_through_json(fail)).reason == OUTSIDE_WORKSPACE
    assert [h for _, h in Plan.from_dict(_through_json(ok)).hand_events] == ["closed", "open"]


def test_a_damaged_plan_reads_as_far_as_it_goes():
    d = {"success": False, "qpos": [[0.1] * 5], "times": "soon", "hand_events": [[0.5, "closed"], ["x", "open"], 3],
         "keyframes": [{"index": 0, "success": True, "goal_position": [0, 0, "z"]}, {"success": False}, "odd",
                       {"index": 1, "success": False, "reason": "outside_workspace", "ik_solutions": "many"}]}
    p = Plan.from_dict(d)
    assert p.qpos.shape == (0, 6) and p.times.shape == (0,)
    assert p.hand_events == [(0.5, "closed")]
    assert [k.index for k in p.keyframes] == [0, 1] and p.keyframes[0].goal_position is None
    assert p.failed_keyframe == 1 and p.reason == "outside_workspace" and p.keyframes[1].ik_solutions == 0
    assert KeyframeOutcome.from_dict({"index": True}) is None
