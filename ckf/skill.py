"""The c-keyframe skill model: oriented box position constraints with one hand pose each.

A c-keyframe (Kurenkov et al., Sec. III) is a box-shaped constraint on the end-effector
position, one end-effector orientation and a hand state. A skill is an ordered list of them.
Everything here is plain data plus geometry; it knows nothing of robots, planners or studies.

The paper's first limitation (Sec. VIII: "each c-keyframe could be extended to have more than
one oriented position constraint") is lifted: a c-keyframe may hold several orientations
(`CKeyframe.orientations`; `orientation` is the first), and the hand satisfies it anywhere in its
box at any one of them. A skill whose c-keyframes all have one orientation is written exactly as
before (schema version 1, byte for byte, so its content hash is unchanged); a skill with several
is written as version 2, whose c-keyframes carry `"orientations": [[w, x, y, z], ...]`.

Conventions: metres, world frame; quaternions are w-x-y-z (MuJoCo's order); boxes are given by
centre, rotation (box frame -> world) and half-extents along the box's own x, y, z axes.

Skill files are UTF-8 JSON. `Skill.load` checks these limits before it parses, so no file can
exhaust memory or the stack, and every malformed file raises one `SkillFormatError` naming the
file, the field (or line) and the fix: at most MAX_FILE_BYTES (4 MiB) of a regular file, nesting at
most MAX_NESTING (32) arrays/objects deep, numbers of at most MAX_NUMBER_DIGITS (40) digits, at most
MAX_KEYFRAMES (1000) c-keyframes; every number finite, centres within MAX_CENTER_DISTANCE (10 m) of
the origin, half-extents in (0, MAX_HALF_EXTENT = 2 m]. The limits and the checks live in
`ckf.skill_format`; `SkillFormatError` is importable from here too.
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

from ckf.skill_format import (MAX_CENTER_DISTANCE, MAX_FILE_BYTES, MAX_HALF_EXTENT, MAX_KEYFRAMES, MAX_NESTING,
                              MAX_ORIENTATIONS, SkillFormatError, check_limits, checked_text, checked_unit_quaternion,
                              checked_vector, first_non_finite, nesting_depth, parse_json_int, short_repr)

SCHEMA = "ckf.skill"
#: the newest version this module reads and writes: 2 adds a c-keyframe's "orientations"
#: (written only when some c-keyframe has more than one; otherwise a file is version 1)
SCHEMA_VERSION = 2
#: versions Skill.from_dict reads
READ_VERSIONS = (1, 2)
HAND_STATES = ("open", "closed")
PROVENANCE_KINDS = ("learned", "created", "edited")


def _frozen(arr: np.ndarray) -> np.ndarray:
    # A private float copy. Not marked read-only: scipy's Cython routines reject read-only
    # buffers (Rotation.apply(kf.center) would fail). Change keyframes with `replace`.
    return np.array(arr, dtype=float)


@dataclasses.dataclass(frozen=True, eq=False)
class CKeyframe:
    """One constrained keyframe: an oriented box for the position, one or more hand orientations
    (`orientations`, w-x-y-z; `orientation` is the first, for code that wants one), a hand state.

    `orientations` defaults to `(orientation,)`. Given both, the first orientation must be
    `orientation`; `replace(orientations=...)` sets `orientation` to the new first one and
    `replace(orientation=q)` changes the first orientation only."""

    center: np.ndarray
    rotation: np.ndarray
    half_extents: np.ndarray
    orientation: np.ndarray
    hand: str = "open"
    orientations: tuple = ()

    def __post_init__(self) -> None:
        self.validate("CKeyframe")

    def validate(self, where: str, prefix: str = "") -> None:
        """Check and normalise the fields (finite, unit quaternions, positive sizes in metres, a known hand);
        SkillFormatError naming `where` and the field (with `prefix`) and the fix. Runs on construction."""
        c = checked_vector(self.center, 3, where, prefix + "center")
        if np.linalg.norm(c) > MAX_CENTER_DISTANCE:
            raise SkillFormatError(where, prefix + "center",
                                   f"{c.tolist()} is over {MAX_CENTER_DISTANCE} m from the origin",
                                   "give the box centre in metres in the world frame")
        h = checked_vector(self.half_extents, 3, where, prefix + "half_extents")
        if np.any(h <= 0):
            raise SkillFormatError(where, prefix + "half_extents",
                                   f"sizes must be positive, got {h.tolist()}",
                                   "give half-extents in metres, each greater than 0")
        if np.any(h > MAX_HALF_EXTENT):
            raise SkillFormatError(where, prefix + "half_extents",
                                   f"{h.tolist()} is absurdly large (over {MAX_HALF_EXTENT} m)",
                                   "give half-extents in metres (half the box's side), not cm or mm")
        r = checked_unit_quaternion(self.rotation, where, prefix + "rotation")
        o = checked_unit_quaternion(self.orientation, where, prefix + "orientation")
        os_ = self._checked_orientations(o, where, prefix)
        if not isinstance(self.hand, str) or self.hand not in HAND_STATES:
            raise SkillFormatError(where, prefix + "hand", f"unknown hand state {short_repr(self.hand)}",
                                   "write \"open\" or \"closed\"")
        object.__setattr__(self, "center", _frozen(c))
        object.__setattr__(self, "half_extents", _frozen(h))
        object.__setattr__(self, "rotation", _frozen(r))
        object.__setattr__(self, "orientation", _frozen(o))
        object.__setattr__(self, "orientations", (self.orientation,) + tuple(_frozen(q) for q in os_[1:]))

    def _checked_orientations(self, first: np.ndarray, where: str, prefix: str) -> list[np.ndarray]:
        given = self.orientations
        if given is None or (isinstance(given, (tuple, list)) and len(given) == 0):
            return [first]
        if isinstance(given, np.ndarray) and given.ndim == 2:
            given = list(given)
        if isinstance(given, (str, bytes, dict)) or not isinstance(given, (tuple, list)):
            raise SkillFormatError(where, prefix + "orientations", f"expected a list of quaternions, got {short_repr(given)}",
                                   "write [[w, x, y, z], ...] with at least one unit quaternion")
        if len(given) > MAX_ORIENTATIONS:
            raise SkillFormatError(where, prefix + "orientations", f"{len(given)} orientations, more than the limit "
                                   f"of {MAX_ORIENTATIONS}", "keep the ways of holding the hand that matter")
        qs = [checked_unit_quaternion(q, where, f"{prefix}orientations[{i}]") for i, q in enumerate(given)]
        if not np.array_equal(qs[0], first):
            raise SkillFormatError(where, prefix + "orientations[0]",
                                   f"{qs[0].tolist()} differs from 'orientation' {first.tolist()}",
                                   "make the first of 'orientations' the c-keyframe's 'orientation' "
                                   "(or leave 'orientation' out)")
        return qs

    @property
    def n_orientations(self) -> int:
        """How many hand orientations the c-keyframe allows (1 unless it has several)."""
        return len(self.orientations)

    # -- geometry -------------------------------------------------------------------------
    @property
    def rotation_matrix(self) -> np.ndarray:
        """Columns are the box's axes in the world frame."""
        return Rotation.from_quat(self.rotation, scalar_first=True).as_matrix()

    @property
    def orientation_matrix(self) -> np.ndarray:
        """The first hand orientation as a rotation matrix (columns: the tool's axes in the world frame)."""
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
        """The box's volume in cubic metres."""
        return float(8.0 * np.prod(self.half_extents))

    def replace(self, **changes: Any) -> "CKeyframe":
        """A validated copy with `changes`; `orientation` and `orientations` are kept consistent (see the class)."""
        if "orientations" in changes and "orientation" not in changes:
            given = changes["orientations"]
            if isinstance(given, (tuple, list, np.ndarray)) and len(given):
                changes["orientation"] = given[0]
        elif "orientation" in changes and "orientations" not in changes:
            changes["orientations"] = (changes["orientation"],) + tuple(self.orientations[1:])
        return dataclasses.replace(self, **changes)

    def with_orientation(self, index: int, q: Sequence[float] | np.ndarray) -> "CKeyframe":
        """A copy with orientation `index` set to q (index 0 is `orientation`)."""
        os_ = list(self.orientations)
        os_[index] = np.asarray(q, dtype=float)
        return self.replace(orientations=tuple(os_))

    def orientation_added(self, q: Sequence[float] | np.ndarray, index: int | None = None) -> "CKeyframe":
        """A copy with q inserted as orientation `index` (default: last)."""
        os_ = list(self.orientations)
        os_.insert(len(os_) if index is None else index, np.asarray(q, dtype=float))
        return self.replace(orientations=tuple(os_))

    def orientation_removed(self, index: int) -> "CKeyframe":
        """A copy without orientation `index`; the last one cannot be removed."""
        if self.n_orientations <= 1:
            raise ValueError("a c-keyframe keeps at least one orientation")
        os_ = list(self.orientations)
        del os_[index]
        return self.replace(orientations=tuple(os_))

    # -- data -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The c-keyframe as JSON data; "orientations" only when it has more than one (a
        one-orientation c-keyframe is written exactly as schema version 1 wrote it)."""
        d = {
            "center": [float(x) for x in self.center],
            "rotation": [float(x) for x in self.rotation],
            "half_extents": [float(x) for x in self.half_extents],
            "orientation": [float(x) for x in self.orientation],
            "hand": self.hand,
        }
        if len(self.orientations) > 1:
            d["orientations"] = [[float(x) for x in q] for q in self.orientations]
        return d

    @classmethod
    def from_dict(cls, d: Any, where: str = "<dict>", prefix: str = "", version: int = SCHEMA_VERSION) -> "CKeyframe":
        """Read a c-keyframe of a skill file of schema `version` ("orientations" needs 2; with it,
        "orientation" may be left out and is then its first)."""
        if not isinstance(d, dict):
            raise SkillFormatError(where, prefix.rstrip("."), f"expected an object, got {type(d).__name__}",
                                   "write the c-keyframe as a JSON object")
        several = "orientations" in d
        if several and version < 2:
            raise SkillFormatError(where, prefix + "orientations", f"needs schema version 2 (the file says {version})",
                                   "write \"version\": 2 at the top of the file, or remove 'orientations'")
        if several:
            given = d["orientations"]
            if not isinstance(given, list) or not given:
                raise SkillFormatError(where, prefix + "orientations", f"expected a non-empty list, got {short_repr(given)}",
                                       "write [[w, x, y, z], ...] with at least one unit quaternion")
            if "orientation" not in d:
                d = dict(d, orientation=given[0])
        for key in ("center", "rotation", "half_extents", "orientation", "hand"):
            if key not in d:
                raise SkillFormatError(where, prefix + key, "missing",
                                       f"add '{key}' to the c-keyframe ({_FIELD_HELP[key]})")
        kf = cls.__new__(cls)
        for key in ("center", "rotation", "half_extents", "orientation", "hand"):
            object.__setattr__(kf, key, d[key])
        object.__setattr__(kf, "orientations", tuple(d["orientations"]) if several else ())
        kf.validate(where, prefix)
        return kf

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CKeyframe):
            return NotImplemented
        return (self.hand == other.hand and np.array_equal(self.center, other.center)
                and np.array_equal(self.rotation, other.rotation)
                and np.array_equal(self.half_extents, other.half_extents)
                and len(self.orientations) == len(other.orientations)
                and all(np.array_equal(a, b) for a, b in zip(self.orientations, other.orientations)))

    def __repr__(self) -> str:
        c = ", ".join(f"{x:.3f}" for x in self.center)
        s = ", ".join(f"{2 * x:.3f}" for x in self.half_extents)
        n = len(self.orientations)
        return f"CKeyframe(center=[{c}], size=[{s}], hand={self.hand}{f', {n} orientations' if n > 1 else ''})"


_FIELD_HELP = {
    "center": "box centre, [x, y, z] in metres",
    "rotation": "box rotation, unit quaternion [w, x, y, z]",
    "half_extents": "half the box's side along its x, y, z axes, metres, each > 0",
    "orientation": "end-effector orientation, unit quaternion [w, x, y, z]",
    "orientations": "the end-effector orientations, [[w, x, y, z], ...], the first one 'orientation'",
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
        """The current UTC time as an ISO 8601 string to the second (for `created`)."""
        return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (the skill file's "provenance")."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Any, where: str) -> "Provenance":
        """Provenance from a skill file's dict; SkillFormatError naming `where` and the field for unknown
        fields, non-text values or an unknown kind."""
        if not isinstance(d, dict):
            raise SkillFormatError(where, "provenance", "expected an object",
                                   "write provenance as {\"kind\": \"created\", ...} or leave it out")
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise SkillFormatError(where, f"provenance.{short_repr(sorted(map(str, unknown))[0])}", "unknown field",
                                   "remove it; known fields: kind, source, created, method, parent, details")
        for key in ("kind", "source", "created", "method", "parent"):
            if key in d:
                checked_text(d[key], where, f"provenance.{key}", "write it as a JSON string, or leave it out")
        if not isinstance(d.get("details", {}), dict):
            raise SkillFormatError(where, "provenance.details", f"expected an object, got {short_repr(d['details'])}",
                                   "write details as a JSON object, or leave it out")
        if nesting_depth(d.get("details", {})) > MAX_NESTING - 3:
            raise SkillFormatError(where, "provenance.details", f"nested more than {MAX_NESTING - 3} levels deep",
                                   "flatten it, or leave details out")
        bad = first_non_finite(d.get("details", {}))
        if bad is not None:
            raise SkillFormatError(where, f"provenance.details{bad}", "a number JSON cannot hold (NaN, Infinity, "
                                   "or too large for a float)", "write it as a string, e.g. \"NaN\", or leave it out")
        p = cls(**d)
        if p.kind not in PROVENANCE_KINDS:
            raise SkillFormatError(where, "provenance.kind", f"unknown kind {short_repr(p.kind)}",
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
        """A copy with `changes` (dataclasses.replace; the provenance is not touched)."""
        return dataclasses.replace(self, **changes)

    def edited(self, keyframes: Iterable[CKeyframe], source: str = "gui") -> "Skill":
        """A copy with new keyframes, recording this skill as the parent."""
        prov = Provenance(kind="edited", source=source, created=Provenance.now(),
                          method=self.provenance.method, parent=self.content_hash())
        return Skill(self.name, self.task, tuple(keyframes), prov)

    @property
    def version(self) -> int:
        """The schema version the skill is written as: 2 if a c-keyframe has several
        orientations, else 1 (readable by every ckf-study)."""
        return 2 if any(len(k.orientations) > 1 for k in self.keyframes) else 1

    def to_dict(self) -> dict[str, Any]:
        """The skill file's JSON object (schema, version, name, task, keyframes, provenance)."""
        return {
            "schema": SCHEMA,
            "version": self.version,
            "name": self.name,
            "task": self.task,
            "keyframes": [k.to_dict() for k in self.keyframes],
            "provenance": self.provenance.to_dict(),
        }

    def to_json(self, indent: int | None = 2) -> str:
        """The skill file's text (never NaN or Infinity; `indent` None for one line)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)  # never NaN/Infinity: invalid JSON

    def content_hash(self) -> str:
        """A hash of what the skill constrains (task and keyframes), not of its name or history."""
        body = json.dumps({"task": self.task, "keyframes": [k.to_dict() for k in self.keyframes]},
                          sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(body.encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, d: Any, where: str = "<dict>") -> "Skill":
        """A skill from a skill file's object; SkillFormatError naming `where`, the field and the fix
        (wrong schema, unknown or newer version, missing fields, too many c-keyframes, bad values)."""
        if not isinstance(d, dict):
            raise SkillFormatError(where, "(top level)", "expected a JSON object",
                                   "the file must hold one skill object as written by Skill.save")
        if d.get("schema", SCHEMA) != SCHEMA:
            raise SkillFormatError(where, "schema", f"{short_repr(d.get('schema'))} is not a skill file",
                                   f"write \"schema\": \"{SCHEMA}\"")
        if "version" not in d:
            raise SkillFormatError(where, "version", "missing",
                                   f"add \"version\": {SCHEMA_VERSION}")
        version = d["version"]
        if isinstance(version, bool) or version not in READ_VERSIONS:
            newer = isinstance(version, (int, float)) and not isinstance(version, bool) and version > SCHEMA_VERSION
            raise SkillFormatError(
                where, "version", f"unknown schema version {short_repr(version)}"
                + (f" (written by a newer ckf-study than this one)" if newer else ""),
                f"this ckf reads versions {', '.join(map(str, READ_VERSIONS))}; "
                + (f"upgrade ckf-study to read version {short_repr(version)}" if newer else
                   f"write \"version\": {READ_VERSIONS[0]} (or {SCHEMA_VERSION} for several orientations per c-keyframe)"))
        version = int(version)
        for key in ("name", "task", "keyframes"):
            if key not in d:
                raise SkillFormatError(where, key, "missing", f"add '{key}' to the skill")
        if not isinstance(d["keyframes"], list):
            raise SkillFormatError(where, "keyframes", "expected a list",
                                   "write keyframes as a list of c-keyframe objects")
        if len(d["keyframes"]) > MAX_KEYFRAMES:
            raise SkillFormatError(where, "keyframes", f"{len(d['keyframes'])} c-keyframes, more than the "
                                   f"limit of {MAX_KEYFRAMES}", "split the skill, or check that this is a skill file")
        name = checked_text(d["name"], where, "name", "write the skill's name as a JSON string")
        task = checked_text(d["task"], where, "task", "write the task's name as a JSON string, e.g. \"platter\"")
        kfs = tuple(CKeyframe.from_dict(k, where, f"keyframes[{i}].", version) for i, k in enumerate(d["keyframes"]))
        prov = Provenance.from_dict(d.get("provenance", {}), where)
        return cls(name, task, kfs, prov)

    @classmethod
    def from_json(cls, text: str, where: str = "<string>") -> "Skill":
        """A skill from a skill file's text; SkillFormatError (with the line where it can) for bad JSON,
        limits exceeded or bad fields, as from_dict."""
        if not isinstance(text, str):
            raise SkillFormatError(where, "(file)", f"expected JSON text, got {type(text).__name__}",
                                   "pass the file's text (or use Skill.load with its path)")
        check_limits(text, where)
        try:
            # NaN/Infinity parse, then fail validation naming their field; long integers are
            # floats (inf if too large) so no int-to-float conversion can overflow later
            d = json.loads(text, parse_int=parse_json_int)
        except json.JSONDecodeError as e:
            raise SkillFormatError(where, f"(line {e.lineno}, column {e.colno})", f"not valid JSON: {e.msg}",
                                   "fix the JSON syntax") from None
        except (ValueError, RecursionError) as e:  # the limits above make these unreachable; belt and braces
            raise SkillFormatError(where, "(file)", f"cannot be parsed: {type(e).__name__}",
                                   "write the skill as plain JSON as Skill.save does") from None
        return cls.from_dict(d, where)

    def save(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the skill as JSON; refuses to replace an existing file unless asked."""
        from ckf.file_kinds import refusal, write_atomic

        path = Path(path)
        if refusal(path, overwrite) == "exists":
            raise FileExistsError(f"{path} exists; pass overwrite=True or choose another name")
        path.parent.mkdir(parents=True, exist_ok=True)
        return write_atomic(path, self.to_json() + "\n")  # only ever a regular file, never through a link

    @classmethod
    def load(cls, path: str | Path) -> "Skill":
        """Read a skill file: FileNotFoundError if there is none, SkillFormatError for anything else wrong."""
        path = Path(path)
        where = str(path)
        try:
            if not path.exists():
                raise FileNotFoundError(f"{path}: no such skill file")
            if not path.is_file():
                raise SkillFormatError(where, "(file)", "is not a regular file (a folder, device or pipe)",
                                       "give the path of a skill .json file")
            with open(path, "rb") as f:
                data = f.read(MAX_FILE_BYTES + 1)
        except (FileNotFoundError, SkillFormatError):
            raise
        except OSError as e:
            raise SkillFormatError(where, "(file)", f"cannot be read: {e.strerror or e}",
                                   "check the path and the file's permissions") from None
        if len(data) > MAX_FILE_BYTES:
            raise SkillFormatError(where, "(file)", f"is larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB",
                                   "check that this is a skill file; skills are a few KiB")
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError as e:
            line = data[:e.start].count(b"\n") + 1
            raise SkillFormatError(where, f"(line {line}, byte {e.start})", "is not UTF-8 text",
                                   "save the file as UTF-8 JSON (as Skill.save writes it)") from None
        return cls.from_json(text, where)

    def summary(self) -> str:
        """One line a c-keyframe: centre, size (full side lengths), hand."""
        lines = [f"skill '{self.name}' for task '{self.task}': {len(self)} c-keyframes "
                 f"({self.provenance.kind}{', ' + self.provenance.method if self.provenance.method else ''})"]
        for i, k in enumerate(self.keyframes):
            c = ", ".join(f"{x:+.3f}" for x in k.center)
            s = " x ".join(f"{200 * x:.1f}" for x in k.half_extents)
            o = f"   {len(k.orientations)} orientations" if len(k.orientations) > 1 else ""
            lines.append(f"  {i + 1:2d}. centre [{c}] m   size {s} cm   hand {k.hand}{o}")
        return "\n".join(lines)


def identity_quaternion() -> np.ndarray:
    """The no-rotation quaternion [1, 0, 0, 0] (w-x-y-z)."""
    return np.array([1.0, 0.0, 0.0, 0.0])


def quat_from_matrix(matrix: np.ndarray) -> np.ndarray:
    """w-x-y-z quaternion of a rotation matrix, with w >= 0 for a canonical sign."""
    q = Rotation.from_matrix(matrix).as_quat(scalar_first=True)
    return q if q[0] >= 0 else -q


def angle_between(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle in radians between two w-x-y-z orientations."""
    d = abs(float(np.dot(q1, q2)) / (np.linalg.norm(q1) * np.linalg.norm(q2)))
    return 2.0 * math.acos(min(1.0, d))
