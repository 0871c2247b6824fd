"""Learning c-keyframe skills from kinesthetic keyframe demonstrations.

`learn_skill(demonstrations, method="paper")` follows Kurenkov et al. (Sec. IV.A) point by
point; the other methods fix the cases where that method fails. The mapping from the paper's
sentences to the code is in the docstring of `fit` (which `learn_skill` calls).

When each method is better:
- ``"paper"``: k-means on positions. Right when every step of the skill happens at its own place.
  It merges keyframes from different moments that share a place: a skill that starts and ends
  at the same spot (pick up, move, put back) gets one box for both, and the order is lost.
- ``"temporal"``: k-means on position plus the keyframe's normalised index (0 at the first
  keyframe of its demonstration, 1 at the last), scaled to the spatial spread of the data. Keeps
  a place visited early and late as two c-keyframes, and separates consecutive keyframes that lie
  close together (grasp, then lift a few cm). Slightly worse when teachers show a very uneven
  number of keyframes per demonstration, since the index is then a weaker cue.
- ``"gmm"``: a Gaussian mixture (full covariances) on position plus index, as the paper names
  as the alternative; box axes from each component's covariance. Better than k-means when the
  clusters differ a lot in size or are elongated (a whole table edge next to a tight grasp),
  where k-means, which prefers round clusters of similar size, splits the long one.
- ``"multi_orientation"``: the paper's method, then a second clustering of each c-keyframe's
  orientations (the paper's Sec. VIII proposal; `_orientation_groups`): a c-keyframe keeps
  several orientations where its keyframes were shown in clearly different ways (a cup grasped
  from two sides 90 degrees apart; a pour tipped to either side), where averaging would give one
  no teacher showed. Where every cluster's orientations form one group it is the paper's method,
  bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation
from sklearn.cluster import KMeans
from sklearn.decomposition import PCA
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from ckf.skill import HAND_STATES, CKeyframe, Provenance, Skill, quat_from_matrix
from ckf.errors import CkfError

METHODS = ("paper", "temporal", "gmm", "multi_orientation")
#: the default of `fit(orientation_split_deg=...)`: orientation groups closer than this stay one
ORIENTATION_SPLIT_DEG = 30.0
#: keyframes each orientation group must have (one keyframe is one teacher's slip, not a way)
MIN_ORIENTATION_MEMBERS = 2


class LearningError(CkfError, ValueError):
    """Demonstrations that no skill can be learned from; the message says which and why."""


@dataclasses.dataclass(frozen=True)
class Keyframe:
    """One recorded end-effector pose: position (m), orientation (w-x-y-z) and hand state."""

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    hand: str = "open"

    def to_dict(self) -> dict[str, Any]:
        """{position, orientation, hand} with lists: the form /teach/kinesthetic records and learn_skill take."""
        return {"position": list(self.position), "orientation": list(self.orientation), "hand": self.hand}


@dataclasses.dataclass(frozen=True)
class Demonstration:
    """An ordered sequence of keyframes given in one pass through the skill."""

    keyframes: tuple[Keyframe, ...]

    def __len__(self) -> int:
        return len(self.keyframes)

    def to_dicts(self) -> list[dict[str, Any]]:
        """The keyframes as to_dict() dicts, in order."""
        return [k.to_dict() for k in self.keyframes]


DemonstrationLike = Demonstration | Sequence[Keyframe | Mapping[str, Any]]


@dataclasses.dataclass(frozen=True)
class _Pooled:
    """All keyframes of all demonstrations, in a canonical order (see `_pool`)."""

    positions: np.ndarray  # (n, 3)
    quats: np.ndarray  # (n, 4) w-x-y-z
    hands: np.ndarray  # (n,) str
    index: np.ndarray  # (n,) keyframe sequence number within its demonstration (0-based)
    phase: np.ndarray  # (n,) index normalised to [0, 1] within its demonstration
    source: np.ndarray  # (n, 2) (demonstration, keyframe) each pooled keyframe came from
    n_demos: int
    mean_count: float


def _keyframe(k: Keyframe | Mapping[str, Any], where: str) -> tuple[np.ndarray, np.ndarray, str]:
    if isinstance(k, Keyframe):
        pos, quat, hand = k.position, k.orientation, k.hand
    elif isinstance(k, Mapping):
        if "position" not in k:
            raise LearningError(f"{where}: field 'position' missing; give [x, y, z] in metres")
        pos, quat, hand = k["position"], k.get("orientation", (1.0, 0.0, 0.0, 0.0)), k.get("hand", "open")
    else:
        raise LearningError(f"{where}: expected a Keyframe or a dict with 'position', "
                            f"'orientation', 'hand'; got {type(k).__name__}")
    try:
        p = np.asarray(pos, dtype=float)
        q = np.asarray(quat, dtype=float)
    except (TypeError, ValueError):
        raise LearningError(f"{where}: position/orientation must be numbers") from None
    if p.shape != (3,):
        raise LearningError(f"{where}: field 'position' must be 3 numbers, got {np.shape(pos)}")
    if q.shape != (4,):
        raise LearningError(f"{where}: field 'orientation' must be 4 numbers (w, x, y, z), got {np.shape(quat)}")
    for name, arr in (("position", p), ("orientation", q)):
        if not np.all(np.isfinite(arr)):
            raise LearningError(f"{where}: field '{name}' contains NaN or infinity; "
                                "drop or re-record this keyframe")
    norm = np.linalg.norm(q)
    if abs(norm - 1.0) > 0.05:
        raise LearningError(f"{where}: field 'orientation' has length {norm:.3g}; give a unit quaternion (w, x, y, z)")
    if hand not in HAND_STATES:
        raise LearningError(f"{where}: field 'hand' is {hand!r}; write \"open\" or \"closed\"")
    return p, q / norm, str(hand)


def as_demonstration(demo: DemonstrationLike, where: str = "demonstration") -> Demonstration:
    """Accept the project's Demonstration or a list of Keyframes / plain dicts."""
    items = demo.keyframes if isinstance(demo, Demonstration) else demo
    if isinstance(items, (str, bytes, Mapping)) or not isinstance(items, Iterable):
        raise LearningError(f"{where}: expected a sequence of keyframes, got {type(demo).__name__}")
    kfs = []
    for j, k in enumerate(items):
        p, q, h = _keyframe(k, f"{where}, keyframe {j}")
        kfs.append(Keyframe(tuple(p.tolist()), tuple(q.tolist()), h))
    return Demonstration(tuple(kfs))


def _pool(demos: Sequence[Demonstration]) -> _Pooled:
    """Pool every keyframe, then sort them into an order that does not depend on the order of
    the demonstrations nor on where the data lie in the world: by sequence number, then by
    distance from the centroid of all keyframes (rigid-motion invariant), then by the rest.
    k-means' initialisation depends on sample order, so this makes the learned skill invariant
    to permuting the demonstrations and equivariant to moving them rigidly."""
    pos, quat, hand, idx, phase, source = [], [], [], [], [], []
    for i, d in enumerate(demos):
        n = len(d)
        for j, k in enumerate(d.keyframes):
            source.append((i, j))
            pos.append(k.position)
            quat.append(k.orientation)
            hand.append(k.hand)
            idx.append(j)
            phase.append(j / (n - 1) if n > 1 else 0.0)
    P = np.asarray(pos, dtype=float)
    Q = np.asarray(quat, dtype=float)
    dist = np.round(np.linalg.norm(P - P.mean(axis=0), axis=1), 9)
    order = np.lexsort((np.asarray(hand) == "closed", dist, np.asarray(idx)))
    return _Pooled(P[order], Q[order], np.asarray(hand)[order], np.asarray(idx)[order],
                   np.asarray(phase)[order], np.asarray(source)[order], len(demos), len(P) / len(demos))


def paper_k(mean_count: float) -> int:
    """'k being set to the rounded average of the number of keyframes': half rounds up."""
    return max(1, int(math.floor(mean_count + 0.5)))


def _distinct_count(features: np.ndarray) -> int:
    return len(np.unique(np.round(features, 9), axis=0))


def _cluster(pooled: _Pooled, method: str, k: int, seed: int, n_init: int, time_weight: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Labels per pooled keyframe, and (for GMM) the component covariances of positions."""
    features = pooled.positions
    if method in ("temporal", "gmm"):
        spread = float(np.sqrt(((features - features.mean(axis=0)) ** 2).sum(axis=1).mean()))
        scale = time_weight * max(spread, 1e-3)
        features = np.column_stack([features, pooled.phase * scale])
    with threadpool_limits(1):  # a few dozen points: a thread pool only costs time (10x on 2 busy cores)
        return _fit_labels(features, method, k, seed, n_init)


def _fit_labels(features: np.ndarray, method: str, k: int, seed: int, n_init: int) -> tuple[np.ndarray, np.ndarray | None]:
    if method == "gmm":
        gmm = GaussianMixture(n_components=k, covariance_type="full", n_init=n_init, random_state=seed,
                              reg_covar=1e-6)
        labels = gmm.fit(features).predict(features)
        return labels, gmm.covariances_[:, :3, :3]
    km = KMeans(n_clusters=k, n_init=n_init, random_state=seed)
    return km.fit_predict(features), None


def _box_axes(members: np.ndarray, covariance: np.ndarray | None, reference: np.ndarray) -> np.ndarray:
    """Right-handed box axes (columns): PCA of the members.

    Where the members do not fix every axis (one member; two, which fix only a line), the free
    axes are taken from `reference`, the cluster's mean hand frame: a choice that moves with the
    data, so the learned box turns with the demonstrations, and that aligns the box with the hand.
    """
    n = len(members)
    if covariance is not None:
        w, v = np.linalg.eigh(covariance)
        axes = v[:, np.argsort(w)[::-1]]
    elif n >= 3:
        axes = PCA(n_components=3).fit(members).components_.T
    elif n == 2 and np.linalg.norm(members[1] - members[0]) > 1e-9:
        axes = _complete_basis(PCA(n_components=1).fit(members).components_.T, reference)
    else:
        axes = reference.copy()
    u, _, vt = np.linalg.svd(axes)  # re-orthonormalise against round-off
    axes = u @ vt
    if np.linalg.det(axes) < 0:
        axes[:, 2] = -axes[:, 2]
    return axes


def _complete_basis(cols: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Extend orthonormal columns to a basis with the reference frame's axes, most orthogonal first."""
    basis = [c / np.linalg.norm(c) for c in cols.T]
    candidates = sorted(reference.T, key=lambda e: max(abs(np.dot(e, b)) for b in basis))
    for e in candidates:
        if len(basis) == 3:
            break
        v = e - sum(np.dot(e, b) * b for b in basis)
        if np.linalg.norm(v) > 1e-6:
            basis.append(v / np.linalg.norm(v))
    return np.column_stack(basis)


def _majority_hand(hands: np.ndarray, members: np.ndarray, center: np.ndarray) -> str:
    closed = int(np.sum(hands == "closed"))
    opened = len(hands) - closed
    if closed != opened:
        return "closed" if closed > opened else "open"
    return str(hands[np.argmin(np.linalg.norm(members - center, axis=1))])  # tie: nearest member


def geodesic_angles(quats: np.ndarray) -> np.ndarray:
    """Pairwise angles (rad) between w-x-y-z orientations on the rotation group: 2 acos |q1 . q2|,
    so q and -q (the same pose) are 0 apart."""
    q = np.asarray(quats, float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return 2.0 * np.arccos(np.clip(np.abs(q @ q.T), 0.0, 1.0))


def _mean_quat(quats: np.ndarray) -> np.ndarray:
    """scipy's sign-aware mean orientation, w >= 0."""
    q = Rotation.from_quat(quats, scalar_first=True).mean().as_quat(scalar_first=True)
    return q if q[0] >= 0 else -q


def _two_medoids(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The exact 2-medoid split of members with pairwise distances d: the pair of members (a, b)
    that minimises the summed distance of every member to the nearer of them; members go to the
    nearer medoid (a tie to a). Exhaustive (a c-keyframe has tens of members, not thousands), so
    the result depends on no initialisation; the first best pair in member order wins a tie."""
    n = len(d)
    best, pair = np.inf, (0, 1)
    for a in range(n - 1):
        cost = np.minimum(d[:, a:a + 1], d[:, a + 1:]).sum(axis=0)
        b = int(np.argmin(cost))
        if cost[b] < best - 1e-12:
            best, pair = float(cost[b]), (a, a + 1 + b)
    a, b = pair
    to_b = d[:, b] < d[:, a]
    return np.nonzero(~to_b)[0], np.nonzero(to_b)[0]


def _orientation_groups(quats: np.ndarray, split_rad: float, min_members: int = MIN_ORIENTATION_MEMBERS) -> list[np.ndarray]:
    """The members of one c-keyframe grouped by orientation (index arrays into `quats`).

    Divisive: a group is split in two by `_two_medoids` on the geodesic angle, and the split is
    kept only if both halves have at least `min_members` keyframes and their mean orientations are
    more than `split_rad` apart; each half is then split alike. Groups whose means end up within
    `split_rad` of each other are merged again (closest pair first). Ordered by size, largest
    first (then by their first member in the pooled order), so the first orientation is the way
    shown most. Every step reads angles between orientations only, so turning all demonstrations
    by one rotation turns the groups' means with them and leaves the groups as they are."""
    def split(idx: np.ndarray) -> list[np.ndarray]:
        if len(idx) < 2 * min_members:
            return [idx]
        a, b = _two_medoids(geodesic_angles(quats[idx]))
        if len(a) < min_members or len(b) < min_members:
            return [idx]
        qa, qb = _mean_quat(quats[idx[a]]), _mean_quat(quats[idx[b]])
        if geodesic_angles(np.stack([qa, qb]))[0, 1] <= split_rad:
            return [idx]
        return split(idx[a]) + split(idx[b])

    groups = split(np.arange(len(quats)))
    while len(groups) > 1:
        means = np.stack([_mean_quat(quats[g]) for g in groups])
        d = geodesic_angles(means) + np.diag(np.full(len(groups), np.inf))
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[i, j] > split_rad:
            break
        i, j = min(i, j), max(i, j)
        groups[i] = np.sort(np.concatenate([groups[i], groups[j]]))
        del groups[j]
    return sorted(groups, key=lambda g: (-len(g), int(g.min())))


@dataclasses.dataclass(frozen=True)
class LearnResult:
    """The learned skill and, for each demonstration, the c-keyframe each keyframe went to."""

    skill: Skill
    assignment: tuple[tuple[int, ...], ...]  # assignment[i][j]: c-keyframe of demo i, keyframe j


def learn_skill(demonstrations: Sequence[DemonstrationLike], method: str = "paper", **options: Any) -> Skill:
    """Learn a c-keyframe skill from keyframe demonstrations; see `fit` for the method."""
    return fit(demonstrations, method, **options).skill


def fit(
    demonstrations: Sequence[DemonstrationLike],
    method: str = "paper",
    *,
    name: str = "skill",
    task: str = "",
    k: int | None = None,
    margin: float = 0.01,
    min_half_extent: float = 0.02,
    seed: int = 0,
    n_init: int = 10,
    time_weight: float = 1.0,
    orientation_split_deg: float = ORIENTATION_SPLIT_DEG,
) -> LearnResult:
    """Learn a c-keyframe skill from keyframe demonstrations, keeping which keyframe went where.

    The paper's method (Sec. IV.A), sentence by sentence:

    - "the keyframes from all the demonstrations are first clustered" -> every keyframe of every
      demonstration is pooled (`_pool`) and clustered on its position (`_cluster`).
    - "We used k-means clustering with k being set to the rounded average of the number of
      keyframes from all the demonstrations" -> `paper_k`: k = round(mean keyframes per
      demonstration), half rounding up; scikit-learn `KMeans(n_init, random_state=seed)`.
    - "The means define the center of each box constraint" -> centre = mean member position.
    - "followed by Principal Component Analysis to find the covariances of each constraint ...
      the eigenvectors of the covariance matrix define their orientation" -> scikit-learn `PCA`
      per cluster; its components are the box axes, made right-handed (`_box_axes`).
    - "The scale of the box along each axis is set to be large enough to reach the farthest
      keyframe along that axis" -> half-extent on each axis = the largest |projection| of a member
      onto it, plus `margin`, and at least `min_half_extent` so a one-member or flat cluster
      still gives a box a planner can sample (the paper does not say; with one member its box
      would have no volume).
    - "An end effector orientation is found for each cluster by averaging the orientation of all
      the keyframes in it" -> scipy `Rotation.mean` (sign-aware: q and -q are the same pose).
    - hand state (the paper keeps one per c-keyframe without saying how) -> majority of the
      members; a tie goes to the member nearest the centre.
    - "the order of the c-keyframes is set based on the average keyframe sequence number of the
      keyframes within each cluster" -> c-keyframes sorted by the mean 0-based index of their
      members within their demonstrations.

    The "multi_orientation" method: the paper's method above, then its Sec. VIII proposal,
    sentence by sentence:

    - "each c-keyframe must have a single orientation, which is not appropriate for many skills"
      -> a c-keyframe may hold several orientations (`CKeyframe.orientations`); the hand satisfies
      it anywhere in its box at any one of them (`ckf.planning` tries each).
    - "each c-keyframe could be extended to have more than one oriented position constraint" ->
      one box per c-keyframe (the paper's, from all its members' positions, as above) with one
      orientation per group below: the box, its axes, its hand and its place in the order are
      the paper's; only the orientation becomes several.
    - "This could be learned by performing an additional clustering step for the keyframes
      belonging to each c-keyframe" -> per c-keyframe, its members' orientations are clustered
      on the rotation group (`_orientation_groups`): the distance is the geodesic angle
      2 acos |q1 . q2| (so q and -q, one pose, are 0 apart), the clustering an exact 2-medoid
      split repeated on each half (the paper names no algorithm; medoids need no mean of a
      distance, and exhaustive search depends on no initialisation).
    - (not in the paper) a split is kept only where the two groups' mean orientations are more
      than `orientation_split_deg` (default 30) apart and each has at least two keyframes, so a
      teacher's wobble or one odd keyframe does not become a way of holding the hand.
    - each orientation is the mean of its group (`Rotation.mean`, as the paper's one orientation
      is the mean of the whole cluster); the most shown comes first and is `orientation`.
    - a cluster whose orientations form one group gets the paper's orientation, bit for bit.

    Other methods ("temporal", "gmm") are described in the module docstring. Edge cases:
    no demonstrations, or only empty ones, raise `LearningError`; one demonstration gives one
    c-keyframe per keyframe (with minimum-size boxes); demonstrations of different lengths are
    fine (k uses the mean); when there are fewer distinct keyframes than k, k is reduced to
    that number and the provenance says so; duplicate keyframes count as members like any
    other; NaN or infinity raise `LearningError` naming the demonstration and keyframe.
    """
    if method not in METHODS:
        raise LearningError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    if margin < 0 or min_half_extent <= 0:
        raise LearningError("margin must be >= 0 and min_half_extent > 0 (metres)")
    if not (isinstance(orientation_split_deg, (int, float)) and math.isfinite(orientation_split_deg)
            and 0 <= orientation_split_deg <= 180):
        raise LearningError(f"orientation_split_deg must be an angle in [0, 180] degrees, got {orientation_split_deg!r}")
    if isinstance(demonstrations, (Demonstration, Mapping)) or not isinstance(demonstrations, Sequence):
        raise LearningError("demonstrations must be a list of demonstrations (each a list of keyframes)")
    all_demos = [as_demonstration(d, f"demonstration {i}") for i, d in enumerate(demonstrations)]
    kept = [i for i, d in enumerate(all_demos) if len(d)]
    demos = [all_demos[i] for i in kept]
    if not demos:
        raise LearningError("no keyframes to learn from: give at least one demonstration with a keyframe")
    pooled = _pool(demos)
    requested_k = k if k is not None else paper_k(pooled.mean_count)
    if requested_k < 1:
        raise LearningError(f"k must be at least 1, got {requested_k}")
    on_position = method in ("paper", "multi_orientation")
    features = pooled.positions if on_position else np.column_stack([pooled.positions, pooled.phase])
    distinct = _distinct_count(features)
    k_used = min(requested_k, distinct)
    labels, covariances = _cluster(pooled, method, k_used, seed, n_init, time_weight)

    clusters = []
    for c in np.unique(labels):
        mask = labels == c
        members = pooled.positions[mask]
        center = members.mean(axis=0)
        mean_rot = Rotation.from_quat(pooled.quats[mask], scalar_first=True).mean()
        axes = _box_axes(members, None if covariances is None else covariances[c], mean_rot.as_matrix())
        local = np.abs((members - center) @ axes)
        half = np.maximum(local.max(axis=0) + margin, min_half_extent)
        orientation = mean_rot.as_quat(scalar_first=True)
        orientation = orientation if orientation[0] >= 0 else -orientation
        orientations: tuple = ()
        if method == "multi_orientation":
            groups = _orientation_groups(pooled.quats[mask], math.radians(orientation_split_deg))
            if len(groups) > 1:
                orientations = tuple(_mean_quat(pooled.quats[mask][g]) for g in groups)
                orientation = orientations[0]
        hand = _majority_hand(pooled.hands[mask], members, center)
        kf = CKeyframe(center, quat_from_matrix(axes), half, orientation, hand, orientations)
        clusters.append((float(pooled.index[mask].mean()), float(np.linalg.norm(center)), kf,
                         int(mask.sum()), int(c)))
    clusters.sort(key=lambda t: (t[0], t[1]))
    rank = {label: r for r, (*_, label) in enumerate(clusters)}
    assignment = [[-1] * len(d) for d in all_demos]
    for (i, j), label in zip(pooled.source, labels):
        assignment[kept[i]][j] = rank[int(label)]

    details = {
        "demonstrations": len(demos),
        "keyframes": int(len(pooled.positions)),
        "k_requested": int(requested_k),
        "k": int(k_used),
        "members": [m for *_, m, _ in clusters],
        "margin": margin,
        "min_half_extent": min_half_extent,
        "seed": seed,
    }
    if method in ("temporal", "gmm"):
        details["time_weight"] = time_weight
    if method == "multi_orientation":
        details["orientation_split_deg"] = float(orientation_split_deg)
        details["orientations"] = [kf.n_orientations for _, _, kf, _, _ in clusters]
    if k_used < requested_k:
        details["note"] = f"only {distinct} distinct keyframes: k reduced from {requested_k} to {k_used}"
    prov = Provenance(kind="learned", source=f"kinesthetic: {len(demos)} demonstrations, "
                      f"{len(pooled.positions)} keyframes", created=Provenance.now(), method=method,
                      details=details)
    skill = Skill(name, task, tuple(kf for _, _, kf, _, _ in clusters), prov)
    return LearnResult(skill, tuple(tuple(a) for a in assignment))
