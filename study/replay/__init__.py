"""Replay a session log in the Rerun viewer: `convert(session, save=..., spawn=...)` (docs/replay.md)."""

from study.replay.convert import (APPLICATION_ID, SESSION_TIMELINE, WALL_TIMELINE, ReplayError, ReplayResult,
                                  convert, load_session, parse_time, recording_id_for)

__all__ = ["APPLICATION_ID", "SESSION_TIMELINE", "WALL_TIMELINE", "ReplayError", "ReplayResult", "convert",
           "load_session", "parse_time", "recording_id_for"]
