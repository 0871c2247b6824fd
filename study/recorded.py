"""The study design a session recorded, built from its log's start record.

The log package reads records and nothing of the study's design (study.log imports neither
study.protocol nor study.counterbalance: no import circle between them). A reader that needs the
Protocol or the Assignment a session ran with builds them here from the history's design
record (the start record, or the first resume's when the start was lost), once per session.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from study.counterbalance import Assignment
from study.protocol import Protocol, ProtocolError, protocol_from_dict

if TYPE_CHECKING:
    from study.log import SessionHistory


@dataclasses.dataclass(frozen=True)
class RecordedDesign:
    """The recorded Protocol and Assignment of one session (None when the log has none or it cannot
    be read), and why not, in words ("" when read, or when none was recorded)."""

    protocol: Protocol | None
    protocol_error: str
    assignment: Assignment | None
    assignment_error: str


def recorded_design(h: SessionHistory) -> RecordedDesign:
    """The Protocol and the Assignment `h`'s design record wrote; a protocol the validator refuses,
    or chokes on, is an error in words, never an exception (one odd log must not stop a reader)."""
    r = h.design_record
    protocol, protocol_error = None, ""
    if r is not None and isinstance(r.protocol, dict):
        try:
            protocol = protocol_from_dict(r.protocol, r.protocol_path or "", r.protocol_sha256 or "")
        except ProtocolError as e:
            protocol_error = str(e)
        except Exception as e:  # a protocol the validator chokes on must not stop the reading
            protocol_error = f"{type(e).__name__}: {e}"
    assignment, assignment_error = None, ""
    if h.assignment_record is not None:
        try:
            assignment = Assignment.from_dict(h.assignment_record)
        except (KeyError, TypeError, ValueError) as e:
            assignment_error = f"/session assignment unreadable ({type(e).__name__}: {e})"
    return RecordedDesign(protocol, protocol_error, assignment, assignment_error)
