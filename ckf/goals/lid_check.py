"""The lid goal's fast kinematic check (ckf.task_check, `--measure kinematic`): LidChecker.

The hand's points (ckf.task_check.hand_points) swept along the tool path push the lid about its
hinge; the lid tips shut once pushed past its tipping angle, and an obstacle in its closing sweep
stops it (`lid_limit_deg`). The physics rule of the same goal is ckf.goals.lid.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ckf.task_check import (FEW_SAMPLES, SWEEP_BLOCK, SWEEP_CHUNK, SWEEP_STEP, GoalChecker, quat_matrix,
                            register_goal_checker)
from ckf.tasks import LidGoal, SceneObject


def _norm3(d: np.ndarray) -> np.ndarray:
    """np.linalg.norm(d, axis=-1) of 3-vectors, the same values (the same sum order), ~5x faster."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.sqrt(x * x + y * y + z * z)


class LidChecker(GoalChecker):
    """A hinged lid pushed by the hand's collision geometry (`hand_points`), calibrated against
    the physics measure (ckf.world; agreement in benchmarks/README.md).

    The lid is a slab turning about its hinge, its angle (degrees past upright) `angle[j]`.
    Every hand point on the lid's robot side and within its length and width is behind it and
    pushes it (the slab's back face stays past the point); every such point in front of it
    holds it (the front face stays short of it). A point keeps its side while it is within the
    lid's reach (it cannot pass through the slab) and takes the side its angle gives once it
    is out of reach (it went round the lid's top or past its edges). After every step the lid
    falls, quasi-statically (it falls in ~0.3 s, the planned hand moves a few cm/s): past its
    balance angle forward until the hand, an obstacle or the box (90 degrees) stops it, short
    of it back until the hand or its stop (`rest_deg`) does. Its end angle is judged."""

    goal: LidGoal
    USES_OBSTACLES = True
    USES_PATH = True
    FAILURES = {
        1: ("the hand never pushed the {obj} from behind (the robot's side)",
            "the hand never pushed the {obj} from behind"),
        2: ("pushed the {obj} only {v:.0f} deg past upright: short of its balance ({goal.falls_shut_deg:.0f} deg) "
            "it falls back open", "did not push the {obj} far enough to fall shut"),
        3: ("an obstacle stops the {obj} {v:.0f} deg past upright (closed is {goal.closed_deg:.0f}+): "
            "it cannot close in this scene", "an obstacle stops the {obj} before it is closed"),
        4: ("the {obj} ends resting on the hand {v:.0f} deg past upright (closed is {goal.closed_deg:.0f}+): "
            "the hand stays in its way", "the hand stays in the {obj}'s way (it rests on the hand)"),
    }

    def __init__(self, task, goal, n=1, obstacles=()):
        super().__init__(task, goal, n)
        # where an obstacle, or the box, stops the turning lid
        self.limit = min(90.0, lid_limit_deg(goal, obstacles))
        self.angle = np.full(n, float(goal.rest_deg))
        self.max_angle = self.angle.copy()
        self.behind: np.ndarray | None = None   # (n, P): each hand point in reach on the robot's side
        self.in_reach: np.ndarray | None = None  # (n, P): each hand point within the lid's reach
        self.touched = np.zeros(n, bool)         # pushed from behind at all
        self.held = np.zeros(n, bool)            # resting on the hand after the last step
        self.coast = np.zeros(n)                 # degrees the lid coasts on if let go now
        #: the lid's natural frequency about its hinge (rad/s): sqrt(g d / (I/m)) for a slab
        #: turning about its edge (d: hinge to centre of mass; I/m = (length^2 + thickness^2) / 3)
        self.omega0 = math.sqrt(9.81 * math.hypot(goal.length, goal.thickness) / 2
                                / ((goal.length ** 2 + goal.thickness ** 2) / 3))
        self.closed_at = np.full(n, -1)
        self.contact_at = np.full(n, -1)
        self._contact = np.zeros(n, bool)        # the hand touched the lid since the last keyframe

    def on_keyframe(self, i, world):
        """Note at c-keyframe i whether each lid is closed (from when) and which the hand touched."""
        closed = self.angle >= self.goal.closed_deg
        self.closed_at[closed & (self.closed_at < 0)] = i
        self.closed_at[~closed] = -1
        self.contact_at[self._contact] = i
        self._contact[:] = False

    # -- geometry of hand points relative to the lid --------------------------------------------
    def _reach(self, p: np.ndarray) -> np.ndarray:
        """Whether points p (..., 3) are within the lid's reach (its length about the hinge,
        its width)."""
        g = self.goal
        r = np.hypot(p[..., 0] - g.hinge[0], p[..., 2] - g.hinge[1])
        return (r <= g.length) & (r > 1e-3) & (np.abs(p[..., 1] - g.center_y) <= g.half_width)

    def _polar(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(angle of each point about the hinge, angle at which the slab's back face meets it),
        degrees, for points p (..., 3)."""
        g = self.goal
        dx, dz = p[..., 0] - g.hinge[0], p[..., 2] - g.hinge[1]
        return self._polar_of(dx, dz, np.hypot(dx, dz))

    def _polar_of(self, dx: np.ndarray, dz: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`_polar` from the points' offsets from the hinge (dx, dz) and their distance r."""
        phi = np.degrees(np.arctan2(dx, dz))
        # thickness / r > 0: only the upper clip bound can bite
        return phi, phi + np.degrees(np.arcsin(np.minimum(self.goal.thickness / np.maximum(r, 1e-9), 1.0)))

    def _side(self, p: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Whether points p (m, 3) lie behind lids at `angle` (m,): the slab's middle past them."""
        phi, back = self._polar(p)
        return 0.5 * (phi + back) < angle

    def _outside(self, p: np.ndarray) -> np.ndarray:
        """A lower bound on each point's distance (m) from the lid's reach (cheap: no angles)."""
        g = self.goal
        r = np.hypot(p[..., 0] - g.hinge[0], p[..., 2] - g.hinge[1])
        return np.maximum(np.abs(p[..., 1] - g.center_y) - g.half_width, r - g.length)

    def _fall(self) -> None:
        """Nothing touches the lid: past its balance it falls shut (or onto an obstacle), else it
        falls back open, unless the hand let it go turning fast enough to coast over its balance."""
        g = self.goal
        over = (self.angle > g.falls_shut_deg) | (g.falls_shut_deg - self.angle < self.coast)
        self.angle = np.where(over, self.limit, float(g.rest_deg))
        self.coast[:] = 0.0
        self.held[:] = False

    def _fall_rows(self, rows: np.ndarray) -> None:
        """Samples `rows` step through a run near the lid with no hand point in its reach: what
        `_chunk` gives them (the lid falls as in `_fall`, its largest angle counts that)"""
        g = self.goal
        a = self.angle[rows]
        over = (a > g.falls_shut_deg) | (g.falls_shut_deg - a < self.coast[rows])
        new = np.where(over, self.limit, float(g.rest_deg))
        self.angle[rows] = new
        self.max_angle[rows] = np.maximum(self.max_angle[rows], new)
        self.coast[rows] = 0.0
        self.held[rows] = False
        self.in_reach[rows] = False

    def _settle(self, rows, lo, hi, new, over, out_max, side_last, reach_last, cols) -> None:
        """Write the state of samples `rows` after steps whose bounds were lo, hi (..., m)."""
        rest, limit = float(self.goal.rest_deg), self.limit
        self.touched[rows] |= np.atleast_2d(lo > rest + 0.5).any(axis=0)
        self._contact[rows] |= np.atleast_2d((lo > rest + 0.5) | (hi < limit)).any(axis=0)
        self.held[rows] = over
        self.angle[rows] = new
        self.max_angle[rows] = np.maximum(self.max_angle[rows], out_max)
        ix = np.ix_(rows, cols)
        self.behind[ix] = side_last
        self.in_reach[ix] = reach_last

    def _step(self, p: np.ndarray, prev: np.ndarray, reach: np.ndarray, cols: np.ndarray,
              dt: float | None, rows: np.ndarray) -> None:
        """Samples `rows`: their hand points `cols` moved (a small step, taking dt seconds if
        known) from prev to p (m, Q, 3); `reach` (m, Q): which are now within the lid's reach
        (the other points are out of it). A point keeps its side while in reach; one coming
        into reach takes the side its last position out of reach gives."""
        g = self.goal
        rest, limit = float(g.rest_deg), self.limit
        ix = np.ix_(rows, cols)
        angle, n = self.angle[rows], len(rows)
        behind = self.behind[ix]
        enter = reach & ~self.in_reach[ix]
        if enter.any():
            behind[enter] = self._side(prev[enter], angle[np.nonzero(enter)[0]])
        rr, cc = np.nonzero(reach)
        phi_r, back_r = self._polar(p[rr, cc])
        b_r = behind[rr, cc]

        def bounds():
            lo, hi = np.full(n, rest), np.full(n, limit)
            np.maximum.at(lo, rr[b_r], back_r[b_r])
            np.minimum.at(hi, rr[~b_r], phi_r[~b_r])
            return np.minimum(lo, limit), hi

        lo, hi = bounds()
        jam = lo > hi
        if jam.any():
            # the hand is on both sides of the slab (it came in over its edge, or round its
            # top): it cannot turn the lid (in MuJoCo the lid stays, the hand slips past it);
            # the points take the sides their angles give
            jr = jam[rr]
            b_r[jr] = 0.5 * (phi_r[jr] + back_r[jr]) < angle[rr[jr]]
            behind[rr[jr], cc[jr]] = b_r[jr]
            lo, hi = bounds()
            lo[jam] = np.minimum(lo[jam], angle[jam])
            hi[jam] = np.maximum(hi[jam], angle[jam])
        hi = np.maximum(hi, lo)
        pushed = lo > angle + 1e-9
        # a lid the hand lets go of keeps turning: it coasts `coast` degrees further towards
        # its balance (its kinetic energy against the rise of its centre of mass there)
        coast = np.degrees(np.radians(lo - angle) / dt / self.omega0) if dt else np.zeros(n)
        now = np.clip(angle, lo, hi)
        over = (now > g.falls_shut_deg) | (~pushed & (g.falls_shut_deg - now < self.coast[rows]))
        new = np.where(over, hi, np.maximum(lo, rest))
        self.coast[rows] = np.where(pushed, coast, 0.0)
        self._settle(rows, lo, hi, new, over & (hi < limit), new, behind, reach, cols)

    def _chunk(self, polar: tuple, reach: np.ndarray, cols: np.ndarray, dts: np.ndarray | None,
               rows: np.ndarray) -> np.ndarray:
        """See `_rounds` (which of `rows` it did)."""
        return self._rounds(polar, reach, cols, dts, rows)[0]

    def _rounds(self, polar: tuple, reach: np.ndarray, cols: np.ndarray, dts: np.ndarray | None,
                rows: np.ndarray, start: tuple | None = None) -> tuple[np.ndarray, bool]:
        """`_step` over k steps at once for samples `rows` (polar: the points' (phi, back)
        (k, m, Q) and the middle angle (m, Q) of where they were before; reach (k, m, Q);
        durations dts (k,) if known), the same result: the sides of the points (hence what
        pushes and what holds) taken from the lid's angle before the steps, then checked
        against the angles the steps give. Returns which of `rows` it did; the others (where
        that check fails, or where the hand is on both sides of the slab) the caller steps.

        The rows consistent after a round are done: only the others go on (`start`: their
        angles and straddles from the round before, the rounds left), as they would among all.
        Returns (which rows it did, whether the last round had a straddle in any row: the sides
        of a row's points that no event in the steps decides depend on it)."""
        g = self.goal
        rest, limit, fb = float(g.rest_deg), self.limit, g.falls_shut_deg
        k, m = reach.shape[:2]
        ix = np.ix_(rows, cols)
        phi, back, prev_mid0 = polar
        mid = 0.5 * (phi + back)
        prev_mid = np.concatenate([prev_mid0[None], mid[:-1]])
        prev_reach = np.concatenate([self.in_reach[ix][None], reach[:-1]])
        entry = reach & ~prev_reach
        stay = self.behind[ix][None]
        steps = np.arange(k)[:, None, None]
        has_entry = bool(entry.any())
        last_entry = np.maximum.accumulate(np.where(entry, steps, -1), axis=0) if has_entry else None
        none = np.full((1, m, reach.shape[2]), -1)
        row_ix, col_ix = np.arange(m)[None, :, None], np.arange(reach.shape[2])[None, None, :]

        def pick(idx, vals):
            # np.take_along_axis(vals, max(idx, 0), axis=0), without its per-call set-up
            return vals[np.maximum(idx, 0), row_ix, col_ix]

        if has_entry:
            le_ok, le_ix = last_entry >= 0, np.maximum(last_entry, 0)

        def sides(e_val, j_val, jam_at, jam_any):
            """The points' sides before (pre) and after (post) each step's straddle handling:
            each side is the one its latest event gave: entering reach (its angle before the
            step, e_val: its middle short of the lid's angle then), or a straddle (its angle at
            the step, j_val), against the lid's angle then."""
            by_entry = np.where(le_ok, e_val[le_ix, row_ix, col_ix], stay) if has_entry else \
                np.broadcast_to(stay, reach.shape)
            if not jam_any:
                return by_entry, by_entry
            last_jam = np.maximum.accumulate(np.where(jam_at[:, :, None] & reach, steps, -1), axis=0)
            strict = np.concatenate([none, last_jam[:-1]])
            le = last_entry if has_entry else np.full(reach.shape, -1)
            pre = np.where(le >= strict, by_entry, pick(strict, j_val))
            return pre, np.where(last_jam >= le, pick(last_jam, j_val), by_entry)

        back_in = np.where(reach, back, -np.inf)     # the points out of reach neither push nor hold
        phi_in = np.where(reach, phi, np.inf)

        def bounds(side):
            lo = np.minimum(np.maximum(rest, np.where(side, back_in, -np.inf).max(axis=2)), limit)
            hi = np.minimum(limit, np.where(side, np.inf, phi_in).min(axis=2))
            return lo, hi

        angle0 = self.angle[rows]
        coast0 = self.coast[rows]

        zeros = np.zeros(m)
        omega0 = self.omega0

        def run_few(lo, hi, jam_at):
            """`run` for one or two samples: the same operations on Python floats."""
            before, out = np.empty((k, m)), np.empty((k, m))
            los, his, jams = lo.T.tolist(), hi.T.tolist(), jam_at.T.tolist()
            dl = [None] * k if dts is None else dts.tolist()
            angs, coasts = [], []
            for r in range(m):
                ang, coast = float(angle0[r]), float(coast0[r])
                lr, hr, jr = los[r], his[r], jams[r]
                b, o = [], []
                for t in range(k):
                    b.append(ang)
                    lt, ht = lr[t], hr[t]
                    if jr[t]:
                        lt, ht = min(lt, ang), max(ht, ang)
                    ht = max(ht, lt)
                    pushed = lt > ang + 1e-9
                    now = min(max(ang, lt), ht)
                    over = (now > fb) or (not pushed and (fb - now < coast))
                    dt = dl[t]
                    coast = (math.degrees(math.radians(lt - ang) / dt / omega0) if pushed else 0.0) if dt else 0.0
                    ang = ht if over else max(lt, rest)
                    lr[t], hr[t] = lt, ht
                    o.append(ang)
                before[:, r], out[:, r] = b, o
                lo[:, r], hi[:, r] = lr, hr
                angs.append(ang)
                coasts.append(coast)
            return before, out, np.array(angs), np.array(coasts)

        def run(lo, hi, jam_at):
            if m <= FEW_SAMPLES:
                return run_few(lo, hi, jam_at)
            ang, coast = angle0, coast0
            before, out = np.empty((k, m)), np.empty((k, m))
            jam_any = jam_at.any(axis=1)
            for t in range(k):                   # the lid's own state: a few (m,) operations a step
                before[t] = ang
                lt, ht = lo[t], hi[t]
                if jam_any[t]:                   # straddled: the lid stays where it is
                    lt = np.where(jam_at[t], np.minimum(lt, ang), lt)
                    ht = np.where(jam_at[t], np.maximum(ht, ang), ht)
                ht = np.maximum(ht, lt)
                pushed = lt > ang + 1e-9
                now = np.minimum(np.maximum(ang, lt), ht)     # np.clip(ang, lt, ht): lt <= ht
                over = (now > fb) | (~pushed & (fb - now < coast))
                dt = None if dts is None else dts[t]
                coast = np.where(pushed, np.degrees(np.radians(lt - ang) / dt / omega0), 0.0) if dt else zeros
                ang = np.where(over, ht, np.maximum(lt, rest))
                lo[t], hi[t] = lt, ht
                out[t] = ang
            return before, out, ang, coast

        # the sides depend on the angles the steps give and those on the sides: iterate to the
        # one consistent answer (the steps' own order makes it unique)
        if start is None:
            before, jam_at, rounds = np.broadcast_to(angle0, (k, m)), np.zeros((k, m), bool), 6
        else:
            before, jam_at, rounds = start
        jam_any = bool(jam_at.any())
        # the sides the events give under the lid's angles `before` (kept for the next round)
        e_val = (prev_mid < before[:, :, None]) if has_entry else None
        j_val = None
        ok = np.zeros(m, bool)
        for it in range(rounds):
            if jam_any and j_val is None:
                j_val = mid < before[:, :, None]
            pre, post = sides(e_val, j_val, jam_at, jam_any)
            lo, hi = bounds(pre)
            jam_new = lo > hi
            if jam_any:
                lo_j, hi_j = bounds(post)
                lo, hi = np.where(jam_at, lo_j, lo), np.where(jam_at, hi_j, hi)
            before2, out, ang, coast = run(lo, hi, jam_at)
            # consistent where every event (entering reach, straddle) gives the same side under
            # the angles the steps gave
            ok = (jam_new == jam_at).all(axis=0)
            e_val2 = j_val2 = None
            if has_entry:
                e_val2 = prev_mid < before2[:, :, None]
                ok &= ~(entry & (e_val != e_val2)).any(axis=(0, 2))
            if jam_any:
                j_val2 = mid < before2[:, :, None]
                ok &= ~(jam_at[:, :, None] & reach & (j_val != j_val2)).any(axis=(0, 2))
            if ok.all():
                break
            if ok.any() and it < rounds - 1:
                # the consistent rows keep this round's answer in the rounds to come; the others
                # go on alone (from where they are)
                bad = ~ok
                sub_ok, sub_jam = self._rounds((phi[:, bad], back[:, bad], prev_mid0[bad]), reach[:, bad],
                                               cols, dts, rows[bad],
                                               (before2[:, bad], jam_new[:, bad], rounds - it - 1))
                jam_any = bool(jam_at[:, ok].any()) or sub_jam
                # the consistent rows' sides as the last round (among all rows) gives them
                if jam_any and j_val2 is None:
                    j_val2 = mid < before2[:, :, None]
                post = sides(e_val2, j_val2, jam_at, jam_any)[1]
                self._done(rows, ok, lo, hi, ang, out, coast, post, reach, cols)
                ok = ok.copy()
                ok[bad] = sub_ok
                return ok, jam_any
            before, jam_at, e_val, j_val = before2, jam_new, e_val2, j_val2
            jam_any = bool(jam_at.any())
        if ok.any():
            self._done(rows, ok, lo, hi, ang, out, coast, post, reach, cols)
        return ok, jam_any

    def _done(self, rows, ok, lo, hi, ang, out, coast, side, reach, cols) -> None:
        """Write the state of the `ok` ones of samples `rows` after a `_rounds` run."""
        fb, limit = self.goal.falls_shut_deg, self.limit
        r = rows[ok]
        self.coast[r] = coast[ok]
        self._settle(r, lo[:, ok], hi[:, ok], ang[ok], (ang[ok] > fb) & (hi[-1, ok] < limit),
                     out[:, ok].max(axis=0), side[-1][ok], reach[-1][ok], cols)

    def _follow(self, pts, prev, reach, cols, dts, rows=None, polar=None) -> None:
        """Samples `rows` step through pts (k, m, Q, 3) from prev (m, Q, 3): all at once where
        `_chunk` can, else in halves, one by one at the end."""
        if rows is None:
            rows = np.arange(pts.shape[1])
        if polar is None:
            phi, back = self._polar(pts)
            p0, b0 = self._polar(prev)
            polar = (phi, back, 0.5 * (p0 + b0))
        ok = self._chunk(polar, reach, cols, dts, rows)
        if ok.all():
            return
        bad = ~ok
        pts, prev, reach, rows = pts[:, bad], prev[bad], reach[:, bad], rows[bad]
        phi, back, mid0 = polar[0][:, bad], polar[1][:, bad], polar[2][bad]
        k = len(pts)
        if k <= 2:
            for t in range(k):
                self._step(pts[t], pts[t - 1] if t else prev, reach[t], cols,
                           None if dts is None else dts[t], rows)
            return
        h = k // 2
        self._follow(pts[:h], prev, reach[:h], cols, None if dts is None else dts[:h], rows,
                     (phi[:h], back[:h], mid0))
        self._follow(pts[h:], pts[h - 1], reach[h:], cols, None if dts is None else dts[h:], rows,
                     (phi[h:], back[h:], 0.5 * (phi[h - 1] + back[h - 1])))

    def on_path(self, seq: np.ndarray, times: np.ndarray | None = None) -> None:
        """The hand points passed through seq (K, n, P, 3) in order, each point moving straight
        between consecutive entries (seq[0]: where they are now), at `times` (K,) if known."""
        if self.behind is None:
            self.in_reach = self._reach(seq[0])
            phi, back = self._polar(seq[0])
            self.behind = 0.5 * (phi + back) < self.angle[:, None]
        if len(seq) < 2:
            return
        d = seq[1:] - seq[:-1]
        move = _norm3(d)                                                       # (K-1, n, P)
        longest = move.max(axis=(1, 2))
        if longest.max() > SWEEP_CHUNK:
            # long moves in chunks, so that the test below leaves out the points that stay away
            c = np.maximum(1, np.ceil(longest / SWEEP_CHUNK).astype(int))
            pair = np.repeat(np.arange(len(c)), c)
            frac = np.concatenate([np.arange(m) / m for m in c])[:, None, None, None]
            seq = np.concatenate([seq[pair] + frac * d[pair], seq[-1:]])
            if times is not None:
                times = np.concatenate([times[pair] + frac[:, 0, 0, 0] * (times[pair + 1] - times[pair]),
                                        times[-1:]])
            move = _norm3(seq[1:] - seq[:-1])
        out = self._outside(seq)                                               # (K, n, P)
        # a point may enter the lid's reach between two entries only if it is no farther
        # from it than it moves; only those points are followed in small steps
        close = (out[:-1] <= move + 1e-9) | (out[1:] <= move + 1e-9)           # (K-1, n, P)
        near = close.any(axis=1)                                               # (K-1, P)
        busy = near.any(axis=1)
        j, m = 0, len(busy)
        while j < m:
            if not busy[j]:
                j += 1
                continue
            if j > 0 and not busy[j - 1]:   # the hand was away from the lid in between
                self._fall()
                self.in_reach[:] = False
            end = j + int(np.argmin(busy[j:])) if not busy[j:].all() else m
            # the run of moves j..end-1 near the lid, in steps of at most SWEEP_STEP
            cols = np.nonzero(near[j:end].any(axis=0))[0]
            # the step count comes from every sample's moves; the samples none of whose points
            # come near the lid on the way are left out of the following (they only fall)
            ks = np.maximum(1, np.ceil(move[j:end][:, :, cols].max(axis=(1, 2)) / SWEEP_STEP).astype(int))
            rows = np.nonzero(close[j:end][:, :, cols].any(axis=(0, 2)))[0]
            sub = seq[j:end + 1][:, rows][:, :, cols]
            pair = np.repeat(np.arange(end - j), ks)
            frac = np.concatenate([np.arange(1, q + 1) / q for q in ks])[:, None, None, None]
            pts = sub[pair] + frac * (sub[1:] - sub[:-1])[pair]                 # (steps, n, Q, 3)
            dts = None if times is None else np.repeat(np.diff(times[j:end + 1]) / ks, ks)
            g = self.goal
            dx, dz = pts[..., 0] - g.hinge[0], pts[..., 2] - g.hinge[1]
            r = np.hypot(dx, dz)
            reach = (r <= g.length) & (r > 1e-3) & (np.abs(pts[..., 1] - g.center_y) <= g.half_width)
            # the points never within reach on the way need no following (their sides are
            # taken on entering it)
            inside = reach.any(axis=(0, 1))
            if not inside.any():            # the hand passes by the lid without touching
                self._fall()
                self.in_reach[:] = False
                j = end
                continue
            if not inside.all():
                self.in_reach[:, cols[~inside]] = False
                cols, pts, reach, prev0 = cols[inside], pts[:, :, inside], reach[:, :, inside], sub[0][:, inside]
                dx, dz, r = dx[:, :, inside], dz[:, :, inside], r[:, :, inside]
            else:
                prev0 = sub[0]
            if len(rows) < self.n:
                self._fall_rows(np.setdiff1d(np.arange(self.n), rows))
            # the points' angles about the hinge, once for the whole run
            phi, back = self._polar_of(dx, dz, r)
            p0, q0 = self._polar(prev0)
            mid = 0.5 * (phi + back)
            mid0 = 0.5 * (p0 + q0)
            for b0 in range(0, len(pts), SWEEP_BLOCK):
                b1 = min(len(pts), b0 + SWEEP_BLOCK)
                prev, pmid = (prev0, mid0) if b0 == 0 else (pts[b0 - 1], mid[b0 - 1])
                # the samples with no point in reach during the block only fall in it
                hit = reach[b0:b1].any(axis=(0, 2))
                if hit.all():
                    self._follow(pts[b0:b1], prev, reach[b0:b1], cols, None if dts is None else dts[b0:b1],
                                 rows, (phi[b0:b1], back[b0:b1], pmid))
                    continue
                self._fall_rows(rows[~hit])
                if hit.any():
                    self._follow(pts[b0:b1, hit], prev[hit], reach[b0:b1, hit], cols,
                                 None if dts is None else dts[b0:b1], rows[hit],
                                 (phi[b0:b1, hit], back[b0:b1, hit], pmid[hit]))
            self.in_reach[:, np.setdiff1d(np.arange(self.in_reach.shape[1]), cols)] = False
            j = end
        if not busy[-1]:
            self._fall()
            self.in_reach[:] = False

    def finish(self, world):
        """Judge each lid's end angle: closed, or never pushed, short of its balance, stopped by an
        obstacle, or resting on the hand."""
        g = self.goal
        a = self.angle
        self.ok = a >= g.closed_deg
        self.kf = np.where(self.ok, self.closed_at, self.contact_at)
        self.value = a.copy()
        never = ~self.ok & ~self.touched
        self.code[never] = 1
        short = ~self.ok & self.touched & (a <= g.falls_shut_deg)
        self.code[short], self.value[short] = 2, self.max_angle[short]
        stopped = ~self.ok & self.touched & (a > g.falls_shut_deg) & ~self.held
        self.code[stopped] = 3
        held = ~self.ok & self.touched & (a > g.falls_shut_deg) & self.held
        self.code[held] = 4


def obstacle_aabb(o: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-extents of an axis-aligned box around a (rotated) box or cylinder."""
    rot = quat_matrix(o.quat)
    local = np.array(o.size if o.kind == "box" else (o.size[0], o.size[0], o.size[1]), float)
    return np.array(o.pos, float), np.abs(rot) @ local


def lid_limit_deg(goal: LidGoal, obstacles: Sequence[SceneObject], grid: int = 9) -> float:
    """The angle (degrees past upright) at which the turning lid first meets an obstacle, 90 if
    none is in its way: the smallest angle of an obstacle point (a grid over each obstacle's
    bounding box in the x-z plane) within the lid's reach and width on its closing side."""
    limit = 90.0
    hx, hz = goal.hinge
    for o in obstacles:
        if not o.collides:
            continue
        c, h = obstacle_aabb(o)
        if abs(c[1] - goal.center_y) > h[1] + goal.half_width:
            continue
        xs = np.linspace(c[0] - h[0], c[0] + h[0], grid) - hx
        zs = np.linspace(c[2] - h[2], c[2] + h[2], grid) - hz
        dx, dz = np.meshgrid(xs, zs)
        inside = (dx >= 0) & (dz >= 0) & (np.hypot(dx, dz) <= goal.length)
        if inside.any():
            limit = min(limit, float(np.degrees(np.arctan2(dx[inside], dz[inside])).min()))
    return limit


register_goal_checker("close_lid", LidChecker)
