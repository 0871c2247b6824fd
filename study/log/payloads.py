"""Typed payloads of the log's geometry fields, read once for every reader that draws them.

A /teach/kinesthetic `keyframe` ({position, orientation, hand}) reads as a `KeyframePose`; a
c-keyframe (`CKeyframe.to_dict()`, in /teach/gui `keyframe` and in every /skill and undo `skill`)
as a `BoxPayload`. Read tolerantly, as the log contract asks (docs/log-format.md): a payload
without a finite position (or centre and half sizes) is None, a quaternion that is not four
finite numbers of some length reads as the identity, so one odd message is skipped, not fatal.
Quaternions are unit w-x-y-z; lengths in m.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

IDENTITY = (1.0, 0.0, 0.0, 0.0)


def vector(x: Any, n: int) -> tuple[float, ...] | None:
    """`x` as `n` finite floats, or None."""
    if not isinstance(x, (list, tuple)) or len(x) != n:
        return None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in x):
        return None
    return tuple(float(v) for v in x)


def unit_quaternion(x: Any) -> tuple[float, float, float, float] | None:
    """`x` (w, x, y, z) scaled to unit length, or None when it is not four finite numbers of some length."""
    q = vector(x, 4)
    if q is None:
        return None
    norm = math.sqrt(sum(v * v for v in q))
    return tuple(v / norm for v in q) if norm >= 1e-9 else None


@dataclasses.dataclass(frozen=True)
class KeyframePose:
    """A kinesthetic keyframe as logged: the tool's position (m, world frame), its orientation (unit
    w-x-y-z; the identity when the log has none) and the hand as written ("open", "closed" or None)."""

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    hand: str | None

    @classmethod
    def from_dict(cls, d: Any) -> "KeyframePose | None":
        """The pose of a /teach/kinesthetic `keyframe`; None without a finite position."""
        p = vector(d.get("position"), 3) if isinstance(d, dict) else None
        if p is None:
            return None
        hand = d.get("hand")
        return cls(p, unit_quaternion(d.get("orientation")) or IDENTITY, hand if isinstance(hand, str) else None)


@dataclasses.dataclass(frozen=True)
class BoxPayload:
    """A c-keyframe as logged: box centre (m), rotation (unit w-x-y-z), half sizes (m, >= 0), every
    hand orientation (unit w-x-y-z, at least one; the first is `orientation`) and the hand."""

    center: tuple[float, float, float]
    rotation: tuple[float, float, float, float]
    half_extents: tuple[float, float, float]
    orientations: tuple[tuple[float, float, float, float], ...]
    hand: str  # "open" | "closed"

    @property
    def orientation(self) -> tuple[float, float, float, float]:
        """The first hand orientation (the only one of most c-keyframes)."""
        return self.orientations[0]

    @classmethod
    def from_dict(cls, d: Any) -> "BoxPayload | None":
        """The c-keyframe of `CKeyframe.to_dict()`; None without a finite centre and half sizes. The
        `orientations` list (skill schema version 2) counts when it holds more than one."""
        if not isinstance(d, dict):
            return None
        c, h = vector(d.get("center"), 3), vector(d.get("half_extents"), 3)
        if c is None or h is None:
            return None
        more = d.get("orientations")
        if isinstance(more, list) and len(more) > 1:
            orientations = tuple(unit_quaternion(q) or IDENTITY for q in more)
        else:
            orientations = (unit_quaternion(d.get("orientation")) or IDENTITY,)
        return cls(c, unit_quaternion(d.get("rotation")) or IDENTITY, tuple(abs(v) for v in h), orientations,
                   "closed" if d.get("hand") == "closed" else "open")


def skill_boxes(skill: Any) -> list[BoxPayload | None] | None:
    """The c-keyframes of a logged skill (`Skill.to_dict()`), one per entry (None for an entry that
    cannot be read); None when the skill has no list of keyframes."""
    raw = skill.get("keyframes") if isinstance(skill, dict) else None
    return [BoxPayload.from_dict(k) for k in raw] if isinstance(raw, list) else None
