"""The study's four tasks as plain data: objects, the arm's start pose, where keyframes belong.

Importable without MuJoCo. World frame: metres; the table top is the plane z = 0, the Jaco's
base stands at the origin and faces +x; quaternions are w-x-y-z. Positions and orientations are
those of the tool point (the hand's pinch site, between the finger tips).

Tool orientations used here (the tool's z axis is the approach direction, out of the palm):
  DOWN  - fingers pointing down (grasp from above; place)
  SIDE  - fingers pointing forward (+x), grasp a cup from the side
  POUR  - SIDE rolled -100 degrees about +x, so a held cup's top tips towards +y
  PUSH  - fingers pointing forward and 45 degrees down (pushing a lid over)

Objects with `collides=False` are the ones the hand manipulates (the cup, the lid): the study
does not simulate grasping (as in the paper, Sec. VI.D), so the planner must not treat them as
obstacles. Fixed furniture (platter, bowl, box body) collides.

What each task must achieve is data too (`TaskSpec.goal`, `TaskSpec.grasp`): where the held
object must end up and how (PlaceGoal, PourGoal, LidGoal), and how the hand picks an object up
(Grasp: it attaches when the hand closes with the tool point at it, detaches when it opens).
`ckf.task_check` evaluates these on a sequence of tool poses; this module only states them.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

from ckf.errors import CkfError

#: MuJoCo geometry kinds a scene object may have; size follows MuJoCo's convention
#: (box: 3 half-extents; cylinder: radius, half-height).
OBJECT_KINDS = ("box", "cylinder")
HAND_STATES = ("open", "closed")

#: Table: top surface at z = 0; the slab spans TABLE_X x TABLE_Y.
TABLE_X = (-0.25, 0.65)
TABLE_Y = (-0.7, 0.7)
TABLE_THICKNESS = 0.04
TABLE_HEIGHT = 0.75  # floor at z = -TABLE_HEIGHT

_S = math.sqrt(0.5)
DOWN = (0.0, 1.0, 0.0, 0.0)
SIDE = (_S, 0.0, _S, 0.0)
# Rx(-100 deg) * SIDE
_A = math.radians(-100.0) / 2.0
POUR = (math.cos(_A) * _S, math.sin(_A) * _S, math.cos(_A) * _S, math.sin(_A) * _S)
PUSH = (math.cos(math.radians(67.5)), 0.0, math.sin(math.radians(67.5)), 0.0)


class UnknownTaskError(CkfError, KeyError):
    """A task name that is not one of TASKS."""

    def __init__(self, name: str):
        self.name = name
        super().__init__(name)

    def __str__(self) -> str:
        return (f"unknown task {self.name!r}; known tasks: {', '.join(TASKS)} "
                "(use one of these names)")


@dataclasses.dataclass(frozen=True)
class SceneObject:
    """A box or cylinder in the world: MuJoCo size convention, centre, w-x-y-z rotation, colour."""

    name: str
    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    collides: bool = True

    def __post_init__(self) -> None:
        if self.kind not in OBJECT_KINDS:
            raise ValueError(f"object {self.name!r}: kind {self.kind!r} is not one of {OBJECT_KINDS}")
        n = 3 if self.kind == "box" else 2
        object.__setattr__(self, "size", tuple(float(x) for x in self.size))
        if len(self.size) != n or min(self.size) <= 0:
            raise ValueError(f"object {self.name!r}: a {self.kind} needs {n} positive sizes, got {self.size}")
        object.__setattr__(self, "pos", tuple(float(x) for x in self.pos))
        object.__setattr__(self, "quat", tuple(float(x) for x in self.quat))
        object.__setattr__(self, "rgba", tuple(float(x) for x in self.rgba))

    def to_dict(self) -> dict:
        """The object as stored in environment files (sizes and positions in metres, quat w-x-y-z)."""
        return {"name": self.name, "kind": self.kind, "size": list(self.size), "pos": list(self.pos),
                "quat": list(self.quat), "rgba": list(self.rgba), "collides": self.collides}

    @classmethod
    def from_dict(cls, d: dict) -> "SceneObject":
        """A SceneObject from to_dict's form (quat, rgba and collides optional); KeyError if a field is missing."""
        return cls(name=d["name"], kind=d["kind"], size=tuple(d["size"]), pos=tuple(d["pos"]),
                   quat=tuple(d.get("quat", (1.0, 0.0, 0.0, 0.0))),
                   rgba=tuple(d.get("rgba", (0.6, 0.6, 0.6, 1.0))), collides=bool(d.get("collides", True)))

    def bounding_radius(self) -> float:
        """Radius (m) of a sphere about the object's centre that holds it whole."""
        if self.kind == "box":
            return math.sqrt(sum(s * s for s in self.size))
        return math.hypot(self.size[0], self.size[1])


@dataclasses.dataclass(frozen=True)
class NaturalKeyframe:
    """Where one of the task's keyframes naturally lies.

    position/orientation: a correct tool pose; hand: the hand state after reaching it;
    spread: half-extents (world axes) of the region where this keyframe may correctly lie, all of
    it reachable with `orientation` (e.g. the whole platter for the place keyframe).
    """

    label: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    hand: str
    spread: tuple[float, float, float]

    def __post_init__(self) -> None:
        if self.hand not in HAND_STATES:
            raise ValueError(f"keyframe {self.label!r}: hand {self.hand!r} not in {HAND_STATES}")


@dataclasses.dataclass(frozen=True)
class Grasp:
    """The hand picks `object` up when it closes with the tool point at the object: within
    `reach` metres of the object's body (a cylinder: inside its radius + reach, between its base
    and its top + reach). The object then moves rigidly with the tool until the hand opens."""

    object: str
    reach: float = 0.015


@dataclasses.dataclass(frozen=True)
class PlaceGoal:
    """The held `object` (a cylinder) must be released upright on a surface region.

    At the hand's last opening the object's base centre must lie in the region (a disc of
    `radius` around `center`, or a rectangle of half-sizes `half` around it), its axis within
    `max_tilt_deg` of vertical, its base between `max_sink` below and `max_drop` above the
    surface top `surface_z` (dropped from higher it falls over; pushed lower it is forced into
    the surface). It must not still be in the hand at the end."""

    object: str
    target: str                     # what the region is, in words ("the platter")
    center: tuple[float, float]
    surface_z: float
    radius: float | None = None
    half: tuple[float, float] | None = None
    max_tilt_deg: float = 20.0
    max_drop: float = 0.03
    max_sink: float = 0.015
    kind: str = "place"


@dataclasses.dataclass(frozen=True)
class PourGoal:
    """The held `object` (a cylinder, open at its top) must be tipped past `min_tilt_deg` with
    its lip (the lowest point of its rim) over the `target` bowl: within `radius` of the bowl's
    axis and above its top `top_z`. The first keyframe that tips it that far decides: tipped
    anywhere else, the contents are spilled."""

    object: str
    target: str
    center: tuple[float, float]
    radius: float
    top_z: float
    min_tilt_deg: float = 90.0
    #: in physics (ckf.goals.pour): at least this fraction of the cup's contents must end in
    #: the bowl, unless the protocol's [analysis] pour_fraction says otherwise
    fraction: float = 0.7
    kind: str = "pour"


@dataclasses.dataclass(frozen=True)
class LidGoal:
    """The `object` (a lid standing open, hinged along the world y axis at `hinge` = (x, z),
    a slab `thickness` thick on the robot's side of the hinge line, extending `length` up from
    the hinge, `half_width` either side of `center_y`) must end closed.

    The lid starts leaning back `rest_deg` against its stop. The hand (its collision geometry,
    fingers as the hand state has them) pushes it from behind, the robot's side; where the
    hand is in front of it, it holds it. Pushed past `falls_shut_deg` (its balance angle: its
    centre of mass over the hinge) it falls under its own weight until something stops it: the
    box (closed, 90 degrees), an obstacle in its way, or the hand still in its sweep, where it
    rests on the hand; short of that angle it falls back open. It counts as closed when it
    ends at rest at least `closed_deg` past upright (`ckf.goals.lid_check.LidChecker`)."""

    object: str
    hinge: tuple[float, float]
    center_y: float
    length: float
    half_width: float
    thickness: float = 0.01
    falls_shut_deg: float = 3.6
    closed_deg: float = 80.0
    rest_deg: float = math.degrees(-0.05)  # 2.9 degrees back
    kind: str = "close_lid"


TaskGoal = PlaceGoal | PourGoal | LidGoal


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """One task: its objects, the arm's home pose, the natural keyframes a person would show, the area
    (world axes, m) it happens in, the goal it must achieve and how its object is grasped."""

    name: str
    description: str
    objects: tuple[SceneObject, ...]
    home_qpos: tuple[float, ...]
    natural_keyframes: tuple[NaturalKeyframe, ...]
    #: centre and half-extents (world axes) of the area the task happens in; obstacles go around it
    area_center: tuple[float, float, float] = (0.45, 0.0, 0.1)
    area_half_extents: tuple[float, float, float] = (0.2, 0.35, 0.15)
    #: what the task must achieve (ckf.task_check checks it) and how objects are picked up
    goal: TaskGoal | None = None
    grasp: Grasp | None = None

    def object(self, name: str) -> SceneObject:
        """The task's object `name`; KeyError naming the objects it has."""
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(f"task {self.name!r} has no object {name!r}; it has "
                       + ", ".join(o.name for o in self.objects))


# -- objects ---------------------------------------------------------------------------------
CUP_RADIUS, CUP_HALF_HEIGHT = 0.035, 0.05
CUP_START = (0.35, -0.25)
#: Height of the tool point when holding the cup (pinch near the cup's rim).
GRASP_Z = 0.08


def _cup(x: float = CUP_START[0], y: float = CUP_START[1]) -> SceneObject:
    return SceneObject("cup", "cylinder", (CUP_RADIUS, CUP_HALF_HEIGHT), (x, y, CUP_HALF_HEIGHT),
                       rgba=(0.85, 0.3, 0.25, 1.0), collides=False)


# Start configuration: tool about 35 cm above the table at x = 0.3, pointing down.
HOME_QPOS = (0.141, 3.109, 4.918, 0.464, -1.582, 2.173)

PLATTER = SceneObject("platter", "cylinder", (0.13, 0.01), (0.5, 0.2, 0.01), rgba=(0.9, 0.9, 0.8, 1.0))
# The bowl sits where the natural pour keyframe's tipped cup has its lip (y = -0.12); it stood
# at y = -0.01 until 2026-12-15, 3-6 cm beside every lip the natural pour region allows, so the
# natural skill poured next to it (found by the task check, ckf.task_check).
BOWL = SceneObject("bowl", "cylinder", (0.08, 0.035), (0.5, -0.12, 0.035), rgba=(0.3, 0.5, 0.8, 1.0))
BOX_BODY = SceneObject("box", "box", (0.08, 0.1, 0.05), (0.5, -0.22, 0.05), rgba=(0.6, 0.45, 0.3, 1.0))
# the lid stands open, hinged at the box's near (robot-side) top edge; closing pushes it away
LID = SceneObject("lid", "box", (0.005, 0.1, 0.08), (0.415, -0.22, 0.18), rgba=(0.7, 0.55, 0.35, 1.0),
                  collides=False)
EDGE_MARK = SceneObject("edge", "box", (0.02, 0.3, 0.0015), (0.6, 0.0, 0.0015), rgba=(0.2, 0.7, 0.3, 0.6),
                        collides=False)

_GRASP_SPREAD = (0.01, 0.01, 0.01)


TASKS: dict[str, TaskSpec] = {
    "practice": TaskSpec(
        name="practice",
        description="Place the cup on the edge of the table (anywhere along the marked front edge).",
        objects=(_cup(), EDGE_MARK),
        home_qpos=HOME_QPOS,
        natural_keyframes=(
            NaturalKeyframe("grasp cup", (CUP_START[0], CUP_START[1], GRASP_Z), DOWN, "closed", _GRASP_SPREAD),
            NaturalKeyframe("lift", (0.4, -0.1, 0.22), DOWN, "closed", (0.08, 0.1, 0.05)),
            NaturalKeyframe("place on edge", (0.6, 0.0, GRASP_Z + 0.005), DOWN, "open", (0.015, 0.28, 0.005)),
        ),
        area_center=(0.47, 0.0, 0.1),
        area_half_extents=(0.17, 0.35, 0.15),
        # the cup's centre on the 4 cm marked strip, or overlapping it by at least half its radius
        goal=PlaceGoal("cup", "the marked table edge", (EDGE_MARK.pos[0], EDGE_MARK.pos[1]), 0.0,
                       half=(EDGE_MARK.size[0] + CUP_RADIUS / 2, EDGE_MARK.size[1] + CUP_RADIUS / 2)),
        grasp=Grasp("cup"),
    ),
    "platter": TaskSpec(
        name="platter",
        description="Place the cup anywhere on the platter.",
        objects=(_cup(), PLATTER),
        home_qpos=HOME_QPOS,
        natural_keyframes=(
            NaturalKeyframe("grasp cup", (CUP_START[0], CUP_START[1], GRASP_Z), DOWN, "closed", _GRASP_SPREAD),
            NaturalKeyframe("lift", (0.42, -0.02, 0.22), DOWN, "closed", (0.08, 0.1, 0.05)),
            NaturalKeyframe("place on platter", (0.5, 0.2, 0.02 + GRASP_Z + 0.005), DOWN, "open",
                            (0.07, 0.07, 0.005)),
        ),
        area_center=(0.45, 0.0, 0.1),
        area_half_extents=(0.18, 0.35, 0.15),
        # the cup's centre (its centre of mass) over the platter, 1 cm inside the rim
        goal=PlaceGoal("cup", "the platter", (PLATTER.pos[0], PLATTER.pos[1]), PLATTER.pos[2] + PLATTER.size[1],
                       radius=PLATTER.size[0] - 0.01),
        grasp=Grasp("cup"),
    ),
    "pour": TaskSpec(
        name="pour",
        description="Pick up the cup and pour from it into the bowl.",
        objects=(_cup(), BOWL),
        home_qpos=HOME_QPOS,
        # Found by executing the natural pour in ckf.world (issue 21), where it did the task in
        # 0 of 15 test scenes: the open hand now comes to the cup from behind (planned straight
        # to the grasp pose it swept its open fingers through the cup); the grasp is 2.5 cm short
        # of the cup's centre (at the centre the palm pushed the cup 2.5-3 cm forward before the
        # fingers closed, so the cup was not where the planner carried it); the cup is carried
        # upright to above the bowl before it tips (tipped on the way, it poured on the table);
        # the over-bowl, pour and upright poses are 2.5 cm nearer, as the cup sits 2.5 cm further
        # out of the hand. Lift region wider (was 0.05, 0.05, 0.04; pour 0.04, 0.03, 0.03): with
        # the carried cup in the planner's check (ckf.held) the old one left no room for it
        # beside the test scenes' blockers; every point of each region has a collision-free IK.
        natural_keyframes=(
            NaturalKeyframe("approach cup", (CUP_START[0] - 0.12, CUP_START[1], 0.095), SIDE, "open",
                            (0.02, 0.02, 0.01)),
            NaturalKeyframe("grasp cup", (CUP_START[0] - 0.025, CUP_START[1], 0.095), SIDE, "closed",
                            _GRASP_SPREAD),
            NaturalKeyframe("lift", (0.4, -0.25, 0.22), SIDE, "closed", (0.08, 0.1, 0.05)),
            NaturalKeyframe("over bowl", (0.475, -0.12, 0.2), SIDE, "closed", (0.05, 0.04, 0.02)),
            NaturalKeyframe("pour into bowl", (0.475, -0.12, 0.2), POUR, "closed", (0.04, 0.03, 0.02)),
            NaturalKeyframe("upright", (0.455, -0.2, 0.22), SIDE, "closed", (0.05, 0.05, 0.04)),
        ),
        area_center=(0.45, -0.15, 0.12),
        area_half_extents=(0.17, 0.2, 0.15),
        # the lip inside the bowl's wall (5 mm thick)
        goal=PourGoal("cup", "the bowl", (BOWL.pos[0], BOWL.pos[1]), BOWL.size[0] - 0.005,
                      BOWL.pos[2] + BOWL.size[1]),
        grasp=Grasp("cup"),
    ),
    "box": TaskSpec(
        name="box",
        description="Close the lid of the box (push the open lid over onto the box).",
        objects=(BOX_BODY, LID),
        home_qpos=HOME_QPOS,
        natural_keyframes=(
            NaturalKeyframe("behind lid", (0.35, -0.22, 0.24), SIDE, "closed", (0.02, 0.07, 0.02)),
            NaturalKeyframe("push lid over", (0.5, -0.22, 0.24), PUSH, "closed", (0.02, 0.07, 0.02)),
            NaturalKeyframe("press lid shut", (0.55, -0.22, 0.17), DOWN, "closed", (0.03, 0.07, 0.01)),
        ),
        area_center=(0.47, -0.22, 0.12),
        area_half_extents=(0.15, 0.2, 0.15),
        # hinged along the box's near top edge (the lid's far face, x = 0.42), 16 cm long
        goal=LidGoal("lid", (LID.pos[0] + LID.size[0], LID.pos[2] - LID.size[2]), LID.pos[1], 2 * LID.size[2],
                     LID.size[1], thickness=2 * LID.size[0],
                     # balance: the slab's centre of mass (half its thickness behind the hinge
                     # line, half its length up) straight above the hinge
                     falls_shut_deg=math.degrees(math.atan2(LID.size[0], LID.size[2]))),
    ),
}


def get_task(name: str) -> TaskSpec:
    """The TaskSpec called `name`; UnknownTaskError (a KeyError) listing the known tasks otherwise."""
    if isinstance(name, TaskSpec):
        return name
    try:
        return TASKS[name]
    except (KeyError, TypeError):
        raise UnknownTaskError(str(name)) from None


def task_names() -> Sequence[str]:
    """The names of every task (the study's and the practice one)."""
    return tuple(TASKS)
