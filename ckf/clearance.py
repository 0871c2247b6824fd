"""A proof of clearance that lets most collision checks skip MuJoCo: sound, never a guess.

Why: after the compiled IK (ckf.chain_ik), MuJoCo's collision test was ~60 % of a robustness
evaluation's CPU (issue 13): ~8 us a check, ~4,000 checks per re-evaluated edit, and 98 % of
them found no contact. MuJoCo's broad phase tests bounding spheres; the arm's links sit inside
the table's 0.8 m sphere and the hand's fingers inside each other's, so the narrow phase (convex
mesh distance) ran on ~27 pairs per free pose.

`Clearance.free(q)` answers True only when, at arm angles q, every geom pair MuJoCo's collision
pass could test is provably farther apart than the pair's contact margin plus `ALLOWANCE`:

- the pairs are MuJoCo's own (contype/conaffinity, same-weld and parent-child filtering,
  <exclude>s, explicit <pair>s), a superset of what a MuJoCo version may filter further;
- each geom is bounded by its oriented box (MuJoCo's geom_aabb in the geom frame, which holds a
  mesh's vertices, hence its convex hull, and a primitive exactly); a plane is its half-space;
- a pair counts as apart when a separating axis (15 for two boxes) proves a gap, checked after a
  bounding-sphere test that settles most pairs in a few flops;
- a pair whose relative pose does not depend on the arm's angles (two fingers of the hand, two
  bodies of the world) is measured once per configuration of the other joints, with MuJoCo's
  mj_geomDistance, and dropped when it keeps its gap;
- everything the boxes depend on besides the arm's angles (the fingers' angles, any other joint)
  is recorded with the tables and compared on every call; when it changed, the tables are
  rebuilt for the new values (a hand open and closed: two tables, each built once).

When `free(q)` answers False the caller runs MuJoCo's check as before, so a plan's outcome is that
of MuJoCo alone, bit for bit (tests/test_clearance.py checks the soundness on random and planned
configurations of every task, and the 30 x 15 robustness tables are unchanged). What the proof
skips is a check MuJoCo would have answered "no contact"; the planners still count it as a check,
so check budgets mean what they meant.

The forward kinematics is the chain's (ckf.chain_ik.Chain: world to the tool site), with every
other arm body (the fingers) carried along rigidly from its nearest chain body.
"""

from __future__ import annotations

import os

import numpy as np

#: metres every pair must keep beyond its contact margin: covers rounding between this forward
#: kinematics and MuJoCo's (~1e-12 m) and MuJoCo's convex-collision tolerance (1e-6 m) many times
ALLOWANCE = 1e-4

_PLANE, _HFIELD, _SDF = 0, 1, 8
#: tables kept per model (one per configuration of the non-arm joints: the hand open, closed)
_MAX_TABLES = 8


class Unsupported(Exception):
    """The model has something the proof does not cover (flex, height field, SDF or mocap geoms
    that can collide): the caller keeps MuJoCo's check for every configuration."""


def enabled() -> bool:
    """CKF_CLEARANCE=off disables the proof (benchmarks compare with it off; results are the same)."""
    return os.environ.get("CKF_CLEARANCE", "on").lower() not in ("off", "0", "false", "no")


def _candidate_pairs(model) -> list[tuple[int, int, float]]:
    """(geom a, geom b, contact margin) of every pair MuJoCo's collision pass may test."""
    import mujoco

    m = model
    weld, parent = m.body_weldid, m.body_parentid
    filterparent = not (m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    override = bool(m.opt.enableflags & mujoco.mjtEnableBit.mjENBL_OVERRIDE)
    excluded = {int(s) for s in m.exclude_signature}
    collides = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    pairs: dict[tuple[int, int], float] = {}
    for i, a in enumerate(collides):
        for b in collides[i + 1:]:
            if not (m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a]):
                continue
            ba, bb = int(m.geom_bodyid[a]), int(m.geom_bodyid[b])
            wa, wb = int(weld[ba]), int(weld[bb])
            if wa == wb:
                continue
            if filterparent and wa != 0 and wb != 0 and (wa == weld[parent[wb]] or wb == weld[parent[wa]]):
                continue
            if (min(ba, bb) << 16) + max(ba, bb) in excluded:
                continue
            # the sum covers a max-of-margins rule as well; an override replaces both
            margin = 2 * float(m.opt.o_margin) if override else float(m.geom_margin[a] + m.geom_margin[b])
            pairs[(a, b)] = margin
    for p in range(m.npair):  # explicit pairs are tested as given, with their own margin
        a, b = sorted((int(m.pair_geom1[p]), int(m.pair_geom2[p])))
        margin = float(m.opt.o_margin) if override else float(m.pair_margin[p])
        pairs[(a, b)] = max(pairs.get((a, b), 0.0), margin)
    return [(a, b, mg) for (a, b), mg in pairs.items()]


class Clearance:
    """The proof for one compiled model; `free(q)` is the per-configuration test."""

    def __init__(self, model, qpos_adr, chain, site_id: int):
        import mujoco

        m = model
        if m.nflex:
            raise Unsupported("the model has flexes")
        self.model = m
        self._data = mujoco.MjData(m)  # private: building the tables leaves the caller's data alone
        self.qpos_adr = [int(a) for a in qpos_adr]
        bodies = []
        b = int(m.site_bodyid[site_id])
        while b != 0:
            bodies.append(b)
            b = int(m.body_parentid[b])
        bodies.reverse()
        self._chain_row = {body: k for k, body in enumerate(bodies)}
        self.chain = np.ascontiguousarray(np.column_stack([
            chain.body_pos, chain.body_quat, chain.jnt_axis, chain.jnt_pos, chain.joint.astype(float),
            [chain.qpos0[j] if j >= 0 else 0.0 for j in chain.joint]]), float)
        first_moving = min(k for k, j in enumerate(chain.joint) if j >= 0)
        self.pairs_all = _candidate_pairs(m)
        geoms = sorted({g for a, b, _ in self.pairs_all for g in (a, b)})
        for g in geoms:
            if int(m.geom_type[g]) in (_HFIELD, _SDF):
                raise Unsupported(f"geom {m.geom(g).name!r} is a height field or SDF")
            if int(m.body_mocapid[m.body_rootid[m.geom_bodyid[g]]]) >= 0:
                raise Unsupported(f"geom {m.geom(g).name!r} moves with a mocap body")
        self.geoms = geoms
        self._row = {g: i for i, g in enumerate(geoms)}
        # the chain body each geom moves with (-1: its pose does not depend on the arm's angles)
        self.link = []
        # and the branch it hangs from: the chain body itself, or the child subtree (a finger) it is in
        self.branch = []
        for g in geoms:
            b = int(m.geom_bodyid[g])
            branch = b
            while b != 0 and b not in self._chain_row:
                branch = b
                b = int(m.body_parentid[b])
            k = self._chain_row.get(b, -1)
            self.link.append(k if k >= first_moving else -1)
            self.branch.append(b if branch == b else branch)
        arm = set(self.qpos_adr)
        self.context_adr = [a for a in range(m.nq) if a not in arm]
        c = self.context_adr
        self._context_index = (slice(c[0], c[-1] + 1) if c and c == list(range(c[0], c[-1] + 1))
                               else np.array(c, dtype=np.int64))
        self._tables: dict[bytes, tuple] = {}
        self._current: list = [None] * 6  # geoms, world, pairs, groups, eager, context
        from ckf import _clearance_kernel as kernel

        self._certify = kernel.certify
        self._stale = kernel.STALE
        self._free = kernel.FREE

    # -- tables ------------------------------------------------------------------------------
    def _build(self, qpos: np.ndarray) -> tuple:
        """The geom, world, pair and context tables for qpos's values of the non-arm joints."""
        import mujoco

        m, d = self.model, self._data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        n = len(self.geoms)
        geoms = np.zeros((n, 18))
        speeds = np.zeros((n, 6))  # per geom and arm joint: m/rad (zero for the joints it does not follow)
        world = np.zeros((n, 17))
        for i, g in enumerate(self.geoms):
            centre, half = m.geom_aabb[g][:3], m.geom_aabb[g][3:]
            rot = d.geom_xmat[g].reshape(3, 3)
            wc = d.geom_xpos[g] + rot @ centre
            plane = int(m.geom_type[g]) == _PLANE
            world[i, :3] = d.geom_xpos[g] if plane else wc
            world[i, 3:12] = rot.ravel()
            world[i, 12:15] = half
            world[i, 15] = float(np.linalg.norm(half))
            world[i, 16] = 1.0 if plane else 0.0
            k = self.link[i]
            geoms[i, 0] = k
            geoms[i, 13:18] = world[i, 12:17]
            if k >= 0:
                if plane:
                    raise Unsupported(f"plane {m.geom(g).name!r} moves with the arm")
                body = [b for b, row in self._chain_row.items() if row == k][0]
                bmat = d.xmat[body].reshape(3, 3)
                geoms[i, 1:4] = bmat.T @ (wc - d.xpos[body])
                geoms[i, 4:13] = (bmat.T @ rot).ravel()
                speeds[i] = self._speeds(k, float(np.linalg.norm(geoms[i, 1:4])) + world[i, 15])
        rows = []
        for a, b, margin in self.pairs_all:
            ia, ib = self._row[a], self._row[b]
            gap = margin + ALLOWANCE
            if self.link[ia] == self.link[ib]:
                # rigid relative to each other: measured once for these joint values
                fromto = np.zeros(6)
                if mujoco.mj_geomDistance(m, d, a, b, gap + 0.01, fromto) > gap:
                    continue
            # how fast the pair's distance can shrink: the joints that move one box relative to the
            # other, with the speed of the box farther down the chain (the other holds still in
            # its own frame; a fixed geom does not move at all)
            la, lb = self.link[ia], self.link[ib]
            outer = ib if lb > la else ia
            first_row = min(la, lb)  # joints up to this row move both boxes alike
            rate = speeds[outer].copy()
            for r in range(first_row + 1):
                j = int(self.chain[r, 13])
                if j >= 0 and first_row >= 0:
                    rate[j] = 0.0
            rows.append((ia, ib, gap, *rate))
        geoms, world, pairs, groups, eager = self._group(geoms, world, rows)
        context = np.array([(a, qpos[a]) for a in self.context_adr], float).reshape(-1, 2)
        return tuple(np.ascontiguousarray(x) for x in (geoms, world, pairs, groups, eager, context))

    def _group(self, geoms: np.ndarray, world: np.ndarray, rows: list[tuple]) -> tuple:
        """A box around the geoms of each moving chain body, and one around each of its branches
        (a finger: its knuckle and tip), a fixed geom its own group; and the member pairs ordered
        by their pair of groups: a pose tests the ~70 group pairs instead of the ~220 geom pairs, and a group pair's members only when the groups are not proved apart
        (a member box lies inside its group's box; the group pair keeps the largest member gap and
        speeds, so a group pair's proof is each member's)."""
        n = len(geoms)
        members: dict[tuple[int, int], list[int]] = {}
        for i, k in enumerate(self.link):
            if k >= 0:
                members.setdefault((k, self.branch[i]), []).append(i)
        group_of = {i: i for i in range(n)}
        extra_g, extra_w = [], []
        for (k, _), idx in sorted(members.items()):
            if len(idx) == 1:
                continue
            corners = []
            for i in idx:
                axes = geoms[i, 4:13].reshape(3, 3)
                for sx in (-1, 1):
                    for sy in (-1, 1):
                        for sz in (-1, 1):
                            corners.append(geoms[i, 1:4] + axes @ (np.array([sx, sy, sz]) * geoms[i, 13:16]))
            corners = np.array(corners)
            lo, hi = corners.min(axis=0), corners.max(axis=0)
            half = (hi - lo) / 2 * (1.0 + 1e-9) + 1e-12  # (rounding: never smaller than the members)
            row = np.zeros(18)
            row[0], row[1:4], row[4:13], row[13:16] = k, (lo + hi) / 2, np.eye(3).ravel(), half
            row[16] = float(np.linalg.norm(half))
            w = np.zeros(17)
            w[12:15], w[15] = half, row[16]
            for i in idx:
                group_of[i] = n + len(extra_g)
            extra_g.append(row)
            extra_w.append(w)
        by_group: dict[tuple[int, int], list[tuple]] = {}
        for r in rows:
            ga, gb = sorted((group_of[int(r[0])], group_of[int(r[1])]))
            by_group.setdefault((ga, gb), []).append(r)
        pairs, groups = [], []
        for (ga, gb), rs in sorted(by_group.items()):
            start = len(pairs)
            pairs.extend(rs)
            rates = np.max(np.array([r[3:9] for r in rs]), axis=0)
            groups.append((ga, gb, max(r[2] for r in rs), *rates, start, len(pairs)))
        eager = sorted({group_of[i] for i, k in enumerate(self.link) if k >= 0})
        geoms = np.vstack([geoms] + extra_g) if extra_g else geoms
        world = np.vstack([world] + extra_w) if extra_w else world
        return (geoms, world, np.array(pairs, float).reshape(-1, 9), np.array(groups, float).reshape(-1, 11),
                np.array(eager, np.int64))

    def _speeds(self, row: int, reach: float) -> np.ndarray:
        """Per arm joint, a bound on how fast (m/rad) a point within `reach` of chain body `row`'s
        origin moves when that joint turns: its distance from the joint's anchor, bounded by the
        anchor's offset in its body plus the lengths of the body offsets down to `row`."""
        c = self.chain
        out = np.zeros(6)
        for r in range(row + 1):
            j = int(c[r, 13])
            if j >= 0:
                out[j] = (float(np.linalg.norm(c[r, 10:13])) + sum(float(np.linalg.norm(c[x, 0:3]))
                                                                  for x in range(r + 1, row + 1)) + reach)
        return out * (1.0 + 1e-9)  # rounding of the sums: never below the bound

    def tables_for(self, qpos: np.ndarray) -> tuple:
        """The tables (geoms, world, pairs, groups, eager, context) for qpos's values of the non-arm
        joints (built on first use)."""
        key = qpos[self._context_index].tobytes()
        tables = self._tables.get(key)
        if tables is None:
            if len(self._tables) >= _MAX_TABLES:  # fingers a simulation left anywhere: do not hoard
                self._tables.clear()
            tables = self._tables[key] = self._build(qpos)
        return tables

    def _switch(self, qpos: np.ndarray) -> None:
        self._current[:] = self.tables_for(qpos)

    # -- the test ----------------------------------------------------------------------------
    def checker(self, qpos: np.ndarray):
        """free(q) -> bool for the MjData whose qpos array this is (read for the non-arm joints);
        q: the six arm angles, a C-contiguous float64 array."""
        certify, cur, stale, ok, chain = self._certify, self._current, self._stale, self._free, self.chain

        def free(q) -> bool:
            if cur[0] is None:
                self._switch(qpos)
            r = certify(q, qpos, chain, cur[0], cur[1], cur[2], cur[3], cur[4], cur[5])
            if r == stale:
                self._switch(qpos)
                r = certify(q, qpos, chain, cur[0], cur[1], cur[2], cur[3], cur[4], cur[5])
            return r == ok

        return free

    def motion_checker(self, qpos: np.ndarray, segment: float, contact):
        """motion(a, b) -> (free, checks): OMPL's discrete motion check of a -> b (b first, then the
        interior points midpoints first, a assumed valid; see _clearance_kernel.motion), every
        point proved free here or decided by contact(q) -> bool (MuJoCo's check of one
        configuration, which may write the arm's angles into this qpos); checks = the points
        examined, as OMPL would have checked them, up to the first in contact."""
        from ckf import _clearance_kernel as kernel

        kmotion, cur, chain = kernel.motion, self._current, self.chain
        out = np.empty(6)
        covered = np.zeros(4096, np.uint8)  # longer motions (> 4095 points) are tested point by point
        segment = float(segment)

        def motion(a, b) -> tuple[bool, int]:
            start = 0
            while True:
                if cur[0] is None:
                    self._switch(qpos)
                k, count = kmotion(a, b, segment, start, qpos, chain, cur[0], cur[1], cur[2], cur[3], cur[4], cur[5],
                                   out, covered)
                if k == -2:
                    self._switch(qpos)
                    continue
                if k == -1:
                    return True, count
                if contact(out):
                    return False, k + 1
                start = k + 1

        return motion


def warm() -> None:
    """Load (or compile) the kernel with the argument types the real calls use."""
    from ckf import _clearance_kernel as kernel

    chain = np.zeros((1, 15))
    chain[0, 3] = 1.0
    chain[0, 13] = 0.0
    geoms = np.zeros((1, 18))
    world = np.zeros((1, 17))
    tables = (geoms, world, np.zeros((0, 9)), np.zeros((0, 11)), np.zeros(0, np.int64), np.zeros((0, 2)))
    kernel.certify(np.zeros(6), np.zeros(9), chain, *tables)
    kernel.motion(np.zeros(6), np.ones(6), 0.5, 0, np.zeros(9), chain, *tables, np.empty(6), np.zeros(8, np.uint8))
