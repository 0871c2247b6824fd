"""Time `study replay --save` on a long made-up session (on demand; not part of the tests).

    .venv/bin/python benchmarks/replay.py [--minutes 30] [--hz 30] [--keep DIR]

Writes a session whose three conditions together teach for --minutes at --hz robot state
(30 min at 30 Hz is ~54,000 /robot/state messages), converts it to .rrd and prints the time of
each step and messages per second, and the time to read the log as a SessionHistory as a ratio
of the raw salvaging read, both measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="teaching time, all conditions together")
    ap.add_argument("--hz", type=float, default=30.0, help="robot state rate")
    ap.add_argument("--keep", metavar="DIR", default=None, help="write the session and .rrd here and keep them")
    args = ap.parse_args(argv)

    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="replay-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("HOME", str(work))
    t = time.perf_counter()
    import rerun  # noqa: F401  (imports are timed apart from the conversion)

    import ckf.scenes  # noqa: F401
    from study.replay import convert
    from study.replay.fixtures import write_demo_session
    t_import = time.perf_counter() - t

    t = time.perf_counter()
    counts = write_demo_session(work, "BENCH", teaching_s=args.minutes * 60 / 3, robot_hz=args.hz)
    t_write = time.perf_counter() - t
    size = counts.path.stat().st_size

    out = work / "BENCH.rrd"
    if out.exists():
        out.unlink()
    t = time.perf_counter()
    res = convert(counts.path.parent, save=out)
    t_conv = time.perf_counter() - t

    print(f"session: {counts.messages} messages ({counts.robot_states} robot states), "
          f"{size / 1e6:.1f} MB MCAP, written in {t_write:.1f} s")
    print(f"imports (rerun, mujoco scenes): {t_import:.1f} s")
    print(f"conversion: {t_conv:.1f} s -> {counts.messages / t_conv:,.0f} messages/s; "
          f"{out.stat().st_size / 1e6:.1f} MB .rrd")
    print(res.summary())
    # the replay reads the log as a SessionHistory (decode + fold); the raw salvaging read alone is
    # the baseline, measured here in the same run (medians of 3)
    import statistics

    from study.log import SessionHistory, read_session

    raw, hist = [], []
    for _ in range(3):
        t = time.perf_counter()
        read_session(counts.path.parent)
        raw.append(time.perf_counter() - t)
        t = time.perf_counter()
        SessionHistory.read(counts.path.parent)
        hist.append(time.perf_counter() - t)
    r, h = statistics.median(raw), statistics.median(hist)
    print(f"reading: raw read_session {r:.2f} s, SessionHistory.read {h:.2f} s (x{h / r:.2f} of the raw read; "
          f"{h / t_conv:.0%} of the conversion)")
    if not args.keep:
        import shutil

        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
