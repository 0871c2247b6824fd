"""numba kernel of a keyframe's goal search: `Planner.goal_configurations`' loop (IK attempts from
the box's sample points, the in-box test, the collision checks with both hands, the uniqueness
test) in one compiled call, stopping only where MuJoCo must decide a collision check that
ckf.clearance cannot prove free.

The loop is that of `Planner._goal_search_python` (the reference, used when the proof is off),
step for step: the same seeds in the same order, the compiled IK of ckf._chain_kernel, the same
acceptance tests, so the same solutions (tests/test_clearance.py plans with and without it).
The search is resumable: `state` carries the loop's counters between calls, `pending` the
configuration awaiting MuJoCo's answer.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ckf._chain_kernel import ik_in_box
from ckf._clearance_kernel import FREE, _certify

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: goal_search's answers: the search is over / MuJoCo must check `pending` with the travel hand /
#: with the keyframe's hand
DONE, CHECK_TRAVEL, CHECK_HAND = 0, 1, 2
#: state slots
_J, _ATTEMPTS, _CONVERGED, _OUTSIDE, _NSOL, _FIRST, _WAIT, _CANDIDATE, _CHECKS = range(9)
STATE_SIZE = 9


@njit(**_JIT)
def _proved_free(q, qpos, cchain, t, xpos, xmat, zeros, placed):
    """ckf.clearance's proof at q with table set t (ckf.clearance.Clearance.tables_for), the
    non-arm joints set as t was built for and put back after (another hand, say). zeros: all 0,
    at least as long as t's pairs, group pairs and blocks (a single pose: no motion speeds);
    placed: scratch, at least as long as t's boxes."""
    ctx = t[5]
    saved = np.empty(ctx.shape[0])
    for i in range(ctx.shape[0]):
        adr = int(ctx[i, 0])
        saved[i] = qpos[adr]
        qpos[adr] = ctx[i, 1]
    code, _ = _certify(q, qpos, cchain, t, xpos, xmat, zeros, zeros, zeros, placed)
    for i in range(ctx.shape[0]):
        qpos[int(ctx[i, 0])] = saved[i]
    return code == FREE


@njit(**_JIT)
def _accept(q, state, solutions):
    """Keep q unless it is within 0.01 rad (every joint) of a kept solution."""
    n = state[_NSOL]
    for s in range(n):
        far = False
        for i in range(6):
            if abs(q[i] - solutions[s, i]) > 1e-2:
                far = True
                break
        if not far:
            return
    solutions[n, :] = q
    state[_NSOL] = n + 1
    if state[_FIRST] < 0:
        state[_FIRST] = state[_CANDIDATE]


@njit(**_JIT)
def goal_search(points, seeds, current, quat, box, max_iter, pos_tol, rot_tol, damping, rot_weight, stall_window,
                stall_ratio, ikc, qpos, cchain, travel, hand, hand_differs, n_goals, max_attempts, state, solutions,
                pending, answer):
    """Run (or resume, with `answer` = 1 when MuJoCo found `pending` in contact, 0 when free) the goal
    search; returns DONE, or CHECK_TRAVEL / CHECK_HAND with the configuration in `pending`.

    ikc: the IK chain's arrays (ckf.chain_ik.Chain's fields in order); travel / hand: ckf.clearance's
    tables for the hand as it travels (qpos holds it) and as the keyframe leaves it."""
    nb = cchain.shape[0]
    xpos = np.empty((nb, 3))
    xmat = np.empty((nb, 3, 3))
    rows = 1
    for tt in (travel, hand):
        rows = max(rows, tt[2].shape[0], tt[3].shape[0], tt[6].shape[0])
    zeros = np.zeros(rows)
    placed = np.empty(max(travel[0].shape[0], hand[0].shape[0]), np.bool_)
    wait = state[_WAIT]
    state[_WAIT] = 0
    if wait == CHECK_TRAVEL and answer == 0:
        if hand_differs and not _proved_free(pending, qpos, cchain, hand, xpos, xmat, zeros, placed):
            state[_CHECKS] += 1
            state[_WAIT] = CHECK_HAND
            return CHECK_HAND
        if hand_differs:
            state[_CHECKS] += 1
        _accept(pending, state, solutions)
    elif wait == CHECK_HAND and answer == 0:
        _accept(pending, state, solutions)
    q = np.empty(6)
    out = np.empty(11)
    body_pos, body_quat, joint, jnt_axis, jnt_pos, qpos0, site_pos, site_quat, limited, lower, upper = ikc
    while True:
        j = state[_J]
        if j >= points.shape[0] or state[_ATTEMPTS] >= max_attempts or state[_NSOL] >= n_goals:
            return DONE
        # seeds: the current configuration first; once a solution exists, warm-start from it
        # (nearby box points converge in a few steps) alternating with random seeds
        if j == 0:
            q[:] = current
        elif state[_NSOL] > 0 and j % 2 == 1:
            q[:] = solutions[state[_NSOL] - 1]
        else:
            q[:] = seeds[state[_ATTEMPTS] % seeds.shape[0]]
        state[_ATTEMPTS] += 1
        state[_J] = j + 1
        ik_in_box(body_pos, body_quat, joint, jnt_axis, jnt_pos, qpos0, site_pos, site_quat, limited, lower, upper,
                  points[j], quat, q, max_iter, pos_tol, rot_tol, damping, rot_weight, stall_window, stall_ratio, box,
                  out)
        if out[0] < 0.5:
            continue
        state[_CONVERGED] += 1
        if out[10] < 0.5:
            state[_OUTSIDE] += 1
            continue
        state[_CANDIDATE] = j
        # collision-free with the hand as it travels and as the keyframe leaves it
        state[_CHECKS] += 1
        if not _proved_free(q, qpos, cchain, travel, xpos, xmat, zeros, placed):
            pending[:] = q
            state[_WAIT] = CHECK_TRAVEL
            return CHECK_TRAVEL
        if hand_differs:
            state[_CHECKS] += 1
            if not _proved_free(q, qpos, cchain, hand, xpos, xmat, zeros, placed):
                pending[:] = q
                state[_WAIT] = CHECK_HAND
                return CHECK_HAND
        _accept(q, state, solutions)


def warm() -> None:
    """Load (or compile) the kernel with the argument types the real calls use."""
    f, i = np.zeros((1, 3)), np.zeros(1, np.int64)
    ikc = (f, np.tile([1.0, 0.0, 0.0, 0.0], (1, 1)), i, f, f, np.zeros(6), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]),
           np.zeros(6, np.bool_), -np.ones(6), np.ones(6))
    from ckf.clearance import empty_tables

    tables = empty_tables()
    state = np.zeros(STATE_SIZE, np.int64)
    goal_search(np.zeros((0, 3)), np.zeros((1, 6)), np.zeros(6), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(16), 1,
                2e-3, 0.02, 1e-3, 0.5, 10, 0.9, ikc, np.zeros(9), np.zeros((1, 15)), tables, tables, False, 3, 40,
                state, np.empty((3, 6)), np.empty(6), -1)
