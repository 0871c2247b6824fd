"""`study power PILOT --n 6,10,20,30 --out DIR`: how many participants the next study needs."""

from __future__ import annotations

import argparse
import sys

from study.commands import options


def register(subparsers) -> None:
    """Add the `study power` subcommand, its options and help to `subparsers` (`run` is its func)."""
    p = subparsers.add_parser(
        "power", help="power of each primary test at each N, from a pilot (sessions or a CSV)",
        description="Estimate each primary test's power (the pilot's [analysis] plan, or the default "
                    "plan) at each N by simulation: resampling the pilot's participants, and a "
                    "parametric model fitted to them (the preference: multinomial draws and the "
                    "exact enumeration). Writes power.csv (measure, test, n, power, ci_low, ci_high, "
                    "method, requested: every N from 2 to the largest asked, the asked ones flagged), "
                    "power.png/.pdf/.svg and prints the smallest N reaching the target.")
    p.add_argument("pilot", metavar="PILOT", help="a folder of pilot sessions, or a results CSV")
    p.add_argument("--n", default="6,10,20,30", metavar="LIST",
                   help="participant numbers, comma-separated (default 6,10,20,30)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: <pilot>_power beside the pilot)")
    p.add_argument("--protocol", metavar="TOML", default=None,
                   help="the protocol whose [analysis] plan names the primary tests (default: the "
                        "pilot's recorded protocol, or the CSV's design)")
    p.add_argument("--sims", type=int, default=2000, metavar="N",
                   help="simulated studies per N and method (default 2000)")
    p.add_argument("--target", type=float, default=0.8, help="target power (default 0.8)")
    p.add_argument("--seed", type=int, default=0, help="simulation seed (default 0)")
    p.add_argument("--no-robustness", action="store_true",
                   help="do not evaluate the pilot's skills (robustness primary tests need it)")
    p.add_argument("--cache-dir", metavar="DIR", default=None, help="robustness cache folder")
    options.add_progress(p)
    options.add_jobs(p, "processes the power curves are simulated in, one curve each (the result "
                        "does not depend on it)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Do `study power` with the parsed `args`; returns the exit status (0 on success)."""
    from pathlib import Path

    from analysis.load import AnalysisInputError, load
    from study.protocol import ProtocolError

    pilot = options.input_path("power", args.pilot)
    if pilot is None:
        return 2
    try:
        ns = [int(x) for x in args.n.split(",") if x.strip()]
    except ValueError:
        print(f"study power: --n {args.n!r}: expected whole numbers, e.g. --n 6,10,20,30",
              file=sys.stderr)
        return 2
    if args.sims < 100 or not 0 < args.target < 1:
        print("study power: --sims must be at least 100 and --target between 0 and 1", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else pilot.parent / f"{pilot.stem}_power"
    try:
        from analysis import power

        data = load(pilot, args.protocol)
        table = data.table
        if not len(table):
            raise AnalysisInputError(f"{pilot}: no participant x condition row could be read")
        plan = data.design.plan_or_default()
        if (not args.no_robustness and any(p.measure.startswith("env_") for p in plan.primary)
                and table["skill"].map(lambda s: s is not None).any()):
            from analysis.robustness import default_cache_dir, evaluate_table
            table = evaluate_table(table, args.cache_dir or default_cache_dir(), progress=options.show_bar(args)).table
        res = power.estimate(table, data.design, ns, n_sims=args.sims, seed=args.seed,
                             target=args.target, has_column=data.has_column, n_jobs=args.jobs)
        try:
            out.mkdir(parents=True, exist_ok=True)
            from ckf.file_kinds import write_atomic

            write_atomic(out / "power.csv", res.frame().to_csv(index=False))
            power.figure(res, out, args.target)
        except OSError as e:
            raise AnalysisInputError(f"cannot write into {out}: {e.strerror or e}. Fix: choose "
                                     "another --out") from None
    except (AnalysisInputError, ProtocolError, FileNotFoundError) as e:
        print(f"study power: {e}", file=sys.stderr)
        return 2
    df = res.frame()
    print(f"pilot: {pilot} ({data.design.source}); {table['participant'].nunique()} participants; "
          f"{args.sims} simulations per N and method, seed {args.seed}")
    for (meas, test), g in df.groupby(["measure", "test"], sort=False):
        print(f"{meas} by {test}:")
        for meth, gm in g[g["requested"]].groupby("method", sort=False):
            cells = ", ".join(f"N={r.n}: {r.power:.2f}" + (f" [{r.ci_low:.2f}, {r.ci_high:.2f}]"
                                                              if meth != "exact" else "")
                              for r in gm.itertuples())
            n80 = res.smallest_n.get((meas, test, meth))
            lo, hi = res.searched
            reach = (f"smallest N reaching {args.target:.0%}: {n80}" if n80 is not None else
                     f"{args.target:.0%} not reached up to N={hi}")
            print(f"  {meth:10s} {cells}; {reach}")
    for note in res.notes:
        print(f"note: {note}")
    print(f"wrote {out / 'power.csv'} and {out / 'power.png'} (.pdf, .svg)")
    return 0
