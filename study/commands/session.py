"""`study session`: run one participant's session in the browser (or in the terminal).

Checks that the pages can be served at --host/--port BEFORE the session writes anything (a busy
port or an unknown host is a clear error, no session.mcap left behind), starts the study runner
for the participant and the browser front end (study/teach: viser, 127.0.0.1 unless --host says
otherwise), prints the participant's URL and the experimenter's URL (with its random token), and
serves until Ctrl+C. The experimenter's page walks through the protocol (Start / Next, Pause,
notes). `--terminal` uses the text front end (study/terminal.py) instead.
"""

from __future__ import annotations

import argparse
import signal
import sys


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `study session` subcommand, its options and help to `sub` (`run` is its func)."""
    p = sub.add_parser("session", help="run a participant's session in the browser",
                       description="Run one participant's teaching session through the protocol "
                                   "(introduction, practice, timed teaching and surveys per condition, in a "
                                   "counterbalanced order) in the browser, or with --terminal at a text "
                                   "prompt. The participant's page and the experimenter's page (which needs "
                                   "the token printed here) are served on 127.0.0.1 unless --host says "
                                   "otherwise. Everything is logged to ROOT/PARTICIPANT/session.mcap; existing "
                                   "data is never overwritten: continue an interrupted session with --resume.")
    p.add_argument("--participant", required=True, help="participant id, e.g. P01")
    p.add_argument("--protocol", default=None, help="protocol TOML (default protocols/kurenkov2015.toml)")
    p.add_argument("--root", default="sessions", help="sessions folder (default: sessions)")
    p.add_argument("--port", type=int, default=None,
                   help="port of the participant's page (default: the first free one from 8080)")
    p.add_argument("--experimenter-port", type=int, default=None,
                   help="port of the experimenter's page (default: the first free one after --port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="interface to listen on (default 127.0.0.1; anything else exposes the pages to the "
                        "network, on purpose; the experimenter's page still needs its token)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted session from its log")
    p.add_argument("--level", default=None,
                   help="the participant's level of the protocol's between-subjects factor, when the "
                        "experimenter records it (e.g. --level expert) instead of the balanced assignment")
    p.add_argument("--terminal", action="store_true", help="use the terminal front end instead of the browser")
    p.add_argument("--render-scale", type=_render_scale, default=None, metavar="S",
                   help="the 3D view's pixels per screen (CSS) pixel (default 0.5: smooth with "
                        "software WebGL; 1 for full sharpness on a machine with a GPU)")
    p.set_defaults(func=run)


def _render_scale(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number; give e.g. --render-scale 1") from None
    if not 0.1 <= v <= 2:
        raise argparse.ArgumentTypeError(f"{v:g}: give a scale from 0.1 to 2 (1 = one per screen pixel)")
    return v


def run(args: argparse.Namespace) -> int:
    """Do `study session` with the parsed `args`; returns the exit status (0 on success)."""
    from study import runner as R

    if args.resume and args.level:
        print("error: --level is recorded when a session starts; a resumed session keeps its level. "
              "Leave --level out with --resume", file=sys.stderr)
        return 2
    if args.terminal:  # no browser: commands typed at a prompt (stdin)
        from study.terminal import run_session

        if args.port or args.experimenter_port or args.host != "127.0.0.1":
            print("note: --port, --experimenter-port and --host are for the browser; the terminal front end "
                  "ignores them", file=sys.stderr)
        return int(run_session(participant=args.participant, protocol=args.protocol, root=args.root,
                               resume=args.resume, level=args.level))

    from study.teach import security

    # the addresses first: nothing may be written for a session that cannot be served
    try:
        if args.port is not None:
            port = security.check_serveable(args.host, args.port)
        else:
            port = security.free_port(args.host, 8080)
        if args.experimenter_port is not None:
            if args.experimenter_port and args.experimenter_port == port:
                raise security.ServeError(f"--experimenter-port {port}: the participant's page uses that port; "
                                          "choose another")
            exp_port = security.check_serveable(args.host, args.experimenter_port, what="the experimenter page")
        else:
            exp_port = security.free_port(args.host, port + 1)
    except security.ServeError as e:
        print(f"error: {e}\nNothing was written.", file=sys.stderr)
        return 2
    if not security.is_loopback(args.host):
        print(f"WARNING: serving on {args.host}: anyone who can reach it can open the participant's page; the "
              "experimenter's page still needs its token. Nothing is encrypted.", file=sys.stderr)
    from ckf.chain_ik import warm

    warm()  # numba loaded before the runner's warm-up thread starts importing the learner and planner
    try:
        runner = R.Runner(args.protocol, args.participant, root=args.root, resume=args.resume, level=args.level)
    except (R.SessionExists, R.NothingToResume, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return serve(runner, host=args.host, port=port, experimenter_port=exp_port, render_scale=args.render_scale)


def serve(runner, *, host: str = "127.0.0.1", port: int = 0, experimenter_port: int = 0, on_url=None,
          stop=None, render_scale: float | None = None) -> int:
    """Serve the runner in the browser until Ctrl+C (or `stop()` is true); returns 0."""
    from study.teach import security
    from study.teach.app import Frontend

    from study.teach.app import RENDER_SCALE

    from ckf.chain_ik import warm

    warm()  # the compiled IK (hand guide, planner) loaded before the page is served, not on a drag
    fe = Frontend(runner, host=host, port=port, experimenter_port=experimenter_port,
                  render_scale=RENDER_SCALE if render_scale is None else render_scale)
    try:
        try:
            url, exp_url = fe.start()
        except security.ServeError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(f"Session {runner.participant} (phase: {runner.phase}; log: {runner.folder})\n"
              f"  participant's page:   {url}\n"
              f"  experimenter's page:  {exp_url}\n"
              "Open the participant's page on the participant's screen and the experimenter's page (keep its "
              "token to yourself) on yours. Ctrl+C stops the server; the log is kept.", flush=True)
        if on_url is not None:
            on_url(url, exp_url)
        done_said = [False]

        def linger() -> bool:
            if not done_said[0]:
                done_said[0] = True
                print("The session is complete; the participant's page thanks them. Ctrl+C stops the server.",
                      flush=True)
            return stop is None or not stop()

        prev = signal.getsignal(signal.SIGTERM)
        if prev is signal.SIG_DFL and _main_thread():
            signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler and _main_thread():
            signal.signal(signal.SIGINT, _ctrl_c)
        fe.run(stop=stop, linger=linger)
    except KeyboardInterrupt:
        if not runner.done:
            print("interrupted: the log is kept; continue with --resume", file=sys.stderr)
    finally:
        if _main_thread() and signal.getsignal(signal.SIGINT) is _ctrl_c:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        fe.close()
        runner.close()
    return 0


def _ctrl_c(signum, frame) -> None:
    """Ctrl-C as Python's own handler, except inside a finalizer or the log's writers (where the
    KeyboardInterrupt would be lost or cut a record): then it comes again in a moment."""
    import os
    import threading

    from study.cli import RETRY_S, in_critical_section

    if in_critical_section(frame):
        t = threading.Timer(RETRY_S, os.kill, (os.getpid(), signum))
        t.daemon = True
        t.start()
        return
    raise KeyboardInterrupt


def _main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()
