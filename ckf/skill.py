"""The c-keyframe skill model: oriented box position constraints with one hand pose each.

A c-keyframe (Kurenkov et al., Sec. III) is a box-shaped constraint on the end-effector
position, one end-effector orientation and a hand state. A skill is an ordered list of them.
Everything here is plain data plus geometry; it knows nothing of robots, planners or studies.

Conventions: metres, world frame; quaternions are w-x-y-z (MuJoCo's order); boxes are given by
centre, rotation (box frame -> world) and half-extents along the box's own x, y, z axes.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

SCHEMA = "ckf.skill"
SCHEMA_VERSION = 1
HAND_STATES = ("open", "closed")
PROVENANCE_KINDS = ("learned", "created", "edited")

#: A half-extent above this (a box over 4 m across) is no constraint a person meant to teach.
MAX_HALF_EXTENT = 2.0
#: A centre farther than this from the world origin is outside any scene this platform builds.
MAX_CENTER_DISTANCE = 10.0
#: Quaternions whose norm is within this of 1 are normalised silently; others are rejected.
QUAT_NORM_TOLERANCE = 0.05


class SkillFormatError(ValueError):
    """Bad skill data: says where (file), which field, what is wrong and how to fix it."""

    def __init__(self, where: str, field: str, problem: str, fix: str):
        self.where, self.field, self.problem, self.fix = where, field, problem, fix
        super().__init__(f"{where}: field '{field}': {problem}. Fix: {fix}")


def _vector(value: Any, n: int, where: str, field: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SkillFormatError(where, field, f"expected {n} numbers, got {value!r}",
                               f"write a list of {n} numbers") from None
    if arr.shape != (n,):
        raise SkillFormatError(where, field, f"expected {n} numbers, got shape {arr.shape}",
                               f"write a list of exactly {n} numbers")
    if not np.all(np.isfinite(arr)):
        raise SkillFormatError(where, field, f"contains NaN or infinity: {arr.tolist()}",
                               "replace it with finite numbers")
    return arr


def _unit_quaternion(value: Any, where: str, field: str) -> np.ndarray:
    q = _vector(value, 4, where, field)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise SkillFormatError(
            where, field, f"quaternion has length {norm:.4g}, far from 1",
            "give a unit quaternion in w-x-y-z order, e.g. [1, 0, 0, 0] for no rotation")
    # leave already-unit quaternions bit for bit as they are, so JSON round trips are exact
    return q if abs(norm - 1.0) < 1e-12 else q / norm


def _frozen(arr: np.ndarray) -> np.ndarray:
    # A private float copy. Not marked read-only: scipy's Cython routines reject read-only
    # buffers (Rotation.apply(kf.center) would fail). Change keyframes with `replace`.
    return np.array(arr, dtype=float)


@dataclasses.dataclass(frozen=True, eq=False)
class CKeyframe:
    """One constrained keyframe: an oriented box for the position, one orientation, a hand state."""

    center: np.ndarray
    rotation: np.ndarray
    half_extents: np.ndarray
    orientation: np.ndarray
    hand: str = "open"

    def __post_init__(self) -> None:
        self.validate("CKeyframe")

    def validate(self, where: str, prefix: str = "") -> None:
        c = _vector(self.center, 3, where, prefix + "center")
        if np.linalg.norm(c) > MAX_CENTER_DISTANCE:
            raise SkillFormatError(where, prefix + "center",
                                   f"{c.tolist()} is over {MAX_CENTER_DISTANCE} m from the origin",
                                   "give the box centre in metres in the world frame")
        h = _vector(self.half_extents, 3, where, prefix + "half_extents")
        if np.any(h <= 0):
            raise SkillFormatError(where, prefix + "half_extents",
                                   f"sizes must be positive, got {h.tolist()}",
                                   "give half-extents in metres, each greater than 0")
        if np.any(h > MAX_HALF_EXTENT):
            raise SkillFormatError(where, prefix + "half_extents",
                                   f"{h.tolist()} is absurdly large (over {MAX_HALF_EXTENT} m)",
                                   "give half-extents in metres (half the box's side), not cm or mm")
        r = _unit_quaternion(self.rotation, where, prefix + "rotation")
        o = _unit_quaternion(self.orientation, where, prefix + "orientation")
        if self.hand not in HAND_STATES:
            raise SkillFormatError(where, prefix + "hand", f"unknown hand state {self.hand!r}",
                                   "write \"open\" or \"closed\"")
        object.__setattr__(self, "center", _frozen(c))
        object.__setattr__(self, "half_extents", _frozen(h))
        object.__setattr__(self, "rotation", _frozen(r))
        object.__setattr__(self, "orientation", _frozen(o))

    # -- geometry -------------------------------------------------------------------------
    @property
    def rotation_matrix(self) -> np.ndarray:
        """Columns are the box's axes in the world frame."""
        return Rotation.from_quat(self.rotation, scalar_first=True).as_matrix()

    @property
    def orientation_matrix(self) -> np.ndarray:
        return Rotation.from_quat(self.orientation, scalar_first=True).as_matrix()

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """World points -> coordinates along the box's axes, relative to its centre."""
        return (np.asarray(points, dtype=float) - self.center) @ self.rotation_matrix

    def contains(self, points: Sequence[float] | np.ndarray, tol: float = 1e-9) -> bool | np.ndarray:
        """Whether a point (or each of an (n, 3) array of points) lies inside the box."""
        pts = np.asarray(points, dtype=float)
        inside = np.all(np.abs(self.to_local(np.atleast_2d(pts))) <= self.half_extents + tol, axis=1)
        return bool(inside[0]) if pts.ndim == 1 else inside

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """n points uniformly inside the oriented box, shape (n, 3)."""
        rng = np.random.default_rng(rng)
        local = rng.uniform(-1.0, 1.0, size=(n, 3)) * self.half_extents
        return self.center + local @ self.rotation_matrix.T

    def corners(self) -> np.ndarray:
        """The box's 8 corners in the world frame, shape (8, 3)."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        return self.center + (signs * self.half_extents) @ self.rotation_matrix.T

    def volume(self) -> float:
        return float(8.0 * np.prod(self.half_extents))

    def replace(self, **changes: Any) -> "CKeyframe":
        return dataclasses.replace(self, **changes)

    # -- data -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "center": [float(x) for x in self.center],
            "rotation": [float(x) for x in self.rotation],
            "half_extents": [float(x) for x in self.half_extents],
            "orientation": [float(x) for x in self.orientation],
            "hand": self.hand,
        }

    @classmethod
    def from_dict(cls, d: Any, where: str = "<dict>", prefix: str = "") -> "CKeyframe":
        if not isinstance(d, dict):
            raise SkillFormatError(where, prefix.rstrip("."), f"expected an object, got {type(d).__name__}",
                                   "write the c-keyframe as a JSON object")
        for key in ("center", "rotation", "half_extents", "orientation", "hand"):
            if key not in d:
                raise SkillFormatError(where, prefix + key, "missing",
                                       f"add '{key}' to the c-keyframe ({_FIELD_HELP[key]})")
        kf = cls.__new__(cls)
        for key in ("center", "rotation", "half_extents", "orientation", "hand"):
            object.__setattr__(kf, key, d[key])
        kf.validate(where, prefix)
        return kf

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CKeyframe):
            return NotImplemented
        return (self.hand == other.hand and np.array_equal(self.center, other.center)
                and np.array_equal(self.rotation, other.rotation)
                and np.array_equal(self.half_extents, other.half_extents)
                and np.array_equal(self.orientation, other.orientation))

    def __repr__(self) -> str:
        c = ", ".join(f"{x:.3f}" for x in self.center)
        s = ", ".join(f"{2 * x:.3f}" for x in self.half_extents)
        return f"CKeyframe(center=[{c}], size=[{s}], hand={self.hand})"


_FIELD_HELP = {
    "center": "box centre, [x, y, z] in metres",
    "rotation": "box rotation, unit quaternion [w, x, y, z]",
    "half_extents": "half the box's side along its x, y, z axes, metres, each > 0",
    "orientation": "end-effector orientation, unit quaternion [w, x, y, z]",
    "hand": "\"open\" or \"closed\"",
}


@dataclasses.dataclass(frozen=True)
class Provenance:
    """Where a skill came from: learned from demonstrations, created in the GUI, or edited."""

    kind: str = "created"
    source: str = ""
    created: str = ""
    method: str = ""
    parent: str = ""  # content hash of the skill this one was edited from, if any
    details: dict = dataclasses.field(default_factory=dict)

    @staticmethod
    def now() -> str:
        return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Any, where: str) -> "Provenance":
        if not isinstance(d, dict):
            raise SkillFormatError(where, "provenance", "expected an object",
                                   "write provenance as {\"kind\": \"created\", ...} or leave it out")
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise SkillFormatError(where, f"provenance.{sorted(unknown)[0]}", "unknown field",
                                   "remove it; known fields: kind, source, created, method, parent, details")
        p = cls(**d)
        if p.kind not in PROVENANCE_KINDS:
            raise SkillFormatError(where, "provenance.kind", f"unknown kind {p.kind!r}",
                                   "write one of " + ", ".join(PROVENANCE_KINDS))
        return p


@dataclasses.dataclass(frozen=True)
class Skill:
    """An ordered sequence of c-keyframes, with a name, the task it is for and its provenance."""

    name: str
    task: str
    keyframes: tuple[CKeyframe, ...] = ()
    provenance: Provenance = dataclasses.field(default_factory=Provenance)

    def __post_init__(self) -> None:
        object.__setattr__(self, "keyframes", tuple(self.keyframes))

    def __len__(self) -> int:
        return len(self.keyframes)

    def __iter__(self):
        return iter(self.keyframes)

    def replace(self, **changes: Any) -> "Skill":
        return dataclasses.replace(self, **changes)

    def edited(self, keyframes: Iterable[CKeyframe], source: str = "gui") -> "Skill":
        """A copy with new keyframes, recording this skill as the parent."""
        prov = Provenance(kind="edited", source=source, created=Provenance.now(),
                          method=self.provenance.method, parent=self.content_hash())
        return Skill(self.name, self.task, tuple(keyframes), prov)

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA,
            "version": SCHEMA_VERSION,
            "name": self.name,
            "task": self.task,
            "keyframes": [k.to_dict() for k in self.keyframes],
            "provenance": self.provenance.to_dict(),
        }

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    def content_hash(self) -> str:
        """A hash of what the skill constrains (task and keyframes), not of its name or history."""
        body = json.dumps({"task": self.task, "keyframes": [k.to_dict() for k in self.keyframes]},
                          sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(body.encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, d: Any, where: str = "<dict>") -> "Skill":
        if not isinstance(d, dict):
            raise SkillFormatError(where, "(top level)", "expected a JSON object",
                                   "the file must hold one skill object as written by Skill.save")
        if d.get("schema", SCHEMA) != SCHEMA:
            raise SkillFormatError(where, "schema", f"{d.get('schema')!r} is not a skill file",
                                   f"write \"schema\": \"{SCHEMA}\"")
        if "version" not in d:
            raise SkillFormatError(where, "version", "missing",
                                   f"add \"version\": {SCHEMA_VERSION}")
        if d["version"] != SCHEMA_VERSION:
            raise SkillFormatError(where, "version", f"unknown schema version {d['version']!r}",
                                   f"this ckf reads version {SCHEMA_VERSION}; upgrade ckf-study or "
                                   "convert the file")
        for key in ("name", "task", "keyframes"):
            if key not in d:
                raise SkillFormatError(where, key, "missing", f"add '{key}' to the skill")
        if not isinstance(d["keyframes"], list):
            raise SkillFormatError(where, "keyframes", "expected a list",
                                   "write keyframes as a list of c-keyframe objects")
        kfs = tuple(CKeyframe.from_dict(k, where, f"keyframes[{i}].") for i, k in enumerate(d["keyframes"]))
        prov = Provenance.from_dict(d.get("provenance", {}), where)
        return cls(str(d["name"]), str(d["task"]), kfs, prov)

    @classmethod
    def from_json(cls, text: str, where: str = "<string>") -> "Skill":
        try:
            d = json.loads(text)  # NaN/Infinity parse, then fail validation naming their field
        except json.JSONDecodeError as e:
            raise SkillFormatError(where, f"(line {e.lineno}, column {e.colno})", f"not valid JSON: {e.msg}",
                                   "fix the JSON syntax") from None
        return cls.from_dict(d, where)

    def save(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the skill as JSON; refuses to replace an existing file unless asked."""
        path = Path(path)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path} exists; pass overwrite=True or choose another name")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(self.to_json() + "\n")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Skill":
        path = Path(path)
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: no such skill file") from None
        return cls.from_json(text, str(path))

    def summary(self) -> str:
        """One line a c-keyframe: centre, size (full side lengths), hand."""
        lines = [f"skill '{self.name}' for task '{self.task}': {len(self)} c-keyframes "
                 f"({self.provenance.kind}{', ' + self.provenance.method if self.provenance.method else ''})"]
        for i, k in enumerate(self.keyframes):
            c = ", ".join(f"{x:+.3f}" for x in k.center)
            s = " x ".join(f"{200 * x:.1f}" for x in k.half_extents)
            lines.append(f"  {i + 1:2d}. centre [{c}] m   size {s} cm   hand {k.hand}")
        return "\n".join(lines)


def identity_quaternion() -> np.ndarray:
    return np.array([1.0, 0.0, 0.0, 0.0])


def quat_from_matrix(matrix: np.ndarray) -> np.ndarray:
    """w-x-y-z quaternion of a rotation matrix, with w >= 0 for a canonical sign."""
    q = Rotation.from_matrix(matrix).as_quat(scalar_first=True)
    return q if q[0] >= 0 else -q


def angle_between(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle in radians between two w-x-y-z orientations."""
    d = abs(float(np.dot(q1, q2)) / (np.linalg.norm(q1) * np.linalg.norm(q2)))
    return 2.0 * math.acos(min(1.0, d))
