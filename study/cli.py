"""The `study` command: one subcommand per module in `study.commands`.

Each command module defines `register(subparsers)`, which adds its parser and sets
`func=run` (a function of the parsed arguments returning an exit code). Modules import their
heavy dependencies inside `run`, so `study --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Subcommand modules, in the order `study --help` lists them.
COMMANDS = ("demo", "session", "simulate", "analyze", "power", "evaluate", "environments", "replay", "protocol")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="study",
        description="ckf-study: teach c-keyframe skills, run counterbalanced studies, analyse them.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"study.commands.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"study.commands.{name}":
                continue  # command not built yet
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `study environments | head`: the reader left; not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        _silence_nanobind_exit_noise()


def _silence_nanobind_exit_noise() -> None:
    """OMPL's nanobind bindings print 'leaked' lines at interpreter exit; users should not see them."""
    if "ompl" in sys.modules:
        import atexit
        import os

        def _close_stderr() -> None:
            sys.stderr.flush()
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)

        atexit.register(_close_stderr)


if __name__ == "__main__":
    sys.exit(main())
