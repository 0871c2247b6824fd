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
    return _rot(wxyz).as_matrix()


def mul(a, b) -> tuple[float, float, float, float]:
    """a * b (apply b, then a)."""
    return _wxyz(_rot(a) * _rot(b))


def inverse(a) -> tuple[float, float, float, float]:
    return _wxyz(_rot(a).inv())


def rpy_deg(wxyz) -> tuple[float, float, float]:
    """Roll, pitch, yaw (world axes, degrees) of an orientation."""
    r, p, y = _rot(wxyz).as_euler("xyz", degrees=True)
    return float(r), float(p), float(y)


def from_rpy_deg(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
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
