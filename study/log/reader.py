"""Reading a session's log front to back, salvaging what a kill, a cut or damage left readable.

The reader always streams record by record (it never trusts the footer), so a truncated file reads
up to its last complete chunk; a damaged region is skipped by resynchronising on the next chunk
whose CRC checks. Nothing in a file can make it raise a traceback: bad JSON, bad UTF-8, nesting
deeper than `MAX_NESTING`, records or chunks over the size limits each become a counted, named
problem in the segment's report (docs/log-format.md, "Limits").

Beside it: `mcap_scan` (one record, one chunk, one message's JSON: shared with `peek`), `peek` (a
session's start and end in O(1) records), `paths` (which files are a session's segments).
"""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path
from typing import Any, Iterator

from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, ChunkIndex, Footer, Header, Message, Metadata, Statistics

from study.log.errors import LogReadError
from study.log.mcap_scan import MAGIC, VALID_OPCODES, chunk_records, decode_json, parse_record
from study.log.paths import session_files
from study.log.records import CHANNELS, missing_fields

MAX_FILE_BYTES = 4 << 30        # a log file larger than this is refused with a clear error


@dataclasses.dataclass
class SegmentReport:
    """What reading one log file found: messages read against what its summary lists, bytes lost,
    damaged regions, truncation, dropped messages and their reasons, and its identity."""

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
    # what the file says it holds, checked against what was read (docs/log-format.md, "Integrity")
    missing: dict = dataclasses.field(default_factory=dict)   # channel -> messages the summary lists, not read
    doubled: dict = dataclasses.field(default_factory=dict)   # channel -> messages read twice (dropped)
    missing_chunks: int = 0      # chunks the summary's chunk index lists that the file no longer holds
    doubled_chunks: int = 0      # chunks found twice (the copy's messages dropped)
    unindexed_chunks: int = 0    # chunks the summary's chunk index does not list
    sequence_gaps: int = 0       # messages missing by their sequence numbers (no summary to name channels)
    copy_of: str | None = None   # this file repeats the segment `copy_of` (same session id and segment)
    identity: str | None = None  # session id + segment index (in older logs: a hash of all its messages)

    @property
    def integrity_ok(self) -> bool:
        """Everything the file says it holds was read once (nothing missing, doubled or copied)."""
        return not (self.missing or self.doubled or self.missing_chunks or self.doubled_chunks
                    or self.unindexed_chunks or self.sequence_gaps or self.copy_of)

    @property
    def ok(self) -> bool:
        """The file read whole: complete, no errors, no dropped messages, integrity ok."""
        return self.complete and not self.errors and not self.bad_messages and self.integrity_ok

    def integrity(self) -> list[str]:
        """What the file says it holds and the reader did not find once (empty when all agrees)."""
        out = []
        if self.copy_of:
            how = ("the same messages" if (self.identity or "").startswith("content:")
                   else "the same session id and segment number")
            out.append(f"a copy of {Path(self.copy_of).name} ({how}): the {sum(self.doubled.values())} message(s) "
                       f"it repeats were read once, from {Path(self.copy_of).name}"
                       + (f"; {self.messages} it adds were kept" if self.messages else ""))
        if self.missing_chunks:
            out.append(f"{self.missing_chunks} chunk(s) the file's index lists are missing")
        if self.doubled_chunks:
            out.append(f"{self.doubled_chunks} chunk(s) appear twice (read once)")
        if self.unindexed_chunks:
            out.append(f"{self.unindexed_chunks} chunk(s) are not in the file's index")
        if self.missing:
            out.append(f"{sum(self.missing.values())} of the {self.expected_messages} messages the summary lists "
                       "are missing (lost): " + _per_channel(self.missing))
        if self.doubled and not self.copy_of:
            out.append(f"{sum(self.doubled.values())} message(s) doubled (counted once): " + _per_channel(self.doubled))
        if self.sequence_gaps:
            out.append(f"{self.sequence_gaps} message(s) missing by their sequence numbers (channels unknown: "
                       "the file has no summary)")
        return out

    def describe(self) -> str:
        """One line for people: 'complete, N messages', or what was recovered and what was lost and why."""
        name = Path(self.path).name
        if self.ok:
            return f"{name}: complete, {self.messages} messages"
        parts = [f"{name}: recovered {self.messages} messages"
                 + (f" (up to t_mono {self.last_t_mono:.1f} s)" if self.last_t_mono is not None and self.messages else "")]
        if self.truncated:
            parts.append("the file ends mid-record (killed or cut while writing): the unflushed tail, "
                         "at most the last second before the interruption, is lost")
        if self.damaged_regions:
            parts.append(f"skipped {len(self.damaged_regions)} damaged region(s): "
                         + ", ".join(f"bytes {a}-{b}" for a, b in self.damaged_regions))
        if self.bytes_lost:
            parts.append(f"{self.bytes_lost} of {self.bytes_total} bytes unreadable")
        parts += self.integrity()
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
        """Some segment did not read whole (see each SegmentReport)."""
        return any(not s.ok for s in self.segments)

    @property
    def complete(self) -> bool:
        """There is at least one segment and every one read whole."""
        return bool(self.segments) and not self.salvaged

    def channel(self, name: str) -> list[dict]:
        """The messages of one channel (e.g. "/phase"), in write order."""
        return [m for ch, m in self.messages if ch == name]

    def where(self, channel: str, **fields: Any) -> list[dict]:
        """The messages of `channel` whose fields equal `fields`, e.g. where("/phase", event="enter")."""
        return [m for ch, m in self.messages if ch == channel and all(m.get(k) == v for k, v in fields.items())]

    def report(self) -> str:
        """A few lines: messages and segments, each segment's description, messages lacking required fields."""
        lines = [f"{self.path}: {len(self.messages)} messages in {len(self.segments)} segment(s)"
                 + (" (salvaged)" if self.salvaged else "")]
        lines += ["  " + s.describe() for s in self.segments]
        if self.missing:
            lines.append(f"  {len(self.missing)} message(s) lack required fields, e.g. "
                         f"{self.missing[0][1]} missing {', '.join(self.missing[0][2])}")
        return "\n".join(lines)


def _per_channel(counts: dict) -> str:
    return ", ".join(f"{n} on {ch}" for ch, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


#: yielded by `_records` after the last record of a chunk
END_OF_CHUNK = object()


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
            if opcode in VALID_OPCODES and end <= n and (start_damage is None or opcode == Opcode.CHUNK):
                try:
                    rec = parse_record(opcode, data[pos + 9:end])
                    inner = chunk_records(rec) if isinstance(rec, Chunk) else None
                    ok = True
                except Exception as e:  # damaged record (any parse failure of foreign bytes)
                    if start_damage is None:
                        report.errors.append(f"damaged record at byte {pos}: {type(e).__name__}")
            elif start_damage is None and opcode in VALID_OPCODES:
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
                yield rec
                yield from inner
                yield END_OF_CHUNK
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
    seg = _read_checked(Path(path))
    return seg.messages, seg.report, seg.metadata, seg.attachments


@dataclasses.dataclass
class _Segment:
    """One file as read: its messages with their MCAP sequence numbers, the report, metadata, attachments."""

    messages: list
    sequences: list
    report: SegmentReport
    metadata: list
    attachments: list


def _chunk_key(chunk: Chunk) -> tuple:
    return (chunk.message_start_time, chunk.message_end_time, chunk.uncompressed_size, len(chunk.data))


def _index_key(ci: ChunkIndex) -> tuple:
    return (ci.message_start_time, ci.message_end_time, ci.uncompressed_size, ci.compressed_size)


def _read_checked(path: Path) -> _Segment:
    """Read one file and check what was read against what it says it holds.

    A chunk read a second time (same bytes) and a message whose sequence number was read before are
    dropped and counted as doubled; the summary's per-channel message counts and chunk index say what
    is missing; without a summary (a killed writer), gaps in our writer's sequence numbers 1, 2, 3, ...
    do. Sequence numbers are trusted only in files our writer (or repair) wrote: other writers may
    number per channel, or not at all."""
    import hashlib

    data = _read_bytes(path)
    report = SegmentReport(str(path), bytes_total=len(data))
    seg = _Segment([], [], report, [], [])
    if not data:
        report.truncated = True
        report.errors.append("empty file")
        return seg
    channels: dict[int, str] = {}
    read_count: dict[int, int] = {}
    doubled: dict[int, int] = {}
    seen_chunks: set = set()
    chunk_keys: list = []
    chunk_index: list = []
    seen_seq: set = set()
    stats: Statistics | None = None
    library = ""
    skipping = False  # inside a chunk read before
    content = hashlib.sha256()  # of every message kept: an older log's segment identity
    for rec in _records(data, report):
        if rec is END_OF_CHUNK:
            skipping = False
        elif isinstance(rec, Chunk):
            key = (_chunk_key(rec), rec.uncompressed_crc, hashlib.sha1(rec.data).digest())
            chunk_keys.append(_chunk_key(rec))
            if key in seen_chunks:
                report.doubled_chunks += 1
                skipping = True
            seen_chunks.add(key)
        elif isinstance(rec, Channel):
            channels[rec.id] = rec.topic
        elif isinstance(rec, Message):
            numbered = rec.sequence > 0 and library.startswith(LIBRARY_PREFIX)  # ours: 1, 2, 3, ... a segment
            if skipping or (numbered and rec.sequence in seen_seq):
                doubled[rec.channel_id] = doubled.get(rec.channel_id, 0) + 1
                continue
            if numbered:
                seen_seq.add(rec.sequence)
            read_count[rec.channel_id] = read_count.get(rec.channel_id, 0) + 1
            content.update(struct.pack("<HQI", rec.channel_id, rec.sequence, len(rec.data)))
            content.update(rec.data)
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
            seg.messages.append((topic, msg))
            seg.sequences.append(rec.sequence)
            t = msg.get("t_mono")
            if isinstance(t, (int, float)) and not isinstance(t, bool):
                report.last_t_mono = float(t)
        elif isinstance(rec, Metadata):
            seg.metadata.append((rec.name, dict(rec.metadata)))
        elif isinstance(rec, Attachment):
            seg.attachments.append((rec.name, rec.media_type, bytes(rec.data)))
        elif isinstance(rec, Statistics):
            stats = rec
            report.expected_messages = rec.message_count
        elif isinstance(rec, ChunkIndex):
            chunk_index.append(_index_key(rec))
        elif isinstance(rec, Header):
            library = rec.library
    report.messages = len(seg.messages)

    def topic_of(cid: int) -> str:
        return channels.get(cid) or f"channel {cid}"

    for cid, n in doubled.items():
        report.doubled[topic_of(cid)] = report.doubled.get(topic_of(cid), 0) + n
    if stats is not None:
        for cid in set(stats.channel_message_counts) | set(read_count):
            want, got = stats.channel_message_counts.get(cid, 0), read_count.get(cid, 0)
            if want > got:
                report.missing[topic_of(cid)] = want - got
            elif got > want:  # more than the file says it holds, beyond the exact copies dropped above
                report.doubled[topic_of(cid)] = report.doubled.get(topic_of(cid), 0) + got - want
    if chunk_index:
        listed: dict = {}
        for k in chunk_index:
            listed[k] = listed.get(k, 0) + 1
        found: dict = {}
        for k in chunk_keys:
            found[k] = found.get(k, 0) + 1
        report.missing_chunks = sum(max(0, n - found.get(k, 0)) for k, n in listed.items())
        report.unindexed_chunks = sum(max(0, n - listed.get(k, 0)) for k, n in found.items()) - report.doubled_chunks
        report.unindexed_chunks = max(0, report.unindexed_chunks)
    if stats is None and library.startswith(LIBRARY_PREFIX) and seen_seq:
        # our writers number a segment's messages 1, 2, 3, ...: a gap before the last one read is lost data
        report.sequence_gaps = max(seen_seq) - len(seen_seq)
    meta = dict(seg.metadata)
    segment_meta = meta.get("segment", {})
    if segment_meta.get("session_id"):
        report.identity = f"{segment_meta['session_id']}/{segment_meta.get('index', '')}"
    elif read_count:  # no session id (logs before it): only an exact copy is recognised
        report.identity = f"content:{content.hexdigest()[:32]}"
    return seg


#: `library` in the MCAP header of the files our writer and `repair` write
LIBRARY_PREFIX = "ckf-study"


def read_session(path: str | Path) -> SessionLog:
    """Read a participant folder (all segments in order) or one MCAP file, salvaging damage.

    Segments are known by their content (session id + segment number; in older logs, all their
    messages): a file that repeats an earlier segment is reported as a copy, and only its messages
    the earlier one lacks (by sequence number) are added."""
    files = session_files(path)
    log = SessionLog(str(path), [], [])
    by_identity: dict[str, tuple[str, set]] = {}
    for f in files:
        seg = _read_checked(f)
        rep = seg.report
        msgs = seg.messages
        earlier = by_identity.get(rep.identity) if rep.identity else None
        if earlier is not None:
            rep.copy_of, seen = earlier
            # only messages numbered and new are added (a copy whose writer numbers nothing adds nothing)
            keep = [i for i, q in enumerate(seg.sequences) if q > 0 and q not in seen]
            dropped: dict[str, int] = {}
            for i in set(range(len(msgs))) - set(keep):
                dropped[msgs[i][0]] = dropped.get(msgs[i][0], 0) + 1
            for ch, n in dropped.items():
                rep.doubled[ch] = rep.doubled.get(ch, 0) + n
            seen.update(seg.sequences[i] for i in keep)
            msgs = [msgs[i] for i in keep]
            rep.messages = len(msgs)
        else:
            if rep.identity:
                by_identity[rep.identity] = (str(f), set(seg.sequences))
            log.metadata.extend(seg.metadata)
            log.attachments.extend(seg.attachments)
        log.messages.extend(msgs)
        log.segments.append(rep)
    for i, (ch, m) in enumerate(log.messages):
        miss = missing_fields(ch, m)
        if miss:
            log.missing.append((i, ch, miss))
    return log
