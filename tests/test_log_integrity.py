"""A damaged log says so (issue 24 item 1): a simulated session's real MCAP file with a chunk deleted
or doubled, and a segment file copied, read back against what the file says it holds."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pytest

from study.log import SessionHistory, SessionWriter, read_session
from study.log.reader import read_segment
from study.log.records import TimerRecord


def _records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, start, end) of the file's top-level records, up to the footer."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, n = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        out.append((op, pos, pos + 9 + n))
        pos += 9 + n
        if op == 2:
            break
    return out


def chunk_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, end) of each chunk together with the message indexes written after it."""
    recs, spans = _records(data), []
    for i, (op, a, b) in enumerate(recs):
        if op == 6:
            end = b
            for op2, _, b2 in recs[i + 1:]:
                if op2 != 7:
                    break
                end = b2
            spans.append((a, end))
    return spans


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    """One simulated participant, logged by the real runner (folder S01/ with session.mcap)."""
    from study.simulated import simulate_participant

    root = tmp_path_factory.mktemp("sim")
    simulate_participant("S01", 0, str(root), 3, preview=False)
    return root / "S01"


def _biggest_middle_chunk(spans, data):
    return max(spans[1:-1], key=lambda s: s[1] - s[0])


def _copy(session: Path, tmp_path: Path, data: bytes | None = None) -> Path:
    dst = tmp_path / "S01"
    shutil.copytree(session, dst)
    if data is not None:
        (dst / "session.mcap").write_bytes(data)
    return dst


def test_the_untouched_log_reads_complete(session):
    log = read_session(session)
    assert log.complete and log.segments[0].integrity() == []
    assert log.segments[0].identity and len(log.segments[0].identity) > 20


def test_a_deleted_middle_chunk_is_a_damaged_log_naming_channels_and_counts(session, tmp_path):
    from mcap.reader import make_reader

    data = (session / "session.mcap").read_bytes()
    with open(session / "session.mcap", "rb") as f:
        stats = make_reader(f).get_summary().statistics
    a, b = _biggest_middle_chunk(chunk_spans(data), data)
    folder = _copy(session, tmp_path, data[:a] + data[b:])
    log = read_session(folder)
    seg = log.segments[0]
    assert not seg.ok and log.salvaged and seg.missing_chunks == 1
    lost = stats.message_count - len(log.messages)
    assert lost > 0 and sum(seg.missing.values()) == lost
    text = seg.describe()
    assert "session.mcap" in text and f"{lost} of the {stats.message_count} messages" in text
    assert any(ch in text for ch in seg.missing) and "missing" in text
    # what was read is still used: every message outside the lost chunk is there
    assert len(log.messages) == stats.message_count - lost
    # study analyze lists it as a damaged_log problem
    from analysis.load import load_sessions

    d = load_sessions(tmp_path)
    damaged = [p for p in d.problems if p.kind == "damaged_log"]
    assert damaged and "chunk(s) the file's index lists are missing" in damaged[0].message
    assert len(d.table) == 3  # the participant's conditions are still analysed


def test_a_doubled_chunk_is_read_once_and_reported(session, tmp_path):
    data = (session / "session.mcap").read_bytes()
    a, b = _biggest_middle_chunk(chunk_spans(data), data)
    folder = _copy(session, tmp_path, data[:b] + data[a:b] + data[b:])
    log, clean = read_session(folder), read_session(session)
    seg = log.segments[0]
    assert log.messages == clean.messages  # counted once
    assert seg.doubled_chunks == 1 and sum(seg.doubled.values()) > 0 and not seg.ok
    assert "appear twice" in seg.describe() and "doubled" in seg.describe()


def test_a_copied_segment_is_recognised_by_its_content(session, tmp_path):
    folder = _copy(session, tmp_path)
    shutil.copy(folder / "session.mcap", folder / "session.1.mcap")
    h, clean = SessionHistory.read(folder), SessionHistory.read(session)
    assert len(h.records) == len(clean.records)  # one session, not two
    assert len([r for r in h.records if getattr(r, "event", None) == "start"]) == 1
    first, copy = h.segments
    assert first.ok and not copy.ok and copy.copy_of.endswith("session.mcap") and copy.messages == 0
    assert "a copy of session.mcap (the same session id and segment number)" in copy.describe()
    from analysis.load import load_sessions

    d = load_sessions(tmp_path)
    assert any(p.kind == "damaged_log" and "copy" in p.message for p in d.problems)
    assert d.table["teaching_time_s"].tolist() == load_sessions(session.parent).table["teaching_time_s"].tolist()


def test_a_resumed_segment_carries_the_session_id_and_is_not_a_copy(tmp_path):
    for _ in range(2):
        w = SessionWriter(tmp_path, chunk_size=2048)
        for i in range(300):
            w.write(TimerRecord.of(event="tick", condition="K", elapsed_s=float(i), remaining_s=1.0))
        w.close()
    log = read_session(tmp_path)
    a, b = log.segments
    assert a.ok and b.ok and len(log.messages) == 600
    assert a.identity.split("/")[0] == b.identity.split("/")[0] and a.identity != b.identity


def test_without_a_summary_sequence_gaps_count_what_is_missing(tmp_path):
    w = SessionWriter(tmp_path, chunk_size=2048)
    for i in range(800):
        w.write(TimerRecord.of(event="tick", condition="K", elapsed_s=float(i), remaining_s=1.0))
    w.close()
    data = (tmp_path / "session.mcap").read_bytes()
    spans = chunk_spans(data)
    a, b = spans[len(spans) // 2]
    cut = data[:a] + data[b:spans[-1][0]]  # a middle chunk gone, and the tail (summary) cut off
    (tmp_path / "x.mcap").write_bytes(cut)
    msgs, rep, _ = read_segment(tmp_path / "x.mcap")
    seqs_lost = 800 - len(msgs) - rep.sequence_gaps
    assert rep.truncated and rep.sequence_gaps > 0 and seqs_lost > 0  # the gap, and the cut tail
    assert "missing by their sequence numbers" in rep.describe()
