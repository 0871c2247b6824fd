"""Fuzzing damaged session logs (issue 24): whatever is done to a real log's bytes (chunks deleted or
doubled, ranges cut, copied or overwritten, the tail cut, a segment copied), the reader never raises
anything but its own errors, never invents a message, and never reports a log complete that lost
or doubled one: losing data silently is the one thing a study platform may never do."""

from __future__ import annotations

import shutil
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzz_settings import fuzz_settings
from study.log import LogReadError, SessionHistory, SessionWriter, read_session
from study.log.records import GuiRecord, SessionRecord, TimerRecord

pytestmark = pytest.mark.fuzz


def _key(ch, m):
    import json

    return ch, json.dumps(m, sort_keys=True)


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    folder = tmp_path_factory.mktemp("orig")
    w = SessionWriter(folder, chunk_size=1024)
    w.write(SessionRecord.of(event="start", participant="F1"))
    for i in range(400):
        w.write(TimerRecord.of(event="tick", condition="K", elapsed_s=float(i), remaining_s=600.0 - i))
        if i % 25 == 0:
            w.write(GuiRecord.of(event="moved", condition="G", task="pour", index=i, keyframe=None))
    w.close()
    data = (folder / "session.mcap").read_bytes()
    log = read_session(folder)
    assert log.complete
    return data, Counter(_key(ch, m) for ch, m in log.messages)


def _chunks(data: bytes) -> list[tuple[int, int]]:
    import struct

    pos, spans = 8, []
    while pos + 9 <= len(data):
        op, n = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 6:
            spans.append((pos, pos + 9 + n))
        pos += 9 + n
        if op == 2:
            break
    return spans


mutation = st.one_of(
    st.tuples(st.just("delete_chunk"), st.integers(0, 10_000)),
    st.tuples(st.just("double_chunk"), st.integers(0, 10_000)),
    st.tuples(st.just("cut"), st.floats(0, 1), st.integers(1, 5000)),
    st.tuples(st.just("copy"), st.floats(0, 1), st.floats(0, 1), st.integers(1, 5000)),
    st.tuples(st.just("overwrite"), st.floats(0, 1), st.binary(min_size=1, max_size=64)),
    st.tuples(st.just("truncate"), st.floats(0, 1)),
)


def _apply(data: bytes, m) -> bytes:
    n = len(data)
    kind = m[0]
    if kind in ("delete_chunk", "double_chunk"):
        spans = _chunks(data)
        if not spans:
            return data
        a, b = spans[m[1] % len(spans)]
        return data[:a] + data[b:] if kind == "delete_chunk" else data[:b] + data[a:b] + data[b:]
    if kind == "cut":
        a = int(m[1] * n)
        return data[:a] + data[a + m[2]:]
    if kind == "copy":
        a, at = int(m[1] * n), int(m[2] * n)
        return data[:at] + data[a:a + m[3]] + data[at:]
    if kind == "overwrite":
        a = int(m[1] * n)
        return data[:a] + m[2] + data[a + len(m[2]):]
    return data[:int(m[1] * n)]


@fuzz_settings(40)
@given(muts=st.lists(mutation, min_size=1, max_size=3), copy_segment=st.booleans())
def test_a_damaged_log_never_reads_as_complete_and_never_doubles(original, tmp_path_factory, muts, copy_segment):
    data, want = original
    folder = tmp_path_factory.mktemp("f")
    bad = data
    for m in muts:
        bad = _apply(bad, m)
    (folder / "session.mcap").write_bytes(bad)
    if copy_segment:
        shutil.copy(folder / "session.mcap", folder / "session.1.mcap")
    try:
        log = read_session(folder)
        SessionHistory.read(folder)  # the fold takes whatever the reader gives
    except LogReadError:
        return
    got = Counter(_key(ch, m) for ch, m in log.messages)
    assert not (got - want), "a message was invented or read twice"
    if got != want:
        assert log.salvaged, f"lost {sum((want - got).values())} message(s) silently: {log.report()}"
    for seg in log.segments:
        seg.describe()
