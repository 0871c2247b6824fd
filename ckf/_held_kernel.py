"""numba kernel of ckf.held: one compiled walk along a held-cup motion check.

Kept apart from ckf.held so that importing that module does not import numba. `walk` visits the
points HeldCheck.motion_free visits (the same stepping rule) and, at each, places the cup by the
arm's forward kinematics (ckf._clearance_kernel's, MuJoCo's composition). Where the checked cup's
oriented bounding box is provably farther than `reach` + `allowance` from every fixed geom, the
point's clearance is `reach` (MuJoCo would find no contact within its margin) and the walk goes
on; at the first point it cannot prove it stops, for MuJoCo to check.

The proof: every fixed geom is bounded by a box (MuJoCo's geom_aabb in the geom's frame) or is a
plane; a separating axis's gap between two boxes (15 axes) and a box's height above a plane are
lower bounds of the Euclidean distance (projections onto a unit axis are 1-Lipschitz).

Packed arguments (few arguments: numba's dispatch costs ~0.3 us per argument):
- chain (n, 15): the rows ckf._clearance_kernel._frames takes (body_pos, body_quat, hinge axis,
  hinge anchor, arm joint index or -1, the joint's qpos0), the tool site's body last;
- consts (30,): the tool site in its body (position 3, rotation 9 row-major), the cup in the tool
  frame (offset 3, rotation 9), the checked box's centre in the cup frame (3), its half sizes (3);
- boxes (k, 15): centre (3), rotation (9, row-major: axes as columns), half sizes (3);
- planes (p, 6): a point (3), the unit normal (3).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ckf._clearance_kernel import _frames

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: walk()'s answers
NEED_CHECK, FREE = 0, 1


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
def _place(chain, consts, q, xpos, xmat, cr, c):
    """The held cup at arm angles q: its rotation into cr and its checked box's centre into c
    (xpos, xmat: the chain's frames, scratch)."""
    _frames(chain, q, xpos, xmat)
    n = chain.shape[0] - 1
    tr = np.empty((3, 3))  # the tool's rotation: the last body's times the site's
    for r in range(3):
        for k in range(3):
            tr[r, k] = xmat[n, r, 0] * consts[3 + k] + xmat[n, r, 1] * consts[6 + k] + xmat[n, r, 2] * consts[9 + k]
    for r in range(3):
        for k in range(3):
            cr[r, k] = tr[r, 0] * consts[15 + k] + tr[r, 1] * consts[18 + k] + tr[r, 2] * consts[21 + k]
    for r in range(3):
        tool = xpos[n, r] + xmat[n, r, 0] * consts[0] + xmat[n, r, 1] * consts[1] + xmat[n, r, 2] * consts[2]
        c[r] = (tool + tr[r, 0] * consts[12] + tr[r, 1] * consts[13] + tr[r, 2] * consts[14]
                + cr[r, 0] * consts[24] + cr[r, 1] * consts[25] + cr[r, 2] * consts[26])


@njit(**_JIT)
def _bound(consts, boxes, planes, cr, c):
    """The lower bound of the checked box's (centre c, rotation cr) distance to every fixed geom."""
    h = consts[27:30]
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
def lower_bound(chain, consts, boxes, planes, q):
    """The lower bound (m) of the checked cup's distance to every fixed geom at arm angles q."""
    xpos = np.empty((chain.shape[0], 3))
    xmat = np.empty((chain.shape[0], 3, 3))
    cr = np.empty((3, 3))
    c = np.empty(3)
    _place(chain, consts, q, xpos, xmat, cr, c)
    return _bound(consts, boxes, planes, cr, c)


@njit(**_JIT)
def walk(chain, consts, boxes, planes, a, dq, t, rate, step, reach, allowance, out):
    """From point t of the motion a + t dq, the points HeldCheck.motion_free visits while each is
    proved farther than reach + allowance from everything (its clearance is then `reach`).
    out[0] = the first point not proved (t), out[1] = how many points were proved; returns FREE
    when the motion ended on proved points, NEED_CHECK when point out[0] needs MuJoCo's check."""
    q = np.empty(6)
    xpos = np.empty((chain.shape[0], 3))
    xmat = np.empty((chain.shape[0], 3, 3))
    cr = np.empty((3, 3))
    c = np.empty(3)
    n = 0
    while True:
        for j in range(6):
            q[j] = a[j] + t * dq[j]
        _place(chain, consts, q, xpos, xmat, cr, c)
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
