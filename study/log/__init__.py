"""The session log: typed records, MCAP writing, reading with salvage, repair, and SessionHistory.

Format: docs/log-format.md (the contract). One folder per participant holding `session.mcap`
(+ `session.1.mcap`, ... one per resume), JSON messages on one channel per kind of record, JSON
Schemas generated from the record classes (`study.log.records`), zstd chunks, flushed at least
once a second.

- `study.log.records`: one frozen dataclass per channel; `decode`, `SCHEMAS`, `CHANNELS`.
- `study.log.writer.SessionWriter`: writes one segment; it takes records only
  (`PhaseRecord.of(...)`, ...): the log is typed when written as when read.
- `study.log.reader.read_session`: raw messages of all segments, salvaging truncation and damage;
  `study.log.mcap_scan` the record, chunk and JSON decoding it shares with `study.log.peek`
  (a session's start and end in O(1) records, `read_ends`).
- `study.log.repair.repair`: a damaged file's salvage into a NEW file.
- `study.log.history.SessionHistory`: the one fold of a session that every reader takes; what it
  folds into (PhaseRun, Demonstration, SkillSnapshot, SurveyAnswers, ...) is `study.log.runs`.
- `study.log.skill_files`: the skill JSON files beside the log.
"""

from study.log.errors import LogError, LogReadError, LogWriteError, SegmentLocked
from study.log.history import (ConditionHistory, Demonstration, Pause, PhaseRun, Resume, SessionEnds,
                               SessionHistory, SkillSnapshot, SurveyAnswers)
from study.log.mcap_scan import MAGIC
from study.log.paths import SEGMENT_RE, next_segment_path, segment_paths, session_files
from study.log.peek import read_ends
from study.log.reader import SegmentReport, SessionLog, read_segment, read_session
from study.log.records import CHANNELS, SCHEMAS, Record, decode, missing_fields, schema_bytes
from study.log.repair import RepairReport, repair
from study.log.skill_files import export_skill, skill_filename
from study.log.writer import FLUSH_INTERVAL_S, LIBRARY, SIMULATED_EPOCH, SessionWriter

__all__ = ["CHANNELS", "FLUSH_INTERVAL_S", "LIBRARY", "MAGIC", "SCHEMAS", "SEGMENT_RE", "SIMULATED_EPOCH",
           "ConditionHistory", "Demonstration", "LogError", "LogReadError", "LogWriteError", "Pause", "PhaseRun",
           "Record", "RepairReport", "Resume", "SegmentLocked", "SegmentReport", "SessionEnds", "SessionHistory",
           "SessionLog", "SessionWriter", "SkillSnapshot", "SurveyAnswers", "decode", "export_skill",
           "missing_fields", "next_segment_path", "read_ends", "read_segment", "read_session", "repair",
           "schema_bytes", "segment_paths", "session_files", "skill_filename"]
