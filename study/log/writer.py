"""Writing one log segment: JSON messages on schema'd channels, flushed at least once a second.

``w = SessionWriter(folder, mono=clock_fn); w.write(PhaseRecord.of(event="enter", ...)); w.close()``.
- Typed: `write` takes records of study.log.records only (a dict is a TypeError naming the
  channel's record type), so what is written has the fields the schema documents.
- One writer per participant: the open segment holds an exclusive `flock`; a second writer for the
  same folder raises `SegmentLocked` instead of interleaving two runs' segments.
- A background thread flushes (closes the open chunk, flushes the file) whenever something is
  unflushed and 0.5 s have passed, so a `kill -9` loses at most the last second;
  `w.flush(sync=True)` also fsyncs.
- The clock (docs/log-format.md, "Time"): MCAP log_time = publish_time = epoch + t_mono. The epoch
  is the wall-clock time at t_mono = 0 for a person's session and the fixed SIMULATED_EPOCH for a
  simulated one; a resumed segment takes the epoch its first segment recorded, so all segments
  run on one clock and a player that goes by log_time shows the session as long as it was.
- Self-describing: the first /session start or resume record also becomes MCAP Metadata
  ("session": participant, protocol, order, versions, simulated) and the protocol file, when its
  bytes still hash to the recorded sha256, an MCAP Attachment. `metadata=` and `attachments=`
  add more.
- A disk that fills up or a folder that cannot be written raises one `LogWriteError` naming the
  folder; what was flushed before stays readable (and the session can be resumed).
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import os
import platform
import threading
import time
from pathlib import Path
from typing import Any, Callable

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from study.log.errors import LogWriteError, SegmentLocked
from study.log.paths import next_segment_path, segment_paths
from study.log.records import CHANNELS, Record, schema_bytes

LIBRARY = "ckf-study"
FLUSH_INTERVAL_S = 0.5
SIMULATED_EPOCH = 1767225600.0  # 2026-01-01T00:00:00Z: a simulated session's t_mono = 0
CLOCK_METADATA = "clock"
SESSION_METADATA = "session"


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
    if isinstance(o, Record):
        return o.to_dict()
    if dataclasses.is_dataclass(o):
        return dataclasses.asdict(o)
    if isinstance(o, (set, tuple)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def _not_a_record(first: Any, rest: tuple) -> str:
    """Why SessionWriter.write refused its arguments, naming the channel and the record type to build."""
    from study.log.records import BY_CHANNEL

    channel = first if isinstance(first, str) else getattr(first, "channel", None)
    cls = BY_CHANNEL.get(channel) if isinstance(channel, str) else None
    what = type(rest[0] if isinstance(first, str) and rest else first).__name__
    fix = (f"build {cls.__name__}.of(...) for {channel}" if cls is not None
           else f"{channel!r} is no log channel; channels: {', '.join(BY_CHANNEL)}" if isinstance(channel, str)
           else "build the record of its channel, e.g. PhaseRecord.of(...) for /phase")
    return (f"SessionWriter.write takes one record of study.log.records, not {what}"
            + (f" on {channel}" if isinstance(channel, str) else "") + f": {fix}")


def _session_id(folder: Path, path: Path) -> str:
    """The id every segment of one session carries (the first segment's; a new one for a new session), so
    a reader knows a copied segment file from the next segment of the session (docs/log-format.md)."""
    import uuid

    from study.log.peek import recorded_session_id

    return recorded_session_id(folder, before=path) or uuid.uuid4().hex


def write_error(folder: Path, path: Path | None, e: OSError, written: int = 0) -> LogWriteError:
    """One clear message for a write that failed: which folder, why, that nothing before is lost, the fix."""
    why = e.strerror or str(e)
    if e.errno == errno.ENOSPC or e.errno == errno.EDQUOT:
        fix = ("the disk is full. Everything flushed before is kept"
               + (f" in {path}" if path else "") + ". Fix: free space on that disk, then continue the "
               "session with --resume")
    elif e.errno in (errno.ENOTDIR, errno.EEXIST):
        fix = "a part of this path is a file, not a folder. Fix: choose another output folder"
    elif e.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
        fix = "this folder cannot be written. Fix: choose a writable output folder (or fix its permissions)"
    else:
        fix = "the session log could not be written. Fix: check the disk, then continue with --resume"
    err = LogWriteError(e.errno or errno.EIO, f"{folder}: {why}: {fix}"
                        + (f" ({written} messages were written)" if written else ""))
    err.folder = folder
    return err


def protocol_attachment(path: str | None, sha256: str | None) -> bytes | None:
    """The protocol file's bytes when they still hash to the sha256 the session recorded, else None."""
    if not path or not sha256:
        return None
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    if hashlib.sha256(data).hexdigest() == sha256:
        return data
    try:  # the protocol loader hashes the text as read, with universal newlines
        text = data.decode().replace("\r\n", "\n").replace("\r", "\n")
    except UnicodeDecodeError:
        return None
    return data if hashlib.sha256(text.encode()).hexdigest() == sha256 else None


def session_metadata(msg: dict) -> dict[str, str]:
    """The MCAP Metadata 'session' record of a /session start or resume message (all values strings)."""
    proto = msg.get("protocol") if isinstance(msg.get("protocol"), dict) else {}
    study = proto.get("study") if isinstance(proto.get("study"), dict) else {}
    a = msg.get("assignment") if isinstance(msg.get("assignment"), dict) else {}
    out = {"participant": str(msg.get("participant", "")), "event": str(msg.get("event", "")),
           "protocol_name": str(study.get("name", "")), "protocol_sha256": str(msg.get("protocol_sha256") or ""),
           "protocol_path": str(msg.get("protocol_path") or ""),
           "condition_order": ",".join(str(c) for c in a.get("order") or []),
           "tasks": ",".join(str(t) for t in a.get("tasks") or []),
           "simulated": "true" if msg.get("simulated") else "false",
           "platform": platform.platform(), "python": platform.python_version()}
    if isinstance(msg.get("segment"), int):
        out["segment"] = str(msg["segment"])
    if msg.get("group") is not None:  # the between-subjects level
        out["group"] = str(msg["group"])
    for k, v in (msg.get("software") or {}).items() if isinstance(msg.get("software"), dict) else ():
        out[f"version.{k}"] = str(v)
    return out


class SessionWriter:
    """Writes one new log segment in `folder` (never overwrites an existing file).

    mono: the session clock (seconds; default: time since construction). wall: Unix time.
    epoch: Unix seconds at t_mono = 0, the origin of MCAP log_time (default: see the module
    docstring). simulated: the session is simulated (default: as its first /session record says).
    metadata: {name: {key: value}} MCAP Metadata records to add; attachments: [(name, media_type,
    bytes)] MCAP Attachments to add. describe: derive the session metadata and the protocol
    attachment from the /session start/resume record."""

    def __init__(self, folder: str | Path, *, mono: Callable[[], float] | None = None,
                 wall: Callable[[], float] = time.time, chunk_size: int = 256 * 1024,
                 flush_interval: float = FLUSH_INTERVAL_S, background_flush: bool = True,
                 epoch: float | None = None, simulated: bool | None = None,
                 metadata: dict[str, dict] | None = None,
                 attachments: list[tuple[str, str, bytes]] | None = None, describe: bool = True):
        self.folder = Path(folder)
        self.path: Path | None = None
        # set first: close() on a writer whose construction failed (found by a signal handler) is a no-op
        self._lock = threading.RLock()
        self._closed = True
        self._failed: LogWriteError | None = None
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise write_error(self.folder, None, e) from None
        _check_unlocked(self.folder)  # one writer per participant: no two runs interleave segments
        self.segment, self.path = next_segment_path(self.folder)
        try:
            self._file = open(self.path, "xb")
        except FileExistsError:  # another process created this segment a moment ago (or it is no file)
            from ckf.file_kinds import refusal

            why = refusal(self.path, overwrite=True)
            if why is not None:  # a FIFO, device or link named like a segment: never written into
                raise LogWriteError(errno.EEXIST, f"{why} (in the session folder {self.folder})") from None
            raise SegmentLocked(f"{self.path} was just created by another process") from None
        except OSError as e:
            raise write_error(self.folder, None, e) from None
        _try_lock(self._file)  # held while this segment is open (released on close or death)
        t0 = time.monotonic()
        self._mono = mono or (lambda: time.monotonic() - t0)
        self._wall = wall
        self._epoch = epoch
        self._simulated = simulated
        self._describe = describe
        self._described = False
        self._seq = 0
        self._dirty = False
        self._last_flush = time.monotonic()
        self._closed = False
        self.messages_written = 0
        try:
            self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            self._writer.start(library=LIBRARY)
            self._channels: dict[str, int] = {}
            for ch in CHANNELS:
                sid = self._writer.register_schema(f"study{ch.replace('/', '.')}", SchemaEncoding.JSONSchema,
                                                   schema_bytes(ch))
                self._channels[ch] = self._writer.register_channel(ch, MessageEncoding.JSON, sid)
            self.session_id = _session_id(self.folder, self.path)
            self._writer.add_metadata("segment", {"index": str(self.segment), "library": LIBRARY,
                                                  "session_id": self.session_id})
            for name, meta in (metadata or {}).items():
                self._writer.add_metadata(name, {str(k): str(v) for k, v in meta.items()})
            for name, media_type, data in attachments or ():
                self._writer.add_attachment(0, 0, name, media_type, bytes(data))
            self._file.flush()
        except OSError as e:
            self._abandon()
            raise write_error(self.folder, self.path, e) from None
        self._stop = threading.Event()
        self._flush_interval = flush_interval
        self._thread = None
        if background_flush:
            self._thread = threading.Thread(target=self._flush_loop, name="mcap-flush", daemon=True)
            self._thread.start()

    # -- the clock ---------------------------------------------------------------------------
    @property
    def epoch(self) -> float | None:
        """Unix seconds at t_mono = 0 (log_time = epoch + t_mono); fixed by the first message."""
        return self._epoch

    def _fix_clock(self, channel: str, msg: dict) -> None:
        kind = "given"
        if self._epoch is None:
            from study.log.peek import recorded_clock

            recorded = recorded_clock(self.folder, before=self.path)
            simulated = self._simulated
            if simulated is None and channel == "/session":
                simulated = bool(msg.get("simulated"))
            if recorded is not None:
                self._epoch, kind = recorded
            elif simulated:
                self._epoch, kind = SIMULATED_EPOCH, "simulated"
            else:
                self._epoch, kind = float(msg["t_wall"]) - float(msg["t_mono"]), "wall"
        self._writer.add_metadata(CLOCK_METADATA, {
            "kind": kind, "epoch_unix_s": repr(float(self._epoch)), "epoch_ns": str(int(round(self._epoch * 1e9))),
            "log_time": "epoch + t_mono (ns); publish_time = log_time"})

    def _describe_session(self, msg: dict) -> None:
        self._described = True
        self._writer.add_metadata(SESSION_METADATA, session_metadata(msg))
        data = protocol_attachment(msg.get("protocol_path"), msg.get("protocol_sha256"))
        if data is not None:
            t_ns = self._log_time(msg)
            self._writer.add_attachment(t_ns, t_ns, Path(str(msg["protocol_path"])).name or "protocol.toml",
                                        "application/toml", data)

    def _log_time(self, msg: dict) -> int:
        return max(0, int(round((self._epoch + float(msg["t_mono"])) * 1e9)))

    # -- writing ---------------------------------------------------------------------------
    def write(self, record: Record, *rest: Any) -> dict:
        """Log one record of study.log.records (built with `PhaseRecord.of(...)` and the like); adds
        t_mono and t_wall unless given. Returns the message as written. A dict is a TypeError that
        names the record type of its channel: the log is typed on the writing side too."""
        if not isinstance(record, Record) or rest:
            raise TypeError(_not_a_record(record, rest))
        channel = record.channel
        if channel not in self._channels:
            raise ValueError(f"unknown log channel {channel!r}; channels: {', '.join(self._channels)}")
        msg = record.to_dict()
        if msg.get("t_mono") is None:
            msg["t_mono"] = float(self._mono())
        if msg.get("t_wall") is None:
            msg["t_wall"] = float(self._wall())
        data = json.dumps(msg, default=_json_default, allow_nan=False).encode()
        with self._lock:
            if self._failed is not None:
                raise self._failed
            if self._closed:
                raise RuntimeError(f"{self.path}: log already closed")
            try:
                if self._seq == 0:
                    self._fix_clock(channel, msg)
                if (self._describe and not self._described and channel == "/session"
                        and msg.get("event") in ("start", "resume")):
                    self._describe_session(msg)
                self._seq += 1
                t_ns = self._log_time(msg)
                self._writer.add_message(self._channels[channel], log_time=t_ns, publish_time=t_ns, data=data,
                                         sequence=self._seq)
                self._dirty = True
                self.messages_written += 1
                if time.monotonic() - self._last_flush >= self._flush_interval:
                    self._flush_locked()
            except OSError as e:
                self._fail(e)
                raise self._failed from None
        return msg

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """Add an MCAP Metadata record `name` (keys and values written as text) to this segment;
        LogWriteError naming the folder and the fix if the disk refuses."""
        with self._lock:
            try:
                self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
            except OSError as e:
                self._fail(e)
                raise self._failed from None

    def attach(self, name: str, media_type: str, data: bytes) -> None:
        """Add an MCAP Attachment (e.g. a file the session used) to this segment."""
        with self._lock:
            try:
                self._writer.add_attachment(0, 0, name, media_type, bytes(data))
            except OSError as e:
                self._fail(e)
                raise self._failed from None

    def _fail(self, e: OSError) -> None:
        if self._failed is None:
            self._failed = write_error(self.folder, self.path, e, self.messages_written)
        self._abandon()

    def abandon(self) -> None:
        """Stop without finishing the segment, as a killed process leaves it: no footer, and what was
        not yet flushed is lost (synthetic logs of crashes, tests of salvage)."""
        with self._lock:
            self._stop_thread()
            if not self._closed:
                self._abandon()

    def _abandon(self) -> None:
        """Stop writing after an I/O failure: close the file without writing more (what is on disk stays)."""
        self._closed = True
        try:
            self._file.close()
        except OSError:
            pass

    def _flush_locked(self, sync: bool = False) -> None:
        self._writer.flush()
        if sync:
            os.fsync(self._file.fileno())
        self._dirty = False
        self._last_flush = time.monotonic()

    def flush(self, sync: bool = False) -> None:
        """Write the buffered messages to the file (`sync`: and fsync it); raises the writer's earlier
        LogWriteError if one failed, and a new one if this write fails."""
        with self._lock:
            if self._failed is not None:
                raise self._failed
            if not self._closed:
                try:
                    self._flush_locked(sync)
                except OSError as e:
                    self._fail(e)
                    raise self._failed from None

    def _flush_loop(self) -> None:
        while not self._stop.wait(self._flush_interval / 2):
            with self._lock:
                if self._closed:
                    return
                if self._dirty and time.monotonic() - self._last_flush >= self._flush_interval:
                    try:
                        self._flush_locked()
                    except OSError as e:  # reported by the next write, flush or close
                        self._fail(e)
                        return

    @property
    def failed(self) -> LogWriteError | None:
        """The write error that stopped this writer, if any."""
        return self._failed

    def close(self) -> None:
        """Finish the segment (footer, summary, fsync). After a write failure: raises it once more
        only if it was never raised; the file is left as it was."""
        with self._lock:
            self._stop_thread()
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
                self._file.close()
            except OSError as e:
                self._failed = self._failed or write_error(self.folder, self.path, e, self.messages_written)
                self._abandon()
                raise self._failed from None

    def _stop_thread(self) -> None:
        stop = getattr(self, "_stop", None)
        if stop is not None:
            stop.set()

    def __enter__(self) -> "SessionWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
