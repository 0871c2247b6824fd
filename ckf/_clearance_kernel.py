"""numba kernel of ckf.clearance: forward kinematics of the arm's chain and a separation test of
every geom pair MuJoCo's collision pass would test, on oriented bounding boxes.

Kept apart from ckf.clearance so that importing that module does not import numba. The frames
follow MuJoCo's mj_kinematics (as ckf._chain_kernel.fk_site does); the tests are sound, not
exact: a pair counts as separated only when a separating axis proves it, and an axis that cannot
be normalised is skipped (which can only make a pair look closer than it is).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ckf._chain_kernel import _child_frame, _hinge_turn, _quat2mat, _turned

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: certify()'s answers
UNCERTAIN, FREE, STALE = 0, 1, -1


@njit(**_JIT)
def _frames(chain, q, xpos, xmat):
    """World frame of each chain body at arm angles q (chain rows: body_pos (3), body_quat (4),
    hinge axis (3), hinge anchor (3), arm joint index or -1 (1), the joint's qpos0 (1)). The
    composition of mj_kinematics, with one rotation matrix per body (the proof needs no hinge
    axes in the world, and an anchor at the body's origin needs no correction)."""
    m = np.empty((3, 3))
    px, py, pz = 0.0, 0.0, 0.0
    w0, w1, w2, w3 = 1.0, 0.0, 0.0, 0.0
    _quat2mat(w0, w1, w2, w3, m)
    for k in range(chain.shape[0]):
        px, py, pz, w0, w1, w2, w3 = _child_frame(px, py, pz, w0, w1, w2, w3, m, chain[k, 0], chain[k, 1],
                                                  chain[k, 2], chain[k, 3], chain[k, 4], chain[k, 5], chain[k, 6])
        j = int(chain[k, 13])
        if j >= 0:
            jx, jy, jz = chain[k, 10], chain[k, 11], chain[k, 12]
            if jx != 0.0 or jy != 0.0 or jz != 0.0:  # the hinge's anchor stays where it is
                _quat2mat(w0, w1, w2, w3, m)
                px, py, pz, w0, w1, w2, w3, _, _, _ = _hinge_turn(px, py, pz, w0, w1, w2, w3, m, chain[k, 7],
                                                                  chain[k, 8], chain[k, 9], jx, jy, jz,
                                                                  q[j] - chain[k, 14])
            else:  # (an anchor at the body's origin: a turn of the quaternion only)
                w0, w1, w2, w3 = _turned(w0, w1, w2, w3, chain[k, 7], chain[k, 8], chain[k, 9], q[j] - chain[k, 14])
        n = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3)
        w0, w1, w2, w3 = w0 / n, w1 / n, w2 / n, w3 / n
        _quat2mat(w0, w1, w2, w3, m)
        xpos[k, 0], xpos[k, 1], xpos[k, 2] = px, py, pz
        for r in range(3):
            for c in range(3):
                xmat[k, r, c] = m[r, c]


@njit(**_JIT)
def _proj(w, g, lx, ly, lz):
    """Half-width of box g's projection on axis l (world rows of w: centre, axes as columns)."""
    return (w[g, 12] * abs(lx * w[g, 3] + ly * w[g, 6] + lz * w[g, 9])
            + w[g, 13] * abs(lx * w[g, 4] + ly * w[g, 7] + lz * w[g, 10])
            + w[g, 14] * abs(lx * w[g, 5] + ly * w[g, 8] + lz * w[g, 11]))


@njit(**_JIT)
def _boxes_separation(w, a, b, gap):
    """A lower bound of the distance between boxes a and b when one of the 15 axes of the
    separating-axis theorem shows them more than `gap` apart (the projections' distance along a
    unit axis bounds the boxes' distance), else -1."""
    tx, ty, tz = w[b, 0] - w[a, 0], w[b, 1] - w[a, 1], w[b, 2] - w[a, 2]
    for box in (a, b):
        for i in range(3):
            lx, ly, lz = w[box, 3 + i], w[box, 6 + i], w[box, 9 + i]
            sep = abs(tx * lx + ty * ly + tz * lz) - _proj(w, a, lx, ly, lz) - _proj(w, b, lx, ly, lz)
            if sep > gap:
                return sep
    for i in range(3):
        ux, uy, uz = w[a, 3 + i], w[a, 6 + i], w[a, 9 + i]
        for j in range(3):
            vx, vy, vz = w[b, 3 + j], w[b, 6 + j], w[b, 9 + j]
            lx, ly, lz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            n = math.sqrt(lx * lx + ly * ly + lz * lz)
            if n < 1e-6:  # (near-)parallel edges: the face axes above already cover this direction
                continue
            lx, ly, lz = lx / n, ly / n, lz / n
            sep = abs(tx * lx + ty * ly + tz * lz) - _proj(w, a, lx, ly, lz) - _proj(w, b, lx, ly, lz)
            if sep > gap:
                return sep
    return -1.0


@njit(**_JIT)
def _sphere_box_distance2(w, box, ball):
    """Squared distance from geom `ball`'s centre to box `box` (0 inside): the cheap test that
    settles a small geom beside a large one, as a link beside the table."""
    dx, dy, dz = w[ball, 0] - w[box, 0], w[ball, 1] - w[box, 1], w[ball, 2] - w[box, 2]
    out2 = 0.0
    for i in range(3):
        v = abs(dx * w[box, 3 + i] + dy * w[box, 6 + i] + dz * w[box, 9 + i]) - w[box, 12 + i]
        if v > 0.0:
            out2 += v * v
    return out2


@njit(**_JIT)
def _height_above_plane(w, plane, b):
    """How far box b lies above the plane's surface, at its lowest corner (a plane collides as a
    half-space: its z axis is the normal, its centre a point on it)."""
    nx, ny, nz = w[plane, 5], w[plane, 8], w[plane, 11]
    h = (w[b, 0] - w[plane, 0]) * nx + (w[b, 1] - w[plane, 1]) * ny + (w[b, 2] - w[plane, 2]) * nz
    return h - _proj(w, b, nx, ny, nz)


@njit(**_JIT)
def _place(geoms, world, g, xpos, xmat):
    """World centre and axes of box g, which moves with chain body geoms[g, 0]."""
    k = int(geoms[g, 0])
    for r in range(3):
        world[g, r] = (xpos[k, r] + xmat[k, r, 0] * geoms[g, 1] + xmat[k, r, 1] * geoms[g, 2]
                       + xmat[k, r, 2] * geoms[g, 3])
        for c in range(3):
            world[g, 3 + 3 * r + c] = (xmat[k, r, 0] * geoms[g, 4 + c] + xmat[k, r, 1] * geoms[g, 7 + c]
                                       + xmat[k, r, 2] * geoms[g, 10 + c])


@njit(**_JIT)
def _apart(world, a, b, gap, rate, reach):
    """-1.0 when boxes a and b are not proved more than `gap` apart; else the proof's reach along
    the motion, lowered from `reach` to what this pair allows when its distance shrinks at `rate`."""
    if world[a, 16] > 0.5 or world[b, 16] > 0.5:
        plane, box = (a, b) if world[a, 16] > 0.5 else (b, a)
        sep = _height_above_plane(world, plane, box)
        if not sep > gap:
            return -1.0
        return (sep - gap) / rate if sep - gap < reach * rate else reach
    dx, dy, dz = world[b, 0] - world[a, 0], world[b, 1] - world[a, 1], world[b, 2] - world[a, 2]
    d2 = dx * dx + dy * dy + dz * dz
    radii = world[a, 15] + world[b, 15]
    near = radii + gap + reach * rate  # farther than this, the pair limits neither the proof nor its reach
    if d2 > near * near:
        return reach
    limit = radii + gap
    if d2 > limit * limit:
        sep = math.sqrt(d2) - radii
    else:
        box, ball = (a, b) if world[a, 15] > world[b, 15] else (b, a)
        o2 = _sphere_box_distance2(world, box, ball)
        lim = world[ball, 15] + gap
        if o2 > lim * lim:
            sep = math.sqrt(o2) - world[ball, 15]
        else:
            sep = _boxes_separation(world, a, b, gap)
            if not sep > gap:
                return -1.0
    return (sep - gap) / rate if sep - gap < reach * rate else reach


@njit(**_JIT)
def _draw_super(world, supers, s):
    """The world box (axes the world's) around super-group s's group boxes, at this pose."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for m in range(supers[s, 1]):
        g = supers[s, 2 + m]
        for r in range(3):
            e = (abs(world[g, 3 + 3 * r]) * world[g, 12] + abs(world[g, 4 + 3 * r]) * world[g, 13]
                 + abs(world[g, 5 + 3 * r]) * world[g, 14])
            lo[r] = min(lo[r], world[g, r] - e)
            hi[r] = max(hi[r], world[g, r] + e)
    row = supers[s, 0]
    n2 = 0.0
    for r in range(3):
        world[row, r] = 0.5 * (lo[r] + hi[r])
        h = 0.5 * (hi[r] - lo[r]) * (1.0 + 1e-12) + 1e-12  # (rounding: never smaller than its members)
        world[row, 12 + r] = h
        n2 += h * h
    world[row, 15] = math.sqrt(n2)


@njit(**_JIT)
def _certify(q, qpos, chain, t, xpos, xmat, pair_speed, group_speed, block_speed, placed):
    """(FREE, UNCERTAIN or STALE; reach): certify() with its work arrays given (a motion reuses
    them for all its points), and, when FREE, how far along the motion the proof extends: every
    pair keeps its gap for all t' with |t' - t| < reach, where pair_speed[p] (group_speed[i],
    block_speed[b]) bounds how fast pair p's (group pair i's, block b's) distance can shrink per
    unit t (all 0: a single pose, reach 1). Three levels: a block (a fixed geom against the box
    of half the arm) first, then its group pairs, then a group pair's member pairs, each tested
    only when the level above is not proved apart; member boxes are placed on first use."""
    geoms, world, pairs, groups, eager, context, blocks, supers, domain = t
    for i in range(context.shape[0]):
        if qpos[int(context[i, 0])] != context[i, 1]:
            return STALE, 0.0
    for i in range(domain.shape[0]):  # pairs left out are apart only within the planning bounds
        v = q[int(domain[i, 0])]
        if not (domain[i, 1] <= v <= domain[i, 2]):
            return UNCERTAIN, 0.0
    _frames(chain, q, xpos, xmat)
    for g in range(geoms.shape[0]):
        placed[g] = geoms[g, 0] < 0  # (fixed boxes were placed when the tables were built)
    for i in range(eager.shape[0]):
        _place(geoms, world, eager[i], xpos, xmat)
        placed[eager[i]] = True
    for sg in range(supers.shape[0]):
        if supers[sg, 1] > 0:
            _draw_super(world, supers, sg)
    reach = 1.0
    for bl in range(blocks.shape[0]):
        sg = int(blocks[bl, 1])
        if sg >= 0:
            r = _apart(world, int(blocks[bl, 0]), supers[sg, 0], blocks[bl, 2], block_speed[bl], reach)
            if r >= 0.0:
                reach = r
                continue
        for gp in range(int(blocks[bl, 9]), int(blocks[bl, 10])):
            ga, gb = int(groups[gp, 0]), int(groups[gp, 1])
            if ga != gb:
                r = _apart(world, ga, gb, groups[gp, 2], group_speed[gp], reach)
                if r >= 0.0:
                    reach = r
                    continue
            for p in range(int(groups[gp, 9]), int(groups[gp, 10])):
                a, b = int(pairs[p, 0]), int(pairs[p, 1])
                if not placed[a]:
                    _place(geoms, world, a, xpos, xmat)
                    placed[a] = True
                if not placed[b]:
                    _place(geoms, world, b, xpos, xmat)
                    placed[b] = True
                r = _apart(world, a, b, pairs[p, 2], pair_speed[p], reach)
                if r < 0.0:
                    return UNCERTAIN, 0.0
                reach = r
    return FREE, reach


@njit(**_JIT)
def certify(q, qpos, chain, t):
    """FREE when every pair is provably separated at arm angles q, UNCERTAIN when one is not (MuJoCo
    must decide), STALE when a qpos entry the tables depend on (context rows: address, value)
    changed since they were built.

    t = (geoms, world, pairs, groups, eager, context, blocks, supers, domain). geoms rows (the geoms'
    boxes, the groups' boxes, the two halves of the arm): chain row of the body frame the box
    moves with (-1: fixed in the world; -2: drawn around its members at every pose), box centre
    (3) and axes as matrix columns (9) in that frame, half sizes (3), bounding radius, kind (0
    box, 1 plane). world rows: centre (3), axes (9), half sizes (3), radius, kind; the fixed
    boxes' rows are filled once, the moving ones here. pairs rows: geom a, geom b, the gap they
    must keep (MuJoCo's contact margin plus a safety allowance), then per arm joint how fast
    (m/rad) the pair's distance can shrink when that joint turns. groups rows: the two group
    boxes (each holds its members' boxes; the same row twice: test the members directly), the
    largest gap and per joint the largest speed of the members, the members' range in pairs.
    eager: the moving group boxes, placed for every pose. blocks rows: a fixed geom and a half of
    the arm (-1, -1: no pre-test), largest gap and speeds, the range of its group pairs. supers
    rows: the half's world row, its member count, its member group rows. domain rows: an arm joint
    and its bounds, outside which a pose is not proved (pairs proved apart within them were left
    out: ckf.clearance.Clearance._never_near)."""
    nb, ng = chain.shape[0], t[0].shape[0]
    code, _ = _certify(q, qpos, chain, t, np.empty((nb, 3)), np.empty((nb, 3, 3)), np.zeros(t[2].shape[0]),
                       np.zeros(t[3].shape[0]), np.zeros(t[6].shape[0]), np.empty(ng, np.bool_))
    return code


@njit(**_JIT)
def _speeds(rows, a, b):
    """Per row (pair, group pair or block): how fast its distance can shrink per unit t of the
    motion a -> b (its per-joint rates, columns 3..8, times each joint's travel)."""
    out = np.empty(rows.shape[0])
    for p in range(rows.shape[0]):
        v = 0.0
        for i in range(6):
            v += abs(b[i] - a[i]) * rows[p, 3 + i]
        out[p] = v
    return out


@njit(**_JIT)
def motion_order(n):
    """The points of a motion split in n, in the order OMPL's DiscreteMotionValidator checks them:
    n (the end), then the interior points 1..n-1, midpoints first, level by level."""
    count = n if n >= 2 else 1
    order = np.empty(count, np.int64)
    order[0] = n
    if n >= 2:
        lo = np.empty(n, np.int64)
        hi = np.empty(n, np.int64)
        lo[0], hi[0] = 1, n - 1
        head, tail, k = 0, 1, 1
        while head < tail:
            x0, x1 = lo[head], hi[head]
            head += 1
            mid = (x0 + x1) // 2
            order[k] = mid
            k += 1
            if x0 < mid:
                lo[tail], hi[tail] = x0, mid - 1
                tail += 1
            if x1 > mid:
                lo[tail], hi[tail] = mid + 1, x1
                tail += 1
    return order


@njit(**_JIT)
def motion(a, b, segment, start, qpos, chain, tables, out, covered):
    """The points OMPL's DiscreteMotionValidator checks on the straight motion a -> b, in its order
    (position 0: b; then the interior points j/n, midpoints first, n = ceil(|a - b| / segment) with
    the distance summed as OMPL's RealVectorStateSpace does), proved free from position `start` on.

    A point proved free with room to spare proves its neighbours too: the distance of a pair
    shrinks along the motion at most at the pair's rate (per joint that moves one box relative to
    the other, its turn times that box's distance from the joint), so the points within the
    proof's reach need no test.
    `covered` (one byte per point, reset when start is 0) carries that between calls.

    Returns (the position of the first point not proved free, its configuration in out; -1 when
    all are; -2 when the tables are stale) and the number of points."""
    dist = 0.0
    for i in range(6):
        d = a[i] - b[i]
        dist += d * d
    n = int(math.ceil(math.sqrt(dist) / segment))
    order = motion_order(n)
    count = order.shape[0]
    use_cover = n + 1 <= covered.shape[0]
    if use_cover and start == 0:
        covered[:n + 1] = 0
    pair_speed = _speeds(tables[2], a, b)
    group_speed = _speeds(tables[3], a, b)
    block_speed = _speeds(tables[6], a, b)
    nb = chain.shape[0]
    xpos = np.empty((nb, 3))
    xmat = np.empty((nb, 3, 3))
    placed = np.empty(tables[0].shape[0], np.bool_)
    for k in range(start, count):
        j = order[k]
        if use_cover and covered[j]:
            continue
        if k == 0:
            for i in range(6):
                out[i] = b[i]
        else:
            t = j / n
            for i in range(6):
                out[i] = a[i] + (b[i] - a[i]) * t
        r, reach = _certify(out, qpos, chain, tables, xpos, xmat, pair_speed, group_speed, block_speed, placed)
        if r == STALE:
            return -2, count
        if r != FREE:
            return k, count
        if use_cover and n > 0:
            m = int(math.floor(reach * n * (1.0 - 1e-9)))  # points strictly within reach
            for jj in range(max(1, j - m), min(n, j + m) + 1):
                covered[jj] = 1
    return -1, count
