"""The session log: real MCAP files written, read back, truncated, damaged, salvaged and repaired."""

import hashlib
import json
import time

import pytest
from mcap.reader import make_reader

from study.log import SessionWriter, export_skill, read_session, repair, segment_paths
from study.log.records import (CHANNELS, SCHEMAS, ExperimenterRecord, GuiRecord, PhaseRecord, RobotStateRecord,
                                TimerRecord)


def write_some(folder, n=2000, chunk_size=4096, **kw):
    w = SessionWriter(folder, chunk_size=chunk_size, **kw)
    for i in range(n):
        w.write(TimerRecord.of(event="tick", condition="K", elapsed_s=float(i), remaining_s=600.0 - i))
        if i % 100 == 0:
            w.write(GuiRecord.of(event="created", condition="G", task="pour", index=i // 100, keyframe=None))
    w.close()
    return w.path


def test_round_trip_with_schemas_and_zstd(tmp_path):
    path = write_some(tmp_path)
    log = read_session(tmp_path)
    assert log.complete and len(log.messages) == 2020 and not log.missing
    assert [m["elapsed_s"] for ch, m in log.messages if ch == "/timer"] == [float(i) for i in range(2000)]
    assert all(isinstance(m["t_mono"], float) and m["t_wall"] > 1e9 for _, m in log.messages)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert {c.topic for c in summary.channels.values()} == set(CHANNELS)
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
        topic = {c.id: c.topic for c in summary.channels.values()}
        schema = {s.id: json.loads(s.data) for s in summary.schemas.values()}
        for c in summary.channels.values():
            assert schema[c.schema_id] == SCHEMAS[c.topic]
        # MCAP log_time = publish_time = the clock's epoch + t_mono, in nanoseconds
        (clock,) = [m.metadata for m in reader.iter_metadata() if m.name == "clock"]
        epoch = float(clock["epoch_unix_s"])
        assert clock["kind"] == "wall"
        for _, ch, msg in reader.iter_messages():
            m = json.loads(msg.data)
            assert msg.log_time == msg.publish_time == round((epoch + m["t_mono"]) * 1e9)
            assert abs(msg.log_time / 1e9 - m["t_wall"]) < 0.05  # a person's session: the wall clock
            assert topic[ch.id] == ch.topic


def test_a_dict_or_an_unknown_channel_is_refused_and_numpy_values_are_written(tmp_path):
    import numpy as np

    from study.log.records import UnknownRecord
    w = SessionWriter(tmp_path)
    with pytest.raises(TypeError, match=r"not dict on /phase: build PhaseRecord\.of\(\.\.\.\) for /phase"):
        w.write("/phase", {"event": "enter"})
    with pytest.raises(TypeError, match="not dict: build the record of its channel"):
        w.write({"event": "enter"})
    with pytest.raises(TypeError, match="'/nope' is no log channel"):
        w.write("/nope", {})
    with pytest.raises(ValueError, match="unknown log channel"):
        w.write(UnknownRecord(channel_name="/nope"))
    w.write(RobotStateRecord.of(condition="K", qpos=np.zeros(6), hand="open"))
    w.close()
    assert read_session(tmp_path).channel("/robot/state")[0]["qpos"] == [0.0] * 6


def test_flushed_within_a_second_while_open(tmp_path):
    w = SessionWriter(tmp_path, chunk_size=1 << 20)
    w.write(ExperimenterRecord.of(event="note", text="first"))
    w.write(ExperimenterRecord.of(event="note", text="second"))
    time.sleep(1.0)
    log = read_session(w.path)  # the writer is still open: no footer yet
    assert [m["text"] for m in log.channel("/experimenter")] == ["first", "second"]
    assert log.salvaged and log.segments[0].truncated
    w.close()


def test_truncated_anywhere_reads_a_prefix(tmp_path):
    path = write_some(tmp_path / "a")
    data = path.read_bytes()
    full = read_session(path).messages
    previous = -1
    for cut in list(range(0, len(data), max(1, len(data) // 60))) + [len(data) - 1]:
        f = tmp_path / f"cut{cut}.mcap"
        f.write_bytes(data[:cut])
        log = read_session(f)
        assert log.messages == full[:len(log.messages)]
        assert len(log.messages) >= previous
        previous = len(log.messages)
        assert log.salvaged and ("recovered" in log.report())
    assert previous > 1900


def test_damage_in_the_middle_is_skipped(tmp_path):
    path = write_some(tmp_path / "a")
    data = bytearray(path.read_bytes())
    # damage the middle of the chunk nearest the file's middle (not a message index between
    # chunks, whose loss costs no message: where those fall depends on the flush timing)
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    chunk = min(chunks, key=lambda c: abs(c.chunk_start_offset + c.chunk_length // 2 - len(data) // 2))
    mid = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[mid:mid + 64] = b"\xff" * 64
    f = tmp_path / "damaged.mcap"
    f.write_bytes(bytes(data))
    log = read_session(f)
    seg = log.segments[0]
    assert seg.damaged_regions and 1800 < len(log.messages) < 2020
    assert seg.expected_messages == 2020
    assert "damaged region" in log.report() and "lost" in log.report()
    elapsed = [m["elapsed_s"] for ch, m in log.messages if ch == "/timer"]
    assert elapsed[-1] == 1999.0 and elapsed == sorted(elapsed)  # messages after the damage survive


def test_garbage_and_empty_files_do_not_crash(tmp_path):
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all" * 10)
    for name in ("empty.mcap", "junk.mcap"):
        log = read_session(tmp_path / name)
        assert log.messages == [] and log.salvaged
    with pytest.raises(FileNotFoundError):
        read_session(tmp_path / "nowhere")


def test_repair_writes_a_new_file(tmp_path):
    path = write_some(tmp_path / "a")
    data = path.read_bytes()
    cut = tmp_path / "session.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    before = hashlib.sha256(cut.read_bytes()).hexdigest()
    rep = repair(cut)
    assert rep.destination.endswith("session.repaired.mcap")
    assert hashlib.sha256(cut.read_bytes()).hexdigest() == before  # original untouched
    with pytest.raises(FileExistsError):
        repair(cut)
    with pytest.raises(ValueError):
        repair(cut, cut)
    fixed = read_session(rep.destination)
    assert fixed.complete and fixed.messages == read_session(cut).messages
    with open(rep.destination, "rb") as f:  # the seeking reader (footer + summary) works again
        assert make_reader(f).get_summary().statistics.message_count == rep.messages
    assert segment_paths(tmp_path) == [cut]  # a repaired copy is not a segment


def test_segments_in_order_and_missing_fields(tmp_path):
    for k in range(3):
        w = SessionWriter(tmp_path)
        assert w.segment == k
        w.write(ExperimenterRecord(event="note", text=f"segment {k}", extra={"extra": {"newer": True}}))
        w.close()
    assert [p.name for p in segment_paths(tmp_path)] == ["session.mcap", "session.1.mcap", "session.2.mcap"]
    log = read_session(tmp_path)
    assert [m["text"] for m in log.channel("/experimenter")] == ["segment 0", "segment 1", "segment 2"]
    assert log.channel("/experimenter")[0]["extra"] == {"newer": True}  # a newer writer's field is kept
    # a message lacking required fields (the writer cannot write one: an older or foreign writer)
    from test_log_robust import raw_log

    bad = tmp_path / "bad"
    bad.mkdir()
    raw_log(bad / "session.mcap", [("/phase", json.dumps({"event": "enter", "t_mono": 1.0, "t_wall": 2.0}).encode())])
    log = read_session(bad)
    assert len(log.missing) == 1 and "phase" in log.missing[0][2]
    assert "lack required fields" in log.report()


def test_export_skill(tmp_path):
    from ckf.skill import CKeyframe, Skill
    s = Skill("s", "pour", (CKeyframe((0.4, 0, 0.2), (1, 0, 0, 0), (0.05, 0.05, 0.05), (0, 1, 0, 0), "open"),))
    p = export_skill(tmp_path, 2, "KG", "pour", s.to_dict(), pre_edit=True)
    assert p.name == "2_KG_pour_pre_edit.json" and Skill.load(p) == s


def test_writer_takes_typed_records(tmp_path):
    from study.log import SessionHistory
    from study.log.records import PhaseRecord, TimerRecord

    w = SessionWriter(tmp_path, mono=lambda: 12.5, wall=lambda: 1.8e9, background_flush=False)
    w.write(PhaseRecord(event="enter", phase="teaching", condition="K", position=1, task="pour"))
    w.write(TimerRecord(event="tick", condition="K", elapsed_s=1.0, remaining_s=299.0))
    w.write(TimerRecord.of(event="tick", condition="K", elapsed_s=2.0, remaining_s=298.0))
    w.close()
    log = read_session(tmp_path)
    assert log.messages[0] == ("/phase", {"event": "enter", "phase": "teaching", "condition": "K", "position": 1,
                                          "task": "pour", "t_mono": 12.5, "t_wall": 1.8e9})
    h = SessionHistory.read(tmp_path)
    assert [t.elapsed_s for t in h.condition(1).teaching.timer] == [1.0, 2.0]
    assert h.condition(1).teaching.time_spent(300.0) == 2.0


def test_record_of_writes_an_explicit_none_and_refuses_an_unknown_field(tmp_path):
    """`of()` is how writers build records: an optional field named with None is written as null
    (as the dicts the session wrote before did), one left out is absent, a typo is an error."""
    from study.log.records import GuiRecord, SurveyRecord

    w = SessionWriter(tmp_path, mono=lambda: 1.0, wall=lambda: 1.8e9, background_flush=False)
    w.write(GuiRecord.of(event="deleted", condition="G", task="pour", index=0, keyframe=None, phase="teaching"))
    w.write(GuiRecord(event="deleted", condition="G", task="pour", index=0, keyframe=None))
    w.write(SurveyRecord.of(instrument="difficulty", condition=None, position=None, question_id="q",
                            question="How hard?", answer=None))
    w.close()
    msgs = [m for _, m in read_session(tmp_path).messages]
    assert "keyframe" in msgs[0] and msgs[0]["keyframe"] is None and msgs[0]["phase"] == "teaching"
    assert "keyframe" not in msgs[1]
    assert msgs[2]["position"] is None and msgs[2]["answer"] is None and "phase" not in msgs[2]
    with pytest.raises(TypeError, match=r"/teach/gui: no field 'keyframes'.*keyframe"):
        GuiRecord.of(event="deleted", condition="G", task="pour", index=0, keyframes=None)
