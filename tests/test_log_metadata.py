"""Self-describing logs (issue 14): MCAP Metadata for the session and the protocol file as an
Attachment, read back with the mcap reader; JSON Schemas with a description on every field and a
unit on every quantity, generated from the record classes, and the runner's messages fit them."""

import hashlib
import json
import shutil
from pathlib import Path

from mcap.reader import make_reader

from study.log import SCHEMAS, SessionHistory, segment_paths
from study.log.records import RECORD_TYPES, decode
from study.runner import Next, Runner
from tests.test_history import run_session
from tests.test_runner import Clock

PROTOCOL = Path(__file__).resolve().parents[1] / "protocols" / "kurenkov2015.toml"


def test_metadata_and_protocol_attachment_read_back(tmp_path):
    r = run_session(tmp_path)
    with open(segment_paths(tmp_path / "P01")[0], "rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = list(reader.iter_attachments())
    s = meta["session"]
    assert s["participant"] == "P01" and s["event"] == "start"
    assert s["protocol_name"] == "kurenkov2015"
    assert s["protocol_sha256"] == hashlib.sha256(PROTOCOL.read_text().encode()).hexdigest() == r.protocol.sha256
    assert s["condition_order"] == "K,G,KG" and s["tasks"] == "platter,pour,box" and s["simulated"] == "false"
    assert s["platform"] and s["python"] and s["version.mcap"] and s["version.mujoco"]
    assert meta["segment"]["index"] == "0" and meta["clock"]["kind"] == "wall"
    (att,) = attachments
    assert att.name == "kurenkov2015.toml" and att.media_type == "application/toml"
    assert att.data == PROTOCOL.read_bytes()
    h = SessionHistory.read(tmp_path / "P01")  # the history carries them too
    assert h.attachments[0][2] == PROTOCOL.read_bytes()


def test_resumed_segment_describes_itself_and_a_changed_protocol_is_not_attached(tmp_path):
    proto = tmp_path / "mine.toml"
    shutil.copy(PROTOCOL, proto)
    clock = Clock()
    r = Runner(proto, "P01", tmp_path / "a", clock=clock, preview="off", order=("K", "G", "KG"))
    r.handle(Next())
    r._writer.flush()
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    r.close()
    proto.write_text(proto.read_text() + "\n# edited after the session started\n")
    r2 = Runner(None, "P01", tmp_path / "b", resume=True, clock=Clock(), preview="off")
    r2.close()
    first, second = segment_paths(tmp_path / "b" / "P01")
    with open(second, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        assert list(reader.iter_attachments()) == []  # the file no longer has the recorded hash
    assert meta["session"]["event"] == "resume" and meta["session"]["segment"] == "1"
    assert meta["session"]["protocol_sha256"] == r.protocol.sha256
    from mcap.stream_reader import StreamReader
    from mcap.records import Attachment
    with open(first, "rb") as f:  # the first segment (cut by the crash) kept the original bytes
        got = []
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Attachment):
                    got.append(rec.data)
        except Exception:
            pass
    assert got == [PROTOCOL.read_bytes()]


def _walk(schema, where):
    for name, prop in schema.get("properties", {}).items():
        yield f"{where}.{name}", prop
        yield from _walk(prop, f"{where}.{name}")


def _is_quantity(prop) -> bool:
    types = prop.get("type")
    types = types if isinstance(types, list) else [types]
    items = prop.get("items", {}).get("type")
    return "number" in types or (items == "number")


def test_every_field_has_a_description_and_every_quantity_a_unit():
    assert set(SCHEMAS) == {r.channel for r in RECORD_TYPES}
    for channel, schema in SCHEMAS.items():
        assert schema["description"] and schema["title"].startswith("study.")
        for where, prop in _walk(schema, channel):
            assert prop.get("description"), f"{where} has no description"
            if _is_quantity(prop):
                assert prop.get("unit"), f"{where} is a quantity without a unit"
        assert set(schema["required"]) <= set(schema["properties"])


def _fits(value, prop) -> bool:
    if "enum" in prop:
        return value in prop["enum"]
    kinds = prop.get("type")
    kinds = kinds if isinstance(kinds, list) else [kinds] if kinds else []
    py = {"number": (int, float), "integer": int, "string": str, "boolean": bool, "object": dict,
          "array": list, "null": type(None)}
    if kinds and not any(isinstance(value, py[k]) and not (k in ("number", "integer") and isinstance(value, bool))
                         for k in kinds):
        return False
    if isinstance(value, list) and "minItems" in prop and not prop["minItems"] <= len(value) <= prop["maxItems"]:
        return False
    return True


def test_the_runners_messages_fit_the_generated_schemas(tmp_path):
    run_session(tmp_path)
    with open(segment_paths(tmp_path / "P01")[0], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        written = {c.topic: json.loads(summary.schemas[c.schema_id].data) for c in summary.channels.values()}
        assert written == SCHEMAS  # the file carries the generated schemas
        n = 0
        for _, ch, msg in reader.iter_messages():
            m = json.loads(msg.data)
            schema = SCHEMAS[ch.topic]
            assert not [k for k in schema["required"] if k not in m], (ch.topic, m)
            for k, v in m.items():
                if k in schema["properties"]:
                    assert _fits(v, schema["properties"][k]), (ch.topic, k, v)
            problems = []
            rec = decode(ch.topic, m, problems)
            # records round-trip the runner's messages (an optional null reads as absent)
            assert not problems
            assert {k: v for k, v in rec.to_dict().items() if v is not None} == {k: v for k, v in m.items()
                                                                                 if v is not None}
            n += 1
    assert n > 100


def test_the_format_doc_names_every_channel_event_and_field():
    """docs/log-format.md stays the contract: every channel, enum value and field of the records is in it."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "log-format.md").read_text()
    for channel, schema in SCHEMAS.items():
        assert f"`{channel}`" in doc, channel
        for name, prop in schema["properties"].items():
            assert f"`{name}`" in doc, f"{channel} field {name} is not in docs/log-format.md"
            for value in prop.get("enum", []):
                if value is not None:
                    assert f'"{value}"' in doc, f"{channel} {name} value {value!r} is not in docs/log-format.md"
