"""Learning several orientations per c-keyframe (issue 27): ckf.learn's "multi_orientation"."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation as R

from ckf.learn import LearningError, fit, geodesic_angles, learn_skill
from ckf.skill import Skill

DOWN = R.from_quat([0.0, 1.0, 0.0, 0.0], scalar_first=True)


def _q(rot):
    return rot.as_quat(scalar_first=True).tolist()


def grasp_demos(turns_deg, rng=0, jitter_deg=3.0):
    """One demonstration per entry: approach above the cup, grasp it (hand DOWN turned about the
    vertical by the entry), lift; positions and orientations jittered."""
    rng = np.random.default_rng(rng)
    demos = []
    for turn in turns_deg:
        grasp = R.from_euler("z", turn, degrees=True) * DOWN
        kfs = []
        for pos, rot, hand in (([0.45, 0.15, 0.2], DOWN, "open"), ([0.45, 0.15, 0.08], grasp, "closed"),
                               ([0.45, 0.15, 0.25], DOWN, "closed")):
            wobble = R.from_rotvec(rng.normal(size=3) * np.radians(jitter_deg) / np.sqrt(3))
            kfs.append({"position": (np.array(pos) + rng.normal(scale=0.01, size=3)).tolist(),
                        "orientation": _q(wobble * rot), "hand": hand})
        demos.append(kfs)
    return demos


def angle(a, b):
    return float(np.degrees(geodesic_angles(np.stack([a, b]))[0, 1]))


def test_grasps_90_degrees_apart_give_one_c_keyframe_with_both():
    s = learn_skill(grasp_demos([0, 0, 0, 90, 90, 90, 90]), method="multi_orientation", task="platter")
    assert [k.n_orientations for k in s.keyframes] == [1, 2, 1]
    grasp = s.keyframes[1]
    # the way shown most (four demonstrations at 90 degrees) first
    assert angle(grasp.orientations[0], _q(R.from_euler("z", 90, degrees=True) * DOWN)) < 5
    assert angle(grasp.orientations[1], _q(DOWN)) < 5
    assert s.version == 2 and Skill.from_json(s.to_json()) == s
    assert s.provenance.method == "multi_orientation"
    assert s.provenance.details["orientations"] == [1, 2, 1] and s.provenance.details["orientation_split_deg"] == 30
    # the paper's method averages them into one orientation 45 degrees from either
    paper = learn_skill(grasp_demos([0, 0, 0, 90, 90, 90, 90]), method="paper")
    assert paper.keyframes[1].n_orientations == 1
    assert 35 < angle(paper.keyframes[1].orientation, _q(DOWN)) < 55


def test_one_group_is_the_papers_skill_bit_for_bit():
    demos = grasp_demos([0, 5, -4, 8, 0, 3])
    a, b = learn_skill(demos, method="multi_orientation"), learn_skill(demos, method="paper")
    assert a.keyframes == b.keyframes and a.version == 1


def test_a_lone_odd_keyframe_or_a_close_group_is_not_a_way_of_its_own():
    assert learn_skill(grasp_demos([0, 0, 0, 0, 90]), method="multi_orientation").keyframes[1].n_orientations == 1
    close = grasp_demos([0, 0, 0, 25, 25, 25], jitter_deg=0.5)
    assert learn_skill(close, method="multi_orientation").keyframes[1].n_orientations == 1
    assert learn_skill(close, method="multi_orientation", orientation_split_deg=15).keyframes[1].n_orientations == 2


def test_three_ways_and_a_bad_threshold():
    s = learn_skill(grasp_demos([0, 0, 90, 90, 180, 180, 180]), method="multi_orientation")
    assert s.keyframes[1].n_orientations == 3
    with pytest.raises(LearningError, match="orientation_split_deg"):
        fit(grasp_demos([0, 90]), "multi_orientation", orientation_split_deg=float("nan"))


def test_the_sign_of_a_quaternion_does_not_matter():
    demos = grasp_demos([0, 0, 0, 90, 90, 90])
    flipped = [[dict(k, orientation=[-x for x in k["orientation"]]) if (i + j) % 2 else k for j, k in enumerate(d)]
               for i, d in enumerate(demos)]
    a, b = learn_skill(demos, method="multi_orientation"), learn_skill(flipped, method="multi_orientation")
    assert [k.n_orientations for k in a] == [k.n_orientations for k in b] == [1, 2, 1]
    for ka, kb in zip(a, b):
        assert all(angle(x, y) < 1e-4 for x, y in zip(ka.orientations, kb.orientations))  # degrees


def _random_rotation(rng):
    return R.from_quat(rng.normal(size=4), scalar_first=True)


def one_keyframe_demos(rng, groups, sizes, jitter_deg):
    """One keyframe per demonstration (one c-keyframe): sizes[g] keyframes around rotation groups[g],
    each turned from it by at most jitter_deg."""
    demos = []
    for g, n in zip(groups, sizes):
        for _ in range(n):
            axis = rng.normal(size=3)
            wobble = R.from_rotvec(axis / np.linalg.norm(axis) * np.radians(rng.uniform(0, jitter_deg)))
            demos.append([{"position": (np.array([0.4, 0.0, 0.2]) + rng.normal(scale=0.02, size=3)).tolist(),
                           "orientation": _q(g * wobble), "hand": "open"}])
    return demos


@given(st.integers(0, 2**32 - 1), st.floats(45, 175), st.integers(2, 5), st.integers(2, 5))
@settings(max_examples=40, deadline=None)
def test_two_groups_at_any_rotation_are_found_with_their_means(seed, apart_deg, n_a, n_b):
    rng = np.random.default_rng(seed)
    base = _random_rotation(rng)
    axis = rng.normal(size=3)
    other = R.from_rotvec(axis / np.linalg.norm(axis) * np.radians(apart_deg)) * base
    demos = one_keyframe_demos(rng, [base, other], [n_a, n_b], jitter_deg=2.0)
    (k,) = learn_skill(demos, method="multi_orientation").keyframes
    assert k.n_orientations == 2
    truth = [_q(base), _q(other)] if n_a >= n_b else [_q(other), _q(base)]
    if n_a == n_b:  # equal sizes: either may come first
        truth = sorted(truth, key=lambda t: angle(t, k.orientation))
    assert all(angle(o, t) <= 2.0 + 1e-6 for o, t in zip(k.orientations, truth))  # the mean of members within 2 deg
    assert all(abs(np.linalg.norm(o) - 1) < 1e-12 for o in k.orientations)


@given(st.integers(0, 2**32 - 1), st.integers(2, 8))
@settings(max_examples=30, deadline=None)
def test_one_group_at_any_rotation_stays_one(seed, n):
    rng = np.random.default_rng(seed)
    demos = one_keyframe_demos(rng, [_random_rotation(rng)], [n], jitter_deg=8.0)
    a = learn_skill(demos, method="multi_orientation")
    assert a.keyframes[0].n_orientations == 1 and a.keyframes == learn_skill(demos, method="paper").keyframes


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=25, deadline=None)
def test_turning_and_permuting_the_demonstrations_turns_the_skill_alike(seed):
    rng = np.random.default_rng(seed)
    demos = grasp_demos(rng.choice([0, 90, 150], size=int(rng.integers(4, 8))).tolist(), rng=seed)
    turn, shift = _random_rotation(rng), rng.normal(scale=0.1, size=3)
    moved = [[{"position": (turn.apply(k["position"]) + shift).tolist(),
               "orientation": _q(turn * R.from_quat(k["orientation"], scalar_first=True)), "hand": k["hand"]}
              for k in d] for d in demos]
    a = learn_skill(demos, method="multi_orientation")
    b = learn_skill(moved, method="multi_orientation")
    c = learn_skill(list(reversed(demos)), method="multi_orientation")
    assert c.keyframes == a.keyframes
    assert [k.n_orientations for k in a] == [k.n_orientations for k in b]
    for ka, kb in zip(a, b):
        for oa, ob in zip(ka.orientations, kb.orientations):
            assert angle(_q(turn * R.from_quat(oa, scalar_first=True)), ob) < 1e-4  # degrees
