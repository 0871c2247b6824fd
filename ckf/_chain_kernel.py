"""numba kernels of ckf.chain_ik: forward kinematics of a hinge chain and its DLS IK.

Kept apart from ckf.chain_ik so that importing that module (and ckf) does not import numba;
the operations follow MuJoCo's mj_kinematics, mju_quat2Mat, mju_mulQuat and mju_quat2Vel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(**_JIT)
def _quat2mat(q0, q1, q2, q3, m):
    q00, q01, q02, q03 = q0 * q0, q0 * q1, q0 * q2, q0 * q3
    q11, q12, q13 = q1 * q1, q1 * q2, q1 * q3
    q22, q23, q33 = q2 * q2, q2 * q3, q3 * q3
    m[0, 0] = q00 + q11 - q22 - q33
    m[1, 1] = q00 - q11 + q22 - q33
    m[2, 2] = q00 - q11 - q22 + q33
    m[0, 1] = 2 * (q12 - q03)
    m[0, 2] = 2 * (q13 + q02)
    m[1, 0] = 2 * (q12 + q03)
    m[1, 2] = 2 * (q23 - q01)
    m[2, 0] = 2 * (q13 - q02)
    m[2, 1] = 2 * (q23 + q01)


@njit(**_JIT)
def _mulquat(a0, a1, a2, a3, b0, b1, b2, b3):
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@njit(**_JIT)
def _child_frame(px, py, pz, w0, w1, w2, w3, m, bx, by, bz, b0, b1, b2, b3):
    """A body's frame from its parent's (position p, quaternion w, and m the matrix of w): moved by
    the body's offset b in the parent frame and turned by its quaternion, as mj_kinematics does."""
    px = px + (m[0, 0] * bx + m[0, 1] * by + m[0, 2] * bz)
    py = py + (m[1, 0] * bx + m[1, 1] * by + m[1, 2] * bz)
    pz = pz + (m[2, 0] * bx + m[2, 1] * by + m[2, 2] * bz)
    w0, w1, w2, w3 = _mulquat(w0, w1, w2, w3, b0, b1, b2, b3)
    return px, py, pz, w0, w1, w2, w3


@njit(**_JIT)
def _turned(w0, w1, w2, w3, ax, ay, az, angle):
    """Quaternion w turned by `angle` about axis a (a unit vector in w's frame)."""
    half = 0.5 * angle
    s = math.sin(half)
    return _mulquat(w0, w1, w2, w3, math.cos(half), ax * s, ay * s, az * s)


@njit(**_JIT)
def _hinge_turn(px, py, pz, w0, w1, w2, w3, m, ax, ay, az, jx, jy, jz, angle):
    """The frame (p, w; m holds the matrix of w) turned by `angle` about a hinge with axis a through
    anchor j (both in the body frame), the anchor staying where it is. Leaves the turned frame's
    matrix in m; returns its position and quaternion, and the anchor in the world."""
    anx = m[0, 0] * jx + m[0, 1] * jy + m[0, 2] * jz + px
    any_ = m[1, 0] * jx + m[1, 1] * jy + m[1, 2] * jz + py
    anz = m[2, 0] * jx + m[2, 1] * jy + m[2, 2] * jz + pz
    w0, w1, w2, w3 = _turned(w0, w1, w2, w3, ax, ay, az, angle)
    _quat2mat(w0, w1, w2, w3, m)
    px = anx - (m[0, 0] * jx + m[0, 1] * jy + m[0, 2] * jz)
    py = any_ - (m[1, 0] * jx + m[1, 1] * jy + m[1, 2] * jz)
    pz = anz - (m[2, 0] * jx + m[2, 1] * jy + m[2, 2] * jz)
    return px, py, pz, w0, w1, w2, w3, anx, any_, anz


@njit(**_JIT)
def fk_site(body_pos, body_quat, joint, jnt_axis, jnt_pos, qpos0, site_pos, site_quat, q, out_pos,
            out_quat, anchors, axes):
    """Tool position and quaternion at q; each hinge's world anchor and axis into anchors/axes
    (rows of the bodies that carry one)."""
    m = np.empty((3, 3))
    px, py, pz = 0.0, 0.0, 0.0
    w0, w1, w2, w3 = 1.0, 0.0, 0.0, 0.0
    _quat2mat(w0, w1, w2, w3, m)
    for k in range(body_pos.shape[0]):
        px, py, pz, w0, w1, w2, w3 = _child_frame(px, py, pz, w0, w1, w2, w3, m, body_pos[k, 0], body_pos[k, 1],
                                                  body_pos[k, 2], body_quat[k, 0], body_quat[k, 1],
                                                  body_quat[k, 2], body_quat[k, 3])
        j = joint[k]
        if j >= 0:
            _quat2mat(w0, w1, w2, w3, m)
            ax, ay, az = jnt_axis[k, 0], jnt_axis[k, 1], jnt_axis[k, 2]
            axes[k, 0] = m[0, 0] * ax + m[0, 1] * ay + m[0, 2] * az
            axes[k, 1] = m[1, 0] * ax + m[1, 1] * ay + m[1, 2] * az
            axes[k, 2] = m[2, 0] * ax + m[2, 1] * ay + m[2, 2] * az
            px, py, pz, w0, w1, w2, w3, anchors[k, 0], anchors[k, 1], anchors[k, 2] = _hinge_turn(
                px, py, pz, w0, w1, w2, w3, m, ax, ay, az, jnt_pos[k, 0], jnt_pos[k, 1], jnt_pos[k, 2],
                q[j] - qpos0[j])
        n = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2 + w3 * w3)
        w0, w1, w2, w3 = w0 / n, w1 / n, w2 / n, w3 / n
        _quat2mat(w0, w1, w2, w3, m)
    sx, sy, sz = site_pos[0], site_pos[1], site_pos[2]
    out_pos[0] = px + m[0, 0] * sx + m[0, 1] * sy + m[0, 2] * sz
    out_pos[1] = py + m[1, 0] * sx + m[1, 1] * sy + m[1, 2] * sz
    out_pos[2] = pz + m[2, 0] * sx + m[2, 1] * sy + m[2, 2] * sz
    c0, c1, c2, c3 = _mulquat(w0, w1, w2, w3, site_quat[0], site_quat[1], site_quat[2], site_quat[3])
    n = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2 + c3 * c3)
    out_quat[0], out_quat[1], out_quat[2], out_quat[3] = c0 / n, c1 / n, c2 / n, c3 / n


@njit(**_JIT)
def ik(body_pos, body_quat, joint, jnt_axis, jnt_pos, qpos0, site_pos, site_quat, limited, lower, upper,
       target, target_quat, q, max_iter, pos_tol, rot_tol, damping, rot_weight, stall_window, stall_ratio,
       out):
    """Damped least squares from q (updated in place); out = (success, position error, rotation
    error, the tool position (3) and quaternion (4) at the returned q when it succeeded); returns
    the iteration count as Kinematics.ik_mujoco does."""
    nb = body_pos.shape[0]
    anchors = np.zeros((nb, 3))
    axes = np.zeros((nb, 3))
    pos = np.empty(3)
    cur = np.empty(4)
    jac = np.empty((6, 6))
    a = np.empty((6, 6))
    err = np.empty(6)
    y = np.empty(6)
    dq = np.empty(6)
    t0, t1, t2, t3 = target_quat[0], target_quat[1], target_quat[2], target_quat[3]
    pos_tol2, rot_tol2 = pos_tol * pos_tol, rot_tol * rot_tol
    win = stall_window if stall_window > 0 else 1
    hist = np.full(win, np.inf)
    stall2 = stall_ratio * stall_ratio
    pe2 = np.inf
    re2 = np.inf
    for it in range(max_iter):
        fk_site(body_pos, body_quat, joint, jnt_axis, jnt_pos, qpos0, site_pos, site_quat, q, pos, cur,
                anchors, axes)
        ex, ey, ez = target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]
        # rotation vector of target * conj(cur) (mju_negQuat, mju_mulQuat, mju_quat2Vel)
        d0, d1, d2, d3 = _mulquat(t0, t1, t2, t3, cur[0], -cur[1], -cur[2], -cur[3])
        s = math.sqrt(d1 * d1 + d2 * d2 + d3 * d3)
        if s < 1e-15:
            ux, uy, uz = 1.0, 0.0, 0.0
        else:
            ux, uy, uz = d1 / s, d2 / s, d3 / s
        speed = 2 * math.atan2(s, d0)
        if speed > math.pi:
            speed -= 2 * math.pi
        rx, ry, rz = ux * speed, uy * speed, uz * speed
        pe2 = ex * ex + ey * ey + ez * ez
        re2 = rx * rx + ry * ry + rz * rz
        if pe2 < pos_tol2 and re2 < rot_tol2:
            out[0], out[1], out[2] = 1.0, math.sqrt(pe2), math.sqrt(re2)
            out[3], out[4], out[5] = pos[0], pos[1], pos[2]
            out[6], out[7], out[8], out[9] = cur[0], cur[1], cur[2], cur[3]
            return it
        if stall_window > 0:
            e2 = pe2 + 0.01 * re2
            slot = it % stall_window
            if e2 > stall2 * hist[slot]:
                out[0], out[1], out[2] = 0.0, math.sqrt(pe2), math.sqrt(re2)
                return it + 1
            hist[slot] = e2
        # Jacobian: hinge column = axis x (site - anchor); rotation rows weighted
        for k in range(nb):
            j = joint[k]
            if j < 0:
                continue
            ax, ay, az = axes[k, 0], axes[k, 1], axes[k, 2]
            vx, vy, vz = pos[0] - anchors[k, 0], pos[1] - anchors[k, 1], pos[2] - anchors[k, 2]
            jac[0, j] = ay * vz - az * vy
            jac[1, j] = az * vx - ax * vz
            jac[2, j] = ax * vy - ay * vx
            jac[3, j] = ax * rot_weight
            jac[4, j] = ay * rot_weight
            jac[5, j] = az * rot_weight
        err[0], err[1], err[2] = ex, ey, ez
        err[3], err[4], err[5] = rx * rot_weight, ry * rot_weight, rz * rot_weight
        for r in range(6):
            for c in range(r + 1):
                acc = 0.0
                for k in range(6):
                    acc += jac[r, k] * jac[c, k]
                a[r, c] = acc
            a[r, r] += damping
        # Cholesky (lower) and the two triangular solves
        for r in range(6):
            for c in range(r + 1):
                acc = a[r, c]
                for k in range(c):
                    acc -= a[r, k] * a[c, k]
                if r == c:
                    a[r, r] = math.sqrt(acc)
                else:
                    a[r, c] = acc / a[c, c]
        for r in range(6):
            acc = err[r]
            for k in range(r):
                acc -= a[r, k] * y[k]
            y[r] = acc / a[r, r]
        for r in range(5, -1, -1):
            acc = y[r]
            for k in range(r + 1, 6):
                acc -= a[k, r] * y[k]
            y[r] = acc / a[r, r]
        n2 = 0.0
        for c in range(6):
            acc = 0.0
            for r in range(6):
                acc += jac[r, c] * y[r]
            dq[c] = acc
            n2 += acc * acc
        if n2 > 0.25:
            f = 0.5 / math.sqrt(n2)
            for c in range(6):
                dq[c] *= f
        for c in range(6):
            v = q[c] + dq[c]
            if limited[c]:
                if v < lower[c]:
                    v = lower[c]
                elif v > upper[c]:
                    v = upper[c]
            q[c] = v
    out[0], out[1], out[2] = 0.0, math.sqrt(pe2), math.sqrt(re2)
    return max_iter


@njit(**_JIT)
def ik_in_box(body_pos, body_quat, joint, jnt_axis, jnt_pos, qpos0, site_pos, site_quat, limited, lower,
              upper, target, target_quat, q, max_iter, pos_tol, rot_tol, damping, rot_weight, stall_window,
              stall_ratio, box, out):
    """ik with q wrapped, then whether the reached tool point lies in the oriented box and its orientation within
    rot_tol of the target (box = centre (3), rotation matrix row-major (9), half extents + margin
    (3), the orientation tolerance + margin); out[10] = 1.0 when both hold."""
    its = ik(body_pos, body_quat, joint, jnt_axis, jnt_pos, qpos0, site_pos, site_quat, limited, lower, upper,
             target, target_quat, q, max_iter, pos_tol, rot_tol, damping, rot_weight, stall_window, stall_ratio,
             out)
    for c in range(6):  # the unlimited joints into [-pi, pi), as Kinematics.wrap (Python's float %)
        if not limited[c]:
            q[c] = (q[c] + math.pi) % (2 * math.pi) - math.pi
    out[10] = 0.0
    if out[0] > 0.5:
        dx, dy, dz = out[3] - box[0], out[4] - box[1], out[5] - box[2]
        inside = True
        for c in range(3):  # (tool - centre) @ R: the tool point in the box frame
            v = dx * box[3 + c] + dy * box[6 + c] + dz * box[9 + c]
            if not abs(v) <= box[12 + c]:
                inside = False
        if inside:
            dot = (out[6] * target_quat[0] + out[7] * target_quat[1] + out[8] * target_quat[2]
                   + out[9] * target_quat[3])
            n1 = math.sqrt(out[6] * out[6] + out[7] * out[7] + out[8] * out[8] + out[9] * out[9])
            n2 = math.sqrt(target_quat[0] * target_quat[0] + target_quat[1] * target_quat[1]
                           + target_quat[2] * target_quat[2] + target_quat[3] * target_quat[3])
            d = abs(dot / (n1 * n2))
            if 2.0 * math.acos(min(1.0, d)) <= box[15]:
                out[10] = 1.0
    return its
