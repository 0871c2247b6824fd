"""A clock that tells the truth: MCAP log_time = publish_time = epoch + t_mono, in every segment
(issue 14), read back with the mcap library's own readers."""

import json
import shutil

import pytest
from mcap.exceptions import McapError
from mcap.stream_reader import StreamReader
from mcap.records import Message, Metadata

from study.log import SIMULATED_EPOCH, segment_paths
from study.runner import DemonstrationStarted, KeyframeRecorded, Next, Runner
from study.simulated import SimClock, simulate_participant
from tests.test_runner import Clock, demo


def mcap_messages(folder):
    """[(segment index, log_time, publish_time, message)] and {segment: clock metadata}, every segment,
    through mcap's StreamReader (a crashed segment reads up to where it was cut)."""
    out, clocks = [], {}
    for k, path in enumerate(segment_paths(folder)):
        with open(path, "rb") as f:
            try:
                for rec in StreamReader(f, skip_magic=False).records:
                    if isinstance(rec, Message):
                        out.append((k, rec.log_time, rec.publish_time, json.loads(rec.data)))
                    elif isinstance(rec, Metadata) and rec.name == "clock":
                        clocks[k] = dict(rec.metadata)
            except (McapError, EOFError, ValueError, Exception) as e:  # the cut tail of a killed segment
                assert k < len(segment_paths(folder)) - 1, e
    return out, clocks


def spans(msgs):
    lt = [m[1] for m in msgs]
    tm = [m[3]["t_mono"] for m in msgs]
    return (max(lt) - min(lt)) / 1e9, max(tm) - min(tm)


def test_simulated_session_lasts_as_long_as_it_was_simulated(tmp_path):
    r = simulate_participant("S01", 0, str(tmp_path), 3, preview=False)
    msgs, clocks = mcap_messages(tmp_path / "S01")
    assert clocks[0]["kind"] == "simulated" and float(clocks[0]["epoch_unix_s"]) == SIMULATED_EPOCH
    log_span, mono_span = spans(msgs)
    assert mono_span > 300  # minutes of simulated teaching, written in about a second
    assert log_span == pytest.approx(mono_span, abs=r.protocol.tick_s)
    for _, lt, pt, m in msgs:
        assert lt == pt == round((SIMULATED_EPOCH + m["t_mono"]) * 1e9)


def test_resumed_simulated_session_continues_the_same_clock(tmp_path):
    clock = SimClock()
    r = Runner(None, "S01", tmp_path / "a", clock=clock, preview="off",
               simulated={"teacher": {}, "seed": 1, "index": 0})
    r.handle(Next())
    r.handle(Next())
    clock.advance(200.0)
    r.tick()
    r._writer.flush()
    shutil.copytree(tmp_path / "a", tmp_path / "b")  # what a kill -9 leaves
    r.close()
    runner = simulate_participant("S01", 0, str(tmp_path / "b"), 1, resume=True, preview=False)
    msgs, clocks = mcap_messages(tmp_path / "b" / "S01")
    assert sorted(clocks) == [0, 1] and clocks[0] == clocks[1] and clocks[0]["kind"] == "simulated"
    assert {m[0] for m in msgs} == {0, 1}
    log_span, mono_span = spans(msgs)
    assert log_span == pytest.approx(mono_span, abs=runner.protocol.tick_s)
    assert all(lt == round((SIMULATED_EPOCH + m["t_mono"]) * 1e9) for _, lt, _, m in msgs)


def test_person_session_is_on_the_wall_clock_and_a_resume_continues_it(tmp_path):
    wall0 = 1.8e9
    clock = Clock()
    r = Runner(None, "P01", tmp_path / "a", clock=clock, wall=lambda: wall0 + clock.t, preview="off",
               order=("K", "G", "KG"))
    r.handle(Next())
    r.handle(Next())
    demo(r, clock)
    r.handle(DemonstrationStarted())
    r.handle(KeyframeRecorded([0.4, 0, 0.2], [0, 1, 0, 0]))
    clock.t += 30
    r.tick()
    r._writer.flush()
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    r.close()
    clock2 = Clock()  # a new process; an hour of wall time later
    r2 = Runner(None, "P01", tmp_path / "b", resume=True, clock=clock2, wall=lambda: wall0 + 3600 + clock2.t,
                preview="off")
    demo(r2, clock2)
    r2.handle(Next())
    r2.close()
    msgs, clocks = mcap_messages(tmp_path / "b" / "P01")
    assert clocks[0]["kind"] == "wall" and clocks[1] == clocks[0]
    epoch = float(clocks[0]["epoch_unix_s"])
    first = msgs[0][3]
    assert epoch == pytest.approx(first["t_wall"] - first["t_mono"])
    for k, lt, pt, m in msgs:
        assert lt == pt == round((epoch + m["t_mono"]) * 1e9)
        if k == 0:  # while the first run ran, log_time was its wall clock (timer ticks are stamped when
            # they fell due, which can be before they were written)
            assert lt / 1e9 <= m["t_wall"] + 1e-3
            if "elapsed_s" not in m:
                assert abs(lt / 1e9 - m["t_wall"]) < 1e-3
    log_span, mono_span = spans(msgs)
    assert log_span == pytest.approx(mono_span, abs=1.0)  # the hour's gap is not on the session clock
    seg1 = [m for m in msgs if m[0] == 1]
    assert seg1[0][3]["t_wall"] - msgs[-1 - len(seg1)][3]["t_wall"] >= 3600 - 100  # t_wall still says when it happened
