"""Repair: copy what can be salvaged from a damaged log into a NEW, complete MCAP file."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from study.log.reader import SegmentReport, read_segment_full
from study.log.records import CHANNELS, schema_bytes
from study.log.writer import LIBRARY


@dataclasses.dataclass
class RepairReport:
    """What `repair` did: the damaged source, the new file written, how many messages it holds, and
    the salvaging read's report on the source."""

    source: str
    destination: str
    messages: int
    segment: SegmentReport

    def __str__(self) -> str:
        return f"{self.source} -> {self.destination}: wrote {self.messages} messages. {self.segment.describe()}"


def _epoch(metadata: list) -> float | None:
    for name, meta in metadata:
        if name == "clock" and "epoch_unix_s" in meta:
            try:
                return float(meta["epoch_unix_s"])
            except ValueError:
                return None
    return None


def repair(src: str | Path, dst: str | Path | None = None) -> RepairReport:
    """Copy what can be salvaged from `src` into a NEW, complete MCAP file (never overwrites)."""
    src = Path(src)
    dst = Path(dst) if dst else src.with_name(src.name[:-len(".mcap")] + ".repaired.mcap"
                                             if src.name.endswith(".mcap") else src.name + ".repaired.mcap")
    if dst.resolve() == src.resolve():
        raise ValueError(f"repair never overwrites the original: choose a destination other than {src}")
    if dst.exists():
        raise FileExistsError(f"{dst} exists; remove it or choose another destination")
    messages, report, metadata, attachments = read_segment_full(src)
    epoch = _epoch(metadata)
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
        for name, media_type, data in attachments:
            w.add_attachment(0, 0, name, media_type, data)
        for i, (ch, m) in enumerate(messages, 1):
            if ch not in ids:
                sid = w.register_schema(f"study{ch.replace('/', '.')}", SchemaEncoding.JSONSchema, b"{}")
                ids[ch] = w.register_channel(ch, MessageEncoding.JSON, sid)
            try:
                t = (epoch + float(m["t_mono"])) if epoch is not None else float(m.get("t_wall", 0.0))
                t_ns = max(0, int(t * 1e9))
            except (KeyError, TypeError, ValueError, OverflowError):
                t_ns = 0
            w.add_message(ids[ch], log_time=t_ns, publish_time=t_ns, data=json.dumps(m).encode(), sequence=i)
        w.finish()
    return RepairReport(str(src), str(dst), len(messages), report)
