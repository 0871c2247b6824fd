"""A quick look at a session's ends without reading it: the first segment's start record, clock and
session id from its front, and whether the session ended from the last segment's last chunk (found
through its summary). O(1) MCAP records per session, so a folder of many sessions is listed fast
(`study.log.ends`), and a resumed segment finds the clock and id it continues (`study.log.writer`)."""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path
from typing import Any, Iterator

from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata

from study.log.mcap_scan import MAGIC, MAX_CHUNK_BYTES, VALID_OPCODES, chunk_records, decode_json, parse_record
from study.log.paths import segment_paths, session_files


@dataclasses.dataclass
class SegmentEnds:
    """What the head and tail of a log say, read without reading the rest (see `read_ends`)."""

    start: dict | None = None       # the first /session message of the first segment
    clock: dict | None = None       # the "clock" metadata of the first segment
    ended: bool | None = None       # the last segment's last chunk holds the session's end (None: unknown)
    session_id: str | None = None   # the "segment" metadata's session id of the first segment
    records_read: int = 0           # MCAP records decoded to find these: O(1) per session


def _head_records(path: Path, report: list) -> Iterator[Any]:
    """Records from the front of a file, read lazily; stops quietly at anything odd."""
    try:
        f = open(path, "rb")
    except OSError:
        return
    with f:
        if f.read(8) != MAGIC:
            return
        while True:
            head = f.read(9)
            if len(head) < 9:
                return
            opcode, length = head[0], struct.unpack_from("<Q", head, 1)[0]
            if opcode not in VALID_OPCODES or length > MAX_CHUNK_BYTES:
                return
            body = f.read(length)
            if len(body) < length:
                return
            report.append(1)
            try:
                rec = parse_record(opcode, body)
                inner = chunk_records(rec) if isinstance(rec, Chunk) else [rec]
            except Exception:
                return
            for r in inner:
                if r is not None:
                    yield r
            if opcode == Opcode.DATA_END:
                return


def _head(path: Path, ends: SegmentEnds) -> None:
    """The first /session message and the clock metadata at the front of a segment."""
    counted: list = []
    channels: dict[int, str] = {}
    for rec in _head_records(path, counted):
        if isinstance(rec, Channel):
            channels[rec.id] = rec.topic
        elif isinstance(rec, Metadata) and rec.name == "clock":
            ends.clock = dict(rec.metadata)
        elif isinstance(rec, Metadata) and rec.name == "segment" and rec.metadata.get("session_id"):
            ends.session_id = str(rec.metadata["session_id"])
        elif isinstance(rec, Message):
            topic = channels.get(rec.channel_id)
            msg, _ = decode_json(rec.data)
            if topic == "/session" and msg is not None:
                ends.start = msg
                break
            if ends.start is None and msg is not None and ends.clock is None:
                ends.clock = {"first_message": msg}  # an older log: no clock record
    ends.records_read += len(counted)


def _tail_ended(path: Path, ends: SegmentEnds) -> None:
    """Whether the last chunk (found through the summary) holds the /session end; None without a summary."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
            if summary is None or not summary.chunk_indexes:
                return
            last = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
            topics = {c.id: c.topic for c in summary.channels.values()}
            ends.records_read += 4  # footer, summary offsets, the summary section, one chunk
            f.seek(last.chunk_start_offset)
            head = f.read(9)
            length = struct.unpack_from("<Q", head, 1)[0]
            if head[0] != Opcode.CHUNK or length > MAX_CHUNK_BYTES:
                return
            chunk = parse_record(Opcode.CHUNK, f.read(length))
            ended = False
            for rec in chunk_records(chunk):
                if isinstance(rec, Message) and topics.get(rec.channel_id) in ("/session", "/phase"):
                    msg, _ = decode_json(rec.data)
                    if msg and ((msg.get("event") == "end" and topics[rec.channel_id] == "/session")
                                or (msg.get("event") == "enter" and msg.get("phase") == "done")):
                        ended = True
            ends.ended = ended
    except Exception:  # no usable summary (a killed writer) or foreign bytes: unknown
        return


def read_ends(path: str | Path) -> SegmentEnds:
    """The start record and whether the session ended, reading O(1) records per session: the front
    of the first segment and, through its summary, the last chunk of the last segment. A last segment
    without a summary (the writer was killed) leaves `ended` None: the caller reads it in full."""
    files = session_files(path)
    ends = SegmentEnds()
    _head(files[0], ends)
    _tail_ended(files[-1], ends)
    return ends


def recorded_session_id(folder: str | Path, before: Path | None = None) -> str | None:
    """The session id the folder's first segment recorded (a resumed segment carries it on); None if none."""
    files = [p for p in segment_paths(folder) if before is None or p != before]
    if not files:
        return None
    ends = SegmentEnds()
    _head(files[0], ends)
    return ends.session_id


def recorded_clock(folder: str | Path, before: Path | None = None) -> tuple[float, str] | None:
    """(epoch, kind) of the clock the folder's first segment runs on, for a resumed segment to continue;
    None when the folder has no earlier segment."""
    files = [p for p in segment_paths(folder) if before is None or p != before]
    if not files:
        return None
    ends = SegmentEnds()
    _head(files[0], ends)
    c = ends.clock or {}
    try:
        if "epoch_unix_s" in c:
            return float(c["epoch_unix_s"]), str(c.get("kind", "wall"))
        first = c.get("first_message") or ends.start or {}
        return float(first["t_wall"]) - float(first["t_mono"]), "wall"
    except (KeyError, TypeError, ValueError):
        return None
