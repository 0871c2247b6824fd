"""A study condition that learns several orientations per c-keyframe (issue 27): the protocol's
learn_method, the runner learning with it, the simulated teachers' model, the report's counts."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation as R

from analysis.orientations import orientation_counts, sentence, shown
from ckf.skill import CKeyframe, Skill
from study.protocol import parse_protocol
from study.runner import DemonstrationEnded, DemonstrationStarted, KeyframeRecorded, Next, Runner
from study.simulated_tasks import other_way

PROTOCOL = Path(__file__).resolve().parent.parent / "protocols" / "multi-orientation.toml"
DOWN = [0.0, 1.0, 0.0, 0.0]
TURNED = (R.from_euler("z", 90, degrees=True) * R.from_quat(DOWN, scalar_first=True)).as_quat(scalar_first=True).tolist()


def test_the_protocol_sets_learn_method_per_condition():
    p, issues = parse_protocol(PROTOCOL.read_text(), str(PROTOCOL))
    assert not issues
    assert {c.id: c.learn_method for c in p.conditions} == {"K": "paper", "KM": "multi_orientation"}


@pytest.mark.parametrize("replace, words", [
    ('learn_method = "multi_orientation"', 'learn_method = "clusters"'),
    ('mode = "kinesthetic"\nlearn_method = "multi_orientation"', 'mode = "gui"\nlearn_method = "multi_orientation"'),
])
def test_a_bad_learn_method_names_its_field_and_fix(replace, words):
    text = PROTOCOL.read_text().replace(replace, words)
    _, issues = parse_protocol(text, "p.toml")
    msg = "\n".join(map(str, issues))
    assert issues and "learn_method" in msg and "Fix:" in msg


class Clock:
    t = 100.0

    def __call__(self):
        return self.t


def _demonstrate(r, clock, quat, shift):
    r.handle(DemonstrationStarted())
    for pos, hand in (((0.35, -0.25, 0.08), "closed"), ((0.42, -0.02, 0.22), "closed"), ((0.5, 0.2, 0.105), "open")):
        clock.t += 10
        r.handle(KeyframeRecorded((np.array(pos) + shift).tolist(), quat, hand=hand, qpos=[0.0] * 6))
    r.handle(DemonstrationEnded())


def test_the_runner_learns_with_the_conditions_method(tmp_path):
    clock = Clock()
    r = Runner(str(PROTOCOL), "P01", tmp_path, clock=clock, preview="off", order=["KM", "K"])
    learned = {}
    for _ in range(2):
        r.handle(Next())  # (introduction or survey ->) practice
        while r.phase != "teaching":
            r.handle(Next())
        cid = r.step.condition
        for i, quat in enumerate((DOWN, TURNED, DOWN, TURNED)):
            _demonstrate(r, clock, quat, 0.01 * np.array([i % 2, i // 2, (i * 7) % 3]))
        learned[cid] = Skill.from_dict(r.view()["skill"])
        r.handle(Next())  # teaching -> survey (its questions may be left blank)
    assert learned["KM"].provenance.method == "multi_orientation"
    assert [k.n_orientations for k in learned["KM"].keyframes] == [2, 2, 2]
    assert learned["K"].provenance.method == "paper"
    assert [k.n_orientations for k in learned["K"].keyframes] == [1, 1, 1]
    r.close()


def test_the_simulated_teachers_other_ways():
    place = other_way("platter")
    assert sorted(place) == [0, 1, 2]
    for q, before in place.values():
        assert before is None and abs(abs(np.dot(q, TURNED)) - 1) < 1e-9
    (j, (q, before)), = other_way("pour").items()
    from ckf.tasks import get_task

    nks = get_task("pour").natural_keyframes
    # tipped by the same angle about the same axis, the other way
    tip = R.from_quat(nks[j].orientation, scalar_first=True) * R.from_quat(before, scalar_first=True).inv()
    back = R.from_quat(q, scalar_first=True) * R.from_quat(before, scalar_first=True).inv()
    assert np.allclose(back.as_rotvec(), -tip.as_rotvec())
    assert other_way("box") == {}


def test_the_report_counts_c_keyframes_with_several_orientations():
    one = CKeyframe(np.zeros(3), np.array([1.0, 0, 0, 0]), np.full(3, 0.05), np.array(DOWN))
    two = one.replace(orientations=(np.array(DOWN), np.array(TURNED)))
    table = pd.DataFrame({"condition": ["K", "KM", "KM", "KM"],
                          "skill": [Skill("a", "platter", (one, one)), Skill("b", "platter", (one, two)),
                                    Skill("c", "platter", (two, two)), None]})
    c = orientation_counts(table, ["K", "KM"])
    assert c["K"] == {"skills": 1, "keyframes": 2, "multi": 0, "skills_with_multi": 0, "max_orientations": 1}
    assert c["KM"] == {"skills": 2, "keyframes": 4, "multi": 3, "skills_with_multi": 2, "max_orientations": 2}
    assert shown(c, ["paper"]) and not shown({"K": c["K"]}, ["paper"]) and shown({"K": c["K"]}, ["multi_orientation"])
    text = sentence(c, {"K": "Kinesthetic", "KM": "Several"}, {"KM": "multi_orientation"})
    assert "Several, learned with 'multi_orientation': 3 of 4 c-keyframes (2 of 2 skills)" in text
