"""The pieces of an MCAP file that both of the log's readers use, the full one (`reader`) and the
quick look at a segment's ends (`peek`): parsing one record, opening a chunk within the size limit,
and decoding a message's JSON without ever raising. They live here once so the two readers agree
on what counts as damage (docs/log-format.md, "Limits")."""

from __future__ import annotations

import io
import json
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (Attachment, Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message, Metadata, Schema,
                          Statistics)
from mcap.stream_reader import breakup_chunk

MAGIC = b"\x89MCAP0\r\n"
MAX_CHUNK_BYTES = 256 << 20     # a chunk declaring more uncompressed bytes is treated as damage
MAX_MESSAGE_BYTES = 64 << 20    # a message larger than this is dropped (and counted)
MAX_NESTING = 64                # JSON nested deeper than this is dropped (ours nest at most ~6)

VALID_OPCODES = {int(o) for o in Opcode}
_RECORD_TYPES = {Opcode.CHUNK: Chunk, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
                 Opcode.METADATA: Metadata, Opcode.STATISTICS: Statistics, Opcode.FOOTER: Footer,
                 Opcode.DATA_END: DataEnd, Opcode.ATTACHMENT: Attachment, Opcode.CHUNK_INDEX: ChunkIndex,
                 Opcode.HEADER: Header}


def parse_record(opcode: int, body: bytes):
    """The record, or None for those the reader does not need (header, indexes, ...)."""
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    record_type = _RECORD_TYPES.get(opcode)
    return record_type.read(stream) if record_type else None


def chunk_records(chunk: Chunk) -> list:
    """The records inside `chunk` (its CRC checked when it has one); ValueError over MAX_CHUNK_BYTES."""
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise ValueError(f"chunk declares {chunk.uncompressed_size} bytes, over the {MAX_CHUNK_BYTES} limit")
    return breakup_chunk(chunk, validate_crc=chunk.uncompressed_crc != 0)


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

