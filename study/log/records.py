"""The log's record types: one small frozen dataclass per channel; the JSON Schemas come from them.

Each record class names its channel, and each field carries its description and (for quantities)
its unit in the dataclass field metadata; `schema(cls)` turns that into the channel's JSON Schema
(written into every log file), so the schema, the docs (docs/log-format.md) and the decoder cannot
drift apart. `decode(channel, message)` turns a raw JSON message into its record: tolerant, as the
contract asks (extra fields are kept in `extra`; a field of the wrong type reads as missing and is
named in `problems`), so one odd message never stops a reader.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from typing import Any, ClassVar, Literal, Union

Hand = Literal["open", "closed"]


def fld(description: str, unit: str | None = None, *, required: bool = False, nullable: bool | None = None,
        items: int | None = None, schema: dict | None = None, default: Any = None) -> Any:
    """A record field with its documentation: description, unit, whether writers must give it and
    whether null is a value it may take (default: optional fields may be null, required ones not).
    Every field defaults to None in Python so that a reader can decode a message that lacks it."""
    meta = {"description": description, "unit": unit, "required": required, "items": items, "schema": schema,
            "nullable": (not required) if nullable is None else nullable}
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass(frozen=True)
class Record:
    """Fields common to every message: the session clock and the wall clock."""

    channel: ClassVar[str] = ""
    title: ClassVar[str] = ""
    about: ClassVar[str] = ""
    t_mono: float | None = fld("seconds on the session's monotonic clock; continues across resumes "
                               "(a resumed run adds the time of the interrupted one)", "s", required=True)
    t_wall: float | None = fld("wall-clock time the message was written, Unix seconds", "s (Unix time)",
                               required=True)
    #: the fields a writer named in `of()`: an optional field named with None is written as null
    given: frozenset = dataclasses.field(default=frozenset(), compare=False, repr=False,
                                         metadata={"internal": True})

    @classmethod
    def of(cls, **fields: Any) -> "Record":
        """The record a writer logs, from its fields by name (`PhaseRecord.of(event="enter", ...)`, or
        `of(**context, **outcome)` from dicts). An optional field given as None is written as null, as
        a dict would have written it; a name that is no field of the channel is a TypeError naming
        the channel, the name and the fields there are (a typo must not become a silent extra)."""
        names = _names(cls)
        unknown = [k for k in fields if k not in names]
        if unknown:
            raise TypeError(f"{cls.channel or cls.__name__}: no field {', '.join(map(repr, unknown))}; the "
                            f"channel's fields: {', '.join(sorted(names))} (see docs/log-format.md)")
        return cls(**fields, given=frozenset(fields))

    def to_dict(self) -> dict:
        """The message as written: required fields always, optional ones when set (or named in `of`),
        then extras."""
        out: dict[str, Any] = {}
        given = self.given
        for f in dataclasses.fields(self):
            if f.metadata.get("internal"):
                continue
            v = getattr(self, f.name)
            if v is not None or f.name in given or (f.metadata.get("required")
                                                    and f.name not in ("t_mono", "t_wall")):
                out[f.name] = v
        out.update(getattr(self, "extra", {}) or {})
        return out


_NAMES: dict[type, frozenset] = {}


def _names(cls: type) -> frozenset:
    """The field names a writer may give a record type (not the internal ones)."""
    if cls not in _NAMES:
        _NAMES[cls] = frozenset(f.name for f in dataclasses.fields(cls) if not f.metadata.get("internal"))
    return _NAMES[cls]


def _extra() -> Any:
    return dataclasses.field(default_factory=dict, compare=False, repr=False, metadata={"internal": True})


_COND = "the condition's id (as in the protocol), or null outside conditions"
_POS = "the condition's place in the participant's order, 1-based, or null"
_TASK = "the task being taught (a task name of the protocol)"
_PHASE = "the phase the event belongs to: \"practice\" or \"teaching\""


@dataclasses.dataclass(frozen=True)
class SessionRecord(Record):
    """A /session message: the session's start, resumes, the gaps they found, and its end."""

    channel: ClassVar[str] = "/session"
    title: ClassVar[str] = "study.Session"
    about: ClassVar[str] = "the session's start, resumes, the gaps they found, and its end"
    event: Literal["start", "resume", "interrupted", "end"] | None = fld(
        "start of a session, resume (first record of a resumed run), interrupted (the gap a resume "
        "found), end", required=True)
    participant: str | None = fld("the participant id", required=True)
    protocol: dict | None = fld("the whole protocol as a table (the parsed TOML)")
    protocol_path: str | None = fld("the protocol file the session was started with")
    protocol_sha256: str | None = fld("SHA-256 of the protocol file's text, hex")
    assignment: dict | None = fld("the counterbalanced assignment: {order, order_index, tasks, method, seed, "
                                  "completed_counts}")
    software: dict | None = fld("versions of Python and the libraries that wrote the log")
    simulated: bool | dict | None = fld("false for a person's session; for a simulated one the teacher's "
                                        "parameters and seed")
    group: str | None = fld("the between-subjects level assigned (an id of the protocol's [between] "
                            "levels); absent when the protocol declares no between-subjects factor")
    segment: int | None = fld("index of the log file: 0 for session.mcap, k for session.k.mcap", "index")
    gap: dict | None = fld("on interrupted: what the resume found and restored (last_t_mono, gap_s, phase, "
                           "teaching_time_s, ...)")
    extra: dict = _extra()


Phase = Literal["introduction", "before_survey", "practice", "teaching", "survey", "final_survey", "done"]


@dataclasses.dataclass(frozen=True)
class PhaseRecord(Record):
    """A /phase message: entering and leaving the session's phases."""

    channel: ClassVar[str] = "/phase"
    title: ClassVar[str] = "study.Phase"
    about: ClassVar[str] = "entering and leaving the session's phases"
    event: Literal["enter", "exit"] | None = fld("the phase was entered or left", required=True)
    phase: Phase | None = fld("the phase", required=True)
    condition: str | None = fld(_COND, required=True, nullable=True)
    position: int | None = fld(_POS, "index (1-based)", required=True, nullable=True)
    task: str | None = fld(_TASK, required=True, nullable=True)
    teaching_time_s: float | None = fld("on teaching exit: time spent teaching, pauses excluded; on a "
                                        "resumed enter: the time spent so far", "s")
    locked: bool | None = fld("on teaching exit: true when the protocol's teaching limit ended it")
    resumed: bool | None = fld("true on the enter written by a resumed run")
    extra: dict = _extra()


@dataclasses.dataclass(frozen=True)
class TimerRecord(Record):
    """A /timer message: the teaching timer: ticks, the warning, the lock, pauses."""

    channel: ClassVar[str] = "/timer"
    title: ClassVar[str] = "study.Timer"
    about: ClassVar[str] = "the teaching timer: ticks, the warning, the lock, pauses"
    event: Literal["tick", "warning", "locked", "paused", "resumed"] | None = fld(
        "tick (every timing.tick_s while teaching), warning (timing.warning_s reached), locked (the "
        "teaching limit reached), paused, resumed", required=True)
    condition: str | None = fld(_COND, required=True, nullable=True)
    elapsed_s: float | None = fld("teaching time so far, pauses excluded", "s", required=True)
    remaining_s: float | None = fld("teaching time left before the limit", "s", required=True)
    extra: dict = _extra()


@dataclasses.dataclass(frozen=True)
class KinestheticRecord(Record):
    """A /teach/kinesthetic message: kinesthetic teaching: demonstrations, their keyframes, the hand."""

    channel: ClassVar[str] = "/teach/kinesthetic"
    title: ClassVar[str] = "study.Kinesthetic"
    about: ClassVar[str] = "kinesthetic teaching: demonstrations, their keyframes, the hand"
    event: Literal["demonstration_started", "keyframe_recorded", "demonstration_ended",
                   "demonstration_discarded", "hand"] | None = fld("what the teacher did", required=True)
    condition: str | None = fld(_COND, required=True, nullable=True)
    task: str | None = fld(_TASK, required=True, nullable=True)
    demonstration: int | None = fld("0-based index of the demonstration within its phase (practice and "
                                    "teaching count separately); never reused within a teaching phase, "
                                    "also across a resume; null outside a demonstration", "index (0-based)")
    keyframe: dict | None = fld("on keyframe_recorded: {position (m, world frame), orientation (unit "
                                "quaternion w-x-y-z), hand}", schema={
                                    "type": ["object", "null"], "properties": {
                                        "position": {"type": "array", "items": {"type": "number"},
                                                     "minItems": 3, "maxItems": 3, "unit": "m",
                                                     "description": "end-effector position, world frame"},
                                        "orientation": {"type": "array", "items": {"type": "number"},
                                                        "minItems": 4, "maxItems": 4,
                                                        "unit": "unit quaternion (w, x, y, z)",
                                                        "description": "end-effector orientation"},
                                        "hand": {"enum": ["open", "closed", None],
                                                 "description": "hand state at the keyframe"}}})
    qpos: list[float] | None = fld("arm joint angles", "rad")
    hand: Hand | None = fld("the hand state after the event")
    phase: str | None = fld(_PHASE)
    keyframes: int | None = fld("on ended/discarded: keyframes in the demonstration", "count")
    extra: dict = _extra()


_CKF_SCHEMA = {
    "type": ["object", "null"], "properties": {
        "center": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3, "unit": "m",
                   "description": "box centre, world frame"},
        "rotation": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4,
                     "unit": "unit quaternion (w, x, y, z)", "description": "box rotation"},
        "half_extents": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3,
                         "unit": "m", "description": "box half sizes along its own axes"},
        "orientation": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4,
                        "unit": "unit quaternion (w, x, y, z)", "description": "the hand orientation"},
        "orientations": {"type": "array", "items": {"type": "array", "items": {"type": "number"},
                                                    "minItems": 4, "maxItems": 4},
                         "minItems": 2, "unit": "unit quaternions (w, x, y, z)",
                         "description": "every hand orientation, the first 'orientation'; only when "
                                        "the c-keyframe has more than one (skill schema version 2)"},
        "hand": {"enum": ["open", "closed", None], "description": "hand open or closed"}}}


@dataclasses.dataclass(frozen=True)
class GuiRecord(Record):
    """A /teach/gui message: GUI edits of the c-keyframes."""

    channel: ClassVar[str] = "/teach/gui"
    title: ClassVar[str] = "study.Gui"
    about: ClassVar[str] = "GUI edits of the c-keyframes"
    event: Literal["created", "selected", "moved", "rotated", "resized", "deleted", "reordered",
                   "hand_toggled", "undo", "orientation_added", "orientation_removed",
                   "orientation_selected"] | None = fld("the GUI edit", required=True)
    condition: str | None = fld(_COND, required=True, nullable=True)
    task: str | None = fld(_TASK, required=True, nullable=True)
    index: int | None = fld("index of the c-keyframe", "index (0-based)", required=True)
    to_index: int | None = fld("on reordered: the c-keyframe's new index", "index (0-based)")
    orientation_index: int | None = fld("on orientation_added / _removed / _selected, and rotated when the "
                                        "c-keyframe has several: which of its orientations", "index (0-based)")
    keyframe: dict | None = fld("the c-keyframe after the change (CKeyframe.to_dict())", schema=_CKF_SCHEMA)
    skill: dict | None = fld("on undo: the skill after the undo (Skill.to_dict())")
    phase: str | None = fld(_PHASE)
    extra: dict = _extra()


@dataclasses.dataclass(frozen=True)
class PreviewRecord(Record):
    """A /preview message: preview requests and the plans that came back."""

    channel: ClassVar[str] = "/preview"
    title: ClassVar[str] = "study.Preview"
    about: ClassVar[str] = "preview requests and the plans that came back"
    event: Literal["request", "result"] | None = fld("a preview was asked for, or its plan came back",
                                                     required=True)
    condition: str | None = fld(_COND, required=True, nullable=True)
    task: str | None = fld(_TASK, required=True, nullable=True)
    skill_hash: str | None = fld("content hash of the skill previewed", required=True)
    plan: dict | None = fld("on result: ckf.planning.Plan.to_dict() (success, per-keyframe outcome and reason, "
                            "trajectory times in s and qpos in rad)")
    request_id: int | None = fld("pairs a result with its request", "index")
    seed: int | None = fld("the planner's random seed")
    position: int | None = fld(_POS, "index (1-based)")
    phase: str | None = fld(_PHASE)
    error: str | None = fld("on result: why no plan was made")
    planning_time_s: float | None = fld("on result: time the planner took", "s")
    execution: dict | None = fld(
        "on result of a plan: the plan executed in the task's physical world, as the page showed it: done "
        "(the task's goal met, judged over the whole motion), summary (what happened, in words, as shown), "
        "reason (why the task was not done), keyframe (the c-keyframe it failed at, 0-based, or null), "
        "events [{kind, t (s), keyframe, words}], details (measurements, e.g. in_bowl, balls), settled, "
        "duration_s, execution_time_s, and the timeline at 30 frames/s: times (s), qpos (arm joints, rad), "
        "hand, start {object: {pos, quat}} and objects {object: [[x, y, z, qw, qx, qy, qz] per frame]} "
        "(the objects that moved)")
    execution_error: str | None = fld("on result: why the plan could not be executed (no execution)")
    extra: dict = _extra()


@dataclasses.dataclass(frozen=True)
class SkillRecord(Record):
    """A /skill message: snapshots of the skill being taught, with the reason for each."""

    channel: ClassVar[str] = "/skill"
    title: ClassVar[str] = "study.Skill"
    about: ClassVar[str] = "snapshots of the skill being taught, with the reason for each"
    reason: Literal["learned", "edit", "pre_edit", "final"] | None = fld(
        "learned (from demonstrations), edit (after a GUI change), pre_edit (K-GUI: the learned skill as "
        "the editor opens), final (end of a condition)", required=True)
    condition: str | None = fld(_COND, required=True, nullable=True)
    position: int | None = fld(_POS, "index (1-based)", required=True, nullable=True)
    task: str | None = fld(_TASK, required=True, nullable=True)
    skill: dict | None = fld("the skill, Skill.to_dict() (c-keyframe boxes in m, quaternions w-x-y-z)",
                             required=True)
    skill_hash: str | None = fld("content hash of the skill", required=True)
    phase: str | None = fld(_PHASE)
    extra: dict = _extra()


@dataclasses.dataclass(frozen=True)
class RobotStateRecord(Record):
    """A /robot/state message: the arm's joint angles, sampled while teaching."""

    channel: ClassVar[str] = "/robot/state"
    title: ClassVar[str] = "study.RobotState"
    about: ClassVar[str] = "the arm's joint angles, sampled while teaching"
    condition: str | None = fld(_COND, required=True, nullable=True)
    qpos: list[float] | None = fld("arm joint angles", "rad", required=True)
    hand: Hand | None = fld("hand open or closed")
    phase: str | None = fld(_PHASE)
    extra: dict = _extra()


@dataclasses.dataclass(frozen=True)
class SurveyRecord(Record):
    """A /survey message: one answer to one survey question."""

    channel: ClassVar[str] = "/survey"
    title: ClassVar[str] = "study.Survey"
    about: ClassVar[str] = "one answer to one survey question"
    instrument: str | None = fld("the questionnaire (an instrument the protocol names, e.g. difficulty, "
                                 "preference, comments, nasa_tlx, sus, or an id of its own [[instruments]])",
                                 required=True)
    condition: str | None = fld("the condition asked about; null for the surveys before the first and "
                                "after the last condition", required=True, nullable=True)
    question_id: str | None = fld("the question's id within the instrument", required=True)
    question: str | None = fld("the question's text as shown", required=True)
    answer: float | str | None = fld("the answer (a number on the question's scale, or text); null when "
                                     "left blank", "the question's scale", required=True,
                                     nullable=True)
    position: int | None = fld(_POS, "index (1-based)")
    phase: str | None = fld("the survey phase: before_survey, survey (after a condition) or final_survey; "
                            "absent in logs written before issue 23 (a null condition then means final)")
    extra: dict = _extra()


@dataclasses.dataclass(frozen=True)
class ExperimenterRecord(Record):
    """A /experimenter message: the experimenter's notes and controls."""

    channel: ClassVar[str] = "/experimenter"
    title: ClassVar[str] = "study.Experimenter"
    about: ClassVar[str] = "the experimenter's notes and controls"
    event: Literal["note", "pause", "resume", "next"] | None = fld("what the experimenter did", required=True)
    text: str | None = fld("the note's text")
    extra: dict = _extra()


@dataclasses.dataclass(frozen=True)
class FeedbackRecord(Record):
    """A /feedback message: live robustness feedback (conditions with feedback = "robustness"): each evaluation
    of the skill in the task's training (practice) scenes."""

    channel: ClassVar[str] = "/feedback"
    title: ClassVar[str] = "study.Feedback"
    about: ClassVar[str] = ("live robustness feedback (conditions with feedback = \"robustness\"): each "
                            "evaluation of the skill in the task's training (practice) scenes")
    event: Literal["result", "superseded", "error", "look"] | None = fld(
        "result (an evaluation finished and was shown), superseded (dropped for a newer skill before it "
        "finished), error (the evaluator failed; the session went on), look (the participant opened a "
        "practice scene)", required=True)
    condition: str | None = fld(_COND, required=True, nullable=True)
    position: int | None = fld(_POS, "index (1-based)")
    task: str | None = fld(_TASK)
    phase: str | None = fld(_PHASE)
    skill_hash: str | None = fld("content hash of the skill evaluated (as on /skill)")
    request_id: int | None = fld("the evaluation's number in this run of the session", "index")
    trigger: str | None = fld("the /skill reason that started it: learned, edit or pre_edit")
    seed: int | None = fld("the feedback planner's seed (fixed: one skill, one result)")
    t_request: float | None = fld("session-clock time the skill changed (the evaluation was asked for)", "s")
    n_ok: int | None = fld("on result: practice scenes where the skill plans and does the task", "count")
    n_planned: int | None = fld("on result: practice scenes where the skill plans (the paper's measure)", "count")
    n_total: int | None = fld("on result: practice scenes of the task", "count")
    worst_keyframe: int | None = fld("on result: the c-keyframe failing in most scenes, 0-based; null if none",
                                     "index (0-based)")
    worst_count: int | None = fld("on result: in how many scenes it fails", "count")
    worst_reason: str | None = fld("on result: why it fails there, in words (as shown)")
    message: str | None = fld("on result: the sentence shown to the participant")
    scenes: Any = fld("on result: per practice scene {environment, planned, task_done, keyframe (failing "
                      "c-keyframe, 0-based, or null), reason (words, \"\" when it works)}",
                      schema={"type": ["array", "null"], "items": {"type": "object"}})
    cached: bool | None = fld("on result: the same skill was evaluated before in this run (same result)")
    wall_s: float | None = fld("on result: evaluation wall time (0 when cached)", "s")
    cpu_s: float | None = fld("on result: evaluation CPU time of the evaluating thread's process", "s")
    latency_s: float | None = fld("on result: session-clock time from the skill change to the result", "s")
    why: str | None = fld("on superseded: why it was dropped")
    error: str | None = fld("on error: what failed")
    environment: str | None = fld("on look: the practice scene opened")
    extra: dict = _extra()


_POSE_SCHEMA = {
    "type": "object", "description": "object name -> its pose, world frame",
    "additionalProperties": {
        "type": "object", "properties": {
            "pos": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3, "unit": "m",
                    "description": "the object body's position, world frame"},
            "quat": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4,
                     "unit": "unit quaternion (w, x, y, z)", "description": "the object body's orientation"}},
        "required": ["pos", "quat"]}}


@dataclasses.dataclass(frozen=True)
class WorldObjectsRecord(Record):
    """A /world/objects message: poses of the task's physical objects (cup, its contents, the lid) while
    teaching: a full snapshot when the world is reset, then the objects that moved."""

    channel: ClassVar[str] = "/world/objects"
    title: ClassVar[str] = "study.WorldObjects"
    about: ClassVar[str] = ("poses of the task's physical objects (cup, its contents, the lid) while teaching: "
                            "a full snapshot when the world is reset, then the objects that moved")
    objects: dict | None = fld("object body name -> {pos (m), quat (w-x-y-z)}: on reset every object, "
                               "otherwise only those that moved since the last message", required=True,
                               schema=_POSE_SCHEMA)
    event: Literal["reset", "moved"] | None = fld(
        "reset (the task's objects put back where the task starts them: a practice or teaching phase began, "
        "or a new demonstration; every object is listed), moved (objects that moved)", required=True)
    condition: str | None = fld(_COND, required=True, nullable=True)
    task: str | None = fld(_TASK, required=True, nullable=True)
    phase: str | None = fld(_PHASE)
    extra: dict = _extra()


RECORD_TYPES: tuple[type[Record], ...] = (SessionRecord, PhaseRecord, TimerRecord, KinestheticRecord, GuiRecord,
                                          PreviewRecord, SkillRecord, RobotStateRecord, SurveyRecord,
                                          ExperimenterRecord, FeedbackRecord, WorldObjectsRecord)
BY_CHANNEL: dict[str, type[Record]] = {r.channel: r for r in RECORD_TYPES}
CHANNELS: tuple[str, ...] = tuple(BY_CHANNEL)  # the writer registers channels in this order


@dataclasses.dataclass(frozen=True)
class UnknownRecord(Record):
    """A message on a channel this reader does not know (a newer writer): kept, not decoded."""

    about: ClassVar[str] = "a message on a channel this reader does not know"

    channel_name: str = ""
    extra: dict = _extra()


# -- JSON Schema generation ------------------------------------------------------------------------
_SCALAR = {float: "number", int: "integer", str: "string", bool: "boolean", dict: "object",
           type(None): "null"}


def _type_schema(tp: Any, items: int | None) -> dict:
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        parts = [_type_schema(a, items) for a in typing.get_args(tp)]
        enums = [p for p in parts if "enum" in p]
        if enums:
            values = [v for p in enums for v in p["enum"]]
            if any(p.get("type") == "null" for p in parts):
                values.append(None)
            return {"enum": values}
        typs: list[str] = []
        out: dict = {}
        for p in parts:
            t = p.get("type")
            typs += t if isinstance(t, list) else [t]
            if "items" in p:
                out.update({k: v for k, v in p.items() if k != "type"})
        out["type"] = typs
        return out
    if origin is Literal:
        return {"enum": list(typing.get_args(tp))}
    if origin is list:
        (inner,) = typing.get_args(tp) or (Any,)
        s: dict = {"type": "array", "items": _type_schema(inner, None) if inner is not Any else {}}
        if items:
            s.update(minItems=items, maxItems=items)
        return s
    if tp in _SCALAR:
        return {"type": _SCALAR[tp]}
    return {}


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls, globalns=globals())


def schema(cls: type[Record]) -> dict:
    """The JSON Schema of a record type, from its field types and metadata."""
    hints = _hints(cls)
    props, required = {}, []
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        tp = hints[f.name]
        if not f.metadata.get("nullable") and typing.get_origin(tp) in (Union, types.UnionType):
            tp = Union[tuple(a for a in typing.get_args(tp) if a is not type(None))]  # noqa: UP007
        s = dict(f.metadata.get("schema") or _type_schema(tp, f.metadata.get("items")))
        s["description"] = f.metadata["description"]
        if f.metadata.get("unit"):
            s["unit"] = f.metadata["unit"]
        props[f.name] = s
        if f.metadata.get("required"):
            required.append(f.name)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": cls.title,
            "description": cls.about,
            "type": "object", "properties": props, "required": required, "additionalProperties": True}


SCHEMAS: dict[str, dict] = {r.channel: schema(r) for r in RECORD_TYPES}


def schema_bytes(channel: str) -> bytes:
    """The JSON Schema of `channel` as the bytes written into each log file (keys sorted); KeyError if unknown."""
    return json.dumps(SCHEMAS[channel], sort_keys=True).encode()


def missing_fields(channel: str, message: dict) -> list[str]:
    """Required fields the message lacks (readers report these; they do not reject)."""
    s = SCHEMAS.get(channel)
    return [k for k in s["required"] if k not in message] if s else []


# -- decoding ------------------------------------------------------------------------------------
def _finite_numbers(v: Any) -> bool:
    """A list of finite numbers (fsum: one C loop; it refuses non-numbers and overflows)."""
    if type(v) is not list:
        return False
    try:
        return math.isfinite(math.fsum(v))
    except (TypeError, OverflowError, ValueError):
        return False


def _checker(tp: Any):
    """A fast predicate for values of a field's type (built once per field)."""
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        args = typing.get_args(tp)
        parts = [_checker(a) for a in args if a is not type(None)]
        if len(parts) == 1:
            (one,) = parts
            return (lambda v: v is None or one(v)) if type(None) in args else one
        return lambda v: (v is None and type(None) in args) or any(p(v) for p in parts)
    if origin is Literal:
        return lambda v: isinstance(v, str)  # an event name a newer writer added is kept, not dropped
    if origin is list:
        return _finite_numbers
    if tp is type(None):
        return lambda v: v is None
    if tp is float:
        return lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if tp is int:
        return lambda v: isinstance(v, int) and not isinstance(v, bool)
    if tp is bool:
        return lambda v: isinstance(v, bool)
    if tp in (str, dict):
        return lambda v: isinstance(v, tp)
    return lambda v: True


def _is_float(tp: Any) -> bool:
    """A float field (or float | None): an integer in the JSON reads as a float. Not for mixed fields
    such as a survey answer, where 3 stays 3."""
    return tp is float or (typing.get_origin(tp) in (Union, types.UnionType)
                           and set(typing.get_args(tp)) == {float, type(None)})


_FIELDS: dict[type, list[tuple[str, Any, bool]]] = {}
_KNOWN: dict[type, frozenset] = {}
_DEFAULTS: dict[type, dict[str, Any]] = {}


def _fields_of(cls: type) -> list[tuple[str, Any, bool]]:
    if cls not in _FIELDS:
        hints = _hints(cls)
        _FIELDS[cls] = [(f.name, _checker(hints[f.name]), _is_float(hints[f.name]))
                        for f in dataclasses.fields(cls) if not f.metadata.get("internal")]
        _KNOWN[cls] = frozenset(n for n, _, _ in _FIELDS[cls])
        _DEFAULTS[cls] = {f.name: f.default for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    return _FIELDS[cls]


def decode(channel: str, message: dict, problems: list[str] | None = None) -> Record:
    """The typed record of one raw message. A field of the wrong type reads as None and is named in
    `problems` (when given); unknown fields go to `extra`; an unknown channel gives UnknownRecord."""
    cls = BY_CHANNEL.get(channel)
    if cls is None:
        return UnknownRecord(t_mono=_num(message.get("t_mono")), t_wall=_num(message.get("t_wall")),
                             channel_name=channel, extra=dict(message))
    kwargs: dict[str, Any] = {}
    for name, ok, is_float in _fields_of(cls):
        if name not in message:
            continue
        v = message[name]
        if ok(v):
            kwargs[name] = float(v) if is_float and isinstance(v, int) and not isinstance(v, bool) else v
        elif problems is not None:
            problems.append(f"{channel} field {name!r}: unexpected value {str(v)[:60]!r}; read as missing")
    known = _KNOWN[cls]
    rec = object.__new__(cls)  # the fields are checked above: skip the frozen __init__'s per-field setattr
    rec.__dict__.update(_DEFAULTS[cls])
    rec.__dict__.update(kwargs)
    rec.__dict__["extra"] = {k: v for k, v in message.items() if k not in known}
    return rec


def _num(v: Any) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def encode(record: Record | dict) -> tuple[str | None, dict]:
    """(channel, message dict) of a record; a dict passes through with channel None."""
    if isinstance(record, Record):
        return record.channel, record.to_dict()
    return None, dict(record)
