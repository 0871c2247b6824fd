"""Reading a session's log front to back, salvaging what a kill, a cut or damage left readable.

The reader always streams record by record (it never trusts the footer), so a truncated file reads
up to its last complete chunk; a damaged region is skipped by resynchronising on the next chunk
whose CRC checks. Nothing in a file can make it raise a traceback: bad JSON, bad UTF-8, nesting
deeper than `MAX_NESTING`, records or chunks over the size limits each become a counted, named
problem in the segment's report (docs/log-format.md, "Limits").
"""

from __future__ import annotations

import dataclasses
import io
import json
import struct
from pathlib import Path
from typing import Any, Iterator

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema, Statistics
from mcap.stream_reader import breakup_chunk

from study.log.errors import LogReadError
from study.log.paths import segment_paths
from study.log.records import CHANNELS, missing_fields

MAGIC = b"\x89MCAP0\r\n"
MAX_FILE_BYTES = 4 << 30        # a log file larger than this is refused with a clear error
MAX_CHUNK_BYTES = 256 << 20     # a chunk declaring more uncompressed bytes is treated as damage
MAX_MESSAGE_BYTES = 64 << 20    # a message larger than this is dropped (and counted)
MAX_NESTING = 64                # JSON nested deeper than this is dropped (ours nest at most ~6)


@dataclasses.dataclass
class SegmentReport:
    path: str
    complete: bool = False  # footer reached and no damage
    messages: int = 0
    expected_messages: int | None = None  # from the summary's statistics, when present
    bytes_total: int = 0
    bytes_lost: int = 0  # bytes that could not be read (truncated tail + skipped damage)
    damaged_regions: list = dataclasses.field(default_factory=list)  # (start, end) byte offsets
    truncated: bool = False
    errors: list = dataclasses.field(default_factory=list)
    bad_messages: int = 0  # messages whose JSON or channel was unreadable
    bad_reasons: list = dataclasses.field(default_factory=list)  # why, the first few
    last_t_mono: float | None = None

    @property
    def ok(self) -> bool:
        return self.complete and not self.errors and not self.bad_messages

    def describe(self) -> str:
        name = Path(self.path).name
        if self.ok:
            return f"{name}: complete, {self.messages} messages"
        parts = [f"{name}: recovered {self.messages} messages"
                 + (f" (up to t_mono {self.last_t_mono:.1f} s)" if self.last_t_mono is not None else "")]
        if self.truncated:
            parts.append("the file ends mid-record (killed or cut while writing): the unflushed tail, "
                         "at most the last second before the interruption, is lost")
        if self.damaged_regions:
            parts.append(f"skipped {len(self.damaged_regions)} damaged region(s): "
                         + ", ".join(f"bytes {a}-{b}" for a, b in self.damaged_regions))
        if self.bytes_lost:
            parts.append(f"{self.bytes_lost} of {self.bytes_total} bytes unreadable")
        if self.expected_messages is not None and self.expected_messages != self.messages:
            parts.append(f"the summary lists {self.expected_messages} messages: "
                         f"{self.expected_messages - self.messages} lost")
        if self.bad_messages:
            parts.append(f"{self.bad_messages} unreadable message(s) dropped"
                         + (f" ({'; '.join(self.bad_reasons)})" if self.bad_reasons else ""))
        parts += self.errors
        return "; ".join(parts)


@dataclasses.dataclass
class SessionLog:
    """The raw messages of a session, all segments in write order, with what salvage found."""

    path: str
    messages: list  # [(channel, dict)] in write order
    segments: list  # [SegmentReport]
    metadata: list = dataclasses.field(default_factory=list)  # [(name, dict)]
    missing: list = dataclasses.field(default_factory=list)  # [(index, channel, [fields])]
    attachments: list = dataclasses.field(default_factory=list)  # [(name, media_type, bytes)]

    @property
    def salvaged(self) -> bool:
        return any(not s.ok for s in self.segments)

    @property
    def complete(self) -> bool:
        return bool(self.segments) and not self.salvaged

    def channel(self, name: str) -> list[dict]:
        return [m for ch, m in self.messages if ch == name]

    def where(self, channel: str, **fields: Any) -> list[dict]:
        return [m for ch, m in self.messages if ch == channel and all(m.get(k) == v for k, v in fields.items())]

    def report(self) -> str:
        lines = [f"{self.path}: {len(self.messages)} messages in {len(self.segments)} segment(s)"
                 + (" (salvaged)" if self.salvaged else "")]
        lines += ["  " + s.describe() for s in self.segments]
        if self.missing:
            lines.append(f"  {len(self.missing)} message(s) lack required fields, e.g. "
                         f"{self.missing[0][1]} missing {', '.join(self.missing[0][2])}")
        return "\n".join(lines)


_VALID_OPCODES = {int(o) for o in Opcode}
_RECORD_TYPES = {Opcode.CHUNK: Chunk, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
                 Opcode.METADATA: Metadata, Opcode.STATISTICS: Statistics, Opcode.FOOTER: Footer,
                 Opcode.DATA_END: DataEnd, Opcode.ATTACHMENT: Attachment}


def _parse_record(opcode: int, body: bytes):
    """The record, or None for those the reader does not need (header, indexes, ...)."""
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    record_type = _RECORD_TYPES.get(opcode)
    return record_type.read(stream) if record_type else None


def _chunk_records(chunk: Chunk) -> list:
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise ValueError(f"chunk declares {chunk.uncompressed_size} bytes, over the {MAX_CHUNK_BYTES} limit")
    return breakup_chunk(chunk, validate_crc=chunk.uncompressed_crc != 0)


def _records(data: bytes, report: SegmentReport) -> Iterator[Any]:
    """Records of an MCAP file read front to back, skipping damage, stopping at a truncated tail.

    A record that does not parse starts a damaged region; the reader then looks for the next
    chunk record that parses and whose CRC checks. If none follows, the region is the file's
    tail: a truncation when it began with a record running past the end of the file.
    """
    n = len(data)
    start_damage: int | None = None
    runs_past_end = False
    if data[:8] != MAGIC:
        report.errors.append("does not start with the MCAP magic bytes")
        start_damage, pos = 0, max(0, data.find(b"\x06", 0))
    else:
        pos = 8
    while pos < n:
        ok, rec, inner = False, None, None
        if pos + 9 <= n:
            opcode = data[pos]
            length = struct.unpack_from("<Q", data, pos + 1)[0]
            end = pos + 9 + length
            if opcode in _VALID_OPCODES and end <= n and (start_damage is None or opcode == Opcode.CHUNK):
                try:
                    rec = _parse_record(opcode, data[pos + 9:end])
                    inner = _chunk_records(rec) if isinstance(rec, Chunk) else None
                    ok = True
                except Exception as e:  # damaged record (any parse failure of foreign bytes)
                    if start_damage is None:
                        report.errors.append(f"damaged record at byte {pos}: {type(e).__name__}")
            elif start_damage is None and opcode in _VALID_OPCODES:
                runs_past_end = True
            elif start_damage is None:
                report.errors.append(f"unreadable bytes at byte {pos}")
        elif start_damage is None:
            runs_past_end = True
        if ok:
            if start_damage is not None:
                report.damaged_regions.append((start_damage, pos))
                report.bytes_lost += pos - start_damage
                start_damage, runs_past_end = None, False
            if inner is not None:
                yield from inner
            elif rec is not None:
                yield rec
            if isinstance(rec, Footer):
                if data[end:end + 8] != MAGIC:
                    report.errors.append("the file ends without its closing magic bytes (cut after the footer)")
                report.complete = not report.damaged_regions and not report.errors
                return
            pos = end
            continue
        if start_damage is None:
            start_damage = pos
        nxt = data.find(b"\x06", pos + 1)
        if nxt < 0:
            break
        pos = nxt
    start = start_damage if start_damage is not None else pos
    report.bytes_lost += n - start
    if runs_past_end or start_damage is None:
        report.truncated = True
    else:
        report.damaged_regions.append((start, n))


def _too_deep(obj: Any, limit: int = MAX_NESTING) -> bool:
    stack = [(obj, 1)]
    while stack:
        o, d = stack.pop()
        if d > limit:
            return True
        if isinstance(o, dict):
            stack.extend((v, d + 1) for v in o.values() if isinstance(v, (dict, list)))
        elif isinstance(o, list):
            stack.extend((v, d + 1) for v in o if isinstance(v, (dict, list)))
    return False


def _no_constants(name: str) -> None:
    raise ValueError(f"{name} is not JSON")


_DECODER = json.JSONDecoder(parse_constant=_no_constants)


def decode_json(data: bytes) -> tuple[dict | None, str]:
    """(message, "") or (None, why it is unreadable): never raises."""
    if len(data) > MAX_MESSAGE_BYTES:
        return None, f"a message of {len(data)} bytes, over the {MAX_MESSAGE_BYTES}-byte limit"
    try:
        msg = _DECODER.decode(data.decode("utf-8"))
    except UnicodeDecodeError:
        return None, "not UTF-8 text"
    except RecursionError:
        return None, f"JSON nested deeper than {MAX_NESTING} levels"
    except ValueError as e:
        return None, f"not JSON ({str(e)[:60]})"
    if not isinstance(msg, dict):
        return None, f"a JSON {type(msg).__name__}, not an object"
    if data.count(b"[") + data.count(b"{") > MAX_NESTING and _too_deep(msg):
        return None, f"JSON nested deeper than {MAX_NESTING} levels"
    return msg, ""


def _read_bytes(path: Path) -> bytes:
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise LogReadError(f"{path}: {size} bytes, over the {MAX_FILE_BYTES}-byte limit of a session log. "
                               "Fix: this is not a session log (or split it with `mcap filter`)")
        return path.read_bytes()
    except LogReadError:
        raise
    except IsADirectoryError:
        raise LogReadError(f"{path}: is a folder, not a log file") from None
    except OSError as e:
        raise LogReadError(f"{path}: cannot be read ({e.strerror or e}). Fix: check the file's "
                           "permissions and that the disk is mounted") from None


def read_segment(path: str | Path) -> tuple[list, SegmentReport, list]:
    """(messages [(channel, dict)], report, metadata [(name, dict)]) of one MCAP file."""
    messages, report, metadata, _ = read_segment_full(path)
    return messages, report, metadata


def read_segment_full(path: str | Path) -> tuple[list, SegmentReport, list, list]:
    """read_segment plus the file's attachments [(name, media_type, bytes)]."""
    path = Path(path)
    data = _read_bytes(path)
    report = SegmentReport(str(path), bytes_total=len(data))
    channels: dict[int, str] = {}
    messages, metadata, attachments = [], [], []
    if not data:
        report.truncated = True
        report.errors.append("empty file")
        return messages, report, metadata, attachments
    for rec in _records(data, report):
        if isinstance(rec, Channel):
            channels[rec.id] = rec.topic
        elif isinstance(rec, Message):
            topic = channels.get(rec.channel_id)
            if topic is None and 1 <= rec.channel_id <= len(CHANNELS):
                topic = CHANNELS[rec.channel_id - 1]  # our writer registers channels in this order
            msg, why = decode_json(rec.data)
            if msg is None or topic is None:
                report.bad_messages += 1
                why = why or f"channel id {rec.channel_id} is not registered"
                if len(report.bad_reasons) < 3 and why not in report.bad_reasons:
                    report.bad_reasons.append(why)
                continue
            messages.append((topic, msg))
            t = msg.get("t_mono")
            if isinstance(t, (int, float)) and not isinstance(t, bool):
                report.last_t_mono = float(t)
        elif isinstance(rec, Metadata):
            metadata.append((rec.name, dict(rec.metadata)))
        elif isinstance(rec, Attachment):
            attachments.append((rec.name, rec.media_type, bytes(rec.data)))
        elif isinstance(rec, Statistics):
            report.expected_messages = rec.message_count
    report.messages = len(messages)
    return messages, report, metadata, attachments


def session_files(path: str | Path) -> list[Path]:
    """The log files of a participant folder (in order) or of one .mcap file; FileNotFoundError if none."""
    path = Path(path)
    if path.is_dir():
        files = segment_paths(path)
        if not files:
            raise FileNotFoundError(f"{path}: no session.mcap in this folder")
        return files
    if path.is_file():
        return [path]
    raise FileNotFoundError(f"{path}: no such session folder or log file")


def read_session(path: str | Path) -> SessionLog:
    """Read a participant folder (all segments in order) or one MCAP file, salvaging damage."""
    files = session_files(path)
    log = SessionLog(str(path), [], [])
    for f in files:
        msgs, rep, meta, att = read_segment_full(f)
        log.messages.extend(msgs)
        log.segments.append(rep)
        log.metadata.extend(meta)
        log.attachments.extend(att)
    for i, (ch, m) in enumerate(log.messages):
        miss = missing_fields(ch, m)
        if miss:
            log.missing.append((i, ch, miss))
    return log


# -- reading only the ends of a session ------------------------------------------------------------
@dataclasses.dataclass
class SegmentEnds:
    """What the head and tail of a log say, read without reading the rest (see `read_ends`)."""

    start: dict | None = None       # the first /session message of the first segment
    clock: dict | None = None       # the "clock" metadata of the first segment
    ended: bool | None = None       # the last segment's last chunk holds the session's end (None: unknown)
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
            if opcode not in _VALID_OPCODES or length > MAX_CHUNK_BYTES:
                return
            body = f.read(length)
            if len(body) < length:
                return
            report.append(1)
            try:
                rec = _parse_record(opcode, body)
                inner = _chunk_records(rec) if isinstance(rec, Chunk) else [rec]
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
            chunk = _parse_record(Opcode.CHUNK, f.read(length))
            ended = False
            for rec in _chunk_records(chunk):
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
