"""`study simulate`: run simulated participants through the real session runner into MCAP logs."""

from __future__ import annotations

import argparse
import sys

from study.commands import options


MAX_PARTICIPANTS = 10_000


def register(subparsers) -> None:
    """Add the `study simulate` subcommand, its options and help to `subparsers` (`run` is its func)."""
    p = subparsers.add_parser(
        "simulate", help="simulate a study with scripted participants",
        description="Run N scripted teachers (S01, S02, ...) through the real session runner: each gets a "
                    "counterbalanced condition order, teaches in every mode, answers the surveys, and is "
                    "logged exactly like a person (OUT/<id>/session.mcap plus each condition's skill JSON). "
                    "The same --seed gives the same sessions. Existing sessions are never overwritten: "
                    "--resume skips complete ones and continues interrupted ones.")
    p.add_argument("--participants", type=int, default=10, help="how many participants (S01, S02, ...)")
    p.add_argument("--out", default="sessions/sim", help="output folder (one sub-folder per participant)")
    p.add_argument("--seed", type=int, default=0, help="seed: the same seed gives the same sessions")
    p.add_argument("--protocol", default=None, help="protocol TOML (default protocols/kurenkov2015.toml)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted simulation: skip complete sessions, resume interrupted ones")
    p.add_argument("--no-preview", action="store_true", help="teachers never ask the planner for a preview")
    p.add_argument("--physics", action="store_true",
                   help="teachers move the task's objects in the physical world while demonstrating, as a "
                        "person's session does (/world/objects logged; ~4x the CPU of a participant)")
    options.add_progress(p)
    options.add_jobs(p, "participants simulated at once, one process each (each participant's assignment "
                        "and log do not depend on it)")
    p.add_argument("--wall-delay", type=float, default=0.0, help=argparse.SUPPRESS)  # seconds per action (tests)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Do `study simulate` with the parsed `args`; returns the exit status (0 on success)."""
    from pathlib import Path

    from study.protocol import ProtocolError, load_protocol
    from study.session.signals import exit_code, signal_name, stopping_on_signals
    from study.simulated import participant_ids

    if not 1 <= args.participants <= MAX_PARTICIPANTS:
        print(f"error: --participants must be from 1 to {MAX_PARTICIPANTS:,}, got {args.participants}. Fix: "
              "simulate a study's size (e.g. --participants 12)", file=sys.stderr)
        return 2
    if not 0 <= args.seed < 2**63:
        print(f"error: --seed must be a whole number from 0 to 2^63-1, got {args.seed}. Fix: e.g. --seed 1",
              file=sys.stderr)
        return 2
    try:
        protocol = load_protocol(args.protocol)
    except ProtocolError as e:
        print(e, file=sys.stderr)
        return 2
    out = Path(args.out)
    ids = participant_ids(args.participants)
    if out.exists() and not out.is_dir():
        print(f"error: --out {out} is a file, not a folder; nothing was written. Fix: choose a folder",
              file=sys.stderr)
        return 2
    existing = [pid for pid in ids if (out / pid).is_dir() and any((out / pid).iterdir())]
    if existing and not args.resume:
        print(f"{out} already has sessions for {', '.join(existing)}; nothing was changed. Use --resume to "
              "continue them, or choose another --out.", file=sys.stderr)
        return 1
    other = _other_protocol(out, protocol)
    if other:
        print(f"error: {out} already holds sessions of another protocol ({other}); simulating "
              f"'{protocol.name}' ({args.protocol or 'the default protocol'}) there would mix two studies in one "
              "counterbalancing and one analysis. Nothing was changed. Fix: choose another --out",
              file=sys.stderr)
        return 1
    from ckf.chain_ik import warm

    warm()  # numba's load done before any log is open (a stop landing inside it is deferred or lost)
    try:
        with stopping_on_signals():
            return _simulate(args, protocol, out, ids)
    except KeyboardInterrupt as e:  # Ctrl-C, SIGTERM, SIGHUP: the log was closed on the way out
        why = signal_name(e)
        print(f"\nstopped by {why}: every session is saved (those running were closed); continue with the "
              "same command and --resume", file=sys.stderr)
        return exit_code(e)


def _simulate(args, protocol, out, ids) -> int:
    from study.counterbalance import scan_sessions
    from study.log import SessionHistory, segment_paths
    from study.schedule import assign_in_turn
    from study.simulate_jobs import Job, Settings, run_one, run_parallel

    done = 0
    todo: list[tuple[int, str, bool]] = []  # (index, participant, resume)
    for index, pid in enumerate(ids):
        folder = out / pid
        resume = False
        if segment_paths(folder):
            ends = SessionHistory.read_ends(folder)  # the start and the end only, not every record
            if ends.completed:
                done += 1
                continue
            if ends.start is None and SessionHistory.read(folder).design_record is None:
                # killed before its first record was flushed: keep the remains, start afresh
                k = 1
                while folder.with_name(f"{pid}.unusable.{k}").exists():
                    k += 1
                folder.rename(folder.with_name(f"{pid}.unusable.{k}"))
                print(f"{pid}: the log has no session start; moved it to {pid}.unusable.{k}", file=sys.stderr)
            else:
                resume = True
        todo.append((index, pid, resume))
    # every assignment decided now, as the runner would make it participant by participant, so
    # participant k gets the same one whichever process runs it and whenever it finishes
    assigned = assign_in_turn(protocol, ids, scan_sessions(out), [pid for _, pid, r in todo if r])
    jobs = [Job(pid, index, resume, assigned.get(pid)) for index, pid, resume in todo]
    settings = Settings(str(out), args.seed, protocol, not args.no_preview, args.wall_delay, args.physics)
    counts = {"started": 0, "resumed": 0}
    errors: list[str] = []

    def record(o) -> None:
        if o.status in counts:
            counts[o.status] += 1
        elif o.status == "error":
            errors.append(o.message)

    workers = min(args.jobs, len(jobs))
    bars: list = []

    def new_bar():
        bars.append(options.progress(total=len(ids), desc="simulating", unit="participant",
                                     enabled=not args.no_progress))
        bars[0].update(done)
        return bars[0]

    def seen(o) -> None:
        record(o)
        bars[0].set_postfix_str(o.participant)
        bars[0].update(1)

    try:
        if workers <= 1:
            new_bar()
            for job in jobs:
                bars[0].set_postfix_str(job.participant)
                seen(run_one(job, settings))
                if errors:
                    break
        else:  # the bar after the fork: its thread must not be copied into the workers
            run_parallel(jobs, settings, workers, lambda: (new_bar(), seen)[1])
    finally:
        for bar in bars:
            bar.close()
    if errors:
        for message in errors:
            print(message, file=sys.stderr)
        return 1
    print(f"{out}: {counts['started']} simulated, {counts['resumed']} resumed, {done} already complete "
          f"({args.participants} participants, seed {args.seed}"
          f"{f', {workers} processes' if workers > 1 else ''})")
    return 0


def _other_protocol(out, protocol) -> str:
    """The first session under `out` that recorded a different protocol ("S01: 'name'"), or ""."""
    from study.log import SessionHistory, segment_paths

    if not out.is_dir():
        return ""
    for folder in sorted(p for p in out.iterdir() if p.is_dir()):
        if not segment_paths(folder):
            continue
        try:
            start = SessionHistory.read_ends(folder).start
        except Exception:  # an unreadable session is reported when it is resumed, not here
            continue
        if start is not None and start.protocol_sha256 and start.protocol_sha256 != protocol.sha256:
            name = (start.protocol or {}).get("study", {}).get("name", "?") if isinstance(start.protocol, dict) else "?"
            return f"{folder.name}: '{name}', sha256 {start.protocol_sha256[:12]}"
    return ""
