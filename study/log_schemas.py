"""JSON Schemas of the session log's channels (docs/log-format.md); written into every file.

Schemas describe the fields of the contract; they allow extra fields (newer writers) and
readers never reject a message for a schema mismatch.
"""

from __future__ import annotations

import json

_NUM = {"type": "number"}
_STR = {"type": "string"}
_NSTR = {"type": ["string", "null"]}
_NINT = {"type": ["integer", "null"]}
_VEC3 = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
_QUAT = {"type": "array", "items": _NUM, "minItems": 4, "maxItems": 4}
_HAND = {"enum": ["open", "closed", None]}
_COND = {"type": ["string", "null"]}
_KEYFRAME = {"type": ["object", "null"],
             "properties": {"position": _VEC3, "orientation": _QUAT, "hand": _HAND}}
_CKEYFRAME = {"type": ["object", "null"],
              "properties": {"center": _VEC3, "rotation": _QUAT, "half_extents": _VEC3, "orientation": _QUAT,
                             "hand": _HAND}}
_QPOS = {"type": ["array", "null"], "items": _NUM}


def _schema(title: str, props: dict, required: list[str]) -> dict:
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": {"t_mono": _NUM, "t_wall": _NUM, **props},
        "required": ["t_mono", "t_wall", *required],
        "additionalProperties": True,
    }


SCHEMAS: dict[str, dict] = {
    "/session": _schema("study.Session", {
        "event": {"enum": ["start", "resume", "interrupted", "end"]},
        "participant": _STR, "protocol": {"type": ["object", "null"]}, "protocol_path": _NSTR,
        "protocol_sha256": _NSTR, "assignment": {"type": ["object", "null"]},
        "software": {"type": ["object", "null"]}, "simulated": {"type": ["boolean", "object"]},
        "segment": {"type": "integer"}, "gap": {"type": ["object", "null"]},
    }, ["event", "participant"]),
    "/phase": _schema("study.Phase", {
        "event": {"enum": ["enter", "exit"]},
        "phase": {"enum": ["introduction", "practice", "teaching", "survey", "final_survey", "done"]},
        "condition": _COND, "position": _NINT, "task": _NSTR,
        "teaching_time_s": _NUM, "locked": {"type": "boolean"}, "resumed": {"type": "boolean"},
    }, ["event", "phase", "condition", "position", "task"]),
    "/timer": _schema("study.Timer", {
        "event": {"enum": ["tick", "warning", "locked", "paused", "resumed"]},
        "condition": _COND, "elapsed_s": _NUM, "remaining_s": _NUM,
    }, ["event", "condition", "elapsed_s", "remaining_s"]),
    "/teach/kinesthetic": _schema("study.Kinesthetic", {
        "event": {"enum": ["demonstration_started", "keyframe_recorded", "demonstration_ended",
                           "demonstration_discarded", "hand"]},
        "condition": _COND, "task": _NSTR, "demonstration": _NINT, "keyframe": _KEYFRAME, "qpos": _QPOS,
        "hand": _HAND, "phase": _NSTR,
    }, ["event", "condition", "task"]),
    "/teach/gui": _schema("study.Gui", {
        "event": {"enum": ["created", "selected", "moved", "rotated", "resized", "deleted", "reordered",
                           "hand_toggled"]},
        "condition": _COND, "task": _NSTR, "index": _NINT, "to_index": _NINT, "keyframe": _CKEYFRAME,
        "phase": _NSTR,
    }, ["event", "condition", "task", "index"]),
    "/preview": _schema("study.Preview", {
        "event": {"enum": ["request", "result"]},
        "condition": _COND, "task": _NSTR, "skill_hash": _NSTR, "plan": {"type": ["object", "null"]},
        "request_id": {"type": "integer"}, "error": _NSTR, "planning_time_s": _NUM,
    }, ["event", "condition", "task", "skill_hash"]),
    "/skill": _schema("study.Skill", {
        "reason": {"enum": ["learned", "edit", "pre_edit", "final"]},
        "condition": _COND, "position": _NINT, "task": _NSTR, "skill": {"type": "object"}, "skill_hash": _STR,
        "phase": _NSTR,
    }, ["reason", "condition", "position", "task", "skill", "skill_hash"]),
    "/robot/state": _schema("study.RobotState", {
        "condition": _COND, "qpos": _QPOS, "hand": _HAND,
    }, ["condition", "qpos"]),
    "/survey": _schema("study.Survey", {
        "instrument": {"enum": ["difficulty", "preference", "comments", "nasa_tlx", "sus"]},
        "condition": _COND, "question_id": _STR, "question": _STR,
        "answer": {"type": ["number", "string", "null"]},
    }, ["instrument", "condition", "question_id", "question", "answer"]),
    "/experimenter": _schema("study.Experimenter", {
        "event": {"enum": ["note", "pause", "resume", "next"]}, "text": _NSTR,
    }, ["event"]),
}

CHANNELS: tuple[str, ...] = tuple(SCHEMAS)


def schema_bytes(channel: str) -> bytes:
    return json.dumps(SCHEMAS[channel], sort_keys=True).encode()


def missing_fields(channel: str, message: dict) -> list[str]:
    """Required fields the message lacks (readers report these; they do not reject)."""
    schema = SCHEMAS.get(channel)
    if not schema:
        return []
    return [k for k in schema["required"] if k not in message]
