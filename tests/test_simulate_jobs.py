"""`study simulate --jobs N`: participants run in parallel get the assignments and logs they get in turn."""

import pytest

from study.cli import main
from study.counterbalance import SessionSummary, protocol_assign
from study.log import read_session
from study.protocol import load_protocol
from study.schedule import assign_in_turn
from test_simulated import strip

#: wall-clock fields beside those of test_simulated: how long a preview's execution took
WALL = {"execution_time_s"}


def _strip(x):
    x = strip(x)
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in WALL}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


@pytest.mark.slow
def test_jobs_2_gives_each_participant_the_assignment_and_log_of_jobs_1(tmp_path, capsys):
    """Two participants of a two-condition study, one with a preview (OMPL plan, MuJoCo
    execution): in parallel both would see an empty folder and take order 1 unless the
    assignments are decided before they start."""
    args = ["simulate", "--protocol", "protocols/two-mode.toml", "--participants", "2", "--seed", "1",
            "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "one"), "--jobs", "1"]) == 0
    assert main([*args, "--out", str(tmp_path / "two"), "--jobs", "2"]) == 0
    assert "2 processes" in capsys.readouterr().out
    orders = []
    previews = 0
    for pid in ("S01", "S02"):
        one, two = read_session(tmp_path / "one" / pid), read_session(tmp_path / "two" / pid)
        assert one.complete and two.complete
        start = two.where("/session", event="start")[0]
        assert start["assignment"] == one.where("/session", event="start")[0]["assignment"]
        orders.append(tuple(start["assignment"]["order"]))
        previews += len(two.where("/preview", event="result"))
        assert _strip(one.messages) == _strip(two.messages)
    assert orders[0] != orders[1] and previews >= 1


def test_assignments_in_turn_count_a_resumed_session_once_its_turn_has_passed():
    p = load_protocol("protocols/two-mode.toml")
    first = protocol_assign(p, [])
    sessions = [SessionSummary("S02", first.order, False)]  # interrupted, resumed at its turn
    got = assign_in_turn(p, ["S01", "S02", "S03"], sessions, resuming=["S02"])
    assert set(got) == {"S01", "S03"}  # S02 keeps the order it recorded
    # S01 runs before S02 is resumed: S02 counts as started, so S01 gets the other order
    assert got["S01"] == protocol_assign(p, sessions)
    assert got["S01"].order != first.order
    # S03 comes after both completed: one of each order, so the first order again, counted
    done = [SessionSummary("S01", got["S01"].order, True), SessionSummary("S02", first.order, True)]
    assert got["S03"] == protocol_assign(p, done) and got["S03"].counts == (1, 1)


@pytest.mark.parametrize("jobs", ["0", "-1", "two"])
def test_simulate_refuses_a_bad_number_of_processes(tmp_path, capsys, jobs):
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--participants", "1", "--out", str(tmp_path), "--jobs", jobs])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--jobs" in err and ("at least 1" in err or "not a number of processes" in err)
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_a_stop_closes_every_parallel_session_and_resume_finishes_them(tmp_path):
    """SIGTERM to `study simulate --jobs 2`: each worker closes the session it runs (a complete
    MCAP file with its footer), no further participant starts, and --resume finishes them."""
    import signal
    import subprocess
    import sys

    from test_signals import assert_complete, start, wait_for_log

    out = tmp_path / "sim"
    p = start("simulate", "--participants", "3", "--out", str(out), "--wall-delay", "0.02", "--no-preview",
              "--jobs", "2")
    wait_for_log(out / "S01", p)
    wait_for_log(out / "S02", p)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err and "stopped by SIGTERM" in err
    for pid in ("S01", "S02"):
        assert_complete(out / pid / "session.mcap")
        log = read_session(out / pid)
        assert not any(ch == "/phase" and m.get("phase") == "done" for ch, m in log.messages)
    assert not (out / "S03").exists()  # the stop started no other participant
    r = subprocess.run([sys.executable, "-m", "study.cli", "simulate", "--participants", "3", "--out", str(out),
                        "--resume", "--no-preview", "--no-progress", "--jobs", "2"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "1 simulated, 2 resumed" in r.stdout, r.stderr
    for pid in ("S01", "S02", "S03"):
        assert any(ch == "/phase" and m.get("phase") == "done" for ch, m in read_session(out / pid).messages)
