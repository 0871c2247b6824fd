"""The session log: MCAP writing, reading across resume segments, salvage and repair.

Format: docs/log-format.md (the contract). In short: one folder per participant holding
`session.mcap` (+ `session.1.mcap`, ... one per resume), JSON messages on one channel per kind
of event, JSON Schemas from `study.log_schemas`, zstd chunks, flushed at least once a second.

Writing:  ``w = SessionWriter(folder, mono=clock_fn); w.write("/phase", {...}); w.close()``.
  The open segment holds an exclusive `flock`; a second writer for the same folder (e.g. a
  `--resume` while the session still runs elsewhere) raises `SegmentLocked` instead of
  interleaving two runs' segments.
  A background thread flushes (closes the open chunk, flushes the file) whenever something is
  unflushed and 0.5 s have passed, so a `kill -9` loses at most the last second;
  `w.flush(sync=True)` also fsyncs (the runner does so on every phase change).
Reading:  ``log = read_session(folder_or_file)``: `log.messages` is a list of (channel, dict)
  in write order across segments; `log.segments` says per file what was recovered and lost;
  `log.report()` is a human summary. The reader always streams record by record (it never
  trusts the footer), so truncated files read up to their last complete chunk; a damaged
  region is skipped by resynchronising on the next chunk whose CRC checks.
Repair:   ``repair(src, dst=None)`` writes the salvaged messages to a NEW file (never the
  original; default `<name>.repaired.mcap`).
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import re
import struct
import threading
import time
import zlib
from pathlib import Path
from typing import Any, Callable, Iterator

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema, Statistics
from mcap.stream_reader import breakup_chunk
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from study.log_schemas import CHANNELS, missing_fields, schema_bytes

MAGIC = b"\x89MCAP0\r\n"
SEGMENT_RE = re.compile(r"^session(?:\.(\d+))?\.mcap$")
LIBRARY = "ckf-study"
FLUSH_INTERVAL_S = 0.5


def segment_paths(folder: str | Path) -> list[Path]:
    """The folder's log segments in order: session.mcap, session.1.mcap, session.2.mcap, ..."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = []
    for p in folder.iterdir():
        m = SEGMENT_RE.match(p.name)
        if m and p.is_file():
            found.append((int(m.group(1) or 0), p))
    return [p for _, p in sorted(found)]


def next_segment_path(folder: str | Path) -> tuple[int, Path]:
    segs = segment_paths(folder)
    if not segs:
        return 0, Path(folder) / "session.mcap"
    m = SEGMENT_RE.match(segs[-1].name)
    k = int(m.group(1) or 0) + 1
    return k, Path(folder) / f"session.{k}.mcap"


class SegmentLocked(RuntimeError):
    """Another open SessionWriter (usually another process) is writing a segment of this folder."""


def _try_lock(f) -> bool:
    """An exclusive advisory lock on an open file, without waiting; True where locks are unsupported.

    The lock belongs to the open file and goes away with it, also when the process is killed."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover (Windows)
        return True
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False
    except OSError:  # a file system without locks: do not refuse to log
        return True


def _check_unlocked(folder: Path) -> None:
    for seg in segment_paths(folder):
        try:
            with open(seg, "rb") as f:
                if not _try_lock(f):
                    raise SegmentLocked(f"{seg} is being written by another process")
        except OSError:
            continue


def _json_default(o: Any) -> Any:
    try:
        import numpy as np
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    if dataclasses.is_dataclass(o):
        return dataclasses.asdict(o)
    if isinstance(o, (set, tuple)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


class SessionWriter:
    """Writes one new log segment in `folder` (never overwrites an existing file)."""

    def __init__(self, folder: str | Path, *, mono: Callable[[], float] | None = None,
                 wall: Callable[[], float] = time.time, chunk_size: int = 256 * 1024,
                 flush_interval: float = FLUSH_INTERVAL_S, background_flush: bool = True):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        _check_unlocked(self.folder)  # one writer per participant: no two runs interleave segments
        self.segment, self.path = next_segment_path(self.folder)
        try:
            self._file = open(self.path, "xb")
        except FileExistsError:  # another process created this segment a moment ago
            raise SegmentLocked(f"{self.path} was just created by another process") from None
        _try_lock(self._file)  # held while this segment is open (released on close or death)
        t0 = time.monotonic()
        self._mono = mono or (lambda: time.monotonic() - t0)
        self._wall = wall
        self._lock = threading.RLock()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(library=LIBRARY)
        self._channels: dict[str, int] = {}
        for ch in CHANNELS:
            sid = self._writer.register_schema(f"study{ch.replace('/', '.')}", SchemaEncoding.JSONSchema,
                                               schema_bytes(ch))
            self._channels[ch] = self._writer.register_channel(ch, MessageEncoding.JSON, sid)
        self._seq = 0
        self._dirty = False
        self._last_flush = time.monotonic()
        self._closed = False
        self.messages_written = 0
        self._writer.add_metadata("segment", {"index": str(self.segment), "library": LIBRARY})
        self._file.flush()
        self._stop = threading.Event()
        self._flush_interval = flush_interval
        self._thread = None
        if background_flush:
            self._thread = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
            self._thread.start()

    # -- writing ---------------------------------------------------------------------------
    def write(self, channel: str, message: dict) -> dict:
        """Log one message; adds t_mono and t_wall unless given. Returns the message as written."""
        if channel not in self._channels:
            raise ValueError(f"unknown log channel {channel!r}; channels: {', '.join(self._channels)}")
        msg = dict(message)
        msg.setdefault("t_mono", float(self._mono()))
        msg.setdefault("t_wall", float(self._wall()))
        data = json.dumps(msg, default=_json_default, allow_nan=False).encode()
        t_ns = int(msg["t_wall"] * 1e9)
        with self._lock:
            if self._closed:
                raise RuntimeError(f"{self.path}: log already closed")
            self._seq += 1
            self._writer.add_message(self._channels[channel], log_time=t_ns, publish_time=t_ns, data=data,
                                     sequence=self._seq)
            self._dirty = True
            self.messages_written += 1
            if time.monotonic() - self._last_flush >= self._flush_interval:
                self._flush_locked()
        return msg

    def metadata(self, name: str, data: dict[str, str]) -> None:
        with self._lock:
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def _flush_locked(self, sync: bool = False) -> None:
        self._writer.flush()
        if sync:
            os.fsync(self._file.fileno())
        self._dirty = False
        self._last_flush = time.monotonic()

    def flush(self, sync: bool = False) -> None:
        with self._lock:
            if not self._closed:
                self._flush_locked(sync)

    def _flush_loop(self) -> None:
        while not self._stop.wait(self._flush_interval / 2):
            with self._lock:
                if self._closed:
                    return
                if self._dirty and time.monotonic() - self._last_flush >= self._flush_interval:
                    self._flush_locked()

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
        self._stop.set()

    def __enter__(self) -> "SessionWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# -- reading -------------------------------------------------------------------------------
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
            parts.append(f"{self.bad_messages} unreadable message(s) dropped")
        parts += self.errors
        return "; ".join(parts)


@dataclasses.dataclass
class SessionLog:
    path: str
    messages: list  # [(channel, dict)] in write order
    segments: list  # [SegmentReport]
    metadata: list = dataclasses.field(default_factory=list)  # [(name, dict)]
    missing: list = dataclasses.field(default_factory=list)  # [(index, channel, [fields])]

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
                 Opcode.DATA_END: DataEnd}


def _parse_record(opcode: int, body: bytes):
    """The record, or None for those the reader does not need (header, indexes, attachments, ...)."""
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    record_type = _RECORD_TYPES.get(opcode)
    return record_type.read(stream) if record_type else None


def _chunk_records(chunk: Chunk) -> list:
    if chunk.uncompressed_crc == 0:
        return breakup_chunk(chunk, validate_crc=False)
    records = breakup_chunk(chunk, validate_crc=True)
    return records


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
                except Exception as e:  # damaged record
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


def read_segment(path: str | Path) -> tuple[list, SegmentReport, list]:
    """(messages [(channel, dict)], report, metadata [(name, dict)]) of one MCAP file."""
    path = Path(path)
    data = path.read_bytes()
    report = SegmentReport(str(path), bytes_total=len(data))
    channels: dict[int, str] = {}
    messages, metadata = [], []
    if not data:
        report.truncated = True
        report.errors.append("empty file")
        return messages, report, metadata
    for rec in _records(data, report):
        if isinstance(rec, Channel):
            channels[rec.id] = rec.topic
        elif isinstance(rec, Message):
            topic = channels.get(rec.channel_id)
            if topic is None and 1 <= rec.channel_id <= len(CHANNELS):
                topic = CHANNELS[rec.channel_id - 1]  # our writer registers channels in this order
            try:
                msg = json.loads(rec.data)
                if topic is None or not isinstance(msg, dict):
                    raise ValueError
            except ValueError:
                report.bad_messages += 1
                continue
            messages.append((topic, msg))
            if isinstance(msg.get("t_mono"), (int, float)):
                report.last_t_mono = float(msg["t_mono"])
        elif isinstance(rec, Metadata):
            metadata.append((rec.name, dict(rec.metadata)))
        elif isinstance(rec, Statistics):
            report.expected_messages = rec.message_count
    report.messages = len(messages)
    return messages, report, metadata


def read_session(path: str | Path) -> SessionLog:
    """Read a participant folder (all segments in order) or one MCAP file, salvaging damage."""
    path = Path(path)
    if path.is_dir():
        files = segment_paths(path)
        if not files:
            raise FileNotFoundError(f"{path}: no session.mcap in this folder")
    elif path.is_file():
        files = [path]
    else:
        raise FileNotFoundError(f"{path}: no such session folder or log file")
    log = SessionLog(str(path), [], [])
    for f in files:
        msgs, rep, meta = read_segment(f)
        log.messages.extend(msgs)
        log.segments.append(rep)
        log.metadata.extend(meta)
    for i, (ch, m) in enumerate(log.messages):
        miss = missing_fields(ch, m)
        if miss:
            log.missing.append((i, ch, miss))
    return log


@dataclasses.dataclass
class RepairReport:
    source: str
    destination: str
    messages: int
    segment: SegmentReport

    def __str__(self) -> str:
        return f"{self.source} -> {self.destination}: wrote {self.messages} messages. {self.segment.describe()}"


def repair(src: str | Path, dst: str | Path | None = None) -> RepairReport:
    """Copy what can be salvaged from `src` into a NEW, complete MCAP file (never overwrites)."""
    src = Path(src)
    dst = Path(dst) if dst else src.with_name(src.name[:-len(".mcap")] + ".repaired.mcap"
                                             if src.name.endswith(".mcap") else src.name + ".repaired.mcap")
    if dst.resolve() == src.resolve():
        raise ValueError(f"repair never overwrites the original: choose a destination other than {src}")
    if dst.exists():
        raise FileExistsError(f"{dst} exists; remove it or choose another destination")
    messages, report, metadata = read_segment(src)
    with open(dst, "xb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(library=LIBRARY + " repair")
        ids = {}
        for ch in CHANNELS:
            sid = w.register_schema(f"study{ch.replace('/', '.')}", SchemaEncoding.JSONSchema, schema_bytes(ch))
            ids[ch] = w.register_channel(ch, MessageEncoding.JSON, sid)
        for name, meta in metadata:
            w.add_metadata(name, meta)
        w.add_metadata("repair", {"source": str(src), "recovered_messages": str(len(messages)),
                                  "report": report.describe()})
        for i, (ch, m) in enumerate(messages, 1):
            if ch not in ids:
                sid = w.register_schema(f"study{ch.replace('/', '.')}", SchemaEncoding.JSONSchema, b"{}")
                ids[ch] = w.register_channel(ch, MessageEncoding.JSON, sid)
            t_ns = int(float(m.get("t_wall", 0.0)) * 1e9)
            w.add_message(ids[ch], log_time=t_ns, publish_time=t_ns, data=json.dumps(m).encode(), sequence=i)
        w.finish()
    return RepairReport(str(src), str(dst), len(messages), report)


# -- skill export ----------------------------------------------------------------------------
def skill_filename(position: int, condition: str, task: str, pre_edit: bool = False) -> str:
    return f"{position}_{condition}_{task}{'_pre_edit' if pre_edit else ''}.json"


def export_skill(folder: str | Path, position: int, condition: str, task: str, skill: dict,
                 pre_edit: bool = False) -> Path:
    """Write a condition's skill (`Skill.to_dict()`) next to the log, atomically."""
    path = Path(folder) / skill_filename(position, condition, task, pre_edit)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(skill, indent=2) + "\n")
    tmp.replace(path)
    return path
