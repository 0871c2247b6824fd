"""Nothing in a log file makes the reader raise a traceback, and a full or read-only disk gives one
clear message and loses nothing written before (issue 15): malformed messages, a bounded
hypothesis fuzz of real log files, a 2 MiB tmpfs, a read-only folder."""

import json
import os
import struct
import subprocess
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from study.log import (CHANNELS, LogReadError, LogWriteError, SessionHistory, SessionWriter, read_session,
                       segment_paths)
from study.log.mcap_scan import MAX_NESTING, decode_json
from study.log.records import schema_bytes
from study.replay.convert import ReplayError, load_session


def raw_log(path: Path, payloads: list[tuple[str, bytes]], compression=CompressionType.ZSTD) -> Path:
    """An MCAP file with our channels and the given raw message bytes (what a foreign or broken writer leaves)."""
    with open(path, "wb") as f:
        w = Writer(f, compression=compression)
        w.start(library="test")
        ids = {}
        for ch in CHANNELS:
            sid = w.register_schema(ch, SchemaEncoding.JSONSchema, schema_bytes(ch))
            ids[ch] = w.register_channel(ch, MessageEncoding.JSON, sid)
        for i, (ch, data) in enumerate(payloads):
            w.add_message(ids[ch], log_time=i, publish_time=i, data=data, sequence=i)
        w.finish()
    return path


GOOD = json.dumps({"event": "start", "participant": "P01", "t_mono": 0.0, "t_wall": 1.0,
                   "assignment": {"order": ["K", "G"], "tasks": ["pour", "box"]}}).encode()


@pytest.mark.parametrize("name, data, why", [
    ("deep nesting", b"[" * 5000 + b"]" * 5000, "nested deeper"),
    ("deep object", b'{"a":' * 100 + b"1" + b"}" * 100, "nested deeper"),
    ("bad JSON", b'{"event": "note", "text": ', "not JSON"),
    ("bad UTF-8", b'\xff\xfe{"event": "note"}', "not UTF-8"),
    ("NaN", b'{"event": "note", "t_mono": NaN}', "not JSON"),
    ("huge integer", b'{"event": "note", "t_mono": ' + b"9" * 5000 + b"}", "not JSON"),
    ("not an object", b"[1, 2, 3]", "not an object"),
])
def test_malformed_messages_are_counted_not_raised(tmp_path, name, data, why):
    f = raw_log(tmp_path / "session.mcap", [("/session", GOOD), ("/experimenter", data),
                                            ("/experimenter", b'{"event": "note", "text": "after"}')])
    log = read_session(f)
    assert [m.get("text") for ch, m in log.messages] == [None, "after"]  # the rest is kept
    seg = log.segments[0]
    assert seg.bad_messages == 1 and any(why in r for r in seg.bad_reasons), seg.bad_reasons
    assert "session.mcap" in log.report() and why in log.report()
    h = SessionHistory.read(tmp_path)
    assert h.participant == "P01" and len(h.notes) == 1
    assert load_session(tmp_path).records  # the replay reads it too


def test_decode_json_limits():
    assert decode_json(b"[" * (MAX_NESTING + 1) + b"]" * (MAX_NESTING + 1))[0] is None
    ok, why = decode_json(b'{"a": ' + b"[" * 10 + b"1" + b"]" * 10 + b"}")
    assert ok is not None and why == ""


def test_huge_record_and_chunk_lengths_are_damage(tmp_path):
    f = raw_log(tmp_path / "a.mcap", [("/session", GOOD)] * 3)
    data = bytearray(f.read_bytes())
    # a record claiming 2**62 bytes right after the header: runs past the end, read as a truncation
    bad = bytes(data[:8]) + b"\x06" + struct.pack("<Q", 1 << 62) + bytes(data[8:])
    g = tmp_path / "b.mcap"
    g.write_bytes(bad)
    log = read_session(g)
    assert not log.complete and "b.mcap" in log.report()
    # a chunk declaring 1 TiB uncompressed is refused before decompressing
    pos = data.find(b"\x06", 8)
    while pos >= 0:
        try:
            length = struct.unpack_from("<Q", data, pos + 1)[0]
            if pos + 9 + length <= len(data) and length > 40:
                break
        except struct.error:
            pass
        pos = data.find(b"\x06", pos + 1)
    struct.pack_into("<Q", data, pos + 9 + 16, 1 << 40)  # message_start, message_end, then uncompressed_size
    h = tmp_path / "c.mcap"
    h.write_bytes(bytes(data))
    log = read_session(h)
    assert not log.messages and log.segments[0].errors and "c.mcap" in log.report()


def test_unreadable_and_oversized_files_name_the_file(tmp_path, monkeypatch):
    import study.log.reader as reader

    f = raw_log(tmp_path / "session.mcap", [("/session", GOOD)])
    monkeypatch.setattr(reader, "MAX_FILE_BYTES", 100)
    with pytest.raises(LogReadError, match="session.mcap.*over the 100-byte limit"):
        read_session(f)
    with pytest.raises(ReplayError, match="session.mcap"):
        load_session(f)


_REAL_LOG: list[bytes] = []


def real_log() -> bytes:
    """A real session log written by the runner (made once per test run)."""
    if not _REAL_LOG:
        from tests.test_history import run_session

        with tempfile.TemporaryDirectory() as d:
            run_session(Path(d))
            _REAL_LOG.append(segment_paths(Path(d) / "P01")[0].read_bytes())
    return _REAL_LOG[0]


_EDITS = st.lists(st.tuples(st.sampled_from(["flip", "cut", "insert", "zero", "dup"]),
                            st.floats(0, 1), st.binary(min_size=1, max_size=64)), min_size=1, max_size=4)


@seed(20151)
@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(edits=_EDITS)
def test_fuzzed_logs_never_raise(edits):
    data = bytearray(real_log())
    for kind, where, blob in edits:
        i = int(where * max(0, len(data) - 1))
        if kind == "flip" and data:
            data[i] ^= blob[0] or 0xFF
        elif kind == "cut":
            del data[i:]
        elif kind == "insert":
            data[i:i] = blob
        elif kind == "zero":
            data[i:i + len(blob) * 8] = bytes(len(data[i:i + len(blob) * 8]))
        elif kind == "dup":
            data[i:i] = data[max(0, i - 4096):i]
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "session.mcap"
        p.write_bytes(bytes(data))
        log = read_session(p)  # must not raise
        assert "session.mcap" in log.report()
        h = SessionHistory.read(p)
        assert len(h.records) == len(log.messages)
        SessionHistory.read_ends(p)


_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
                     lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids, max_size=4),
                     max_leaves=20)
_FIELDS = st.sampled_from(["event", "phase", "condition", "position", "task", "demonstration", "keyframe", "skill",
                           "reason", "instrument", "question_id", "answer", "assignment", "protocol", "gap",
                           "t_mono", "t_wall", "timer", "elapsed_s", "index", "plan", "qpos", "hand"])
_VALUES = st.one_of(_JSON, st.sampled_from(["start", "resume", "interrupted", "end", "enter", "exit", "teaching",
                                            "practice", "survey", "K", "G", "demonstration_started",
                                            "keyframe_recorded", "demonstration_ended", "paused", "resumed",
                                            "final", "pre_edit", "undo"]), st.integers(-2, 5))


@seed(20152)
@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(CHANNELS + ("/unknown",)), st.dictionaries(_FIELDS, _VALUES, max_size=8)),
                max_size=30))
def test_any_messages_fold_without_raising(messages):
    h = SessionHistory.fold(messages)
    for c in h.conditions:
        for run in (c.practice, c.teaching):
            run.time_spent(600.0)
            run.completed_demonstrations, run.final_skill, run.locked, run.paused, run.next_demonstration_index
        c.survey.by_instrument
    h.order, h.participant, h.done, h.exited, h.timeline(), h.t_last


# -- write failures -----------------------------------------------------------------------------
def _mount_tmpfs(d: Path, opts: str) -> bool:
    try:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(d)], capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return False
    return r.returncode == 0


@pytest.fixture
def small_disk(tmp_path):
    d = tmp_path / "disk"
    d.mkdir()
    if not _mount_tmpfs(d, "size=2m"):
        pytest.skip("cannot mount a 2 MiB tmpfs here (needs root or CAP_SYS_ADMIN); the disk-full test is skipped")
    yield d
    subprocess.run(["umount", "-l", str(d)], capture_output=True)


def test_full_disk_one_clear_error_nothing_lost_and_resume_finishes(small_disk):
    from study.runner import Next, RobotState, Runner
    from tests.test_runner import Clock

    clock = Clock()
    r = Runner(None, "P01", small_disk, clock=clock, preview="off", order=("K", "G", "KG"), background_flush=False)
    r.handle(Next())
    r.handle(Next())
    filler = small_disk / "filler"
    st_ = os.statvfs(small_disk)
    with open(filler, "wb") as f:  # leave ~300 KiB of room, then run out
        f.write(os.urandom(max(0, st_.f_bavail * st_.f_frsize - (300 << 10))))
    n_ok, err = 0, None
    for i in range(200000):
        clock.t += 1 / 30
        try:
            r.handle(RobotState([0.001 * i] * 6, "open"))
            if i % 50 == 0:
                r._writer.flush()  # what the 0.5 s background flush does in a session
            n_ok += 1
        except LogWriteError as e:
            err = e
            break
    assert err is not None, "the disk never filled up"
    assert n_ok > 1000  # it ran for a while before the disk was full
    text = str(err)
    assert str(small_disk / "P01") in text and "disk is full" in text and "--resume" in text
    with pytest.raises(LogWriteError):  # the same error again, not a second kind of traceback
        r.handle(RobotState([0.0] * 6, "open"))
    r.close()  # quiet: the error was already reported
    log = read_session(small_disk / "P01")
    states = len(log.channel("/robot/state"))
    assert states >= n_ok - 60  # everything flushed before the failure is readable
    assert log.where("/phase", event="enter", phase="teaching")
    filler.unlink()
    r2 = Runner(None, "P01", small_disk, resume=True, clock=Clock(), preview="off")
    assert r2.phase == "teaching"
    r2.handle(Next())
    r2.close()
    h = SessionHistory.read(small_disk / "P01")
    assert len(h.segments) == 2 and h.condition(1).teaching.exited
    assert h.condition(1).teaching.robot_states == states


@pytest.fixture
def read_only_dir(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    if os.geteuid() == 0:  # root writes through permissions: mount a read-only file system instead
        if not _mount_tmpfs(d, "ro,size=1m"):
            pytest.skip("running as root and cannot mount a read-only tmpfs: no read-only folder to test")
        yield d
        subprocess.run(["umount", "-l", str(d)], capture_output=True)
    else:
        d.chmod(0o555)
        yield d
        d.chmod(0o755)


def test_read_only_folder_is_one_clear_error(read_only_dir):
    with pytest.raises(LogWriteError) as e:
        SessionWriter(read_only_dir / "P01")
    assert str(read_only_dir / "P01") in str(e.value) and "cannot be written" in str(e.value)
    assert isinstance(e.value, OSError)
    assert not any(read_only_dir.iterdir())
    from study.runner import Runner
    from tests.test_runner import Clock
    with pytest.raises(LogWriteError, match="cannot be written"):
        Runner(None, "P01", read_only_dir, clock=Clock(), preview="off")


def test_close_of_a_writer_that_failed_to_open_is_a_no_op(tmp_path):
    """A signal handler may find and close() a writer whose construction raised: nothing happens."""
    (tmp_path / "afile").write_text("x")
    w = SessionWriter.__new__(SessionWriter)
    with pytest.raises(LogWriteError, match="afile") as e:
        w.__init__(tmp_path / "afile" / "P01")  # a file in the path: the folder cannot be made
    assert "is a file, not a folder" in str(e.value)
    w.close()
    assert w.failed is None and w.path is None


def test_replay_cli_on_a_malformed_log_says_what_it_skipped(tmp_path, capsys, monkeypatch):
    from study.cli import main

    monkeypatch.setenv("HOME", str(tmp_path))
    folder = tmp_path / "P01"
    folder.mkdir()
    raw_log(folder / "session.mcap", [("/session", GOOD), ("/experimenter", b"[" * 5000),
                                      ("/experimenter", b"\xff\xfe"), ("/phase", b'{"event": "enter"')])
    assert main(["replay", str(folder), "--save", str(tmp_path / "P01.rrd")]) == 0
    err = capsys.readouterr().err
    assert "session.mcap" in err and "3 unreadable message(s) dropped" in err and "Traceback" not in err
    empty = tmp_path / "E01"
    empty.mkdir()
    raw_log(empty / "session.mcap", [("/experimenter", b"\xff")])
    assert main(["replay", str(empty), "--save", str(tmp_path / "E01.rrd")]) == 2
    err = capsys.readouterr().err
    assert "no readable messages" in err and "E01" in err and "Fix:" in err
