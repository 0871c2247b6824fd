"""The `study` command as a user runs it: help, the demo's first steps, a closed pipe."""

import subprocess
import sys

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
