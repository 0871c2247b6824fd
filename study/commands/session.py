"""`study session`: run one participant's session in the browser (or in the terminal).

Starts the study runner for the participant and MuJoCo Studio's web viewer with the teaching
plugins (study/teach), bound to 127.0.0.1 unless --host says otherwise, prints the URL and
serves until the session is done or Ctrl+C. The experimenter panel walks through the protocol
(Next). `--terminal` uses the text front end (study/terminal.py) instead of the browser.
"""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("session", help="run a participant's session in the browser",
                       description="Run one participant's teaching session through the protocol "
                                   "(introduction, practice, timed teaching and surveys per condition, in a "
                                   "counterbalanced order) in the browser GUI, or with --terminal at a text "
                                   "prompt. Everything is logged to ROOT/PARTICIPANT/session.mcap; existing "
                                   "data is never overwritten: continue an interrupted session with --resume.")
    p.add_argument("--participant", required=True, help="participant id, e.g. P01")
    p.add_argument("--protocol", default=None, help="protocol TOML (default protocols/kurenkov2015.toml)")
    p.add_argument("--root", default="sessions", help="sessions folder (default: sessions)")
    p.add_argument("--port", type=int, default=0, help="HTTP port (default: first free from 8080)")
    p.add_argument("--host", default="127.0.0.1",
                   help="interface to listen on (default 127.0.0.1; anything else exposes the "
                        "unauthenticated GUI to the network, on purpose)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted session from its log")
    p.add_argument("--terminal", action="store_true", help="use the terminal front end instead of the browser")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from study import runner as R

    if args.terminal:  # no browser, no MuJoCo Studio: commands typed at a prompt (stdin)
        from study.terminal import run_session

        if args.port or args.host != "127.0.0.1":
            print("note: --port and --host are for the browser; the terminal front end ignores them",
                  file=sys.stderr)
        return int(run_session(participant=args.participant, protocol=args.protocol, root=args.root,
                               resume=args.resume))

    try:
        runner = R.Runner(args.protocol, args.participant, root=args.root, resume=args.resume)
    except (R.SessionExists, R.NothingToResume, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return serve(runner, host=args.host, port=args.port)


def serve(runner, *, host: str = "127.0.0.1", port: int = 0, on_url=None, stop=None) -> int:
    """Serve the runner in the browser until it is done (or `stop()` is true, or Ctrl+C)."""
    from mujoco.studio import viewer_handle  # noqa: F401  (fail early if Studio is missing)

    from study.teach import app
    from study.teach.bridge import TeachContext
    from study.teach.runner_session import RunnerSession

    session = RunnerSession(runner)
    ctx = TeachContext(session)
    with app.settings_ini(runner.folder / "studio.ini"):
        handle = app.launch(ctx, host=host, port=port)
        try:
            p = app.viewer_port(handle)
            shown = "127.0.0.1" if host in ("127.0.0.1", "::1", "localhost") else host
            url = f"http://{shown}:{p}/"
            print(f"Session {runner.participant}: open {url} in a browser "
                  f"(phase: {runner.phase}; log: {runner.folder})", flush=True)
            if on_url is not None:
                on_url(url)
            while handle.is_running() and not runner.done and not (stop is not None and stop()):
                handle.sync()
        except KeyboardInterrupt:
            print("interrupted: the log is kept; continue with --resume", file=sys.stderr)
        finally:
            handle.close()
            session.close()
    return 0
