"""The small pieces of 3-D arithmetic the teaching page needs (pure functions, tested alone).

Quaternions are w-x-y-z (MuJoCo's and viser's order). Roll, pitch and yaw are about the WORLD
x, y and z axes, applied in that order (R = Rz(yaw) Ry(pitch) Rx(roll)), in degrees.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def _rot(wxyz) -> Rotation:
    w, x, y, z = (float(v) for v in wxyz)
    return Rotation.from_quat([x, y, z, w])


def _wxyz(r: Rotation) -> tuple[float, float, float, float]:
    x, y, z, w = r.as_quat()
    q = np.array([w, x, y, z])
    if q[0] < 0:
        q = -q
    return tuple(float(v) for v in q)


def matrix(wxyz) -> np.ndarray:
    """The 3x3 rotation matrix of a w-x-y-z quaternion."""
    return _rot(wxyz).as_matrix()


def mul(a, b) -> tuple[float, float, float, float]:
    """a * b (apply b, then a)."""
    return _wxyz(_rot(a) * _rot(b))


def inverse(a) -> tuple[float, float, float, float]:
    """The inverse rotation, as a w-x-y-z quaternion with w >= 0."""
    return _wxyz(_rot(a).inv())


def rpy_deg(wxyz) -> tuple[float, float, float]:
    """Roll, pitch, yaw (world axes, degrees) of an orientation."""
    r, p, y = _rot(wxyz).as_euler("xyz", degrees=True)
    return float(r), float(p), float(y)


def from_rpy_deg(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """The w-x-y-z quaternion (w >= 0) of roll, pitch, yaw in degrees about the world axes (module docstring)."""
    return _wxyz(Rotation.from_euler("xyz", [roll, pitch, yaw], degrees=True))


def angle_between(a, b) -> float:
    """Angle (radians) of the rotation from a to b."""
    return float((_rot(a).inv() * _rot(b)).magnitude())


def face_centres(center, rotation, half_extents) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
    """The six faces of a box: (axis 0..2, sign +-1, world centre of the face, world normal)."""
    c = np.asarray(center, float)
    m = matrix(rotation)
    out = []
    for axis in range(3):
        for sign in (1, -1):
            n = sign * m[:, axis]
            out.append((axis, sign, c + n * float(half_extents[axis]), n))
    return out


def drag_face(center, rotation, half_extents, axis: int, sign: int, face_pos, min_half: float = 0.005):
    """A box after its face (axis, sign) was dragged to `face_pos`; the opposite face stays.

    Returns (new centre, new half-extents). The face cannot cross to less than 2*min_half from
    the opposite face.
    """
    c = np.asarray(center, float)
    h = np.array(half_extents, float)
    n = sign * matrix(rotation)[:, axis]
    opposite = c - n * h[axis]
    extent = max(float(np.dot(np.asarray(face_pos, float) - opposite, n)), 2 * min_half)
    h[axis] = extent / 2
    return opposite + n * h[axis], h


def cluster_mesh(vertices, faces, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """A lower-detail copy of a triangle mesh by vertex clustering (Rossignac-Borrel).

    Vertices are binned on a grid of `cell` metres; each occupied cell becomes one vertex at the
    mean of its members; triangles whose corners fall in fewer than three cells vanish, and
    duplicates are dropped. Detail finer than `cell` goes, the silhouette stays within `cell` of
    the original (the drawn arm only: planning and FK keep the model's own meshes).
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    if cell <= 0 or len(f) == 0:
        return v.copy(), f.copy()
    keys = np.floor((v - v.min(axis=0)) / cell).astype(np.int64)
    _, label, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    label = label.reshape(-1)
    nv = len(counts)
    out_v = np.zeros((nv, 3))
    np.add.at(out_v, label, v)
    out_v /= counts[:, None]
    g = label[f]
    keep = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 0] != g[:, 2])
    g = g[keep]
    _, first = np.unique(np.sort(g, axis=1), axis=0, return_index=True)
    g = g[np.sort(first)]
    used = np.unique(g)
    remap = np.full(nv, -1, np.int64)
    remap[used] = np.arange(len(used))
    return out_v[used].astype(np.float32), remap[g].astype(np.int32)
