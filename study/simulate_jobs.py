"""The participants of `study simulate`, run one after another or in parallel processes.

Why a module: a participant's assignment must not depend on which process finishes first, so
every assignment is decided before any participant runs (`study.schedule.assign_in_turn`, the
runner's own rule applied in turn) and handed to the runner; participant k then gets the same
level, order and log with `--jobs 1` and `--jobs N` (tests/test_simulate_jobs.py). Each
participant's teacher draws on its own seeded stream (seed, index), so nothing else is shared.

Processes, not threads: a participant is CPU-bound Python (learning, IK, planning). The workers
are forked from the command once numba's kernels are loaded (a new interpreter where forking is
unsafe). A stop (Ctrl-C, SIGTERM, SIGHUP) reaches the command, which sends SIGTERM to each of its
workers: a worker closes the session it is running (resumable with --resume) and starts no other.
A worker whose command is killed outright gets SIGTERM from the kernel (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Callable


@dataclasses.dataclass(frozen=True)
class Job:
    """One participant to simulate: id, index (its teacher's stream), resume or not, a new session's assignment."""

    participant: str
    index: int
    resume: bool
    assignment: Any = None  # study.counterbalance.Assignment of a new session, None when resuming


@dataclasses.dataclass(frozen=True)
class Settings:
    """What every job of one `study simulate` shares: output folder, seed, protocol, preview, wall delay, physics."""

    out: str
    seed: int
    protocol: Any
    preview: bool
    wall_delay: float
    physics: bool


@dataclasses.dataclass(frozen=True)
class Outcome:
    """How one job ended (started, resumed, error, stopped, skipped) and, for an error, the message."""

    participant: str
    status: str        # "started" | "resumed" | "error" | "stopped" | "skipped"
    message: str = ""  # the error, naming the folder and the fix


def run_one(job: Job, settings: Settings) -> Outcome:
    """One participant to the end; a session that exists or a disk that refuses is an Outcome."""
    from study.runner import SessionExists
    from study.session.storage import storage_problem
    from study.simulated import simulate_participant

    try:
        simulate_participant(job.participant, job.index, settings.out, settings.seed, protocol=settings.protocol,
                             resume=job.resume, preview=settings.preview, wall_delay=settings.wall_delay,
                             physics=settings.physics, assignment=job.assignment)
    except SessionExists as e:
        return Outcome(job.participant, "error", str(e))
    except OSError as e:  # read-only or full disk: one message naming the folder, nothing lost
        return Outcome(job.participant, "error",
                       storage_problem(Path(settings.out) / job.participant, e, "the same command and --resume"))
    return Outcome(job.participant, "resumed" if job.resume else "started")


# -- worker processes -------------------------------------------------------------------------------
_worker: dict = {"settings": None, "stopped": False}


def _on_stop_while_idle(signum, frame) -> None:
    _worker["stopped"] = True


def _init_worker(settings: Settings) -> None:
    """A worker: Ctrl-C is the command's to handle (it forwards a stop as SIGTERM); a stop between
    participants only marks the worker stopped; it must not outlive a command killed outright."""
    _worker["settings"], _worker["stopped"] = settings, False
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _on_stop_while_idle)
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
        if os.getppid() == 1:  # the command died before the call
            os._exit(0)
    except (OSError, AttributeError):
        pass


def _work(job: Job) -> Outcome:
    """One participant in a worker, stopped as `study` stops one: the command's own stop handler
    (it never raises into the log writer, the MCAP library or an import; it asks again a moment
    later), and on a stop every session log still open is finished."""
    from study.cli import _close_open_logs, _install_stop_handlers, _restore_handlers
    from study.session.signals import stopping_on_signals

    # ignored for the moment it takes to install the handlers (so a stop is never lost mid-way)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    try:
        if _worker["stopped"]:
            return Outcome(job.participant, "skipped")
        previous = _install_stop_handlers()
        try:
            with stopping_on_signals():  # a stop raises Stopped: the runner closes the session's log
                return run_one(job, _worker["settings"])
        finally:
            _restore_handlers(previous)
    except KeyboardInterrupt:
        _close_open_logs()  # a stop between a writer's opening and the runner's try/finally
        _worker["stopped"] = True
        return Outcome(job.participant, "stopped")
    finally:
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, _on_stop_while_idle)


def _prepare(settings: Settings) -> None:
    """What every worker would otherwise load or build for itself, done once before the fork: the
    learner and the planner (the runner imports them in the background) and each task's scene."""
    import importlib

    from study.simulated_tasks import task_scene as _scene

    for module in ("ckf.learn", "ckf.planning"):
        importlib.import_module(module)
    p = settings.protocol
    for task in dict.fromkeys((p.practice_task, *p.tasks)):
        _scene(task)


def _context():
    """fork when it is safe (Linux, no other thread alive in the command), else a new interpreter."""
    if sys.platform.startswith("linux") and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def run_parallel(jobs: list[Job], settings: Settings, n_jobs: int,
                 started: Callable[[], Callable[[Outcome], None]]) -> list[Outcome]:
    """The jobs on min(n_jobs, len(jobs)) processes. `started()` is called once the workers are
    forked (a progress bar's thread must not exist at the fork) and returns the function that sees
    each outcome as it finishes. The first error lets the running participants finish and starts
    no further one."""
    if n_jobs < 1:
        raise ValueError(f"{n_jobs} processes: give at least 1 (e.g. --jobs 2)")
    context = _context()
    if context.get_start_method() == "fork":
        _prepare(settings)
    pool = ProcessPoolExecutor(min(n_jobs, len(jobs)), mp_context=context, initializer=_init_worker,
                               initargs=(settings,))
    outcomes: list[Outcome] = []
    futures: list = []
    try:
        futures = [pool.submit(_work, job) for job in jobs]  # the first submit forks every worker
        on_outcome = started()
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                if f.cancelled():
                    continue
                o = f.result()
                outcomes.append(o)
                on_outcome(o)
                if o.status == "error":
                    for g in pending:
                        g.cancel()
    except BaseException:  # a stop (or an error) in the command: every worker closes its session
        for g in futures:
            g.cancel()
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            try:
                if proc.is_alive():
                    os.kill(proc.pid, signal.SIGTERM)
            except (OSError, ValueError):
                pass
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return outcomes
