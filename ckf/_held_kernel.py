"""numba kernel of ckf.held: one compiled walk along a held-cup motion check.

Kept apart from ckf.held so that importing that module does not import numba. `walk` visits the
points HeldCheck.motion_free visits (the same stepping rule) and, at each, places the cup by the
arm's forward kinematics (ckf._chain_kernel's, MuJoCo's composition). Where the checked cup's
oriented bounding box is provably farther than `reach` + `allowance` from every fixed geom, the
point's clearance is `reach` (MuJoCo would find no contact within its margin) and the walk goes
on; at the first point it cannot prove it stops and leaves the cup's pose for MuJoCo's check.

The proof: every fixed geom is bounded by a box (MuJoCo's geom_aabb in the geom's frame) or is a
plane; a separating axis's gap between two boxes (15 axes) and a box's height above a plane are
lower bounds of the Euclidean distance (projections onto a unit axis are 1-Lipschitz).

Packed arguments (few arguments: numba's dispatch costs ~0.3 us per argument):
- chain (n, 14): body_pos (3), body_quat (4), hinge axis (3), hinge anchor (3), arm joint index
  or -1 (1), as ckf.chain_ik.Chain;
- consts (35,): qpos0 (6), site_pos (3), site_quat (4), the cup in the tool frame: offset (3),
  quaternion (4), rotation (9, row-major); the checked box's centre in the cup frame (3) and its
  half sizes (3);
- boxes (k, 15): centre (3), rotation (9, row-major: axes as columns), half sizes (3);
- planes (p, 6): a point (3), the unit normal (3).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ckf._chain_kernel import _child_frame, _hinge_turn, _mulquat, _quat2mat

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: walk()'s answers
NEED_CHECK, FREE = 0, 1


@njit(**_JIT)
def _tool(chain, consts, q, m):
    """Tool position and quaternion at arm angles q (m: scratch 3x3)."""
    px, py, pz = 0.0, 0.0, 0.0
    w0, w1, w2, w3 = 1.0, 0.0, 0.0, 0.0
    _quat2mat(w0, w1, w2, w3, m)
    for k in range(chain.shape[0]):
        px, py, pz, w0, w1, w2, w3 = _child_frame(px, py, pz, w0, w1, w2, w3, m, chain[k, 0], chain[k, 1],
                                                  chain[k, 2], chain[k, 3], chain[k, 4], chain[k, 5], chain[k, 6])
        j = int(chain[k, 13])
        if j >= 0:
            _quat2mat(w0, w1, w2, w3, m)
            px, py, pz, w0, w1, w2, w3, _, _, _ = _hinge_turn(px, py, pz, w0, w1, w2, w3, m, chain[k, 7],
                                                              chain[k, 8], chain[k, 9], chain[k, 10],
                                                              chain[k, 11], chain[k, 12], q[j] - consts[j])
        n = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3)
        w0, w1, w2, w3 = w0 / n, w1 / n, w2 / n, w3 / n
        _quat2mat(w0, w1, w2, w3, m)
    sx, sy, sz = consts[6], consts[7], consts[8]
    tx = px + m[0, 0] * sx + m[0, 1] * sy + m[0, 2] * sz
    ty = py + m[1, 0] * sx + m[1, 1] * sy + m[1, 2] * sz
    tz = pz + m[2, 0] * sx + m[2, 1] * sy + m[2, 2] * sz
    c0, c1, c2, c3 = _mulquat(w0, w1, w2, w3, consts[9], consts[10], consts[11], consts[12])
    n = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2 + c3 * c3)
    return tx, ty, tz, c0 / n, c1 / n, c2 / n, c3 / n


@njit(**_JIT)
def _box_gap(c, ax, h, box):
    """A lower bound of the distance between box (centre c, axes as the columns of ax, half sizes
    h) and a packed box row: the largest gap over the 15 separating axes (<= 0: may touch)."""
    dx, dy, dz = box[0] - c[0], box[1] - c[1], box[2] - c[2]
    best = -1e300
    for k in range(15):
        if k < 3:
            lx, ly, lz = ax[0, k], ax[1, k], ax[2, k]
        elif k < 6:
            lx, ly, lz = box[3 + k - 3], box[6 + k - 3], box[9 + k - 3]
        else:
            i, j = (k - 6) // 3, (k - 6) % 3
            ux, uy, uz = ax[0, i], ax[1, i], ax[2, i]
            vx, vy, vz = box[3 + j], box[6 + j], box[9 + j]
            lx, ly, lz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            n = math.sqrt(lx * lx + ly * ly + lz * lz)
            if n < 1e-6:
                continue  # (parallel edges: the face axes cover them)
            lx, ly, lz = lx / n, ly / n, lz / n
        pa = h[0] * abs(lx * ax[0, 0] + ly * ax[1, 0] + lz * ax[2, 0]) \
            + h[1] * abs(lx * ax[0, 1] + ly * ax[1, 1] + lz * ax[2, 1]) \
            + h[2] * abs(lx * ax[0, 2] + ly * ax[1, 2] + lz * ax[2, 2])
        pb = box[12] * abs(lx * box[3] + ly * box[6] + lz * box[9]) \
            + box[13] * abs(lx * box[4] + ly * box[7] + lz * box[10]) \
            + box[14] * abs(lx * box[5] + ly * box[8] + lz * box[11])
        gap = abs(dx * lx + dy * ly + dz * lz) - pa - pb
        if gap > best:
            best = gap
    return best


@njit(**_JIT)
def _place(chain, consts, q, m, cr, c, pose):
    """The held cup at arm angles q: its pose (position, quaternion) into pose[0:7], its rotation
    into cr and its checked box's centre into c."""
    tx, ty, tz, t0, t1, t2, t3 = _tool(chain, consts, q, m)
    _quat2mat(t0, t1, t2, t3, m)
    for r in range(3):
        for k in range(3):
            cr[r, k] = m[r, 0] * consts[20 + k] + m[r, 1] * consts[23 + k] + m[r, 2] * consts[26 + k]
    pose[0] = tx + m[0, 0] * consts[13] + m[0, 1] * consts[14] + m[0, 2] * consts[15]
    pose[1] = ty + m[1, 0] * consts[13] + m[1, 1] * consts[14] + m[1, 2] * consts[15]
    pose[2] = tz + m[2, 0] * consts[13] + m[2, 1] * consts[14] + m[2, 2] * consts[15]
    pose[3], pose[4], pose[5], pose[6] = _mulquat(t0, t1, t2, t3, consts[16], consts[17], consts[18], consts[19])
    for r in range(3):
        c[r] = pose[r] + cr[r, 0] * consts[29] + cr[r, 1] * consts[30] + cr[r, 2] * consts[31]


@njit(**_JIT)
def _bound(consts, boxes, planes, cr, c):
    """The lower bound of the checked box's (centre c, rotation cr) distance to every fixed geom."""
    h = consts[32:35]
    best = 1e300
    for g in range(boxes.shape[0]):
        gap = _box_gap(c, cr, h, boxes[g])
        if gap < best:
            best = gap
    for g in range(planes.shape[0]):
        p = planes[g]
        proj = h[0] * abs(p[3] * cr[0, 0] + p[4] * cr[1, 0] + p[5] * cr[2, 0]) \
            + h[1] * abs(p[3] * cr[0, 1] + p[4] * cr[1, 1] + p[5] * cr[2, 1]) \
            + h[2] * abs(p[3] * cr[0, 2] + p[4] * cr[1, 2] + p[5] * cr[2, 2])
        gap = (c[0] - p[0]) * p[3] + (c[1] - p[1]) * p[4] + (c[2] - p[2]) * p[5] - proj
        if gap < best:
            best = gap
    return best


@njit(**_JIT)
def lower_bound(chain, consts, boxes, planes, q, pose):
    """The lower bound (m) of the checked cup's distance to every fixed geom at arm angles q; the
    cup's pose (position, w-x-y-z quaternion) into pose[0:7]."""
    m = np.empty((3, 3))
    cr = np.empty((3, 3))
    c = np.empty(3)
    _place(chain, consts, q, m, cr, c, pose)
    return _bound(consts, boxes, planes, cr, c)


@njit(**_JIT)
def walk(chain, consts, boxes, planes, a, dq, t, rate, step, reach, allowance, out):
    """From point t of the motion a + t dq, the points HeldCheck.motion_free visits while each is
    proved farther than reach + allowance from everything (its clearance is then `reach`).
    out[0] = the first point not proved (t), out[1] = how many points were proved, out[2:9] the
    cup's pose at the point not proved; returns FREE when the motion ended on proved points,
    NEED_CHECK when point out[0] needs MuJoCo's check."""
    q = np.empty(6)
    m = np.empty((3, 3))
    cr = np.empty((3, 3))
    c = np.empty(3)
    pose = out[2:9]
    n = 0
    while True:
        for j in range(6):
            q[j] = a[j] + t * dq[j]
        _place(chain, consts, q, m, cr, c, pose)
        if not _bound(consts, boxes, planes, cr, c) >= reach + allowance:
            out[0] = t
            out[1] = n
            return NEED_CHECK
        n += 1
        if t >= 1.0 or rate == 0.0:
            out[0] = t
            out[1] = n
            return FREE
        t = min(1.0, t + max(reach, step) / rate)
