"""Writes never follow or replace anything but regular files (issue 24 item 4), and a FIFO given as an
input is refused at once instead of blocking (item 3): every command that writes, through the CLI."""

from __future__ import annotations

import json
import os
import socket
import stat
from pathlib import Path

import pytest

from ckf.file_kinds import OutputRefused, refusal, write_atomic
from study.cli import main
from study.replay.fixtures import write_demo_session


def _specials(tmp_path: Path) -> dict[str, Path]:
    """A FIFO, a socket, a symlink out of the folder and (as root) a character device, all named *.out."""
    d = tmp_path / "specials"
    d.mkdir()
    out = {}
    os.mkfifo(d / "fifo.out")
    out["FIFO"] = d / "fifo.out"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(d / "sock.out"))
    out["socket"] = d / "sock.out"
    outside = tmp_path / "outside.txt"
    outside.write_text("someone else's file\n")
    (d / "link.out").symlink_to(outside)
    out["symbolic link"] = d / "link.out"
    if os.geteuid() == 0:
        os.mknod(d / "null.out", stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a copy of /dev/null's node
        out["character device"] = d / "null.out"
    return out


def _unchanged(paths: dict[str, Path], tmp_path: Path) -> None:
    for kind, p in paths.items():
        st = os.lstat(p)
        assert not stat.S_ISREG(st.st_mode), f"{kind} at {p} was replaced by a regular file"
    assert (tmp_path / "outside.txt").read_text() == "someone else's file\n"


def test_refusal_names_each_kind_and_write_atomic_keeps_them(tmp_path):
    specials = _specials(tmp_path)
    for kind, p in specials.items():
        why = refusal(p, overwrite=True)
        assert why and kind in why and str(p) in why
        with pytest.raises(OutputRefused, match="nothing was written"):
            write_atomic(p, "x")
    _unchanged(specials, tmp_path)
    ok = tmp_path / "ok.txt"
    write_atomic(ok, "one")
    write_atomic(ok, "two")
    assert ok.read_text() == "two" and refusal(ok, overwrite=False) == "exists"
    assert stat.S_IMODE(ok.stat().st_mode) == 0o666 & ~_umask()
    assert not list(tmp_path.glob(".*.tmp")) and not list((tmp_path / "specials").glob(".*.tmp"))


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


@pytest.fixture(scope="module")
def demo_session(tmp_path_factory):
    root = tmp_path_factory.mktemp("demo")
    write_demo_session(root, "P01", teaching_s=5.0, robot_hz=5.0)
    return root / "P01"


def test_export_and_replay_refuse_special_files_even_with_overwrite(demo_session, tmp_path, capsys):
    specials = _specials(tmp_path)
    for kind, p in specials.items():
        assert main(["export", "foxglove", str(demo_session), str(p), "--overwrite", "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert kind in err and "nothing was written" in err and "Traceback" not in err
        assert main(["replay", str(demo_session), "--save", str(p)]) == 2
        err = capsys.readouterr().err
        assert kind in err and "Traceback" not in err
    _unchanged(specials, tmp_path)
    assert not list((tmp_path / "specials").glob(".*.tmp"))


def test_analyze_refuses_a_report_folder_whose_report_name_is_a_fifo(tmp_path, capsys):
    from test_analysis_csv_robust import HEADER, _good_rows

    csv = tmp_path / "r.csv"
    csv.write_text("\n".join([HEADER] + _good_rows()) + "\n")
    out = tmp_path / "rep"
    out.mkdir()
    os.mkfifo(out / "report.md")
    assert main(["analyze", str(csv), "--out", str(out), "--no-robustness", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "report.md" in err and "FIFO" in err and "Traceback" not in err
    assert stat.S_ISFIFO(os.lstat(out / "report.md").st_mode)


def test_skill_files_and_skill_save_never_write_through_a_link(tmp_path):
    from ckf.skill import Skill
    from study.log.skill_files import export_skill

    skill = Skill.from_dict({"name": "s", "task": "platter", "version": 1, "keyframes": []})
    outside = tmp_path / "outside.json"
    outside.write_text("{}")
    (tmp_path / "s.json").symlink_to(outside)
    with pytest.raises(OutputRefused, match="symbolic link"):
        skill.save(tmp_path / "s.json", overwrite=True)
    (tmp_path / "1_K_platter.json").symlink_to(outside)
    with pytest.raises(OutputRefused, match="symbolic link"):
        export_skill(tmp_path, 1, "K", "platter", skill.to_dict())
    assert outside.read_text() == "{}"
    p = skill.save(tmp_path / "new.json")
    assert json.loads(p.read_text())["name"] == "s"
    with pytest.raises(FileExistsError):
        skill.save(p)


@pytest.mark.parametrize("argv", [["protocol", "check", "{fifo}"], ["simulate", "--protocol", "{fifo}", "--out", "{out}"],
                                  ["analyze", "{fifo}", "--out", "{out}"]])
def test_a_fifo_given_as_an_input_is_refused_at_once(tmp_path, capsys, argv):
    fifo = tmp_path / ("p.toml" if "analyze" not in argv else "r.csv")
    os.mkfifo(fifo)
    code = main([a.format(fifo=fifo, out=tmp_path / "o") for a in argv])  # a hang here is the bug
    err = capsys.readouterr().err
    assert code != 0 or "problem" in err
    assert "FIFO" in err and str(fifo) in err and "Traceback" not in err


def test_a_fifo_named_like_a_log_segment_is_never_written_into(tmp_path):
    from study.log import LogWriteError, SessionWriter

    os.mkfifo(tmp_path / "session.mcap")
    with pytest.raises(LogWriteError, match="FIFO"):
        SessionWriter(tmp_path)
    assert stat.S_ISFIFO(os.lstat(tmp_path / "session.mcap").st_mode)
