"""A c-keyframe's rotation matrices, computed once per keyframe object.

`CKeyframe.rotation_matrix` / `orientation_matrix` build a scipy Rotation at every access
(~40 us); the planner and the task check use them many times per keyframe, which cost ~14 % of
an evaluation. `matrices(kf)` computes both once (the same values, so results are unchanged)
and `sample(kf, n, rng)` is `kf.sample(n, rng)` with the cached box rotation.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from ckf.skill import CKeyframe

_CACHE: dict[int, tuple[Any, np.ndarray, np.ndarray]] = {}
_ORIENTATIONS: dict[int, tuple[Any, tuple[np.ndarray, ...]]] = {}


def matrices(kf: CKeyframe) -> tuple[np.ndarray, np.ndarray]:
    """(box rotation, tool orientation) matrices of a c-keyframe. Keyed by the object's id and
    checked through a weak reference (CKeyframe is unhashable)."""
    hit = _CACHE.get(id(kf))
    if hit is not None and hit[0]() is kf:
        return hit[1], hit[2]
    if len(_CACHE) > 4096:
        _CACHE.clear()
    rot, ori = kf.rotation_matrix, kf.orientation_matrix
    _CACHE[id(kf)] = (weakref.ref(kf), rot, ori)
    return rot, ori


def orientation_matrices(kf: CKeyframe) -> tuple[np.ndarray, ...]:
    """The tool orientation matrix of each of a c-keyframe's orientations (the first is
    matrices(kf)[1], the same object), cached alike."""
    if len(kf.orientations) == 1:
        return (matrices(kf)[1],)
    hit = _ORIENTATIONS.get(id(kf))
    if hit is not None and hit[0]() is kf:
        return hit[1]
    if len(_ORIENTATIONS) > 4096:
        _ORIENTATIONS.clear()
    from scipy.spatial.transform import Rotation

    out = (matrices(kf)[1],) + tuple(Rotation.from_quat(q, scalar_first=True).as_matrix() for q in kf.orientations[1:])
    _ORIENTATIONS[id(kf)] = (weakref.ref(kf), out)
    return out


def sample(kf: CKeyframe, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniformly inside the box: the same draws and values as kf.sample(n, rng)."""
    local = rng.uniform(-1.0, 1.0, size=(n, 3)) * kf.half_extents
    return kf.center + local @ matrices(kf)[0].T
