"""The `study` command as a user runs it: help, the demo's first steps, a closed pipe."""

import os
import subprocess
import sys

import pytest

from study.cli import COMMANDS, build_parser


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "study.cli", *args], capture_output=True, text=True,
                          timeout=300, **kw)


def test_every_command_is_registered():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)


def test_every_command_says_what_it_does():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name, parser in sub.choices.items():
        assert parser.description and len(parser.description) > 40, name
    proto = sub.choices["protocol"]
    check = next(a for a in proto._actions if a.dest == "protocol_command").choices["check"]
    assert check.description and "line" in check.description


def test_no_command_prints_help_and_fails():
    r = run()
    assert r.returncode == 2 and "demo" in r.stdout and "analyze" in r.stdout


def test_demo_learns_plans_and_evaluates_the_example_skill():
    r = run("demo", "--learn-only", "--jobs", "1")
    assert r.returncode == 0, r.stderr
    assert "3 c-keyframes (learned, paper)" in r.stdout
    assert "Planned with OMPL" in r.stdout and "robustness:" in r.stdout
    assert "leaked" not in r.stderr  # nanobind's exit noise never reaches users


def test_closed_pipe_is_not_an_error():
    p = subprocess.Popen([sys.executable, "-m", "study.cli", "environments"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()
    assert p.wait(timeout=120) == 0
    assert b"Traceback" not in p.stderr.read()


# -- issue 14 item 4: everyday conventions ---------------------------------------------------------
def test_version():
    from study.versions import own_version as version

    from importlib.metadata import version as dist_version

    r = run("--version")
    first, *libs = r.stdout.strip().splitlines()
    assert r.returncode == 0 and first.startswith(f"study {version()} ") and version() != "unknown"
    assert "Python " in first and "Linux" in first
    named = dict(line.split() for line in libs)
    for lib in ("mujoco", "ompl", "numpy", "scipy", "pandas", "statsmodels", "pingouin", "mcap",
                "rerun-sdk", "viser"):
        assert named[lib] == dist_version(lib)


def test_jobs_has_one_default_and_no_progress_is_everywhere():
    from study.commands.options import DEFAULT_JOBS

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    parsers = dict(sub.choices)
    export = next(a for a in parsers["export"]._actions if a.dest == "export_format").choices["foxglove"]
    parsers["export foxglove"] = export
    jobs = {n: a.default for n, p in parsers.items() for a in p._actions if a.dest == "jobs"}
    assert set(jobs) >= {"analyze", "evaluate", "demo", "simulate", "power"} and set(jobs.values()) == {DEFAULT_JOBS}
    long_commands = {"simulate", "evaluate", "analyze", "replay", "export foxglove", "demo"} | (
        {"power"} & set(parsers))
    for name in long_commands:
        assert any(a.dest == "no_progress" for a in parsers[name]._actions), name
    r = run("evaluate", "x.json", "--jobs", "0")
    assert r.returncode == 2 and "at least 1" in r.stderr


def test_progress_off_a_terminal_is_lines_not_carriage_returns(tmp_path):
    r = run("simulate", "--participants", "1", "--out", str(tmp_path / "sim"), "--no-preview")
    assert r.returncode == 0, r.stderr
    assert "\r" not in r.stderr and "simulating: 1/1 participants" in r.stderr
    r = run("export", "foxglove", str(tmp_path / "sim" / "S01"), str(tmp_path / "S01.mcap"), "--no-progress")
    assert r.returncode == 0 and r.stderr == ""


def test_progress_factory_on_a_terminal_is_tqdm():
    import io

    from study.commands.options import LineProgress, NoProgress, progress

    class Tty(io.StringIO):
        def isatty(self):
            return True

    out = Tty()
    bar = progress(range(3), desc="x", unit="env", stream=out)
    assert type(bar).__name__ == "tqdm" and list(bar) == [0, 1, 2]
    bar.close()
    assert "\r" in out.getvalue() and "env" in out.getvalue()
    assert isinstance(progress(range(3), desc="x", unit="env", stream=io.StringIO()), LineProgress)
    assert isinstance(progress(range(3), desc="x", unit="env", enabled=False), NoProgress)


# -- issue 15: reproducers as CLI regression tests ---------------------------------------------------
GOOD_SKILL = ('{"schema": "ckf.skill", "version": 1, "name": "s", "task": "platter", "keyframes": [{"center": '
              '[CX, 0.0, 0.2], "rotation": [1, 0, 0, 0], "half_extents": [0.05, 0.05, 0.05], "orientation": '
              '[1, 0, 0, 0], "hand": "open"}]}')


@pytest.mark.parametrize("content, says", [
    (b"\xff\xfe{", "is not UTF-8"),
    (GOOD_SKILL.replace("CX", "1" + "0" * 400).encode(), "401 digits"),
    (GOOD_SKILL.replace("CX", "1" + "0" * 5000).encode(), "5001 digits"),
    (b"[" * 1000, "nested more than"),
    (GOOD_SKILL.replace("CX", "NaN").encode(), "keyframes[0].center"),
    (GOOD_SKILL.replace('"s"', "[1]").replace("CX", "0.5").encode(), "field 'name'"),
])
def test_bad_skill_files_give_one_clear_error(tmp_path, content, says):
    p = tmp_path / "bad.json"
    p.write_bytes(content)
    r = run("evaluate", str(p), "--no-progress")
    assert r.returncode == 2, r.stderr
    assert says in r.stderr and str(p) in r.stderr and "Fix:" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_skill_path_that_is_a_device_or_folder(tmp_path):
    for path in ("/dev/zero", str(tmp_path)):
        r = run("evaluate", path)
        assert r.returncode == 2 and "not a regular file" in r.stderr and "Traceback" not in r.stderr


def test_participant_id_with_a_trailing_newline_is_refused(tmp_path):
    r = run("session", "--participant", "P01\n", "--terminal", "--root", str(tmp_path), input="")
    assert r.returncode == 2, r.stderr
    assert "participant id 'P01\\n'" in r.stderr and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []  # no folder was made for it


def _namespace_mount() -> str | None:
    """Why a private tmpfs cannot be mounted here (None when it can)."""
    import shutil

    if not shutil.which("unshare"):
        return "no unshare(1) on this machine"
    try:
        r = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
                           capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"cannot run unshare: {e}"
    return None if r.returncode == 0 else f"cannot mount a tmpfs in a user namespace: {r.stderr.strip()}"


NO_MOUNT = _namespace_mount()


def in_namespace(script: str, **kw):
    """Run a shell script in a private user+mount namespace (mounts vanish with it)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), STUDY=f"{sys.executable} -m study.cli")
    return subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, timeout=600,
                          env=env, **kw)


@pytest.mark.slow
@pytest.mark.skipif(NO_MOUNT is not None, reason=str(NO_MOUNT))
def test_read_only_output_folders_give_one_message(tmp_path):
    from study.replay.fixtures import write_demo_session

    write_demo_session(tmp_path / "src", "P01", teaching_s=10.0, robot_hz=5.0)
    ro = tmp_path / "ro"
    ro.mkdir()
    script = f"""mount -t tmpfs -o ro,size=64k tmpfs {ro} || exit 99
$STUDY simulate --participants 1 --out {ro}/sim --no-progress; echo "rc=$?"
$STUDY session --participant P01 --terminal --root {ro} </dev/null; echo "rc=$?"
$STUDY analyze {tmp_path}/src --out {ro}/report --no-robustness --no-progress --measures teaching_time_s; echo "rc=$?"
$STUDY replay {tmp_path}/src/P01 --save {ro}/P01.rrd; echo "rc=$?"
$STUDY export foxglove {tmp_path}/src/P01 {ro}/P01.mcap; echo "rc=$?"
"""
    r = in_namespace(script, cwd=tmp_path)
    assert "Traceback" not in r.stderr, r.stderr
    assert r.stdout.count("rc=1") + r.stdout.count("rc=2") == 5, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 5, lines  # one message a command
    for line, names in zip(lines, [("sim",), ("P01",), ("report",), ("P01.rrd",), ("P01.mcap",)]):
        assert str(ro) in line and all(n in line for n in names), line  # names the folder (and file)
        assert "read-only" in line.lower(), line
        assert "Fix" in line or "choose" in line, line  # and what to do


@pytest.mark.slow
@pytest.mark.skipif(NO_MOUNT is not None, reason=str(NO_MOUNT))
def test_full_disk_keeps_what_was_written_and_resume_finishes(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    script = f"""mount -t tmpfs -o size=300k tmpfs {disk} || exit 99
$STUDY simulate --participants 2 --out {disk}/sim --no-preview --no-progress --jobs 1; echo "rc=$?"
mount -o remount,size=20m {disk}
$STUDY simulate --participants 2 --out {disk}/sim --no-preview --no-progress --resume; echo "rc=$?"
$STUDY analyze {disk}/sim --no-robustness --no-progress > /dev/null; echo "rc=$?"
cp -r {disk}/sim {tmp_path}/kept
"""
    r = in_namespace(script, cwd=tmp_path)
    assert "Traceback" not in r.stderr, r.stderr
    assert [w for w in r.stdout.split() if w.startswith("rc=")] == ["rc=1", "rc=0", "rc=0"], (r.stdout, r.stderr)
    assert "1 resumed" in r.stdout  # the participant cut by the full disk continued from its log
    # (--jobs 1 where the disk fills: in turn, only the second participant is cut)
    assert any(w in r.stderr.lower() for w in ("no space left", "disk is full")) and f"{disk}/sim" in r.stderr and "--resume" in r.stderr
    assert "[Errno" not in r.stderr
    from study.log import read_session

    for pid in ("S01", "S02"):
        log = read_session(tmp_path / "kept" / pid)
        assert any(ch == "/phase" and m.get("phase") == "done" for ch, m in log.messages), pid
