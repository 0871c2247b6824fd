"""A proof of clearance that lets most collision checks skip MuJoCo: sound, never a guess.

Why: after the compiled IK (ckf.chain_ik), MuJoCo's collision test was ~60 % of a robustness
evaluation's CPU (issue 13): ~8 us a check, ~4,000 checks per re-evaluated edit, and 98 % of
them found no contact. MuJoCo's broad phase tests bounding spheres; the arm's links sit inside
the table's 0.8 m sphere and the hand's fingers inside each other's, so the narrow phase (convex
mesh distance) ran on ~27 pairs per free pose.

`Clearance.checker(qpos)`'s free(q) answers True only when, at arm angles q, every geom pair MuJoCo's collision
pass could test is provably farther apart than the pair's contact margin plus `ALLOWANCE`:

- the pairs are MuJoCo's own (contype/conaffinity, same-weld and parent-child filtering,
  <exclude>s, explicit <pair>s), a superset of what a MuJoCo version may filter further;
- each geom is bounded by its oriented box (MuJoCo's geom_aabb in the geom frame, which holds a
  mesh's vertices, hence its convex hull, and a primitive exactly); a plane is its half-space;
- a pair counts as apart when a separating axis (15 for two boxes) proves a gap, checked after a
  bounding-sphere test that settles most pairs in a few flops;
- a pair whose relative pose does not depend on the arm's angles (two fingers of the hand, two
  bodies of the world) is measured once per configuration of the other joints, with MuJoCo's
  mj_geomDistance, and dropped when it keeps its gap; a pair of arm geoms whose relative pose
  depends on one or two joints is measured on a grid over those joints' planning bounds, with a
  Lipschitz bound per cell, and dropped when it keeps its gap everywhere (then only poses inside
  the bounds are proved);
- the pairs are tested in three levels, each only where the one above is not proved apart: a
  fixed geom against a box around each half of the arm, group boxes (per chain body and per
  finger), member pairs;
- a free point of a motion also proves the points within its reach: as far as every pair's
  distance can shrink at its joints' rates (~a third of an edit's motion points need no test);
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

import itertools
import os

import numpy as np

#: metres every pair must keep beyond its contact margin: covers rounding between this forward
#: kinematics and MuJoCo's (~1e-12 m) and MuJoCo's convex-collision tolerance (1e-6 m) many times
ALLOWANCE = 1e-4

_PLANE, _HFIELD, _SDF = 0, 1, 8
#: tables kept per model (one per configuration of the non-arm joints: the hand open, closed)
_MAX_TABLES = 8
#: radians beyond the planning bounds that _never_near's grid covers and the kernel accepts
#: (an interpolated motion point may round past a bound)
_SLACK = 1e-6
#: Clearance._never_near's results, per process
_NEVER_NEAR: dict[tuple, bool] = {}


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

    def __init__(self, model, qpos_adr, chain, lower, upper):
        import mujoco

        m = model
        if m.nflex:
            raise Unsupported("the model has flexes")
        self.model = m
        self._data = mujoco.MjData(m)  # private: building the tables leaves the caller's data alone
        self._proof_data = mujoco.MjData(m)
        self.qpos_adr = [int(a) for a in qpos_adr]
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self._chain_bodies = tuple(chain.bodies)  # the tool site's chain, row by row
        self._chain_row = {body: k for k, body in enumerate(chain.bodies)}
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
        self._current: list = [None]  # the tables: (geoms, world, pairs, groups, eager, context, blocks, supers)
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
                body = self._chain_bodies[k]
                bmat = d.xmat[body].reshape(3, 3)
                geoms[i, 1:4] = bmat.T @ (wc - d.xpos[body])
                geoms[i, 4:13] = (bmat.T @ rot).ravel()
                speeds[i] = self._speeds(k, float(np.linalg.norm(geoms[i, 1:4])) + world[i, 15])
        rows = []
        relied: set[int] = set()  # joints whose bounds a pair left out relies on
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
            if la >= 0 and lb >= 0 and self._never_near(a, b, geoms[ia], geoms[ib], gap, rate, qpos):
                relied.update(j for j in range(6) if rate[j] > 0)
                continue
            rows.append((ia, ib, gap, *rate))
        geoms, world, pairs, groups, eager, blocks, supers = self._group(geoms, world, rows)
        context = np.array([(a, qpos[a]) for a in self.context_adr], float).reshape(-1, 2)
        domain = np.array([(j, self.lower[j] - _SLACK, self.upper[j] + _SLACK) for j in sorted(relied)],
                          float).reshape(-1, 3)
        return tuple(np.ascontiguousarray(x) for x in (geoms, world, pairs, groups, eager, context, blocks, supers,
                                                       domain))

    def _never_near(self, a: int, b: int, row_a: np.ndarray, row_b: np.ndarray, gap: float, rate: np.ndarray,
                    qpos: np.ndarray) -> bool:
        """Whether two geoms of the arm whose relative pose depends on one or two joints (rate > 0)
        keep their gap at every angle of those joints within the planning bounds: MuJoCo's
        distance at the centre of each cell of a grid over them, less what the cell allows the
        distance to shrink (each joint's rate times half the cell's width). Such a pair (the
        wrist's link 4 and the palm, whose boxes overlap while the meshes stay 4 cm apart) is
        then left out of the proof for every pose inside the bounds. Results are kept per process
        by the geoms' shapes and the chain: the same arm in every scene is measured once."""
        import mujoco

        joints = [j for j in range(6) if rate[j] > 0]
        if not 1 <= len(joints) <= 2:
            return False
        m = self.model
        key = (self._shape(a, row_a), self._shape(b, row_b), tuple(joints), rate.tobytes(), self.chain.tobytes(),
               self.lower.tobytes(), self.upper.tobytes())
        hit = _NEVER_NEAR.get(key)
        if hit is not None:
            return hit
        cells = 256 if len(joints) == 1 else 40
        lo = {j: self.lower[j] - _SLACK for j in joints}
        width = {j: (self.upper[j] + _SLACK - lo[j]) / cells for j in joints}
        need = gap + sum(rate[j] * width[j] / 2 for j in joints) * (1.0 + 1e-9) + 1e-9
        d = self._proof_data
        d.qpos[:] = qpos
        adr = {j: self.qpos_adr[j] for j in joints}
        fromto = np.zeros(6)
        ok = True
        for cell in itertools.product(*[range(cells)] * len(joints)):
            for j, c in zip(joints, cell):
                d.qpos[adr[j]] = lo[j] + (c + 0.5) * width[j]
            mujoco.mj_kinematics(m, d)
            if not mujoco.mj_geomDistance(m, d, a, b, need + 0.01, fromto) > need:
                ok = False
                break
        if len(_NEVER_NEAR) > 4096:
            _NEVER_NEAR.clear()
        _NEVER_NEAR[key] = ok
        return ok

    def _shape(self, g: int, row: np.ndarray) -> bytes:
        """What decides a geom's shape and its place on its chain body (for _never_near's memo)."""
        import hashlib

        m = self.model
        h = hashlib.sha1(np.array([m.geom_type[g]], np.int64).tobytes() + m.geom_size[g].tobytes()
                         + m.geom_aabb[g].tobytes() + row[:13].tobytes())
        if int(m.geom_type[g]) == 7:  # mesh: its vertices (the convex hull MuJoCo collides)
            mesh = int(m.geom_dataid[g])
            v0 = int(m.mesh_vertadr[mesh])
            h.update(m.mesh_vert[v0:v0 + int(m.mesh_vertnum[mesh])].tobytes())
        return h.digest()

    def _group(self, geoms: np.ndarray, world: np.ndarray, rows: list[tuple]) -> tuple:
        """A box around the geoms of each moving chain body, and one around each of its branches
        (a finger: its knuckle and tip), a fixed geom its own group; and the member pairs ordered
        by their pair of groups: a pose tests group pairs, and a group pair's members only when
        the groups are not proved apart (a member box lies inside its group's box; the group pair
        keeps the largest member gap and speeds, so a group pair's proof is each member's)."""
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
        groups, blocks, supers, geoms, world = self._blocks(groups, eager, geoms, world)
        return (geoms, world, np.array(pairs, float).reshape(-1, 9), groups, np.array(eager, np.int64), blocks,
                supers)

    def _blocks(self, groups: list[tuple], eager: list[int], geoms: np.ndarray, world: np.ndarray) -> tuple:
        """A third level: the moving groups split in two along the chain (the upper arm, and the
        wrist with the hand), each with a world box drawn around its groups' boxes at every pose; a
        fixed geom is tested against those two boxes before its ~10 group pairs (a block), so an
        obstacle away from the arm costs two tests. Pairs of two moving groups form blocks of their
        own, tested group by group."""
        joint_rows = [r for r in range(len(self.chain)) if self.chain[r, 13] >= 0]
        split = joint_rows[len(joint_rows) // 2] if joint_rows else 0
        moving = set(eager)
        side = {g: int(geoms[g, 0] >= split) for g in eager}
        n = len(geoms)
        blocks_of: dict[tuple[int, int], list[tuple]] = {}
        for gp in groups:
            ga, gb = int(gp[0]), int(gp[1])
            if ga in moving and gb in moving:
                key = (-1, -1)
            else:
                fixed, mover = (gb, ga) if ga in moving else (ga, gb)
                key = (fixed, side[mover]) if mover in moving else (-1, -1)
            blocks_of.setdefault(key, []).append(gp)
        members = [sorted(g for g in eager if side[g] == sd) for sd in (0, 1)]
        width = max(len(m) for m in members) + 2
        supers = np.full((2, width), -1, np.int64)
        extra_g = np.zeros((2, geoms.shape[1]))
        extra_w = np.zeros((2, world.shape[1]))
        for sd in (0, 1):
            supers[sd, 0], supers[sd, 1] = n + sd, len(members[sd])
            supers[sd, 2:2 + len(members[sd])] = members[sd]
            extra_g[sd, 0] = -2  # not a geom's box, not placed as one: drawn around its members each pose
            extra_w[sd, 3:12] = np.eye(3).ravel()
        ordered, blocks = [], []
        for (fixed, sd), gps in sorted(blocks_of.items()):
            start = len(ordered)
            ordered.extend(gps)
            arr = np.array(gps, float).reshape(-1, 11)
            usable = fixed >= 0 and supers[sd, 1] > 0
            blocks.append((fixed if usable else -1, sd if usable else -1, float(arr[:, 2].max()),
                           *arr[:, 3:9].max(axis=0), start, len(ordered)))
        return (np.array(ordered, float).reshape(-1, 11), np.array(blocks, float).reshape(-1, 11), supers,
                np.vstack([geoms, extra_g]), np.vstack([world, extra_w]))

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
        """The tables (geoms, world, pairs, groups, eager, context, blocks, supers, domain) for qpos's
        values of the non-arm joints (built on first use)."""
        key = qpos[self._context_index].tobytes()
        tables = self._tables.get(key)
        if tables is None:
            if len(self._tables) >= _MAX_TABLES:  # fingers a simulation left anywhere: do not hoard
                self._tables.clear()
            tables = self._tables[key] = self._build(qpos)
        return tables

    def _switch(self, qpos: np.ndarray) -> None:
        self._current[0] = self.tables_for(qpos)

    # -- the test ----------------------------------------------------------------------------
    def checker(self, qpos: np.ndarray):
        """free(q) -> bool for the MjData whose qpos array this is (read for the non-arm joints);
        q: the six arm angles, a C-contiguous float64 array."""
        certify, cur, stale, ok, chain = self._certify, self._current, self._stale, self._free, self.chain

        def free(q) -> bool:
            if cur[0] is None:
                self._switch(qpos)
            r = certify(q, qpos, chain, cur[0])
            if r == stale:
                self._switch(qpos)
                r = certify(q, qpos, chain, cur[0])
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
                k, count = kmotion(a, b, segment, start, qpos, chain, cur[0], out, covered)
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
    kernel.certify(np.zeros(6), np.zeros(9), chain, empty_tables())
    kernel.motion(np.zeros(6), np.ones(6), 0.5, 0, np.zeros(9), chain, empty_tables(), np.empty(6),
                  np.zeros(8, np.uint8))
    kernel.motion_order(3)  # (also called alone: the planner's reference motion check without the proof)


def empty_tables() -> tuple:
    """Tables of a model with nothing to test, typed as real ones (for warming the kernels)."""
    return (np.zeros((1, 18)), np.zeros((1, 17)), np.zeros((0, 9)), np.zeros((0, 11)), np.zeros(0, np.int64),
            np.zeros((0, 2)), np.zeros((0, 11)), np.zeros((0, 3), np.int64), np.zeros((0, 3)))
