"""Learning c-keyframes from demonstrations: the paper's method point by point, its variants,
edge cases, and the invariances any sensible learner must have (property-based)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ckf.learn import Demonstration, Keyframe, LearningError, fit, learn_skill, paper_k
from ckf.skill import angle_between

DOWN = Rotation.from_euler("x", 180, degrees=True)


def make_demos(bases, hands, n_demos, noise=0.01, seed=0, drop=None):
    rng = np.random.default_rng(seed)
    demos = []
    for d in range(n_demos):
        demo = []
        for j, (b, h) in enumerate(zip(bases, hands)):
            if drop is not None and (d, j) in drop:
                continue
            tilt = Rotation.from_rotvec(rng.normal(0, 0.05, 3))
            demo.append({"position": (np.asarray(b) + rng.normal(0, noise, 3)).tolist(),
                         "orientation": (tilt * DOWN).as_quat(scalar_first=True).tolist(), "hand": h})
        demos.append(demo)
    return demos


BASES = [[0.4, 0.25, 0.25], [0.4, 0.25, 0.06], [0.45, 0.0, 0.3], [0.5, -0.25, 0.2], [0.5, -0.25, 0.07]]
HANDS = ["open", "closed", "closed", "closed", "open"]


def same_box(a, b, tol=1e-6):
    ca, cb = a.corners(), b.corners()
    da = np.linalg.norm(ca[:, None] - cb[None], axis=2)
    return (np.allclose(a.center, b.center, atol=tol) and da.min(axis=1).max() < tol
            and da.min(axis=0).max() < tol and angle_between(a.orientation, b.orientation) < 1e-5
            and a.hand == b.hand)


def test_paper_method_point_by_point():
    demos = make_demos(BASES, HANDS, n_demos=4, seed=1)
    res = fit(demos, "paper", margin=0.0, min_half_extent=1e-4)
    skill = res.skill
    assert len(skill) == 5  # k = round(mean count) = 5
    for c, kf in enumerate(skill.keyframes):
        members = np.array([demos[i][j]["position"] for i, row in enumerate(res.assignment)
                            for j, a in enumerate(row) if a == c])
        # centre = mean of the members
        assert np.allclose(kf.center, members.mean(axis=0))
        # box axes = principal components (up to sign); half-extent reaches the farthest member
        comps = np.linalg.eigh(np.cov(members.T))[1]
        R = kf.rotation_matrix
        assert np.allclose(np.abs(np.abs(R.T @ comps).max(axis=1)), 1.0, atol=1e-6)
        local = np.abs((members - kf.center) @ R)
        assert np.allclose(local.max(axis=0), kf.half_extents)
        assert np.linalg.det(R) > 0
    # ordered by the mean keyframe index: the learned order is the demonstrated order
    assert [kf.hand for kf in skill.keyframes] == HANDS
    assert np.allclose([kf.center for kf in skill.keyframes], BASES, atol=0.02)
    # orientation = the average (close to 'down'); provenance names the method and k
    assert all(angle_between(kf.orientation, DOWN.as_quat(scalar_first=True)) < 0.1 for kf in skill)
    assert skill.provenance.kind == "learned" and skill.provenance.method == "paper"
    assert skill.provenance.details["k"] == 5


@pytest.mark.parametrize("mean, k", [(4.5, 5), (4.49, 4), (2.5, 3), (0.6, 1), (0.2, 1)])
def test_k_is_rounded_mean_half_up(mean, k):
    assert paper_k(mean) == k


def test_k_uses_mean_over_demonstrations_of_different_lengths():
    demos = make_demos(BASES, HANDS, n_demos=3, drop={(0, 2), (1, 2), (1, 4)})  # 4, 3, 5 keyframes
    assert len(learn_skill(demos)) == 4


def test_members_inside_boxes_with_margin_and_minimum():
    demos = make_demos(BASES, HANDS, n_demos=3, seed=4)
    res = fit(demos, margin=0.02, min_half_extent=0.03)
    for i, row in enumerate(res.assignment):
        for j, c in enumerate(row):
            assert res.skill.keyframes[c].contains(demos[i][j]["position"])
    assert all((kf.half_extents >= 0.03).all() for kf in res.skill)


def test_one_demonstration_gives_one_minimum_box_per_keyframe():
    demos = make_demos(BASES, HANDS, n_demos=1)
    s = learn_skill(demos, min_half_extent=0.025, margin=0.0)
    assert len(s) == 5
    assert all(np.allclose(kf.half_extents, 0.025) for kf in s)
    assert [kf.hand for kf in s] == HANDS


def test_fewer_distinct_points_than_k_reduces_k_and_says_so():
    same = {"position": [0.4, 0.0, 0.2], "orientation": [0, 1, 0, 0], "hand": "open"}
    other = {"position": [0.5, 0.1, 0.2], "orientation": [0, 1, 0, 0], "hand": "closed"}
    s = learn_skill([[same, same, other], [same, other, other]])
    assert len(s) == 2
    assert "k reduced from 3 to 2" in s.provenance.details["note"]


def test_duplicate_keyframes_are_members_like_any_other():
    demos = make_demos(BASES, HANDS, n_demos=2)
    s1 = learn_skill(demos + [demos[0]])
    assert len(s1) == 5


def test_accepts_project_types_and_dicts_alike():
    demos = make_demos(BASES, HANDS, n_demos=3, seed=2)
    typed = [Demonstration(tuple(Keyframe(tuple(k["position"]), tuple(k["orientation"]), k["hand"]) for k in d))
             for d in demos]
    a, b = learn_skill(demos), learn_skill(typed)
    assert all(same_box(x, y) for x, y in zip(a, b))


@pytest.mark.parametrize("demos, words", [
    ([], "no keyframes"),
    ([[], []], "no keyframes"),
    ([[{"position": [0, float("nan"), 0]}]], "demonstration 0, keyframe 0: field 'position' contains NaN"),
    ([[{"position": [0, 0, 0]}], [{"position": [0, 0, 0], "hand": "ajar"}]], "demonstration 1, keyframe 0: field 'hand'"),
    ([[{"position": [0, 0]}]], "must be 3 numbers"),
    ([[{"orientation": [1, 0, 0, 0]}]], "field 'position' missing"),
    ([[{"position": [0, 0, 0], "orientation": [5, 0, 0, 0]}]], "unit quaternion"),
    ({"position": [0, 0, 0]}, "list of demonstrations"),
])
def test_bad_demonstrations_raise_clear_errors(demos, words):
    with pytest.raises(LearningError, match=words.replace("(", r"\(")):
        learn_skill(demos)


def test_unknown_method():
    with pytest.raises(LearningError, match="unknown method"):
        learn_skill(make_demos(BASES, HANDS, 2), method="magic")


def test_temporal_variant_keeps_a_revisited_place_apart():
    """Start and end at the same spot: the paper's k-means merges them; 'temporal' does not."""
    bases = [[0.4, 0.0, 0.3], [0.4, 0.3, 0.1], [0.4, 0.3, 0.3], [0.4, 0.0, 0.3]]
    hands = ["open", "closed", "closed", "open"]
    demos = make_demos(bases, hands, n_demos=5, noise=0.005, seed=3)
    paper = learn_skill(demos, "paper")
    temporal = learn_skill(demos, "temporal")
    gmm = learn_skill(demos, "gmm")
    home = np.array(bases[0])
    near_home = lambda s: sum(np.linalg.norm(kf.center - home) < 0.03 for kf in s)
    assert near_home(temporal) == 2 and near_home(gmm) == 2
    assert near_home(paper) <= 1 or len(paper) < 4 or [k.hand for k in paper] != hands
    assert [k.hand for k in temporal] == hands
    assert np.allclose(temporal.keyframes[0].center, temporal.keyframes[-1].center, atol=0.02)


# ---- properties -----------------------------------------------------------------------------

@st.composite
def demo_sets(draw):
    n_kf = draw(st.integers(2, 5))
    rng = np.random.default_rng(draw(st.integers(0, 10_000)))
    bases = [rng.uniform(-0.5, 0.5, 3)]
    while len(bases) < n_kf:  # well separated, so the clustering optimum is unique
        b = rng.uniform(-0.5, 0.5, 3)
        if min(np.linalg.norm(b - x) for x in bases) > 0.25:
            bases.append(b)
    hands = [draw(st.sampled_from(["open", "closed"])) for _ in bases]
    return make_demos(bases, hands, n_demos=draw(st.integers(2, 5)), noise=0.02,
                      seed=draw(st.integers(0, 1000)))


SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@given(demo_sets(), st.sampled_from(["paper", "temporal", "gmm"]))
@SETTINGS
def test_every_member_keyframe_lies_in_its_box(demos, method):
    res = fit(demos, method)
    for i, row in enumerate(res.assignment):
        for j, c in enumerate(row):
            assert res.skill.keyframes[c].contains(demos[i][j]["position"], tol=1e-7)


@given(demo_sets(), st.randoms(use_true_random=False), st.sampled_from(["paper", "temporal"]))
@SETTINGS
def test_permuting_demonstrations_does_not_change_the_skill(demos, rnd, method):
    shuffled = list(demos)
    rnd.shuffle(shuffled)
    a, b = learn_skill(demos, method), learn_skill(shuffled, method)
    assert len(a) == len(b) and all(same_box(x, y) for x, y in zip(a, b))


@given(demo_sets(), st.tuples(*[st.floats(-3.0, 3.0)] * 3), st.tuples(*[st.floats(-0.5, 0.5)] * 3),
       st.sampled_from(["paper", "temporal"]))
@SETTINGS
def test_rigid_motion_of_demonstrations_moves_the_skill_alike(demos, rotvec, shift, method):
    R = Rotation.from_rotvec(rotvec)
    t = np.array(shift)
    moved = [[{"position": (R.apply(k["position"]) + t).tolist(),
               "orientation": (R * Rotation.from_quat(k["orientation"], scalar_first=True)).as_quat(scalar_first=True).tolist(),
               "hand": k["hand"]} for k in d] for d in demos]
    a, b = learn_skill(demos, method), learn_skill(moved, method)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        expected = x.replace(center=R.apply(x.center) + t,
                             rotation=(R * Rotation.from_quat(x.rotation, scalar_first=True)).as_quat(scalar_first=True),
                             orientation=(R * Rotation.from_quat(x.orientation, scalar_first=True)).as_quat(scalar_first=True))
        assert same_box(expected, y, tol=1e-6)
