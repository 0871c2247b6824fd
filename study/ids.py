"""Participant ids: validated before they become folder names."""

from __future__ import annotations

import re

from study.errors import StudyError

#: Letters, digits, '_' and '-', starting with a letter or digit, at most 64 characters. Matched
#: with `fullmatch`: `$` alone would also match before a trailing newline ("P01\n").
ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")


class InvalidParticipantId(StudyError, ValueError):
    """A participant id that cannot safely name a session folder."""


def validate_participant_id(pid: object) -> str:
    """Return `pid` if it is a safe participant id, else raise `InvalidParticipantId` saying why."""
    if not isinstance(pid, str):
        raise InvalidParticipantId(f"participant id must be text, got {type(pid).__name__}")
    if pid == "":
        raise InvalidParticipantId("participant id is empty; use e.g. P01")
    if "/" in pid or "\\" in pid or ".." in pid or pid in (".",):
        raise InvalidParticipantId(
            f"participant id {pid!r} contains a path separator or '..'; use letters, digits, '_' "
            "and '-' only, e.g. P01")
    if not ID_PATTERN.fullmatch(pid):
        raise InvalidParticipantId(
            f"participant id {pid!r} is not allowed: use 1-64 letters, digits, '_' or '-', "
            "starting with a letter or digit (e.g. P01)")
    return pid
